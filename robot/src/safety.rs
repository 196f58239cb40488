//! Safety for the real robot: a speed cap no command exceeds, a stop signal raised by
//! Ctrl-C (or the teleop's quit key), and a camera watchdog that turns a stalled or
//! failed camera into an error so the loop ends and the robot stops.
//!
//! The stopping itself lives where the robot is owned: [`crate::p3at::P3at`] stops,
//! disables the motors and closes on `close()` and in `Drop`, which also runs while a
//! panic unwinds; `nav::run::replay_loop` commands a stop whenever the run ends
//! (finished, navigator lost, stream ended, aborted, error). Should the whole process
//! die without unwinding, the robot's own watchdog stops it within about 2 s because
//! the driver's thread no longer feeds it.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;
use std::time::Duration;

use qualnav::drive::{BodyError, Camera, Frame, Velocity};
use thiserror::Error;

/// Caps on the commanded speed, applied to every command the driver sends.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpeedCap {
    /// Largest forward or backward speed, m/s.
    pub max_forward_mps: f64,
    /// Largest turn rate either way, °/s.
    pub max_turn_dps: f64,
}

impl Default for SpeedCap {
    /// Conservative for a first run indoors: 4× the paper's indoor teaching speed
    /// (100 mm/s, §V-A) and 5× its turn rate (4 °/s).
    fn default() -> Self {
        Self {
            max_forward_mps: 0.4,
            max_turn_dps: 20.0,
        }
    }
}

impl SpeedCap {
    /// Clamps each component to the cap (magnitude), keeping its sign.
    pub fn apply(&self, v: Velocity) -> Velocity {
        let f = self.max_forward_mps.abs();
        let t = self.max_turn_dps.abs();
        Velocity {
            forward_mps: v.forward_mps.clamp(-f, f),
            turn_rate_dps: v.turn_rate_dps.clamp(-t, t),
        }
    }
}

/// A shared "stop now" flag: raised by Ctrl-C, the teleop's quit key, or any part of
/// the program that decides the run must end.
#[derive(Clone, Debug, Default)]
pub struct StopSignal(Arc<AtomicBool>);

impl StopSignal {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn raise(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    pub fn is_raised(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
}

#[derive(Debug, Error)]
pub enum SafetyError {
    #[error("cannot install the Ctrl-C handler: {0}")]
    Handler(String),
    #[error("camera gave no frame for {0:?}")]
    CameraTimeout(Duration),
    #[error("camera failed: {0}")]
    CameraFailed(String),
}

static CTRL_C: OnceLock<StopSignal> = OnceLock::new();

/// The process-wide signal raised by Ctrl-C (SIGINT) or SIGTERM. Installed once; later
/// calls return the same signal.
pub fn ctrl_c_signal() -> Result<StopSignal, SafetyError> {
    if let Some(s) = CTRL_C.get() {
        return Ok(s.clone());
    }
    let signal = StopSignal::new();
    let handler_signal = signal.clone();
    ctrlc::set_handler(move || handler_signal.raise())
        .map_err(|e| SafetyError::Handler(e.to_string()))?;
    Ok(CTRL_C.get_or_init(|| signal).clone())
}

type CameraResult = Result<Option<Frame>, String>;

/// Runs a camera on its own thread and hands frames over with a deadline: a camera that
/// hangs (unplugged USB, a driver that stops delivering) becomes a
/// [`SafetyError::CameraTimeout`] instead of a robot driving on its last command. The
/// camera is created on that thread, so it need not be `Send`.
pub struct TimedCamera {
    frames: Receiver<CameraResult>,
    timeout: Duration,
    stop: StopSignal,
    worker_stop: Arc<AtomicBool>,
    worker: Option<JoinHandle<()>>,
    ended: bool,
}

impl TimedCamera {
    /// Starts `open()` on a new thread and waits up to `open_timeout` for it to open.
    /// Frames must then come at least every `timeout`. Once `stop` is raised the stream
    /// ends (`next_frame` returns `Ok(None)`).
    pub fn spawn<F>(
        open: F,
        open_timeout: Duration,
        timeout: Duration,
        stop: StopSignal,
    ) -> Result<TimedCamera, BodyError>
    where
        F: FnOnce() -> Result<Box<dyn Camera>, BodyError> + Send + 'static,
    {
        let (frame_tx, frames) = mpsc::sync_channel::<CameraResult>(1);
        let (open_tx, opened) = mpsc::channel::<Result<(), String>>();
        let worker_stop = Arc::new(AtomicBool::new(false));
        let thread_stop = Arc::clone(&worker_stop);
        let worker = std::thread::Builder::new()
            .name("camera".into())
            .spawn(move || {
                let mut camera = match open() {
                    Ok(c) => {
                        let _ = open_tx.send(Ok(()));
                        c
                    }
                    Err(e) => {
                        let _ = open_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                while !thread_stop.load(Ordering::SeqCst) {
                    let result = camera.next_frame().map_err(|e| e.to_string());
                    let last = !matches!(result, Ok(Some(_)));
                    if frame_tx.send(result).is_err() || last {
                        return;
                    }
                }
            })
            .map_err(|e| Box::new(SafetyError::CameraFailed(e.to_string())) as BodyError)?;
        match opened.recv_timeout(open_timeout) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = worker.join();
                return Err(e.into());
            }
            Err(_) => {
                return Err(Box::new(SafetyError::CameraTimeout(open_timeout)));
            }
        }
        Ok(TimedCamera {
            frames,
            timeout,
            stop,
            worker_stop,
            worker: Some(worker),
            ended: false,
        })
    }
}

impl Camera for TimedCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        // A requested stop ends the stream: a replay stops the robot, a teaching run
        // keeps what it has taught.
        if self.stop.is_raised() {
            self.ended = true;
            return Ok(None);
        }
        if self.ended {
            return Ok(None);
        }
        match self.frames.recv_timeout(self.timeout) {
            Ok(Ok(Some(frame))) => Ok(Some(frame)),
            Ok(Ok(None)) => {
                self.ended = true;
                Ok(None)
            }
            Ok(Err(e)) => {
                self.ended = true;
                Err(Box::new(SafetyError::CameraFailed(e)))
            }
            Err(RecvTimeoutError::Timeout) => {
                Err(Box::new(SafetyError::CameraTimeout(self.timeout)))
            }
            Err(RecvTimeoutError::Disconnected) => {
                self.ended = true;
                Err(Box::new(SafetyError::CameraFailed(
                    "camera thread ended unexpectedly".into(),
                )))
            }
        }
    }
}

