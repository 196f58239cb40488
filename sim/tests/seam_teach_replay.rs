//! End to end through the seam: the simulated teacher drives a short straight path
//! while the rendered camera feeds a `nav` Teacher (teach_loop); then, from a start
//! offset sideways and turned a little, the `nav` Replayer drives the simulated base
//! through `replay_loop` from the rendered frames alone, and finishes near the taught
//! end. Needs an off-screen wgpu adapter (llvmpipe/lavapipe on a machine without GPU).

use std::cell::Cell;
use std::ops::ControlFlow;
use std::rc::Rc;
use std::time::{Duration, Instant};

use qualnav::drive::Clock;
use qualnav::replay::{ReplayConfig, Replayer};
use qualnav::run::{ReplayEnd, replay_loop, teach_loop};
use qualnav::teach::{TeachConfig, Teacher};
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::camera::CameraModel;
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, World};
use qualnav_sim::render::Renderer;
use qualnav_sim::seam::{self, SeamConfig, Simulation};
use qualnav_sim::teacher::{SimTeacher, TeacherConfig};
use qualnav_sim::timing::{TimedCamera, TimedRenderer};

/// A small textured room: floor, walls ahead and to the sides (ending at the front
/// wall's face, so that no two tops overlap at one height), boxes and a poster.
const ROOM: &str = r#"
[[plane]]
center_m = [3.0, 0.0]
size_m = [14.0, 8.0]
material = { texture = "planks", tile_m = [1.0, 1.0] }

[[box]]
pose = { position_m = [8.0, 0.0, 0.0] }
size_m = [0.2, 8.0, 2.5]
material = { texture = "bricks", tile_m = [1.0, 1.0] }

[[box]]
pose = { position_m = [2.45, 3.0, 0.0] }
size_m = [10.9, 0.2, 2.5]
material = { texture = "painted-wall", tile_m = [2.0, 2.0], seed = 3 }

[[box]]
pose = { position_m = [2.45, -3.0, 0.0] }
size_m = [10.9, 0.2, 2.5]
material = { texture = "bricks", tile_m = [1.2, 1.2], seed = 5 }

[[box]]
pose = { position_m = [5.5, 1.2, 0.0], yaw_deg = 15.0 }
size_m = [0.8, 0.6, 0.9]
material = { texture = "noise", tile_m = [0.5, 0.5], seed = 7 }

[[box]]
pose = { position_m = [6.0, -1.4, 0.0], yaw_deg = -10.0 }
size_m = [0.7, 0.7, 1.2]
material = { texture = "checker", seed = 2 }
"#;

const START: [f64; 2] = [0.0, 0.0];
/// Teach and replay speeds: the paper's indoor trial (§V-A) teaches at 100 mm/s and,
/// because of latency, replays 2.5× slower at 40 mm/s.
const TEACH_SPEED_MPS: f64 = 0.1;
const REPLAY_SPEED_MPS: f64 = 0.04;
const END: [f64; 2] = [2.0, 0.0];

