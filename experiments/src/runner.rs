//! One trial, teach then replay, in the simulator (paper §IV–V): a simulated person
//! drives the trial's waypoints while the navigator's `Teacher` watches the rendered
//! camera through `teach_loop`; then a fresh world puts the robot back at the start
//! (plus the trial's perturbation) and the navigator's `Replayer` drives the simulated
//! base through `replay_loop` from the images alone. Metrics come from the simulator's
//! ground truth.
//!
//! Wall time is measured for the report only; it never enters the simulation.
//!
//! A [`TrialObserver`] sees every teach and replay frame with the simulator's ground
//! truth as the trial runs (the Rerun recording in [`crate::recording`] is one); the
//! runner itself knows nothing of what an observer does with it.

use std::cell::Cell;
use std::ops::ControlFlow;
use std::rc::Rc;
use std::sync::Arc;
use std::time::{Duration, Instant};

use qualnav::control::Vote;
use qualnav::drive::Frame;
use qualnav::replay::{Decision, ReplayError, ReplayState, Replayer, TaughtMotion};
use qualnav::route::Route;
use qualnav::run::{DriveError, ReplayEnd, replay_loop, teach_loop};
use qualnav::teach::{TeachError, TeachStep, Teacher};
use qualnav_scenes::Scene;
use qualnav_sim::base::{BaseConfig, OdometryConfig};
use qualnav_sim::census::Census;
use qualnav_sim::physics::{GroundTruth, P3atConfig, PhysicsConfig, PhysicsError, World};
use qualnav_sim::render::{Gpu, RenderError, Renderer};
use qualnav_sim::seam::{self, SeamConfig, SeamError, Simulation};
use qualnav_sim::teacher::{SimTeacher, TeacherConfig};
use qualnav_sim::timing::{TimedCamera, TimedRenderer};
use serde::Serialize;

use crate::census::{CensusTally, FeatureCensus};
use crate::exposure::{ExposureLog, ExposureSummary, GainMeter};
use crate::metrics::{ErrorSample, PathMetrics, PoseSample, path_metrics, thin};
pub use crate::progress::Progress;
use crate::progress::teach_duration_s;
use crate::spec::TrialSpec;

/// Why a trial could not be run at all (as opposed to a replay that got lost).
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("scene {0}")]
    Scene(#[from] qualnav_scenes::SceneError),
    #[error("physics world: {0}")]
    Physics(#[from] PhysicsError),
    #[error("simulation: {0}")]
    Seam(#[from] SeamError),
    #[error("renderer: {0}")]
    Render(#[from] RenderError),
    /// The simulated person could not drive the trial's waypoints.
    #[error("teaching: {0}")]
    SimTeacher(String),
    #[error("teaching: {0}")]
    Teach(#[from] TeachError),
    #[error("teaching: {0}")]
    TeachLoop(#[source] DriveError),
    #[error("replay: {0}")]
    Replay(#[from] ReplayError),
    #[error("replay: {0}")]
    ReplayLoop(#[source] DriveError),
}

/// How a replay ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Outcome {
    /// Reached the last milestone.
    Finished,
    /// The navigator gave up (features lost and not re-acquired).
    Lost,
    /// The trial's simulated-time limit ran out first.
    TimedOut,
}

impl Outcome {
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Finished => "finished",
            Outcome::Lost => "lost",
            Outcome::TimedOut => "timed out",
        }
    }
}

/// Wall time spent, seconds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct WallTime {
    pub total_s: f64,
    /// Rigid-body simulation (the camera's wait for its exposure time).
    pub physics_s: f64,
    pub rendering_s: f64,
    /// The navigator (everything in the loops outside the camera).
    pub navigation_s: f64,
}

/// Teaching summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TeachSummary {
    pub frames: u64,
    pub segments: usize,
    pub sim_time_s: f64,
    /// Features kept per segment, mean.
    pub mean_features: f64,
    /// The frames' brightness, contrast and sensor gain.
    pub exposure: ExposureSummary,
}

/// Replay summary.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplaySummary {
    pub outcome: Outcome,
    pub frames: u64,
    /// Milestones reached.
    pub segments_reached: usize,
    pub segments: usize,
    /// Times the navigator stopped because most features vanished (§III-B).
    pub stops: usize,
    pub sim_time_s: f64,
    pub sim_time_limit_s: f64,
    /// The frames' brightness, contrast and sensor gain (`last`: where the replay ended).
    pub exposure: ExposureSummary,
}

/// One tracked feature of a replay frame, as the plots of Fig. 8 need it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FeatureSample {
    /// Index of the feature among its segment's stored features.
    pub index: u16,
    /// u_t: current x relative to the image centre, pixels.
    pub u_current: f32,
    /// u_d: milestone x relative to the image centre, pixels.
    pub u_milestone: f32,
    /// The normalized coordinate y of eq. (1): < 0 turn left, 0..1 no turn, > 1 right.
    pub normalized: f32,
    pub vote: Vote,
}

