//! Terrain and bodies from the scene: a heightfield the wheels follow, the datasheet's
//! 35 % maximum grade, walls that stop the robot, a pedestrian that follows its script.

use qualnav::drive::Velocity;
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::physics::{P3atConfig, PhysicsConfig, World};
use qualnav_sim::seam::{SeamConfig, Simulation};

fn sim_in(scene: &str, start: [f64; 2], yaw_deg: f64) -> Simulation {
    let scene = Scene::from_toml_str(scene).expect("scene parses");
    let world = World::from_scene(
        &scene,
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
        SeamConfig::default(),
    )
    .unwrap()
}

/// A 12 m × 4 m heightfield of swells (±6 cm, 2 m long) sampled every 0.25 m.
fn heightfield_scene() -> String {
    let (rows, cols, cell) = (17, 49, 0.25);
    let (x0, y0) = (-1.0, -2.0);
    let mut heights = Vec::new();
    for r in 0..rows {
        let row: Vec<String> = (0..cols)
            .map(|c| {
                let x = x0 + c as f64 * cell;
                let y = y0 + r as f64 * cell;
                format!(
                    "{:.4}",
                    0.06 * (x * std::f64::consts::PI).sin() * (0.3 * y).cos()
                )
            })
            .collect();
        heights.push(format!("[{}]", row.join(", ")));
    }
    format!(
        "[[heightfield]]\norigin_m = [{x0}, {y0}]\ncell_m = {cell}\nheights_m = [{}]\n\
         material = {{ texture = \"grass\" }}\n",
        heights.join(", ")
    )
}

#[test]
fn wheels_follow_a_heightfield() {
    let mut sim = sim_in(&heightfield_scene(), [0.0, 0.0], 0.0);
    sim.command(Velocity {
        forward_mps: 0.4,
        turn_rate_dps: 0.0,
    })
    .unwrap();
    sim.run_for(20.0);
    let end = sim.ground_truth().world_from_robot.translation_m;
    assert!(end[0] > 7.0, "drove only to {end:?}");
    // The robot frame's origin stays on the surface between the wheels: compare with
    // the heightfield's own height (ray cast) under the four wheel contacts.
    let mut worst: f64 = 0.0;
    let mut rose = false;
    for g in sim.truth().iter().skip(240) {
        let p = g.world_from_robot;
        let [x, y, z] = p.translation_m;
        if !(0.5..7.0).contains(&x) {
            continue;
        }
        let ground = sim
            .world()
            .ground_height_m(x, y)
            .unwrap_or_else(|| panic!("no ground under {x} {y} {z}"));
        // The ground under the centre differs from the plane through the contacts
        // by at most the swell's curvature over the wheelbase (a few mm).
        worst = worst.max((z - ground).abs());
        rose |= z > 0.04;
        assert!(p.tilt_rad().to_degrees() < 10.0);
    }
    println!("heightfield: end {end:?}, worst |z - ground| {worst:.4} m");
    assert!(rose, "never rode up a swell");
    assert!(worst < 0.02, "robot origin {worst} m off the terrain");
}

#[test]
fn climbs_the_datasheet_35_percent_grade() {
    // 35 % is the P3-AT's rated maximum grade; concrete (μ 0.75 > 0.35) gives traction.
    let scene = "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [20.0, 10.0]\nmaterial = { texture = \"concrete\" }\n\
                 [[ramp]]\npose = { position_m = [1.0, 0.0, 0.0] }\nlength_m = 4.0\nwidth_m = 2.0\nrise_m = 1.4\n\
                 material = { texture = \"concrete\" }\n\
                 [[box]]\npose = { position_m = [6.0, 0.0, 0.0] }\nsize_m = [2.0, 2.0, 1.4]\nmaterial = { texture = \"concrete\" }\n";
    let mut sim = sim_in(scene, [0.0, 0.0], 0.0);
    sim.command(Velocity {
        forward_mps: 0.35,
        turn_rate_dps: 0.0,
    })
    .unwrap();
    sim.run_for(20.0);
    let end = sim.ground_truth().world_from_robot;
    println!("35 % grade: end {:?}", end.translation_m);
    assert!(
        end.translation_m[0] > 5.3,
        "stalled on the grade at {:?}",
        end.translation_m
    );
    assert!(
        (end.translation_m[2] - 1.4).abs() < 0.02,
        "not on top: {:?}",
        end.translation_m
    );
    let max_tilt = sim
        .truth()
        .iter()
        .map(|g| g.world_from_robot.tilt_rad().to_degrees())
        .fold(0.0, f64::max);
    assert!(
        max_tilt < 0.35f64.atan().to_degrees() + 2.0,
        "tilted {max_tilt}°"
    );
}

