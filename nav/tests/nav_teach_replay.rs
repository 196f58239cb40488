//! Teaching and offline replay on generated image sequences (§IV): a forward-moving
//! pinhole camera in a textured corridor (see `support`). Replay here is open loop: the
//! frames are fixed, so these tests pin down what the navigator *says* on each frame.

mod support;

use std::sync::OnceLock;

use qualnav::control::{Command, Turn, Vote};
use qualnav::drive::Frame;
use qualnav::klt::Point;
use qualnav::replay::{Decision, ReplayConfig, ReplayState, Replayer};
use qualnav::route::Route;
use qualnav::teach::{DroppedFeature, TeachConfig, TeachError, Teacher};
use support::*;

struct Fixture {
    scene: Scene,
    taught: Vec<Frame>,
    route: Route,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let scene = Scene::default();
        let taught = taught_frames(&scene);
        let route = teach(&taught);
        Fixture {
            scene,
            taught,
            route,
        }
    })
}

fn replay(frames: &[Frame]) -> Vec<Decision> {
    // The frames were rendered beforehand and do not follow the commands.
    let config = ReplayConfig::default().for_recorded_frames();
    let mut replayer = Replayer::new(fixture().route.clone(), config).unwrap();
    frames.iter().map(|f| replayer.step(f).unwrap()).collect()
}

/// For each segment, the turns of its first `n` driving frames.
fn first_turns_per_segment(decisions: &[Decision], n: usize) -> Vec<Vec<Turn>> {
    let segments = fixture().route.segments.len();
    (0..segments)
        .map(|s| {
            decisions
                .iter()
                .filter(|d| d.segment == s && d.state == ReplayState::Driving)
                .take(n)
                .map(|d| d.turn)
                .collect()
        })
        .collect()
}

#[test]
fn teaching_cuts_segments_of_constant_travel_time() {
    let f = fixture();
    let route = &f.route;
    // 121 frames at 30 fps = 4 s = five 0.8 s segments of 24 frame intervals.
    assert_eq!(route.segments.len(), 5);
    for (i, seg) in route.segments.iter().enumerate() {
        assert_eq!(seg.first_frame, 24 * i as u64);
        assert_eq!(seg.milestone_frame, 24 * (i as u64 + 1));
        assert!((seg.milestone_time_s - seg.first_time_s - 0.8).abs() < 1e-9);
        assert!(
            (25..=50).contains(&seg.features.len()),
            "segment {i}: {} features",
            seg.features.len()
        );
        if i > 0 {
            // The next segment starts on the previous milestone.
            assert_eq!(seg.first_frame, route.segments[i - 1].milestone_frame);
        }
    }
    assert_eq!(route.settings.image_width, 320);
    assert_eq!(route.settings.image_height, 240);
    assert_eq!(route.settings.patch_size, 25);
}

#[test]
fn every_selected_feature_is_stored_or_reported_dropped_with_where_it_was_last() {
    let f = fixture();
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    let mut selected: Vec<Vec<Point>> = Vec::new();
    let mut dropped: Vec<Vec<DroppedFeature>> = Vec::new();
    let mut last_points: Vec<Point> = Vec::new();
    for frame in &f.taught {
        let step = teacher.step(frame).unwrap();
        // Features dropped on a milestone frame belong to the segment it closed.
        let owner = step.closed.map_or(step.segment, |(closed, _)| closed);
        for d in &step.dropped {
            assert!(
                last_points.contains(&d.last),
                "a dropped feature's last position is where the previous frame had it"
            );
        }
        if dropped.len() <= owner {
            dropped.resize(owner + 1, Vec::new());
        }
        dropped[owner].extend(step.dropped.iter().copied());
        if step.frame_index == 0 || step.closed.is_some() {
            selected.push(step.points.clone());
        }
        last_points = step.points;
    }
    let route = teacher.finish().unwrap();
    let mut any_dropped = 0;
    for (i, seg) in route.segments.iter().enumerate() {
        let dropped = dropped.get(i).map_or(&[][..], Vec::as_slice);
        assert_eq!(
            seg.features.len() + dropped.len(),
            selected[i].len(),
            "segment {i}: stored + dropped = selected"
        );
        for d in dropped {
            assert!(selected[i].contains(&d.first), "segment {i}: {d:?}");
        }
        any_dropped += dropped.len();
    }
    // The camera drives forward: features near the edges leave the image.
    assert!(any_dropped > 0, "some features are dropped");
}

