//! Opening a connection: the SYNC0/1/2 exchange, OPEN, the speed and acceleration
//! limits, ENABLE 1, and the first SIP (ARCOS manual, "Client-server communication").

use std::time::{Duration, Instant};

use log::debug;

use super::motion::{dps, mmps};
use super::{DriverConfig, P3atError, RobotIdentity};
use crate::p3at::packet::{ClientCommand, PacketReader, ReadItem, command};
use crate::p3at::sip::Sip;
use crate::transport::{self, Link, PortSpec, is_timeout};

pub(super) const READ_TIMEOUT: Duration = Duration::from_millis(20);

pub(super) fn send(link: &mut dyn Link, cmd: &ClientCommand) -> Result<(), P3atError> {
    let bytes = cmd.encode()?;
    link.write_all(&bytes)?;
    link.flush()?;
    Ok(())
}

/// Reads until a packet arrives or the deadline passes. Rejected input is skipped.
fn read_packet(
    link: &mut dyn Link,
    reader: &mut PacketReader,
    deadline: Instant,
) -> Result<Option<Vec<u8>>, P3atError> {
    let mut buf = [0u8; 256];
    loop {
        while let Some(item) = reader.next_item() {
            match item {
                ReadItem::Packet(body) => return Ok(Some(body)),
                ReadItem::Rejected(e) => debug!("rejected packet during connect: {e}"),
            }
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        match link.read(&mut buf) {
            Ok(0) => {
                return Err(P3atError::LinkLost("end of stream".into()));
            }
            Ok(n) => reader.push(&buf[..n]),
            Err(e) if is_timeout(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
}

/// The SYNC2 echo's body: type 2, then NUL-terminated name, class and subclass.
fn parse_identity(body: &[u8]) -> RobotIdentity {
    let mut fields = body
        .get(1..)
        .unwrap_or_default()
        .split(|b| *b == 0)
        .map(|f| String::from_utf8_lossy(f).trim().to_string());
    RobotIdentity {
        name: fields.next().unwrap_or_default(),
        class: fields.next().unwrap_or_default(),
        subclass: fields.next().unwrap_or_default(),
    }
}

/// One full SYNC0/1/2 exchange. A robot still open from an earlier session answers with
/// SIPs instead of echoes; it is sent CLOSE so the next attempt starts from scratch.
fn sync(
    link: &mut dyn Link,
    reader: &mut PacketReader,
    config: &DriverConfig,
) -> Result<Result<RobotIdentity, u8>, P3atError> {
    let mut identity = RobotIdentity::default();
    for step in 0u8..3 {
        send(link, &ClientCommand::new(step))?;
        let deadline = Instant::now() + config.sync_timeout;
        loop {
            let Some(body) = read_packet(link, reader, deadline)? else {
                return Ok(Err(step));
            };
            match body.first() {
                Some(&t) if t == step => {
                    if step == 2 {
                        identity = parse_identity(&body);
                    }
                    break;
                }
                Some(&t) if t & 0xF0 == 0x30 => {
                    debug!("robot still open from an earlier session: closing it");
                    send(link, &ClientCommand::new(command::CLOSE))?;
                    std::thread::sleep(Duration::from_millis(100));
                    return Ok(Err(step));
                }
                // Stale echoes of earlier attempts: keep waiting for ours.
                _ => {}
            }
        }
    }
    Ok(Ok(identity))
}

/// Opens the link, synchronises, opens the controller, sets limits, enables the motors
/// and returns the link with the robot's identity and its first SIP.
pub(super) fn establish(
    spec: &PortSpec,
    config: &DriverConfig,
) -> Result<(Box<dyn Link>, RobotIdentity, Sip), P3atError> {
    let mut link = transport::open(spec, READ_TIMEOUT)?;
    let mut reader = PacketReader::new();
    let mut failed_step = 0;
    let mut identity = None;
    for attempt in 0..config.sync_attempts {
        match sync(link.as_mut(), &mut reader, config)? {
            Ok(id) => {
                identity = Some(id);
                break;
            }
            Err(step) => {
                debug!("SYNC{step} unanswered (attempt {})", attempt + 1);
                failed_step = step;
            }
        }
    }
    let identity = identity.ok_or(P3atError::SyncFailed {
        step: failed_step,
        attempts: config.sync_attempts,
    })?;
    send(link.as_mut(), &ClientCommand::new(command::OPEN))?;
    send(link.as_mut(), &ClientCommand::new(command::PULSE))?;
    let limits = [
        ClientCommand::int(command::SETV, mmps(config.cap.max_forward_mps)),
        ClientCommand::int(command::SETRV, dps(config.cap.max_turn_dps)),
        ClientCommand::int(command::SETA, config.accel_mmps2),
        ClientCommand::int(command::SETA, -config.accel_mmps2),
        ClientCommand::int(command::SETRA, config.rot_accel_dps2),
    ];
    for cmd in &limits {
        send(link.as_mut(), cmd)?;
    }
    send(link.as_mut(), &ClientCommand::int(command::ENABLE, 1))?;
    let wait = Duration::from_secs(2);
    let deadline = Instant::now() + wait;
    loop {
        let Some(body) = read_packet(link.as_mut(), &mut reader, deadline)? else {
            return Err(P3atError::NoSip(wait));
        };
        if let Ok(sip) = Sip::parse(&body) {
            return Ok((link, identity, sip));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identity_fields_are_split_on_nul() {
        let id = parse_identity(b"\x02MyP3AT\0Pioneer\0p3at\0");
        assert_eq!(
            id,
            RobotIdentity {
                name: "MyP3AT".into(),
                class: "Pioneer".into(),
                subclass: "p3at".into()
            }
        );
        assert_eq!(parse_identity(b"\x02"), RobotIdentity::default());
    }
}
