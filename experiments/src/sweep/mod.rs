//! Sweeps: one trial run over a grid of settings × seeds, for robustness envelopes (how
//! far off can the start be, how slow the replay, how dark the light) instead of single
//! runs (ARCHITECTURE.md "Sweeps").
//!
//! - [`file`]: sweep files (`experiments/sweeps/*.toml`): the base trial, the axes and
//!   the seeds per cell.
//! - [`plan`]: the run list — every run's index, settings and seed — written to
//!   `DIR/plan.json` with the base trial and world texts, checked in full before any
//!   run starts. One plan is run by `qualnav sweep` on one machine or by a Slurm array
//!   job, shard by shard.
//! - [`store`]: one run's results in `DIR/runs/NNNNN/`, moved into place complete, so a
//!   run that is there is finished and a killed run leaves nothing that looks finished.
//! - [`report`]: `runs.csv`, `summary.md` (success rate per cell with its Wilson
//!   interval) and the plots.
//! - [`overrides`]: setting a field of a TOML document by its dotted path.

pub mod file;
pub mod overrides;
pub mod plan;
pub mod report;
pub mod store;

use std::path::PathBuf;

pub use file::{Axis, AxisPoint, SweepFile};
pub use plan::{Plan, PlannedRun};
pub use store::{RunRecord, RunState};

/// Why a sweep could not be planned, run or collected.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{file}: cannot read: {source}")]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The sweep file is malformed, or one of its values would be refused by the trial.
    #[error("{file}:{line}: field `{field}`: {message}")]
    File {
        file: PathBuf,
        line: usize,
        field: String,
        message: String,
    },
    /// The base trial or its world cannot be used.
    #[error("base trial: {0}")]
    Trial(#[from] crate::spec::SpecError),
    #[error("base trial's world: {0}")]
    Scene(#[from] qualnav_scenes::SceneError),
    /// `DIR/plan.json` is missing, unreadable or from another sweep.
    #[error("{file}: {message}")]
    Plan { file: PathBuf, message: String },
    /// A run's settings could not be applied (the plan was edited by hand).
    #[error("run {index}: {message}")]
    Run { index: usize, message: String },
    /// Writing results.
    #[error(transparent)]
    Write(#[from] qualnav_files::WriteError),
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    #[error("drawing a plot: {0}")]
    Chart(#[from] crate::charts::ChartError),
}
