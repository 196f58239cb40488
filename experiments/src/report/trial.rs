//! One trial's directory: `metrics.json`, `trajectory.csv`, `decisions.csv`, the plots
//! and the trial's `summary.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use qualnav_files::{Fixed, write_atomic, write_csv_atomic};
use serde::Serialize;

use super::ReportError;
use super::figures::{error_figure, features_figure, fig8_segments, mse_figure, top_view_figure};
use super::loss::loss_account;
use super::markdown::{opt, share};
use crate::exposure::ImageStats;
use crate::metrics::{ErrorSample, PoseSample};
use crate::runner::TrialResult;

/// A row of `trajectory.csv`: one pose sample, `phase` = teach or replay; replay rows
/// carry the distance travelled and the error, teach rows leave them empty.
#[derive(Serialize)]
struct TrajectoryRow {
    phase: &'static str,
    time_s: Fixed<4>,
    x_m: Fixed<4>,
    y_m: Fixed<4>,
    z_m: Fixed<4>,
    yaw_deg: Fixed<3>,
    distance_m: Option<Fixed<4>>,
    error_m: Option<Fixed<4>>,
}

const TRAJECTORY_HEADER: &[&str] = &[
    "phase",
    "time_s",
    "x_m",
    "y_m",
    "z_m",
    "yaw_deg",
    "distance_m",
    "error_m",
];

fn trajectory_rows(r: &TrialResult) -> impl Iterator<Item = TrajectoryRow> + '_ {
    let row = |phase, p: &PoseSample, e: Option<&ErrorSample>| TrajectoryRow {
        phase,
        time_s: Fixed(p.time_s),
        x_m: Fixed(p.x_m),
        y_m: Fixed(p.y_m),
        z_m: Fixed(p.z_m),
        yaw_deg: Fixed(p.yaw_deg),
        distance_m: e.map(|e| Fixed(e.distance_m)),
        error_m: e.map(|e| Fixed(e.error_m)),
    };
    let teach = r.taught.iter().map(move |p| row("teach", p, None));
    let replay = r
        .replayed
        .iter()
        .zip(&r.errors)
        .map(move |(p, e)| row("replay", p, Some(e)));
    teach.chain(replay)
}

/// A row of `decisions.csv`: the navigator on one replay frame.
#[derive(Serialize)]
struct DecisionCsvRow {
    frame: u64,
    time_s: Fixed<4>,
    segment: usize,
    state: &'static str,
    command: &'static str,
    n_left: usize,
    n_right: usize,
    tracked: usize,
    stored: usize,
    mse_px2: Option<Fixed<3>>,
    milestone_frame: Option<u64>,
}

const DECISIONS_HEADER: &[&str] = &[
    "frame",
    "time_s",
    "segment",
    "state",
    "command",
    "n_left",
    "n_right",
    "tracked",
    "stored",
    "mse_px2",
    "milestone_frame",
];

fn decision_rows(r: &TrialResult) -> impl Iterator<Item = DecisionCsvRow> + '_ {
    r.decisions.iter().map(|d| DecisionCsvRow {
        frame: d.frame,
        time_s: Fixed(d.time_s),
        segment: d.segment,
        state: d.state,
        command: d.command,
        n_left: d.n_left,
        n_right: d.n_right,
        tracked: d.tracked,
        stored: d.stored,
        mse_px2: d.mse_px2.map(|m| Fixed(f64::from(m))),
        milestone_frame: d.milestone_frame,
    })
}

/// Encodes `img` as PNG and writes it atomically.
pub fn write_png(path: &Path, img: &image::RgbImage) -> Result<(), ReportError> {
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| ReportError::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    Ok(write_atomic(path, &bytes)?)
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
    // `write_atomic` wants the directory to exist; a trial's directory is ours to make.
    qualnav_files::create_dir_all(dir)?;
    let p = dir.join("trajectory.csv");
    write_csv_atomic(&p, TRAJECTORY_HEADER, trajectory_rows(r))?;
    written.push(p);
    let p = dir.join("decisions.csv");
    write_csv_atomic(&p, DECISIONS_HEADER, decision_rows(r))?;
    written.push(p);
    let figures = [
        ("trajectory.png", top_view_figure(r)?),
        ("error.png", error_figure(r)?),
        ("mse.png", mse_figure(r)?),
        ("features.png", features_figure(r)?),
    ];
    for (name, img) in &figures {
        let p = dir.join(name);
        write_png(&p, img)?;
        written.push(p);
    }
    let p = dir.join("summary.md");
    write_atomic(&p, trial_md(r, recording).as_bytes())?;
    written.push(p);
    // metrics.json last: its presence marks a complete trial directory.
    write_atomic(&json_path, json.as_bytes())?;
    written.push(json_path);
    Ok(written)
}

