//! Pioneer client-protocol packets: framing, checksum, argument encoding and a streaming
//! parser that rejects malformed input without panicking.
//!
//! Implements the packet format of the Pioneer 3 operations manual (ARCOS, "Client
//! commands" and "Server information packets"), as ARIA/AriaCoda, ROSARIA and Player's p2os
//! speak it: `0xFA 0xFB, byte count, command/type, arguments, checksum`. The byte count
//! counts everything after itself, checksum included. The checksum is the 16-bit sum of
//! the big-endian words from the command byte on, an odd last byte XORed into it, sent
//! high byte first. Integer arguments are little-endian magnitudes preceded by a type
//! byte: 0x3B positive, 0x1B negative, 0x2B a length-prefixed string.

use thiserror::Error;

/// The two header bytes every packet starts with.
pub const HEADER: [u8; 2] = [0xFA, 0xFB];
/// Argument type byte: a non-negative integer follows.
pub const ARG_INT: u8 = 0x3B;
/// Argument type byte: a negative integer's magnitude follows.
pub const ARG_NINT: u8 = 0x1B;
/// Argument type byte: a length-prefixed string follows.
pub const ARG_STR: u8 = 0x2B;
/// The byte count's smallest legal value: a command byte and the two checksum bytes.
pub const MIN_COUNT: u8 = 3;
/// The largest packet body ARCOS sends or accepts (the manual caps packets at 207 bytes
/// including header and count); longer counts mean we are out of sync.
pub const MAX_COUNT: u8 = 204;

/// Client command numbers (ARCOS manual, "Client commands"; ARIA `ArCommands`).
pub mod command {
    /// Connection step 0; once connected, the no-op heartbeat PULSE.
    pub const SYNC0: u8 = 0;
    /// Connection step 1.
    pub const SYNC1: u8 = 1;
    /// Connection step 2; the reply carries the robot's name, class and subclass.
    pub const SYNC2: u8 = 2;
    /// Heartbeat: resets the watchdog without changing motion.
    pub const PULSE: u8 = 0;
    /// Starts the controller (sonars, motor servers, SIP stream).
    pub const OPEN: u8 = 1;
    /// Stops the controller and ends the session.
    pub const CLOSE: u8 = 2;
    /// Enables (1) or disables (0) the motors.
    pub const ENABLE: u8 = 4;
    /// Translational acceleration (+) or deceleration (−), mm/s².
    pub const SETA: u8 = 5;
    /// Maximum translational velocity, mm/s.
    pub const SETV: u8 = 6;
    /// Resets the odometry origin to the current pose.
    pub const SETO: u8 = 7;
    /// Maximum rotational velocity, °/s.
    pub const SETRV: u8 = 10;
    /// Translational velocity, mm/s (signed).
    pub const VEL: u8 = 11;
    /// Rotational velocity, °/s (signed, positive counter-clockwise).
    pub const RVEL: u8 = 21;
    /// Rotational acceleration, °/s².
    pub const SETRA: u8 = 23;
    /// Stops the robot (motors stay enabled).
    pub const STOP: u8 = 29;
    /// Independent wheel velocities: low byte left, high byte right, in units of the
    /// robot's Vel2Divisor (20 mm/s on a P3-AT).
    pub const VEL2: u8 = 32;
    /// Emergency stop, overriding deceleration.
    pub const E_STOP: u8 = 55;
}

/// Server packet types (robot → client).
pub mod server {
    /// Standard SIP, robot stopped (ARCOS: 0x3S with S = 2).
    pub const SIP_STOPPED: u8 = 0x32;
    /// Standard SIP, robot moving (S = 3).
    pub const SIP_MOVING: u8 = 0x33;
    /// Configuration packet (reply to CONFIG).
    pub const CONFIG: u8 = 0x20;
    /// Encoder packet.
    pub const ENCODER: u8 = 0x90;
    /// I/O packet.
    pub const IO: u8 = 0xF0;
}

