//! The batch summary's across-seeds table (`qualnav batch --seeds N`).

use std::fmt::Write as _;

use crate::census::{SurfaceCounts, share_with_edges};
use crate::runner::{Outcome, TrialResult};

/// One trial run with several sensor-noise seeds (`qualnav batch --seeds N`).
pub struct SeedRuns<'a> {
    /// The trial's name (its runs are in `<name>/seed-<seed>/`).
    pub name: String,
    pub paper: crate::spec::PaperResult,
    /// Each seed and its run, or why it did not run.
    pub runs: Vec<(u64, Result<&'a TrialResult, &'a str>)>,
}

/// The across-seeds section of the summary: per trial, how many seeds finished, the
/// median and 90th percentile of the finished runs' max and final errors, where the
/// stored features lay and how many found ones were off target (all seeds together),
/// and each seed's outcome, milestones and errors. One run of an outdoor trial is not a
/// verdict (outcomes move with the sensor noise): this is.
pub fn seeds_md(groups: &[SeedRuns]) -> String {
    let mut s = String::from(
        "\n## Across seeds\n\nThe same trial with different sensor-noise seeds (`qualnav batch --seeds N`; \
         the seed is the only thing that changes). Errors m: median / 90th percentile (nearest rank) over the \
         finished runs. Census over all seeds: where the stored features lay, the share of them (taught on a \
         surface, not the sky) mistracked while teaching, and the share of those found at replay segment starts \
         that were off target (with the share of those on a depth edge where taught, when any were). Per seed: outcome, segments reached, max / final error m.\n\n\
         | trial | paper: outcome | finished | max error | final error | stored on | mistracked while teaching | off target | per seed |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for g in groups {
        let ran: Vec<&TrialResult> = g.runs.iter().filter_map(|(_, r)| r.ok()).collect();
        let finished: Vec<&TrialResult> = ran
            .iter()
            .copied()
            .filter(|r| r.replay.outcome == Outcome::Finished)
            .collect();
        let spread = |values: Vec<f64>| {
            median_and_p90(values)
                .map(|(m, p)| format!("{m:.2} / {p:.2}"))
                .unwrap_or_else(|| "—".into())
        };
        let max_error = spread(finished.iter().map(|r| r.metrics.max_error_m).collect());
        let final_error = spread(finished.iter().map(|r| r.metrics.final_error_m).collect());
        let (mut stored, mut teach_checked, mut mistracked) = (SurfaceCounts::default(), 0, 0);
        let (mut checked, mut off, mut mistracked_on_edge, mut off_on_edge) = (0, 0, 0, 0);
        for r in &ran {
            let c = &r.census;
            stored.merge(&c.teach_stored);
            teach_checked += c.teach_checked();
            mistracked += c.teach_mistracked.total();
            mistracked_on_edge += c.teach_mistracked_on_edge.total();
            checked += c.replay_checked();
            off += c.replay_off_target.total();
            off_on_edge += c.replay_off_target_on_edge.total();
        }
        let mistracked = share_with_edges(mistracked, teach_checked, mistracked_on_edge);
        let off_target = share_with_edges(off, checked, off_on_edge);
        let per_seed: Vec<String> = g
            .runs
            .iter()
            .map(|(seed, r)| match r {
                Ok(r) => format!(
                    "{seed}: {} {}/{}, {:.2} / {:.2}",
                    r.replay.outcome.as_str(),
                    r.replay.segments_reached,
                    r.replay.segments,
                    r.metrics.max_error_m,
                    r.metrics.final_error_m
                ),
                Err(_) => format!("{seed}: not run"),
            })
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | **{}/{}** | {max_error} | {final_error} | {} | {mistracked} | {off_target} | {} |",
            g.name,
            g.paper.outcome_text(),
            finished.len(),
            g.runs.len(),
            stored.shares(),
            per_seed.join(" · ")
        );
    }
    s
}

/// The median and the 90th percentile (nearest rank) of `values`; None when empty.
pub(crate) fn median_and_p90(mut values: Vec<f64>) -> Option<(f64, f64)> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    };
    let rank = (0.9 * n as f64).ceil() as usize;
    Some((median, values[rank.clamp(1, n) - 1]))
}
