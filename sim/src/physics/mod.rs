//! The physical world of a simulated trial: Rapier bodies for the ground, the static
//! objects, the moving occluders and the Pioneer 3-AT, stepped at a fixed rate
//! (240 Hz by default) that is independent of the camera's. Time is the step count
//! times the step; wall-clock time never enters, so the same scene, start and commands
//! give bit-identical trajectories on the same machine (ARCHITECTURE.md, "Determinism").
//!
//! Solver and contact choices (see [`PhysicsConfig`]): Coulomb friction per contact
//! point (not Rapier's faster "simplified" model, whose twist constraint adds a
//! torsional friction a tyre's point contact does not have and would bias turning in
//! place), no contact recycling (a rolling ball wheel's contact point must follow the
//! ground, not stay glued to the rotating wheel), 8 solver iterations so four wheel
//! motors, four joints and four skidding contacts converge every step.

pub mod occluders;
pub mod p3at;
pub mod terrain;

use qualnav_scenes::Scene;
use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use occluders::Occluders;
pub use p3at::{P3at, P3atConfig};
pub use terrain::{GroundMaterial, TerrainError};

/// Stepping and solver parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PhysicsConfig {
    /// Physics steps per simulated second. 240 Hz resolves the wheel servos and the
    /// skid contacts well at the P3-AT's speeds; the camera runs at its own rate.
    pub step_hz: f64,
    /// Rapier solver iterations per step.
    pub solver_iterations: usize,
    /// Gravity, metres per second squared (along −z).
    pub gravity_mps2: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            step_hz: 240.0,
            solver_iterations: 8,
            gravity_mps2: 9.81,
        }
    }
}

/// Why a physical world could not be built.
#[derive(Debug, Error)]
pub enum PhysicsError {
    #[error("physics config: {0}")]
    Config(String),
    #[error("robot: {0}")]
    Robot(String),
    #[error("scene: {0}")]
    Terrain(#[from] TerrainError),
    #[error("scene: {0}")]
    Occluder(String),
    #[error("no ground under the start position ({x_m:.3}, {y_m:.3})")]
    NoGround { x_m: f64, y_m: f64 },
}

/// A rigid transform in double precision: `p_in_a = a_from_b * p_in_b`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigidPose {
    /// Translation, metres.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
}

impl RigidPose {
    pub const IDENTITY: RigidPose = RigidPose {
        translation_m: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };

    /// A pose on the ground plane: position `(x, y, z)` and heading `yaw_deg` about +z.
    pub fn from_position_yaw(position_m: [f64; 3], yaw_deg: f64) -> Self {
        let h = 0.5 * yaw_deg.to_radians();
        RigidPose {
            translation_m: position_m,
            rotation_xyzw: [0.0, 0.0, h.sin(), h.cos()],
        }
    }

    /// Position and rotation (ZYX Euler: yaw about z, then pitch about y, then roll
    /// about x), degrees.
    pub fn from_position_ypr_deg(position_m: [f64; 3], yaw: f64, pitch: f64, roll: f64) -> Self {
        let (cy, sy) = (
            (0.5 * yaw.to_radians()).cos(),
            (0.5 * yaw.to_radians()).sin(),
        );
        let (cp, sp) = (
            (0.5 * pitch.to_radians()).cos(),
            (0.5 * pitch.to_radians()).sin(),
        );
        let (cr, sr) = (
            (0.5 * roll.to_radians()).cos(),
            (0.5 * roll.to_radians()).sin(),
        );
        RigidPose {
            translation_m: position_m,
            rotation_xyzw: [
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
                cr * cp * cy + sr * sp * sy,
            ],
        }
    }

    fn from_rapier(p: &Pose) -> Self {
        let t = p.translation;
        let q = p.rotation;
        RigidPose {
            translation_m: [f64::from(t.x), f64::from(t.y), f64::from(t.z)],
            rotation_xyzw: [
                f64::from(q.x),
                f64::from(q.y),
                f64::from(q.z),
                f64::from(q.w),
            ],
        }
    }

    pub(crate) fn to_rapier(self) -> Pose {
        let [x, y, z] = self.translation_m;
        let [qx, qy, qz, qw] = self.rotation_xyzw;
        Pose::from_parts(
            Vector::new(x as f32, y as f32, z as f32),
            Rotation::from_xyzw(qx as f32, qy as f32, qz as f32, qw as f32).normalize(),
        )
    }

