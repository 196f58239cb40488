//! The simulated Pioneer 3-AT against the "Must show" figures: straight driving,
//! turning in place and how ground friction changes it, command latency, odometry.

use qualnav::drive::Velocity;
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, World};
use qualnav_sim::seam::{SeamConfig, Simulation};

fn flat(texture: &str) -> Scene {
    Scene::from_toml_str(&format!(
        "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [60.0, 60.0]\n\
         material = {{ texture = \"{texture}\" }}\n"
    ))
    .expect("test scene parses")
}

fn sim_on(scene: &Scene, base: BaseConfig, odometry: OdometryConfig) -> Simulation {
    let world = World::from_scene(
        scene,
        &P3atConfig::default(),
        [0.0, 0.0],
        0.0,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    Simulation::new(world, base, odometry, SeamConfig::default()).expect("simulation builds")
}

fn yaw_rate_dps(sim: &Simulation) -> f64 {
    sim.ground_truth().angular_velocity_radps[2].to_degrees()
}

#[test]
fn straight_5m_at_0_4_mps_stays_on_the_line() {
    let mut sim = sim_on(
        &flat("planks"),
        BaseConfig::default(),
        OdometryConfig::default(),
    );
    sim.run_for(0.5); // settle on the ground
    let start = sim.ground_truth().world_from_robot.translation_m;
    // 0.4 m/s for 12.5 s is 5 m: the acceleration ramp loses what the deceleration
    // ramp gains (equal limits).
    sim.command(Velocity {
        forward_mps: 0.4,
        turn_rate_dps: 0.0,
    })
    .unwrap();
    sim.run_for(12.5);
    sim.command(Velocity::STOP).unwrap();
    sim.run_for(3.0);
    let end = sim.ground_truth().world_from_robot.translation_m;
    let along = end[0] - start[0];
    let across = end[1] - start[1];
    println!("straight: along {along:.4} m, across {across:.4} m");
    assert!(across.abs() < 0.02, "{across} m off the line");
    assert!(
        (along - 5.0).abs() < 0.03 * 5.0,
        "drove {along} m instead of 5 m"
    );
    // It stands still at the end.
    assert!(sim.ground_truth().velocity_mps[0].abs() < 1e-3);
}

/// Mean yaw rate over [2 s, 6 s] of a turn in place at 30°/s on `texture`.
fn turn_in_place_rate(texture: &str, forward_mps: f64) -> f64 {
    let mut sim = sim_on(
        &flat(texture),
        BaseConfig::default(),
        OdometryConfig::default(),
    );
    sim.run_for(0.5);
    sim.command(Velocity {
        forward_mps,
        turn_rate_dps: 30.0,
    })
    .unwrap();
    // Latency 0.1 s, then 0.3 s of acceleration at 100°/s²; measure well after.
    sim.run_for(2.0);
    let yaw0 = sim.ground_truth().world_from_robot.yaw_rad();
    let mut turned = 0.0;
    let mut last = yaw0;
    for _ in 0..(4 * 240) {
        sim.step();
        let yaw = sim.ground_truth().world_from_robot.yaw_rad();
        let mut d = yaw - last;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        turned += d;
        last = yaw;
    }
    turned.to_degrees() / 4.0
}

#[test]
fn turn_in_place_at_30_dps_and_friction_changes_it() {
    let floor = turn_in_place_rate("planks", 0.0);
    let asphalt = turn_in_place_rate("asphalt", 0.0);
    let grass = turn_in_place_rate("grass", 0.0);
    println!("in place: floor {floor:.3} °/s, asphalt {asphalt:.3} °/s, grass {grass:.3} °/s");
    assert!(
        (floor - 30.0).abs() < 3.0,
        "indoor floor: {floor} °/s for 30 °/s"
    );
    assert!(
        (asphalt - 30.0).abs() < 3.0,
        "asphalt: {asphalt} °/s for 30 °/s"
    );
    // Skid matters: the higher the friction, the harder the wheel servos work against
    // the sideways scrub and the more speed they lose, so grass turns faster than
    // asphalt for the same command (a deterministic simulation: any difference is
    // real, 1 % is well above the last digits of f32).
    let rel = (grass - asphalt) / asphalt;
    assert!(
        rel > 0.01,
        "grass {grass} vs asphalt {asphalt}: {:.2} %",
        rel * 100.0
    );
    // Turning while driving, the sideways (centripetal) force is a larger share of
    // what low friction can give: the difference grows.
    let asphalt_moving = turn_in_place_rate("asphalt", 0.7);
    let grass_moving = turn_in_place_rate("grass", 0.7);
    println!("at 0.7 m/s: asphalt {asphalt_moving:.3} °/s, grass {grass_moving:.3} °/s");
    let rel_moving = (grass_moving - asphalt_moving) / asphalt_moving;
    assert!(
        rel_moving > 0.02 && rel_moving > rel,
        "moving turn: grass {grass_moving} vs asphalt {asphalt_moving}"
    );
}

#[test]
fn turn_rate_step_shows_up_no_earlier_than_the_latency() {
    for latency_s in [0.0, 0.25, 0.6] {
        let base = BaseConfig {
            latency_s,
            ..BaseConfig::default()
        };
        let mut sim = sim_on(&flat("planks"), base, OdometryConfig::default());
        sim.run_for(0.5);
        let t0 = sim.time_s();
        sim.command(Velocity {
            forward_mps: 0.0,
            turn_rate_dps: 30.0,
        })
        .unwrap();
        let mut first_response_s = None;
        while sim.time_s() < t0 + latency_s + 1.0 {
            sim.step();
            let t = sim.time_s() - t0;
            let rate = yaw_rate_dps(&sim);
            if t < latency_s {
                assert!(
                    rate.abs() < 0.2,
                    "latency {latency_s}: yaw rate {rate} °/s at {t} s"
                );
            }
            if first_response_s.is_none() && rate > 1.0 {
                first_response_s = Some(t);
            }
        }
        let first = first_response_s.expect("the robot turned");
        println!("latency {latency_s} s: yaw rate > 1 °/s after {first:.4} s");
        assert!(
            first >= latency_s,
            "responded after {first} s, latency {latency_s} s"
        );
        // ... and not much later: the acceleration limit (100 °/s²) reaches 1 °/s in 10 ms.
        assert!(first < latency_s + 0.1, "responded only after {first} s");
    }
}

#[test]
fn odometry_follows_the_wheels_with_seeded_noise() {
    let run = |seed: u64, scale_error_sd: f64| {
        let odo = OdometryConfig {
            seed,
            scale_error_sd,
            ..OdometryConfig::default()
        };
        let mut sim = sim_on(&flat("planks"), BaseConfig::default(), odo);
        sim.command(Velocity {
            forward_mps: 0.3,
            turn_rate_dps: 0.0,
        })
        .unwrap();
        sim.run_for(8.0);
        sim.command(Velocity::STOP).unwrap();
        sim.run_for(2.0);
        (
            sim.odometry(),
            sim.ground_truth().world_from_robot.translation_m,
        )
    };
    let (a, truth) = run(1, 0.005);
    let (b, _) = run(1, 0.005);
    let (c, _) = run(2, 0.005);
    assert_eq!(a, b, "same seed, same readings");
    assert_ne!(a.ticks, c.ticks, "another seed, other noise");
    // Rolling without slip on flat ground: odometry within the noise of the truth
    // (0.5 % scale error → about 1 cm over 2.4 m; 5 cm is a generous bound).
    let travelled = truth[0];
    assert!(
        (a.x_m - travelled).abs() < 0.05,
        "odometry {} m, truth {travelled} m",
        a.x_m
    );
    assert!(
        a.ticks[0] > 4000 && a.ticks[1] > 4000,
        "ticks {:?}",
        a.ticks
    );
    // In a turn the wheels skid: odometry with the effective track tracks the
    // heading; with the physical track it would overstate it by half.
    let mut sim = sim_on(
        &flat("planks"),
        BaseConfig::default(),
        OdometryConfig::default(),
    );
    sim.command(Velocity {
        forward_mps: 0.0,
        turn_rate_dps: 30.0,
    })
    .unwrap();
    sim.run_for(3.0);
    sim.command(Velocity::STOP).unwrap();
    sim.run_for(1.0);
    let heading = sim.odometry().heading_rad.to_degrees();
    let truth_yaw = sim.ground_truth().world_from_robot.yaw_rad().to_degrees();
    println!("turn: odometry {heading:.2}°, truth {truth_yaw:.2}°");
    assert!(
        (heading - truth_yaw).abs() < 0.05 * truth_yaw.abs(),
        "{heading} vs {truth_yaw}"
    );
}
