//! The Pioneer 3-AT as Rapier bodies: a chassis box and four wheels on revolute joints,
//! each joint driven by a velocity motor with a torque limit. Left and right pairs get
//! their own speeds; the robot turns by skidding (ARCHITECTURE.md, "The simulator"; the paper's
//! robot, Chen & Birchfield §V).
//!
//! Figures and where they come from:
//! - body 0.508 × 0.497 × 0.277 m, 12 kg without batteries, 0.7 m/s and 140°/s maximum,
//!   35 % maximum grade, 215 mm tyres: the MobileRobots Pioneer 3-AT datasheet
//!   (as restated in the P3-AT operations manual and the ROS `bender_base` README).
//! - ARIA's `params/p3at.p`: RobotWidth 505 mm, RobotLength 626 mm (with bumpers),
//!   DiffConvFactor 0.0034 (so the *effective* skid-steer track is 2/0.0034 mm = 0.588 m,
//!   used by [`crate::base`]), DistConvFactor 0.465 mm per encoder tick.
//! - wheelbase ≈ 0.27 m and track ≈ 0.39–0.40 m: the Pioneer 3-AT URDF/Gazebo and Webots
//!   models place the wheel axles about ±0.135 m fore/aft and ±0.197 m left/right.
//!
//! Frames: the robot frame (`world_from_robot`) is the chassis body's frame: x forward,
//! y left, z up, origin on the ground plane (when resting on flat ground) midway between
//! the four wheel contacts. The chassis box and the wheels hang off it at their heights,
//! so ground truth positions are ground positions and a camera mount height is a height
//! above ground.

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Wheel order used everywhere in the simulator.
pub const WHEEL_NAMES: [&str; 4] = ["front_left", "rear_left", "front_right", "rear_right"];

/// Geometry, masses and motors of the simulated Pioneer 3-AT.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct P3atConfig {
    /// Chassis box length (x), metres. Datasheet: 0.508 m.
    pub body_length_m: f64,
    /// Chassis box width (y) between the wheels, metres. The datasheet's 0.497 m overall
    /// width includes the tyres; the box that can hit things between them is narrower.
    pub body_width_m: f64,
    /// Height of the chassis box's top above ground, metres. Datasheet: 0.277 m.
    pub body_top_m: f64,
    /// Ground clearance under the chassis box, metres (≈ 0.08 m on the P3-AT).
    pub ground_clearance_m: f64,
    /// Chassis mass with batteries, kilograms. 12 kg bare (datasheet) plus three
    /// hot-swap batteries of ≈ 2.1 kg, minus the four wheels below.
    pub chassis_mass_kg: f64,
    /// Mass of one wheel with tyre and hub, kilograms.
    pub wheel_mass_kg: f64,
    /// Tyre radius, metres (215 mm tyres on the datasheet; ≈ 0.11 m).
    pub wheel_radius_m: f64,
    /// Distance between front and rear axles, metres (URDF/Webots ≈ 0.27 m).
    pub wheelbase_m: f64,
    /// Distance between left and right wheel centres, metres (URDF/Webots ≈ 0.394 m).
    pub track_m: f64,
    /// Maximum motor torque at one wheel, newton-metres. Enough for the datasheet's 35 %
    /// grade with batteries (≈ 1.7 N·m per wheel) and for turning in place on asphalt
    /// (≈ 0.56 μ m g r / 4 ≈ 2.2 N·m at μ = 0.8), with a margin; more than that stalls.
    pub max_wheel_torque_nm: f64,
    /// Gain of the wheel velocity servo (Rapier acceleration-based motor damping factor).
    /// High: the P3-AT's firmware PID holds wheel speed tightly until the torque limit.
    pub wheel_servo_gain: f64,
    /// Tyre friction coefficient. Combined *multiplicatively* with the ground material's
    /// coefficient, so with 1.0 the ground's value is the tyre–ground friction.
    pub tyre_friction: f64,
}

impl Default for P3atConfig {
    fn default() -> Self {
        Self {
            body_length_m: 0.508,
            body_width_m: 0.30,
            body_top_m: 0.277,
            ground_clearance_m: 0.08,
            chassis_mass_kg: 14.3,
            wheel_mass_kg: 1.0,
            wheel_radius_m: 0.11,
            wheelbase_m: 0.27,
            track_m: 0.394,
            max_wheel_torque_nm: 4.0,
            wheel_servo_gain: 1.0e4,
            tyre_friction: 1.0,
        }
    }
}

