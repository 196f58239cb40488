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

/// Runs the teacher along `path` to the end (or 400 s), calling `each_step` after
/// every simulation step.
fn teach_path(
    path: &[[f64; 2]],
    config: TeacherConfig,
    base: BaseConfig,
    mut each_step: impl FnMut(&Simulation),
) -> Simulation {
    let start = path[0];
    let heading = (path[1][1] - start[1]).atan2(path[1][0] - start[0]);
    let world = World::from_scene(
        &scene(),
        &P3atConfig::default(),
        start,
        heading,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    let teacher = SimTeacher::new(path.to_vec(), config, &base).expect("teacher");
    let mut sim = Simulation::new(
        world,
        base,
        OdometryConfig::default(),
        SeamConfig::default(),
    )
    .unwrap();
    sim.set_teacher(teacher);
    while !sim.teacher_done() && sim.time_s() < 400.0 {
        sim.step();
        each_step(&sim);
    }
    sim
}

/// Runs the teacher along [`PATH`] to the end; also returns every distinct command that
/// reached the wheels.
fn teach_with_commands(config: TeacherConfig) -> (Simulation, Vec<(f64, f64)>) {
    let mut commands: Vec<(f64, f64)> = Vec::new();
    let sim = teach_path(&PATH, config, BaseConfig::default(), |sim| {
        let t = sim.base().target();
        if !commands.contains(&(t.forward_mps, t.turn_rate_dps)) {
            commands.push((t.forward_mps, t.turn_rate_dps));
        }
    });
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

/// A person who cannot make a bend at speed drives it wide and carries on: the teacher
/// never turns back for a waypoint it has already passed. A 90° bend of radius 5 m in
/// 22.5° steps at the paper's outdoor teach speeds (0.75 m/s, 6 °/s: a 7.2 m turning
/// circle) is too tight to hit every waypoint; the robot must still turn through about
/// 90° in all, not spin back towards a missed waypoint.
#[test]
fn teacher_drives_a_bend_tighter_than_its_turning_circle_without_turning_back() {
    let r = 5.0;
    let mut path = vec![[-6.0, 0.0], [0.0, 0.0]];
    for k in 1..=4 {
        let a = (22.5 * k as f64).to_radians();
        path.push([r * a.sin(), r * (1.0 - a.cos())]);
    }
    path.push([r, r + 8.0]);
    let base = BaseConfig {
        max_forward_mps: 0.8,
        ..BaseConfig::default()
    };
    let config = TeacherConfig {
        forward_mps: 0.75,
        turn_rate_dps: 6.0,
        ..TeacherConfig::default()
    };
    let mut turned_rad = 0.0;
    let mut last_yaw: Option<f64> = None;
    let sim = teach_path(&path, config, base, |sim| {
        let yaw = sim.ground_truth().world_from_robot.yaw_rad();
        if let Some(prev) = last_yaw {
            let d = (yaw - prev + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            turned_rad += d.abs();
        }
        last_yaw = Some(yaw);
    });
    assert!(sim.teacher_done(), "teacher finished within 400 s");
    let turned_deg = turned_rad.to_degrees();
    let end = sim.ground_truth().world_from_robot.translation_m;
    let miss = (end[0] - r).hypot(end[1] - (r + 8.0));
    println!(
        "tight bend: turned {turned_deg:.1}° in all, ended {miss:.3} m from the last waypoint after {:.1} s",
        sim.time_s()
    );
    assert!(
        turned_deg < 90.0 * 1.4,
        "turned {turned_deg:.1}° through a 90° bend: it turned back for a waypoint"
    );
    assert!(miss < 0.1, "ended {miss} m from the last waypoint");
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
