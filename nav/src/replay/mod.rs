//! The replay phase of §IV-B, with the occlusion handling of §III-B.
//!
//! The [`Replayer`] walks the route's segments in order. At the start of a segment it
//! establishes correspondence with the segment's first teaching image by tracking each
//! stored 25×25 patch from its predicted position into the current frame (features that
//! fail are dropped). It then tracks the survivors frame to frame, and on every frame
//! compares their x-coordinates with the milestone image's (§II-D, [`control`]): votes,
//! decision, bang-bang command. This file holds the state machine; the parts it runs
//! live beside it:
//!
//! - `acquire.rs`: finding a segment's stored features at its start, predicted from
//!   where the previous segment's features were at its milestone.
//! - `consensus.rs`: the consensus search, for starts on fine, noise-like texture.
//! - `milestone.rs`: milestone detection (§IV-B, Fig. 5) — the heading-free error level
//!   against its running minimum, with a noise-scaled margin and a guard against early
//!   milestones — and why the paper's literal rule is not enough.
//! - `tracking.rs`: frame-to-frame tracking, the slipped-feature and occlusion tests.
//! - `decision.rs`: the [`Decision`] each step returns.
//! - `config.rs`: the knobs ([`ReplayConfig`]) and their one check.
//!
//! **States.** A segment starts *acquiring*: the next frame is searched for its stored
//! features. Found, the replayer is *driving*; at the milestone it passes to the next
//! segment and acquires it in the frame where the milestone was. Not found, it stops
//! and keeps looking on each new frame (reported as [`ReplayState::OccludedStopped`]).
//!
//! **Occlusion** (§III-B). When a large share of the tracked features is lost within a
//! few frames (default: half of them within 3 frames), or fewer than `min_features`
//! remain, the replayer commands a stop and, on each new frame, tries to re-acquire the
//! segment's stored patches at their last known positions. It resumes when enough are
//! back; after `lost_timeout_s` stopped it declares itself lost (terminal) rather than
//! drive blind.
//!
//! [`control`]: crate::control

mod acquire;
mod config;
mod consensus;
mod decision;
mod milestone;
mod tracking;

use std::collections::VecDeque;

use thiserror::Error;

pub use config::{ReplayConfig, TaughtMotion};
pub use decision::{Decision, FeatureDecision, MilestoneEvent, ReplayState};

use acquire::StartPrediction;
use milestone::{MILESTONE_HISTORY_FRAMES, MilestoneDetector};

use crate::control::Command;
use crate::drive::{Frame, check_frame, frame_error_into};
use crate::image::{GrayImage, Pyramid};
use crate::klt::Point;
use crate::route::{Route, RouteError};

/// Why replay could not go on.
#[derive(Debug, Error, PartialEq)]
pub enum ReplayError {
    /// The route has nothing to follow.
    #[error("the route has no segments")]
    EmptyRoute,
    /// The route failed its own checks.
    #[error(transparent)]
    Route(#[from] RouteError),
    /// A [`ReplayConfig`] field is out of range (the message names it).
    #[error("invalid replay configuration: {0}")]
    Config(String),
    /// A frame's size differs from the route's.
    #[error("frame {frame} is {got_width}×{got_height}, the route was taught at {width}×{height}")]
    FrameSize {
        /// Index of the frame in the replay run.
        frame: u64,
        /// The route's image width, pixels.
        width: usize,
        /// The route's image height, pixels.
        height: usize,
        /// The frame's width, pixels.
        got_width: usize,
        /// The frame's height, pixels.
        got_height: usize,
    },
    /// A frame's time is not finite or not after the previous frame's.
    #[error("frame {frame} has time {time_s} s, not after the previous frame's {previous_s} s")]
    TimeNotIncreasing {
        /// Index of the frame in the replay run.
        frame: u64,
        /// The frame's time, seconds.
        time_s: f64,
        /// The previous frame's time, seconds (−∞ before the first).
        previous_s: f64,
    },
}

frame_error_into!(ReplayError);

/// Where the replayer is in following the route; a decision reports it as a
/// [`ReplayState`] ([`Phase::public`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// At a segment start, its stored features not searched for yet: the next frame is
    /// (and, at a milestone, the frames since the minimum are tracked through). Not
    /// stopped yet, so reported as driving.
    Acquiring,
    /// A segment start whose features were not found: stopped, and searching each new
    /// frame with the segment-start tests until found or lost.
    AcquireStopped,
    /// Following the segment.
    Driving,
    /// Too many tracked features lost (§III-B): stopped, re-acquiring the segment's
    /// patches at their last known positions.
    Occluded,
    /// The last milestone was reached.
    Finished,
    /// Stopped for longer than `lost_timeout_s`.
    Lost,
}