/// One replay frame as the navigator saw it (for plots and the decisions CSV).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DecisionRow {
    pub frame: u64,
    pub time_s: f64,
    pub segment: usize,
    pub state: &'static str,
    pub command: &'static str,
    pub n_left: usize,
    pub n_right: usize,
    pub tracked: usize,
    pub stored: usize,
    pub mse_px2: Option<f32>,
    /// A milestone was confirmed in this frame; it lay at this frame (the MSE minimum).
    pub milestone_frame: Option<u64>,
    /// Every tracked feature (Fig. 8); at most the segment's stored features (≤ 50).
    #[serde(skip)]
    pub features: Vec<FeatureSample>,
}

/// What a trial shows an observer as it runs: every teach and replay frame with the
/// simulator's ground-truth pose at its exposure. Observers only watch; they cannot
/// change the trial. Every method defaults to doing nothing.
pub trait TrialObserver {
    /// Before teaching starts.
    fn trial_started(&mut self, _spec: &TrialSpec, _scene: &Scene) {}
    /// A teaching frame, the teacher's step on it, and where the robot stood.
    fn teach_frame(&mut self, _frame: &Frame, _step: &TeachStep, _truth: &GroundTruth) {}
    /// Teaching is done: the route and the taught ground-truth path (thinned).
    fn taught(&mut self, _route: &Route, _taught: &[PoseSample]) {}
    /// A replay frame, the replayer's decision on it, and where the robot stood.
    fn replay_frame(&mut self, _frame: &Frame, _decision: &Decision, _truth: &GroundTruth) {}
    /// Replay is done and the robot has come to rest: the replayed ground-truth path
    /// (thinned) and its error against the taught path.
    fn replay_ended(&mut self, _replayed: &[PoseSample], _errors: &[ErrorSample]) {}
}

/// The observer that watches nothing.
pub struct NoObserver;

impl TrialObserver for NoObserver {}

/// Everything one trial produced.
#[derive(Clone, Debug, Serialize)]
pub struct TrialResult {
    pub name: String,
    pub description: String,
    pub scene: String,
    pub camera: String,
    pub adapter: String,
    /// The trial was cut to its first metres (`--quick`).
    pub quick: bool,
    pub path_length_m: f64,
    pub teach: TeachSummary,
    pub replay: ReplaySummary,
    pub metrics: PathMetrics,
    pub wall: WallTime,
    pub paper: crate::spec::PaperResult,
    /// What the features lay on (see [`crate::census`]).
    pub census: FeatureCensus,
    /// The replay's dead zone, pixels (§II-D), for drawing the decision space.
    #[serde(skip)]
    pub dead_zone_px: f32,
    #[serde(skip)]
    pub taught: Vec<PoseSample>,
    #[serde(skip)]
    pub replayed: Vec<PoseSample>,
    #[serde(skip)]
    pub errors: Vec<ErrorSample>,
    #[serde(skip)]
    pub decisions: Vec<DecisionRow>,
}

fn sample(truth: &GroundTruth) -> PoseSample {
    let t = truth.world_from_robot.translation_m;
    PoseSample {
        time_s: truth.time_s,
        x_m: t[0],
        y_m: t[1],
        z_m: t[2],
        yaw_deg: truth.world_from_robot.yaw_rad().to_degrees(),
    }
}

