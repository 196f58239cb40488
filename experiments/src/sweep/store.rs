//! One run's results inside a sweep's directory.
//!
//! A run writes `DIR/runs/NNNNN/` (its index, five digits) through a
//! [`qualnav_files::StagedDir`]: the directory appears complete — `result.json` with the
//! numbers the reports need, `trial.json` with the trial's full summary — or not at
//! all. So a run directory that exists is a finished run (never recomputed), a run cut
//! by Ctrl-C or `kill -9` leaves only a temporary that the next run there removes, and
//! shards of one sweep on a cluster need no coordination. A run that fails with an error
//! (not a replay that gets lost: that is a result) leaves `DIR/runs/NNNNN.error` with
//! the message, and is run again by the next `sweep run` over it.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::SweepError;
use super::plan::Plan;
use crate::runner::{NoObserver, Progress, TrialResult, run_trial_in_scene};

/// What the reports need of one run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub index: usize,
    pub cell: usize,
    pub seed: u64,
    /// `finished`, `lost` or `timed out`.
    pub outcome: String,
    pub segments_reached: usize,
    pub segments: usize,
    pub stops: usize,
    #[serde(deserialize_with = "f64_or_nan")]
    pub max_error_m: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub final_error_m: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean_error_m: f64,
    /// Share of the taught path covered (0–1).
    #[serde(deserialize_with = "f64_or_nan")]
    pub progress: f64,
    /// Wall time of the run, seconds (the only number that differs between machines).
    #[serde(deserialize_with = "f64_or_nan")]
    pub wall_s: f64,
    /// The renderer's adapter (Mesa's llvmpipe/lavapipe, a GPU).
    pub adapter: String,
    /// The run's feature census in counts; None in results of builds before it was kept.
    #[serde(default)]
    pub census: Option<RunCensus>,
}

/// What a sweep keeps of a run's feature census ([`crate::census::FeatureCensus`]):
/// the counts its shares are made of, so that a cell's shares pool its runs.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RunCensus {
    /// Features selected at the taught segments' first images.
    pub selected: usize,
    /// Of them, lost by the tracker before their milestone.
    pub dropped: usize,
    /// Features stored in the route.
    pub stored: usize,
    /// Stored features taught on a surface (not the sky), whose milestone position
    /// could be checked.
    pub teach_checked: usize,
    /// Of them, off target at the milestone: mistracked while teaching.
    pub mistracked: usize,
    /// Stored features found at replay segment starts and taught on a surface.
    pub replay_checked: usize,
    /// Of them, found off target.
    pub off_target: usize,
    /// How many of the stored, the mistracked and the off-target features were taught
    /// on a depth edge (their tracking window spanned two surfaces); None in results of
    /// builds before the census tested windows.
    #[serde(default)]
    pub on_edge: Option<EdgeCounts>,
}

/// The depth-edge parts of a [`RunCensus`]'s stored, mistracked and off-target counts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeCounts {
    pub stored: usize,
    pub mistracked: usize,
    pub off_target: usize,
}

impl EdgeCounts {
    /// The counts in `runs.csv`'s column order ([`EdgeCounts::COLUMNS`]).
    pub fn values(&self) -> [usize; 3] {
        [self.stored, self.mistracked, self.off_target]
    }

    /// `runs.csv`'s names for [`EdgeCounts::values`].
    pub const COLUMNS: [&'static str; 3] =
        ["stored_on_edge", "mistracked_on_edge", "off_target_on_edge"];
}

impl RunCensus {
    fn of(c: &crate::census::FeatureCensus) -> RunCensus {
        RunCensus {
            selected: c.teach_selected.total(),
            dropped: c.teach_dropped.total(),
            stored: c.teach_stored.total(),
            teach_checked: c.teach_checked(),
            mistracked: c.teach_mistracked.total(),
            replay_checked: c.replay_checked(),
            off_target: c.replay_off_target.total(),
            on_edge: Some(EdgeCounts {
                stored: c.teach_stored_on_edge.total(),
                mistracked: c.teach_mistracked_on_edge.total(),
                off_target: c.replay_off_target_on_edge.total(),
            }),
        }
    }

    /// The counts in `runs.csv`'s column order ([`RunCensus::COLUMNS`]).
    pub fn values(&self) -> [usize; 7] {
        [
            self.selected,
            self.dropped,
            self.stored,
            self.teach_checked,
            self.mistracked,
            self.replay_checked,
            self.off_target,
        ]
    }

