//! A sweep's reports: `runs.csv` (one row per run), `summary.md` (success rate per cell
//! with its 95 % Wilson interval, errors, what is missing) and the plots (success rate
//! against each axis, a heatmap over the first two, error distributions per cell).
//!
//! Everything here is a function of the plan and the runs' results, and the runs are
//! deterministic: the same sweep run on one machine or as a Slurm array gives the same
//! `runs.csv`, apart from its last column, the wall time.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::plan::{Plan, PlannedRun, setting_label};
use super::store::{EdgeCounts, RunCensus, RunRecord, RunState};
use super::{SweepError, store};
use crate::census::{share_of_text, share_with_edges};
use crate::charts::sweep::{Z_95, wilson_interval};

mod plots;

/// The plan and where each of its runs stands.
pub struct Collected {
    pub plan: Plan,
    pub states: Vec<RunState>,
}

impl Collected {
    /// Reads the plan and every run's state in `dir`.
    pub fn read(dir: &Path) -> Result<Collected, SweepError> {
        let plan = Plan::load(dir)?;
        let states = (0..plan.runs.len()).map(|i| store::state(dir, i)).collect();
        Ok(Collected { plan, states })
    }

    /// The results of the runs that have one.
    pub fn records(&self) -> impl Iterator<Item = &RunRecord> {
        self.states.iter().filter_map(|s| match s {
            RunState::Finished(r) => Some(r.as_ref()),
            _ => None,
        })
    }

    /// Runs that failed with an error, and the error.
    pub fn failed(&self) -> Vec<(usize, &str)> {
        self.states
            .iter()
            .enumerate()
            .filter_map(|(i, s)| match s {
                RunState::Failed(m) => Some((i, m.as_str())),
                _ => None,
            })
            .collect()
    }

    /// Runs not run yet.
    pub fn missing(&self) -> Vec<usize> {
        self.states
            .iter()
            .enumerate()
            .filter_map(|(i, s)| matches!(s, RunState::Missing).then_some(i))
            .collect()
    }

    /// Every run has a result.
    pub fn complete(&self) -> bool {
        self.records().count() == self.states.len()
    }
}

/// `runs.csv`: index, cell, every swept field, seed, outcome, segments reached,
/// segments, stops, max/final/mean error, progress, the census counts
/// ([`RunCensus::COLUMNS`], then [`EdgeCounts::COLUMNS`]: empty for results of builds
/// without them), wall time. Runs that failed have
/// outcome `error` and empty numbers; runs not run yet have no row.
pub fn runs_csv(c: &Collected) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let fields: Vec<&str> = c
        .plan
        .axes
        .iter()
        .flat_map(|a| a.fields.iter().map(String::as_str))
        .collect();
    let mut header = vec!["index", "cell"];
    header.extend(&fields);
    header.extend([
        "seed",
        "outcome",
        "segments_reached",
        "segments",
        "stops",
        "max_error_m",
        "final_error_m",
        "mean_error_m",
        "progress",
    ]);
    header.extend(RunCensus::COLUMNS);
    header.extend(EdgeCounts::COLUMNS);
    header.push("wall_s");
    w.write_record(&header).expect("writing to memory");
    for (run, state) in c.plan.runs.iter().zip(&c.states) {
        let mut row = vec![run.index.to_string(), run.cell.to_string()];
        row.extend(run.settings.iter().map(setting_label));
        row.push(run.seed.to_string());
        match state {
            RunState::Finished(r) => {
                row.extend([
                    r.outcome.clone(),
                    r.segments_reached.to_string(),
                    r.segments.to_string(),
                    r.stops.to_string(),
                    r.max_error_m.to_string(),
                    r.final_error_m.to_string(),
                    r.mean_error_m.to_string(),
                    r.progress.to_string(),
                ]);
                match &r.census {
                    Some(c) => row.extend(c.values().map(|n| n.to_string())),
                    None => row.resize(row.len() + RunCensus::COLUMNS.len(), String::new()),
                }
                match r.census.as_ref().and_then(|c| c.on_edge) {
                    Some(e) => row.extend(e.values().map(|n| n.to_string())),
                    None => row.resize(row.len() + EdgeCounts::COLUMNS.len(), String::new()),
                }
                row.push(format!("{:.1}", r.wall_s));
            }
            RunState::Failed(_) => {
                row.push("error".into());
                row.resize(header.len(), String::new());
            }
            RunState::Missing => continue,
        }
        w.write_record(&row).expect("writing to memory");
    }
    String::from_utf8(w.into_inner().expect("writing to memory")).expect("CSV of UTF-8 fields")
}

