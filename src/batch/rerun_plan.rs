//! Rerun recordings of `batch` and `run` trials (only with the `rerun` feature): what
//! `--help` says about them, where a recording goes, and running a trial into one.

use std::path::{Path, PathBuf};
#[cfg(feature = "rerun")]
use std::time::Instant;

#[cfg(feature = "rerun")]
use anyhow::Context;
#[cfg(not(feature = "rerun"))]
use anyhow::bail;
#[cfg(feature = "rerun")]
use qualnav_experiments::run_trial_on;
use qualnav_experiments::{Progress, TrialResult, TrialSpec};
use qualnav_scenes::Scene;
use qualnav_sim::render::Gpu;
use std::sync::Arc;

/// What `--help` says about Rerun recordings (with the `rerun` feature).
#[cfg(feature = "rerun")]
const RERUN_HELP: &str = "
Rerun recordings (--rerun): the whole trial on simulated time, teaching on the timelines
teach_time / teach_frame, the replay on replay_time / replay_frame. In 3D (world/...): the
scene's ground and objects, the waypoints, the ground-truth robot pose (world/teach/robot,
world/replay/robot), the taught path (world/taught_path) and the replayed path; the camera
image of each frame (teach/camera/image, replay/camera/image; gray JPEG, about 8 kB a
320x240 frame) with the features coloured by their vote (turn left red, turn right blue,
no vote gray, lost yellow), lines to their milestone-image positions and, at segment
starts, the milestone positions (green); on the replay's timelines also the milestone
image the replay is heading for (replay/milestone_view, the segment's last teaching
frame, with the same features in the same colours) and where the teacher took it
(world/milestone/robot); scalars over time: N_L, N_R (replay/votes), tracked and stored
features, MSE against the milestone (replay/mse_px2) with the milestones marked
(replay/milestones), eq. (1)'s y per feature (replay/y/<feature>), segment, command (turn
rate, forward speed) and the distance to the taught path (replay/error_m); events
(milestones, acquisitions, state changes) and the trial's summary. --rerun-every N logs
the images and features only every N-th frame (and at segment starts).
Open a recording with `rerun FILE.rrd` (the viewer: `pip install rerun-sdk==0.36.3`, the
version the recordings are written with): it opens on a layout for the replay, on
replay_frame: the 3D world, the milestone image and the replay camera side by side, and
the plots of Figs. 5 and 8.";
#[cfg(not(feature = "rerun"))]
const RERUN_HELP: &str = "
Built without the `rerun` feature: no Rerun recordings (build with `--features rerun`).";

/// The help text below the options, with what recordings hold.
pub(super) fn with_rerun_help(text: &str) -> String {
    format!("{text}\n{RERUN_HELP}")
}

/// Where a trial's Rerun recording goes (nothing without the `rerun` feature).
#[derive(Clone, Debug, Default)]
#[cfg_attr(not(feature = "rerun"), allow(dead_code))]
pub(super) struct RerunPlan {
    /// Write this file.
    pub file: Option<PathBuf>,
    /// Batch: write OUT/<trial>/recording.rrd.
    pub per_trial_file: bool,
    pub spawn: bool,
    pub every: u32,
}

impl RerunPlan {
    pub fn wanted(&self) -> bool {
        self.file.is_some() || self.per_trial_file || self.spawn
    }

    /// The options a recording is opened with; a per-trial file lies in `trial_dir`
    /// (None: before the trial's directory exists, so without it).
    #[cfg(feature = "rerun")]
    fn options(
        &self,
        trial_dir: Option<&Path>,
    ) -> qualnav_experiments::recording::RecordingOptions {
        let per_trial = trial_dir.filter(|_| self.per_trial_file);
        let file = match (&self.file, per_trial) {
            (Some(f), _) => Some(f.clone()),
            (None, Some(dir)) => Some(dir.join("recording.rrd")),
            (None, None) => None,
        };
        qualnav_experiments::recording::RecordingOptions {
            file,
            spawn_viewer: self.spawn,
            image_every: self.every,
        }
    }

    /// Refuses, before any trial runs or any results directory is made, a recording
    /// that could not be opened: a `--rerun` file in a missing directory, a
    /// `--rerun-spawn` without a viewer on PATH. Per-trial files go into directories the
    /// run makes itself, so there is nothing to check for them.
    pub fn check(&self) -> anyhow::Result<()> {
        #[cfg(feature = "rerun")]
        qualnav_experiments::recording::check_options(&self.options(None))
            .context("Rerun recording: nothing was run")?;
        Ok(())
    }
}

/// Runs the trial with a Rerun recording; returns the result and the file written.
#[cfg(feature = "rerun")]
pub(super) fn record_trial(
    gpu: &Arc<Gpu>,
    spec: &TrialSpec,
    scene: &Scene,
    quick: bool,
    dir: &Path,
    plan: &RerunPlan,
    progress: &mut dyn FnMut(&Progress),
) -> anyhow::Result<(TrialResult, Option<PathBuf>)> {
    use qualnav_experiments::recording::Recorder;
    if plan.per_trial_file {
        // Through qualnav-files: `dir` may be a staging directory a Ctrl-C just removed.
        qualnav_files::create_dir_all(dir)?;
    }
    let options = plan.options(Some(dir));
    let file = options.file.clone();
    let mut recorder = Recorder::new(&spec.name, &options).with_context(|| {
        format!(
            "Rerun recording{}",
            file.as_ref()
                .map(|f| format!(" {}", f.display()))
                .unwrap_or_default()
        )
    })?;
    let result = run_trial_on(
        gpu,
        spec,
        scene,
        quick,
        progress,
        &mut recorder,
        Instant::now(),
    )
    .with_context(|| format!("trial {} ({})", spec.name, spec.file.display()))?;
    let written = recorder.finish(&result).with_context(|| {
        format!(
            "finishing the Rerun recording{}",
            file.as_ref()
                .map(|f| format!(" {}", f.display()))
                .unwrap_or_default()
        )
    })?;
    Ok((result, written))
}

#[cfg(not(feature = "rerun"))]
pub(super) fn record_trial(
    _gpu: &Arc<Gpu>,
    _spec: &TrialSpec,
    _scene: &Scene,
    _quick: bool,
    _dir: &Path,
    _plan: &RerunPlan,
    _progress: &mut dyn FnMut(&Progress),
) -> anyhow::Result<(TrialResult, Option<PathBuf>)> {
    bail!("this qualnav was built without the `rerun` feature: no recordings")
}
