//! The simulator behind the navigation seam (`qualnav::drive`): a [`SimCamera`], a
//! [`SimBase`] and a [`SimClock`] that share one [`Simulation`], so the navigator cannot
//! tell the simulator from the robot (ARCHITECTURE.md, "The seam").
//!
//! The simulation advances only when the camera is asked for its next frame: physics
//! runs at its fixed step (240 Hz) up to the next exposure time (camera rate 15–30 Hz),
//! the frame is rendered from the chassis pose at that time, and the frame carries the
//! simulated time. Commands reach the wheels through [`crate::base`] (latency,
//! acceleration limits). Nothing here reads the wall clock; a run goes as fast as the
//! machine allows and is repeatable.

use std::cell::RefCell;
use std::rc::Rc;

use qualnav::drive::{Base, BodyError, Camera, Clock, Frame, Velocity};
use qualnav::image::GrayImage;

use crate::base::{BaseConfig, BaseController, Odometry, OdometryConfig, OdometryReading};
use crate::physics::{GroundTruth, RigidPose, World};
use crate::teacher::SimTeacher;

/// Renders what the robot's camera sees with the robot frame at `world_from_robot` at
/// simulated time `time_s` (moving occluders stand where their scripts put them then).
pub trait FrameSource {
    fn render(&mut self, world_from_robot: &RigidPose, time_s: f64)
    -> Result<GrayImage, BodyError>;
}

/// Why the simulation refused something.
#[derive(Debug, thiserror::Error)]
pub enum SeamError {
    #[error("base: {0}")]
    Base(String),
    #[error("odometry: {0}")]
    Odometry(String),
    #[error("camera: {0}")]
    Camera(String),
    #[error("the base was commanded while the simulated teacher drives")]
    TeacherDriving,
}

/// Camera timing and run length.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SeamConfig {
    /// Frames per second of simulated time (paper's cameras: 15–30 Hz).
    pub camera_rate_hz: f64,
    /// The camera's stream ends at this simulated time, seconds (a safety stop for a
    /// replay that never finishes).
    pub max_duration_s: f64,
    /// Keep the ground truth of every physics step (for metrics and recordings).
    pub record_every_step: bool,
}

impl Default for SeamConfig {
    fn default() -> Self {
        Self {
            camera_rate_hz: 15.0,
            max_duration_s: 600.0,
            record_every_step: true,
        }
    }
}

/// One simulated trial's state: physics, base controller, odometry, an optional
/// simulated teacher at the stick, and the recorded ground truth.
pub struct Simulation {
    world: World,
    base: BaseController,
    odometry: Odometry,
    teacher: Option<SimTeacher>,
    next_teacher_look_s: f64,
    teacher_done: bool,
    config: SeamConfig,
    frames: u64,
    truth: Vec<GroundTruth>,
}

impl Simulation {
    pub fn new(
        world: World,
        base: BaseConfig,
        odometry: OdometryConfig,
        config: SeamConfig,
    ) -> Result<Self, SeamError> {
        if !(config.camera_rate_hz.is_finite() && config.camera_rate_hz > 0.0) {
            return Err(SeamError::Camera(format!(
                "camera_rate_hz must be > 0, got {}",
                config.camera_rate_hz
            )));
        }
        if !(config.max_duration_s.is_finite() && config.max_duration_s > 0.0) {
            return Err(SeamError::Camera(format!(
                "max_duration_s must be > 0, got {}",
                config.max_duration_s
            )));
        }
        let odometry = Odometry::new(odometry, base.effective_track_m, base.wheel_radius_m)
            .map_err(SeamError::Odometry)?;
        let base = BaseController::new(base).map_err(SeamError::Base)?;
        let mut sim = Self {
            world,
            base,
            odometry,
            teacher: None,
            next_teacher_look_s: 0.0,
            teacher_done: false,
            config,
            frames: 0,
            truth: Vec::new(),
        };
        if sim.config.record_every_step {
            sim.truth.push(sim.world.ground_truth());
        }
        Ok(sim)
    }

    /// Hands the stick to a simulated teacher: from now on it drives (base commands
    /// from the navigator are refused) and the camera's stream ends when it is done.
    pub fn set_teacher(&mut self, teacher: SimTeacher) {
        self.next_teacher_look_s = self.world.time_s();
        self.teacher = Some(teacher);
        self.teacher_done = false;
    }

    /// Takes the teacher off the stick (after teaching, before replay).
    pub fn take_teacher(&mut self) -> Option<SimTeacher> {
        self.teacher.take()
    }

    pub fn teacher(&self) -> Option<&SimTeacher> {
        self.teacher.as_ref()
    }

    /// Whether the teacher has finished its path.
    pub fn teacher_done(&self) -> bool {
        self.teacher_done
    }

    /// A velocity command issued now (reaches the wheels after the latency).
    pub fn command(&mut self, velocity: Velocity) -> Result<(), SeamError> {
        let now = self.world.time_s();
        self.base.command(now, velocity).map_err(SeamError::Base)
    }

