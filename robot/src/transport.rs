//! The byte links a Pioneer is reached over: a serial port (the robot's own HOST port, or
//! a USB–serial adapter) or TCP (a Pioneer simulator such as MobileSim/AMRISim, which
//! listens on port 8101, or a serial-to-network bridge).
//!
//! A port is named on the command line as a device path (`/dev/ttyUSB0`) or as
//! `tcp:HOST:PORT` (`tcp:HOST` means port 8101).

use std::fmt;
use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::str::FromStr;
use std::time::Duration;

use thiserror::Error;

/// The TCP port Pioneer simulators (MobileSim, AMRISim) listen on.
pub const DEFAULT_TCP_PORT: u16 = 8101;
/// ARCOS's serial speed out of the box.
pub const DEFAULT_BAUD: u32 = 9600;
/// Speeds ARCOS's HOST port can be configured for (HostBaud in ARCOScf).
pub const SUPPORTED_BAUDS: [u32; 5] = [9600, 19200, 38400, 57600, 115200];

/// Where the robot is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PortSpec {
    /// A serial device and its speed.
    Serial { path: String, baud: u32 },
    /// A TCP endpoint.
    Tcp { host: String, port: u16 },
}

#[derive(Debug, Error)]
pub enum TransportError {
    #[error("empty robot port: expected a serial device such as /dev/ttyUSB0 or tcp:HOST:PORT")]
    EmptySpec,
    #[error("robot port '{spec}': {reason}")]
    BadSpec { spec: String, reason: String },
    #[error("unsupported baud rate {0}: ARCOS supports 9600, 19200, 38400, 57600 or 115200")]
    BadBaud(u32),
    #[error("cannot open serial port {path} at {baud} baud: {source}")]
    Serial {
        path: String,
        baud: u32,
        #[source]
        source: serialport::Error,
    },
    #[error("cannot connect to {host}:{port}: {source}")]
    Tcp {
        host: String,
        port: u16,
        #[source]
        source: io::Error,
    },
}

impl PortSpec {
    /// Parses a port name; `baud` applies to serial ports only.
    pub fn parse(spec: &str, baud: u32) -> Result<PortSpec, TransportError> {
        let spec = spec.trim();
        if spec.is_empty() {
            return Err(TransportError::EmptySpec);
        }
        if let Some(rest) = spec.strip_prefix("tcp:") {
            let bad = |reason: &str| TransportError::BadSpec {
                spec: spec.to_string(),
                reason: reason.to_string(),
            };
            // Bracketed IPv6 literals keep their colons: tcp:[::1]:8101.
            let (host, port) = if let Some(v6) = rest.strip_prefix('[') {
                let (host, after) = v6.split_once(']').ok_or_else(|| bad("missing ']'"))?;
                match after.strip_prefix(':') {
                    Some(port) => (host, Some(port)),
                    None if after.is_empty() => (host, None),
                    None => return Err(bad("expected ':PORT' after ']'")),
                }
            } else {
                match rest.rsplit_once(':') {
                    Some((host, port)) => (host, Some(port)),
                    None => (rest, None),
                }
            };
            if host.is_empty() {
                return Err(bad("missing host; expected tcp:HOST:PORT"));
            }
            let port = match port {
                None => DEFAULT_TCP_PORT,
                Some(p) => p
                    .parse::<u16>()
                    .ok()
                    .filter(|p| *p != 0)
                    .ok_or_else(|| bad("port must be a number from 1 to 65535"))?,
            };
            return Ok(PortSpec::Tcp {
                host: host.to_string(),
                port,
            });
        }
        if !SUPPORTED_BAUDS.contains(&baud) {
            return Err(TransportError::BadBaud(baud));
        }
        Ok(PortSpec::Serial {
            path: spec.to_string(),
            baud,
        })
    }
}

impl FromStr for PortSpec {
    type Err = TransportError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PortSpec::parse(s, DEFAULT_BAUD)
    }
}

impl fmt::Display for PortSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PortSpec::Serial { path, baud } => write!(f, "{path} at {baud} baud"),
            PortSpec::Tcp { host, port } => write!(f, "tcp:{host}:{port}"),
        }
    }
}