/// Why bytes were not accepted as a packet.
#[derive(Clone, Debug, PartialEq, Eq, Error)]
pub enum PacketError {
    #[error("packet does not start with FA FB")]
    BadHeader,
    #[error("packet too short: need {needed} bytes, have {got}")]
    Short { needed: usize, got: usize },
    #[error("byte count {0} out of range ({MIN_COUNT}..={MAX_COUNT})")]
    BadCount(u8),
    #[error("checksum mismatch: packet says {received:#06x}, body sums to {computed:#06x}")]
    BadChecksum { received: u16, computed: u16 },
    #[error("string argument of {0} bytes does not fit in a packet")]
    StringTooLong(usize),
    #[error("argument malformed: {0}")]
    BadArgument(&'static str),
}

/// The protocol's checksum over `body` (command byte through last argument byte).
pub fn checksum(body: &[u8]) -> u16 {
    let mut sum: u16 = 0;
    let mut words = body.chunks_exact(2);
    for word in &mut words {
        sum = sum.wrapping_add(u16::from_be_bytes([word[0], word[1]]));
    }
    if let [last] = words.remainder() {
        sum ^= u16::from(*last);
    }
    sum
}

/// Frames `body` (command/type byte and arguments) into a complete packet.
pub fn frame(body: &[u8]) -> Result<Vec<u8>, PacketError> {
    let count = body.len() + 2;
    if body.is_empty() || count > usize::from(MAX_COUNT) {
        return Err(PacketError::BadCount(count.min(255) as u8));
    }
    let mut out = Vec::with_capacity(count + 3);
    out.extend_from_slice(&HEADER);
    out.push(count as u8);
    out.extend_from_slice(body);
    out.extend_from_slice(&checksum(body).to_be_bytes());
    Ok(out)
}

/// An argument of a client command.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Arg {
    /// No argument (SYNC, PULSE, OPEN, CLOSE, STOP ...).
    None,
    /// A signed integer, sent as type byte + little-endian magnitude.
    Int(i16),
    /// Two signed bytes packed in one positive-integer argument (VEL2: low, high).
    TwoBytes { low: i8, high: i8 },
    /// A length-prefixed string.
    Str(Vec<u8>),
}

/// A client command: what the host sends the robot.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClientCommand {
    pub command: u8,
    pub arg: Arg,
}

impl ClientCommand {
    pub fn new(command: u8) -> Self {
        Self {
            command,
            arg: Arg::None,
        }
    }

    pub fn int(command: u8, value: i16) -> Self {
        Self {
            command,
            arg: Arg::Int(value),
        }
    }

    /// VEL2 with wheel speeds already divided by the robot's Vel2Divisor.
    pub fn vel2(left: i8, right: i8) -> Self {
        Self {
            command: command::VEL2,
            arg: Arg::TwoBytes {
                low: left,
                high: right,
            },
        }
    }

    /// The command's body: command byte and argument bytes, unframed.
    pub fn body(&self) -> Result<Vec<u8>, PacketError> {
        let mut body = vec![self.command];
        match &self.arg {
            Arg::None => {}
            Arg::Int(value) => {
                body.push(if *value < 0 { ARG_NINT } else { ARG_INT });
                body.extend_from_slice(&value.unsigned_abs().to_le_bytes());
            }
            Arg::TwoBytes { low, high } => {
                body.push(ARG_INT);
                body.push(*low as u8);
                body.push(*high as u8);
            }
            Arg::Str(text) => {
                // Command byte, type byte, length byte, text, two checksum bytes.
                if text.len() + 5 > usize::from(MAX_COUNT) || text.len() > 255 {
                    return Err(PacketError::StringTooLong(text.len()));
                }
                body.push(ARG_STR);
                body.push(text.len() as u8);
                body.extend_from_slice(text);
            }
        }
        Ok(body)
    }

    /// The complete packet as sent on the wire.
    pub fn encode(&self) -> Result<Vec<u8>, PacketError> {
        frame(&self.body()?)
    }

