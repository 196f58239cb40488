//! Early milestones (§IV-B). In the simulated outdoor trials the replayer declared most
//! milestones after 6–10 frames of a segment that takes about 26 frames to replay (the
//! replay is 0.35/0.75 of the teaching speed), each time a little short of where the
//! milestone was taught, never past it: the robot fell further and further behind the
//! route (1.5 m on the ramp up, 6 m on the ramp down, 1.6 m in the corridor) until the
//! next segment's stored patches could not be found and it stopped, lost. Two things
//! raised the error level before the milestone: transients of the bang-bang steering,
//! and features slipping to a wrong place (one that jumped 18 px stepped the level up by
//! +490 px² against a median change of −0.6 px²).
//!
//! These tests replay the corridor route at 0.4× the teaching speed along recorded
//! frames in which the texture under a few tracked features is slid sideways, so that
//! the tracker follows it to a wrong place — for a few frames early in a segment, or for
//! good late in it. Every milestone must be taken near where it was taught; and, so that
//! the tests show the mechanism, the replayer without the corresponding guard (the
//! segment-duration guard, the slip rejection) must take that milestone early.

mod support;

use qualnav::drive::Frame;
use qualnav::image::GrayImage;
use qualnav::replay::{MilestoneEvent, ReplayConfig, ReplayState, Replayer, TaughtMotion};
use qualnav::route::Route;
use support::*;

/// Replay speed relative to the teaching speed.
const SLOW: f64 = 0.4;
/// Sensor noise of the replaying camera, gray levels.
const REPLAY_SIGMA: f64 = 2.0;
/// A milestone must be taken within this distance along the path of where it was
/// taught (a segment is 0.6 m).
const TOLERANCE_M: f64 = 0.1;
/// The disturbed segment.
const SEGMENT: usize = 1;

/// Frames at `SLOW` × the teaching speed along the centre line; poses alongside.
fn slow_replay(scene: &Scene) -> (Vec<Frame>, Vec<Pose>) {
    let frames = ((TAUGHT_FRAMES + OVERRUN_FRAMES) as f64 / SLOW).ceil() as usize;
    let poses = straight_path(frames, SLOW * SPEED_MPS, 0.0, 0.0);
    let frames = render_frames(
        scene,
        &poses,
        Some(&Noise {
            sigma: REPLAY_SIGMA,
            seed: 31,
        }),
    );
    (frames, poses)
}

/// Where milestone `k` was taught, metres along the corridor.
fn taught_z_m(route: &Route, k: usize) -> f64 {
    route.segments[k].milestone_frame as f64 / FPS * SPEED_MPS
}

/// Frame index at which the slow replay passes distance `z_m`.
fn frame_at(z_m: f64) -> usize {
    (z_m / (SLOW * SPEED_MPS) * FPS).round() as usize
}

/// Runs a replayer over the frames; `edit` may change each frame before it is fed,
/// knowing the previous decision's segment and tracked features.
fn run(
    route: &Route,
    config: ReplayConfig,
    frames: &[Frame],
    mut edit: impl FnMut(usize, usize, &mut GrayImage, &[qualnav::replay::FeatureDecision]),
) -> (Vec<MilestoneEvent>, ReplayState) {
    // The frames were recorded at one speed and do not follow the commands.
    let config = config.for_recorded_frames();
    let mut replayer = Replayer::new(route.clone(), config).unwrap();
    let mut milestones = Vec::new();
    let mut features = Vec::new();
    let mut segment = 0;
    let mut state = ReplayState::Driving;
    for (i, frame) in frames.iter().enumerate() {
        let mut frame = frame.clone();
        edit(i, segment, &mut frame.image, &features);
        let d = replayer.step(&frame).unwrap();
        milestones.extend(d.milestone);
        features = d.features;
        segment = d.segment;
        state = d.state;
        if state.is_terminal() {
            break;
        }
    }
    (milestones, state)
}

/// Error along the path of where segment `k`'s milestone was taken (the MSE minimum).
fn milestone_error_m(route: &Route, poses: &[Pose], m: &MilestoneEvent) -> f64 {
    poses[m.minimum_frame as usize].z_m - taught_z_m(route, m.segment)
}

fn assert_all_near(route: &Route, poses: &[Pose], run: &(Vec<MilestoneEvent>, ReplayState)) {
    let (milestones, state) = run;
    let segments: Vec<usize> = milestones.iter().map(|m| m.segment).collect();
    assert_eq!(
        segments,
        (0..route.segments.len()).collect::<Vec<_>>(),
        "milestones reached, ended {state:?}"
    );
    assert_eq!(*state, ReplayState::Finished);
    for m in milestones {
        let error = milestone_error_m(route, poses, m);
        eprintln!(
            "milestone {} taken {error:+.3} m from where taught",
            m.segment
        );
        assert!(
            error.abs() <= TOLERANCE_M,
            "milestone {} taken {error:+.3} m from where it was taught (tolerance {TOLERANCE_M} m)",
            m.segment
        );
    }
}

