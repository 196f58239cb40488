//! The Rerun sink (ARCHITECTURE.md, "Outputs"): a [`TrialObserver`] that records a trial to a
//! Rerun `.rrd` file, or streams it to a spawned viewer, so a run of the paper's
//! teach-and-replay (§IV) can be scrubbed frame by frame: where the robot was, what the
//! camera saw, which features voted which way (§II-D, Fig. 7) and why the milestone was
//! declared (§IV-B, Fig. 5).
//!
//! Everything is logged on the simulation's clock, never on wall time: teaching on the
//! timelines `teach_time` (simulated seconds since teaching began) and `teach_frame` (its
//! camera frame index), the replay on `replay_time` and `replay_frame`. Each phase has
//! its own pair because both start at zero: on one shared timeline the teaching robot
//! would drive beside the replaying one. In the viewer, pick the phase's timeline; the
//! scene, the waypoints and the taught path are static and show on both.
//!
//! | entity | what | when |
//! |---|---|---|
//! | `world` | view coordinates (right-handed, z up) | static |
//! | `world/scene/ground`, `world/scene/objects`, `world/scene/cylinders`, `world/scene/ramps` | the scene's planes, boxes, cylinders, ramp outlines | static |
//! | `world/waypoints` | the teacher's waypoints | static |
//! | `world/teach/robot`, `world/replay/robot` | ground-truth pose (Transform3D); children `body` (box) and `heading` (arrow) | every frame |
//! | `world/teach/path` | the path driven so far while teaching (LineStrips3D) | at each segment the teacher closes |
//! | `world/taught_path` | the whole taught ground-truth path | static, after teaching |
//! | `world/replay/path` | the replayed ground-truth path | at every milestone and at the end |
//! | `teach/camera/image`, `replay/camera/image` | the camera image (gray) | every `image_every`-th frame and at segment starts |
//! | `teach/camera/features` | the tracked features | with the image |
//! | `replay/camera/features` | tracked features, class = vote (turn left / turn right / no vote), plus those lost since the previous frame (class lost) | with the image |
//! | `replay/camera/to_milestone` | a line from each feature to its milestone-image position | with the image |
//! | `replay/camera/milestone` | the segment's milestone-image feature positions | at segment starts |
//! | `teach/segment`, `teach/features/{tracked,selected}` | scalars | every frame |
//! | `replay/votes/{n_left,n_right}`, `replay/features/{tracked,stored}`, `replay/mse_px2`, `replay/segment`, `replay/command/{turn_rate_dps,forward_mps}`, `replay/error_m` | scalars (error = distance to the taught path) | every frame |
//! | `teach/events`, `replay/events` | segments closed, milestones, acquisitions, state changes (TextLog) | when they happen |
//! | `summary` | the trial's outcome and metrics (TextDocument) | static, at the end |
//!
//! A file is written to a temporary name beside its destination and renamed into place
//! only after the Rerun encoder has finished it (its footer is checked), so an
//! interrupted run never leaves a half-written `.rrd` that looks complete.

use std::path::{Path, PathBuf};
use std::time::Duration;

use qualnav::control::Vote;
use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav::klt::Point;
use qualnav::replay::{Decision, ReplayState};
use qualnav::route::Route;
use qualnav::teach::TeachStep;
use qualnav_scenes::Scene;
use qualnav_sim::physics::{GroundTruth, P3atConfig};
use rerun::external::re_log_encoding::RRD_FOURCC;
use rerun::sink::{FileSink, GrpcSink, LogSink};
use rerun::{AsComponents, RecordingStream, RecordingStreamBuilder};

use crate::metrics::{ErrorSample, Polyline, PoseSample};
use crate::runner::{TrialObserver, TrialResult};
use crate::spec::TrialSpec;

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
}

/// Where a recording goes and how much of it.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingOptions {
    /// Write the recording to this `.rrd` file (atomically).
    pub file: Option<PathBuf>,
    /// Spawn a Rerun viewer (the `rerun` executable on PATH) and stream to it.
    pub spawn_viewer: bool,
    /// Log the camera image and its features every this many frames (always at segment
    /// starts); poses and scalars are logged every frame. At least 1.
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

