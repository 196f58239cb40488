//! What a batch leaves in `results/` (ARCHITECTURE.md, "Outputs"): per trial `metrics.json`,
//! `trajectory.csv` (taught and replayed ground truth with the error against distance),
//! `decisions.csv` (the navigator per replay frame), `trajectory.png` (top view, teach
//! vs replay, Figs. 6/9), `error.png` (error vs distance), `mse.png` (MSE of the
//! feature x-coordinates against the milestone vs frame, Fig. 5), `features.png`
//! (normalized feature coordinates vs frame for three segments and their decision
//! space, Fig. 8) and `summary.md` (the trial's numbers with its plots); and the batch's
//! `summary.md` with the paper's numbers beside the measured ones. Every file is written
//! to a temporary name in its directory and renamed into place, so an interrupted batch
//! never leaves a half-written file that looks complete.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use image::{Rgb, RgbImage};
use qualnav::control::{self, Vote};

use crate::plot::{self, Plot, Series, Style};
use crate::runner::{DecisionRow, Outcome, TrialResult};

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
    let mut s = String::from(
        "frame,time_s,segment,state,command,n_left,n_right,tracked,stored,mse_px2,milestone_frame\n",
    );
    for d in &r.decisions {
        let _ = writeln!(
            s,
            "{},{:.4},{},{},{},{},{},{},{},{},{}",
            d.frame,
            d.time_s,
            d.segment,
            d.state,
            d.command,
            d.n_left,
            d.n_right,
            d.tracked,
            d.stored,
            d.mse_px2.map(|m| format!("{m:.3}")).unwrap_or_default(),
            d.milestone_frame.map(|f| f.to_string()).unwrap_or_default()
        );
    }
    s
}

/// Fig. 5's data: `(frame, MSE px²)` for every replay frame (NaN where no feature was
/// tracked) and the frames where milestones were found (the MSE minima).
pub fn mse_series(r: &TrialResult) -> (Vec<[f64; 2]>, Vec<f64>) {
    let points = r
        .decisions
        .iter()
        .map(|d| [d.frame as f64, d.mse_px2.map_or(f64::NAN, f64::from)])
        .collect();
    let milestones = r
        .decisions
        .iter()
        .filter_map(|d| d.milestone_frame.map(|f| f as f64))
        .collect();
    (points, milestones)
}

/// The top of the MSE axis: the largest value, unless a few spikes (acquisitions far
/// from the stored positions) would flatten everything else — then 1.2 × the 98th
/// percentile, and the spikes are drawn at the edge. Returns the top and whether it
/// clips.
fn mse_axis_top(values: &[f64]) -> (f64, bool) {
    let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return (1.0, false);
    }
    v.sort_by(f64::total_cmp);
    let max = v[v.len() - 1];
    let p98 = v[((v.len() - 1) as f64 * 0.98).round() as usize];
    if max > 2.0 * p98 && p98 > 0.0 {
        (1.2 * p98, true)
    } else {
        (max.max(1e-3) * 1.05, false)
    }
}

/// Fig. 5: the MSE between the current and the milestone feature x-coordinates vs
/// frame, milestones marked; with more than eight milestones a second panel zooms in
/// on five segments in the middle of the run.
pub fn mse_figure(r: &TrialResult) -> RgbImage {
    let (points, milestones) = mse_series(r);
    let values: Vec<f64> = points.iter().map(|p| p[1]).collect();
    let (top, clipped) = mse_axis_top(&values);
    let panel = |title: &str, pts: &[[f64; 2]], x_range: Option<[f64; 2]>| {
        plot::render(
            &Plot {
                title,
                x_label: "REPLAY FRAME",
                y_label: "MSE (PX2)",
                x_range,
                y_range: Some([0.0, top]),
                vertical_lines_x: &milestones,
                width: 1000,
                height: 400,
                ..Plot::default()
            },
            &[Series {
                points: pts,
                color: plot::RED,
                label: "MSE OF X VS MILESTONE",
                style: Style::Line,
            }],
        )
    };
    let clip_note = if clipped {
        format!(", ABOVE {top:.0} CLIPPED")
    } else {
        String::new()
    };
    let title = format!("{} MSE VS FRAME, DASHED: MILESTONES{clip_note}", r.name);
    let whole = panel(&title, &points, None);
    if milestones.len() <= 8 {
        return whole;
    }
    // Five segments around the middle: from the milestone before to the one after.
    let mid = milestones.len() / 2;
    let (a, b) = (
        milestones[mid - 3],
        milestones[(mid + 2).min(milestones.len() - 1)],
    );
    let zoom: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0] >= a && p[0] <= b)
        .collect();
    let title = format!("ZOOM: FRAMES {a:.0} TO {b:.0}");
    let detail = panel(&title, &zoom, Some([a, b]));
    plot::tile(&[whole, detail], 1)
}