#[test]
fn stored_patches_come_from_the_first_image_and_features_move_outward() {
    let f = fixture();
    let center_x = (WIDTH as f32 - 1.0) / 2.0;
    let mut outward = 0;
    let mut total = 0;
    for seg in &f.route.segments {
        let image = &f.taught[seg.first_frame as usize].image;
        for feature in &seg.features {
            // Selected features lie on integer pixels: the patch is a verbatim copy.
            let (cx, cy) = (feature.first.x as usize, feature.first.y as usize);
            assert_eq!(feature.first.x, cx as f32);
            for j in 0..25 {
                for i in 0..25 {
                    assert_eq!(
                        feature.patch[j * 25 + i],
                        image.get(cx + i - 12, cy + j - 12).unwrap()
                    );
                }
            }
            // Forward motion: features move away from the centre (§II-A).
            total += 1;
            if (feature.milestone.x - center_x).abs() >= (feature.first.x - center_x).abs() {
                outward += 1;
            }
        }
    }
    assert!(
        outward * 10 >= total * 9,
        "{outward} of {total} moved outward"
    );
}

#[test]
fn replay_of_the_teaching_sequence_goes_straight_and_advances_at_the_milestones() {
    let f = fixture();
    let frames = replay_frames(&f.scene, 0.0, 0.0, 1);
    // The same frames as taught (same poses, same noise), plus a short overrun.
    for (a, b) in f.taught.iter().zip(&frames) {
        assert_eq!(a.image, b.image);
    }
    let decisions = replay(&frames);
    let driving: Vec<&Decision> = decisions
        .iter()
        .filter(|d| d.state == ReplayState::Driving)
        .collect();
    let straight = driving.iter().filter(|d| d.turn == Turn::Straight).count();
    eprintln!(
        "teaching sequence replayed: {straight}/{} driving frames straight",
        driving.len()
    );
    assert!(
        straight * 5 >= driving.len() * 4,
        "{straight}/{}",
        driving.len()
    );
    assert!(
        decisions
            .iter()
            .all(|d| d.state != ReplayState::OccludedStopped)
    );
    let events: Vec<_> = decisions.iter().filter_map(|d| d.milestone).collect();
    assert_eq!(events.len(), f.route.segments.len());
    for (event, seg) in events.iter().zip(&f.route.segments) {
        let taught = seg.milestone_frame as i64;
        assert!(
            (event.detected_frame as i64 - taught).abs() <= 2,
            "segment {} advanced at frame {}, taught milestone {taught}",
            event.segment,
            event.detected_frame
        );
        assert!((event.minimum_frame as i64 - taught).abs() <= 1);
    }
    let last = decisions.last().unwrap();
    assert_eq!(last.state, ReplayState::Finished);
    assert_eq!(last.command, Command::Stop);
}

#[test]
fn replay_with_fresh_noise_follows_to_the_last_segment_without_stopping() {
    let f = fixture();
    let frames = replay_frames(&f.scene, 0.0, 0.0, 99);
    let decisions = replay(&frames);
    assert!(
        decisions
            .iter()
            .all(|d| d.state != ReplayState::OccludedStopped && d.state != ReplayState::Lost)
    );
    let last_segment = f.route.segments.len() - 1;
    assert!(decisions.iter().any(|d| d.segment == last_segment));
    assert_eq!(decisions.last().unwrap().state, ReplayState::Finished);
    // Near each milestone (±2 frames of the taught one) features sit at their milestone
    // coordinate and vote on noise: count how often, for the record.
    let near: Vec<&Decision> = decisions
        .iter()
        .filter(|d| {
            d.state == ReplayState::Driving
                && f.route
                    .segments
                    .iter()
                    .any(|s| (d.frame_index as i64 - s.milestone_frame as i64).abs() <= 2)
        })
        .collect();
    let voting = near
        .iter()
        .filter(|d| d.votes.n_left + d.votes.n_right > 0)
        .count();
    let voters: usize = near.iter().map(|d| d.votes.n_left + d.votes.n_right).sum();
    let tracked: usize = near.iter().map(|d| d.tracked).sum();
    let far_voting = decisions
        .iter()
        .filter(|d| {
            d.state == ReplayState::Driving && !near.iter().any(|n| n.frame_index == d.frame_index)
        })
        .filter(|d| d.votes.n_left + d.votes.n_right > 0)
        .count();
    let straight = decisions
        .iter()
        .filter(|d| d.state == ReplayState::Driving && d.turn == Turn::Straight)
        .count();
    eprintln!(
        "fresh noise: {straight}/{} frames straight; near milestones {voting}/{} frames had votes \
         ({voters} votes from {tracked} tracked features, {:.0} %); elsewhere {far_voting} frames had votes",
        decisions.len(),
        near.len(),
        100.0 * voters as f64 / tracked.max(1) as f64
    );
}

