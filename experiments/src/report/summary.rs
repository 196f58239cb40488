//! The batch's `summary.md`: every trial's numbers beside the paper's, the trials that
//! did not run, and the feature census per trial.

use std::fmt::Write as _;

use super::markdown::{opt, share};
use crate::runner::TrialResult;

/// A trial's row in the summary: either its result or why it did not run.
pub enum SummaryRow<'a> {
    Ran(&'a TrialResult),
    Failed {
        name: String,
        paper: crate::spec::PaperResult,
        error: String,
    },
}

/// The Markdown summary table; `jobs`: how many trials ran at once.
pub fn summary_md(
    rows: &[SummaryRow],
    quick: bool,
    wall_s: f64,
    jobs: usize,
    adapter: &str,
) -> String {
    let mut s = String::new();
    s.push_str("# qualnav batch — the paper's trials in simulation\n\n");
    if quick {
        s.push_str("**Quick run (`--quick`): every trial cut to its first metres; not comparable with the paper.**\n\n");
    }
    let _ = writeln!(
        s,
        "Error = distance from the replayed ground-truth position to the taught ground-truth path. \
         Paper numbers from Chen & Birchfield 2006, §V. Renderer adapter: {adapter}. Batch wall time: {wall_s:.0} s, {jobs} trial(s) at a time.\n"
    );
    s.push_str("| trial | path m | paper: outcome | paper: max / final / <0.2 m | outcome | segments | progress | max error m | final error m | <0.2 m | stops | frames (teach+replay) | wall s (phys / render / nav) |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for row in rows {
        match row {
            SummaryRow::Ran(r) => {
                let p = &r.paper;
                let m = &r.metrics;
                let _ = writeln!(
                    s,
                    "| [{}]({}/summary.md) | {:.1} | {} | {} / {} / {} | **{}** | {}/{} | {:.0} % | {:.3} | {:.3} | {:.0} % | {} | {}+{} | {:.0} ({:.0} / {:.0} / {:.0}) |",
                    r.name,
                    r.name,
                    m.taught_length_m,
                    p.outcome_text(),
                    opt(p.max_error_m, ""),
                    opt(p.final_error_m, ""),
                    share(p.share_below_0_2_m),
                    r.replay.outcome.as_str(),
                    r.replay.segments_reached,
                    r.replay.segments,
                    100.0 * m.progress,
                    m.max_error_m,
                    m.final_error_m,
                    100.0 * m.share_below_0_2_m,
                    r.replay.stops,
                    r.teach.frames,
                    r.replay.frames,
                    r.wall.total_s,
                    r.wall.physics_s,
                    r.wall.rendering_s,
                    r.wall.navigation_s,
                );
            }
            SummaryRow::Failed { name, paper, error } => {
                let _ = writeln!(
                    s,
                    "| {name} | — | {} | {} / {} / — | **not run** | — | — | — | — | — | — | — | — |",
                    paper.outcome_text(),
                    opt(paper.max_error_m, ""),
                    opt(paper.final_error_m, ""),
                );
                let _ = error;
            }
        }
    }
    let failures: Vec<_> = rows
        .iter()
        .filter_map(|r| match r {
            SummaryRow::Failed { name, error, .. } => Some((name, error)),
            SummaryRow::Ran(_) => None,
        })
        .collect();
    if !failures.is_empty() {
        s.push_str("\n## Trials that did not run\n\n");
        for (name, error) in failures {
            let _ = writeln!(s, "- `{name}`: {error}");
        }
    }
    let ran: Vec<&TrialResult> = rows
        .iter()
        .filter_map(|r| match r {
            SummaryRow::Ran(r) => Some(*r),
            SummaryRow::Failed { .. } => None,
        })
        .collect();
    if !ran.is_empty() {
        s.push_str(
            "\n## Feature census\n\nWhat the features lay on (ray casts into the scene; per trial in its \
             summary.md): the features stored while teaching and those found again at the replay's segment \
             starts; *off target* = found more than 3 px from where their taught point projects, of those taught \
             on a surface (a feature taught on the sky has no point to check); *mistracked while teaching* = \
             stored features whose milestone position is off target in the same way.\n\n\
             | trial | stored | mistracked while teaching | found at segment starts | off target |\n|---|---|---|---|---|\n",
        );
        for r in ran {
            let c = &r.census;
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} |",
                r.name,
                c.teach_stored.shares(),
                c.mistracked_text(),
                c.replay_found.shares(),
                c.off_target_text()
            );
        }
    }
    s.push_str(
        "\nColumns: *path m* = length of the taught ground-truth path; *segments* = milestones reached / segments taught; \
         *progress* = how far along the taught path the robot came to rest; *final error* = distance to the taught \
         path where the robot came to rest; *<0.2 m* = share of the replayed distance within 0.2 m of the taught \
         path; *stops* = times the navigator stopped for lost features (§III-B). Per trial: `<trial>/summary.md` \
         (its numbers and plots), `metrics.json`, `trajectory.csv`, `decisions.csv`, `trajectory.png`, `error.png`, \
         `mse.png` (Fig. 5), `features.png` (Fig. 8); `recording.rrd` with `--rerun`.\n",
    );
    s
}