fn simulation(scene: &Scene, start: [f64; 2], yaw_deg: f64) -> Simulation {
    let world = World::from_scene(
        scene,
        &P3atConfig::default(),
        start,
        yaw_deg,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    Simulation::new(
        world,
        BaseConfig::default(),
        OdometryConfig::default(),
        SeamConfig {
            camera_rate_hz: 15.0,
            max_duration_s: 200.0,
            record_every_step: true,
        },
    )
    .expect("simulation")
}

#[test]
fn simulated_camera_feeds_nav_teacher_then_replayer_to_the_end() {
    let scene = Scene::from_toml_str(ROOM).expect("room parses");
    let camera_model = CameraModel::webcam();

    // Teach: the simulated person drives 2 m straight.
    let mut sim = simulation(&scene, START, 0.0);
    let base_config = BaseConfig::default();
    let teacher = SimTeacher::new(
        vec![START, END],
        TeacherConfig {
            forward_mps: TEACH_SPEED_MPS,
            ..TeacherConfig::default()
        },
        &base_config,
    )
    .unwrap();
    sim.set_teacher(teacher);
    let render_time = Rc::new(Cell::new(Duration::ZERO));
    let camera_time = Rc::new(Cell::new(Duration::ZERO));
    let renderer = Renderer::new(&scene, &camera_model).expect("renderer (needs a wgpu adapter)");
    let renderer = TimedRenderer(renderer, render_time.clone());
    let (shared, camera, _base, clock) = seam::bodies(sim, Box::new(renderer));
    let mut camera = TimedCamera(camera, camera_time.clone());
    let loops_started = Instant::now();
    let mut teach_frames = 0u64;
    let route = teach_loop(
        &mut camera,
        Teacher::new(TeachConfig::default()).unwrap(),
        |frame, _| {
            teach_frames += 1;
            assert_eq!(frame.time_s, clock.now_s());
            ControlFlow::Continue(())
        },
    )
    .expect("teaching");
    let mut loops = loops_started.elapsed();
    let taught_end = shared
        .borrow()
        .ground_truth()
        .world_from_robot
        .translation_m;
    println!(
        "taught {} segments from {teach_frames} frames in {:.1} s simulated; ended at {taught_end:?}",
        route.segments.len(),
        clock.now_s()
    );
    assert!(shared.borrow().teacher_done());
    assert!(
        route.segments.len() >= 10,
        "{} segments",
        route.segments.len()
    );

    // Replay from 5 cm to the left, turned 2° right.
    let sim = simulation(&scene, [START[0], START[1] + 0.05], -2.0);
    let renderer = Renderer::new(&scene, &camera_model).expect("renderer");
    let renderer = TimedRenderer(renderer, render_time.clone());
    let (shared, camera, mut base, clock) = seam::bodies(sim, Box::new(renderer));
    let mut camera = TimedCamera(camera, camera_time.clone());
    let mut config = ReplayConfig::default();
    config.control.forward_speed_mps = REPLAY_SPEED_MPS;
    let mut replayer = Replayer::new(route, config).expect("replayer");
    let loops_started = Instant::now();
    let outcome = replay_loop(&mut camera, &mut base, &mut replayer, |_, _| {
        ControlFlow::Continue(())
    })
    .expect("replay");
    loops += loops_started.elapsed();
    let total = loops.as_secs_f64();
    let render_s = render_time.get().as_secs_f64();
    let physics_s = camera_time.get().as_secs_f64() - render_s;
    // Inside the loops, everything outside the camera is the navigator.
    let nav_s = total - camera_time.get().as_secs_f64();
    println!(
        "wall time share of the teach and replay loops ({total:.2} s): physics {:.1} %, rendering {:.1} %, navigation {:.1} %",
        100.0 * physics_s / total,
        100.0 * render_s / total,
        100.0 * nav_s / total
    );
    let end = shared
        .borrow()
        .ground_truth()
        .world_from_robot
        .translation_m;
    println!(
        "replay: {outcome:?} after {:.1} s simulated; ended at {end:?}",
        clock.now_s()
    );
    assert_eq!(outcome.end, ReplayEnd::Finished, "{outcome:?}");
    assert_eq!(outcome.milestones, outcome.segments);
    // Finished near the taught end, and did not drift off the taught line (it started
    // 5 cm left of it).
    let miss = (end[0] - taught_end[0]).hypot(end[1] - taught_end[1]);
    assert!(miss < 0.3, "replay ended {miss} m from the taught end");
    assert!(
        end[1].abs() < 0.1,
        "replay ended {} m off the taught line",
        end[1]
    );
    // The base was stopped by the loop and the robot stands still.
    shared.borrow_mut().run_for(1.0);
    let v = shared.borrow().ground_truth().velocity_mps;
    assert!(v[0].hypot(v[1]) < 1e-3, "still moving: {v:?}");
}