/// "mean / contrast / gain×" of one frame's (or a median's) statistics.
fn stats(s: &ImageStats) -> String {
    format!(
        "{:.0} / {:.1} / {:.1}×",
        s.mean_gray, s.rms_contrast, s.analog_gain
    )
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
        share(p.share_below_0_2_m),
        100.0 * m.share_below_0_2_m
    );
    let _ = writeln!(
        s,
        "| progress along the taught path | — | {:.0} % |",
        100.0 * m.progress
    );
    // Few stored features is how a world too dark or too bare to teach shows (paper §V-B,
    // dusk): each replay segment starts from what its segment stored.
    let _ = writeln!(
        s,
        "| features stored per taught segment, mean | — | {:.1} |",
        r.teach.mean_features
    );
    // The lack of contrast of the paper's dusk failure (§V-B): teaching's frames against
    // the replay's, and where the replay ended.
    let (te, re) = (&r.teach.exposure, &r.replay.exposure);
    let _ = writeln!(
        s,
        "| frame mean gray / RMS contrast / sensor gain (noise ×), medians: teach → replay \
         (replay's last frame) | — | {} → {} ({}) |",
        stats(&te.median),
        stats(&re.median),
        stats(&re.last)
    );
    let _ = writeln!(
        s,
        "| frames teach + replay | — | {} + {} |\n",
        r.teach.frames, r.replay.frames
    );
    if let Some(loss) = loss_account(&r.decisions) {
        let _ = writeln!(s, "{}\n", loss.sentence(r.replay.segments));
    }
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
         something else. Mistracked while teaching: stored features whose milestone position is \
         off target in the same way — the tracker carried them onto something else during their \
         segment, so the route stores a wrong correspondence. Dropped while teaching: selected \
         features the tracker lost before the milestone (already off target: farther than that \
         from their point where last tracked). On a depth edge: the feature's tracking window \
         spanned two surfaces at different depths where it was taught (a leaf against what lies \
         behind it), so its corner is no point of either and drifts off its point with the \
         parallax even when tracked well; the other off-target features were carried off a point \
         of one surface. Features taught on the sky have no 3D point and \
         are not checked. Dropped while teaching: {}. Mistracked while teaching: {}; off target \
         at replay segment starts: {}.\n\n{}",
        crate::census::OFF_TARGET_PX,
        c.dropped_text(),
        c.mistracked_text(),
        c.off_target_text(),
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

#[cfg(test)]
mod tests {
    use super::*;
    use qualnav_files::header_of;

    #[test]
    fn csv_headers_name_the_record_fields() {
        let pose = PoseSample {
            time_s: 0.0,
            x_m: 0.0,
            y_m: 0.0,
            z_m: 0.0,
            yaw_deg: 0.0,
        };
        let error = ErrorSample {
            time_s: 0.0,
            distance_m: 0.0,
            error_m: 0.0,
        };
        let r = TrajectoryRow {
            phase: "teach",
            time_s: Fixed(pose.time_s),
            x_m: Fixed(pose.x_m),
            y_m: Fixed(pose.y_m),
            z_m: Fixed(pose.z_m),
            yaw_deg: Fixed(pose.yaw_deg),
            distance_m: Some(Fixed(error.distance_m)),
            error_m: None,
        };
        assert_eq!(header_of(&r), TRAJECTORY_HEADER);
        let d = DecisionCsvRow {
            frame: 0,
            time_s: Fixed(0.0),
            segment: 0,
            state: "driving",
            command: "straight",
            n_left: 0,
            n_right: 0,
            tracked: 0,
            stored: 0,
            mse_px2: None,
            milestone_frame: None,
        };
        assert_eq!(header_of(&d), DECISIONS_HEADER);
    }
}