impl P3atConfig {
    /// Total mass, kilograms.
    pub fn total_mass_kg(&self) -> f64 {
        self.chassis_mass_kg + 4.0 * self.wheel_mass_kg
    }

    /// Wheel centre in the robot frame, in [`WHEEL_NAMES`] order.
    pub fn wheel_position_in_robot(&self, wheel: usize) -> [f64; 3] {
        let x = if wheel.is_multiple_of(2) { 0.5 } else { -0.5 } * self.wheelbase_m;
        let y = if wheel < 2 { 0.5 } else { -0.5 } * self.track_m;
        [x, y, self.wheel_radius_m]
    }

    /// Checks that the numbers describe a buildable robot.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("body_length_m", self.body_length_m),
            ("body_width_m", self.body_width_m),
            ("body_top_m", self.body_top_m),
            ("chassis_mass_kg", self.chassis_mass_kg),
            ("wheel_mass_kg", self.wheel_mass_kg),
            ("wheel_radius_m", self.wheel_radius_m),
            ("wheelbase_m", self.wheelbase_m),
            ("track_m", self.track_m),
            ("max_wheel_torque_nm", self.max_wheel_torque_nm),
            ("wheel_servo_gain", self.wheel_servo_gain),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} must be a positive number, got {v}"));
            }
        }
        if !(self.ground_clearance_m >= 0.0 && self.ground_clearance_m < self.body_top_m) {
            return Err(format!(
                "ground_clearance_m must be in [0, body_top_m = {}), got {}",
                self.body_top_m, self.ground_clearance_m
            ));
        }
        if !(self.tyre_friction.is_finite() && self.tyre_friction >= 0.0) {
            return Err(format!(
                "tyre_friction must be >= 0, got {}",
                self.tyre_friction
            ));
        }
        Ok(())
    }
}

/// Handles of the robot's bodies and joints in a Rapier world.
#[derive(Clone, Debug)]
pub struct P3at {
    pub config: P3atConfig,
    pub chassis: RigidBodyHandle,
    /// Wheel bodies in [`WHEEL_NAMES`] order.
    pub wheels: [RigidBodyHandle; 4],
    pub joints: [ImpulseJointHandle; 4],
    /// Wheel angle relative to the chassis, radians, accumulated (what encoders count).
    wheel_angle_rad: [f64; 4],
}

/// Collision group of the robot's colliders: the chassis and wheels never touch each
/// other (the joints already disable wheel–chassis contact; this also keeps a wheel off
/// its neighbour), everything else collides with everything.
const ROBOT_GROUP: Group = Group::GROUP_1;

