use std::path::Path;

use image::Rgb;
use qualnav::control::{self, Vote};

use super::figures::mse_axis_top;
use super::seeds::median_and_p90;
use super::*;
use crate::metrics::PathMetrics;
use crate::plot;
use crate::runner::{
    DecisionRow, FeatureSample, Outcome, ReplaySummary, TeachSummary, TrialResult, WallTime,
};

#[test]
fn median_and_p90_use_the_middle_and_the_nearest_rank() {
    assert_eq!(median_and_p90(vec![]), None);
    assert_eq!(median_and_p90(vec![3.0]), Some((3.0, 3.0)));
    assert_eq!(median_and_p90(vec![4.0, 1.0, 2.0, 3.0]), Some((2.5, 4.0)));
    let ten: Vec<f64> = (1..=10).rev().map(f64::from).collect();
    assert_eq!(median_and_p90(ten), Some((5.5, 9.0)));
}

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
