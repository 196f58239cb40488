//! The census's bookkeeping, against a wall world.

use super::*;
use qualnav::klt::LostReason;
use qualnav::route::{RouteSettings, Segment, StoredFeature};
use qualnav_scenes::Scene;
use qualnav_sim::camera::CameraModel;

/// A wall 10 m ahead of the robot, sky above it.
const WORLD: &str = r#"
name = "wall ahead"
[[box]]
pose = { position_m = [10.5, 0, 0] }
size_m = [1, 6, 2.5]
material = { texture = "bricks" }
"#;

/// The census of [`WORLD`] through the webcam.
fn wall_census() -> (Census, CameraModel) {
    let scene = Scene::from_toml_str(WORLD).expect("the test world parses");
    let camera = CameraModel::webcam();
    (Census::new(&scene, &camera).expect("census"), camera)
}

/// The robot `x` metres along the x axis (towards the wall), facing it.
fn robot_at_x(x: f64) -> RigidPose {
    RigidPose {
        translation_m: [x, 0.0, 0.0],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    }
}

#[test]
fn a_found_feature_is_checked_against_its_taught_point_unless_taught_on_the_sky() {
    let (census, camera) = wall_census();
    let robot = robot_at_x(0.0);
    let (w, h) = (camera.width as f32, camera.height as f32);
    let on_wall = Point::new(w / 2.0, h / 2.0);
    let hit = census.look(&robot, 0.0, on_wall);
    assert_eq!(hit.surface, Surface::Structure);
    let taught = hit.point_m;
    assert!(taught.is_some(), "the wall gives a 3D point");
    let place = |found: Point| found_place(&census, &robot, taught, found);
    assert_eq!(place(on_wall), FoundPlace::OnTarget);
    let near = Point::new(on_wall.x + OFF_TARGET_PX - 0.5, on_wall.y);
    assert_eq!(place(near), FoundPlace::OnTarget);
    let beside = Point::new(on_wall.x + OFF_TARGET_PX + 1.0, on_wall.y);
    assert_eq!(place(beside), FoundPlace::OffTarget);
    // A point behind the camera projects nowhere: whatever was found is not it.
    let behind = Some([-5.0, 0.0, 1.0]);
    assert_eq!(
        found_place(&census, &robot, behind, on_wall),
        FoundPlace::OffTarget
    );
    // Taught on the sky (above the wall): nothing to check, wherever it is found.
    let sky = census.look(&robot, 0.0, Point::new(w / 2.0, 2.0));
    assert_eq!(sky.surface, Surface::Sky);
    assert_eq!(
        found_place(&census, &robot, sky.point_m, on_wall),
        FoundPlace::Unchecked
    );
}

#[test]
fn a_stored_feature_carried_off_its_point_while_teaching_is_counted_mistracked() {
    let (census, camera) = wall_census();
    let (start, milestone) = (robot_at_x(0.0), robot_at_x(1.0));
    let (w, h) = (camera.width as f32, camera.height as f32);
    // Taught on the wall left of centre; the wall point spreads outward as the robot
    // drives 1 m towards it.
    let first = Point::new(w / 2.0 - 40.0, h / 2.0);
    let wall_point = census
        .look(&start, 0.0, first)
        .point_m
        .expect("on the wall");
    let followed = census.project(&milestone, wall_point).expect("in view");
    assert!(followed.x < first.x - 2.0, "the point moved outward");
    // On the wall's top edge, against the sky: a depth edge, left where taught.
    let top = (0..h as i32)
        .map(|y| Point::new(w / 2.0 - 40.0, y as f32))
        .find(|&p| census.look(&start, 0.0, p).surface == Surface::Structure)
        .expect("the wall's top is in view");
    let stored = |first: Point, milestone: Point| StoredFeature {
        patch: vec![0; 25 * 25],
        first,
        milestone,
    };
    let route = Route {
        settings: RouteSettings {
            image_width: camera.width,
            image_height: camera.height,
            segment_duration_s: 1.0,
            patch_size: 25,
            max_features: 50,
        },
        segments: vec![Segment {
            first_frame: 0,
            milestone_frame: 1,
            first_time_s: 0.0,
            milestone_time_s: 1.0,
            features: vec![
                // Followed to where its point went.
                stored(first, followed),
                // Left where it was taught: the tracker stuck to something else.
                stored(first, first),
                // Taught on the sky above the wall: no point to check.
                stored(Point::new(w / 2.0, 2.0), Point::new(w / 2.0, 2.0)),
                stored(top, top),
            ],
        }],
    };
    let mut tally = CensusTally::new(census, 7);
    for (frame_index, pose) in [(0, start), (1, milestone)] {
        let step = TeachStep {
            frame_index,
            segment: 0,
            tracked: 3,
            selected: 3,
            closed: (frame_index == 1).then_some((0, 3)),
            points: Vec::new(),
            dropped: Vec::new(),
        };
        tally.teach_frame(&pose, frame_index as f64, &step);
    }
    tally.taught(&route);
    // Found again from the milestone pose: the followed one where its point is, the one
    // on the wall's top where it was taught (off target, and taught on a depth edge).
    tally.found(&milestone, 1.0, (0, 0), followed);
    tally.found(&milestone, 1.0, (0, 3), top);
    let c = tally.finish();
    assert_eq!(c.replay_found.total(), 2);
    assert_eq!(c.replay_off_target.total(), 1);
    assert_eq!(c.replay_off_target_on_edge.total(), 1);
    assert_eq!(
        c.off_target_text(),
        "1 of 2 (50 %), 1 of them taught on a depth edge"
    );
    assert_eq!(c.teach_stored.total(), 4);
    assert_eq!(c.teach_stored.sky, 1);
    assert_eq!(c.teach_unchecked, 1);
    assert_eq!(
        c.teach_stored_on_edge.total(),
        1,
        "the one on the wall's top"
    );
    assert_eq!(c.teach_mistracked.structure, 2);
    assert_eq!(c.teach_mistracked.total(), 2);
    assert_eq!(c.teach_mistracked_on_edge.structure, 1);
    assert_eq!(
        c.mistracked_text(),
        "2 of 3 (67 %), 1 of them on a depth edge"
    );
}

