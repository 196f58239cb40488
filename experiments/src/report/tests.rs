use std::path::Path;

use image::{Rgb, RgbImage};
use qualnav::control::{self, Vote};

use super::figures::{
    ERROR_PLOT, FIG8_PANEL, LEFT_SHADE, MSE_PANEL, NONE_SHADE, RIGHT_SHADE, TOP_VIEW, mse_axis_top,
};
use super::seeds::median_and_p90;
use super::*;
use crate::charts::test_util::{assert_panel_text, count, dark};
use crate::charts::xy;
use crate::metrics::{ErrorSample, PathMetrics, PoseSample};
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
            exposure: Default::default(),
        },
        replay: ReplaySummary {
            outcome: Outcome::Finished,
            frames: decisions.len() as u64,
            segments_reached: segments,
            segments,
            stops: 0,
            sim_time_s: 1.0,
            sim_time_limit_s: 10.0,
            exposure: Default::default(),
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

/// Pixels of `img` in `rect` of colour `c`.
fn pixels_of(img: &RgbImage, rect: (u32, u32, u32, u32), c: Rgb<u8>) -> usize {
    count(img, rect, move |p| p == c.0)
}

#[test]
fn mse_figure_draws_the_mse_and_the_milestones_with_its_text() {
    let r = synthetic(4);
    let (points, milestones) = mse_series(&r);
    assert_eq!(points.len(), 40);
    assert_eq!(points[3], [3.0, 70.0]);
    assert_eq!(milestones, [9.0, 19.0, 29.0, 39.0]);
    let img = mse_figure(&r).unwrap();
    // One panel up to 8 milestones; the MSE's red line and gray milestone dashes.
    let (w, h) = MSE_PANEL;
    assert_eq!(img.dimensions(), (w, h));
    assert_panel_text(&img, (0, 0, w, h));
    let whole = (0, 0, w, h);
    let red = pixels_of(&img, whole, xy::RED);
    let gray = pixels_of(&img, whole, xy::GRAY);
    assert!(red > 500, "{red} red pixels");
    assert!(
        gray > 4 * 100,
        "{gray} gray pixels: milestone marks missing"
    );
    // More than 8 milestones: a zoomed second panel, with its own text.
    let two = mse_figure(&synthetic(12)).unwrap();
    assert_eq!(two.dimensions(), (w, 2 * h));
    assert_panel_text(&two, (0, h, w, h));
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

/// Of the pixels of colour `dot` in `rect`, how many have each background `shades`
/// 9 px to their right (past the dot's edge).
fn backgrounds(
    img: &RgbImage,
    rect: (u32, u32, u32, u32),
    dot: Rgb<u8>,
    shades: [Rgb<u8>; 3],
) -> [usize; 3] {
    let mut n = [0; 3];
    for y in rect.1..rect.3 {
        for x in rect.0..rect.2.saturating_sub(10) {
            if *img.get_pixel(x, y) != dot {
                continue;
            }
            let beside = *img.get_pixel(x + 9, y);
            for (k, s) in shades.iter().enumerate() {
                if beside == *s {
                    n[k] += 1;
                }
            }
        }
    }
    n
}

#[test]
fn fig8_picks_three_spread_segments_and_draws_each_vote_in_its_band() {
    let r = synthetic(11);
    assert_eq!(fig8_segments(&r), [2, 5, 8]);
    assert_eq!(fig8_segments(&synthetic(2)), [0, 1]);
    let img = features_figure(&r).unwrap();
    let (w, h) = FIG8_PANEL;
    assert_eq!(img.dimensions(), (3 * w, 2 * h));
    for row in 0..2 {
        for col in 0..3 {
            assert_panel_text(&img, (col * w, row * h, w, h));
        }
    }
    // Top row: each vote's dots lie on the band of eq. (1) that casts it.
    let top = (0, 0, 3 * w, h);
    let shades = [LEFT_SHADE, NONE_SHADE, RIGHT_SHADE];
    let [l, n, r_] = backgrounds(&img, top, xy::RED, shades);
    assert!(l > 100 && n == 0 && r_ == 0, "left votes: {l} {n} {r_}");
    let [l, n, r_] = backgrounds(&img, top, xy::GRAY, shades);
    assert!(n > 100 && l == 0 && r_ == 0, "no votes: {l} {n} {r_}");
    let [l, n, r_] = backgrounds(&img, top, xy::BLUE, shades);
    assert!(r_ > 100 && l == 0 && n == 0, "right votes: {l} {n} {r_}");
}

#[test]
fn a_trial_without_tracked_features_still_gets_a_features_figure() {
    let mut r = synthetic(3);
    r.decisions.iter_mut().for_each(|d| d.features.clear());
    let img = features_figure(&r).unwrap();
    assert_eq!(img.dimensions(), FIG8_PANEL);
    assert!(dark(&img, (FIG8_PANEL.0 / 4, 0, 3 * FIG8_PANEL.0 / 4, 50)) > 100);
}

/// [`synthetic`] with paths: taught along y = 0 for 4 m over the replay's time, replayed
/// 0.1 m beside it.
fn with_paths(mut r: TrialResult) -> TrialResult {
    let end_s = r.decisions.last().map_or(1.0, |d| d.time_s);
    let pose = |k: usize, y_m: f64| {
        let t = k as f64 / 100.0;
        PoseSample {
            time_s: t * end_s,
            x_m: 4.0 * t,
            y_m,
            z_m: 0.0,
            yaw_deg: 0.0,
        }
    };
    r.taught = (0..=100).map(|k| pose(k, 0.0)).collect();
    r.replayed = (0..=100).map(|k| pose(k, 0.1)).collect();
    r.errors = (0..=100)
        .map(|k| ErrorSample {
            time_s: k as f64 / 100.0 * end_s,
            distance_m: 0.04 * k as f64,
            error_m: 0.1 + 0.001 * k as f64,
        })
        .collect();
    r
}

#[test]
fn top_view_draws_both_paths_and_the_fig8_locations() {
    let r = with_paths(synthetic(11));
    assert_eq!(fig8_locations(&r).len(), 3);
    let img = top_view_figure(&r).unwrap();
    let (w, h) = TOP_VIEW;
    assert_eq!(img.dimensions(), (w, h));
    assert_panel_text(&img, (0, 0, w, h));
    let whole = (0, 0, w, h);
    assert!(pixels_of(&img, whole, xy::BLUE) > 500, "taught path");
    assert!(pixels_of(&img, whole, xy::RED) > 500, "replayed path");
    assert!(
        pixels_of(&img, whole, xy::GREEN) > 3 * 80,
        "locations a, b, c"
    );
}

#[test]
fn error_figure_draws_the_error_and_the_0_2_m_mark() {
    let r = with_paths(synthetic(2));
    let img = error_figure(&r).unwrap();
    let (w, h) = ERROR_PLOT;
    assert_eq!(img.dimensions(), (w, h));
    assert_panel_text(&img, (0, 0, w, h));
    let whole = (0, 0, w, h);
    assert!(pixels_of(&img, whole, xy::RED) > 500, "error line");
    assert!(pixels_of(&img, whole, xy::GRAY) > 300, "0.2 m mark");
}

#[test]
fn trial_summary_links_the_plots_and_the_recording() {
    let md = trial_md(&synthetic(3), None);
    for s in ["trajectory.png", "error.png", "mse.png", "features.png"] {
        assert!(md.contains(&format!("]({s})")), "summary lacks {s}:\n{md}");
    }
    assert!(!md.contains(".rrd"), "{md}");
    // The synthetic route stores 3 features per segment.
    assert!(
        md.contains("| features stored per taught segment, mean | — | 3.0 |"),
        "{md}"
    );
    let md = trial_md(&synthetic(3), Some(Path::new("recording.rrd")));
    for s in ["[`recording.rrd`](recording.rrd)", "rerun recording.rrd"] {
        assert!(md.contains(s), "summary lacks {s}:\n{md}");
    }
}