    /// Parses a client command from a packet body (robot side: the emulator uses this).
    pub fn from_body(body: &[u8]) -> Result<Self, PacketError> {
        let (&command, rest) = body
            .split_first()
            .ok_or(PacketError::Short { needed: 1, got: 0 })?;
        let arg = match rest {
            [] => Arg::None,
            [ARG_INT, lo, hi] => Arg::Int(
                i16::try_from(u16::from_le_bytes([*lo, *hi]))
                    .map_err(|_| PacketError::BadArgument("positive integer above 32767"))?,
            ),
            [ARG_NINT, lo, hi] => {
                let magnitude = i32::from(u16::from_le_bytes([*lo, *hi]));
                Arg::Int(
                    i16::try_from(-magnitude)
                        .map_err(|_| PacketError::BadArgument("negative integer below -32768"))?,
                )
            }
            [ARG_STR, len, text @ ..] if usize::from(*len) <= text.len() => {
                Arg::Str(text[..usize::from(*len)].to_vec())
            }
            [ARG_STR, ..] => {
                return Err(PacketError::BadArgument("string shorter than its length"));
            }
            [ARG_INT | ARG_NINT, ..] => {
                return Err(PacketError::BadArgument("integer argument is not 2 bytes"));
            }
            _ => return Err(PacketError::BadArgument("unknown argument type")),
        };
        Ok(Self { command, arg })
    }

    /// The integer argument, if any.
    pub fn int_arg(&self) -> Option<i16> {
        match self.arg {
            Arg::Int(v) => Some(v),
            Arg::TwoBytes { low, high } => Some(i16::from_le_bytes([low as u8, high as u8])),
            _ => None,
        }
    }
}

/// Checks one complete packet and returns its body (type byte and payload).
pub fn parse(packet: &[u8]) -> Result<&[u8], PacketError> {
    if packet.len() < 2 || packet[..2] != HEADER {
        return Err(if packet.len() < 2 {
            PacketError::Short {
                needed: 2,
                got: packet.len(),
            }
        } else {
            PacketError::BadHeader
        });
    }
    let count = *packet.get(2).ok_or(PacketError::Short {
        needed: 3,
        got: packet.len(),
    })?;
    if !(MIN_COUNT..=MAX_COUNT).contains(&count) {
        return Err(PacketError::BadCount(count));
    }
    let total = 3 + usize::from(count);
    if packet.len() < total {
        return Err(PacketError::Short {
            needed: total,
            got: packet.len(),
        });
    }
    let body = &packet[3..total - 2];
    let received = u16::from_be_bytes([packet[total - 2], packet[total - 1]]);
    let computed = checksum(body);
    if received != computed {
        return Err(PacketError::BadChecksum { received, computed });
    }
    Ok(body)
}

/// Reassembles packets from a byte stream (serial reads arrive in arbitrary pieces).
/// Garbage before a header is skipped; a packet that fails its checksum or has an
/// impossible count is dropped and the search resumes one byte later, so one corrupted
/// byte costs one packet, never the connection.
#[derive(Debug, Default)]
pub struct PacketReader {
    buffer: Vec<u8>,
    rejected: u64,
    skipped_bytes: u64,
}

/// What the reader produced from the stream.
#[derive(Debug, PartialEq, Eq)]
pub enum ReadItem {
    /// A well-formed packet's body (type byte first).
    Packet(Vec<u8>),
    /// A packet-shaped run of bytes that failed validation; it was dropped.
    Rejected(PacketError),
}

