//! `qualnav robot ...` and the `--robot` options of `teach`/`replay`: the real Pioneer
//! 3-AT and webcam (crate `qualnav-robot`), compiled only with `--features robot`.
//!
//! Teaching (§IV-A) drives the robot from the keyboard at the teaching speeds while the
//! Teacher records; replay (§IV-B) lets the Replayer drive it. Every run ends with the
//! robot stopped, its motors disabled and the connection closed — see
//! `qualnav_robot::safety` for the measures and `robot/README.md` for a first run.

use crate::console::{note, note_raw, outln};
use std::io::Write;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args as ClapArgs, Subcommand};
use qualnav::drive::Velocity;
use qualnav::replay::{Decision, ReplayConfig, Replayer};
use qualnav::route::Route;
use qualnav::teach::{TeachConfig, Teacher};
use qualnav_robot::WallClock;
use qualnav_robot::camera::{CameraSpec, FrameSaver};
use qualnav_robot::p3at::{
    DriverConfig, Emulator, EmulatorConfig, LinkLossPolicy, MotionMode, P3at,
};
use qualnav_robot::run;
use qualnav_robot::safety::{self, SpeedCap, StopSignal, TimedCamera};
use qualnav_robot::teleop::{self, RawMode, TeachSpeeds};
use qualnav_robot::transport::PortSpec;

/// How to reach the robot and its camera, and the limits it runs under.
#[derive(ClapArgs, Clone, Debug)]
pub struct RobotArgs {
    /// The robot: a serial device (/dev/ttyUSB0, /dev/ttyS0) or tcp:HOST:PORT
    /// (a simulator such as MobileSim listens on tcp:localhost:8101).
    #[arg(long = "robot", value_name = "PORT")]
    pub port: Option<String>,
    /// The camera: a V4L2 device (/dev/video0) or a directory of frames.
    #[arg(long, value_name = "DEV|DIR")]
    pub camera: Option<PathBuf>,
    /// Serial speed: 9600 (ARCOS default), 19200, 38400, 57600 or 115200.
    #[arg(long, default_value_t = 9600)]
    pub baud: u32,
    /// Frame rate a directory of frames is played at (--camera DIR).
    #[arg(long = "camera-fps", value_name = "FPS", default_value_t = 15.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub camera_fps: f64,
    /// No command exceeds this forward speed, m/s (also sent to the robot as SETV).
    #[arg(long = "max-speed", value_name = "M/S", default_value_t = 0.4, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub max_speed_mps: f64,
    /// No command exceeds this turn rate, °/s (also sent as SETRV).
    #[arg(long = "max-turn", value_name = "DEG/S", default_value_t = 20.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub max_turn_dps: f64,
    /// Stop the run when the camera gives no frame for this long, seconds.
    #[arg(long = "camera-timeout", value_name = "S", default_value_t = 1.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub camera_timeout_s: f64,
    /// Reconnect this many times when the link drops (0: stop the run).
    #[arg(long, default_value_t = 0)]
    pub reconnect: u32,
    /// Command wheel speeds with VEL2 instead of VEL/RVEL.
    #[arg(long)]
    pub vel2: bool,
}

impl RobotArgs {
    fn spec(&self) -> Result<PortSpec> {
        let port = self
            .port
            .as_deref()
            .context("--robot PORT is required (a serial device or tcp:HOST:PORT)")?;
        Ok(PortSpec::parse(port, self.baud)?)
    }

    fn driver_config(&self) -> Result<DriverConfig> {
        for (name, v) in [
            ("--max-speed", self.max_speed_mps),
            ("--max-turn", self.max_turn_dps),
        ] {
            if !(v.is_finite() && v > 0.0) {
                bail!("{name} must be a positive number, got {v}");
            }
        }
        if self.max_speed_mps > 1.2 || self.max_turn_dps > 300.0 {
            bail!(
                "--max-speed above 1.2 m/s or --max-turn above 300 °/s exceeds what a P3-AT can do"
            );
        }
        Ok(DriverConfig {
            cap: SpeedCap {
                max_forward_mps: self.max_speed_mps,
                max_turn_dps: self.max_turn_dps,
            },
            motion: if self.vel2 {
                MotionMode::Vel2
            } else {
                MotionMode::VelRvel
            },
            on_link_loss: if self.reconnect > 0 {
                LinkLossPolicy::Reconnect {
                    attempts: self.reconnect,
                }
            } else {
                LinkLossPolicy::Stop
            },
            ..DriverConfig::default()
        })
    }