#[test]
fn a_dropped_feature_is_counted_with_its_reason_and_checked_where_last_tracked() {
    let (census, camera) = wall_census();
    let (w, h) = (camera.width as f32, camera.height as f32);
    let first = Point::new(w / 2.0 - 40.0, h / 2.0);
    let wall_point = census
        .look(&robot_at_x(0.0), 0.0, first)
        .point_m
        .expect("on the wall");
    // Frame 1 (robot 1 m on) is where the dropped features were last tracked.
    let followed = census
        .project(&robot_at_x(1.0), wall_point)
        .expect("in view");
    let drop = |last: Point, reason: LostReason| DroppedFeature {
        first,
        last,
        reason,
    };
    let sky = Point::new(w / 2.0, 2.0);
    let dropped_in = |frame_index: u64| match frame_index {
        2 => vec![
            drop(followed, LostReason::LargeResidue),
            drop(first, LostReason::LargeResidue),
            DroppedFeature {
                first: sky,
                last: sky,
                reason: LostReason::OutOfImage,
            },
        ],
        _ => Vec::new(),
    };
    let mut tally = CensusTally::new(census, 7);
    for frame_index in 0..3 {
        let step = TeachStep {
            frame_index,
            segment: 0,
            tracked: 3,
            selected: 6,
            closed: None,
            points: if frame_index == 0 {
                vec![first, first, sky, first, first, first]
            } else {
                Vec::new()
            },
            dropped: dropped_in(frame_index),
        };
        tally.teach_frame(&robot_at_x(frame_index as f64), frame_index as f64, &step);
    }
    let c = tally.finish();
    assert_eq!(c.teach_selected.total(), 6);
    assert_eq!(c.teach_dropped.total(), 3);
    assert_eq!(c.teach_dropped.structure, 2);
    assert_eq!(c.teach_dropped.sky, 1);
    assert_eq!(c.teach_dropped_unchecked, 1);
    assert_eq!(
        c.teach_dropped_off_target.structure, 1,
        "the one left behind"
    );
    assert_eq!(c.teach_dropped_off_target.total(), 1);
    assert_eq!(c.teach_dropped_by_reason["large_residue"], 2);
    assert_eq!(c.teach_dropped_by_reason["out_of_image"], 1);
    assert_eq!(
        c.dropped_text(),
        "3 of 6 (50 %): large_residue 67 % · out_of_image 33 %; \
         1 of the 2 checked (50 %) already off target"
    );
}

#[test]
fn off_target_share_counts_only_the_checked_features() {
    let mut c = FeatureCensus::default();
    c.replay_found.structure = 8;
    c.replay_found.sky = 2;
    c.replay_unchecked.sky = 2;
    c.replay_off_target.structure = 2;
    assert_eq!(c.replay_checked(), 8);
    assert_eq!(c.off_target_text(), "2 of 8 (25 %)");
    c.replay_off_target_on_edge.structure = 1;
    assert_eq!(
        c.off_target_text(),
        "2 of 8 (25 %), 1 of them taught on a depth edge"
    );
    c.replay_off_target_on_edge.structure = 0;
    c.replay_unchecked.structure = 8;
    assert_eq!(c.off_target_text(), "—");
}
