//! Shared by the offline navigator commands (`teach`, `replay`, `route`): reading a
//! directory of recorded frames. `nav` itself does no I/O; outputs are written with
//! `qualnav_files`.

use anyhow::{Context, Result, bail};
use clap::Args as ClapArgs;
use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use std::path::{Path, PathBuf};

/// Image files in `dir` (PNG, JPEG; by extension, case-insensitive), sorted by name.
/// Other files are skipped; an empty result is an error.
pub fn list_frames(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read the frames directory {}", dir.display()))?;
    let mut files = Vec::new();
    let mut skipped = 0usize;
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
        let path = entry.path();
        let is_image = path
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg"));
        if is_image && path.is_file() {
            files.push(path);
        } else {
            skipped += 1;
        }
    }
    files.sort();
    if files.is_empty() {
        bail!(
            "no frames in {}: expected PNG or JPEG files (.png, .jpg, .jpeg), found none",
            dir.display()
        );
    }
    if skipped > 0 {
        log::info!(
            "{}: skipped {skipped} entries that are not PNG/JPEG files",
            dir.display()
        );
    }
    Ok(files)
}

/// Decodes an image file as 8-bit gray (colour is converted).
pub fn load_gray(path: &Path) -> Result<GrayImage> {
    let image = image::open(path)
        .with_context(|| format!("cannot decode frame {} as PNG/JPEG", path.display()))?
        .to_luma8();
    let (w, h) = (image.width() as usize, image.height() as usize);
    GrayImage::new(w, h, image.into_raw())
        .with_context(|| format!("frame {} has no pixels", path.display()))
}

/// The recorded frames of `dir`, timestamped at `fps`, decoded one at a time.
pub struct FrameDir {
    files: Vec<PathBuf>,
    fps: f64,
    next: usize,
    size: Option<(usize, usize)>,
}

impl FrameDir {
    pub fn open(dir: &Path, fps: f64) -> Result<Self> {
        if !(fps.is_finite() && fps > 0.0) {
            bail!("--fps must be a positive number of frames per second, got {fps}");
        }
        Ok(Self {
            files: list_frames(dir)?,
            fps,
            next: 0,
            size: None,
        })
    }

    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// File of frame `i`.
    pub fn file(&self, i: usize) -> &Path {
        &self.files[i]
    }

    /// The next frame (time = index / fps), or `None` at the end. Every frame must have
    /// the first one's size.
    pub fn next_frame(&mut self) -> Result<Option<Frame>> {
        let Some(path) = self.files.get(self.next) else {
            return Ok(None);
        };
        let image = load_gray(path)?;
        let size = (image.width(), image.height());
        match self.size {
            None => self.size = Some(size),
            Some(first) if first != size => bail!(
                "frame {} is {}×{}, but the first frame ({}) is {}×{}: all frames must have one size",
                path.display(),
                size.0,
                size.1,
                self.files[0].display(),
                first.0,
                first.1
            ),
            Some(_) => {}
        }
        let frame = Frame {
            time_s: self.next as f64 / self.fps,
            image,
        };
        self.next += 1;
        Ok(Some(frame))
    }
}

/// `--frames DIR --fps FPS`: the recorded run an offline command reads. Each command says
/// which run in the help of `--frames` (`#[command(mut_args(frames_help(...)))]`).
#[derive(ClapArgs, Debug)]
pub struct FramesArgs {
    /// Directory of the run's frames (PNG/JPEG, name order).
    #[arg(long, value_name = "DIR")]
    #[cfg_attr(not(feature = "robot"), arg(required = true))]
    #[cfg_attr(
        feature = "robot",
        arg(required_unless_present = "port", conflicts_with = "port")
    )]
    frames: Option<PathBuf>,
    /// Frame rate of the recording, frames per second.
    #[arg(long, default_value_t = 15.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    fps: f64,
}

/// Sets the help of `--frames` and leaves every other argument, and the order of all,
/// as they are (`Command::mut_arg` would move `--frames` to the end of the usage line).
pub fn frames_help(help: &'static str) -> impl FnMut(clap::Arg) -> clap::Arg {
    move |arg| {
        if arg.get_id() == "frames" {
            arg.help(help)
        } else {
            arg
        }
    }
}

impl FramesArgs {
    /// The frames directory; only the robot (`--robot`) does without one.
    pub fn dir(&self) -> Result<&Path> {
        self.frames.as_deref().context("--frames DIR is required")
    }

    /// The directory's frames, timestamped at `--fps`.
    pub fn open(&self) -> Result<FrameDir> {
        FrameDir::open(self.dir()?, self.fps)
    }
}