impl Phase {
    /// What a decision reports of the phase.
    fn public(self) -> ReplayState {
        match self {
            Phase::Acquiring | Phase::Driving => ReplayState::Driving,
            Phase::AcquireStopped | Phase::Occluded => ReplayState::OccludedStopped,
            Phase::Finished => ReplayState::Finished,
            Phase::Lost => ReplayState::Lost,
        }
    }
}

/// A stored feature of the current segment found in the image.
#[derive(Clone, Copy)]
struct Active {
    index: usize,
    current: Point,
    /// Squared heading-free x error (x error minus the frame's median x error) in the
    /// previous frame, for the same-set rise test.
    previous_sq_err: Option<f32>,
}

/// Follows a taught [`Route`] (§IV-B).
#[derive(Clone)]
pub struct Replayer {
    config: ReplayConfig,
    route: Route,
    center_x: f32,
    segment: usize,
    phase: Phase,
    frames: u64,
    last_time_s: f64,
    /// Pyramids of the last [`MILESTONE_HISTORY_FRAMES`] frames, oldest first (the last
    /// one is the previous frame): the next segment is acquired in the frame of the MSE
    /// minimum.
    history: VecDeque<Pyramid>,
    /// Patch pyramids of the current segment's stored features (built at its start).
    patches: Vec<Pyramid>,
    /// Last known position of every stored feature of the segment (for re-acquiring).
    last_known: Vec<Point>,
    active: Vec<Active>,
    /// Where the next segment's features are predicted, from this one's at its milestone.
    prediction: StartPrediction,
    /// The current segment's error level, its minimum, and the time driven in it.
    milestone: MilestoneDetector,
    /// Tracked counts of the last frames, for the sudden-loss test.
    recent_counts: VecDeque<usize>,
    /// Tracked count before the loss that stopped us.
    count_before_loss: usize,
    stopped_since_s: Option<f64>,
    /// The first segment of the final approach (`final_approach_s`).
    approach_from: usize,
}

impl Replayer {
    /// A replayer at the start of `route`'s first segment; fails if the route is empty or
    /// invalid, or `config` does not pass [`ReplayConfig::validate`].
    pub fn new(route: Route, config: ReplayConfig) -> Result<Self, ReplayError> {
        route.validate()?;
        if route.segments.is_empty() {
            return Err(ReplayError::EmptyRoute);
        }
        config.validate(&route)?;
        let center_x = (route.settings.image_width as f32 - 1.0) / 2.0;
        let approach_from = final_approach_start(&config, &route);
        let mut replayer = Self {
            config,
            route,
            center_x,
            segment: 0,
            phase: Phase::Acquiring,
            frames: 0,
            last_time_s: f64::NEG_INFINITY,
            history: VecDeque::new(),
            patches: Vec::new(),
            last_known: Vec::new(),
            active: Vec::new(),
            prediction: StartPrediction::none(),
            milestone: MilestoneDetector::default(),
            recent_counts: VecDeque::new(),
            count_before_loss: 0,
            stopped_since_s: None,
            approach_from,
        };
        replayer.enter_segment(0);
        Ok(replayer)
    }

