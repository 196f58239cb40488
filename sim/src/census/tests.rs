//! The ray casts against single triangles and boxes, and the window culling.

use super::*;

#[test]
fn a_window_cast_among_the_objects_in_its_cone_hits_what_a_cast_among_all_hits() {
    let scene = Scene::from_toml_str(
        r#"
name = "cone"
[[plane]]
center_m = [0, 0]
size_m = [60, 60]
material = { texture = "asphalt" }
[[box]]
pose = { position_m = [6, 1, 0], yaw_deg = 30 }
size_m = [1, 2, 1.5]
material = { texture = "bricks" }
[[box]]
pose = { position_m = [12, -3, 0] }
size_m = [1, 6, 4]
material = { texture = "bricks" }
[[cylinder]]
pose = { position_m = [3, -0.8, 0] }
radius_m = 0.1
height_m = 2
material = { texture = "plain" }
[[billboard]]
pose = { position_m = [9, 3, 0], yaw_deg = -60 }
size_m = [2, 3]
material = { texture = "foliage" }
"#,
    )
    .expect("the test world parses");
    let camera = CameraModel::webcam();
    let census = Census::new(&scene, &camera).expect("census");
    let robot = RigidPose {
        translation_m: [0.0, 0.0, 0.0],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
    let camera_pose = census.world_from_camera(&robot);
    let origin = camera_pose.translation_m;
    let half = 3;
    let (mut compared, mut hits, mut windows, mut tried) = (0, 0, 0, 0);
    for y in (4..camera.height as i32 - 4).step_by(11) {
        for x in (4..camera.width as i32 - 4).step_by(13) {
            let centre = Point::new(x as f32, y as f32);
            let corners = [(-1, -1), (1, -1), (-1, 1), (1, 1)].map(|(sx, sy)| {
                let at = Point::new((x + sx * half) as f32, (y + sy * half) as f32);
                census.ray(&camera_pose, at)
            });
            let axis = census.ray(&camera_pose, centre);
            let among = census.candidates_in_cone(origin, axis, &corners);
            (windows, tried) = (
                windows + 1,
                tried + among.iter().map(|(_, t)| t.len()).sum::<usize>(),
            );
            for dy in -half..=half {
                for dx in -half..=half {
                    let dir =
                        census.ray(&camera_pose, Point::new((x + dx) as f32, (y + dy) as f32));
                    let key = |h: Option<RayHit>| h.map(|h| (h.t, h.surface));
                    let all = key(census.cast(origin, dir, 0.0, None));
                    assert_eq!(key(census.cast(origin, dir, 0.0, Some(&among))), all);
                    compared += 1;
                    hits += usize::from(all.is_some());
                }
            }
        }
    }
    assert!(
        hits > compared / 2,
        "most rays meet something: {hits} of {compared}"
    );
}

#[test]
fn a_ray_hits_a_triangle_from_its_front_only_and_misses_beside_it() {
    // Wound counter-clockwise seen from +x: its front faces +x.
    let tri = [[0.0, -1.0, -1.0], [0.0, 1.0, -1.0], [0.0, 0.0, 1.0]];
    assert_eq!(
        ray_triangle([3.0, 0.0, 0.0], [-1.0, 0.0, 0.0], &tri),
        Some(3.0)
    );
    assert_eq!(ray_triangle([-2.0, 0.0, 0.0], [1.0, 0.0, 0.0], &tri), None);
    // Beside it, and behind the ray's origin.
    assert_eq!(ray_triangle([3.0, 0.0, 1.5], [-1.0, 0.0, 0.0], &tri), None);
    assert_eq!(ray_triangle([-2.0, 0.0, 0.0], [-1.0, 0.0, 0.0], &tri), None);
}

#[test]
fn the_box_test_rejects_boxes_behind_beside_and_beyond_reach() {
    let (min, max) = ([1.0, -1.0, -1.0], [2.0, 1.0, 1.0]);
    assert!(ray_meets_box([0.0; 3], [1.0, 0.0, 0.0], min, max, 10.0));
    assert!(!ray_meets_box([0.0; 3], [-1.0, 0.0, 0.0], min, max, 10.0));
    assert!(!ray_meets_box(
        [0.0, 3.0, 0.0],
        [1.0, 0.0, 0.0],
        min,
        max,
        10.0
    ));
    assert!(!ray_meets_box([0.0; 3], [1.0, 0.0, 0.0], min, max, 0.5));
}
