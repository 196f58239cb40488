//! A tiny trial end to end in the simulator: the simulated person teaches 1.5 m in the
//! test room through the nav Teacher, the nav Replayer drives it back from a perturbed
//! start, the metrics (from ground truth) say it followed the path, and the results
//! directory gets every file. Needs an off-screen wgpu adapter (llvmpipe/lavapipe
//! where there is no GPU).

use std::path::Path;

use qualnav_experiments::report::{self, SummaryRow};
use qualnav_experiments::{Outcome, TrialSpec, run_trial};

#[test]
fn tiny_trial_replays_to_the_end_of_the_taught_path_with_small_error() {
    let spec = TrialSpec::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml"))
        .unwrap();
    let mut phases = Vec::new();
    let mut last_replay_segment = 0;
    let result = run_trial(&spec, false, &mut |p| {
        if phases.last() != Some(&p.phase) {
            phases.push(p.phase);
        }
        if p.phase == "replay" {
            last_replay_segment = p.segment;
        }
    })
    .expect("trial runs");
    assert_eq!(phases, ["teach", "replay"]);
    let m = &result.metrics;
    println!("{}", serde_json::to_string_pretty(&result).unwrap());

    // Teaching: ~8 s at 0.2 m/s in 0.8 s segments.
    assert!(result.teach.segments >= 8, "{:?}", result.teach);
    assert!(
        (m.taught_length_m - 1.5).abs() < 0.25,
        "taught {} m",
        m.taught_length_m
    );
    // The taught ground truth starts at the start and follows the line.
    let first = result.taught.first().unwrap();
    assert!(
        first.x_m.abs() < 0.02 && first.y_m.abs() < 0.02,
        "{first:?}"
    );

    // Replay: every milestone reached, and it stayed on the path.
    assert_eq!(
        result.replay.outcome,
        Outcome::Finished,
        "{:?}",
        result.replay
    );
    assert_eq!(result.replay.segments_reached, result.replay.segments);
    assert_eq!(last_replay_segment + 1, result.replay.segments);
    // Started 5 cm to the side: the first error sample says so (ground truth, not nav).
    assert!(
        (result.errors[0].error_m - 0.05).abs() < 0.01,
        "{:?}",
        result.errors[0]
    );
    // Stayed on the path: the sideways distance from the taught line, all the way, stays
    // within the 5 cm start offset plus what the votes let it weave. (The distance to the
    // taught path also grows past its end, which is the stop's business, checked next.)
    let (a, b) = (
        result.taught.first().unwrap(),
        result.taught.last().unwrap(),
    );
    let len = (b.x_m - a.x_m).hypot(b.y_m - a.y_m);
    let (ux, uy) = ((b.x_m - a.x_m) / len, (b.y_m - a.y_m) / len);
    let sideways = |p: &qualnav_experiments::metrics::PoseSample| {
        (ux * (p.y_m - a.y_m) - uy * (p.x_m - a.x_m)).abs()
    };
    let max_sideways = result.replayed.iter().map(sideways).fold(0.0, f64::max);
    let rest = result.replayed.last().unwrap();
    println!(
        "max sideways {max_sideways:.3} m, at rest {:.3} m sideways, {:.3} m from the taught end; max error to the path {:.3} m",
        sideways(rest),
        m.final_to_taught_end_m,
        m.max_error_m
    );
    assert!(max_sideways < 0.15, "max sideways error {max_sideways} m");
    assert!(
        sideways(rest) < 0.15,
        "came to rest {} m to the side",
        sideways(rest)
    );
    // Where it comes to rest along the path: the last milestone is declared at least 2
    // frames after its MSE minimum, later when the level is noisy (a rise must stand out
    // of the noise), then comes the stop (0.2 m/s × 0.1 s latency + 0.2² / (2 × 0.3 m/s²)
    // ≈ 0.09 m of coasting), which can carry it past the taught end.
    assert!(
        m.final_to_taught_end_m < 0.3,
        "ended {} m from the taught end",
        m.final_to_taught_end_m
    );
    assert!(m.progress > 0.85, "progress {}", m.progress);
    assert!(m.share_below_0_2_m == 1.0, "{m:?}");
    assert!(result.replay.sim_time_s < result.replay.sim_time_limit_s);
    assert_eq!(result.decisions.len() as u64, result.replay.frames);
    let w = &result.wall;
    assert!(
        w.rendering_s > 0.0 && w.physics_s > 0.0 && w.navigation_s > 0.0,
        "{w:?}"
    );

    // Results directory: every file, complete, no temporaries left.
    let dir = tempfile::tempdir().unwrap();
    let trial_dir = dir.path().join("tiny");
    let written = report::write_trial(&trial_dir, &result).unwrap();
    for name in [
        "summary.md",
        "metrics.json",
        "trajectory.csv",
        "decisions.csv",
        "trajectory.png",
        "error.png",
        "mse.png",
        "features.png",
    ] {
        assert!(
            written.contains(&trial_dir.join(name)),
            "{name} not written"
        );
    }
    let leftovers: Vec<_> = std::fs::read_dir(&trial_dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(trial_dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(json["replay"]["outcome"], "finished");
    // serde_json's default float parsing may differ in the last bit.
    let json_max = json["metrics"]["max_error_m"].as_f64().unwrap();
    assert!(
        (json_max - m.max_error_m).abs() < 1e-12,
        "{json_max} vs {}",
        m.max_error_m
    );
    let csv = std::fs::read_to_string(trial_dir.join("trajectory.csv")).unwrap();
    assert_eq!(
        csv.lines().filter(|l| l.starts_with("teach,")).count(),
        result.taught.len()
    );
    assert_eq!(
        csv.lines().filter(|l| l.starts_with("replay,")).count(),
        result.replayed.len()
    );
    let png = image::open(trial_dir.join("trajectory.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(png.dimensions(), report::TOP_VIEW);
    // Fig. 5: one MSE point per replay frame, a milestone mark per milestone reached.
    let (mse, milestones) = report::mse_series(&result);
    assert_eq!(mse.len() as u64, result.replay.frames);
    assert_eq!(milestones.len(), result.replay.segments_reached);
    assert!(
        milestones.windows(2).all(|w| w[0] < w[1]),
        "milestones not in order: {milestones:?}"
    );
    let csv = std::fs::read_to_string(trial_dir.join("decisions.csv")).unwrap();
    assert_eq!(
        csv.lines().skip(1).filter(|l| !l.ends_with(',')).count(),
        result.replay.segments_reached,
        "milestone_frame column"
    );
    // Fig. 8: three segments spread over the run, each with tracked features.
    let segments = report::fig8_segments(&result);
    assert_eq!(segments.len(), 3, "{segments:?}");
    assert!(segments.windows(2).all(|w| w[0] < w[1]));
    let features = image::open(trial_dir.join("features.png"))
        .unwrap()
        .to_rgb8();
    // Three segments across, their y-vs-frame panels above their decision spaces.
    let (w, h) = report::FIG8_PANEL;
    assert_eq!(features.dimensions(), (3 * w, 2 * h));
    let summary = report::summary_md(&[SummaryRow::Ran(&result)], false, 1.0, 1, &result.adapter);
    assert!(
        summary.contains("| [tiny](tiny/summary.md) |") && summary.contains("**finished**"),
        "{summary}"
    );
}