    fn connect(&self) -> Result<P3at> {
        let spec = self.spec()?;
        let robot = P3at::connect(&spec, self.driver_config()?)
            .with_context(|| format!("connecting to the robot on {spec}"))?;
        let (status, enabled) = robot.wait_for(Duration::from_secs(1), |s| s.motors_enabled());
        if !enabled {
            note!(
                "warning: the robot reports its motors disabled: release the e-stop / press \
                 the MOTORS button, and check the battery"
            );
        }
        let id = robot.identity();
        note!(
            "robot: {} ({}/{}), battery {:.1} V, motors {}",
            id.name,
            id.class,
            id.subclass,
            status.battery_v().unwrap_or(0.0),
            if enabled { "enabled" } else { "disabled" }
        );
        Ok(robot)
    }

    /// Whether `--camera` names a directory of recorded frames (not a live camera).
    fn plays_recorded_frames(&self) -> bool {
        self.camera
            .as_deref()
            .and_then(|arg| CameraSpec::parse(arg, self.camera_fps).ok())
            .is_some_and(|spec| matches!(spec, CameraSpec::Frames { .. }))
    }

    /// Opens the camera on its own thread behind the frame watchdog.
    fn camera(&self, stop: &StopSignal) -> Result<TimedCamera> {
        let arg = self.camera.as_deref().context(
            "--camera is required: a V4L2 device (/dev/video0) or a directory of frames",
        )?;
        if !(self.camera_fps.is_finite() && self.camera_fps > 0.0) {
            bail!("--camera-fps must be positive, got {}", self.camera_fps);
        }
        if !(self.camera_timeout_s.is_finite() && self.camera_timeout_s > 0.0) {
            bail!(
                "--camera-timeout must be positive, got {}",
                self.camera_timeout_s
            );
        }
        let spec = CameraSpec::parse(arg, self.camera_fps)?;
        let clock = WallClock::new();
        TimedCamera::spawn(
            move || Ok(spec.open(320, 240, clock)?),
            Duration::from_secs(5),
            Duration::from_secs_f64(self.camera_timeout_s),
            stop.clone(),
        )
        .map_err(|e| anyhow::anyhow!("opening camera {}: {e}", arg.display()))
    }
}

/// The options `qualnav teach` gains with `--features robot`: teach on the robot when
/// `--robot` is given.
#[derive(ClapArgs, Clone, Debug)]
pub struct TeachRobotArgs {
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Also save every frame (PNG) here, so the run can be replayed offline.
    #[arg(long = "save-frames", value_name = "DIR", requires = "port")]
    pub save_frames: Option<PathBuf>,
    /// Teaching forward speed on the robot, m/s (paper indoors 0.1, outdoors 0.75).
    #[arg(long = "teach-speed", value_name = "M/S", default_value_t = 0.1, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub speed_mps: f64,
    /// Teaching turn rate on the robot, °/s (paper indoors 4, outdoors 6).
    #[arg(long = "teach-turn", value_name = "DEG/S", default_value_t = 4.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
    pub turn_dps: f64,
}

impl TeachRobotArgs {
    /// Whether `--robot` was given.
    pub fn wants_robot(&self) -> bool {
        self.robot.port.is_some()
    }

    /// Teaches on the robot with `config`, writing the route to `out`.
    pub fn teach(&self, out: &Path, config: TeachConfig) -> Result<()> {
        let speeds = teach_speeds(&self.robot, self.speed_mps, self.turn_dps)?;
        teach(
            &self.robot,
            out,
            self.save_frames.as_deref(),
            config,
            speeds,
        )
    }
}