impl P3at {
    /// Builds the robot resting on the ground at `world_from_robot` (origin on the
    /// ground, see the module doc). `spawn_lift_m` raises it a little so it settles
    /// onto uneven ground instead of starting interpenetrated.
    pub fn build(
        world: &mut PhysicsWorld,
        config: &P3atConfig,
        world_from_robot: Pose,
    ) -> Result<P3at, String> {
        config.validate()?;
        let c = config;
        let robot_groups = InteractionGroups::new(
            ROBOT_GROUP,
            Group::ALL.difference(ROBOT_GROUP),
            InteractionTestMode::And,
        );
        let chassis_body = RigidBodyBuilder::dynamic()
            .pose(world_from_robot)
            // A real robot never sleeps while its motors are commanded; sleeping would
            // also freeze it between two camera frames at a zero command.
            .can_sleep(false)
            .build();
        let chassis = world.bodies.insert(chassis_body);
        let half_height = 0.5 * (c.body_top_m - c.ground_clearance_m);
        let box_centre_z = c.ground_clearance_m + half_height;
        let chassis_collider = ColliderBuilder::cuboid(
            (0.5 * c.body_length_m) as f32,
            (0.5 * c.body_width_m) as f32,
            half_height as f32,
        )
        .translation(Vector::new(0.0, 0.0, box_centre_z as f32))
        .mass(c.chassis_mass_kg as f32)
        // Plastic/aluminium against walls: slides off rather than climbing them.
        .friction(0.3)
        .friction_combine_rule(CoefficientCombineRule::Multiply)
        .collision_groups(robot_groups)
        .build();
        world
            .colliders
            .insert_with_parent(chassis_collider, chassis, &mut world.bodies);

        let mut wheels = Vec::with_capacity(4);
        let mut joints = Vec::with_capacity(4);
        for i in 0..4 {
            let p = c.wheel_position_in_robot(i);
            let anchor_in_robot = Vector::new(p[0] as f32, p[1] as f32, p[2] as f32);
            let wheel_pose = world_from_robot * Pose::from_translation(anchor_in_robot);
            let wheel_body = RigidBodyBuilder::dynamic()
                .pose(wheel_pose)
                .can_sleep(false)
                .build();
            let wheel = world.bodies.insert(wheel_body);
            // A ball, not a cylinder: a point contact at the bottom of the tyre is what a
            // round tyre on firm ground has; it is smooth on heightfield triangle edges
            // and ramp crests where cylinder–triangle manifolds jitter, and it is the
            // cheapest contact there is. The revolute joint keeps the ball from rolling
            // sideways, so it behaves as a wheel (lateral motion can only be a skid).
            let collider = ColliderBuilder::ball(c.wheel_radius_m as f32)
                .mass(c.wheel_mass_kg as f32)
                .friction(c.tyre_friction as f32)
                // Multiply with the ground's coefficient (Multiply outranks the default
                // Average), so the ground material alone sets tyre–ground friction.
                .friction_combine_rule(CoefficientCombineRule::Multiply)
                .restitution(0.0)
                .collision_groups(robot_groups)
                .build();
            world
                .colliders
                .insert_with_parent(collider, wheel, &mut world.bodies);
            let joint = RevoluteJointBuilder::new(Vector::Y)
                .local_anchor1(anchor_in_robot)
                .local_anchor2(Vector::ZERO)
                .motor_model(MotorModel::AccelerationBased)
                .motor_velocity(0.0, c.wheel_servo_gain as f32)
                .motor_max_force(c.max_wheel_torque_nm as f32)
                .contacts_enabled(false)
                .build();
            joints.push(world.impulse_joints.insert(chassis, wheel, joint, true));
            wheels.push(wheel);
        }
        Ok(P3at {
            config: config.clone(),
            chassis,
            wheels: wheels.try_into().expect("four wheels"),
            joints: joints.try_into().expect("four joints"),
            wheel_angle_rad: [0.0; 4],
        })
    }

    /// Sets the wheel servo targets, radians per second of wheel rotation; positive rolls
    /// the robot forward.
    pub fn set_wheel_speeds(&self, world: &mut PhysicsWorld, left_radps: f64, right_radps: f64) {
        for (i, joint) in self.joints.iter().enumerate() {
            let target = if i < 2 { left_radps } else { right_radps };
            if let Some(j) = world.impulse_joints.get_mut(*joint, true) {
                j.data.set_motor_velocity(
                    JointAxis::AngX,
                    target as f32,
                    self.config.wheel_servo_gain as f32,
                );
            }
        }
    }

    /// Wheel spin relative to the chassis about the axle, radians per second
    /// ([`WHEEL_NAMES`] order).
    pub fn wheel_rates_radps(&self, world: &PhysicsWorld) -> [f64; 4] {
        let chassis = &world.bodies[self.chassis];
        let axle_in_world = chassis.rotation() * Vector::Y;
        let chassis_angvel = chassis.angvel();
        std::array::from_fn(|i| {
            let wheel = &world.bodies[self.wheels[i]];
            f64::from((wheel.angvel() - chassis_angvel).dot(axle_in_world))
        })
    }

    /// Integrates the wheel angles over one step of `dt_s` (call after each step).
    pub(crate) fn integrate_wheel_angles(&mut self, world: &PhysicsWorld, dt_s: f64) {
        let rates = self.wheel_rates_radps(world);
        for (angle, rate) in self.wheel_angle_rad.iter_mut().zip(rates) {
            *angle += rate * dt_s;
        }
    }

    /// Accumulated wheel angles relative to the chassis, radians — what the encoders
    /// measure ([`WHEEL_NAMES`] order).
    pub fn wheel_angles_rad(&self) -> [f64; 4] {
        self.wheel_angle_rad
    }
}