/// The segments Fig. 8 shows: three spread over the replay (at 20 %, 50 % and 80 % of
/// the segments that were driven with features for at least 3 frames), like the
/// paper's a, b and c.
pub fn fig8_segments(r: &TrialResult) -> Vec<usize> {
    let mut frames_with_features: Vec<(usize, usize)> = Vec::new();
    for d in r.decisions.iter().filter(|d| !d.features.is_empty()) {
        match frames_with_features.last_mut() {
            Some((seg, n)) if *seg == d.segment => *n += 1,
            _ => frames_with_features.push((d.segment, 1)),
        }
    }
    let mut candidates: Vec<usize> = frames_with_features
        .iter()
        .filter(|(_, n)| *n >= 3)
        .map(|(s, _)| *s)
        .collect();
    candidates.dedup();
    if candidates.len() <= 3 {
        return candidates;
    }
    let last = (candidates.len() - 1) as f64;
    let mut picked: Vec<usize> = [0.2, 0.5, 0.8]
        .iter()
        .map(|q| candidates[(q * last).round() as usize])
        .collect();
    picked.dedup();
    picked
}

/// The frame of a segment that Fig. 8's bottom panel shows: its second frame with
/// tracked features (the paper's "frame 2 of each segment"), or its first if it has
/// only one.
fn fig8_snapshot(r: &TrialResult, segment: usize) -> Option<&DecisionRow> {
    let mut rows = r
        .decisions
        .iter()
        .filter(|d| d.segment == segment && !d.features.is_empty());
    let first = rows.next();
    rows.next().or(first)
}

/// Where the robot was (replayed ground truth, x and y) at the snapshot frame of each of
/// Fig. 8's segments: the locations a, b, c marked in the top view (Fig. 6).
pub fn fig8_locations(r: &TrialResult) -> Vec<(usize, [f64; 2])> {
    fig8_segments(r)
        .into_iter()
        .filter_map(|segment| {
            let t = fig8_snapshot(r, segment)?.time_s;
            let p = r
                .replayed
                .iter()
                .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))?;
            Some((segment, [p.x_m, p.y_m]))
        })
        .collect()
}

/// Background of Fig. 8's top panels: the bands of eq. (1).
fn band(_x: f64, y: f64) -> Option<Rgb<u8>> {
    Some(if y < 0.0 {
        Rgb([250, 222, 222])
    } else if y <= 1.0 {
        Rgb([236, 236, 236])
    } else {
        Rgb([220, 230, 250])
    })
}

fn vote_color(v: Vote) -> Rgb<u8> {
    match v {
        Vote::Left => plot::RED,
        Vote::Right => plot::BLUE,
        Vote::None => plot::GRAY,
    }
}