/// Annotation classes of `replay/camera/features`.
const CLASS_NO_VOTE: u16 = 0;
const CLASS_LEFT: u16 = 1;
const CLASS_RIGHT: u16 = 2;
const CLASS_LOST: u16 = 3;
const CLASS_MILESTONE: u16 = 4;

/// Trajectories in the 3D view keep a point every this many metres.
const PATH_SPACING_M: f32 = 0.02;

fn class_of(vote: Vote) -> u16 {
    match vote {
        Vote::Left => CLASS_LEFT,
        Vote::Right => CLASS_RIGHT,
        Vote::None => CLASS_NO_VOTE,
    }
}

/// Image-space position for Rerun: its pixel (0, 0) covers [0, 1)², the tracker's pixel
/// centres are at integer coordinates.
fn pixel(p: Point) -> [f32; 2] {
    [p.x + 0.5, p.y + 0.5]
}

/// A growing polyline, thinned to [`PATH_SPACING_M`].
#[derive(Default)]
struct Path3 {
    points: Vec<[f32; 3]>,
}

impl Path3 {
    fn push(&mut self, p: [f32; 3]) {
        let far = self.points.last().is_none_or(|q| {
            let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() >= PATH_SPACING_M
        });
        if far {
            self.points.push(p);
        }
    }
}

/// Per-phase state.
#[derive(Default)]
struct ReplayTrack {
    segment: Option<usize>,
    state: Option<ReplayState>,
    /// Tracked feature positions of the previous frame (index, position), for "lost".
    previous: Vec<(usize, Point)>,
    path: Path3,
}

/// Records a trial (see the module docs for what and where).
pub struct Recorder {
    rec: RecordingStream,
    /// (destination, temporary file) when writing a file.
    file: Option<(PathBuf, PathBuf)>,
    image_every: u64,
    /// Milestone-image positions of each segment's stored features.
    milestones: Vec<Vec<Point>>,
    /// The taught path on the floor, for the error against it.
    taught: Option<Polyline>,
    teach_path: Path3,
    replay: ReplayTrack,
    /// The first logging error; logging goes on, `finish` reports it.
    error: Option<String>,
    finished: bool,
}

impl Recorder {
    /// Starts a recording named after the trial. With `options.spawn_viewer`, the
    /// viewer must be on PATH (else [`RecordingError::ViewerNotFound`]); with
    /// `options.file`, the file's directory must exist (else [`RecordingError::File`],
    /// and nothing is created) and a hidden temporary file is opened beside it.
    pub fn new(trial_name: &str, options: &RecordingOptions) -> Result<Recorder, RecordingError> {
        let mut sinks: Vec<Box<dyn LogSink>> = Vec::new();
        let mut file = None;
        if let Some(path) = &options.file {
            let tmp = temporary_beside(path)?;
            let sink = FileSink::new(&tmp).map_err(|e| RecordingError::File {
                path: path.clone(),
                message: e.to_string(),
            })?;
            sinks.push(Box::new(sink));
            file = Some((path.clone(), tmp));
        }
        if options.spawn_viewer {
            if viewer_on_path().is_none() {
                remove_tmp(&file);
                return Err(RecordingError::ViewerNotFound);
            }
            let spawned = rerun::spawn(&rerun::SpawnOptions::default()).map_err(|e| {
                remove_tmp(&file);
                RecordingError::Spawn(e.to_string())
            })?;
            let uri: rerun::external::re_uri::ProxyUri =
                format!("rerun+http://127.0.0.1:{}/proxy", spawned.port)
                    .parse()
                    .map_err(|e| {
                        remove_tmp(&file);
                        RecordingError::Spawn(format!("viewer address: {e}"))
                    })?;
            sinks.push(Box::new(GrpcSink::new(uri)));
        }
        if sinks.is_empty() {
            return Err(RecordingError::Stream(
                "a recording needs a file or a viewer".into(),
            ));
        }
        let rec = RecordingStreamBuilder::new("qualnav")
            .recording_name(trial_name)
            // Not switched off by RERUN=off: the user asked for this recording.
            .enabled(true)
            .set_sinks(sinks)
            .map_err(|e| {
                remove_tmp(&file);
                RecordingError::Stream(e.to_string())
            })?;
        // Simulation time only: no wall-clock `log_time` timeline, no `log_tick` (which
        // RERUN_LOG_TICK would switch on).
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        let mut recorder = Recorder {
            rec,
            file,
            image_every: u64::from(options.image_every.max(1)),
            milestones: Vec::new(),
            taught: None,
            teach_path: Path3::default(),
            replay: ReplayTrack::default(),
            error: None,
            finished: false,
        };
        recorder.log_static_setup();
        Ok(recorder)
    }