impl PacketReader {
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends freshly read bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buffer.extend_from_slice(bytes);
        // A stream of pure garbage must not grow the buffer without bound.
        if self.buffer.len() > 64 * 1024 {
            let excess = self.buffer.len() - 1024;
            self.skipped_bytes += excess as u64;
            self.buffer.drain(..excess);
        }
    }

    /// The next packet or rejection, or `None` when more bytes are needed.
    pub fn next_item(&mut self) -> Option<ReadItem> {
        match self.buffer.windows(2).position(|w| w == HEADER) {
            None => {
                // Keep a trailing 0xFA: it may be the first half of a header.
                let keep = usize::from(self.buffer.last() == Some(&HEADER[0]));
                let drop = self.buffer.len() - keep;
                self.skipped_bytes += drop as u64;
                self.buffer.drain(..drop);
                return None;
            }
            Some(start) => {
                self.skipped_bytes += start as u64;
                self.buffer.drain(..start);
            }
        }
        let count = *self.buffer.get(2)?;
        if !(MIN_COUNT..=MAX_COUNT).contains(&count) {
            self.buffer.drain(..1);
            self.rejected += 1;
            return Some(ReadItem::Rejected(PacketError::BadCount(count)));
        }
        let total = 3 + usize::from(count);
        if self.buffer.len() < total {
            return None;
        }
        match parse(&self.buffer[..total]).map(<[u8]>::to_vec) {
            Ok(body) => {
                self.buffer.drain(..total);
                Some(ReadItem::Packet(body))
            }
            Err(e) => {
                // Resynchronise one byte on: the real header may be inside.
                self.buffer.drain(..1);
                self.rejected += 1;
                Some(ReadItem::Rejected(e))
            }
        }
    }

    /// Packets dropped for a bad count or checksum so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Bytes skipped while looking for a header.
    pub fn skipped_bytes(&self) -> u64 {
        self.skipped_bytes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(bytes: &[u8]) -> String {
        bytes
            .iter()
            .map(|b| format!("{b:02X}"))
            .collect::<Vec<_>>()
            .join(" ")
    }

    #[test]
    fn sync_packets_are_exact() {
        let sync0 = ClientCommand::new(command::SYNC0).encode().unwrap();
        assert_eq!(hex(&sync0), "FA FB 03 00 00 00");
        let sync1 = ClientCommand::new(command::SYNC1).encode().unwrap();
        assert_eq!(hex(&sync1), "FA FB 03 01 00 01");
        let sync2 = ClientCommand::new(command::SYNC2).encode().unwrap();
        assert_eq!(hex(&sync2), "FA FB 03 02 00 02");
    }

    #[test]
    fn enable_one_is_exact() {
        let p = ClientCommand::int(command::ENABLE, 1).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 04 3B 01 00 05 3B");
    }

    #[test]
    fn negative_velocity_uses_nint_and_magnitude() {
        let p = ClientCommand::int(command::VEL, -200).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 0B 1B C8 00 D3 1B");
    }

    #[test]
    fn more_commands_are_exact() {
        // VEL 300: 0x0B3B + 0x2C01 = 0x373C.
        let p = ClientCommand::int(command::VEL, 300).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 0B 3B 2C 01 37 3C");
        // RVEL -4: 0x151B + 0x0400 = 0x191B.
        let p = ClientCommand::int(command::RVEL, -4).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 15 1B 04 00 19 1B");
        // ENABLE 0, CLOSE, OPEN, PULSE.
        let p = ClientCommand::int(command::ENABLE, 0).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 04 3B 00 00 04 3B");
        assert_eq!(
            hex(&ClientCommand::new(command::CLOSE).encode().unwrap()),
            "FA FB 03 02 00 02"
        );
        assert_eq!(
            hex(&ClientCommand::new(command::OPEN).encode().unwrap()),
            "FA FB 03 01 00 01"
        );
        assert_eq!(
            hex(&ClientCommand::new(command::PULSE).encode().unwrap()),
            "FA FB 03 00 00 00"
        );
        // VEL2 left 5, right -5 (×20 mm/s): arg bytes 05 FB; 0x203B + 0x05FB = 0x2636.
        let p = ClientCommand::vel2(5, -5).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 20 3B 05 FB 26 36");
        // SETV 400 = 0x0190: 0x063B + 0x9001 = 0x963C.
        let p = ClientCommand::int(command::SETV, 400).encode().unwrap();
        assert_eq!(hex(&p), "FA FB 06 06 3B 90 01 96 3C");
    }

    #[test]
    fn odd_length_body_xors_last_byte() {
        // Body 0x12 0x34 0x56: 0x1234 ^ 0x56 = 0x1262.
        assert_eq!(checksum(&[0x12, 0x34, 0x56]), 0x1262);
        assert_eq!(checksum(&[0x02]), 0x0002);
        assert_eq!(checksum(&[]), 0);
        // Word sums wrap at 16 bits.
        assert_eq!(checksum(&[0xFF, 0xFF, 0x00, 0x02]), 0x0001);
    }

    #[test]
    fn string_argument_is_length_prefixed() {
        let cmd = ClientCommand {
            command: 15,
            arg: Arg::Str(b"hi".to_vec()),
        };
        let p = cmd.encode().unwrap();
        assert_eq!(&p[..7], &[0xFA, 0xFB, 0x07, 0x0F, 0x2B, 0x02, b'h']);
        let body = parse(&p).unwrap();
        assert_eq!(ClientCommand::from_body(body).unwrap(), cmd);
        let long = ClientCommand {
            command: 15,
            arg: Arg::Str(vec![b'a'; 300]),
        };
        assert!(matches!(
            long.encode(),
            Err(PacketError::StringTooLong(300))
        ));
    }

    #[test]
    fn commands_round_trip_through_parse() {
        for value in [i16::MIN, -32767, -1, 0, 1, 200, i16::MAX] {
            let cmd = ClientCommand::int(command::VEL, value);
            let wire = cmd.encode().unwrap();
            let body = parse(&wire).unwrap();
            assert_eq!(
                ClientCommand::from_body(body).unwrap(),
                cmd,
                "value {value}"
            );
        }
    }

    #[test]
    fn parse_rejects_bad_packets() {
        let good = ClientCommand::int(command::VEL, -200).encode().unwrap();
        assert!(parse(&good).is_ok());
        let mut bad_sum = good.clone();
        bad_sum[8] ^= 1;
        assert!(matches!(
            parse(&bad_sum),
            Err(PacketError::BadChecksum { .. })
        ));
        assert!(matches!(
            parse(&good[..5]),
            Err(PacketError::Short { needed: 9, got: 5 })
        ));
        assert_eq!(
            parse(&[0xFA]),
            Err(PacketError::Short { needed: 2, got: 1 })
        );
        assert_eq!(
            parse(&[0xFB, 0xFA, 3, 0, 0, 0]),
            Err(PacketError::BadHeader)
        );
        assert_eq!(parse(&[0xFA, 0xFB, 2, 0, 0]), Err(PacketError::BadCount(2)));
        assert_eq!(parse(&[0xFA, 0xFB, 250]), Err(PacketError::BadCount(250)));
        assert!(ClientCommand::from_body(&[11, 0x3B, 1]).is_err());
        assert!(ClientCommand::from_body(&[11, 0x77, 1, 2]).is_err());
        assert!(ClientCommand::from_body(&[11, 0x3B, 0xFF, 0xFF]).is_err());
        assert!(ClientCommand::from_body(&[]).is_err());
    }

    #[test]
    fn reader_reassembles_split_packets_and_skips_garbage() {
        let a = ClientCommand::int(command::VEL, 100).encode().unwrap();
        let b = ClientCommand::new(command::PULSE).encode().unwrap();
        let mut stream = vec![0x00, 0x13, 0xFA];
        stream.extend_from_slice(&a);
        stream.extend_from_slice(&b);
        let mut reader = PacketReader::new();
        let mut got = Vec::new();
        for chunk in stream.chunks(2) {
            reader.push(chunk);
            while let Some(item) = reader.next_item() {
                got.push(item);
            }
        }
        assert_eq!(
            got,
            vec![
                ReadItem::Packet(a[3..a.len() - 2].to_vec()),
                ReadItem::Packet(vec![0])
            ]
        );
        assert_eq!(reader.skipped_bytes(), 3);
    }

    #[test]
    fn reader_recovers_after_corrupt_packet() {
        let mut corrupt = ClientCommand::int(command::VEL, 100).encode().unwrap();
        corrupt[5] ^= 0x40;
        let good = ClientCommand::int(command::RVEL, 3).encode().unwrap();
        let mut reader = PacketReader::new();
        reader.push(&corrupt);
        reader.push(&good);
        let mut packets = Vec::new();
        while let Some(item) = reader.next_item() {
            if let ReadItem::Packet(p) = item {
                packets.push(p);
            }
        }
        assert_eq!(packets, vec![good[3..good.len() - 2].to_vec()]);
        assert!(reader.rejected() >= 1);
    }

    #[test]
    fn reader_never_panics_on_noise() {
        // A deterministic pseudo-random byte soup salted with headers.
        let mut state: u32 = 0x1234_5678;
        let mut reader = PacketReader::new();
        for round in 0..2000 {
            let mut chunk = Vec::new();
            for _ in 0..(round % 37) {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let byte = (state >> 24) as u8;
                chunk.push(byte);
                if byte.is_multiple_of(11) {
                    chunk.extend_from_slice(&HEADER);
                }
            }
            reader.push(&chunk);
            while let Some(item) = reader.next_item() {
                if let ReadItem::Packet(body) = item {
                    assert!(!body.is_empty());
                }
            }
        }
    }
}
