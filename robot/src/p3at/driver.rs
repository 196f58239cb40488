//! The Pioneer 3-AT client: connection handshake, motion commands, SIP reception,
//! watchdog feeding, link-loss handling and a clean close.
//!
//! Protocol: Pioneer 3 operations manual (ARCOS), "Client-server communication":
//! SYNC0/SYNC1/SYNC2 each echoed by the robot (the SYNC2 echo carries the robot's name,
//! class and subclass), then OPEN, PULSE, the speed limits (SETV/SETRV/SETA), ENABLE 1;
//! motion by VEL (mm/s) and RVEL (°/s) or VEL2; CLOSE at the end. ARCOS stops the robot
//! when no command arrives for its watchdog time (about 2 s), so a worker thread re-sends
//! the current command every `command_period` (100 ms, well under the 500 ms this project
//! requires) whatever the caller is doing — a slow camera frame never starves it.
//!
//! Shutdown, whichever way it comes (an explicit [`P3at::close`], `Drop` during normal
//! exit or a panic's unwinding): velocity zero and STOP, wait briefly for the robot to
//! report itself stopped, ENABLE 0, CLOSE.

use std::io::Write;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use log::{debug, info, warn};
use qualnav::drive::{Base, BodyError, Velocity};
use thiserror::Error;

use super::packet::{ClientCommand, PacketError, PacketReader, ReadItem, command};
use super::sip::{Odometry, OdometryPose, RobotParams, Sip};
use crate::safety::SpeedCap;
use crate::transport::{self, Link, PortSpec, TransportError, is_timeout};

/// How motion is commanded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MotionMode {
    /// VEL (mm/s) and RVEL (°/s): the robot's own servo turns the pair into wheel speeds.
    #[default]
    VelRvel,
    /// VEL2: left and right wheel speeds in units of Vel2Divisor (coarser: 20 mm/s).
    Vel2,
}

/// What to do when the link drops (a read or write fails, or SIPs stop arriving).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinkLossPolicy {
    /// Mark the base failed: every later command returns an error, so the loop stops.
    Stop,
    /// Try to reconnect this many times (one second apart) with the robot stopped;
    /// commands issued after a successful reconnect drive again. When every attempt
    /// fails, behave as `Stop`.
    Reconnect { attempts: u32 },
}

/// Driver settings. Defaults: the P3-AT, the protocol's timing, conservative speed caps.
#[derive(Clone, Debug)]
pub struct DriverConfig {
    /// The robot model's conversion factors.
    pub params: RobotParams,
    /// No command exceeds this: forward speed cap (m/s) and turn-rate cap (°/s). Also
    /// sent to the robot as SETV/SETRV so its own servo enforces them.
    pub cap: SpeedCap,
    /// Translational acceleration and deceleration sent with SETA, mm/s².
    pub accel_mmps2: i16,
    /// Rotational acceleration sent with SETRA, °/s².
    pub rot_accel_dps2: i16,
    /// VEL/RVEL or VEL2.
    pub motion: MotionMode,
    /// How often the current command is re-sent (the watchdog feed). Must stay under
    /// 500 ms.
    pub command_period: Duration,
    /// No SIP for this long means the link is lost.
    pub link_timeout: Duration,
    /// How long each SYNC step waits for its echo.
    pub sync_timeout: Duration,
    /// Full handshake attempts before giving up.
    pub sync_attempts: u32,
    /// Link-loss behaviour.
    pub on_link_loss: LinkLossPolicy,
    /// The close sequence waits for a SIP showing the wheels at rest before disabling
    /// the motors, for the time the commanded deceleration needs plus this margin.
    pub stop_wait: Duration,
}

impl Default for DriverConfig {
    fn default() -> Self {
        Self {
            params: RobotParams::P3AT,
            cap: SpeedCap::default(),
            accel_mmps2: 300,
            rot_accel_dps2: 100,
            motion: MotionMode::VelRvel,
            command_period: Duration::from_millis(100),
            link_timeout: Duration::from_millis(1000),
            sync_timeout: Duration::from_millis(500),
            sync_attempts: 4,
            on_link_loss: LinkLossPolicy::Stop,
            stop_wait: Duration::from_millis(600),
        }
    }
}

