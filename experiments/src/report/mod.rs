//! What a batch leaves in `results/` (ARCHITECTURE.md "Outputs"): per trial
//! `metrics.json`, `trajectory.csv` (taught and replayed ground truth with the error
//! against distance), `decisions.csv` (the navigator per replay frame), `trajectory.png`
//! (top view, teach vs replay, Figs. 6/9), `error.png` (error vs distance), `mse.png`
//! (MSE of the feature x-coordinates against the milestone vs frame, Fig. 5),
//! `features.png` (normalized feature coordinates vs frame for three segments and their
//! decision space, Fig. 8) and `summary.md` (the trial's numbers with its plots); and the
//! batch's `summary.md` with the paper's numbers beside the measured ones. Every file
//! goes through [`qualnav_files::write_atomic`], so an interrupted batch never leaves a
//! half-written file that looks complete.
//!
//! - `trial`: one trial's directory ([`write_trial`], [`trial_md`], the CSVs).
//! - `figures`: Figs. 5, 6/9, 8 and the error plot, drawn with [`crate::charts::xy`].
//! - `loss`: how a lost replay was lost, from its decisions ([`loss_account`]).
//! - `summary`: the batch's table ([`summary_md`]).
//! - `seeds`: the across-seeds table ([`seeds_md`]).

use std::path::PathBuf;

mod figures;
mod loss;
mod markdown;
mod seeds;
mod summary;
mod trial;

pub use figures::{
    FIG8_PANEL, TOP_VIEW, error_figure, features_figure, fig8_locations, fig8_segments, mse_figure,
    mse_series, top_view_figure,
};
pub use loss::{LossAccount, loss_account};
pub(crate) use seeds::median_and_p90;
pub use seeds::{SeedRuns, seeds_md};
pub use summary::{SummaryRow, summary_md};
pub use trial::{trial_md, write_png, write_trial, write_trial_with_recording};

/// Why results could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: encoding: {message}")]
    Encode { path: PathBuf, message: String },
    #[error(transparent)]
    Write(#[from] qualnav_files::WriteError),
    #[error("figure: {0}")]
    Chart(#[from] crate::charts::ChartError),
}

#[cfg(test)]
mod tests;
