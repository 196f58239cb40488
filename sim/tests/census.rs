//! The census's ray casts (`qualnav_sim::census`) on a world built for it: ground, a wall
//! ahead, a hedge to the left, a pedestrian crossing, sky above. Each pixel must report the
//! surface it shows, and a point found by a ray must project back to its pixel.

use qualnav::klt::Point;
use qualnav_scenes::Scene;
use qualnav_sim::camera::CameraModel;
use qualnav_sim::census::{Census, Surface};
use qualnav_sim::physics::RigidPose;

const WORLD: &str = r#"
name = "census test"

[[plane]]
center_m = [0, 0]
size_m = [100, 100]
material = { texture = "asphalt" }

# A wall 10 m ahead (the robot looks along +x), 2.5 m tall, 6 m wide.
[[box]]
pose = { position_m = [10.5, 0, 0] }
size_m = [1, 6, 2.5]
material = { texture = "bricks" }

# A hedge on the left, 2 m to the side, from 1 m to 7 m ahead, 2 m tall.
[[billboard]]
pose = { position_m = [4, 2, 0], yaw_deg = 0 }
size_m = [6, 2]
material = { texture = "foliage" }

# A pedestrian crossing 5 m ahead: at x = 5 from t = 10 s, walking from y = -4 to y = 4.
[[occluder]]
shape = "box"
size_m = [0.4, 0.6, 1.8]
material = { texture = "plain" }
start_time_s = 10
path = [{ at_m = [5, -4], speed_mps = 1 }, { at_m = [5, 4] }]
"#;

fn census() -> (Census, CameraModel) {
    let scene = Scene::from_toml_str(WORLD).expect("the test world parses");
    let camera = CameraModel::webcam();
    (Census::new(&scene, &camera).expect("census"), camera)
}

fn at_origin() -> RigidPose {
    RigidPose {
        translation_m: [0.0, 0.0, 0.0],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    }
}

#[test]
fn each_pixel_reports_the_surface_it_shows() {
    let (census, camera) = census();
    let (w, h) = (camera.width as f32, camera.height as f32);
    let robot = at_origin();
    let look = |x: f32, y: f32, t: f64| census.look(&robot, t, Point::new(x, y)).surface;
    // Straight ahead at the horizon: the wall (the pedestrian has not set off).
    assert_eq!(look(w / 2.0, h / 2.0, 0.0), Surface::Structure);
    // The bottom rows: the ground just in front.
    assert_eq!(look(w / 2.0, h - 2.0, 0.0), Surface::Ground);
    // The top rows, right of the hedge: above the 2.5 m wall seen from 10 m is sky.
    assert_eq!(look(w * 0.75, 1.0, 0.0), Surface::Sky);
    // Left at the camera's height: the hedge.
    assert_eq!(look(w * 0.05, h / 2.0, 0.0), Surface::Vegetation);
    // At t = 14 s the pedestrian (setting off at 10 s, 1 m/s, from y = -4) is at y = 0,
    // straight ahead in front of the wall.
    assert_eq!(look(w / 2.0, h / 2.0, 14.0), Surface::Occluder);
}

#[test]
fn a_point_found_by_a_ray_projects_back_to_its_pixel() {
    let (census, _) = census();
    let robot = RigidPose {
        translation_m: [1.0, -0.5, 0.0],
        // 10° to the left about z.
        rotation_xyzw: [
            0.0,
            0.0,
            (5f64).to_radians().sin(),
            (5f64).to_radians().cos(),
        ],
    };
    // Below the horizon every ray meets something: the hedge, the wall or the ground.
    for (x, y) in [
        (160.0, 140.0),
        (40.5, 200.25),
        (300.0, 180.0),
        (20.0, 160.0),
        (250.0, 135.5),
    ] {
        let pixel = Point::new(x, y);
        let hit = census.look(&robot, 0.0, pixel);
        let point = hit
            .point_m
            .unwrap_or_else(|| panic!("{pixel:?} shows {:?}", hit.surface));
        let back = census
            .project(&robot, point)
            .expect("in front of the camera");
        assert!(
            back.distance(pixel) < 0.01,
            "{pixel:?} → {point:?} → {back:?}"
        );
    }
}

#[test]
fn a_window_spans_a_depth_edge_only_where_surfaces_at_two_depths_meet_in_it() {
    let (census, camera) = census();
    let (w, h) = (camera.width as f32, camera.height as f32);
    let robot = at_origin();
    let spans = |x: f32, y: f32, t: f64| census.spans_depth_edge(&robot, t, Point::new(x, y), 3);
    let surface = |x: f32, y: f32, t: f64| census.look(&robot, t, Point::new(x, y)).surface;
    // Inside one surface: the wall face-on, the ground at a grazing angle.
    assert!(!spans(w / 2.0, h / 2.0, 0.0));
    assert!(!spans(w / 2.0, h - 10.0, 0.0));
    // Sky all round: no surface to span.
    assert!(!spans(w * 0.75, 4.0, 0.0));
    // The wall's top edge against the sky, right of the hedge.
    let top = (0..h as i32)
        .map(|y| y as f32)
        .find(|&y| surface(w * 0.75, y, 0.0) == Surface::Structure)
        .expect("the wall's top is in view");
    assert!(spans(w * 0.75, top, 0.0));
    assert!(
        !spans(w * 0.75, top + 8.0, 0.0),
        "below the edge, the wall alone"
    );
    // The pedestrian 5 m ahead (t = 14 s) before the wall 10 m ahead: its side edge.
    let side = (w as i32 / 2..w as i32)
        .map(|x| x as f32)
        .find(|&x| surface(x, h / 2.0, 14.0) != Surface::Occluder)
        .expect("the pedestrian's side is in view");
    assert_eq!(surface(side, h / 2.0, 14.0), Surface::Structure);
    assert!(spans(side, h / 2.0, 14.0));
    assert!(
        spans(side - 2.0, h / 2.0, 14.0),
        "the wall in the window's edge"
    );
    assert!(!spans(side - 8.0, h / 2.0, 14.0), "the pedestrian alone");
}