    /// `runs.csv`'s names for [`RunCensus::values`].
    pub const COLUMNS: [&'static str; 7] = [
        "selected",
        "dropped",
        "stored",
        "teach_checked",
        "mistracked",
        "replay_checked",
        "off_target",
    ];
}

impl RunRecord {
    fn new(index: usize, plan: &Plan, r: &TrialResult) -> RunRecord {
        let run = &plan.runs[index];
        RunRecord {
            index,
            cell: run.cell,
            seed: run.seed,
            outcome: r.replay.outcome.as_str().to_string(),
            segments_reached: r.replay.segments_reached,
            segments: r.replay.segments,
            stops: r.replay.stops,
            max_error_m: r.metrics.max_error_m,
            final_error_m: r.metrics.final_error_m,
            mean_error_m: r.metrics.mean_error_m,
            progress: r.metrics.progress,
            wall_s: r.wall.total_s,
            adapter: r.adapter.clone(),
            census: Some(RunCensus::of(&r.census)),
        }
    }

    /// The replay reached the last milestone.
    pub fn finished(&self) -> bool {
        self.outcome == crate::Outcome::Finished.as_str()
    }
}

/// Where one run stands.
#[derive(Clone, Debug, PartialEq)]
pub enum RunState {
    Finished(Box<RunRecord>),
    /// Ran and failed with this error.
    Failed(String),
    /// Not run yet (or cut off before it finished).
    Missing,
}

/// `DIR/runs/NNNNN`.
pub fn run_dir(dir: &Path, index: usize) -> PathBuf {
    dir.join("runs").join(format!("{index:05}"))
}

fn error_file(dir: &Path, index: usize) -> PathBuf {
    dir.join("runs").join(format!("{index:05}.error"))
}

const RESULT_FILE: &str = "result.json";

/// Where run `index` stands.
pub fn state(dir: &Path, index: usize) -> RunState {
    let result = run_dir(dir, index).join(RESULT_FILE);
    if let Ok(text) = std::fs::read_to_string(&result) {
        return match serde_json::from_str::<RunRecord>(&text) {
            Ok(r) if r.index == index => RunState::Finished(Box::new(r)),
            Ok(r) => RunState::Failed(format!("{} holds run {}", result.display(), r.index)),
            Err(e) => RunState::Failed(format!("{} is unreadable: {e}", result.display())),
        };
    }
    match std::fs::read_to_string(error_file(dir, index)) {
        Ok(message) => RunState::Failed(message.trim().to_string()),
        Err(_) => RunState::Missing,
    }
}

/// Runs run `index` of `plan` and writes its directory; a failure is recorded in
/// `NNNNN.error` as well as returned.
pub fn execute(
    plan: &Plan,
    dir: &Path,
    index: usize,
    progress: &mut dyn FnMut(&Progress),
) -> Result<RunRecord, SweepError> {
    let started = Instant::now();
    let mut attempt = || -> Result<RunRecord, SweepError> {
        let (spec, scene) = plan.run(dir, index)?;
        let result = run_trial_in_scene(
            &spec,
            &scene,
            plan.quick,
            progress,
            &mut NoObserver,
            started,
        )
        .map_err(|e| SweepError::Run {
            index,
            message: format!("{e}"),
        })?;
        let record = RunRecord::new(index, plan, &result);
        let target = run_dir(dir, index);
        let staged = qualnav_files::StagedDir::begin(&target)?;
        qualnav_files::write_atomic(
            &staged.path().join("trial.json"),
            to_json(&result).as_bytes(),
        )?;
        qualnav_files::write_atomic(
            &staged.path().join(RESULT_FILE),
            to_json(&record).as_bytes(),
        )?;
        staged.commit()?;
        Ok(record)
    };
    let outcome = attempt();
    let error = error_file(dir, index);
    match &outcome {
        Ok(_) => {
            let _ = std::fs::remove_file(&error);
        }
        Err(e) => {
            // Best effort: the error is also returned to the caller.
            if std::fs::create_dir_all(dir.join("runs")).is_ok() {
                let _ = qualnav_files::write_atomic(&error, format!("{e}\n").as_bytes());
            }
        }
    }
    outcome
}

/// Pretty JSON of a record or a trial's result.
fn to_json<T: Serialize>(value: &T) -> String {
    serde_json::to_string_pretty(value).expect("results serialise") + "\n"
}

/// JSON has no NaN: `serde_json` writes it as `null`, read back here as NaN (an error
/// with no samples to measure).
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}