    /// One fixed physics step, with the teacher looking when it is due.
    pub fn step(&mut self) {
        let now = self.world.time_s();
        if let Some(teacher) = self.teacher.as_mut()
            && !self.teacher_done
            && now + 1e-9 >= self.next_teacher_look_s
        {
            self.next_teacher_look_s += teacher.period_s();
            let truth = self.world.ground_truth();
            match teacher.drive(&truth) {
                // The teacher's stick goes through the same interface as anyone's;
                // its speeds come from a validated config, so a refusal is a bug.
                Some(v) => {
                    if let Err(e) = self.base.command(now, v) {
                        log::error!("simulated teacher's command refused: {e}");
                    }
                }
                None => self.teacher_done = true,
            }
        }
        let dt = self.world.dt_s();
        let (left, right) = self.base.step(now + dt, dt);
        self.world.step(left, right);
        self.odometry
            .update(self.world.time_s(), self.world.wheel_angles_rad());
        if self.config.record_every_step {
            self.truth.push(self.world.ground_truth());
        }
    }

    /// Steps until the simulated time reaches `time_s` (the step that crosses it is
    /// the last).
    pub fn run_until(&mut self, time_s: f64) {
        while self.world.time_s() + 1e-9 < time_s {
            self.step();
        }
    }

    /// Steps for `duration_s` of simulated time.
    pub fn run_for(&mut self, duration_s: f64) {
        let end = self.world.time_s() + duration_s;
        self.run_until(end);
    }

    pub fn time_s(&self) -> f64 {
        self.world.time_s()
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn base(&self) -> &BaseController {
        &self.base
    }

    pub fn config(&self) -> &SeamConfig {
        &self.config
    }

    /// Ground truth now.
    pub fn ground_truth(&self) -> GroundTruth {
        self.world.ground_truth()
    }

    /// Ground truth of every step so far (when `record_every_step`).
    pub fn truth(&self) -> &[GroundTruth] {
        &self.truth
    }

    /// Forgets the recorded ground truth (between teach and replay).
    pub fn clear_truth(&mut self) {
        self.truth.clear();
    }

    /// What the encoders report now.
    pub fn odometry(&self) -> OdometryReading {
        self.odometry.reading()
    }

    /// Frames delivered so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }
}

/// A shared handle on one simulation; camera, base and clock hold clones.
pub type SharedSimulation = Rc<RefCell<Simulation>>;

/// Makes the camera, base and clock of one simulation.
pub fn bodies(
    sim: Simulation,
    source: Box<dyn FrameSource>,
) -> (SharedSimulation, SimCamera, SimBase, SimClock) {
    let shared = Rc::new(RefCell::new(sim));
    let first_exposure_s = shared.borrow().time_s();
    (
        shared.clone(),
        SimCamera {
            sim: shared.clone(),
            source,
            stream_start_s: first_exposure_s,
            index: 0,
        },
        SimBase {
            sim: shared.clone(),
        },
        SimClock { sim: shared },
    )
}

/// The simulated camera: each call advances the simulation to the next exposure and
/// renders it.
pub struct SimCamera {
    sim: SharedSimulation,
    source: Box<dyn FrameSource>,
    /// Exposure `n` is at `stream_start_s + n / camera_rate_hz` (then rounded up to
    /// the physics step), so rounding never accumulates.
    stream_start_s: f64,
    index: u64,
}

impl SimCamera {
    /// Re-times the camera to expose next at the simulation's current time (after the
    /// simulation was stepped without it, e.g. between teach and replay).
    pub fn resync(&mut self) {
        self.stream_start_s = self.sim.borrow().time_s();
        self.index = 0;
    }
}

impl Camera for SimCamera {
    fn next_frame(&mut self) -> Result<Option<Frame>, BodyError> {
        let mut sim = self.sim.borrow_mut();
        if sim.teacher.is_some() && sim.teacher_done {
            return Ok(None);
        }
        let exposure_s = self.stream_start_s + self.index as f64 / sim.config.camera_rate_hz;
        if exposure_s > sim.config.max_duration_s {
            return Ok(None);
        }
        sim.run_until(exposure_s);
        if sim.teacher.is_some() && sim.teacher_done {
            return Ok(None);
        }
        let time_s = sim.time_s();
        let world_from_robot = sim.world.world_from_robot();
        sim.frames += 1;
        self.index += 1;
        drop(sim);
        let image = self.source.render(&world_from_robot, time_s)?;
        Ok(Some(Frame { time_s, image }))
    }
}

/// The simulated base: commands go to the simulation's velocity controller.
pub struct SimBase {
    sim: SharedSimulation,
}

impl Base for SimBase {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        let mut sim = self.sim.borrow_mut();
        if sim.teacher.is_some() && !sim.teacher_done {
            return Err(Box::new(SeamError::TeacherDriving));
        }
        sim.command(velocity).map_err(|e| Box::new(e) as BodyError)
    }
}

/// The simulated clock: simulated time, never the wall clock.
pub struct SimClock {
    sim: SharedSimulation,
}

impl Clock for SimClock {
    fn now_s(&self) -> f64 {
        self.sim.borrow().time_s()
    }
}

/// The wgpu renderer as the camera's frame source: the chassis pose becomes the
/// renderer's robot pose; the mount, lens and sensor are the renderer's camera model.
impl FrameSource for crate::render::Renderer {
    fn render(
        &mut self,
        world_from_robot: &RigidPose,
        time_s: f64,
    ) -> Result<GrayImage, BodyError> {
        let [x, y, z, w] = world_from_robot.rotation_xyzw;
        let pose =
            crate::camera::Pose3::from_quaternion([w, x, y, z], world_from_robot.translation_m);
        let frame = crate::render::Renderer::render(self, &pose, time_s)?;
        Ok(frame.gray)
    }
}