/// The disturbed segment's milestone was taken short of where it was taught by more than
/// the tolerance (or never reached).
fn taken_early(route: &Route, poses: &[Pose], milestones: &[MilestoneEvent]) -> bool {
    let error = milestones
        .iter()
        .find(|m| m.segment == SEGMENT)
        .map(|m| milestone_error_m(route, poses, m));
    eprintln!("without the guard: milestone {SEGMENT} taken {error:+.3?} m from where taught");
    error.is_none_or(|e| e < -TOLERANCE_M)
}

/// Replays with the transient slips from frame `from` for 10 frames: with `guarded` every
/// milestone must be taken near where it was taught, with `unguarded` segment `SEGMENT`
/// must end early (`why` says which guard it lacks).
fn guard_holds_where_unguarded_ends_early(
    route: &Route,
    (frames, poses): (&[Frame], &[Pose]),
    from: usize,
    guarded: ReplayConfig,
    unguarded: ReplayConfig,
    why: &str,
) {
    let run = replay_with_slips(route, guarded, frames, from, from + 10);
    assert_all_near(route, poses, &run);
    let (milestones, _) = replay_with_slips(route, unguarded, frames, from, from + 10);
    assert!(
        taken_early(route, poses, &milestones),
        "{why}: the transient should end segment {SEGMENT} early: {milestones:?}"
    );
}

/// Copies, inside the square of half side `half` around `center`, each pixel from `shift`
/// pixels to its left: the texture there appears moved right by `shift`.
fn slide_texture(image: &mut GrayImage, center: (f32, f32), half: i64, shift: i64) {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let source = image.clone();
    let (cx, cy) = (center.0.round() as i64, center.1.round() as i64);
    for y in (cy - half).max(0)..(cy + half + 1).min(h) {
        for x in (cx - half).max(0)..(cx + half + 1).min(w) {
            let sx = (x - shift).clamp(0, w - 1);
            image.pixels_mut()[(y * w + x) as usize] = source.pixels()[(y * w + sx) as usize];
        }
    }
}

/// Pixels a slipped feature is off its true place.
const SHIFT: f32 = 12.0;
/// Features that slip together.
const SLIPPING: usize = 3;

/// Replays `frames` with `config`, sliding the texture around the `SLIPPING` tracked
/// features with the largest heading-free error in frames `from..to` by `SHIFT` pixels
/// away from their milestone position: the tracker follows the texture, so those
/// features slip to places `SHIFT` px off — and back at `to` — as features on repetitive
/// texture do.
fn replay_with_slips(
    route: &Route,
    config: ReplayConfig,
    frames: &[Frame],
    from: usize,
    to: usize,
) -> (Vec<MilestoneEvent>, ReplayState) {
    // Index of each slipping feature, its direction, and its true place last frame.
    let mut targets: Vec<(usize, f32, (f32, f32))> = Vec::new();
    run(route, config, frames, |i, segment, image, features| {
        // Only the features of the disturbed segment slip.
        if i < from || i >= to || segment != SEGMENT {
            return;
        }
        if targets.is_empty() {
            let mut errors: Vec<(f32, &qualnav::replay::FeatureDecision)> = features
                .iter()
                .map(|f| (f.current.x - f.milestone.x, f))
                .collect();
            let mut shifts: Vec<f32> = errors.iter().map(|e| e.0).collect();
            shifts.sort_by(|a, b| a.total_cmp(b));
            let shift = shifts[shifts.len() / 2];
            errors.sort_by(|a, b| (b.0 - shift).abs().total_cmp(&(a.0 - shift).abs()));
            targets = errors
                .iter()
                .take(SLIPPING)
                .map(|(e, f)| (f.index, (e - shift).signum(), (f.current.x, f.current.y)))
                .collect();
        }
        for (index, sign, at) in targets.iter_mut() {
            // Once slipped (any frame after `from`), the true place is SHIFT px back.
            if let Some(f) = features.iter().find(|f| f.index == *index) {
                let back = if i == from { 0.0 } else { *sign * SHIFT };
                *at = (f.current.x - back, f.current.y);
            }
            slide_texture(image, *at, 18, (*sign * SHIFT) as i64);
        }
    })
}

#[test]
fn a_transient_rise_early_in_a_segment_is_not_the_milestone() {
    // Features slip for 10 frames (a third of a second) early in a segment that takes
    // 2 s to replay, then snap back: the error level rises and falls back, as it does
    // for a steering transient. Slip rejection is off: this is the duration guard's case.
    let scene = Scene::default();
    let route = teach(&taught_frames(&scene));
    let (frames, poses) = slow_replay(&scene);
    let from = frame_at(taught_z_m(&route, SEGMENT - 1)) + 6;
    let keep_slips = ReplayConfig {
        max_motion_deviation_px: 0.0,
        ..ReplayConfig::default()
    };
    let unguarded = ReplayConfig {
        min_segment_fraction: 0.0,
        ..keep_slips.clone()
    };
    guard_holds_where_unguarded_ends_early(
        &route,
        (&frames, &poses),
        from,
        keep_slips,
        unguarded,
        "without the guard",
    );
}