/// Fig. 8: for three segments, the normalized coordinate y of eq. (1) of every tracked
/// feature vs frame (y < 0 votes turn left, 0..1 no turn, > 1 turn right; coloured by
/// the vote cast, which also honours the dead zone), and below each, the features of
/// the segment's second frame in the decision space of Fig. 4 (u_d across, u_t up),
/// shaded by the vote the rule gives there.
pub fn features_figure(r: &TrialResult) -> RgbImage {
    let segments = fig8_segments(r);
    if segments.is_empty() {
        let title = format!("{} NO SEGMENT WITH TRACKED FEATURES", r.name);
        return plot::render(
            &Plot {
                title: &title,
                width: 480,
                height: 360,
                ..Plot::default()
            },
            &[],
        );
    }
    let half_width = r
        .decisions
        .iter()
        .flat_map(|d| d.features.iter())
        .map(|f| f.u_current.abs().max(f.u_milestone.abs()))
        .filter(|u| u.is_finite())
        .fold(20.0f32, f32::max);
    let half = f64::from((half_width / 20.0).ceil() * 20.0);
    let dead_zone_px = r.dead_zone_px;
    let region = move |u_d: f64, u_t: f64| -> Option<Rgb<u8>> {
        Some(match control::vote(u_t as f32, u_d as f32, dead_zone_px) {
            Vote::Left => Rgb([250, 222, 222]),
            Vote::Right => Rgb([220, 230, 250]),
            Vote::None => Rgb([236, 236, 236]),
        })
    };
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for (k, &segment) in segments.iter().enumerate() {
        let rows: Vec<&DecisionRow> = r
            .decisions
            .iter()
            .filter(|d| d.segment == segment && !d.features.is_empty())
            .collect();
        let mut by_vote: [Vec<[f64; 2]>; 3] = Default::default();
        for d in &rows {
            for f in &d.features {
                by_vote[vote_slot(f.vote)].push([d.frame as f64, f64::from(f.normalized)]);
            }
        }
        let letter = ['A', 'B', 'C'][k.min(2)];
        let title = format!("({letter}) SEGMENT {segment}: Y VS FRAME");
        let series = vote_series(&by_vote, 2.5);
        let (f0, f1) = (
            rows.first().map_or(0.0, |d| d.frame as f64),
            rows.last().map_or(1.0, |d| d.frame as f64),
        );
        top.push(plot::render(
            &Plot {
                title: &title,
                x_label: "REPLAY FRAME",
                y_label: "NORMALIZED Y",
                x_range: Some([f0 - 0.5, f1 + 0.5]),
                y_range: Some([-1.5, 2.5]),
                shade: Some(&band),
                width: 480,
                height: 360,
                ..Plot::default()
            },
            &series,
        ));
        let snapshot = fig8_snapshot(r, segment);
        let mut by_vote: [Vec<[f64; 2]>; 3] = Default::default();
        if let Some(d) = snapshot {
            for f in &d.features {
                by_vote[vote_slot(f.vote)].push([f64::from(f.u_milestone), f64::from(f.u_current)]);
            }
        }
        let title = format!(
            "({letter}) FRAME {}: UT VS UD (PX)",
            snapshot.map_or(0, |d| d.frame)
        );
        bottom.push(plot::render(
            &Plot {
                title: &title,
                x_label: "UD: MILESTONE X (PX)",
                y_label: "UT (PX)",
                x_range: Some([-half, half]),
                y_range: Some([-half, half]),
                shade: Some(&region),
                width: 480,
                height: 360,
                ..Plot::default()
            },
            &vote_series(&by_vote, 3.0),
        ));
    }
    let columns = top.len();
    top.extend(bottom);
    plot::tile(&top, columns)
}

fn vote_slot(v: Vote) -> usize {
    match v {
        Vote::Left => 0,
        Vote::None => 1,
        Vote::Right => 2,
    }
}

fn vote_series(by_vote: &[Vec<[f64; 2]>; 3], radius: f64) -> [Series<'_>; 3] {
    let labels = ["LEFT", "NONE", "RIGHT"];
    let votes = [Vote::Left, Vote::None, Vote::Right];
    std::array::from_fn(|i| Series {
        points: &by_vote[i],
        color: vote_color(votes[i]),
        label: labels[i],
        style: Style::Dots(radius),
    })
}

/// Writes one trial's files into `dir`; returns the paths written.
pub fn write_trial(dir: &Path, r: &TrialResult) -> Result<Vec<PathBuf>, ReportError> {
    write_trial_with_recording(dir, r, None)
}