/// How the robot moved in each segment of `route` while it was taught: the path length
/// of the ground truth between the segment's first and milestone frame times, and its net
/// heading change (a segment is short enough to turn one way only; summing the truth's
/// sample-to-sample changes would add up the chassis' jitter).
fn segment_motion(route: &Route, truth: &[GroundTruth]) -> Vec<TaughtMotion> {
    route
        .segments
        .iter()
        .map(|seg| {
            let inside: Vec<&GroundTruth> = truth
                .iter()
                .filter(|g| g.time_s >= seg.first_time_s && g.time_s <= seg.milestone_time_s)
                .collect();
            let length_m = inside
                .windows(2)
                .map(|pair| {
                    let (a, b) = (pair[0].world_from_robot, pair[1].world_from_robot);
                    let d = [0, 1, 2].map(|k| b.translation_m[k] - a.translation_m[k]);
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .sum();
            let turn_deg = match (inside.first(), inside.last()) {
                (Some(a), Some(b)) => {
                    let turn = b.world_from_robot.yaw_rad() - a.world_from_robot.yaw_rad();
                    let wrapped = (turn + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI;
                    wrapped.abs().to_degrees()
                }
                _ => 0.0,
            };
            TaughtMotion { length_m, turn_deg }
        })
        .collect()
}

/// Trajectories are kept at this spacing (the physics records 240 samples a second).
const SAMPLE_SPACING_M: f64 = 0.01;

fn simulation(
    scene: &Scene,
    start: [f64; 2],
    yaw_deg: f64,
    base: &BaseConfig,
    camera_rate_hz: f64,
    max_duration_s: f64,
) -> Result<Simulation, RunError> {
    let world = World::from_scene(
        scene,
        &P3atConfig::default(),
        start,
        yaw_deg,
        &PhysicsConfig::default(),
    )?;
    Simulation::new(
        world,
        base.clone(),
        OdometryConfig::default(),
        SeamConfig {
            camera_rate_hz,
            max_duration_s,
            record_every_step: true,
        },
    )
    .map_err(RunError::from)
}

/// Runs one trial. `progress` is called on every frame.
pub fn run_trial(
    spec: &TrialSpec,
    quick: bool,
    progress: &mut dyn FnMut(&Progress),
) -> Result<TrialResult, RunError> {
    run_trial_observed(spec, quick, progress, &mut NoObserver)
}

/// Runs one trial and shows every frame to `observer` (e.g. a Rerun recording).
pub fn run_trial_observed(
    spec: &TrialSpec,
    quick: bool,
    progress: &mut dyn FnMut(&Progress),
    observer: &mut dyn TrialObserver,
) -> Result<TrialResult, RunError> {
    let started = Instant::now();
    let scene = Scene::load(spec.scene_path())?;
    run_trial_in_scene(spec, &scene, quick, progress, observer, started)
}

/// Runs one trial in a world already loaded (a sweep changes the trial's world file
/// before it runs: `crate::sweep`), on the process's shared rendering device. `started`
/// is when the trial's wall time began.
pub fn run_trial_in_scene(
    spec: &TrialSpec,
    scene: &Scene,
    quick: bool,
    progress: &mut dyn FnMut(&Progress),
    observer: &mut dyn TrialObserver,
    started: Instant,
) -> Result<TrialResult, RunError> {
    let gpu = Gpu::shared()?;
    run_trial_on(&gpu, spec, scene, quick, progress, observer, started)
}

/// Runs one trial in a world already loaded, rendering on `gpu`. Trials on different
/// devices can run at once on different threads (`qualnav batch --jobs`); the result
/// depends on the trial alone, not on the device's other work.
pub fn run_trial_on(
    gpu: &Arc<Gpu>,
    spec: &TrialSpec,
    scene: &Scene,
    quick: bool,
    progress: &mut dyn FnMut(&Progress),
    observer: &mut dyn TrialObserver,
    started: Instant,
) -> Result<TrialResult, RunError> {
    observer.trial_started(spec, scene);
    let camera_model = spec.camera_model();
    let base_config = spec.base.clone();
    let wp = &spec.teach.waypoints_m;
    let start = wp[0];
    let start_yaw_deg = (wp[1][1] - wp[0][1])
        .atan2(wp[1][0] - wp[0][0])
        .to_degrees();
    let render_time = Rc::new(Cell::new(Duration::ZERO));
    let camera_time = Rc::new(Cell::new(Duration::ZERO));
    // The analog gain of the frame just rendered (the dusk failure's noise).
    let gain = Rc::new(Cell::new(1.0));
    let mut loops = Duration::ZERO;

    // --- Teach ---
    // The person needs the path's length at the teaching speed, plus turns in place and
    // slack; running out of this is an error of the trial, not of the navigator.
    let teach_limit_s = 2.0 * spec.path_length_m() / spec.teach.forward_mps
        + 360.0 * (wp.len() as f64) / spec.teach.turn_rate_dps
        + 30.0;
    let teach_expected_s = teach_duration_s(wp, spec.teach.forward_mps, spec.teach.turn_rate_dps);
    let mut sim = simulation(
        scene,
        start,
        start_yaw_deg,
        &base_config,
        spec.camera.rate_hz,
        teach_limit_s,
    )?;
    let teacher = SimTeacher::new(
        wp.clone(),
        TeacherConfig {
            forward_mps: spec.teach.forward_mps,
            turn_rate_dps: spec.teach.turn_rate_dps,
            ..TeacherConfig::default()
        },
        &base_config,
    )
    .map_err(RunError::SimTeacher)?;
    sim.set_teacher(teacher);
    let renderer = Renderer::with_gpu(gpu.clone(), scene, &camera_model)?;
    let census = Census::new(scene, &camera_model)?;
    let mut tally = CensusTally::new(census, spec.nav.teach.klt.window);
    let adapter = gpu.describe();
    let (shared, camera, _base, _clock) = seam::bodies(
        sim,
        Box::new(TimedRenderer(
            GainMeter(renderer, gain.clone()),
            render_time.clone(),
        )),
    );
    let mut camera = TimedCamera(camera, camera_time.clone());
    let mut teach_frames = 0u64;
    let mut teach_exposure = ExposureLog::default();
    let t = Instant::now();
    let route = teach_loop(
        &mut camera,
        Teacher::new(spec.nav.teach.clone())?,
        |frame, step| {
            teach_frames += 1;
            teach_exposure.frame(&frame.image, gain.get());
            // The physics stands at this frame's exposure until the next frame is asked for.
            let truth = shared.borrow().ground_truth();
            tally.teach_frame(&truth.world_from_robot, frame.time_s, step);
            observer.teach_frame(frame, step, &truth);
            progress(&Progress {
                phase: "teach",
                frame: teach_frames,
                segment: step.segment,
                segments: 0,
                sim_time_s: frame.time_s,
                sim_time_limit_s: teach_limit_s,
                expected_s: teach_expected_s,
            });
            ControlFlow::Continue(())
        },
    )
    .map_err(RunError::TeachLoop)?;
    loops += t.elapsed();
    let (teach_time_s, taught) = {
        let sim = shared.borrow();
        if !sim.teacher_done() {
            return Err(RunError::SimTeacher(format!(
                "the simulated teacher did not finish the path within {teach_limit_s:.0} s of simulated time (is the path blocked?)"
            )));
        }
        let samples: Vec<PoseSample> = sim.truth().iter().map(sample).collect();
        (sim.time_s(), thin(&samples, SAMPLE_SPACING_M))
    };
    let taught_motion = segment_motion(&route, shared.borrow().truth());
    drop(shared);
    tally.taught(&route);
    observer.taught(&route, &taught);
    log::debug!(
        "{}: taught {} segments from {teach_frames} frames in {teach_time_s:.1} s simulated",
        spec.name,
        route.segments.len()
    );
    let teach_summary = TeachSummary {
        frames: teach_frames,
        segments: route.segments.len(),
        sim_time_s: teach_time_s,
        mean_features: if route.segments.is_empty() {
            0.0
        } else {
            route
                .segments
                .iter()
                .map(|s| s.features.len())
                .sum::<usize>() as f64
                / route.segments.len() as f64
        },
        exposure: teach_exposure.summary(),
    };

    // --- Replay --- from the start, moved sideways and turned by the perturbation.
    let o = spec.replay.start_offset;
    let yaw = start_yaw_deg.to_radians();
    let replay_start = [
        start[0] - o.lateral_m * yaw.sin(),
        start[1] + o.lateral_m * yaw.cos(),
    ];
    let limit_s = spec.replay_time_limit_s();
    let sim = simulation(
        scene,
        replay_start,
        start_yaw_deg + o.yaw_deg,
        &base_config,
        spec.camera.rate_hz,
        limit_s,
    )?;
    let mut renderer = Renderer::with_gpu(gpu.clone(), scene, &camera_model)?;
    renderer.set_lighting_delay_s(spec.replay.lighting_delay_s);
    let (shared, camera, mut base, _clock) = seam::bodies(
        sim,
        Box::new(TimedRenderer(
            GainMeter(renderer, gain.clone()),
            render_time.clone(),
        )),
    );
    let mut camera = TimedCamera(camera, camera_time.clone());
    let mut replay_config = spec.replay_config();
    // The simulated person's odometry: how the robot moved in each taught segment.
    replay_config.taught_segments = taught_motion;
    let mut replayer = Replayer::new(route, replay_config)?;
    let segments = replayer.route().segments.len();
    let mut decisions = Vec::new();
    let mut stops = 0usize;
    let mut last_state = ReplayState::Driving;
    let mut replay_exposure = ExposureLog::default();
    let t = Instant::now();
    let outcome = replay_loop(&mut camera, &mut base, &mut replayer, |frame, d| {
        if d.state == ReplayState::OccludedStopped && last_state != ReplayState::OccludedStopped {
            stops += 1;
        }
        last_state = d.state;
        replay_exposure.frame(&frame.image, gain.get());
        let truth = shared.borrow().ground_truth();
        tally.replay_frame(&truth.world_from_robot, frame.time_s, d);
        observer.replay_frame(frame, d, &truth);
        decisions.push(DecisionRow {
            frame: d.frame_index,
            time_s: frame.time_s,
            segment: d.segment,
            state: d.state.as_str(),
            command: d.command.as_str(),
            n_left: d.votes.n_left,
            n_right: d.votes.n_right,
            tracked: d.tracked,
            stored: d.stored,
            mse_px2: d.mse_px2,
            milestone_frame: d.milestone.map(|m| m.minimum_frame),
            features: d
                .features
                .iter()
                .map(|f| FeatureSample {
                    index: u16::try_from(f.index).unwrap_or(u16::MAX),
                    u_current: f.u_current,
                    u_milestone: f.u_milestone,
                    normalized: f.normalized,
                    vote: f.vote,
                })
                .collect(),
        });
        progress(&Progress {
            phase: "replay",
            frame: d.frame_index + 1,
            segment: d.segment,
            segments,
            sim_time_s: frame.time_s,
            sim_time_limit_s: limit_s,
            expected_s: teach_time_s,
        });
        ControlFlow::Continue(())
    })
    .map_err(RunError::ReplayLoop)?;
    loops += t.elapsed();
    // Let the robot come to rest after the stop command (latency, deceleration) so the
    // final error is where it stands, as in the paper.
    shared.borrow_mut().run_for(base_config.latency_s + 1.0);
    let (replay_time_s, replayed) = {
        let sim = shared.borrow();
        let samples: Vec<PoseSample> = sim.truth().iter().map(sample).collect();
        (sim.time_s(), thin(&samples, SAMPLE_SPACING_M))
    };
    let outcome_kind = match outcome.end {
        ReplayEnd::Finished => Outcome::Finished,
        ReplayEnd::Lost => Outcome::Lost,
        // The camera's stream ends at the trial's time limit; nothing aborts.
        ReplayEnd::StreamEnded | ReplayEnd::Aborted => Outcome::TimedOut,
    };
    let (metrics, errors) = path_metrics(&taught, &replayed);
    observer.replay_ended(&replayed, &errors);
    let total = loops.as_secs_f64();
    let rendering_s = render_time.get().as_secs_f64();
    let camera_s = camera_time.get().as_secs_f64();
    let _ = started;
    Ok(TrialResult {
        name: spec.name.clone(),
        description: spec.description.clone(),
        scene: spec.scene.display().to_string(),
        camera: spec.camera.preset.clone(),
        adapter,
        quick,
        path_length_m: spec.path_length_m(),
        teach: teach_summary,
        replay: ReplaySummary {
            outcome: outcome_kind,
            frames: outcome.frames,
            segments_reached: outcome.milestones,
            segments: outcome.segments,
            stops,
            sim_time_s: replay_time_s,
            sim_time_limit_s: limit_s,
            exposure: replay_exposure.summary(),
        },
        metrics,
        wall: WallTime {
            total_s: started.elapsed().as_secs_f64(),
            physics_s: camera_s - rendering_s,
            rendering_s,
            navigation_s: total - camera_s,
        },
        paper: spec.paper.clone(),
        census: tally.finish(),
        dead_zone_px: spec.replay_config().control.dead_zone_px,
        taught,
        replayed,
        errors,
        decisions,
    })
}