    /// The route being followed.
    pub fn route(&self) -> &Route {
        &self.route
    }

    /// The configuration it was made with.
    pub fn config(&self) -> &ReplayConfig {
        &self.config
    }

    /// The state after the last step ([`ReplayState::Driving`] before the first).
    pub fn state(&self) -> ReplayState {
        self.phase.public()
    }

    /// The segment being followed.
    pub fn segment(&self) -> usize {
        self.segment
    }

    /// Feeds the next frame; returns what to do.
    pub fn step(&mut self, frame: &Frame) -> Result<Decision, ReplayError> {
        let s = &self.route.settings;
        let size = (s.image_width as usize, s.image_height as usize);
        check_frame(self.frames, frame, size, self.last_time_s)?;
        let frame_index = self.frames;
        let dt_s = frame.time_s - self.last_time_s;
        self.frames += 1;
        self.last_time_s = frame.time_s;
        if self.phase.public().is_terminal() {
            return Ok(self.decision(frame_index, frame.time_s, false, None));
        }

        let pyramid = Pyramid::new(&frame.image, self.config.klt.pyramid_levels);
        let mut acquired = false;
        let mut milestone = None;

        match self.phase {
            Phase::Driving => {
                self.milestone.advance(dt_s);
                self.track(&pyramid, frame_index, frame.time_s);
                let guard = milestone::guard(&self.config, &self.route, self.segment);
                if self.occlusion_detected() {
                    self.stop(frame.time_s);
                } else if self
                    .milestone
                    .reached(self.config.milestone_rise_frames, guard)
                {
                    milestone = Some(MilestoneEvent {
                        segment: self.segment,
                        detected_frame: frame_index,
                        minimum_frame: self.milestone.minimum_frame(),
                    });
                    acquired = self.pass_milestone(&pyramid, frame_index, frame.time_s);
                }
            }
            Phase::Acquiring => {
                acquired = true;
                self.acquire_at_segment_start(&[&pyramid], frame.time_s);
            }
            Phase::AcquireStopped | Phase::Occluded => {
                acquired = true;
                self.reacquire(&pyramid, frame.time_s);
            }
            Phase::Finished | Phase::Lost => unreachable!("handled above"),
        }
        self.history.push_back(pyramid);
        while self.history.len() > MILESTONE_HISTORY_FRAMES {
            self.history.pop_front();
        }
        let decision = self.decision(frame_index, frame.time_s, acquired, milestone);
        let speed_fraction = match decision.command {
            Command::Stop => 0.0,
            _ => decision.velocity.forward_mps / self.config.control.forward_speed_mps,
        };
        self.milestone.set_speed_fraction(speed_fraction);
        Ok(decision)
    }

    /// The milestone of the current segment was detected on this frame: finishes the
    /// route, or enters the next segment and acquires it where the milestone was.
    /// Returns whether a segment start was acquired.
    fn pass_milestone(&mut self, pyramid: &Pyramid, frame_index: u64, time_s: f64) -> bool {
        let since_min = (frame_index - self.milestone.minimum_frame()) as usize;
        let driven_since_min_s = time_s - self.milestone.minimum_time_s();
        self.prediction.carry(
            &self.route.segments[self.segment],
            self.milestone.at_minimum(),
        );
        if self.segment + 1 >= self.route.segments.len() {
            self.phase = Phase::Finished;
            self.active.clear();
            return false;
        }
        self.enter_segment(self.segment + 1);
        // The frames since the minimum were driven in the new segment.
        self.milestone.set_driven_since_entry(driven_since_min_s);
        // The robot was at the milestone — where the next segment's first image was
        // taught — at the MSE minimum, `since_min` frames ago: establish correspondence
        // there, then catch up frame by frame.
        let history = std::mem::take(&mut self.history);
        let skip = history.len().saturating_sub(since_min);
        let mut frames: Vec<&Pyramid> = history.iter().skip(skip).collect();
        frames.push(pyramid);
        self.acquire_at_segment_start(&frames, time_s);
        self.history = history;
        true
    }