/// [`write_trial`], and the trial's `summary.md` links `recording` (a Rerun `.rrd` file
/// written for this run; relative to `dir` when it lies inside it).
pub fn write_trial_with_recording(
    dir: &Path,
    r: &TrialResult,
    recording: Option<&Path>,
) -> Result<Vec<PathBuf>, ReportError> {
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
    // The segments of Fig. 8 where the replay drove them, lettered as there.
    let locations = fig8_locations(r);
    let letters: Vec<String> = locations
        .iter()
        .zip(["A", "B", "C"])
        .map(|((segment, _), l)| format!("{l} ({segment})"))
        .collect();
    let marks: Vec<plot::Annotation> = locations
        .iter()
        .zip(&letters)
        .map(|((_, at), text)| plot::Annotation {
            at: *at,
            text,
            color: plot::GREEN,
        })
        .collect();
    let top = plot::render(
        &Plot {
            title: &title,
            x_label: "X (M)",
            y_label: "Y (M)",
            equal_aspect: true,
            annotations: &marks,
            width: 800,
            height: 640,
            ..Plot::default()
        },
        &[
            Series {
                points: &teach,
                color: plot::BLUE,
                label: "TEACH",
                style: Style::Line,
            },
            Series {
                points: &replay,
                color: plot::RED,
                label: "REPLAY",
                style: Style::Line,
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
            reference_y: Some(0.2),
            width: 800,
            height: 400,
            ..Plot::default()
        },
        &[Series {
            points: &err,
            color: plot::RED,
            label: "DISTANCE TO TAUGHT PATH",
            style: Style::Line,
        }],
    );
    let p = dir.join("error.png");
    png(&p, &ep)?;
    written.push(p);
    let p = dir.join("mse.png");
    png(&p, &mse_figure(r))?;
    written.push(p);
    let p = dir.join("features.png");
    png(&p, &features_figure(r))?;
    written.push(p);
    let p = dir.join("summary.md");
    write_atomic(&p, trial_md(r, recording).as_bytes())?;
    written.push(p);
    // metrics.json last: its presence marks a complete trial directory.
    write_atomic(&json_path, json.as_bytes())?;
    written.push(json_path);
    Ok(written)
}

/// The trial's own `summary.md`: its numbers beside the paper's, its plots, and the Rerun
/// recording when one was written.
pub fn trial_md(r: &TrialResult, recording: Option<&Path>) -> String {
    let m = &r.metrics;
    let mut s = String::new();
    let _ = writeln!(s, "# {} — {}\n", r.name, r.description);
    if r.quick {
        s.push_str("**Quick run (`--quick`): cut to its first metres; not comparable with the paper.**\n\n");
    }
    let _ = writeln!(
        s,
        "Scene `{}`, camera `{}`, renderer {}.\n",
        r.scene, r.camera, r.adapter
    );
    s.push_str("| | paper | measured |\n|---|---|---|\n");
    let p = &r.paper;
    let _ = writeln!(
        s,
        "| outcome | {} | **{}** ({}/{} segments, {} stops) |",
        p.outcome_text(),
        r.replay.outcome.as_str(),
        r.replay.segments_reached,
        r.replay.segments,
        r.replay.stops
    );
    let _ = writeln!(
        s,
        "| max error m | {} | {:.3} |",
        opt(p.max_error_m, ""),
        m.max_error_m
    );
    let _ = writeln!(
        s,
        "| final error m | {} | {:.3} |",
        opt(p.final_error_m, ""),
        m.final_error_m
    );
    let _ = writeln!(
        s,
        "| share < 0.2 m | {} | {:.0} % |",
        p.share_below_0_2_m
            .map(|v| format!("{:.0} %", 100.0 * v))
            .unwrap_or_else(|| "—".into()),
        100.0 * m.share_below_0_2_m
    );
    let _ = writeln!(
        s,
        "| progress along the taught path | — | {:.0} % |",
        100.0 * m.progress
    );
    let _ = writeln!(
        s,
        "| frames teach + replay | — | {} + {} |\n",
        r.teach.frames, r.replay.frames
    );
    s.push_str("## Paths (Figs. 6, 9)\n\n![top view](trajectory.png)\n\n![error vs distance](error.png)\n\n");
    s.push_str(
        "## Milestones (Fig. 5)\n\nMSE of the tracked features' x-coordinates against the milestone \
         image, per replay frame; dashed lines: the frames where milestones were found (the MSE minima).\n\n\
         ![MSE vs frame](mse.png)\n\n",
    );
    let segments: Vec<String> = fig8_segments(r).iter().map(|s| s.to_string()).collect();
    let _ = writeln!(
        s,
        "## Decisions (Fig. 8)\n\nTop: the normalized coordinate y of eq. (1) of every tracked feature \
         vs frame for segments {} (y < 0: turn left, 0..1: no turn, > 1: turn right; colour = the vote \
         cast: red left, blue right, gray none, which also honours the {:.0} px dead zone; values \
         beyond the axis at its edge). Bottom: each segment's second frame in the decision space \
         (u_d across, u_t up, shaded by the vote the rule gives there).\n\n![features](features.png)\n",
        if segments.is_empty() {
            "— (none had tracked features)".to_string()
        } else {
            segments.join(", ")
        },
        r.dead_zone_px
    );
    let c = &r.census;
    let _ = writeln!(
        s,
        "## Feature census\n\nWhat the features lay on (ray casts from the camera through each \
         feature into the simulated scene). Off target: stored features found at a replay segment \
         start more than {:.0} px from where their taught 3D point projects — matched onto \
         something else. Off target: {} of {} found.\n\n{}",
        crate::census::OFF_TARGET_PX,
        c.replay_off_target.total(),
        c.replay_found.total(),
        crate::census::census_md(c)
    );
    s.push_str("## Files\n\n`metrics.json`, `trajectory.csv`, `decisions.csv` (per replay frame: segment, state, command, N_L, N_R, tracked, stored, MSE, milestone frame).\n");
    if let Some(rec) = recording {
        let _ = writeln!(
            s,
            "\nRerun recording: [`{0}`]({0}) — open it with `rerun {0}` (viewer: `pip install rerun-sdk==0.36.3`).",
            rec.display()
        );
    }
    s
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
         finished runs. Census over all seeds: where the stored features lay, and the share of those found at \
         replay segment starts that were off target. Per seed: outcome, segments reached, max / final error m.\n\n\
         | trial | paper: outcome | finished | max error | final error | stored on | off target | per seed |\n\
         |---|---|---|---|---|---|---|---|\n",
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
        let mut stored = crate::census::SurfaceCounts::default();
        let (mut found, mut off) = (0, 0);
        for r in &ran {
            stored.merge(&r.census.teach_stored);
            found += r.census.replay_found.total();
            off += r.census.replay_off_target.total();
        }
        let off_target = if found == 0 {
            "—".to_string()
        } else {
            format!("{:.0} % of {found}", 100.0 * off as f64 / found as f64)
        };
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
            "| {} | {} | **{}/{}** | {max_error} | {final_error} | {} | {off_target} | {} |",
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
fn median_and_p90(mut values: Vec<f64>) -> Option<(f64, f64)> {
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
                    "| [{}]({}/summary.md) | {:.1} | {} | {} / {} / {} | **{}** | {}/{} | {:.0} % | {:.3} | {:.3} | {:.0} % | {} | {}+{} | {:.0} ({:.0} / {:.0} / {:.0}) |",
                    r.name,
                    r.name,
                    m.taught_length_m,
                    p.outcome_text(),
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
             starts; *off target* = found more than 3 px from where their taught point projects.\n\n\
             | trial | stored | found at segment starts | off target |\n|---|---|---|---|\n",
        );
        for r in ran {
            let c = &r.census;
            let found = c.replay_found.total();
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                r.name,
                c.teach_stored.shares(),
                c.replay_found.shares(),
                if found == 0 {
                    "—".to_string()
                } else {
                    format!(
                        "{} of {found} ({:.0} %)",
                        c.replay_off_target.total(),
                        100.0 * c.replay_off_target.total() as f64 / found as f64
                    )
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_p90_use_the_middle_and_the_nearest_rank() {
        assert_eq!(median_and_p90(vec![]), None);
        assert_eq!(median_and_p90(vec![3.0]), Some((3.0, 3.0)));
        assert_eq!(median_and_p90(vec![4.0, 1.0, 2.0, 3.0]), Some((2.5, 4.0)));
        let ten: Vec<f64> = (1..=10).rev().map(f64::from).collect();
        assert_eq!(median_and_p90(ten), Some((5.5, 9.0)));
    }
    use crate::metrics::PathMetrics;
    use crate::runner::{
        FeatureSample, Outcome, ReplaySummary, TeachSummary, TrialResult, WallTime,
    };

    /// A replay of `segments` segments of 10 frames: the MSE falls linearly to the
    /// milestone and jumps back up at the next segment; the features have fixed
    /// normalized coordinates chosen per vote.
    fn synthetic(segments: usize) -> TrialResult {
        let mut decisions = Vec::new();
        for seg in 0..segments {
            for k in 0..10u64 {
                let frame = seg as u64 * 10 + k;
                // Three features: left (y = -0.5), none (y = 0.5), right (y = 1.5).
                let features = vec![
                    FeatureSample {
                        index: 0,
                        u_current: -20.0,
                        u_milestone: 40.0,
                        normalized: control::normalized(-20.0, 40.0),
                        vote: control::vote(-20.0, 40.0, 5.0),
                    },
                    FeatureSample {
                        index: 1,
                        u_current: 20.0,
                        u_milestone: 40.0,
                        normalized: control::normalized(20.0, 40.0),
                        vote: control::vote(20.0, 40.0, 5.0),
                    },
                    FeatureSample {
                        index: 2,
                        u_current: 60.0,
                        u_milestone: 40.0,
                        normalized: control::normalized(60.0, 40.0),
                        vote: control::vote(60.0, 40.0, 5.0),
                    },
                ];
                decisions.push(DecisionRow {
                    frame,
                    time_s: frame as f64 / 15.0,
                    segment: seg,
                    state: "driving",
                    command: "straight",
                    n_left: 1,
                    n_right: 1,
                    tracked: 3,
                    stored: 3,
                    mse_px2: Some(100.0 - 10.0 * k as f32),
                    milestone_frame: (k == 9).then_some(frame),
                    features,
                });
            }
        }
        let metrics = PathMetrics {
            taught_length_m: 1.0,
            replayed_length_m: 1.0,
            max_error_m: 0.1,
            mean_error_m: 0.05,
            final_error_m: 0.02,
            final_to_taught_end_m: 0.02,
            share_below_0_2_m: 1.0,
            progress: 1.0,
        };
        TrialResult {
            census: Default::default(),
            name: "synthetic".into(),
            description: "test".into(),
            scene: "room.toml".into(),
            camera: "webcam".into(),
            adapter: "none".into(),
            quick: false,
            path_length_m: 1.0,
            teach: TeachSummary {
                frames: 10,
                segments,
                sim_time_s: 1.0,
                mean_features: 3.0,
            },
            replay: ReplaySummary {
                outcome: Outcome::Finished,
                frames: decisions.len() as u64,
                segments_reached: segments,
                segments,
                stops: 0,
                sim_time_s: 1.0,
                sim_time_limit_s: 10.0,
            },
            metrics,
            wall: WallTime::default(),
            paper: Default::default(),
            dead_zone_px: 5.0,
            taught: Vec::new(),
            replayed: Vec::new(),
            errors: Vec::new(),
            decisions,
        }
    }

    /// The across-seeds table counts the finished seeds and lists each seed's run.
    #[test]
    fn seeds_table_counts_finished_seeds_and_lists_each_run() {
        let finished = synthetic(4);
        let mut lost = synthetic(4);
        lost.replay.outcome = Outcome::Lost;
        lost.replay.segments_reached = 2;
        lost.metrics.max_error_m = 0.734;
        let groups = [SeedRuns {
            name: "parking-lot".into(),
            paper: Default::default(),
            runs: vec![(1, Ok(&lost)), (2, Ok(&finished)), (3, Err("no adapter"))],
        }];
        let md = seeds_md(&groups);
        let row = md
            .lines()
            .find(|l| l.starts_with("| parking-lot |"))
            .expect("a row for the trial");
        assert!(row.contains("**1/3**"), "{row}");
        assert!(
            row.contains("1: lost 2/4, 0.73 / 0.02 · 2: finished 4/4, 0.10 / 0.02 · 3: not run"),
            "{row}"
        );
    }

    #[test]
    fn the_synthetic_features_vote_as_their_band_says() {
        let r = synthetic(1);
        let f = &r.decisions[0].features;
        assert_eq!(
            f.iter().map(|f| f.vote).collect::<Vec<_>>(),
            [Vote::Left, Vote::None, Vote::Right]
        );
        assert!(f[0].normalized < 0.0 && (0.0..=1.0).contains(&f[1].normalized));
        assert!(f[2].normalized > 1.0);
    }

    #[test]
    fn mse_series_has_a_point_per_frame_and_the_milestones() {
        let r = synthetic(4);
        let (points, milestones) = mse_series(&r);
        assert_eq!(points.len(), 40);
        assert_eq!(points[3], [3.0, 70.0]);
        assert_eq!(milestones, [9.0, 19.0, 29.0, 39.0]);
        let img = mse_figure(&r);
        // One panel up to 8 milestones; the MSE's red line and gray milestone dashes.
        assert_eq!(img.dimensions(), (1000, 400));
        let red = img.pixels().filter(|p| **p == plot::RED).count();
        let gray = img.pixels().filter(|p| **p == plot::GRAY).count();
        assert!(red > 500, "{red} red pixels");
        assert!(gray > 4 * 60, "{gray} gray pixels: milestone marks missing");
        // More than 8 milestones: a zoomed second panel.
        assert_eq!(mse_figure(&synthetic(12)).dimensions(), (1000, 800));
    }

    #[test]
    fn a_single_spike_is_clipped_not_flattening_the_mse_axis() {
        let mut values: Vec<f64> = (0..200).map(|i| f64::from(i % 10)).collect();
        values.push(5000.0);
        let (top, clipped) = mse_axis_top(&values);
        assert!(clipped && top < 20.0, "{top}");
        let (top, clipped) = mse_axis_top(&[1.0, 2.0, 3.0]);
        assert!(!clipped && top >= 3.0, "{top}");
    }

    #[test]
    fn fig8_picks_three_spread_segments_and_draws_each_vote_in_its_band() {
        let r = synthetic(11);
        assert_eq!(fig8_segments(&r), [2, 5, 8]);
        assert_eq!(fig8_segments(&synthetic(2)), [0, 1]);
        let img = features_figure(&r);
        assert_eq!(img.dimensions(), (3 * 480, 2 * 360));
        // Top-left panel: y axis [-1.5, 2.5] over the plot area (rows 40..310): each
        // vote's dots lie in the band of its normalized coordinate.
        let area_h = 360.0 - 40.0 - 50.0;
        let row_of = |y: f64| (40.0 + (1.0 - (y + 1.5) / 4.0) * area_h).round() as u32;
        let count = |color: Rgb<u8>, y: f64| {
            let row = row_of(y);
            (row - 3..=row + 3)
                .flat_map(|py| (70..460).map(move |px| (px, py)))
                .filter(|&(px, py)| *img.get_pixel(px, py) == color)
                .count()
        };
        assert!(count(plot::RED, -0.5) > 20, "left votes not at y = -0.5");
        assert!(count(plot::GRAY, 0.5) > 20, "no votes not at y = 0.5");
        assert!(count(plot::BLUE, 1.5) > 20, "right votes not at y = 1.5");
        assert_eq!(count(plot::RED, 1.5), 0);
        assert_eq!(count(plot::BLUE, -0.5), 0);
    }

    #[test]
    fn trial_summary_links_the_plots_and_the_recording() {
        let md = trial_md(&synthetic(3), None);
        for s in ["trajectory.png", "error.png", "mse.png", "features.png"] {
            assert!(md.contains(&format!("]({s})")), "summary lacks {s}:\n{md}");
        }
        assert!(!md.contains(".rrd"), "{md}");
        let md = trial_md(&synthetic(3), Some(Path::new("recording.rrd")));
        for s in ["[`recording.rrd`](recording.rrd)", "rerun recording.rrd"] {
            assert!(md.contains(s), "summary lacks {s}:\n{md}");
        }
    }
}
