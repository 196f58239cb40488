//! Up and down a 15 % ramp at 0.35 m/s through the seam: the robot does not tip, and
//! the camera (fed the chassis pose at each exposure) pitches with the chassis.

use std::cell::RefCell;
use std::rc::Rc;

use qualnav::drive::{Base, BodyError, Camera, Clock, Velocity};
use qualnav::image::GrayImage;
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, RigidPose, World};
use qualnav_sim::seam::{self, FrameSource, SeamConfig, Simulation};

/// Flat floor, a 15 % ramp up (4 m run, 0.6 m rise) starting at x = 2, a 2 m plateau,
/// and a ramp down the far side.
fn ramp_scene() -> Scene {
    Scene::from_toml_str(
        "[[plane]]\ncenter_m = [5.0, 0.0]\nsize_m = [30.0, 10.0]\nmaterial = { texture = \"asphalt\" }\n\
         [[ramp]]\npose = { position_m = [2.0, 0.0, 0.0], yaw_deg = 0.0 }\nlength_m = 4.0\nwidth_m = 2.0\nrise_m = 0.6\n\
         material = { texture = \"concrete\" }\n\
         [[box]]\npose = { position_m = [7.0, 0.0, 0.0] }\nsize_m = [2.0, 2.0, 0.6]\nmaterial = { texture = \"concrete\" }\n\
         [[ramp]]\npose = { position_m = [12.0, 0.0, 0.0], yaw_deg = 180.0 }\nlength_m = 4.0\nwidth_m = 2.0\nrise_m = 0.6\n\
         material = { texture = \"concrete\" }\n",
    )
    .expect("scene parses")
}

/// Records the chassis poses the camera is rendered from; the image is blank.
struct PoseRecorder(Rc<RefCell<Vec<(f64, RigidPose)>>>);

impl FrameSource for PoseRecorder {
    fn render(
        &mut self,
        world_from_robot: &RigidPose,
        time_s: f64,
    ) -> Result<GrayImage, BodyError> {
        self.0.borrow_mut().push((time_s, *world_from_robot));
        Ok(GrayImage::from_fn(32, 24, |_, _| 128))
    }
}

#[test]
fn climbs_and_descends_a_15_percent_ramp_and_the_camera_pitches_with_it() {
    let scene = ramp_scene();
    let world = World::from_scene(
        &scene,
        &P3atConfig::default(),
        [0.0, 0.0],
        0.0,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    let sim = Simulation::new(
        world,
        BaseConfig::default(),
        OdometryConfig::default(),
        SeamConfig {
            camera_rate_hz: 15.0,
            ..SeamConfig::default()
        },
    )
    .unwrap();
    let poses = Rc::new(RefCell::new(Vec::new()));
    let (shared, mut camera, mut base, clock) =
        seam::bodies(sim, Box::new(PoseRecorder(poses.clone())));
    base.command(Velocity {
        forward_mps: 0.35,
        turn_rate_dps: 0.0,
    })
    .unwrap();
    let mut max_tilt_deg: f64 = 0.0;
    let mut max_z: f64 = 0.0;
    while let Some(frame) = camera.next_frame().unwrap() {
        assert_eq!(frame.time_s, clock.now_s(), "frame time is simulated time");
        let x = shared
            .borrow()
            .ground_truth()
            .world_from_robot
            .translation_m[0];
        if x > 17.0 || frame.time_s > 80.0 {
            break;
        }
    }
    base.stop().unwrap();
    let sim = shared.borrow();
    for g in sim.truth() {
        let p = g.world_from_robot;
        max_tilt_deg = max_tilt_deg.max(p.tilt_rad().to_degrees());
        max_z = max_z.max(p.translation_m[2]);
        assert!(
            p.roll_left_up_rad().to_degrees().abs() < 2.0,
            "rolled at {:?}",
            p.translation_m
        );
    }
    let end = sim.ground_truth().world_from_robot.translation_m;
    println!("end {end:?}, max tilt {max_tilt_deg:.2}°, max z {max_z:.3} m");
    assert!(end[0] > 17.0, "did not get over the ramp: {end:?}");
    assert!(end[2].abs() < 0.01, "not back on the floor: {end:?}");
    assert!((max_z - 0.6).abs() < 0.02, "plateau height {max_z}");
    let slope_deg = 0.15f64.atan().to_degrees();
    assert!(
        max_tilt_deg < slope_deg + 2.0,
        "tilted {max_tilt_deg}° on an {slope_deg}° ramp"
    );
    // The camera frames: nose up on the way up, nose down on the way down, level on the
    // plateau — the chassis pitch, which the renderer composes with the mount.
    let poses = poses.borrow();
    let pitch_at = |lo: f64, hi: f64| -> Vec<f64> {
        poses
            .iter()
            .filter(|(_, p)| (lo..hi).contains(&p.translation_m[0]))
            .map(|(_, p)| p.pitch_up_rad().to_degrees())
            .collect()
    };
    let up = pitch_at(3.0, 5.0);
    let top = pitch_at(6.4, 7.6); // all four wheels on the plateau (6 m to 8 m)
    let down = pitch_at(9.0, 11.0);
    assert!(!up.is_empty() && !top.is_empty() && !down.is_empty());
    for p in &up {
        assert!(
            (p - slope_deg).abs() < 0.5,
            "camera pitch {p}° on the way up ({slope_deg}°)"
        );
    }
    for p in &top {
        assert!(p.abs() < 0.5, "camera pitch {p}° on the plateau");
    }
    for p in &down {
        assert!(
            (p + slope_deg).abs() < 0.5,
            "camera pitch {p}° on the way down"
        );
    }
    // Speed held on the climb: 2 m of slope in about 2 / 0.35 s.
    let t_at = |x: f64| {
        poses
            .iter()
            .find(|(_, p)| p.translation_m[0] >= x)
            .map(|(t, _)| *t)
            .unwrap()
    };
    let climb_s = t_at(5.0) - t_at(3.0);
    let along_slope = 2.0 / (slope_deg.to_radians().cos());
    assert!(
        (along_slope / climb_s - 0.35).abs() < 0.02,
        "climbed at {} m/s",
        along_slope / climb_s
    );
}