    fn check(&mut self, result: rerun::RecordingStreamResult<()>) {
        if let Err(e) = result
            && self.error.is_none()
        {
            self.error = Some(e.to_string());
        }
    }

    fn log(&mut self, path: &str, what: &impl AsComponents) {
        let r = self.rec.log(path, what);
        self.check(r);
    }

    fn log_static(&mut self, path: &str, what: &impl AsComponents) {
        let r = self.rec.log_static(path, what);
        self.check(r);
    }

    fn scalar(&mut self, path: &str, value: f64) {
        self.log(path, &rerun::Scalars::single(value));
    }

    /// Puts the following logs at this frame of `phase` (and on no other timeline).
    fn set_time(&self, phase: Phase, frame: u64, time_s: f64) {
        let (frame_timeline, time_timeline) = phase.timelines();
        self.rec.reset_time();
        self.rec
            .set_time_sequence(frame_timeline, i64::try_from(frame).unwrap_or(i64::MAX));
        self.rec.set_duration_secs(time_timeline, time_s);
    }

    fn log_static_setup(&mut self) {
        self.log_static("world", &rerun::ViewCoordinates::RIGHT_HAND_Z_UP());
        let p3at = P3atConfig::default();
        let body_height_m = (p3at.body_top_m - p3at.ground_clearance_m) as f32;
        for phase in ["teach", "replay"] {
            let color = if phase == "teach" {
                rerun::Color::from_rgb(31, 90, 200)
            } else {
                rerun::Color::from_rgb(210, 40, 40)
            };
            self.log_static(
                &format!("world/{phase}/robot/body"),
                &rerun::Boxes3D::from_centers_and_sizes(
                    [[
                        0.0,
                        0.0,
                        p3at.ground_clearance_m as f32 + 0.5 * body_height_m,
                    ]],
                    [[
                        p3at.body_length_m as f32,
                        p3at.body_width_m as f32,
                        body_height_m,
                    ]],
                )
                .with_colors([color]),
            );
            self.log_static(
                &format!("world/{phase}/robot/heading"),
                &rerun::Arrows3D::from_vectors([[0.5, 0.0, 0.0]])
                    .with_origins([[0.0, 0.0, p3at.body_top_m as f32]])
                    .with_colors([color]),
            );
        }
        let classes: [(u16, &str, rerun::Rgba32); 5] = [
            (
                CLASS_NO_VOTE,
                "no vote",
                rerun::Rgba32::from_rgb(170, 170, 170),
            ),
            (
                CLASS_LEFT,
                "turn left",
                rerun::Rgba32::from_rgb(230, 40, 40),
            ),
            (
                CLASS_RIGHT,
                "turn right",
                rerun::Rgba32::from_rgb(40, 110, 240),
            ),
            (CLASS_LOST, "lost", rerun::Rgba32::from_rgb(250, 200, 0)),
            (
                CLASS_MILESTONE,
                "milestone position",
                rerun::Rgba32::from_rgb(40, 200, 80),
            ),
        ];
        self.log_static("replay/camera", &rerun::AnnotationContext::new(classes));
    }

    fn log_image(&mut self, path: &str, image: &GrayImage) {
        let img = rerun::Image::from_l8(
            image.pixels().to_vec(),
            [image.width() as u32, image.height() as u32],
        );
        self.log(path, &img);
    }

