//! Test fixtures: a pseudo-terminal pair (the emulated robot on the master side, the
//! driver opening the slave's path like a real serial port), emulator start-up over a
//! pty or TCP loopback, and synthetic camera frames.

#![allow(dead_code)]

mod frames;
// Each test binary uses its own subset of the fixtures.
#[allow(unused_imports)]
pub use frames::forward_frames;

use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::time::Duration;

use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav_robot::p3at::packet::{ClientCommand, command};
use qualnav_robot::p3at::sip::RobotParams;
use qualnav_robot::p3at::{DriverConfig, Emulator, EmulatorConfig, EmulatorState};
use qualnav_robot::transport::PortSpec;

/// How long a test waits for an event before calling it missing. Tests wait on the
/// event itself (a condition on the emulator's or the driver's state), never on the
/// clock, so only a failing run ever waits this long: it is generous enough for a
/// heavily loaded machine without slowing any passing run.
pub const PATIENCE: Duration = Duration::from_secs(20);

/// The driver's settings for tests whose subject is not one of its own time limits: the
/// handshake's echo wait, the SIP silence that means a lost link, and the close's wait
/// for rest are all [`PATIENCE`]. Each wait ends as soon as its event comes, so a passing
/// run is unchanged; only a loaded machine that delays the emulated robot's answers can
/// no longer trip them, as it could the protocol's real values (0.5 s, 1 s, 0.6 s).
pub fn patient_driver() -> DriverConfig {
    DriverConfig {
        sync_timeout: PATIENCE,
        link_timeout: PATIENCE,
        stop_wait: PATIENCE,
        ..DriverConfig::default()
    }
}

/// Below this a wheel speed reads 0 in a SIP: the SIP carries wheel speeds as integers
/// of `vel_conv` (1 mm/s on the P3-AT), rounded. A client that waits for the SIP to show
/// the wheels at rest, as the driver's close does, can know rest only to this precision.
pub const SIP_REST_MMPS: f64 = 0.5 * RobotParams::P3AT.vel_conv;

/// The client left the robot safe. Waits (up to [`PATIENCE`]) for the CLOSE and for the
/// robot to be at rest, then checks: no velocity and none commanded (exactly zero: the
/// emulator's motion model keeps running after the link closes, so a robot that was
/// told to stop always gets there), motors disabled, connection closed, and the
/// client's last words the close sequence — zero velocity and STOP, then ENABLE 0 once
/// the wheels were at rest as far as the SIPs can show, then CLOSE.
pub fn assert_left_safe(emulator: &Emulator) -> EmulatorState {
    let (state, settled) = emulator.wait_for(PATIENCE, |s| s.closes >= 1 && !s.open && s.stopped());
    assert!(settled, "robot not left closed and at rest: {state:?}");
    assert!(state.stopped(), "robot still moving: {state:?}");
    assert!(!state.motors_enabled, "motors left enabled");
    assert!(!state.open, "connection left open");
    let n = state.commands.len();
    assert!(n >= 2, "{state:?}");
    assert_eq!(
        state.commands[n - 1].command,
        ClientCommand::new(command::CLOSE)
    );
    let disable = &state.commands[n - 2];
    assert_eq!(disable.command, ClientCommand::int(command::ENABLE, 0));
    // Before disabling, the motion was commanded to zero ...
    let stop_at = state
        .commands
        .iter()
        .rposition(|c| c.command == ClientCommand::new(command::STOP))
        .expect("STOP sent");
    let vel0_at = state
        .commands
        .iter()
        .rposition(|c| c.command == ClientCommand::int(command::VEL, 0))
        .expect("VEL 0 sent");
    assert!(vel0_at < n - 2 && stop_at < n - 2, "{state:?}");
    // ... and the robot had come to rest: disabling the motors of a moving robot would
    // let it coast.
    let (left, right) = disable.wheels_mmps;
    assert!(
        left.abs() < SIP_REST_MMPS && right.abs() < SIP_REST_MMPS,
        "motors disabled with the wheels at {left} / {right} mm/s"
    );
    state
}