#[test]
fn features_slipping_to_a_wrong_place_are_dropped_not_taken_for_the_milestone() {
    // Late in a segment (past the duration guard), features slip for good.
    let scene = Scene::default();
    let route = teach(&taught_frames(&scene));
    let (frames, poses) = slow_replay(&scene);
    let segment_frames =
        frame_at(taught_z_m(&route, SEGMENT)) - frame_at(taught_z_m(&route, SEGMENT - 1));
    let from = frame_at(taught_z_m(&route, SEGMENT - 1)) + segment_frames * 6 / 10;
    let to = frames.len();
    let robust = replay_with_slips(&route, ReplayConfig::default(), &frames, from, to);
    assert_all_near(&route, &poses, &robust);

    // Keeping the slipped features, their jump steps the level up: the segment ends there.
    let keep_slips = ReplayConfig {
        max_motion_deviation_px: 0.0,
        ..ReplayConfig::default()
    };
    let (milestones, _) = replay_with_slips(&route, keep_slips, &frames, from, to);
    assert!(
        taken_early(&route, &poses, &milestones),
        "keeping the slipped features should end segment {SEGMENT} early: {milestones:?}"
    );
}

/// A frame 55 % into segment `SEGMENT` of the slow replay: past its taught time (40 % of
/// it at 0.4× the speed), short of its taught length.
fn past_the_taught_time(route: &Route) -> usize {
    let start = frame_at(taught_z_m(route, SEGMENT - 1));
    let segment_frames = frame_at(taught_z_m(route, SEGMENT)) - start;
    start + segment_frames * 55 / 100
}

/// The replayer at the slow replay's speed with slip rejection off, so that only the
/// milestone guard stands between a transient and an early milestone.
fn slow_without_slip_rejection() -> ReplayConfig {
    ReplayConfig {
        max_motion_deviation_px: 0.0,
        control: qualnav::control::ControlConfig {
            forward_speed_mps: SLOW * SPEED_MPS,
            ..Default::default()
        },
        ..ReplayConfig::default()
    }
}

#[test]
fn knowing_the_taught_speed_the_guard_spans_the_taught_length() {
    // Replaying at 0.4× the teaching speed, the taught time of a segment is 40 % of its
    // length: the taught-time guard lets a transient at 55 % of the segment end it early.
    // Given the taught speed, the guard spans the taught length at the replay speed, and
    // the milestone is taken where it was taught. Slip rejection is off, as above.
    let scene = Scene::default();
    let route = teach(&taught_frames(&scene));
    let (frames, poses) = slow_replay(&scene);
    let from = past_the_taught_time(&route);
    let by_time = slow_without_slip_rejection();
    let by_length = ReplayConfig {
        taught_speed_mps: Some(SPEED_MPS),
        ..by_time.clone()
    };
    guard_holds_where_unguarded_ends_early(
        &route,
        (&frames, &poses),
        from,
        by_length,
        by_time,
        "with the taught-time guard",
    );
}

#[test]
fn taught_segment_motion_sets_the_guard() {
    // The guard spans each segment's own taught length when it is known (odometry while
    // teaching): with the true lengths the milestone is taken where it was taught, as with
    // the taught speed; with a length that understates segment 1, the transient at 55 %
    // of it ends the segment early — the guard reads the given length, not the speed.
    let scene = Scene::default();
    let route = teach(&taught_frames(&scene));
    let (frames, poses) = slow_replay(&scene);
    let from = past_the_taught_time(&route);
    let motion: Vec<TaughtMotion> = route
        .segments
        .iter()
        .map(|s| TaughtMotion {
            length_m: (s.milestone_time_s - s.first_time_s) * SPEED_MPS,
            turn_deg: 0.0,
        })
        .collect();
    let true_lengths = ReplayConfig {
        taught_segments: motion.clone(),
        ..slow_without_slip_rejection()
    };
    let mut short = motion;
    short[SEGMENT].length_m *= 0.4;
    let understated = ReplayConfig {
        taught_segments: short,
        ..true_lengths.clone()
    };
    guard_holds_where_unguarded_ends_early(
        &route,
        (&frames, &poses),
        from,
        true_lengths,
        understated,
        "with an understated length",
    );
}

#[test]
fn taught_segments_must_match_the_route() {
    let scene = Scene::default();
    let route = teach(&taught_frames(&scene));
    let n = route.segments.len();
    let ok = TaughtMotion {
        length_m: 0.5,
        turn_deg: 0.0,
    };
    let bad = |length_m, turn_deg| TaughtMotion { length_m, turn_deg };
    for (motion, needle) in [
        (vec![ok; n + 1], "entries for a route of"),
        (
            [vec![bad(f64::NAN, 0.0)], vec![ok; n - 1]].concat(),
            "taught_segments[0]",
        ),
        (
            [vec![ok; n - 1], vec![bad(0.5, -1.0)]].concat(),
            "turn >= 0",
        ),
    ] {
        let config = ReplayConfig {
            taught_segments: motion,
            ..ReplayConfig::default()
        };
        let err = Replayer::new(route.clone(), config)
            .err()
            .expect("rejected");
        assert!(err.to_string().contains(needle), "{err}");
    }
}
