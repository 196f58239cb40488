//! The simulated teacher drives a path like a person with a joystick, and the whole
//! trial is deterministic.

use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, World};
use qualnav_sim::seam::{SeamConfig, Simulation};
use qualnav_sim::teacher::{SimTeacher, TeacherConfig, TeacherPhase};

/// 10 m with two turns: 4 m east, 3 m north (left turn), 3 m east (right turn).
const PATH: [[f64; 2]; 4] = [[0.0, 0.0], [4.0, 0.0], [4.0, 3.0], [7.0, 3.0]];

fn scene() -> Scene {
    Scene::from_toml_str(
        "[[plane]]\ncenter_m = [3.5, 1.5]\nsize_m = [30.0, 30.0]\n\
         material = { texture = \"planks\" }\n\
         [[box]]\npose = { position_m = [9.0, -2.0, 0.0] }\nsize_m = [1.0, 1.0, 1.0]\n\
         material = { texture = \"bricks\" }\n",
    )
    .expect("scene parses")
}

/// Runs the teacher to the end; also returns every distinct command that reached the
/// wheels.
fn teach_with_commands(config: TeacherConfig) -> (Simulation, Vec<(f64, f64)>) {
    let world = World::from_scene(
        &scene(),
        &P3atConfig::default(),
        PATH[0],
        0.0,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    let base = BaseConfig::default();
    let teacher = SimTeacher::new(PATH.to_vec(), config, &base).expect("teacher");
    let mut sim = Simulation::new(
        world,
        base,
        OdometryConfig::default(),
        SeamConfig::default(),
    )
    .unwrap();
    sim.set_teacher(teacher);
    let mut commands: Vec<(f64, f64)> = Vec::new();
    while !sim.teacher_done() && sim.time_s() < 400.0 {
        sim.step();
        let t = sim.base().target();
        if !commands.contains(&(t.forward_mps, t.turn_rate_dps)) {
            commands.push((t.forward_mps, t.turn_rate_dps));
        }
    }
    (sim, commands)
}

fn teach(config: TeacherConfig) -> Simulation {
    teach_with_commands(config).0
}

fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

#[test]
fn teacher_drives_10m_with_two_turns_and_stops_at_the_last_waypoint() {
    // The paper's indoor teach speeds (§V): 100 mm/s, 4 °/s.
    let config = TeacherConfig::default();
    let (sim, commands) = teach_with_commands(config.clone());
    assert!(
        sim.teacher_done(),
        "teacher still driving at {} s",
        sim.time_s()
    );
    assert_eq!(
        sim.teacher().map(SimTeacher::phase),
        Some(TeacherPhase::Done)
    );
    let end = sim.ground_truth().world_from_robot.translation_m;
    let miss = (end[0] - PATH[3][0]).hypot(end[1] - PATH[3][1]);
    println!(
        "ended at ({:.3}, {:.3}), {miss:.4} m from the last waypoint after {:.1} s",
        end[0],
        end[1],
        sim.time_s()
    );
    assert!(miss < 0.05, "ended {miss} m from the last waypoint");
    // It followed the path, not a shortcut: every recorded pose is near a leg.
    let worst = sim
        .truth()
        .iter()
        .map(|g| {
            let p = [
                g.world_from_robot.translation_m[0],
                g.world_from_robot.translation_m[1],
            ];
            PATH.windows(2)
                .map(|w| distance_to_segment(p, w[0], w[1]))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max);
    println!("largest distance from the path: {worst:.3} m");
    assert!(worst < 0.3, "strayed {worst} m from the path");
    // Like a person with a joystick: only the teach speeds or zero ever reached the
    // wheels, it turned both ways and it turned in place at the corners.
    println!("commands: {commands:?}");
    let (v, w) = (config.forward_mps, config.turn_rate_dps);
    for &(f, t) in &commands {
        assert!(
            (f == 0.0 || f == v) && (t == 0.0 || t.abs() == w),
            "command ({f}, {t})"
        );
    }
    assert!(commands.contains(&(0.0, w)) && commands.contains(&(0.0, -w)));
    assert!(commands.contains(&(v, 0.0)));
    let t = sim.base().target();
    assert_eq!(
        (t.forward_mps, t.turn_rate_dps),
        (0.0, 0.0),
        "stopped at the end"
    );
}

#[test]
fn teacher_at_parking_lot_speeds_also_lands_on_the_waypoint() {
    // The paper's outdoor teach speeds: 750 mm/s (the datasheet's 0.7 m/s maximum
    // here), 6 °/s; the driver lets go of the stick a metre early.
    let sim = teach(TeacherConfig {
        forward_mps: 0.7,
        turn_rate_dps: 6.0,
        ..TeacherConfig::default()
    });
    assert!(sim.teacher_done());
    let end = sim.ground_truth().world_from_robot.translation_m;
    let miss = (end[0] - PATH[3][0]).hypot(end[1] - PATH[3][1]);
    println!(
        "fast teach: ({:.3}, {:.3}) {miss:.4} m from the last waypoint after {:.1} s",
        end[0],
        end[1],
        sim.time_s()
    );
    assert!(miss < 0.05, "ended {miss} m from the last waypoint");
}

#[test]
fn the_same_trial_twice_gives_bitwise_identical_poses() {
    let config = TeacherConfig {
        forward_mps: 0.4,
        turn_rate_dps: 20.0,
        ..TeacherConfig::default()
    };
    let bits = |sim: &Simulation| -> Vec<u64> {
        sim.truth()
            .iter()
            .flat_map(|g| {
                let p = g.world_from_robot;
                p.translation_m
                    .into_iter()
                    .chain(p.rotation_xyzw)
                    .map(f64::to_bits)
            })
            .collect()
    };
    let a = teach(config.clone());
    let b = teach(config);
    assert!(a.truth().len() > 1000, "{} steps recorded", a.truth().len());
    assert_eq!(a.truth().len(), b.truth().len());
    assert!(bits(&a) == bits(&b), "pose sequences differ");
    assert_eq!(a.odometry(), b.odometry());
}
