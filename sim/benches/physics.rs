//! Physics throughput for one robot with its world: one fixed 240 Hz step of the P3-AT
//! (chassis, four motored wheels, four skidding contacts) driving a circle on a
//! parking-lot-like scene with a ramp, static boxes and a walking pedestrian, including
//! the base controller and odometry. Target (issue 5): ≥ 20,000 steps per second on one
//! core, so physics stays a small share of a trial's wall time.
//!
//! Run: `cargo bench -p qualnav-sim --bench physics`.

use criterion::{Criterion, criterion_group, criterion_main};
use qualnav::drive::Velocity;
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, World};
use qualnav_sim::seam::{SeamConfig, Simulation};

const SCENE: &str = r#"
[[plane]]
center_m = [0.0, 0.0]
size_m = [80.0, 80.0]
material = { texture = "asphalt" }

[[ramp]]
pose = { position_m = [10.0, -5.0, 0.0], yaw_deg = 90.0 }
length_m = 6.0
width_m = 3.0
rise_m = 0.9
material = { texture = "concrete" }

[[box]]
pose = { position_m = [6.0, 6.0, 0.0], yaw_deg = 20.0 }
size_m = [4.5, 1.8, 1.5]
material = { texture = "car-paint" }

[[box]]
pose = { position_m = [-6.0, 4.0, 0.0] }
size_m = [4.5, 1.8, 1.5]
material = { texture = "car-paint" }

[[cylinder]]
pose = { position_m = [-3.0, -7.0, 0.0] }
radius_m = 0.15
height_m = 3.0
material = { texture = "concrete" }

[[occluder]]
name = "pedestrian"
shape = "cylinder"
size_m = [0.5, 0.5, 1.75]
material = { texture = "noise" }
repeat = true
path = [
  { at_m = [-10.0, 8.0], speed_mps = 1.3 },
  { at_m = [10.0, 8.0], speed_mps = 1.3 },
]
"#;

fn simulation() -> Simulation {
    let scene = Scene::from_toml_str(SCENE).expect("bench scene parses");
    let world = World::from_scene(
        &scene,
        &P3atConfig::default(),
        [0.0, 0.0],
        0.0,
        &PhysicsConfig::default(),
    )
    .expect("world builds");
    let seam = SeamConfig {
        record_every_step: false,
        ..SeamConfig::default()
    };
    let mut sim = Simulation::new(
        world,
        BaseConfig::default(),
        OdometryConfig::default(),
        seam,
    )
    .expect("simulation");
    sim.command(Velocity {
        forward_mps: 0.5,
        turn_rate_dps: 15.0,
    })
    .expect("command");
    // Past the settling and the acceleration ramps: steady driving.
    sim.run_for(3.0);
    sim
}

fn bench(c: &mut Criterion) {
    let mut sim = simulation();
    c.bench_function("physics_step_p3at_parking_lot", |b| b.iter(|| sim.step()));
    // 240 steps = one simulated second.
    let mut sim = simulation();
    c.bench_function("physics_one_simulated_second", |b| {
        b.iter(|| sim.run_for(1.0))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