/// The master side of a pty, reading with a short timeout like a serial port.
pub struct PtyMaster {
    fd: OwnedFd,
}

impl Read for PtyMaster {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let mut pfd = libc::pollfd {
            fd: self.fd.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, count 1.
        let r = unsafe { libc::poll(&mut pfd, 1, 5) };
        if r < 0 {
            return Err(io::Error::last_os_error());
        }
        if r == 0 {
            return Err(io::ErrorKind::TimedOut.into());
        }
        // SAFETY: buf is valid for buf.len() bytes.
        let n = unsafe { libc::read(self.fd.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            // EIO: no slave is open right now (between driver sessions); not an end.
            if e.raw_os_error() == Some(libc::EIO) {
                std::thread::sleep(std::time::Duration::from_millis(5));
                return Err(io::ErrorKind::TimedOut.into());
            }
            return Err(e);
        }
        Ok(n as usize)
    }
}

impl Write for PtyMaster {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        // SAFETY: buf is valid for buf.len() bytes.
        let n = unsafe { libc::write(self.fd.as_raw_fd(), buf.as_ptr().cast(), buf.len()) };
        if n < 0 {
            return Err(io::Error::last_os_error());
        }
        Ok(n as usize)
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// A pty pair: the master, the slave's path, and a slave descriptor the test keeps open
/// so that the master never reads EOF between driver sessions.
pub fn pty_pair() -> (PtyMaster, PathBuf, OwnedFd) {
    let mut master: libc::c_int = -1;
    let mut slave: libc::c_int = -1;
    // SAFETY: out-pointers are valid; name/termios/winsize may be null.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(r, 0, "openpty: {}", io::Error::last_os_error());
    // SAFETY: openpty returned two fresh descriptors that we now own.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };
    // Raw mode at once, so nothing is echoed or line-edited before the driver opens it.
    // SAFETY: termios is plain data filled by tcgetattr.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(slave.as_raw_fd(), &mut t), 0);
        libc::cfmakeraw(&mut t);
        assert_eq!(libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &t), 0);
    }
    let mut name = [0 as libc::c_char; 128];
    // SAFETY: buffer and its length are valid.
    let r = unsafe { libc::ttyname_r(slave.as_raw_fd(), name.as_mut_ptr(), name.len()) };
    assert_eq!(r, 0, "ttyname_r failed");
    // SAFETY: ttyname_r wrote a NUL-terminated string.
    let path = unsafe { std::ffi::CStr::from_ptr(name.as_ptr()) }
        .to_string_lossy()
        .into_owned();
    (PtyMaster { fd: master }, PathBuf::from(path), slave)
}

/// Where an emulated robot is reached, kept alive with it.
pub struct Rig {
    pub emulator: Emulator,
    pub spec: PortSpec,
    _slave: Option<OwnedFd>,
}

pub fn pty_rig(config: EmulatorConfig) -> Rig {
    let (master, path, slave) = pty_pair();
    let emulator = Emulator::on_link(Box::new(master), config);
    Rig {
        emulator,
        spec: PortSpec::parse(path.to_str().unwrap(), 9600).unwrap(),
        _slave: Some(slave),
    }
}

pub fn tcp_rig(config: EmulatorConfig) -> Rig {
    let (emulator, addr) = Emulator::listen_tcp("127.0.0.1:0", config).unwrap();
    Rig {
        emulator,
        spec: PortSpec::parse(&format!("tcp:127.0.0.1:{}", addr.port()), 9600).unwrap(),
        _slave: None,
    }
}

/// Writes frames as PNGs into `dir` (frame_000000.png ...).
pub fn write_frames(dir: &Path, frames: &[GrayImage]) {
    let mut saver = qualnav_robot::camera::FrameSaver::create(dir).unwrap();
    for image in frames {
        saver
            .save(&Frame {
                time_s: 0.0,
                image: image.clone(),
            })
            .unwrap();
    }
}