    /// Ends the recording: logs the trial's summary, flushes, finishes the file (footer
    /// checked) and renames it into place. Returns the file written, if any.
    pub fn finish(mut self, result: &TrialResult) -> Result<Option<PathBuf>, RecordingError> {
        let m = &result.metrics;
        let [paper_max, paper_final] = result.paper.errors_text();
        let summary = format!(
            "# {}\n\n{}\n\n- outcome: **{}** ({}/{} segments, {} stops)\n- max error {:.3} m, final {:.3} m, {:.0} % of the path within 0.2 m, progress {:.0} %\n- paper: {} (max {}, final {})\n- frames: teach {}, replay {}\n- scene `{}`, camera `{}`, renderer {}\n",
            result.name,
            result.description,
            result.replay.outcome.as_str(),
            result.replay.segments_reached,
            result.replay.segments,
            result.replay.stops,
            m.max_error_m,
            m.final_error_m,
            100.0 * m.share_below_0_2_m,
            100.0 * m.progress,
            result.paper.outcome_text(),
            paper_max,
            paper_final,
            result.teach.frames,
            result.replay.frames,
            result.scene,
            result.camera,
            result.adapter,
        );
        self.log_static("summary", &rerun::TextDocument::from_markdown(summary));
        self.finished = true;
        if let Some(e) = self.error.take() {
            remove_tmp(&self.file);
            return Err(RecordingError::Log(e));
        }
        // A viewer that went away must not hang the run.
        self.rec
            .flush_with_timeout(Duration::from_secs(60))
            .map_err(|e| {
                remove_tmp(&self.file);
                RecordingError::Stream(format!("flushing: {e}"))
            })?;
        // Drops the file sink: its writer thread writes the footer and ends.
        self.rec.finalize_deferred_sinks();
        let Some((path, tmp)) = self.file.take() else {
            return Ok(None);
        };
        let done = (|| {
            check_complete(&tmp)?;
            std::fs::File::open(&tmp)
                .and_then(|f| f.sync_all())
                .map_err(|e| e.to_string())?;
            std::fs::rename(&tmp, &path).map_err(|e| e.to_string())
        })();
        match done {
            Ok(()) => Ok(Some(path)),
            Err(message) => {
                let _ = std::fs::remove_file(&tmp);
                Err(RecordingError::File { path, message })
            }
        }
    }
}

/// The hidden temporary file a recording to `path` is written to before the rename.
/// The directory must exist: a mistyped `--rerun` path is refused before the trial runs
/// rather than creating directories nobody asked for.
fn temporary_beside(path: &Path) -> Result<PathBuf, RecordingError> {
    let refuse = |message: String| RecordingError::File {
        path: path.to_path_buf(),
        message,
    };
    let name = path
        .file_name()
        .filter(|_| !path.as_os_str().to_string_lossy().ends_with('/'))
        .ok_or_else(|| refuse("not a file name (expected e.g. out/trial.rrd)".into()))?;
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    if !dir.is_dir() {
        return Err(refuse(format!(
            "directory {} does not exist (create it first)",
            dir.display()
        )));
    }
    if path.is_dir() {
        return Err(refuse("is a directory, expected a .rrd file name".into()));
    }
    Ok(dir.join(format!(
        ".{}.tmp{}",
        name.to_string_lossy(),
        std::process::id()
    )))
}

fn remove_tmp(file: &Option<(PathBuf, PathBuf)>) {
    if let Some((_, tmp)) = file {
        let _ = std::fs::remove_file(tmp);
    }
}

/// A finished `.rrd` starts with the stream header's FourCC and ends with the stream
/// footer (`RRF2` `FOOT` and the footer count, the last 12 bytes); the encoder writes
/// the footer last, so a file cut short lacks it.
pub fn check_complete(path: &Path) -> Result<(), String> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    let mut f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let len = f.metadata().map_err(|e| e.to_string())?.len();
    if len < 24 {
        return Err(format!("only {len} bytes: not a finished Rerun recording"));
    }
    let mut head = [0u8; 4];
    f.read_exact(&mut head).map_err(|e| e.to_string())?;
    let mut tail = [0u8; 12];
    f.seek(SeekFrom::End(-12)).map_err(|e| e.to_string())?;
    f.read_exact(&mut tail).map_err(|e| e.to_string())?;
    if head != RRD_FOURCC {
        return Err(format!("starts with {head:?}, not a Rerun stream header"));
    }
    if tail[0..4] != RRD_FOURCC || &tail[4..8] != b"FOOT" {
        return Err("no stream footer: the Rerun encoder did not finish the file".into());
    }
    Ok(())
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // A trial that failed part-way: its recording is incomplete, so it is not left
        // behind (the stream is dropped with `self`, which ends the writer thread).
        if !self.finished {
            self.rec.finalize_deferred_sinks();
            remove_tmp(&self.file);
        }
    }
}

