//! What a batch leaves in `results/` (DESIGN.md "Outputs"): per trial `metrics.json`,
//! `trajectory.csv` (taught and replayed ground truth with the error against distance),
//! `decisions.csv` (the navigator per replay frame), `trajectory.png` (top view, teach
//! vs replay, Figs. 6/9) and `error.png` (error vs distance); and `summary.md` with the
//! paper's numbers beside the measured ones. Every file is written to a temporary name
//! in its directory and renamed into place, so an interrupted batch never leaves a
//! half-written file that looks complete.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::plot::{self, Plot, Series};
use crate::runner::TrialResult;

/// Why results could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: encoding: {message}")]
    Encode { path: PathBuf, message: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, flushed and synced,
/// then renamed over it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(io(path))
}

fn png(path: &Path, img: &image::RgbImage) -> Result<(), ReportError> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| ReportError::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_atomic(path, &bytes)
}

/// The trajectory CSV: one row per sample, `phase` = teach or replay; replay rows carry
/// distance travelled and error.
pub fn trajectory_csv(r: &TrialResult) -> String {
    let mut s = String::from("phase,time_s,x_m,y_m,z_m,yaw_deg,distance_m,error_m\n");
    for p in &r.taught {
        let _ = writeln!(
            s,
            "teach,{:.4},{:.4},{:.4},{:.4},{:.3},,",
            p.time_s, p.x_m, p.y_m, p.z_m, p.yaw_deg
        );
    }
    for (p, e) in r.replayed.iter().zip(&r.errors) {
        let _ = writeln!(
            s,
            "replay,{:.4},{:.4},{:.4},{:.4},{:.3},{:.4},{:.4}",
            p.time_s, p.x_m, p.y_m, p.z_m, p.yaw_deg, e.distance_m, e.error_m
        );
    }
    s
}

fn decisions_csv(r: &TrialResult) -> String {
    let mut s =
        String::from("frame,time_s,segment,state,command,n_left,n_right,tracked,stored,mse_px2\n");
    for d in &r.decisions {
        let _ = writeln!(
            s,
            "{},{:.4},{},{},{},{},{},{},{},{}",
            d.frame,
            d.time_s,
            d.segment,
            d.state,
            d.command,
            d.n_left,
            d.n_right,
            d.tracked,
            d.stored,
            d.mse_px2.map(|m| format!("{m:.3}")).unwrap_or_default()
        );
    }
    s
}

/// Writes one trial's files into `dir`; returns the paths written.
pub fn write_trial(dir: &Path, r: &TrialResult) -> Result<Vec<PathBuf>, ReportError> {
    let mut written = Vec::new();
    let json_path = dir.join("metrics.json");
    let json = serde_json::to_string_pretty(r).map_err(|e| ReportError::Encode {
        path: json_path.clone(),
        message: e.to_string(),
    })?;
    let files: [(&str, String); 2] = [
        ("trajectory.csv", trajectory_csv(r)),
        ("decisions.csv", decisions_csv(r)),
    ];
    for (name, text) in files {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes())?;
        written.push(p);
    }
    let teach: Vec<[f64; 2]> = r.taught.iter().map(|p| [p.x_m, p.y_m]).collect();
    let replay: Vec<[f64; 2]> = r.replayed.iter().map(|p| [p.x_m, p.y_m]).collect();
    let title = format!("{} TOP VIEW", r.name);
    let top = plot::render(
        &Plot {
            title: &title,
            x_label: "X (M)",
            y_label: "Y (M)",
            equal_aspect: true,
            reference_y: None,
            width: 800,
            height: 640,
        },
        &[
            Series {
                points: &teach,
                color: plot::BLUE,
                label: "TEACH",
            },
            Series {
                points: &replay,
                color: plot::RED,
                label: "REPLAY",
            },
        ],
    );
    let p = dir.join("trajectory.png");
    png(&p, &top)?;
    written.push(p);
    let err: Vec<[f64; 2]> = r.errors.iter().map(|e| [e.distance_m, e.error_m]).collect();
    let title = format!("{} ERROR VS DISTANCE", r.name);
    let ep = plot::render(
        &Plot {
            title: &title,
            x_label: "DISTANCE TRAVELLED (M)",
            y_label: "ERROR (M)",
            equal_aspect: false,
            reference_y: Some(0.2),
            width: 800,
            height: 400,
        },
        &[Series {
            points: &err,
            color: plot::RED,
            label: "DISTANCE TO TAUGHT PATH",
        }],
    );
    let p = dir.join("error.png");
    png(&p, &ep)?;
    written.push(p);
    // metrics.json last: its presence marks a complete trial directory.
    write_atomic(&json_path, json.as_bytes())?;
    written.push(json_path);
    Ok(written)
}

/// A trial's row in the summary: either its result or why it did not run.
pub enum SummaryRow<'a> {
    Ran(&'a TrialResult),
    Failed {
        name: String,
        paper: crate::spec::PaperResult,
        error: String,
    },
}

fn opt(v: Option<f64>, unit: &str) -> String {
    v.map(|v| format!("{v:.2}{unit}"))
        .unwrap_or_else(|| "—".into())
}

/// The Markdown summary table.
pub fn summary_md(rows: &[SummaryRow], quick: bool, wall_s: f64, adapter: &str) -> String {
    let mut s = String::new();
    s.push_str("# qualnav batch — the paper's trials in simulation\n\n");
    if quick {
        s.push_str("**Quick run (`--quick`): every trial cut to its first metres; not comparable with the paper.**\n\n");
    }
    let _ = writeln!(
        s,
        "Error = distance from the replayed ground-truth position to the taught ground-truth path. \
         Paper numbers from Chen & Birchfield 2006, §V. Renderer adapter: {adapter}. Batch wall time: {wall_s:.0} s.\n"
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
                    "| {} | {:.1} | {} | {} / {} / {} | **{}** | {}/{} | {:.0} % | {:.3} | {:.3} | {:.0} % | {} | {}+{} | {:.0} ({:.0} / {:.0} / {:.0}) |",
                    r.name,
                    m.taught_length_m,
                    if p.outcome.is_empty() {
                        "—"
                    } else {
                        &p.outcome
                    },
                    opt(p.max_error_m, ""),
                    opt(p.final_error_m, ""),
                    p.share_below_0_2_m
                        .map(|v| format!("{:.0} %", 100.0 * v))
                        .unwrap_or_else(|| "—".into()),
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
                    if paper.outcome.is_empty() {
                        "—"
                    } else {
                        &paper.outcome
                    },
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
    s.push_str(
        "\nColumns: *path m* = length of the taught ground-truth path; *segments* = milestones reached / segments taught; \
         *progress* = how far along the taught path the robot came to rest; *final error* = distance to the taught \
         path where the robot came to rest; *<0.2 m* = share of the replayed distance within 0.2 m of the taught \
         path; *stops* = times the navigator stopped for lost features (§III-B). Per trial: `<trial>/metrics.json`, \
         `trajectory.csv`, `decisions.csv`, `trajectory.png`, `error.png`.\n",
    );
    s
}