impl Drop for TimedCamera {
    fn drop(&mut self) {
        self.worker_stop.store(true, Ordering::SeqCst);
        // Drain one pending frame so a blocked send returns, then join unless the
        // camera itself is stuck (a hung device must not hang the shutdown).
        let _ = self.frames.try_recv();
        if let Some(w) = self.worker.take()
            && w.is_finished()
        {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use qualnav::image::GrayImage;

    #[test]
    fn cap_clamps_both_ways() {
        let cap = SpeedCap {
            max_forward_mps: 0.3,
            max_turn_dps: 10.0,
        };
        let v = cap.apply(Velocity {
            forward_mps: 2.0,
            turn_rate_dps: -45.0,
        });
        assert_eq!(
            v,
            Velocity {
                forward_mps: 0.3,
                turn_rate_dps: -10.0
            }
        );
        let small = Velocity {
            forward_mps: -0.1,
            turn_rate_dps: 4.0,
        };
        assert_eq!(cap.apply(small), small);
    }

    struct Slow {
        delays_ms: Vec<u64>,
    }

    impl Camera for Slow {
        fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
            let Some(ms) = self.delays_ms.pop() else {
                return Err("sensor unplugged".into());
            };
            std::thread::sleep(Duration::from_millis(ms));
            Ok(Some(Frame {
                time_s: 0.0,
                image: GrayImage::from_fn(4, 4, |_, _| 0),
            }))
        }
    }

    /// One frame, then a read that blocks until the test lets go of the sender.
    struct Stuck {
        delivered: bool,
        hung: mpsc::Receiver<()>,
    }

    impl Camera for Stuck {
        fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
            if self.delivered {
                let _ = self.hung.recv();
                return Ok(None);
            }
            self.delivered = true;
            Ok(Some(Frame {
                time_s: 0.0,
                image: GrayImage::from_fn(4, 4, |_, _| 0),
            }))
        }
    }

    #[test]
    fn a_stalled_camera_times_out() {
        let (release, hung) = mpsc::channel();
        let mut cam = TimedCamera::spawn(
            move || {
                Ok(Box::new(Stuck {
                    delivered: false,
                    hung,
                }) as Box<dyn Camera>)
            },
            Duration::from_secs(1),
            Duration::from_millis(300),
            StopSignal::new(),
        )
        .unwrap();
        assert!(cam.next_frame().unwrap().is_some());
        let err = cam.next_frame().unwrap_err().to_string();
        assert!(err.contains("no frame"), "{err}");
        drop(release);
    }

    #[test]
    fn a_failing_camera_reports_its_error_and_stop_is_honoured() {
        let mut cam = TimedCamera::spawn(
            || Ok(Box::new(Slow { delays_ms: vec![1] }) as Box<dyn Camera>),
            Duration::from_secs(1),
            Duration::from_secs(1),
            StopSignal::new(),
        )
        .unwrap();
        assert!(cam.next_frame().unwrap().is_some());
        let err = cam.next_frame().unwrap_err().to_string();
        assert!(err.contains("sensor unplugged"), "{err}");
        let stop = StopSignal::new();
        let mut cam = TimedCamera::spawn(
            || {
                Ok(Box::new(Slow {
                    delays_ms: vec![1, 1],
                }) as Box<dyn Camera>)
            },
            Duration::from_secs(1),
            Duration::from_secs(1),
            stop.clone(),
        )
        .unwrap();
        stop.raise();
        assert!(
            cam.next_frame().unwrap().is_none(),
            "a stop ends the stream"
        );
        assert!(cam.next_frame().unwrap().is_none());
        let err = TimedCamera::spawn(
            || Err("no such camera".into()),
            Duration::from_secs(1),
            Duration::from_secs(1),
            StopSignal::new(),
        )
        .err()
        .unwrap();
        assert!(err.to_string().contains("no such camera"));
    }
}
