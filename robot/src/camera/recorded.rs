//! Recorded frames as a camera: a directory of images (PNG, JPEG, PGM ...) played in file
//! name order at a fixed rate, for running the robot's loops without a webcam; and the
//! [`FrameSaver`] that writes such a directory while teaching (`--save-frames`).

use std::path::{Path, PathBuf};
use std::time::Duration;

use qualnav::drive::{BodyError, Camera, Clock, Frame};
use qualnav::image::GrayImage;
use thiserror::Error;

use super::convert;
use crate::clock::WallClock;

#[derive(Debug, Error)]
pub enum RecordedError {
    #[error("frames directory {path}: {source}")]
    Dir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("frames directory {0} has no image files (.png, .jpg, .jpeg, .pgm, .bmp)")]
    Empty(PathBuf),
    #[error("frame rate must be positive and finite, got {0}")]
    BadFps(f64),
    #[error("frame {path}: {reason}")]
    Frame { path: PathBuf, reason: String },
    #[error("cannot save frame {path}: {source}")]
    Save {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The encoded frame could not be written (the message names the path).
    #[error("cannot save frame: {0}")]
    Write(#[from] qualnav_files::WriteError),
}

/// How recorded frames are timed.
#[derive(Clone, Copy, Debug)]
pub enum Pacing {
    /// As fast as they are asked for, stamped `index / fps` (offline runs).
    Stamped,
    /// Delivered in real time at `fps` and stamped with the wall clock, so a base
    /// moves for as long as the recording lasts (driving the emulated robot).
    RealTime(WallClock),
}

const EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "pgm", "bmp", "tif"];

/// The image files of `dir`, sorted by name.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>, RecordedError> {
    let entries = std::fs::read_dir(dir).map_err(|source| RecordedError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| RecordedError::Dir {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = entry.path();
        let is_image = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()));
        if is_image && path.is_file() {
            files.push(path);
        }
    }
    if files.is_empty() {
        return Err(RecordedError::Empty(dir.to_path_buf()));
    }
    files.sort();
    Ok(files)
}