#[derive(Debug, Error)]
pub enum P3atError {
    #[error(transparent)]
    Transport(#[from] TransportError),
    #[error("link I/O failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("packet could not be built: {0}")]
    Packet(#[from] PacketError),
    #[error(
        "no answer to SYNC{step} after {attempts} attempts: is the robot powered, the cable \
         in the HOST port and the baud rate right?"
    )]
    SyncFailed { step: u8, attempts: u32 },
    #[error("connected but no SIP arrived within {0:?} after OPEN")]
    NoSip(Duration),
    #[error("link to the robot lost: {0}")]
    LinkLost(String),
    #[error("the robot connection is closed")]
    Closed,
    #[error("invalid velocity command {0:?}: speeds must be finite")]
    InvalidCommand(Velocity),
    #[error("driver worker failed: {0}")]
    Worker(String),
}

/// Who the robot said it is in its SYNC2 echo.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RobotIdentity {
    pub name: String,
    pub class: String,
    pub subclass: String,
}

/// Where the connection stands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkState {
    Connected,
    Reconnecting {
        attempt: u32,
    },
    /// Lost and not recovered; the reason.
    Failed(String),
    /// Closed by us.
    Closed,
}

/// What the robot last reported, and link statistics.
#[derive(Clone, Debug)]
pub struct RobotStatus {
    pub link: LinkState,
    /// The latest SIP, raw.
    pub sip: Option<Sip>,
    /// Odometric pose (continuous across the encoder wrap).
    pub pose: OdometryPose,
    /// Measured forward speed (m/s) and turn rate (°/s).
    pub measured: Velocity,
    /// The command currently being sent (after capping).
    pub commanded: Velocity,
    /// SIPs received since connecting.
    pub sips: u64,
    /// Packets rejected (bad checksum, bad count, malformed SIP).
    pub rejected: u64,
    /// Well-formed packets of a type this driver does not use.
    pub ignored: u64,
    /// Motion or pulse commands sent (the watchdog feed).
    pub commands_sent: u64,
    /// The longest gap between two successive commands sent, so far.
    pub max_command_gap: Duration,
    /// Reconnections performed.
    pub reconnects: u32,
}

impl RobotStatus {
    fn new() -> Self {
        Self {
            link: LinkState::Connected,
            sip: None,
            pose: OdometryPose::default(),
            measured: Velocity::STOP,
            commanded: Velocity::STOP,
            sips: 0,
            rejected: 0,
            ignored: 0,
            commands_sent: 0,
            max_command_gap: Duration::ZERO,
            reconnects: 0,
        }
    }

    pub fn motors_enabled(&self) -> bool {
        self.sip.as_ref().is_some_and(Sip::motors_enabled)
    }

    pub fn battery_v(&self) -> Option<f64> {
        self.sip.as_ref().map(Sip::battery_v)
    }

    pub fn stalled(&self) -> bool {
        self.sip
            .as_ref()
            .is_some_and(|s| s.left_stalled() || s.right_stalled())
    }
}

struct State {
    desired: Velocity,
    /// Bumped on every new command so the worker sends it at once.
    desired_seq: u64,
    status: RobotStatus,
    shutdown: bool,
}