fn translation(truth: &GroundTruth) -> [f32; 3] {
    let t = truth.world_from_robot.translation_m;
    [t[0] as f32, t[1] as f32, t[2] as f32]
}

fn pose(truth: &GroundTruth) -> rerun::Transform3D {
    let q = truth.world_from_robot.rotation_xyzw;
    rerun::Transform3D::from_translation_rotation(
        translation(truth),
        rerun::Quaternion::from_xyzw([q[0] as f32, q[1] as f32, q[2] as f32, q[3] as f32]),
    )
}

fn strip(points: &[[f32; 3]], color: rerun::Color, radius_m: f32) -> rerun::LineStrips3D {
    rerun::LineStrips3D::new([points.to_vec()])
        .with_colors([color])
        .with_radii([rerun::Radius::new_scene_units(radius_m)])
}

impl TrialObserver for Recorder {
    fn trial_started(&mut self, spec: &TrialSpec, scene: &Scene) {
        let tint = |t: [f32; 3]| {
            rerun::Color::from_rgb(
                (t[0].clamp(0.0, 1.0) * 255.0) as u8,
                (t[1].clamp(0.0, 1.0) * 255.0) as u8,
                (t[2].clamp(0.0, 1.0) * 255.0) as u8,
            )
        };
        let yaw = |deg: f64| {
            let h = 0.5 * deg.to_radians();
            rerun::Quaternion::from_xyzw([0.0, 0.0, h.sin() as f32, h.cos() as f32])
        };
        if !scene.planes.is_empty() {
            let planes = &scene.planes;
            self.log_static(
                "world/scene/ground",
                &rerun::Boxes3D::from_centers_and_sizes(
                    planes
                        .iter()
                        .map(|p| [p.center_m[0] as f32, p.center_m[1] as f32, p.z_m as f32]),
                    planes
                        .iter()
                        .map(|p| [p.size_m[0] as f32, p.size_m[1] as f32, 0.0]),
                )
                .with_colors(planes.iter().map(|p| tint(p.material.tint))),
            );
        }
        if !scene.boxes.is_empty() {
            let boxes = &scene.boxes;
            self.log_static(
                "world/scene/objects",
                &rerun::Boxes3D::from_centers_and_sizes(
                    boxes.iter().map(|b| {
                        let p = b.pose.position_m;
                        [p[0] as f32, p[1] as f32, (p[2] + 0.5 * b.size_m[2]) as f32]
                    }),
                    boxes
                        .iter()
                        .map(|b| [b.size_m[0] as f32, b.size_m[1] as f32, b.size_m[2] as f32]),
                )
                .with_quaternions(boxes.iter().map(|b| yaw(b.pose.yaw_deg)))
                .with_colors(boxes.iter().map(|b| tint(b.material.tint))),
            );
        }
        if !scene.cylinders.is_empty() {
            let cyl = &scene.cylinders;
            self.log_static(
                "world/scene/cylinders",
                &rerun::Cylinders3D::from_lengths_and_radii(
                    cyl.iter().map(|c| c.height_m as f32),
                    cyl.iter().map(|c| c.radius_m as f32),
                )
                .with_centers(cyl.iter().map(|c| {
                    let p = c.pose.position_m;
                    [p[0] as f32, p[1] as f32, (p[2] + 0.5 * c.height_m) as f32]
                }))
                .with_colors(cyl.iter().map(|c| tint(c.material.tint))),
            );
        }
        if !scene.ramps.is_empty() {
            // The running surface's outline: foot edge, top edge.
            let outlines: Vec<Vec<[f32; 3]>> = scene
                .ramps
                .iter()
                .map(|r| {
                    let (s, c) = r.pose.yaw_deg.to_radians().sin_cos();
                    let p = r.pose.position_m;
                    let at = |along: f64, across: f64, up: f64| {
                        [
                            (p[0] + along * c - across * s) as f32,
                            (p[1] + along * s + across * c) as f32,
                            (p[2] + up) as f32,
                        ]
                    };
                    let w = 0.5 * r.width_m;
                    vec![
                        at(0.0, -w, 0.0),
                        at(r.length_m, -w, r.rise_m),
                        at(r.length_m, w, r.rise_m),
                        at(0.0, w, 0.0),
                        at(0.0, -w, 0.0),
                    ]
                })
                .collect();
            self.log_static("world/scene/ramps", &rerun::LineStrips3D::new(outlines));
        }
        let waypoints: Vec<[f32; 3]> = spec
            .teach
            .waypoints_m
            .iter()
            .map(|w| [w[0] as f32, w[1] as f32, 0.02])
            .collect();
        self.log_static(
            "world/waypoints",
            &rerun::Points3D::new(waypoints)
                .with_radii([rerun::Radius::new_scene_units(0.05)])
                .with_colors([rerun::Color::from_rgb(120, 120, 120)]),
        );
    }