/// One cell's runs.
struct CellStats<'a> {
    run: &'a PlannedRun,
    records: Vec<&'a RunRecord>,
}

impl CellStats<'_> {
    fn finished(&self) -> usize {
        self.records.iter().filter(|r| r.finished()).count()
    }
}

fn cell_stats(c: &Collected) -> Vec<CellStats<'_>> {
    let mut cells: Vec<CellStats> = Vec::new();
    for (run, state) in c.plan.runs.iter().zip(&c.states) {
        if cells.last().is_none_or(|s| s.run.cell != run.cell) {
            cells.push(CellStats {
                run,
                records: Vec::new(),
            });
        }
        if let RunState::Finished(r) = state {
            cells.last_mut().expect("pushed above").records.push(r);
        }
    }
    cells
}

/// The median and the 90th percentile (nearest rank) of the finite values: a run
/// without samples to measure has NaN errors.
fn median_p90(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    crate::report::median_and_p90(values.filter(|x| x.is_finite()).collect())
}

fn percent(k: usize, n: usize) -> String {
    if n == 0 {
        "—".into()
    } else {
        format!("{:.0} %", 100.0 * k as f64 / n as f64)
    }
}

fn interval(k: usize, n: usize) -> String {
    if n == 0 {
        return "—".into();
    }
    let (lo, hi) = wilson_interval(k, n, Z_95);
    format!("{:.0}–{:.0} %", 100.0 * lo, 100.0 * hi)
}

fn metres(v: Option<(f64, f64)>) -> String {
    v.map_or("—".into(), |(m, _)| format!("{m:.2}"))
}

