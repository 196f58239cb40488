//! One trial's directory: `metrics.json`, `trajectory.csv`, `decisions.csv`, the plots
//! and the trial's `summary.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use qualnav_files::write_atomic;

use super::ReportError;
use super::figures::{features_figure, fig8_locations, fig8_segments, mse_figure};
use super::markdown::{opt, share};
use crate::plot::{self, Plot, Series, Style};
use crate::runner::TrialResult;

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
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io {
        path: dir.to_path_buf(),
        source,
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
    write_png(&p, &top)?;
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
    write_png(&p, &ep)?;
    written.push(p);
    let p = dir.join("mse.png");
    write_png(&p, &mse_figure(r))?;
    written.push(p);
    let p = dir.join("features.png");
    write_png(&p, &features_figure(r))?;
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
        share(p.share_below_0_2_m),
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