struct Shared {
    state: Mutex<State>,
    changed: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, State> {
        // A poisoned lock means the worker panicked mid-update; the data is still the
        // best knowledge there is, and the caller must be able to shut down.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A connected Pioneer 3-AT. `command` is cheap (it hands the velocity to the worker);
/// dropping the value stops the robot, disables the motors and closes the connection.
pub struct P3at {
    shared: Arc<Shared>,
    worker: Option<JoinHandle<Result<(), P3atError>>>,
    identity: RobotIdentity,
    config: DriverConfig,
}

impl P3at {
    /// Connects (handshake, OPEN, limits, ENABLE 1) and starts the worker.
    pub fn connect(spec: &PortSpec, config: DriverConfig) -> Result<P3at, P3atError> {
        let (link, identity, first_sip) = establish(spec, &config)?;
        info!(
            "connected to {} ({}/{}) on {spec}",
            identity.name, identity.class, identity.subclass
        );
        if !identity.subclass.eq_ignore_ascii_case("p3at") {
            warn!(
                "robot reports subclass '{}', not 'p3at': the P3-AT conversion factors may \
                 not fit it",
                identity.subclass
            );
        }
        let mut status = RobotStatus::new();
        let mut odometry = Odometry::new();
        status.pose = odometry.update(&first_sip, &config.params);
        status.sip = Some(first_sip);
        status.sips = 1;
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                desired: Velocity::STOP,
                desired_seq: 0,
                status,
                shutdown: false,
            }),
            changed: Condvar::new(),
        });
        let worker = {
            let shared = Arc::clone(&shared);
            let config = config.clone();
            let spec = spec.clone();
            std::thread::Builder::new()
                .name("p3at-link".into())
                .spawn(move || Worker::new(link, shared, config, spec, odometry).run())
                .map_err(|e| P3atError::Worker(e.to_string()))?
        };
        Ok(P3at {
            shared,
            worker: Some(worker),
            identity,
            config,
        })
    }

    pub fn identity(&self) -> &RobotIdentity {
        &self.identity
    }

    pub fn config(&self) -> &DriverConfig {
        &self.config
    }

    /// Sets the velocity to hold (capped by [`DriverConfig::cap`]) until the next call.
    pub fn set_velocity(&self, velocity: Velocity) -> Result<(), P3atError> {
        if !velocity.forward_mps.is_finite() || !velocity.turn_rate_dps.is_finite() {
            return Err(P3atError::InvalidCommand(velocity));
        }
        let capped = self.config.cap.apply(velocity);
        let mut state = self.shared.lock();
        match &state.status.link {
            LinkState::Failed(reason) => return Err(P3atError::LinkLost(reason.clone())),
            LinkState::Closed => return Err(P3atError::Closed),
            LinkState::Connected | LinkState::Reconnecting { .. } => {}
        }
        state.desired = capped;
        state.desired_seq += 1;
        Ok(())
    }

    /// A snapshot of what the robot reports.
    pub fn status(&self) -> RobotStatus {
        self.shared.lock().status.clone()
    }

    /// Waits until `predicate` holds for the status or `timeout` passes; returns the last
    /// status seen and whether the predicate held.
    pub fn wait_for(
        &self,
        timeout: Duration,
        mut predicate: impl FnMut(&RobotStatus) -> bool,
    ) -> (RobotStatus, bool) {
        let deadline = Instant::now() + timeout;
        let mut state = self.shared.lock();
        loop {
            if predicate(&state.status) {
                return (state.status.clone(), true);
            }
            let now = Instant::now();
            if now >= deadline {
                return (state.status.clone(), false);
            }
            state = self
                .shared
                .changed
                .wait_timeout(state, deadline - now)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
    }

    /// Stops the robot, disables the motors, sends CLOSE and ends the worker.
    pub fn close(mut self) -> Result<(), P3atError> {
        self.shutdown()
    }

    fn shutdown(&mut self) -> Result<(), P3atError> {
        let Some(worker) = self.worker.take() else {
            return Ok(());
        };
        {
            let mut state = self.shared.lock();
            state.desired = Velocity::STOP;
            state.shutdown = true;
        }
        self.shared.changed.notify_all();
        match worker.join() {
            Ok(result) => result,
            Err(_) => Err(P3atError::Worker("the link thread panicked".into())),
        }
    }
}

impl Drop for P3at {
    fn drop(&mut self) {
        if let Err(e) = self.shutdown() {
            warn!("closing the robot connection: {e}");
        }
    }
}

impl Base for P3at {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        Ok(self.set_velocity(velocity)?)
    }
}

/// A shared reference drives too: teleoperation commands from its own thread while the
/// camera loop runs on another.
impl Base for &P3at {
    fn command(&mut self, velocity: Velocity) -> Result<(), BodyError> {
        Ok(self.set_velocity(velocity)?)
    }
}

// --- connection ---

const READ_TIMEOUT: Duration = Duration::from_millis(20);

fn send(link: &mut dyn Link, cmd: &ClientCommand) -> Result<(), P3atError> {
    let bytes = cmd.encode()?;
    link.write_all(&bytes)?;
    link.flush()?;
    Ok(())
}