/// An open byte link. Reads return within the timeout given to [`open`]; a timeout shows
/// as `ErrorKind::TimedOut` or `WouldBlock`, which callers treat as "nothing yet".
pub trait Link: Read + Write + Send {}

impl<T: Read + Write + Send> Link for T {}

/// Whether a read error only means that nothing arrived within the timeout.
pub fn is_timeout(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted
    )
}

/// Opens the link with the given read timeout.
pub fn open(spec: &PortSpec, read_timeout: Duration) -> Result<Box<dyn Link>, TransportError> {
    match spec {
        PortSpec::Serial { path, baud } => {
            // 8N1, no flow control: the Pioneer HOST port's settings.
            let port = serialport::new(path, *baud)
                .data_bits(serialport::DataBits::Eight)
                .parity(serialport::Parity::None)
                .stop_bits(serialport::StopBits::One)
                .flow_control(serialport::FlowControl::None)
                .timeout(read_timeout)
                .open()
                .map_err(|source| TransportError::Serial {
                    path: path.clone(),
                    baud: *baud,
                    source,
                })?;
            Ok(Box::new(port))
        }
        PortSpec::Tcp { host, port } => {
            let tcp_err = |source| TransportError::Tcp {
                host: host.clone(),
                port: *port,
                source,
            };
            let addrs: Vec<_> = (host.as_str(), *port)
                .to_socket_addrs()
                .map_err(tcp_err)?
                .collect();
            let mut last = io::Error::new(io::ErrorKind::NotFound, "host has no address");
            for addr in addrs {
                match TcpStream::connect_timeout(&addr, Duration::from_secs(3)) {
                    Ok(stream) => {
                        stream.set_nodelay(true).map_err(tcp_err)?;
                        stream
                            .set_read_timeout(Some(read_timeout))
                            .map_err(tcp_err)?;
                        stream
                            .set_write_timeout(Some(Duration::from_secs(1)))
                            .map_err(tcp_err)?;
                        return Ok(Box::new(stream));
                    }
                    Err(e) => last = e,
                }
            }
            Err(tcp_err(last))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_port_names() {
        assert_eq!(
            PortSpec::parse("/dev/ttyUSB0", 9600).unwrap(),
            PortSpec::Serial {
                path: "/dev/ttyUSB0".into(),
                baud: 9600
            }
        );
        assert_eq!(
            PortSpec::parse("tcp:localhost:8102", 9600).unwrap(),
            PortSpec::Tcp {
                host: "localhost".into(),
                port: 8102
            }
        );
        assert_eq!(
            "tcp:sim.local".parse::<PortSpec>().unwrap(),
            PortSpec::Tcp {
                host: "sim.local".into(),
                port: DEFAULT_TCP_PORT
            }
        );
        assert_eq!(
            PortSpec::parse("tcp:[::1]:9000", 9600).unwrap(),
            PortSpec::Tcp {
                host: "::1".into(),
                port: 9000
            }
        );
        assert!(PortSpec::parse("/dev/ttyS0", 115_200).is_ok());
        assert!(matches!(
            PortSpec::parse("/dev/ttyS0", 12345),
            Err(TransportError::BadBaud(12345))
        ));
        for bad in [
            "",
            "tcp:",
            "tcp::80",
            "tcp:host:0",
            "tcp:host:x",
            "tcp:[::1",
        ] {
            assert!(PortSpec::parse(bad, 9600).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn missing_serial_device_is_a_clear_error() {
        let spec = PortSpec::parse("/dev/qualnav-no-such-port", 9600).unwrap();
        let err = open(&spec, Duration::from_millis(10)).err().unwrap();
        let text = err.to_string();
        assert!(text.contains("/dev/qualnav-no-such-port"), "{text}");
        assert!(text.contains("9600"), "{text}");
    }

    #[test]
    fn refused_tcp_is_a_clear_error() {
        // Bind then drop a listener to find a port nobody listens on.
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let spec = PortSpec::parse(&format!("tcp:127.0.0.1:{port}"), 9600).unwrap();
        let err = open(&spec, Duration::from_millis(10)).err().unwrap();
        assert!(
            err.to_string().contains(&format!("127.0.0.1:{port}")),
            "{err}"
        );
    }
}