#[test]
fn replay_turns_left_when_yawed_right() {
    let f = fixture();
    let decisions = replay(&replay_frames(&f.scene, 0.0, -3.0, 5));
    for (segment, turns) in first_turns_per_segment(&decisions, 3).iter().enumerate() {
        assert_eq!(turns, &vec![Turn::Left; 3], "segment {segment}");
    }
}

#[test]
fn replay_turns_right_when_yawed_left() {
    let f = fixture();
    let decisions = replay(&replay_frames(&f.scene, 0.0, 3.0, 6));
    for (segment, turns) in first_turns_per_segment(&decisions, 3).iter().enumerate() {
        assert_eq!(turns, &vec![Turn::Right; 3], "segment {segment}");
    }
}

#[test]
fn replay_turns_left_when_shifted_right_of_the_path() {
    let f = fixture();
    let decisions = replay(&replay_frames(&f.scene, 0.2, 0.0, 7));
    for (segment, turns) in first_turns_per_segment(&decisions, 3).iter().enumerate() {
        assert_eq!(turns, &vec![Turn::Left; 3], "segment {segment}");
    }
    // The evidence is one-sided: features that vote, vote left.
    let (left, right) = decisions.iter().fold((0, 0), |(l, r), d| {
        (l + d.votes.n_left, r + d.votes.n_right)
    });
    assert!(left > 10 * right.max(1), "left {left} right {right}");
}

#[test]
fn decisions_explain_themselves() {
    let f = fixture();
    let decisions = replay(&replay_frames(&f.scene, 0.0, -3.0, 5)[..10]);
    let d = &decisions[3];
    assert_eq!(d.tracked, d.features.len());
    assert!(d.stored >= d.tracked);
    let center_x = (WIDTH as f32 - 1.0) / 2.0;
    let mut n_left = 0;
    for fd in &d.features {
        assert_eq!(fd.u_current, fd.current.x - center_x);
        assert_eq!(fd.u_milestone, fd.milestone.x - center_x);
        assert_eq!(
            fd.vote,
            qualnav::control::vote(fd.u_current, fd.u_milestone, 5.0)
        );
        assert_eq!(
            fd.normalized,
            qualnav::control::normalized(fd.u_current, fd.u_milestone)
        );
        n_left += usize::from(fd.vote == Vote::Left);
    }
    assert_eq!(d.votes.n_left, n_left);
    let mse = d
        .features
        .iter()
        .map(|fd| (fd.u_current - fd.u_milestone).powi(2))
        .sum::<f32>()
        / d.features.len() as f32;
    assert!((d.mse_px2.unwrap() - mse).abs() < 1e-3 * mse.max(1.0));
    assert_eq!(d.command, Command::Left);
    assert!(
        d.velocity.turn_rate_dps > 0.0,
        "left is a positive turn rate"
    );
}

#[test]
fn teacher_rejects_bad_frames() {
    let f = fixture();
    let mut teacher = Teacher::new(TeachConfig::default()).unwrap();
    teacher.step(&f.taught[0]).unwrap();
    let same_time = Frame {
        time_s: f.taught[0].time_s,
        image: f.taught[1].image.clone(),
    };
    assert!(matches!(
        teacher.step(&same_time),
        Err(TeachError::TimeNotIncreasing { .. })
    ));
    let small = Frame {
        time_s: 1.0,
        image: qualnav::image::GrayImage::from_fn(160, 120, |x, y| (x * y) as u8),
    };
    assert!(matches!(
        teacher.step(&small),
        Err(TeachError::FrameSize { .. })
    ));
    // A run shorter than half a segment makes no route.
    let short = Teacher::new(TeachConfig::default()).unwrap();
    assert!(matches!(short.finish(), Err(TeachError::TooShort { .. })));
    let bad = TeachConfig {
        patch_size: 24,
        ..TeachConfig::default()
    };
    assert!(matches!(Teacher::new(bad), Err(TeachError::Config(_))));
}

#[test]
fn replayer_rejects_frames_of_another_size() {
    let mut replayer = Replayer::new(fixture().route.clone(), ReplayConfig::default()).unwrap();
    let frame = Frame {
        time_s: 0.0,
        image: qualnav::image::GrayImage::from_fn(640, 480, |x, _| x as u8),
    };
    assert!(matches!(
        replayer.step(&frame),
        Err(qualnav::replay::ReplayError::FrameSize { .. })
    ));
}