/// Reads until a packet arrives or the deadline passes. Rejected input is skipped.
fn read_packet(
    link: &mut dyn Link,
    reader: &mut PacketReader,
    deadline: Instant,
) -> Result<Option<Vec<u8>>, P3atError> {
    let mut buf = [0u8; 256];
    loop {
        while let Some(item) = reader.next_item() {
            match item {
                ReadItem::Packet(body) => return Ok(Some(body)),
                ReadItem::Rejected(e) => debug!("rejected packet during connect: {e}"),
            }
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        match link.read(&mut buf) {
            Ok(0) => {
                return Err(P3atError::LinkLost("end of stream".into()));
            }
            Ok(n) => reader.push(&buf[..n]),
            Err(e) if is_timeout(&e) => {}
            Err(e) => return Err(e.into()),
        }
    }
}

/// The SYNC2 echo's body: type 2, then NUL-terminated name, class and subclass.
fn parse_identity(body: &[u8]) -> RobotIdentity {
    let mut fields = body
        .get(1..)
        .unwrap_or_default()
        .split(|b| *b == 0)
        .map(|f| String::from_utf8_lossy(f).trim().to_string());
    RobotIdentity {
        name: fields.next().unwrap_or_default(),
        class: fields.next().unwrap_or_default(),
        subclass: fields.next().unwrap_or_default(),
    }
}

/// One full SYNC0/1/2 exchange. A robot still open from an earlier session answers with
/// SIPs instead of echoes; it is sent CLOSE so the next attempt starts from scratch.
fn sync(
    link: &mut dyn Link,
    reader: &mut PacketReader,
    config: &DriverConfig,
) -> Result<Result<RobotIdentity, u8>, P3atError> {
    let mut identity = RobotIdentity::default();
    for step in 0u8..3 {
        send(link, &ClientCommand::new(step))?;
        let deadline = Instant::now() + config.sync_timeout;
        loop {
            let Some(body) = read_packet(link, reader, deadline)? else {
                return Ok(Err(step));
            };
            match body.first() {
                Some(&t) if t == step => {
                    if step == 2 {
                        identity = parse_identity(&body);
                    }
                    break;
                }
                Some(&t) if t & 0xF0 == 0x30 => {
                    debug!("robot still open from an earlier session: closing it");
                    send(link, &ClientCommand::new(command::CLOSE))?;
                    std::thread::sleep(Duration::from_millis(100));
                    return Ok(Err(step));
                }
                // Stale echoes of earlier attempts: keep waiting for ours.
                _ => {}
            }
        }
    }
    Ok(Ok(identity))
}

/// Opens the link, synchronises, opens the controller, sets limits, enables the motors
/// and returns the link with the robot's identity and its first SIP.
fn establish(
    spec: &PortSpec,
    config: &DriverConfig,
) -> Result<(Box<dyn Link>, RobotIdentity, Sip), P3atError> {
    let mut link = transport::open(spec, READ_TIMEOUT)?;
    let mut reader = PacketReader::new();
    let mut failed_step = 0;
    let mut identity = None;
    for attempt in 0..config.sync_attempts {
        match sync(link.as_mut(), &mut reader, config)? {
            Ok(id) => {
                identity = Some(id);
                break;
            }
            Err(step) => {
                debug!("SYNC{step} unanswered (attempt {})", attempt + 1);
                failed_step = step;
            }
        }
    }
    let identity = identity.ok_or(P3atError::SyncFailed {
        step: failed_step,
        attempts: config.sync_attempts,
    })?;
    send(link.as_mut(), &ClientCommand::new(command::OPEN))?;
    send(link.as_mut(), &ClientCommand::new(command::PULSE))?;
    let limits = [
        ClientCommand::int(command::SETV, mmps(config.cap.max_forward_mps)),
        ClientCommand::int(command::SETRV, dps(config.cap.max_turn_dps)),
        ClientCommand::int(command::SETA, config.accel_mmps2),
        ClientCommand::int(command::SETA, -config.accel_mmps2),
        ClientCommand::int(command::SETRA, config.rot_accel_dps2),
    ];
    for cmd in &limits {
        send(link.as_mut(), cmd)?;
    }
    send(link.as_mut(), &ClientCommand::int(command::ENABLE, 1))?;
    let wait = Duration::from_secs(2);
    let deadline = Instant::now() + wait;
    loop {
        let Some(body) = read_packet(link.as_mut(), &mut reader, deadline)? else {
            return Err(P3atError::NoSip(wait));
        };
        if let Ok(sip) = Sip::parse(&body) {
            return Ok((link, identity, sip));
        }
    }
}

fn mmps(speed_mps: f64) -> i16 {
    (speed_mps * 1000.0)
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

fn dps(rate_dps: f64) -> i16 {
    rate_dps
        .round()
        .clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
}

/// The packets that command `velocity` in the chosen mode.
pub fn motion_commands(
    velocity: Velocity,
    mode: MotionMode,
    params: &RobotParams,
) -> Vec<ClientCommand> {
    match mode {
        MotionMode::VelRvel => vec![
            ClientCommand::int(command::VEL, mmps(velocity.forward_mps)),
            ClientCommand::int(command::RVEL, dps(velocity.turn_rate_dps)),
        ],
        MotionMode::Vel2 => {
            // ω = (r − l)/2 · DiffConvFactor  ⇒  r − l = 2ω / DiffConvFactor.
            let half_diff_mmps = velocity.turn_rate_dps.to_radians() / params.diff_conv;
            let v_mmps = velocity.forward_mps * 1000.0;
            let wheel = |mmps: f64| (mmps / params.vel2_divisor).round().clamp(-127.0, 127.0) as i8;
            vec![ClientCommand::vel2(
                wheel(v_mmps - half_diff_mmps),
                wheel(v_mmps + half_diff_mmps),
            )]
        }
    }
}

// --- the worker ---

struct Worker {
    link: Option<Box<dyn Link>>,
    shared: Arc<Shared>,
    config: DriverConfig,
    spec: PortSpec,
    odometry: Odometry,
    reader: PacketReader,
    last_sip: Instant,
    last_send: Option<Instant>,
    sent_seq: u64,
}

impl Worker {
    fn new(
        link: Box<dyn Link>,
        shared: Arc<Shared>,
        config: DriverConfig,
        spec: PortSpec,
        odometry: Odometry,
    ) -> Self {
        Self {
            link: Some(link),
            shared,
            config,
            spec,
            odometry,
            reader: PacketReader::new(),
            last_sip: Instant::now(),
            last_send: None,
            sent_seq: u64::MAX,
        }
    }

    fn run(mut self) -> Result<(), P3atError> {
        let result = self.serve();
        let closed = self.close_robot();
        {
            let mut state = self.shared.lock();
            if !matches!(state.status.link, LinkState::Failed(_)) {
                state.status.link = LinkState::Closed;
            }
            state.status.commanded = Velocity::STOP;
        }
        self.shared.changed.notify_all();
        result.and(closed)
    }

    /// Runs until shutdown is requested or the link is lost for good.
    fn serve(&mut self) -> Result<(), P3atError> {
        loop {
            let (desired, seq, shutdown) = {
                let state = self.shared.lock();
                (state.desired, state.desired_seq, state.shutdown)
            };
            if shutdown {
                return Ok(());
            }
            let due = self
                .last_send
                .is_none_or(|t| t.elapsed() >= self.config.command_period);
            let outcome = if due || seq != self.sent_seq {
                self.send_motion(desired).map(|()| self.sent_seq = seq)
            } else {
                Ok(())
            }
            .and_then(|()| self.pump());
            let lost = match outcome {
                Err(e) => Some(e.to_string()),
                Ok(()) if self.last_sip.elapsed() > self.config.link_timeout => {
                    Some(format!("no SIP for {:?}", self.config.link_timeout))
                }
                Ok(()) => None,
            };
            if let Some(reason) = lost {
                warn!("robot link lost: {reason}");
                if !self.recover(&reason) {
                    let mut state = self.shared.lock();
                    state.status.link = LinkState::Failed(reason.clone());
                    state.desired = Velocity::STOP;
                    // Nothing is sent any more; say so in the same update that reports
                    // the failure, so no observer sees a failed link still "commanding"
                    // the old velocity (the robot's watchdog stops it).
                    state.status.commanded = Velocity::STOP;
                    drop(state);
                    self.shared.changed.notify_all();
                    return Err(P3atError::LinkLost(reason));
                }
            }
        }
    }

    fn link(&mut self) -> Result<&mut Box<dyn Link>, P3atError> {
        self.link
            .as_mut()
            .ok_or_else(|| P3atError::LinkLost("no link".into()))
    }

    fn send_motion(&mut self, velocity: Velocity) -> Result<(), P3atError> {
        let commands = motion_commands(velocity, self.config.motion, &self.config.params);
        let mut bytes = Vec::new();
        for cmd in &commands {
            bytes.extend(cmd.encode()?);
        }
        let link = self.link()?;
        link.write_all(&bytes)?;
        link.flush()?;
        let now = Instant::now();
        let gap = self.last_send.map(|t| now - t);
        self.last_send = Some(now);
        let mut state = self.shared.lock();
        state.status.commanded = velocity;
        state.status.commands_sent += 1;
        if let Some(gap) = gap {
            state.status.max_command_gap = state.status.max_command_gap.max(gap);
        }
        Ok(())
    }

    /// Reads what is available (up to one read timeout) and folds SIPs into the status.
    fn pump(&mut self) -> Result<(), P3atError> {
        let mut buf = [0u8; 512];
        let n = match self.link()?.read(&mut buf) {
            Ok(0) => return Err(P3atError::LinkLost("end of stream".into())),
            Ok(n) => n,
            Err(e) if is_timeout(&e) => 0,
            Err(e) => return Err(e.into()),
        };
        self.reader.push(&buf[..n]);
        let mut updated = false;
        while let Some(item) = self.reader.next_item() {
            let mut state = self.shared.lock();
            match item {
                ReadItem::Packet(body) => match Sip::parse(&body) {
                    Ok(sip) => {
                        self.last_sip = Instant::now();
                        let status = &mut state.status;
                        status.pose = self.odometry.update(&sip, &self.config.params);
                        let (forward_mps, turn_rate_dps) = sip.body_velocity(&self.config.params);
                        status.measured = Velocity {
                            forward_mps,
                            turn_rate_dps,
                        };
                        status.sip = Some(sip);
                        status.sips += 1;
                        updated = true;
                    }
                    Err(super::sip::SipError::NotSip(t)) => {
                        debug!("ignoring server packet type {t:#04x}");
                        state.status.ignored += 1;
                    }
                    Err(e) => {
                        debug!("rejected SIP: {e}");
                        state.status.rejected += 1;
                    }
                },
                ReadItem::Rejected(e) => {
                    debug!("rejected packet: {e}");
                    state.status.rejected += 1;
                }
            }
        }
        if updated {
            self.shared.changed.notify_all();
        }
        Ok(())
    }

    /// Applies the link-loss policy; true when the link is back.
    fn recover(&mut self, reason: &str) -> bool {
        self.link = None;
        let LinkLossPolicy::Reconnect { attempts } = self.config.on_link_loss else {
            return false;
        };
        for attempt in 1..=attempts {
            {
                let mut state = self.shared.lock();
                if state.shutdown {
                    return false;
                }
                state.status.link = LinkState::Reconnecting { attempt };
                // Never resume the old command by itself: the caller must command again.
                state.desired = Velocity::STOP;
                state.desired_seq += 1;
                // Nothing is being sent while the link is down; say so in the same update,
                // so no observer of a reconnected link sees the old command as current.
                state.status.commanded = Velocity::STOP;
            }
            self.shared.changed.notify_all();
            info!("reconnecting to the robot (attempt {attempt}/{attempts}) after: {reason}");
            match establish(&self.spec, &self.config) {
                Ok((link, identity, sip)) => {
                    info!("reconnected to {}", identity.name);
                    self.link = Some(link);
                    self.reader = PacketReader::new();
                    // The controller restarted its encoders on OPEN: start odometry anew
                    // from the pose we had, so the pose stays continuous.
                    let pose = self.odometry.pose();
                    self.odometry = Odometry::new();
                    self.odometry.update(&sip, &self.config.params);
                    self.last_sip = Instant::now();
                    self.last_send = None;
                    let mut state = self.shared.lock();
                    state.status.link = LinkState::Connected;
                    state.status.reconnects += 1;
                    state.status.pose = pose;
                    drop(state);
                    self.shared.changed.notify_all();
                    return true;
                }
                Err(e) => {
                    warn!("reconnect attempt {attempt} failed: {e}");
                    std::thread::sleep(Duration::from_secs(1));
                }
            }
        }
        false
    }

    /// The close sequence; best effort on a link that may already be gone.
    fn close_robot(&mut self) -> Result<(), P3atError> {
        if self.link.is_none() {
            return Ok(());
        }
        let stop_sequence = [
            ClientCommand::int(command::VEL, 0),
            ClientCommand::int(command::RVEL, 0),
            ClientCommand::new(command::STOP),
        ];
        for cmd in &stop_sequence {
            send(self.link()?.as_mut(), cmd)?;
        }
        // Wait (feeding the watchdog) until the robot reports its wheels at rest, so
        // disabling the motors does not let a moving robot coast. Only SIPs the robot
        // sent after it had the stop count: the SIP in hand may predate the last command
        // (a robot just speeding up from rest still reads 0), and the first SIP received
        // after the stop may have been on its way already; the second was sent a SIP
        // interval later, when the stop had long arrived.
        let (sips_at_stop, speed_mmps) = {
            let mut state = self.shared.lock();
            let p = &self.config.params;
            let reported_mmps = state.status.sip.as_ref().map_or(0.0, |s| {
                f64::from(
                    s.left_vel_raw
                        .unsigned_abs()
                        .max(s.right_vel_raw.unsigned_abs()),
                ) * p.vel_conv
            });
            // The fastest wheel of the last command sent: the robot may be on its way to
            // it faster than the last SIP said.
            let last = state.status.commanded;
            let commanded_mmps = last.forward_mps.abs() * 1000.0
                + last.turn_rate_dps.to_radians().abs() / p.diff_conv;
            state.status.commanded = Velocity::STOP;
            (state.status.sips, reported_mmps.max(commanded_mmps))
        };
        let braking = Duration::from_secs_f64(
            (speed_mmps / f64::from(self.config.accel_mmps2.max(1))).min(5.0),
        );
        let deadline = Instant::now() + braking + self.config.stop_wait;
        loop {
            self.pump()?;
            let at_rest = {
                let state = self.shared.lock();
                state.status.sips >= sips_at_stop + 2
                    && state
                        .status
                        .sip
                        .as_ref()
                        .is_some_and(|s| s.left_vel_raw == 0 && s.right_vel_raw == 0)
            };
            if at_rest {
                break;
            }
            if Instant::now() >= deadline {
                warn!(
                    "the robot did not report its wheels at rest within {:?}; disabling the \
                     motors anyway",
                    braking + self.config.stop_wait
                );
                break;
            }
            send(self.link()?.as_mut(), &ClientCommand::new(command::PULSE))?;
        }
        send(
            self.link()?.as_mut(),
            &ClientCommand::int(command::ENABLE, 0),
        )?;
        send(self.link()?.as_mut(), &ClientCommand::new(command::CLOSE))?;
        info!("robot stopped, motors disabled, connection closed");
        self.link = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vel_rvel_round_to_protocol_units() {
        let cmds = motion_commands(
            Velocity {
                forward_mps: -0.2,
                turn_rate_dps: 4.0,
            },
            MotionMode::VelRvel,
            &RobotParams::P3AT,
        );
        assert_eq!(
            cmds,
            vec![
                ClientCommand::int(command::VEL, -200),
                ClientCommand::int(command::RVEL, 4)
            ]
        );
    }

    #[test]
    fn vel2_splits_turn_into_wheel_speeds() {
        // 0.2 m/s straight: both wheels 200/20 = 10.
        let cmds = motion_commands(
            Velocity {
                forward_mps: 0.2,
                turn_rate_dps: 0.0,
            },
            MotionMode::Vel2,
            &RobotParams::P3AT,
        );
        assert_eq!(cmds, vec![ClientCommand::vel2(10, 10)]);
        // Turning left on the spot: right wheel forward, left backward.
        let cmds = motion_commands(
            Velocity {
                forward_mps: 0.0,
                turn_rate_dps: 20.0,
            },
            MotionMode::Vel2,
            &RobotParams::P3AT,
        );
        // 20°/s = 0.349 rad/s; /0.0034 = 102.7 mm/s per side → ±5 units.
        assert_eq!(cmds, vec![ClientCommand::vel2(-5, 5)]);
    }

    #[test]
    fn identity_fields_are_split_on_nul() {
        let id = parse_identity(b"\x02MyP3AT\0Pioneer\0p3at\0");
        assert_eq!(
            id,
            RobotIdentity {
                name: "MyP3AT".into(),
                class: "Pioneer".into(),
                subclass: "p3at".into()
            }
        );
        assert_eq!(parse_identity(b"\x02"), RobotIdentity::default());
    }
}