    /// Rotates a vector from frame b into frame a.
    pub fn rotate(&self, v: [f64; 3]) -> [f64; 3] {
        let [x, y, z, w] = self.rotation_xyzw;
        // v' = v + 2w (q × v) + 2 q × (q × v)
        let q = [x, y, z];
        let cross = |a: [f64; 3], b: [f64; 3]| {
            [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ]
        };
        let t = cross(q, v).map(|c| 2.0 * c);
        let u = cross(q, t);
        [
            v[0] + w * t[0] + u[0],
            v[1] + w * t[1] + u[1],
            v[2] + w * t[2] + u[2],
        ]
    }

    /// Maps a point from frame b into frame a.
    pub fn transform_point(&self, p: [f64; 3]) -> [f64; 3] {
        let r = self.rotate(p);
        [
            r[0] + self.translation_m[0],
            r[1] + self.translation_m[1],
            r[2] + self.translation_m[2],
        ]
    }

    /// `a_from_c = a_from_b.compose(b_from_c)`.
    pub fn compose(&self, b_from_c: &RigidPose) -> RigidPose {
        let [x1, y1, z1, w1] = self.rotation_xyzw;
        let [x2, y2, z2, w2] = b_from_c.rotation_xyzw;
        RigidPose {
            translation_m: self.transform_point(b_from_c.translation_m),
            rotation_xyzw: [
                w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            ],
        }
    }

    /// Heading: angle of the frame's x axis projected on the ground, radians CCW from +x.
    pub fn yaw_rad(&self) -> f64 {
        let fwd = self.rotate([1.0, 0.0, 0.0]);
        fwd[1].atan2(fwd[0])
    }

    /// Pitch of the x axis above the horizontal, radians (positive nose up).
    pub fn pitch_up_rad(&self) -> f64 {
        let fwd = self.rotate([1.0, 0.0, 0.0]);
        fwd[2].atan2(fwd[0].hypot(fwd[1]))
    }

    /// Roll: elevation of the frame's y axis above the horizontal, radians (positive:
    /// left side up).
    pub fn roll_left_up_rad(&self) -> f64 {
        let left = self.rotate([0.0, 1.0, 0.0]);
        left[2].atan2(left[0].hypot(left[1]))
    }

    /// Tilt of the frame's z axis from vertical, radians (0 upright, > π/2 tipped over).
    pub fn tilt_rad(&self) -> f64 {
        self.rotate([0.0, 0.0, 1.0])[2].clamp(-1.0, 1.0).acos()
    }
}

/// Ground truth of one physics step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Simulated time at the end of the step, seconds.
    pub time_s: f64,
    /// The robot frame (see [`p3at`]) in the world.
    pub world_from_robot: RigidPose,
    /// Chassis linear velocity in the world, metres per second.
    pub velocity_mps: [f64; 3],
    /// Chassis angular velocity in the world, radians per second.
    pub angular_velocity_radps: [f64; 3],
}

/// The simulated world: rapier state, the robot and the occluders.
pub struct World {
    rapier: PhysicsWorld,
    robot: P3at,
    occluders: Occluders,
    config: PhysicsConfig,
    dt_s: f64,
    steps: u64,
}