    fn enter_segment(&mut self, segment: usize) {
        self.segment = segment;
        let seg = &self.route.segments[segment];
        let size = self.route.settings.patch_size as usize;
        // Patches are validated to hold size² pixels; the pyramid keeps as many levels as
        // a 25×25 patch allows.
        self.patches = seg
            .features
            .iter()
            .map(|f| {
                let image = GrayImage::new(size, size, f.patch.clone())
                    .expect("route validation guarantees patch sizes");
                Pyramid::new(&image, self.config.klt.pyramid_levels)
            })
            .collect();
        let neighbours = self.config.acquire_neighbours;
        self.last_known = seg
            .features
            .iter()
            .map(|f| {
                let d = self.prediction.local_offset(f.first, neighbours);
                Point::new(f.first.x + d.x, f.first.y + d.y)
            })
            .collect();
        self.active.clear();
        self.phase = Phase::Acquiring;
        self.milestone.enter_segment();
        self.recent_counts.clear();
    }

    fn activate(&mut self, found: Vec<Active>) {
        for a in &found {
            self.last_known[a.index] = a.current;
        }
        self.active = found;
        self.milestone.restart_rises();
        self.recent_counts.clear();
        self.recent_counts.push_back(self.active.len());
        self.stopped_since_s = None;
        self.phase = Phase::Driving;
    }

    /// Commands a stop: an occlusion while driving, or a segment start not found.
    fn stop(&mut self, time_s: f64) {
        match self.phase {
            Phase::Driving => {
                self.count_before_loss = self.recent_counts.iter().copied().max().unwrap_or(0);
                self.phase = Phase::Occluded;
                self.stopped_since_s = Some(time_s);
            }
            Phase::Acquiring => {
                self.phase = Phase::AcquireStopped;
                self.stopped_since_s = Some(time_s);
            }
            Phase::AcquireStopped | Phase::Occluded | Phase::Finished | Phase::Lost => {}
        }
        self.active.clear();
    }

    /// While stopped: looks for the segment's features again (with the segment-start
    /// tests if they were never found), resumes when enough are back, and is lost after
    /// `lost_timeout_s`.
    fn reacquire(&mut self, pyramid: &Pyramid, time_s: f64) {
        let stored = self.patches.len();
        let (found, needed) = if self.phase == Phase::AcquireStopped {
            let needed = self.acquire_threshold(stored);
            let strict = self.find_patches(pyramid, &self.last_known);
            if strict.len() >= needed {
                (strict, needed)
            } else {
                (self.find_by_consensus(pyramid, &strict), needed)
            }
        } else {
            let by_fraction =
                (self.config.resume_fraction * self.count_before_loss as f32).ceil() as usize;
            let needed = by_fraction.max(self.config.min_features.min(stored)).max(1);
            (self.find_patches(pyramid, &self.last_known), needed)
        };
        if found.len() >= needed {
            self.activate(found);
            return;
        }
        let since = self.stopped_since_s.unwrap_or(time_s);
        if time_s - since > self.config.lost_timeout_s {
            self.phase = Phase::Lost;
            self.active.clear();
        }
    }
}

/// The first segment of the final approach: the last one that starts at least
/// `final_approach_s` of driving at the replay's speed before the end of the taught path
/// (the first segment if the whole path is shorter), or the last segment when the
/// taught lengths are unknown.
fn final_approach_start(config: &ReplayConfig, route: &Route) -> usize {
    let last = route.segments.len() - 1;
    let Some(remaining) = milestone::remaining_lengths_m(config, route) else {
        return last;
    };
    let approach_m = config.final_approach_s * config.control.forward_speed_mps;
    remaining
        .iter()
        .rposition(|&r| r >= approach_m)
        .unwrap_or(0)
        .min(last)
}

/// Median of the values (0 for none); reorders `values`.
fn median(values: &mut [f32]) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}