/// Run indices as `3,5,7-9` (Slurm's `--array` syntax).
pub fn index_ranges(indices: &[usize]) -> String {
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < indices.len() {
        let mut j = i;
        while j + 1 < indices.len() && indices[j + 1] == indices[j] + 1 {
            j += 1;
        }
        parts.push(if j == i {
            indices[i].to_string()
        } else {
            format!("{}-{}", indices[i], indices[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// The two sentences that say what the sweep shows.
fn headline(c: &Collected, cells: &[CellStats]) -> String {
    let records: Vec<&RunRecord> = c.records().collect();
    let n = records.len();
    if n == 0 {
        return "No run has finished yet.".into();
    }
    let k = records.iter().filter(|r| r.finished()).count();
    let rated: Vec<(&CellStats, f64)> = cells
        .iter()
        .filter(|s| !s.records.is_empty())
        .map(|s| (s, s.finished() as f64 / s.records.len() as f64))
        .collect();
    let best = rated.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max);
    let worst = rated.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    let mut text = format!(
        "{k} of {n} runs finished the route ({}, 95 % interval {}); ",
        percent(k, n),
        interval(k, n)
    );
    // The cells at an extreme: the first one named, the others counted.
    let at = |rate: f64| {
        let cells: Vec<&CellStats> = rated.iter().filter(|r| r.1 == rate).map(|r| r.0).collect();
        let first = c.plan.cell_labels(cells[0].run).join(", ");
        match cells.len() {
            1 => format!("at ({first})"),
            more => format!("in {more} of {} cells, the first ({first})", rated.len()),
        }
    };
    if best == worst {
        let _ = write!(
            text,
            "every cell had the same success rate, {:.0} %.",
            100.0 * best
        );
    } else {
        let _ = write!(
            text,
            "the success rate is {:.0} % {} and {:.0} % {}.",
            100.0 * best,
            at(best),
            100.0 * worst,
            at(worst),
        );
    }
    let finished = records.iter().filter(|r| r.finished());
    match median_p90(finished.clone().map(|r| r.max_error_m)) {
        Some((m, p90)) => {
            let (f, _) = median_p90(finished.map(|r| r.final_error_m)).unwrap_or((f64::NAN, 0.0));
            let _ = write!(
                text,
                " Over the finished runs the median max error is {m:.2} m (90th percentile {p90:.2} m) and the median final error {f:.2} m."
            );
        }
        None => text.push_str(" No run finished, so there are no finished-run errors to report."),
    }
    text
}

/// `summary.md`; `plots` are the image files beside it.
pub fn summary_md(c: &Collected, dir: &Path, plots: &[(String, PathBuf)]) -> String {
    let p = &c.plan;
    let cells = cell_stats(c);
    let mut s = format!("# Sweep {}\n\n", p.name);
    if !p.description.is_empty() {
        let _ = writeln!(s, "{}\n", p.description.trim());
    }
    let _ = writeln!(s, "{}\n", headline(c, &cells));
    let records: Vec<&RunRecord> = c.records().collect();
    let (failed, missing) = (c.failed(), c.missing());
    let _ = writeln!(
        s,
        "- Base trial `{}`, world `{}` (paths relative to this directory){}.",
        p.trial_file.display(),
        p.scene_file.display(),
        match (p.quick, p.cut_m()) {
            (true, _) =>
                "; every run cut to its first 3 m (`--quick`): not comparable with full trials"
                    .to_string(),
            (false, Some(l)) => format!("; every run cut to the path's first {l} m (`length_m`)"),
            (false, None) => String::new(),
        }
    );
    let _ = writeln!(
        s,
        "- {} = {} runs: {} with a result, {} failed with an error, {} not run.",
        p.shape(),
        p.runs.len(),
        records.len(),
        failed.len(),
        missing.len()
    );
    if let Some(r) = records.first() {
        let wall: f64 = records.iter().map(|r| r.wall_s).sum();
        let _ = writeln!(
            s,
            "- Renderer: {}; wall time of the runs: {wall:.0} s in all.",
            r.adapter
        );
    }
    let _ = writeln!(s, "\n## Success rate per cell\n");
    let mut header: Vec<String> = p.axes.iter().map(|a| a.name.clone()).collect();
    header.extend(
        [
            "finished",
            "success",
            "95 % interval",
            "median max error (m)",
            "median final error (m)",
            "stored per segment",
            "dropped while teaching",
            "mistracked while teaching",
            "off target at segment starts",
        ]
        .map(String::from),
    );
    let _ = writeln!(s, "| {} |", header.join(" | "));
    let _ = writeln!(s, "|{}", "---|".repeat(header.len()));
    for cell in &cells {
        let n = cell.records.len();
        let k = cell.finished();
        let mut row: Vec<String> = p
            .axes
            .iter()
            .zip(&cell.run.point)
            .map(|(a, &i)| a.labels[i].clone())
            .collect();
        row.push(format!("{k}/{n}"));
        row.push(percent(k, n));
        row.push(interval(k, n));
        row.push(metres(median_p90(
            cell.records.iter().map(|r| r.max_error_m),
        )));
        row.push(metres(median_p90(
            cell.records
                .iter()
                .filter(|r| r.finished())
                .map(|r| r.final_error_m),
        )));
        row.extend(census_cells(&cell.records));
        let _ = writeln!(s, "| {} |", row.join(" | "));
    }
    let _ = writeln!(
        s,
        "\nThe max error is over every run with a result (a lost run's too); the final error over the finished runs. \
         The census columns pool the cell's runs (a trial's `summary.md` explains them): features stored per taught \
         segment; of the selected features, those the tracker lost before their milestone; of the stored ones taught \
         on a surface, those whose milestone position is more than 3 px off their taught point; of those found at \
         replay segment starts, those found off target; and of each, the share taught on a depth edge (a tracking \
         window spanning two surfaces, whose corner slides with the parallax: not a look-alike mistrack)."
    );
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for (title, file) in plots {
            let _ = writeln!(s, "![{title}]({})\n", file.display());
        }
    }
    if !failed.is_empty() || !missing.is_empty() {
        let _ = writeln!(s, "\n## Not done\n");
        for (i, m) in &failed {
            let _ = writeln!(s, "- run {i} failed: {m}");
        }
        if !missing.is_empty() {
            let _ = writeln!(s, "- not run: {}", index_ranges(&missing));
        }
        let _ = writeln!(
            s,
            "\nTo run just these:\n\n```\n{}\n```",
            rerun_commands(c, dir)
        );
    }
    s
}

/// A cell's census columns: stored per segment, dropped, mistracked, off target (the
/// last two with their depth-edge shares; "—" where a run's result has no census).
fn census_cells(records: &[&RunRecord]) -> [String; 4] {
    let Some(censuses) = records
        .iter()
        .map(|r| r.census.as_ref())
        .collect::<Option<Vec<&RunCensus>>>()
    else {
        return std::array::from_fn(|_| "—".to_string());
    };
    let sum = |f: fn(&RunCensus) -> usize| censuses.iter().map(|c| f(c)).sum::<usize>();
    let segments: usize = records.iter().map(|r| r.segments).sum();
    [
        if segments == 0 {
            "—".to_string()
        } else {
            format!("{:.1}", sum(|c| c.stored) as f64 / segments as f64)
        },
        share_of_text(sum(|c| c.dropped), sum(|c| c.selected)),
        edge_share(
            &censuses,
            |c| c.mistracked,
            |c| c.teach_checked,
            |e| e.mistracked,
        ),
        edge_share(
            &censuses,
            |c| c.off_target,
            |c| c.replay_checked,
            |e| e.off_target,
        ),
    ]
}

/// `part` of `whole` pooled over `censuses`, with the share of `part` on a depth edge
/// when every run counted edges (a cell mixing older results shows the share alone).
fn edge_share(
    censuses: &[&RunCensus],
    part: fn(&RunCensus) -> usize,
    whole: fn(&RunCensus) -> usize,
    on_edge: fn(&EdgeCounts) -> usize,
) -> String {
    let (p, w) = (
        censuses.iter().map(|c| part(c)).sum(),
        censuses.iter().map(|c| whole(c)).sum(),
    );
    let edges: Option<usize> = censuses
        .iter()
        .map(|c| c.on_edge.as_ref().map(on_edge))
        .sum();
    match edges {
        Some(e) => share_with_edges(p, w, e),
        None => share_of_text(p, w),
    }
}

/// The commands that run the failed and missing runs: one machine, and a Slurm array.
pub fn rerun_commands(c: &Collected, dir: &Path) -> String {
    let mut todo: Vec<usize> = c
        .failed()
        .iter()
        .map(|(i, _)| *i)
        .chain(c.missing())
        .collect();
    todo.sort_unstable();
    let ranges = index_ranges(&todo);
    let local: Vec<String> = ranges
        .split(',')
        .map(|r| match r.split_once('-') {
            Some((a, b)) => {
                let (a, b): (usize, usize) = (a.parse().unwrap_or(0), b.parse().unwrap_or(0));
                format!(
                    "qualnav sweep run {} --index {a} --count {}",
                    dir.display(),
                    b - a + 1
                )
            }
            None => format!("qualnav sweep run {} --index {r} --count 1", dir.display()),
        })
        .collect();
    format!(
        "{}\n# or on a Slurm cluster, one run per task:\nsbatch --array={ranges} experiments/slurm/sweep.sbatch {} 1",
        local.join("\n"),
        dir.display()
    )
}

/// Writes `runs.csv`, the plots and `summary.md` into `dir`; returns the files written.
pub fn write_reports(c: &Collected, dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
    let csv_file = dir.join("runs.csv");
    qualnav_files::write_atomic(&csv_file, runs_csv(c).as_bytes())?;
    let plots = if c.records().next().is_some() {
        plots::write_plots(c, dir)?
    } else {
        Vec::new()
    };
    let summary = dir.join("summary.md");
    qualnav_files::write_atomic(&summary, summary_md(c, dir, &plots).as_bytes())?;
    let mut files = vec![csv_file, summary];
    files.extend(plots.into_iter().map(|(_, f)| dir.join(f)));
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn index_ranges_join_runs_of_consecutive_indices() {
        assert_eq!(index_ranges(&[3, 5, 7, 8, 9, 12]), "3,5,7-9,12");
        assert_eq!(index_ranges(&[0]), "0");
        assert_eq!(index_ranges(&[]), "");
    }

    #[test]
    fn a_cells_mistracks_give_their_depth_edge_share_only_when_every_run_counted_edges() {
        let run = |mistracked, on_edge: Option<usize>| RunCensus {
            teach_checked: 100,
            mistracked,
            on_edge: on_edge.map(|e| EdgeCounts {
                mistracked: e,
                ..EdgeCounts::default()
            }),
            ..RunCensus::default()
        };
        let (a, b) = (run(10, Some(5)), run(30, Some(5)));
        let share = |runs: &[&RunCensus]| {
            edge_share(
                runs,
                |c| c.mistracked,
                |c| c.teach_checked,
                |e| e.mistracked,
            )
        };
        assert_eq!(
            share(&[&a, &b]),
            "20 % of 200, 25 % of them on a depth edge"
        );
        // An older result without edge counts: the share alone, not a share of a part.
        let old = run(30, None);
        assert_eq!(share(&[&a, &old]), "20 % of 200");
    }

    #[test]
    fn median_and_p90_skip_non_finite_values() {
        let (m, p90) = median_p90([3.0, 1.0, f64::NAN, 2.0, 10.0].into_iter()).unwrap();
        assert_eq!(m, 2.5);
        assert_eq!(p90, 10.0);
        assert_eq!(median_p90([f64::NAN].into_iter()), None);
    }
}
