//! Cameras for the real robot: a V4L2 webcam or a directory of recorded frames. Wherever
//! the CLI takes `--camera`, it accepts either (`/dev/video0` or `frames/`).

pub mod convert;
pub mod recorded;
pub mod v4l2;

use std::path::{Path, PathBuf};

use qualnav::drive::Camera;
use thiserror::Error;

pub use recorded::{FrameSaver, Pacing, RecordedCamera, RecordedError};
pub use v4l2::{V4l2Camera, V4l2Config, V4l2Error};

use crate::clock::WallClock;

/// What `--camera` named.
#[derive(Clone, Debug, PartialEq)]
pub enum CameraSpec {
    /// A V4L2 device node.
    Device(PathBuf),
    /// A directory of frames, played at `fps`.
    Frames { dir: PathBuf, fps: f64 },
}

#[derive(Debug, Error)]
pub enum CameraError {
    #[error(transparent)]
    V4l2(#[from] V4l2Error),
    #[error(transparent)]
    Recorded(#[from] RecordedError),
    #[error(
        "--camera {0}: neither a directory of frames nor a video device (expected e.g. \
         /dev/video0 or a folder of PNG/JPEG images)"
    )]
    Unknown(PathBuf),
}

impl CameraSpec {
    /// Classifies a `--camera` argument: an existing directory is a recording; anything
    /// under /dev (or any other existing non-directory) is a device.
    pub fn parse(arg: &Path, fps: f64) -> Result<CameraSpec, CameraError> {
        if arg.is_dir() {
            return Ok(CameraSpec::Frames {
                dir: arg.to_path_buf(),
                fps,
            });
        }
        if arg.starts_with("/dev") || arg.exists() {
            return Ok(CameraSpec::Device(arg.to_path_buf()));
        }
        Err(CameraError::Unknown(arg.to_path_buf()))
    }

    /// Opens the camera delivering `width`×`height` gray frames; recorded frames play in
    /// real time on `clock`, as a webcam would.
    pub fn open(
        &self,
        width: usize,
        height: usize,
        clock: WallClock,
    ) -> Result<Box<dyn Camera>, CameraError> {
        Ok(match self {
            CameraSpec::Device(path) => Box::new(V4l2Camera::open(
                path,
                V4l2Config {
                    width,
                    height,
                    ..V4l2Config::default()
                },
                clock,
            )?),
            CameraSpec::Frames { dir, fps } => Box::new(RecordedCamera::open(
                dir,
                *fps,
                width,
                height,
                Pacing::RealTime(clock),
            )?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_argument_is_classified() {
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(
            CameraSpec::parse(dir.path(), 15.0).unwrap(),
            CameraSpec::Frames {
                dir: dir.path().to_path_buf(),
                fps: 15.0
            }
        );
        assert_eq!(
            CameraSpec::parse(Path::new("/dev/video7"), 15.0).unwrap(),
            CameraSpec::Device("/dev/video7".into())
        );
        assert!(matches!(
            CameraSpec::parse(&dir.path().join("missing"), 15.0),
            Err(CameraError::Unknown(_))
        ));
    }
}
