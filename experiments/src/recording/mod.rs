//! The Rerun sink (ARCHITECTURE.md "Outputs"): a [`TrialObserver`] that records a trial to a
//! Rerun `.rrd` file, or streams it to a spawned viewer, so a run of the paper's
//! teach-and-replay (§IV) can be scrubbed frame by frame: where the robot was, what the
//! camera saw, which features voted which way (§II-D, Fig. 7) and why the milestone was
//! declared (§IV-B, Fig. 5).
//!
//! Everything is logged on the simulation's clock, never on wall time: teaching on the
//! timelines `teach_time` (simulated seconds since teaching began) and `teach_frame` (its
//! camera frame index), the replay on `replay_time` and `replay_frame`. Each phase has
//! its own pair because both start at zero: on one shared timeline the teaching robot
//! would drive beside the replaying one. The scene, the waypoints and the taught path are
//! static and show on both. Teaching and replay meet on the replay's timelines: at each
//! segment start the replay logs the milestone image it is heading for (the segment's
//! last teaching frame, §IV-A, whose feature coordinates it compares with, §IV-B) and
//! where the teacher took it, so a replay frame is shown beside the teaching frame it
//! steers towards (`replay`). The default blueprint (`blueprint`) opens the viewer on
//! that, on `replay_frame`.
//!
//! | entity | what | when |
//! |---|---|---|
//! | `world` | view coordinates (right-handed, z up) | static |
//! | `world/scene/ground`, `world/scene/objects`, `world/scene/cylinders`, `world/scene/ramps` | the scene's planes, boxes, cylinders, ramp outlines | static |
//! | `world/waypoints` | the teacher's waypoints | static |
//! | `world/teach/robot`, `world/replay/robot` | ground-truth pose (Transform3D); children `body` (box) and `heading` (arrow) | every frame |
//! | `world/milestone/robot` | the teacher's pose at the milestone image ahead (half-transparent teach colour) | replay, at segment starts |
//! | `world/teach/path` | the path driven so far while teaching (LineStrips3D) | at each segment the teacher closes |
//! | `world/taught_path` | the whole taught ground-truth path | static, after teaching |
//! | `world/replay/path` | the replayed ground-truth path | at every milestone and at the end |
//! | `teach/camera/image`, `replay/camera/image` | the camera image (gray JPEG, [`JPEG_QUALITY`]) | every `image_every`-th frame and at segment starts |
//! | `teach/camera/features` | the tracked features | with the image |
//! | `replay/camera/features` | tracked features, class = vote (turn left / turn right / no vote), plus those lost since the previous frame (class lost) | with the image |
//! | `replay/camera/to_milestone` | a line from each feature to its milestone-image position | with the image |
//! | `replay/camera/milestone` | the segment's milestone-image feature positions | at segment starts |
//! | `replay/milestone_view/image` | the milestone image ahead (a teaching frame, JPEG) | at segment starts |
//! | `replay/milestone_view/features` | the segment's stored features at their milestone positions, class = the vote of the same feature now (or "not tracked") | with the replay image |
//! | `replay` | the feature classes' colours and names (AnnotationContext) | static |
//! | `teach/segment`, `teach/features/{tracked,selected}` | scalars | every frame |
//! | `replay/votes/{n_left,n_right}`, `replay/features/{tracked,stored}`, `replay/mse_px2`, `replay/segment`, `replay/command/{turn_rate_dps,forward_mps}`, `replay/error_m` | scalars (error = distance to the taught path) | every frame |
//! | `replay/milestones` | the MSE at each milestone found (Fig. 5), at the frame of its minimum | when the milestone is confirmed |
//! | `replay/y/<feature>`, `replay/y/bounds` | eq. (1)'s y of each tracked feature, by its index among the segment's stored ones (Fig. 8); the vote bounds 0 and 1 | every frame |
//! | `teach/events`, `replay/events` | segments closed, milestones, acquisitions, state changes (TextLog) | when they happen |
//! | `summary` | the trial's outcome and metrics (TextDocument) | static, at the end |
//!
//! A file is written to a hidden temporary beside its destination ([`qualnav_files::Staged`])
//! and renamed into place only after the Rerun encoder has finished it (its footer is
//! checked), so an interrupted run never leaves a half-written `.rrd` that looks complete.
//!
//! - `sink`: the [`Recorder`], its sinks (file, viewer), the images' JPEG encoding and
//!   the summary at the end.
//! - `entities`: the static setup and what is logged per teaching frame.
//! - `replay`: what is logged per replay frame, and the milestone images beside it.
//! - `blueprint`: the default layout sent with every recording.
//! - `file`: the temporary file and the finished file's check ([`check_complete`]).

use std::path::{Path, PathBuf};

pub mod blueprint;
mod entities;
mod file;
mod replay;
mod sink;

pub use file::check_complete;
pub use sink::{JPEG_QUALITY, Recorder, encode_jpeg};

/// The Rerun SDK version the recordings are written with; the viewer must match.
pub const RERUN_VERSION: &str = "0.36.3";

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    #[error(
        "the Rerun viewer (`rerun`) is not on PATH; install it with `pip install rerun-sdk=={RERUN_VERSION}`"
    )]
    ViewerNotFound,
    #[error("spawning the Rerun viewer: {0}")]
    Spawn(String),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("recording stream: {0}")]
    Stream(String),
    #[error("logging to the recording: {0}")]
    Log(String),
    #[error(transparent)]
    Write(#[from] qualnav_files::WriteError),
}

/// Where a recording goes and how much of it.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingOptions {
    /// Write the recording to this `.rrd` file (atomically).
    pub file: Option<PathBuf>,
    /// Spawn a Rerun viewer (the `rerun` executable on PATH) and stream to it.
    pub spawn_viewer: bool,
    /// Log the camera images and features every this many frames (always at segment
    /// starts); poses and scalars are logged every frame. At least 1 (the default:
    /// every frame).
    pub image_every: u32,
}

impl Default for RecordingOptions {
    fn default() -> Self {
        Self {
            file: None,
            spawn_viewer: false,
            image_every: 1,
        }
    }
}

/// Checks, before a trial runs, what [`Recorder::new`] would refuse: a viewer to spawn
/// that is not on PATH, a file whose directory does not exist or cannot take it. Creates
/// nothing that outlives the call, so a refused run leaves no files behind.
pub fn check_options(options: &RecordingOptions) -> Result<(), RecordingError> {
    if options.spawn_viewer && viewer_on_path().is_none() {
        return Err(RecordingError::ViewerNotFound);
    }
    if let Some(path) = &options.file {
        // Opening the temporary file and dropping it is the check that cannot disagree
        // with the real opening later.
        drop(file::begin(path)?);
    }
    Ok(())
}

/// The `rerun` executable on PATH, if there is one.
pub fn viewer_on_path() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|dir| dir.join("rerun"))
        .find(|p| is_executable(p))
}

fn is_executable(p: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        p.metadata()
            .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    }
    #[cfg(not(unix))]
    {
        p.is_file()
    }
}

/// The two phases of a trial, each on its own pair of timelines.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Phase {
    Teach,
    Replay,
}

impl Phase {
    /// (frame index timeline, simulated-time timeline).
    pub fn timelines(self) -> (&'static str, &'static str) {
        match self {
            Phase::Teach => ("teach_frame", "teach_time"),
            Phase::Replay => ("replay_frame", "replay_time"),
        }
    }
}