/// Teaches a route on the robot, driven from the keyboard.
pub fn teach(
    robot_args: &RobotArgs,
    out: &Path,
    save_frames: Option<&Path>,
    config: TeachConfig,
    speeds: TeachSpeeds,
) -> Result<()> {
    // Check for a terminal before anything is opened or connected.
    if !std::io::IsTerminal::is_terminal(&std::io::stdin()) {
        bail!("keyboard teaching needs an interactive terminal (stdin is not a TTY)");
    }
    let stop = safety::ctrl_c_signal()?;
    let teacher = Teacher::new(config)?;
    let mut saver = save_frames
        .map(FrameSaver::create)
        .transpose()
        .context("--save-frames")?;
    let mut camera = robot_args.camera(&stop)?;
    let robot = robot_args.connect()?;
    note!(
        "teaching at {:.0} mm/s and {:.1} °/s: arrows/WASD drive, space stops, q/Esc/Ctrl-C ends",
        speeds.forward_mps * 1000.0,
        speeds.turn_dps
    );
    let raw = RawMode::enable()?;
    let route = run::teach(
        robot,
        &mut camera,
        teacher,
        &stop,
        saver.as_mut(),
        |robot, stop| {
            teleop::run_keyboard(
                speeds,
                stop,
                |v| robot.set_velocity(v).map_err(|e| e.to_string()),
                |v| {
                    // Raw mode: lines need an explicit carriage return.
                    note_raw!(
                        "\rcommand: {:+.3} m/s {:+.1} °/s      ",
                        v.forward_mps,
                        v.turn_rate_dps
                    );
                },
            )
            .map_err(|e| e.to_string())
        },
        |_, step, _| {
            if let Some((segment, stored)) = step.closed {
                note_raw!("\r\nsegment {segment}: {stored} features stored\r\n");
            }
        },
    );
    drop(raw);
    note!();
    let route = route?;
    let bytes = route.to_bytes()?;
    qualnav_files::write_atomic(out, &bytes)?;
    note!(
        "wrote {} ({} segments, {} features){}",
        out.display(),
        route.segments.len(),
        route.feature_count(),
        saver
            .map(|s| format!(", {} frames saved", s.count()))
            .unwrap_or_default()
    );
    Ok(())
}

/// Reads and checks a route file.
pub fn load_route(path: &Path) -> Result<Route> {
    let bytes = std::fs::read(path).with_context(|| format!("reading route {}", path.display()))?;
    Route::from_bytes(&bytes).with_context(|| format!("route {}", path.display()))
}

fn print_decision(out: &mut impl Write, d: &Decision, robot: &P3at) {
    let status = robot.status();
    let _ = writeln!(
        out,
        "t={:7.2}s seg {:3} {:16} L={:2} R={:2} tracked {:2}/{:2} mse {:>8} cmd {:+.3} m/s {:+.1} °/s  odo ({:+.2}, {:+.2}) m",
        d.time_s,
        d.segment,
        d.state.as_str(),
        d.votes.n_left,
        d.votes.n_right,
        d.tracked,
        d.stored,
        d.mse_px2
            .map(|m| format!("{m:.1}"))
            .unwrap_or_else(|| "-".into()),
        d.velocity.forward_mps,
        d.velocity.turn_rate_dps,
        status.pose.x_m,
        status.pose.y_m,
    );
}

/// Replays a route on the robot, printing state and votes per frame.
pub fn replay(robot_args: &RobotArgs, route: Route, config: ReplayConfig) -> Result<()> {
    let stop = safety::ctrl_c_signal()?;
    // A directory of frames plays at its own rate, not at the robot's speed.
    let config = if robot_args.plays_recorded_frames() {
        config.for_recorded_frames()
    } else {
        config
    };
    let mut replayer = Replayer::new(route, config)?;
    let mut camera = robot_args.camera(&stop)?;
    let robot = robot_args.connect()?;
    let stdout = std::io::stdout();
    let report = run::replay(robot, &mut camera, &mut replayer, &stop, |_, d, robot| {
        print_decision(&mut stdout.lock(), d, robot);
        ControlFlow::Continue(())
    })?;
    let o = report.outcome;
    note!(
        "replay ended: {:?} after {} frames, {} of {} milestones; robot stopped, motors disabled",
        o.end,
        o.frames,
        o.milestones,
        o.segments
    );
    Ok(())
}

/// `qualnav robot ...`: the real robot's own commands.
#[derive(ClapArgs, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: RobotCommand,
}

#[derive(Subcommand, Debug)]
enum RobotCommand {
    /// Connect, print what the robot reports for a few seconds (identity, battery,
    /// motors, odometry, stalls) and close, without moving it. Run this first.
    Check {
        #[command(flatten)]
        robot: RobotArgs,
        /// How long to watch, seconds.
        #[arg(long, default_value_t = 3.0, allow_negative_numbers = true, value_parser = crate::numbers::positive)]
        seconds: f64,
    },
    /// Run an emulated P3-AT on a TCP port (try the CLI without hardware:
    /// `--robot tcp:127.0.0.1:8101`). Ends on Ctrl-C.
    Emulate {
        /// Address to listen on.
        #[arg(long, default_value = "127.0.0.1:8101")]
        listen: String,
    },
    /// Teach a route on the robot (same as `qualnav teach --robot ...`).
    Teach {
        #[command(flatten)]
        teach: TeachRobotArgs,
        /// Where to write the route.
        #[arg(long)]
        out: PathBuf,
    },
    /// Replay a route on the robot (same as `qualnav replay --robot ...`).
    Replay {
        #[command(flatten)]
        robot: RobotArgs,
        /// The route taught before.
        #[arg(long)]
        route: PathBuf,
        /// Replay forward speed, m/s (paper indoors 0.04).
        #[arg(long = "replay-speed", allow_negative_numbers = true, value_parser = crate::numbers::positive)]
        speed_mps: Option<f64>,
        /// Replay turn rate, °/s (paper indoors 3).
        #[arg(long = "replay-turn", allow_negative_numbers = true, value_parser = crate::numbers::positive)]
        turn_dps: Option<f64>,
    },
}