/// Loads one image file as gray at `width`×`height`.
pub fn load_gray(path: &Path, width: usize, height: usize) -> Result<GrayImage, RecordedError> {
    let img = image::open(path)
        .map_err(|e| RecordedError::Frame {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?
        .to_luma8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let gray = GrayImage::new(w, h, img.into_raw()).map_err(|e| RecordedError::Frame {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(convert::resize_gray(&gray, width, height))
}

/// A directory of frames played as a camera. Files are read one at a time as they are
/// needed; a file that will not decode is an error naming it.
pub struct RecordedCamera {
    files: Vec<PathBuf>,
    next: usize,
    fps: f64,
    width: usize,
    height: usize,
    pacing: Pacing,
    start_s: Option<f64>,
}

impl RecordedCamera {
    pub fn open(
        dir: &Path,
        fps: f64,
        width: usize,
        height: usize,
        pacing: Pacing,
    ) -> Result<Self, RecordedError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(RecordedError::BadFps(fps));
        }
        Ok(Self {
            files: list_frames(dir)?,
            next: 0,
            fps,
            width,
            height,
            pacing,
            start_s: None,
        })
    }

    /// Number of frames in the recording.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

impl Camera for RecordedCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        let Some(path) = self.files.get(self.next) else {
            return Ok(None);
        };
        let image = load_gray(path, self.width, self.height)?;
        let index = self.next as f64;
        self.next += 1;
        let time_s = match self.pacing {
            Pacing::Stamped => index / self.fps,
            Pacing::RealTime(clock) => {
                let start = *self.start_s.get_or_insert_with(|| clock.now_s());
                let due = start + index / self.fps;
                let wait = due - clock.now_s();
                if wait > 0.0 {
                    std::thread::sleep(Duration::from_secs_f64(wait));
                }
                clock.now_s()
            }
        };
        Ok(Some(Frame { time_s, image }))
    }
}

/// Writes frames as numbered PNGs (`frame_000000.png` ...) so that a taught run can be
/// replayed offline. Each file goes through [`qualnav_files::write_atomic`], so an
/// interrupted run never leaves a truncated image with a final name, and a frame path
/// that is something other than a regular file is refused rather than replaced.
pub struct FrameSaver {
    dir: PathBuf,
    count: u64,
}

impl FrameSaver {
    /// Creates `dir` if needed. An existing directory that already holds frames is
    /// refused, so two runs never interleave.
    pub fn create(dir: &Path) -> Result<Self, RecordedError> {
        std::fs::create_dir_all(dir).map_err(|source| RecordedError::Dir {
            path: dir.to_path_buf(),
            source,
        })?;
        if list_frames(dir).is_ok() {
            return Err(RecordedError::Dir {
                path: dir.to_path_buf(),
                source: std::io::Error::new(
                    std::io::ErrorKind::AlreadyExists,
                    "already holds frames; choose an empty directory",
                ),
            });
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            count: 0,
        })
    }

    /// Saves one frame; returns its path.
    pub fn save(&mut self, frame: &Frame) -> Result<PathBuf, RecordedError> {
        let name = format!("frame_{:06}.png", self.count);
        let path = self.dir.join(&name);
        let img = image::GrayImage::from_raw(
            frame.image.width() as u32,
            frame.image.height() as u32,
            frame.image.pixels().to_vec(),
        )
        .ok_or_else(|| RecordedError::Frame {
            path: path.clone(),
            reason: "pixel buffer does not match its size".into(),
        })?;
        let mut png = Vec::new();
        img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
            .map_err(|e| RecordedError::Save {
                path: path.clone(),
                source: std::io::Error::other(e),
            })?;
        qualnav_files::write_atomic(&path, &png)?;
        self.count += 1;
        Ok(path)
    }

    pub fn count(&self) -> u64 {
        self.count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(v: u8) -> Frame {
        Frame {
            time_s: 0.0,
            image: GrayImage::from_fn(320, 240, |x, y| v.wrapping_add((x ^ y) as u8)),
        }
    }

    #[test]
    fn saved_frames_play_back_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let mut saver = FrameSaver::create(dir.path()).unwrap();
        for v in [10u8, 20, 30] {
            saver.save(&frame(v)).unwrap();
        }
        assert_eq!(saver.count(), 3);
        // A second saver into the same directory is refused.
        assert!(FrameSaver::create(dir.path()).is_err());
        let mut cam = RecordedCamera::open(dir.path(), 10.0, 320, 240, Pacing::Stamped).unwrap();
        assert_eq!(cam.len(), 3);
        for (i, v) in [10u8, 20, 30].into_iter().enumerate() {
            let f = cam.next_frame().unwrap().unwrap();
            assert!((f.time_s - i as f64 / 10.0).abs() < 1e-12);
            assert_eq!(f.image.pixels(), frame(v).image.pixels());
        }
        assert!(cam.next_frame().unwrap().is_none());
    }

    #[test]
    fn saving_over_a_directory_fails_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut saver = FrameSaver::create(dir.path()).unwrap();
        let taken = dir.path().join("frame_000000.png");
        std::fs::create_dir(&taken).unwrap();
        let err = saver.save(&frame(10)).unwrap_err();
        assert!(
            matches!(
                err,
                RecordedError::Write(qualnav_files::WriteError::NotRegular { .. })
            ),
            "{err:?}"
        );
        let message = err.to_string();
        assert!(message.contains("frame_000000.png"), "{message}");
        assert!(message.contains("a directory"), "{message}");
        assert_eq!(saver.count(), 0);
        // The directory is untouched and nothing else was left beside it.
        assert!(taken.is_dir());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from("frame_000000.png")]);
    }

    #[test]
    fn real_time_pacing_waits_between_frames() {
        let dir = tempfile::tempdir().unwrap();
        let mut saver = FrameSaver::create(dir.path()).unwrap();
        for v in 0..4 {
            saver.save(&frame(v)).unwrap();
        }
        let clock = WallClock::new();
        let mut cam =
            RecordedCamera::open(dir.path(), 20.0, 160, 120, Pacing::RealTime(clock)).unwrap();
        // Frame i is never delivered before i/20 s after the first was asked for (a
        // loaded machine may deliver it later, never earlier).
        let asked_s = clock.now_s();
        let mut stamps = Vec::new();
        while let Some(f) = cam.next_frame().unwrap() {
            assert_eq!((f.image.width(), f.image.height()), (160, 120));
            stamps.push(f.time_s);
        }
        assert_eq!(stamps.len(), 4);
        for (i, t) in stamps.iter().enumerate() {
            assert!(*t >= asked_s + i as f64 / 20.0, "frame {i} at {t}");
        }
        assert!(stamps.is_sorted(), "{stamps:?}");
    }

    #[test]
    fn bad_inputs_are_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            RecordedCamera::open(dir.path(), 10.0, 320, 240, Pacing::Stamped),
            Err(RecordedError::Empty(_))
        ));
        std::fs::write(dir.path().join("broken.png"), b"not a png").unwrap();
        let mut cam = RecordedCamera::open(dir.path(), 10.0, 320, 240, Pacing::Stamped).unwrap();
        let err = cam.next_frame().unwrap_err().to_string();
        assert!(err.contains("broken.png"), "{err}");
        assert!(matches!(
            RecordedCamera::open(dir.path(), 0.0, 320, 240, Pacing::Stamped),
            Err(RecordedError::BadFps(_))
        ));
        let missing = dir.path().join("nope");
        let err = RecordedCamera::open(&missing, 10.0, 320, 240, Pacing::Stamped)
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("nope"), "{err}");
    }
}