#[test]
fn a_wall_stops_the_robot() {
    let scene = "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [20.0, 10.0]\nmaterial = { texture = \"planks\" }\n\
                 [[box]]\npose = { position_m = [3.0, 0.0, 0.0] }\nsize_m = [0.2, 4.0, 1.0]\nmaterial = { texture = \"bricks\" }\n\
                 [[box]]\npose = { position_m = [1.5, 0.0, 0.0] }\nsize_m = [0.2, 4.0, 1.0]\nmaterial = { texture = \"bricks\" }\ncollide = false\n";
    let mut sim = sim_in(scene, [0.0, 0.0], 0.0);
    sim.command(Velocity {
        forward_mps: 0.5,
        turn_rate_dps: 0.0,
    })
    .unwrap();
    sim.run_for(12.0);
    let x = sim.ground_truth().world_from_robot.translation_m[0];
    // The non-colliding box (a picture of a wall) is driven through; the real wall's
    // face is at 2.9 m and the chassis front is 0.254 m ahead of the robot origin.
    println!("wall: robot origin stopped at x = {x:.3} m");
    assert!(x > 2.5 && x < 2.9 - 0.254 + 0.01, "stopped at {x}");
}

#[test]
fn pedestrian_walks_its_script_and_pushes_the_robot_aside() {
    let scene = "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [30.0, 30.0]\nmaterial = { texture = \"asphalt\" }\n\
                 [[occluder]]\nname = \"pedestrian\"\nshape = \"cylinder\"\nsize_m = [0.5, 0.5, 1.75]\n\
                 material = { texture = \"noise\" }\nstart_time_s = 1.0\n\
                 path = [ { at_m = [-3.0, 0.4], speed_mps = 1.0 }, { at_m = [3.0, 0.4] } ]\n";
    let mut sim = sim_in(scene, [0.0, 0.0], 90.0);
    sim.run_for(0.5);
    let before = sim.ground_truth().world_from_robot.translation_m;
    sim.run_for(9.0);
    let world = sim.world();
    let body = world.occluders().bodies()[0];
    let p = world.rapier().bodies[body].translation();
    let scripted = world.occluders().poses(world.time_s())[0].position_m;
    assert!(
        (f64::from(p.x) - scripted[0]).abs() < 1e-3 && (f64::from(p.y) - scripted[1]).abs() < 1e-3
    );
    assert!(
        (scripted[0] - 3.0).abs() < 1e-9,
        "pedestrian at the end of its path"
    );
    // The robot faces +y, its chassis front at y = 0.254 m; the pedestrian (radius
    // 0.25 m) walks along y = 0.4 m, through the chassis: it is a kinematic body, so
    // the robot is shoved aside, not the pedestrian stopped.
    let after = sim.ground_truth().world_from_robot.translation_m;
    let moved = (after[0] - before[0]).hypot(after[1] - before[1]);
    println!("pedestrian shoved the robot {moved:.3} m");
    assert!(moved > 0.05, "robot not pushed ({moved} m)");
}

#[test]
fn robot_starts_on_the_floor_of_a_room_with_a_ceiling_and_on_a_platform_it_starts_on() {
    // A room: floor, a ceiling slab at 3 m, a desk (0.75 m) the start point is under.
    // Highest-surface placement put the robot on the roof of the room.
    let room = "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [10.0, 10.0]\nmaterial = { texture = \"planks\" }\n\
                [[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [10.0, 10.0]\nz_m = 3.0\nmaterial = { texture = \"concrete\" }\n";
    let mut sim = sim_in(room, [0.0, 0.0], 0.0);
    sim.run_for(1.0);
    let z = sim.ground_truth().world_from_robot.translation_m[2];
    assert!(z.abs() < 0.3, "robot origin at z = {z} m, not on the floor");

    // A 0.6 m platform (a box on the ground): the robot starting on it stands on it,
    // not on the ground buried inside it.
    let platform = "[[plane]]\ncenter_m = [0.0, 0.0]\nsize_m = [20.0, 10.0]\nmaterial = { texture = \"concrete\" }\n\
                    [[box]]\npose = { position_m = [0.0, 0.0, 0.0] }\nsize_m = [4.0, 4.0, 0.6]\nmaterial = { texture = \"concrete\" }\n";
    let mut sim = sim_in(platform, [0.0, 0.0], 0.0);
    sim.run_for(1.0);
    let z = sim.ground_truth().world_from_robot.translation_m[2];
    assert!(
        (z - 0.6).abs() < 0.3,
        "robot origin at z = {z} m, not on the platform"
    );
}