    fn teach_frame(&mut self, frame: &Frame, step: &TeachStep, truth: &GroundTruth) {
        self.set_time(Phase::Teach, step.frame_index, frame.time_s);
        self.log("world/teach/robot", &pose(truth));
        self.teach_path.push(translation(truth));
        self.scalar("teach/segment", step.segment as f64);
        self.scalar("teach/features/tracked", step.tracked as f64);
        self.scalar("teach/features/selected", step.selected as f64);
        // A segment's first frame is the previous one's milestone (§IV-A).
        let segment_start = step.closed.is_some() || step.frame_index == 0;
        if step.frame_index.is_multiple_of(self.image_every) || segment_start {
            self.log_image("teach/camera/image", &frame.image);
            self.log(
                "teach/camera/features",
                &rerun::Points2D::new(step.points.iter().map(|p| pixel(*p)))
                    .with_colors([rerun::Color::from_rgb(0, 220, 220)])
                    .with_radii([rerun::Radius::new_ui_points(3.0)]),
            );
        }
        if let Some((segment, stored)) = step.closed {
            self.log(
                "teach/events",
                &rerun::TextLog::new(format!(
                    "segment {segment} closed: {stored} features stored; segment {} starts with {} selected",
                    step.segment, step.selected
                )),
            );
            let path = strip(
                &self.teach_path.points,
                rerun::Color::from_rgb(31, 90, 200),
                0.015,
            );
            self.log("world/teach/path", &path);
        }
    }

    fn taught(&mut self, route: &Route, taught: &[PoseSample]) {
        self.milestones = route
            .segments
            .iter()
            .map(|s| s.features.iter().map(|f| f.milestone).collect())
            .collect();
        self.taught = Some(Polyline::new(
            taught.iter().map(|p| [p.x_m, p.y_m]).collect(),
        ));
        let points: Vec<[f32; 3]> = taught
            .iter()
            .map(|p| [p.x_m as f32, p.y_m as f32, p.z_m as f32])
            .collect();
        let path = strip(&points, rerun::Color::from_rgb(31, 90, 200), 0.015);
        // Static, under its own entity (static data would hide the temporal growing
        // path of `world/teach/path`): the whole route stays in view during the replay.
        self.log_static("world/taught_path", &path);
    }