/// Teaching speeds from the command line, checked against the cap.
pub fn teach_speeds(robot: &RobotArgs, speed_mps: f64, turn_dps: f64) -> Result<TeachSpeeds> {
    if !(speed_mps.is_finite() && speed_mps > 0.0 && turn_dps.is_finite() && turn_dps > 0.0) {
        bail!("teaching speed and turn rate must be positive");
    }
    if speed_mps > robot.max_speed_mps || turn_dps > robot.max_turn_dps {
        bail!(
            "teaching at {speed_mps} m/s, {turn_dps} °/s exceeds --max-speed {} / --max-turn {}",
            robot.max_speed_mps,
            robot.max_turn_dps
        );
    }
    Ok(TeachSpeeds {
        forward_mps: speed_mps,
        turn_dps,
    })
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        RobotCommand::Check { robot, seconds } => check(&robot, seconds),
        RobotCommand::Emulate { listen } => emulate(&listen),
        RobotCommand::Teach { teach, out } => {
            if !teach.wants_robot() {
                bail!("--robot PORT is required (a serial device or tcp:HOST:PORT)");
            }
            teach.teach(&out, TeachConfig::default())
        }
        RobotCommand::Replay {
            robot,
            route,
            speed_mps,
            turn_dps,
        } => {
            let mut config = ReplayConfig::default();
            if let Some(v) = speed_mps {
                config.control.forward_speed_mps = v;
            }
            if let Some(w) = turn_dps {
                config.control.turn_rate_dps = w;
            }
            replay(&robot, load_route(&route)?, config)
        }
    }
}

fn check(robot_args: &RobotArgs, seconds: f64) -> Result<()> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        bail!("--seconds must be non-negative");
    }
    let robot = robot_args.connect()?;
    let (status, enabled) = robot.wait_for(Duration::from_secs(2), |s| s.motors_enabled());
    if !enabled {
        note!("warning: motors did not enable: check the e-stop / MOTORS button and the battery");
    }
    let end = std::time::Instant::now() + Duration::from_secs_f64(seconds);
    let mut last = status.sips;
    while std::time::Instant::now() < end {
        robot.set_velocity(Velocity::STOP)?;
        std::thread::sleep(Duration::from_millis(500));
        let s = robot.status();
        outln!(
            "SIPs {:4} (+{:2})  battery {:5.1} V  motors {:3}  stall {:3}  odo x {:+.3} y {:+.3} m th {:+.1}°  rejected {}",
            s.sips,
            s.sips - last,
            s.battery_v().unwrap_or(0.0),
            if s.motors_enabled() { "on" } else { "off" },
            if s.stalled() { "yes" } else { "no" },
            s.pose.x_m,
            s.pose.y_m,
            s.pose.theta_rad.to_degrees(),
            s.rejected
        )?;
        last = s.sips;
    }
    robot.close()?;
    outln!("closed cleanly")?;
    Ok(())
}

fn emulate(listen: &str) -> Result<()> {
    let stop = safety::ctrl_c_signal()?;
    let (emulator, addr) = Emulator::listen_tcp(listen, EmulatorConfig::default())
        .with_context(|| format!("listening on {listen}"))?;
    note!("emulated P3-AT listening on tcp:{addr} (Ctrl-C ends)");
    let mut sessions = 0;
    while !stop.is_raised() {
        std::thread::sleep(Duration::from_millis(200));
        let s = emulator.state();
        if s.sessions != sessions {
            sessions = s.sessions;
            note!("client connected (session {sessions})");
        }
    }
    let s = emulator.shutdown();
    note!(
        "emulator stopped: {} sessions, {} commands, pose ({:.0}, {:.0}) mm",
        s.sessions,
        s.commands.len(),
        s.x_mm,
        s.y_mm
    );
    Ok(())
}
