//! The link thread: re-sends the current command every `command_period` (the robot's
//! watchdog feed), reads SIPs into the shared status, and applies the link-loss policy.

use std::io::Write;
use std::sync::Arc;
use std::time::{Duration, Instant};

use log::{debug, info, warn};
use qualnav::drive::Velocity;

use super::handshake::establish;
use super::motion::motion_commands;
use super::status::Shared;
use super::{DriverConfig, LinkLossPolicy, LinkState, P3atError};
use crate::p3at::packet::{PacketReader, ReadItem};
use crate::p3at::sip::{Odometry, Sip, SipError};
use crate::transport::{Link, PortSpec, is_timeout};

/// The link thread's own state; [`Worker::run`] is the thread's body.
pub(super) struct Worker {
    pub(super) link: Option<Box<dyn Link>>,
    pub(super) shared: Arc<Shared>,
    pub(super) config: DriverConfig,
    spec: PortSpec,
    odometry: Odometry,
    reader: PacketReader,
    last_sip: Instant,
    last_send: Option<Instant>,
    sent_seq: u64,
}

impl Worker {
    pub(super) fn new(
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

    pub(super) fn run(mut self) -> Result<(), P3atError> {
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

    pub(super) fn link(&mut self) -> Result<&mut Box<dyn Link>, P3atError> {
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
    pub(super) fn pump(&mut self) -> Result<(), P3atError> {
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
                    Err(SipError::NotSip(t)) => {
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
}
