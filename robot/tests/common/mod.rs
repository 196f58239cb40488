//! Test fixtures: a pseudo-terminal pair (the emulated robot on the master side, the
//! driver opening the slave's path like a real serial port), emulator start-up over a
//! pty or TCP loopback, and synthetic camera frames.

#![allow(dead_code)]

use std::io::{self, Read, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::{Path, PathBuf};

use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav_robot::p3at::{Emulator, EmulatorConfig};
use qualnav_robot::transport::PortSpec;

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

/// A deterministic texture: smooth blobs of many sizes, good KLT corners everywhere.
pub fn texture(width: usize, height: usize, seed: u32) -> GrayImage {
    let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    let mut rand = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state
    };
    let blobs: Vec<(f32, f32, f32, f32)> = (0..400)
        .map(|_| {
            let x = (rand() % width as u32) as f32;
            let y = (rand() % height as u32) as f32;
            let r = 3.0 + (rand() % 20) as f32;
            let v = (rand() % 200) as f32 - 100.0;
            (x, y, r, v)
        })
        .collect();
    GrayImage::from_fn(width, height, |x, y| {
        let mut v = 128.0f32;
        for &(bx, by, r, a) in &blobs {
            let d2 = (x as f32 - bx).powi(2) + (y as f32 - by).powi(2);
            if d2 < r * r * 4.0 {
                v += a * (-d2 / (r * r)).exp();
            }
        }
        v.clamp(0.0, 255.0) as u8
    })
}

/// Frames of driving straight towards a textured wall: each frame is the world image
/// magnified about its centre a little more (the expansion of forward motion).
pub fn forward_frames(count: usize, zoom_per_frame: f32) -> Vec<GrayImage> {
    let world = texture(640, 480, 7);
    (0..count)
        .map(|i| {
            let zoom = 1.0 + zoom_per_frame * i as f32;
            GrayImage::from_fn(320, 240, |x, y| {
                // Output pixel → world pixel: centre, shrink by zoom, world centre.
                let wx = 320.0 + (x as f32 - 160.0) / zoom;
                let wy = 240.0 + (y as f32 - 120.0) / zoom;
                let (x0, y0) = (wx.floor(), wy.floor());
                let (fx, fy) = (wx - x0, wy - y0);
                let px =
                    |xx: f32, yy: f32| f32::from(world.get(xx as usize, yy as usize).unwrap_or(0));
                let v = px(x0, y0) * (1.0 - fx) * (1.0 - fy)
                    + px(x0 + 1.0, y0) * fx * (1.0 - fy)
                    + px(x0, y0 + 1.0) * (1.0 - fx) * fy
                    + px(x0 + 1.0, y0 + 1.0) * fx * fy;
                v.round() as u8
            })
        })
        .collect()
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
