//! qualnav experiments: the paper's trials (Chen & Birchfield 2006, §V) as files,
//! run teach→replay in the simulator, measured against ground truth, and reported
//! side by side with the paper's numbers (ARCHITECTURE.md "Scenes and trials", "Outputs").
//!
//! - [`spec`]: trial files (`experiments/*.toml`).
//! - [`runner`]: one trial through the nav drive loops and the simulator seam.
//! - [`metrics`]: error against the taught path vs distance travelled.
//! - [`progress`]: what a running trial reports on every frame, and how far along it is.
//! - [`charts`]: every figure's drawing, with `plotters` and a bundled font: the
//!   parameter-sweep charts (success rate, heatmap, error spread) and the line and dot
//!   panels of the trial figures.
//! - [`exposure`]: the frames' brightness and contrast, teaching and replaying (dusk).
//! - [`census`]: what the features lay on (ground, structure, vegetation, occluder,
//!   sky), and the replay's features found off their taught place.
//! - [`report`]: per-trial files, plots and the summary table, written atomically.
//! - [`sweep`]: one trial over a grid of settings × seeds (`qualnav sweep`), planned,
//!   run in shards, collected into a success-rate report.
//! - `recording` (cargo feature `rerun`, off by default): a [`runner::TrialObserver`]
//!   that records a trial to a Rerun `.rrd` file or a spawned viewer.

pub mod census;
pub mod charts;
pub mod exposure;
pub mod metrics;
pub mod progress;
#[cfg(feature = "rerun")]
pub mod recording;
pub mod report;
pub mod runner;
pub mod spec;
pub mod sweep;

use std::path::{Path, PathBuf};

pub use runner::{
    NoObserver, Outcome, Progress, RunError, TrialObserver, TrialResult, run_trial,
    run_trial_in_scene, run_trial_observed, run_trial_on,
};
pub use spec::{SpecError, TrialSpec};

/// Length a `--quick` run cuts every trial to, metres.
pub const QUICK_LENGTH_M: f64 = 3.0;

/// The trial files in `dir` (`*.toml` except the crate's own `Cargo.toml`), sorted by
/// name.
pub fn discover(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|e| e == "toml")
                && p.file_name().is_some_and(|n| n != "Cargo.toml")
                && p.is_file()
        })
        .collect();
    files.sort();
    Ok(files)
}