    fn replay_frame(&mut self, frame: &Frame, d: &Decision, truth: &GroundTruth) {
        self.set_time(Phase::Replay, d.frame_index, frame.time_s);
        self.log("world/replay/robot", &pose(truth));
        self.replay.path.push(translation(truth));
        self.scalar("replay/votes/n_left", d.votes.n_left as f64);
        self.scalar("replay/votes/n_right", d.votes.n_right as f64);
        self.scalar("replay/features/tracked", d.tracked as f64);
        self.scalar("replay/features/stored", d.stored as f64);
        if let Some(mse) = d.mse_px2 {
            self.scalar("replay/mse_px2", f64::from(mse));
        }
        self.scalar("replay/segment", d.segment as f64);
        self.scalar("replay/command/turn_rate_dps", d.velocity.turn_rate_dps);
        self.scalar("replay/command/forward_mps", d.velocity.forward_mps);
        let t = truth.world_from_robot.translation_m;
        if let Some((error_m, _)) = self.taught.as_ref().map(|p| p.nearest([t[0], t[1]])) {
            self.scalar("replay/error_m", error_m);
        }

        let new_segment = self.replay.segment != Some(d.segment);
        if new_segment || d.acquired {
            self.replay.previous.clear();
        }
        let milestone = self
            .milestones
            .get(d.segment)
            .filter(|_| new_segment)
            .map(|points| {
                rerun::Points2D::new(points.iter().map(|p| pixel(*p)))
                    .with_class_ids([CLASS_MILESTONE])
                    .with_radii([rerun::Radius::new_ui_points(4.0)])
            });
        if let Some(milestone) = milestone {
            self.log("replay/camera/milestone", &milestone);
        }
        let lost: Vec<Point> = self
            .replay
            .previous
            .iter()
            .filter(|(i, _)| !d.features.iter().any(|f| f.index == *i))
            .map(|(_, p)| *p)
            .collect();
        if d.frame_index.is_multiple_of(self.image_every) || new_segment || d.acquired {
            self.log_image("replay/camera/image", &frame.image);
            let positions = d
                .features
                .iter()
                .map(|f| pixel(f.current))
                .chain(lost.iter().map(|p| pixel(*p)));
            let classes = d
                .features
                .iter()
                .map(|f| class_of(f.vote))
                .chain(lost.iter().map(|_| CLASS_LOST));
            let features = rerun::Points2D::new(positions)
                .with_class_ids(classes)
                .with_radii([rerun::Radius::new_ui_points(3.0)]);
            self.log("replay/camera/features", &features);
            let lines = rerun::LineStrips2D::new(
                d.features
                    .iter()
                    .map(|f| vec![pixel(f.current), pixel(f.milestone)]),
            )
            .with_class_ids(d.features.iter().map(|f| class_of(f.vote)))
            .with_radii([rerun::Radius::new_ui_points(1.0)]);
            self.log("replay/camera/to_milestone", &lines);
        }
        self.replay.previous = d.features.iter().map(|f| (f.index, f.current)).collect();

        let mut events = Vec::new();
        if let Some(m) = d.milestone {
            events.push(format!(
                "milestone of segment {} reached (MSE minimum at frame {}, confirmed at frame {})",
                m.segment, m.minimum_frame, m.detected_frame
            ));
        }
        if d.acquired {
            events.push(format!(
                "segment {}: {} of {} stored features acquired",
                d.segment, d.tracked, d.stored
            ));
        }
        if self.replay.state != Some(d.state) {
            events.push(format!("state: {}", d.state.as_str()));
        }
        for e in events {
            self.log("replay/events", &rerun::TextLog::new(e));
        }
        if d.milestone.is_some() || d.state.is_terminal() {
            let path = strip(
                &self.replay.path.points,
                rerun::Color::from_rgb(210, 40, 40),
                0.015,
            );
            self.log("world/replay/path", &path);
        }
        self.replay.segment = Some(d.segment);
        self.replay.state = Some(d.state);
    }

    fn replay_ended(&mut self, replayed: &[PoseSample], _errors: &[ErrorSample]) {
        // Where the robot came to rest after the stop (latency, deceleration): the whole
        // replayed path, at the time of its last sample.
        if let Some(last) = replayed.last() {
            let (_, time_timeline) = Phase::Replay.timelines();
            self.rec.set_duration_secs(time_timeline, last.time_s);
            let points: Vec<[f32; 3]> = replayed
                .iter()
                .map(|p| [p.x_m as f32, p.y_m as f32, p.z_m as f32])
                .collect();
            let path = strip(&points, rerun::Color::from_rgb(210, 40, 40), 0.015);
            self.log("world/replay/path", &path);
        }
    }
}