impl World {
    /// Builds the world of `scene` with the robot standing on the ground at ground
    /// position `(x, y)` and heading `yaw_deg` (its height and tilt come from settling
    /// on whatever ground is there).
    pub fn from_scene(
        scene: &Scene,
        robot: &P3atConfig,
        start_xy_m: [f64; 2],
        start_yaw_deg: f64,
        config: &PhysicsConfig,
    ) -> Result<World, PhysicsError> {
        if !(config.step_hz.is_finite() && config.step_hz >= 30.0) {
            return Err(PhysicsError::Config(format!(
                "step_hz must be >= 30, got {}",
                config.step_hz
            )));
        }
        if config.solver_iterations == 0 {
            return Err(PhysicsError::Config(
                "solver_iterations must be >= 1".into(),
            ));
        }
        let dt_s = 1.0 / config.step_hz;
        let mut rapier = PhysicsWorld::new();
        rapier.gravity = Vector::new(0.0, 0.0, -(config.gravity_mps2 as f32));
        let p = &mut rapier.integration_parameters;
        p.dt = dt_s as f32;
        p.min_ccd_dt = p.dt / 100.0;
        p.num_solver_iterations = config.solver_iterations;
        p.friction_model = FrictionModel::Coulomb;
        p.contact_recycling = false;
        terrain::build_static(scene, &mut rapier)?;
        // Fill the broad phase so the start position can be ray cast.
        rapier.detect_collisions(&(), &());
        let [x, y] = start_xy_m;
        // The floor under the footprint's centre and wheel contacts (the highest of the
        // five, for a start across a step): the robot starts just above it and settles.
        // Headroom: the chassis and the camera mast, with margin.
        const START_HEADROOM_M: f64 = 0.6;
        let footprint = [
            [0.0, 0.0],
            [0.5 * robot.wheelbase_m, 0.5 * robot.track_m],
            [-0.5 * robot.wheelbase_m, 0.5 * robot.track_m],
            [0.5 * robot.wheelbase_m, -0.5 * robot.track_m],
            [-0.5 * robot.wheelbase_m, -0.5 * robot.track_m],
        ];
        let (s, c) = start_yaw_deg.to_radians().sin_cos();
        let mut ground_z: Option<f64> = None;
        for [fx, fy] in footprint {
            let (wx, wy) = (x + c * fx - s * fy, y + s * fx + c * fy);
            if let Some(z) = terrain::floor_below(&rapier, wx, wy, START_HEADROOM_M) {
                ground_z = Some(ground_z.map_or(z, |g| g.max(z)));
            }
        }
        let z = ground_z.ok_or(PhysicsError::NoGround { x_m: x, y_m: y })?;
        // 5 mm above the highest contact: settles within a few steps, no impact.
        let start = RigidPose::from_position_yaw([x, y, z + 0.005], start_yaw_deg);
        let robot =
            P3at::build(&mut rapier, robot, start.to_rapier()).map_err(PhysicsError::Robot)?;
        let occluders =
            Occluders::build(scene, &mut rapier, 0.0).map_err(PhysicsError::Occluder)?;
        Ok(World {
            rapier,
            robot,
            occluders,
            config: config.clone(),
            dt_s,
            steps: 0,
        })
    }

    /// Advances one fixed step with the wheel servo targets (wheel radians per second,
    /// positive forward) held over it.
    pub fn step(&mut self, left_radps: f64, right_radps: f64) {
        self.robot
            .set_wheel_speeds(&mut self.rapier, left_radps, right_radps);
        let end_time_s = (self.steps + 1) as f64 * self.dt_s;
        self.occluders.drive(&mut self.rapier, end_time_s);
        self.rapier.step();
        self.steps += 1;
        self.robot.integrate_wheel_angles(&self.rapier, self.dt_s);
    }

    /// Simulated time, seconds (steps × step length; never the wall clock).
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// Length of one step, seconds.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    pub fn config(&self) -> &PhysicsConfig {
        &self.config
    }

    pub fn robot(&self) -> &P3at {
        &self.robot
    }

    pub fn occluders(&self) -> &Occluders {
        &self.occluders
    }

    /// The robot frame in the world now.
    pub fn world_from_robot(&self) -> RigidPose {
        RigidPose::from_rapier(self.rapier.bodies[self.robot.chassis].position())
    }

    /// Ground truth of the robot now.
    pub fn ground_truth(&self) -> GroundTruth {
        let body = &self.rapier.bodies[self.robot.chassis];
        let v = body.linvel();
        let w = body.angvel();
        GroundTruth {
            time_s: self.time_s(),
            world_from_robot: RigidPose::from_rapier(body.position()),
            velocity_mps: [f64::from(v.x), f64::from(v.y), f64::from(v.z)],
            angular_velocity_radps: [f64::from(w.x), f64::from(w.y), f64::from(w.z)],
        }
    }

    /// Wheel rotations relative to the chassis, radians, accumulated since the start.
    pub fn wheel_angles_rad(&self) -> [f64; 4] {
        self.robot.wheel_angles_rad()
    }

    /// Wheel spin rates relative to the chassis, radians per second.
    pub fn wheel_rates_radps(&self) -> [f64; 4] {
        self.robot.wheel_rates_radps(&self.rapier)
    }

    /// Height of the ground under `(x, y)`, metres (fixed colliders only).
    pub fn ground_height_m(&self, x_m: f64, y_m: f64) -> Option<f64> {
        terrain::ground_below(&self.rapier, x_m, y_m, None)
    }

    /// The Rapier world, for inspection.
    pub fn rapier(&self) -> &PhysicsWorld {
        &self.rapier
    }
}
