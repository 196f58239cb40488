//! The replay phase of §IV-B, with the occlusion handling of §III-B.
//!
//! The [`Replayer`] walks the route's segments in order. At the start of a segment it
//! establishes correspondence with the segment's first teaching image by tracking each
//! stored 25×25 patch from its first-image position into the current frame (features
//! that fail are dropped). It then tracks the survivors frame to frame, and on every
//! frame compares their x-coordinates with the milestone image's (§II-D, [`control`]):
//! votes, decision, bang-bang command.
//!
//! **Milestone detection** (§IV-B, Fig. 5). The error of the x-coordinates against the
//! milestone falls while the robot approaches the milestone and rises after it; the
//! milestone is where it starts to rise. Taken literally ("the MSE rose on 2 frames")
//! this fires early when the replay is slower than the teaching — as the paper's always
//! is (100 → 40 mm/s indoors): per frame the error then changes 2.5× less than when
//! taught, and the changes caused by the bang-bang steering and by noise dominate it.
//! So, with no absolute threshold (the paper found none that works everywhere):
//!
//! - The error is taken *heading-free*: each feature's x error minus the frame's median
//!   x error. A turn shifts all features sideways by about the same amount; approaching
//!   the milestone spreads them apart, which is what tells where along the path we are.
//! - The segment's error *level* starts at the first tracked frame's heading-free MSE and
//!   moves by each frame's change measured over the same features in both frames (a
//!   feature dropping out does not fake a rise or fall). A feature whose frame-to-frame
//!   motion departs from the others' by more than `max_motion_deviation_px` has slipped
//!   to a wrong place and is dropped, so that its jump does not step the level up.
//! - The milestone is reached when the level has stayed above its running minimum for
//!   `milestone_rise_frames` (2) frames and has risen above it by a margin that scales
//!   with the error itself: the larger of [`NOISE_FACTOR`] × the noise of its
//!   frame-to-frame changes (robustly, from the median absolute deviation of the
//!   differences of its last [`LEVEL_NOISE_WINDOW`] changes, so that the trend does not
//!   count as noise) and [`RISE_FRACTION_OF_FALL`] of its fall from the segment's
//!   peak to the minimum; at least [`MIN_LEVEL_CHANGES`] changes must have been seen. On
//!   clean data this is the literal rule (detected 2 frames after the minimum); with
//!   noise a rise must stand out of the noise.
//! - No milestone is declared before the robot has driven the segment for its taught
//!   duration (`min_segment_fraction` × the route's segment duration, stops not counted;
//!   when the taught speed is known, `min_segment_length_fraction` of its taught length
//!   at the replay speed):
//!   the replay is slower than the teaching (§V), so an earlier rise is noise. Without
//!   this, each early milestone left the robot a little further short of the next
//!   segment's first image, never past it, until its features could no longer be found
//!   (the simulated ramp trials: 1.5–6 m short when lost).
//! - The minimum's frame is where the milestone was: the next segment is acquired there
//!   (the last [`MILESTONE_HISTORY_FRAMES`] frames are kept) and tracked forward.
//!
//! **Correspondence across segments.** Stored patches are tracked from their first-image
//! position, shifted by the image offset (current − milestone, in the frame of the MSE
//! minimum, where the next segment is acquired) of the features of the segment just
//! completed: the median offset of the `acquire_neighbours` of them nearest to the
//! feature in the taught image (the milestone image of one segment is the first image of
//! the next), so that near ground features, which move more after a lateral offset,
//! are predicted apart from distant ones. A patch counts as found at `acquire_min_ncc`.
//! If too few are found, the *consensus search* (off by default) correlates every patch over a
//! ±`acquire_scan_x_px` × ±`acquire_scan_y_px` window (normalized cross-correlation is
//! the gain/bias model of §III-A solved exactly over the patch) and accepts, at the lower
//! `acquire_consensus_min_ncc`, the matches that lie near the displacement most features
//! agree on, refined by the gain/bias tracker: fine texture under sensor noise
//! correlates at 0.5–0.8 at its true place, while chance matches scatter. If still too
//! few are found, a small set of horizontal offsets is searched.
//!
//! **Occlusion** (§III-B). When a large share of the tracked features is lost within a
//! few frames (default: half of them within 3 frames), or fewer than `min_features`
//! remain, the replayer commands a stop and, on each new frame, tries to re-acquire the
//! segment's stored patches at their last known positions. It resumes when enough are
//! back; after `lost_timeout_s` stopped it declares itself lost (terminal) rather than
//! drive blind.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::control::{
    self, Command, ControlConfig, Turn, Vote, VoteCount, normalized, violation_px,
};
use crate::drive::{Frame, Velocity, check_frame, frame_error_into};
use crate::image::{FloatImage, GrayImage, Pyramid};
use crate::klt::{KltConfig, LostReason, Point, Track, TrackStatus, track_features};
use crate::route::{Route, RouteError};

/// A configuration value that must be a finite number ≥ 0.
fn non_negative<T: Copy + Into<f64> + std::fmt::Display>(
    name: &str,
    value: T,
) -> Result<(), ReplayError> {
    let v: f64 = value.into();
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(ReplayError::Config(format!(
            "{name} must be a non-negative number, got {value}"
        )))
    }
}

/// Replay parameters; `Default` gives the paper's values where it has them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// Dead zone, speeds and steering (§II-D; paper indoor replay: 5 px, 40 mm/s, 3°/s).
    pub control: ControlConfig,
    /// Tracking knobs; default `KltConfig::for_camera_frames()` (tuned for sensor noise).
    pub klt: KltConfig,
    /// Frames the error level must have stayed above its minimum (and risen above it by
    /// the noise margin) to mark the milestone (see module docs). Default 2.
    pub milestone_rise_frames: usize,
    /// A loss of at least this fraction of the tracked features within
    /// `loss_window_frames` frames is an occlusion: stop (§III-B). Default 0.5.
    pub sudden_loss_fraction: f32,
    /// Frames over which a sudden loss is measured. Default 3.
    pub loss_window_frames: usize,
    /// Fewer tracked features than this is not enough evidence to drive: stop. Default 5.
    pub min_features: usize,
    /// A segment start finds its features when at least this fraction of the stored ones
    /// is found (else the offset search runs, then the replayer stops and retries).
    /// Default 0.25: about half the features a forward camera stores lie on the near
    /// ground, whose 25×25 patches change with perspective after a lateral offset and
    /// rightly fail the correlation test, so half of all stored features was out of reach.
    pub acquire_fraction: f32,
    /// While stopped, resume once this fraction of the features tracked before the loss
    /// is re-acquired (and at least `min_features`). Default 0.7.
    pub resume_fraction: f32,
    /// Stopped for longer than this, seconds, the replayer is lost for good. Default 10 s.
    pub lost_timeout_s: f64,
    /// Stopping threshold of the tracker when a stored patch is matched at a segment
    /// start, pixels. Correspondence is established once per segment and every later
    /// track inherits its error, so it is refined further than frame-to-frame tracking.
    /// Default 0.001 px.
    pub acquire_min_displacement_px: f32,
    /// A stored patch counts as found only if its normalized cross-correlation with the
    /// image around the tracked position, over the whole patch, reaches this. The 7×7
    /// tracking window with its gain/bias model fits almost any smooth patch; the 25×25
    /// patch is what tells the right place from a wrong one. Default 0.8.
    pub acquire_min_ncc: f32,
    /// Horizontal offsets, pixels, tried at a segment start when the predicted positions
    /// find too few features. Default ±8, ±16, ±24 px.
    pub acquire_search_px: Vec<f32>,
    /// A milestone is not declared before the robot has driven (not counting stops) this
    /// fraction of the route's segment duration in the segment. The paper's replay is
    /// always slower than its teaching (§V: by 1.5–2.5×), so a taught segment takes at
    /// least its taught time to replay; a rise of the error level earlier than that is
    /// a transient (a steering change, a feature slipping and recovering), not the
    /// milestone. Set it below the ratio of replay to teaching speed when replaying faster
    /// than taught. Default 1.0. Not used when `taught_speed_mps` is known.
    pub min_segment_fraction: f64,
    /// With `taught_speed_mps` known, a milestone is not declared before the robot has
    /// driven this fraction of the segment's taught *length* at its replay speed (taught
    /// time × taught speed / replay speed). Below 1 because the robot covers less than
    /// its commanded speed × time while it accelerates and on slopes. Default 0.8:
    /// measured on the simulated trials that the paper reports as successes, two noise
    /// seeds each, 0.8 finished 8 of 14 runs, 1.0 finished 6 (ramp-up lost once) and the
    /// taught-time guard 6; the cost is a later last milestone (the robot stops up to
    /// 0.25 m further past the end of the path).
    pub min_segment_length_fraction: f64,
    /// The forward speed the route was taught at, m/s, when it is known (the simulator
    /// knows it; a person teaching with a joystick does not). Taught time alone bounds a
    /// segment's replay from below only by its taught time: at the paper's 40 mm/s replay
    /// of a 100 mm/s teaching that is 40 % of its length, and every milestone declared that
    /// early leaves the robot further behind the route (seen: the lab trial with a second
    /// noise seed, lost at 77/128 as the tracked share of stored features fell to 8/31).
    /// Default None (the taught-time guard).
    pub taught_speed_mps: Option<f64>,
    /// How the robot moved in each segment of the route while it was taught (from
    /// odometry, or the simulator's ground truth), one per segment; empty when unknown.
    /// When given, the milestone guard spans each segment's own motion instead of taught
    /// time × `taught_speed_mps`: the teacher slows down for bends and comes to rest at
    /// the end of the path, so the taught time overstates those segments' lengths, and a
    /// guard that makes the robot drive the overstated length carries it wide through
    /// the bend and past the end of the path (by about 0.5 m at the paper's speeds).
    /// Not read from trial files: whoever taught the route fills it in.
    #[serde(skip)]
    pub taught_segments: Vec<TaughtMotion>,
    /// While driving, a feature whose frame-to-frame displacement differs from the
    /// median displacement of the tracked features by more than this, pixels, has
    /// slipped to a wrong place and is dropped (as lost). A turn moves every feature by
    /// about the same amount and the replay's forward motion spreads them by at most a
    /// few pixels a frame, but a feature on repetitive texture jumps by 10–20 px — and,
    /// its error then jumping too, steps the error level up by more than the whole
    /// approach lowers it in a frame, which the rise test takes for the milestone (seen
    /// in the simulated ramp trial: +490 px² from one feature that jumped 18 px, against
    /// a median change of −0.6 px²). 0 keeps every tracked feature. Default 6 px.
    pub max_motion_deviation_px: f32,
    /// When the predicted positions find fewer than `acquire_fraction` of the stored
    /// features, each stored patch is correlated (NCC over the whole patch, gain- and
    /// bias-free like §III-A's model) at every integer position within this many pixels
    /// horizontally of its predicted position, and the features are accepted by the
    /// consensus of their displacements (see `acquire_consensus_tolerance_px`). A start a
    /// few centimetres off the taught one moves near features by 10–40 px, past the reach
    /// of the 7×7 tracking window on fine texture. 0 turns the consensus search off.
    /// Default 0 (off); 40 px is the measured setting: with it the simulated
    /// two-cameras-webcam trial (lost at segment 56/89 without it) and the trees trial
    /// (lost at its first segment) finish, but ramp-down, which finishes without it
    /// after 49 stops, is lost at segment 32–33 — so it is left to each trial to turn on.
    pub acquire_scan_x_px: u32,
    /// Vertical half-range of that search, pixels. Default 10 px.
    pub acquire_scan_y_px: u32,
    /// In the consensus search, a feature is accepted at a correlation of at least this
    /// (instead of `acquire_min_ncc`) when its best match lies within
    /// `acquire_consensus_tolerance_px` of the displacement most features agree on. Fine,
    /// noise-like texture (asphalt, a rendered wall) of contrast σ_t seen through sensor
    /// noise σ_n in both the stored patch and the frame correlates at only about
    /// σ_t² / (σ_t² + σ_n²) at its true place (0.5–0.8 for a webcam), while a wrong
    /// place wins the correlation test only by chance — and then lands at a displacement
    /// unrelated to the others'. Default 0.5.
    pub acquire_consensus_min_ncc: f32,
    /// Largest difference, pixels (in x and in y), between a feature's displacement and
    /// the consensus displacement for it to count as agreeing. Features at other depths
    /// move by other amounts after a lateral offset; they are left out rather than risk a
    /// wrong match. Default 5 px.
    pub acquire_consensus_tolerance_px: f32,
    /// A segment's features are predicted at their first-image position moved by the
    /// median offset (current − milestone) of this many of the previous segment's
    /// features nearest to them in the taught image (the previous segment's milestone
    /// image is the next one's first image), rather than by the median offset of all of
    /// them. After a lateral offset near ground features move by tens of pixels more
    /// than distant ones (seen at the failing simulated parking-lot starts: 40 px apart),
    /// so one offset for all put half the features out of the search's reach. 0 uses the
    /// median of all. Default 0; 5 is the measured setting (with the consensus search:
    /// see `acquire_scan_x_px` for what it changes in the simulated trials; alone it
    /// left ramp-down 0.74 m off at its end instead of 0.07 m).
    pub acquire_neighbours: usize,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self {
            control: ControlConfig::default(),
            klt: KltConfig::for_camera_frames(),
            milestone_rise_frames: 2,
            sudden_loss_fraction: 0.5,
            loss_window_frames: 3,
            min_features: 5,
            acquire_fraction: 0.25,
            resume_fraction: 0.7,
            lost_timeout_s: 10.0,
            acquire_min_displacement_px: 0.001,
            acquire_min_ncc: 0.8,
            acquire_search_px: vec![-8.0, 8.0, -16.0, 16.0, -24.0, 24.0],
            min_segment_fraction: 1.0,
            taught_speed_mps: None,
            taught_segments: Vec::new(),
            min_segment_length_fraction: 0.8,
            max_motion_deviation_px: 6.0,
            acquire_scan_x_px: 0,
            acquire_scan_y_px: 10,
            acquire_consensus_min_ncc: 0.5,
            acquire_consensus_tolerance_px: 5.0,
            acquire_neighbours: 0,
        }
    }
}

/// How the robot moved during one taught segment (see `ReplayConfig::taught_segments`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TaughtMotion {
    /// Distance travelled, metres.
    pub length_m: f64,
    /// Heading change (its absolute value), degrees.
    pub turn_deg: f64,
}

/// Why replay could not go on.
#[derive(Debug, Error, PartialEq)]
pub enum ReplayError {
    #[error("the route has no segments")]
    EmptyRoute,
    #[error(transparent)]
    Route(#[from] RouteError),
    #[error("invalid replay configuration: {0}")]
    Config(String),
    #[error("frame {frame} is {got_width}×{got_height}, the route was taught at {width}×{height}")]
    FrameSize {
        frame: u64,
        width: usize,
        height: usize,
        got_width: usize,
        got_height: usize,
    },
    #[error("frame {frame} has time {time_s} s, not after the previous frame's {previous_s} s")]
    TimeNotIncreasing {
        frame: u64,
        time_s: f64,
        previous_s: f64,
    },
}

frame_error_into!(ReplayError);

/// The replayer's state after a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ReplayState {
    /// Following the route.
    Driving,
    /// Too many features lost (an occluder, §III-B): stopped, re-acquiring.
    OccludedStopped,
    /// The last milestone was reached.
    Finished,
    /// Stopped too long without re-acquiring: lost for good; the robot stays stopped.
    Lost,
}

impl ReplayState {
    pub fn as_str(&self) -> &'static str {
        match self {
            ReplayState::Driving => "driving",
            ReplayState::OccludedStopped => "occluded_stopped",
            ReplayState::Finished => "finished",
            ReplayState::Lost => "lost",
        }
    }

    /// Finished or lost: further frames change nothing.
    pub fn is_terminal(&self) -> bool {
        matches!(self, ReplayState::Finished | ReplayState::Lost)
    }
}

/// One feature's part in a decision.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureDecision {
    /// Index of the feature among the segment's stored features.
    pub index: usize,
    /// Position in the current frame, pixels.
    pub current: Point,
    /// Position in the milestone image, pixels.
    pub milestone: Point,
    /// u_t: current x relative to the image centre, pixels, positive right.
    pub u_current: f32,
    /// u_d: milestone x relative to the image centre.
    pub u_milestone: f32,
    pub vote: Vote,
    /// The normalized coordinate y of eq. (1).
    pub normalized: f32,
}

/// A milestone reached in this step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct MilestoneEvent {
    /// The segment whose milestone was reached.
    pub segment: usize,
    /// Frame index at which the rise was confirmed (this step).
    pub detected_frame: u64,
    /// Frame index of the MSE minimum: where the milestone was.
    pub minimum_frame: u64,
}

/// Everything one replay step decided, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Index of the frame in the replay run (0 = first).
    pub frame_index: u64,
    pub time_s: f64,
    /// The segment being followed after this step.
    pub segment: usize,
    pub state: ReplayState,
    pub command: Command,
    /// The velocity to send to the base.
    pub velocity: Velocity,
    /// The vote's outcome (Straight when nothing voted or when stopped).
    pub turn: Turn,
    /// N_L and N_R.
    pub votes: VoteCount,
    /// Each tracked feature: coordinates, vote, normalized y.
    pub features: Vec<FeatureDecision>,
    /// Mean squared error of the x-coordinates against the milestone, px²; `None` with
    /// no tracked features.
    pub mse_px2: Option<f32>,
    /// Features of the current segment tracked in this frame.
    pub tracked: usize,
    /// Features stored for the current segment.
    pub stored: usize,
    /// The stored features were (re-)acquired from their patches in this frame.
    pub acquired: bool,
    /// A milestone reached in this step (the segment index then already moved on).
    pub milestone: Option<MilestoneEvent>,
    /// The segment's heading-free error level (see the module docs), px²; `None` before
    /// its first tracked frame.
    pub level_px2: Option<f64>,
    /// The level's running minimum in this segment, px².
    pub level_min_px2: Option<f64>,
    /// How far the level must rise above its minimum to mark the milestone, px².
    pub rise_margin_px2: Option<f64>,
}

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
    state: ReplayState,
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
    /// The segment's features still have to be found in the image.
    needs_acquire: bool,
    /// Image offset (current − milestone) carried to the next segment's start.
    offset: Point,
    /// The previous segment's features at its milestone: (milestone position in the
    /// taught image, offset current − milestone), for the local prediction of
    /// `acquire_neighbours`.
    carried: Vec<(Point, Point)>,
    /// Positions of the active features in the frame of the level's minimum.
    at_min: Vec<(usize, Point)>,
    /// Tracked counts of the last frames, for the sudden-loss test.
    recent_counts: VecDeque<usize>,
    /// Tracked count before the loss that stopped us.
    count_before_loss: usize,
    stopped_since_s: Option<f64>,
    /// Frames since the error level's minimum (it has stayed above it since).
    rises: usize,
    /// The segment's error level: the first heading-free MSE, then moved by each frame's
    /// same-set change (so features dropping out do not move it).
    level: Option<f64>,
    level_min: f64,
    level_peak: f64,
    /// Fall of the level from its peak to its minimum.
    level_fall: f64,
    min_frame: u64,
    /// Time of the frame of the level's minimum, seconds.
    min_time_s: f64,
    /// Time the robot has driven in this segment (commanded to move), seconds; the
    /// segment is entered at the previous milestone's minimum frame.
    segment_driven_s: f64,
    /// The last step commanded motion (so the time to this frame was driven).
    moving: bool,
    /// Recent frame-to-frame changes of the level, for its noise.
    level_changes: VecDeque<f64>,
    /// The rise above `level_min` that marks the milestone (last computed).
    margin: f64,
    risen_by_margin: bool,
}

impl Replayer {
    pub fn new(route: Route, config: ReplayConfig) -> Result<Self, ReplayError> {
        route.validate()?;
        if route.segments.is_empty() {
            return Err(ReplayError::EmptyRoute);
        }
        if config.milestone_rise_frames == 0 {
            return Err(ReplayError::Config(
                "milestone_rise_frames must be at least 1".into(),
            ));
        }
        let fractions = [
            ("sudden_loss_fraction", config.sudden_loss_fraction),
            ("acquire_fraction", config.acquire_fraction),
            ("resume_fraction", config.resume_fraction),
        ];
        non_negative("max_motion_deviation_px", config.max_motion_deviation_px)?;
        non_negative(
            "min_segment_length_fraction",
            config.min_segment_length_fraction,
        )?;
        non_negative("min_segment_fraction", config.min_segment_fraction)?;
        non_negative(
            "acquire_consensus_tolerance_px",
            config.acquire_consensus_tolerance_px,
        )?;
        if let Some(v) = config.taught_speed_mps
            && !(v.is_finite() && v > 0.0)
        {
            return Err(ReplayError::Config(format!(
                "taught_speed_mps must be a positive speed, got {v}"
            )));
        }
        let taught = &config.taught_segments;
        if !taught.is_empty() && taught.len() != route.segments.len() {
            return Err(ReplayError::Config(format!(
                "taught_segments has {} entries for a route of {} segments",
                taught.len(),
                route.segments.len()
            )));
        }
        if let Some((i, m)) = taught.iter().enumerate().find(|(_, m)| {
            !(m.length_m.is_finite()
                && m.length_m >= 0.0
                && m.turn_deg.is_finite()
                && m.turn_deg >= 0.0)
        }) {
            return Err(ReplayError::Config(format!(
                "taught_segments[{i}] must have a finite length and turn >= 0, got {} m and {}°",
                m.length_m, m.turn_deg
            )));
        }
        for (name, value) in fractions {
            if !(0.0..=1.0).contains(&value) {
                return Err(ReplayError::Config(format!(
                    "{name} must lie in [0, 1], got {value}"
                )));
            }
        }
        if !(-1.0..=1.0).contains(&config.acquire_consensus_min_ncc) {
            return Err(ReplayError::Config(format!(
                "acquire_consensus_min_ncc must lie in [-1, 1], got {}",
                config.acquire_consensus_min_ncc
            )));
        }
        for (name, value) in [
            ("acquire_scan_x_px", config.acquire_scan_x_px),
            ("acquire_scan_y_px", config.acquire_scan_y_px),
        ] {
            if value > MAX_ACQUIRE_SCAN_PX {
                return Err(ReplayError::Config(format!(
                    "{name} must be at most {MAX_ACQUIRE_SCAN_PX} px, got {value}"
                )));
            }
        }
        if config.lost_timeout_s.is_nan() || config.lost_timeout_s < 0.0 {
            return Err(ReplayError::Config(format!(
                "lost_timeout_s must be non-negative, got {}",
                config.lost_timeout_s
            )));
        }
        let center_x = (route.settings.image_width as f32 - 1.0) / 2.0;
        let mut replayer = Self {
            config,
            route,
            center_x,
            segment: 0,
            state: ReplayState::Driving,
            frames: 0,
            last_time_s: f64::NEG_INFINITY,
            history: VecDeque::new(),
            patches: Vec::new(),
            last_known: Vec::new(),
            active: Vec::new(),
            needs_acquire: true,
            offset: Point::new(0.0, 0.0),
            carried: Vec::new(),
            at_min: Vec::new(),
            recent_counts: VecDeque::new(),
            count_before_loss: 0,
            stopped_since_s: None,
            rises: 0,
            level: None,
            level_min: 0.0,
            level_peak: 0.0,
            level_fall: 0.0,
            min_frame: 0,
            min_time_s: 0.0,
            segment_driven_s: 0.0,
            moving: false,
            level_changes: VecDeque::new(),
            margin: 0.0,
            risen_by_margin: false,
        };
        replayer.enter_segment(0);
        Ok(replayer)
    }

    pub fn route(&self) -> &Route {
        &self.route
    }

    pub fn config(&self) -> &ReplayConfig {
        &self.config
    }

    pub fn state(&self) -> ReplayState {
        self.state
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
        if self.state.is_terminal() {
            return Ok(self.decision(frame_index, frame.time_s, false, None));
        }

        let pyramid = Pyramid::new(&frame.image, self.config.klt.pyramid_levels);
        let mut acquired = false;
        let mut milestone = None;

        match self.state {
            ReplayState::Driving if !self.needs_acquire => {
                if self.moving {
                    self.segment_driven_s += dt_s;
                }
                self.track(&pyramid, frame_index, frame.time_s);
                let min_driven_s = self.min_driven_s();
                if self.occlusion_detected() {
                    self.stop(frame.time_s);
                } else if self.rises >= self.config.milestone_rise_frames
                    && self.risen_by_margin
                    && self.level_changes.len() >= MIN_LEVEL_CHANGES
                    && self.segment_driven_s + 1e-9 >= min_driven_s
                {
                    milestone = Some(MilestoneEvent {
                        segment: self.segment,
                        detected_frame: frame_index,
                        minimum_frame: self.min_frame,
                    });
                    let since_min = (frame_index - self.min_frame) as usize;
                    let driven_since_min_s = frame.time_s - self.min_time_s;
                    self.carry_offset();
                    if self.segment + 1 >= self.route.segments.len() {
                        self.state = ReplayState::Finished;
                        self.active.clear();
                    } else {
                        self.enter_segment(self.segment + 1);
                        // The frames since the minimum were driven in the new segment.
                        self.segment_driven_s = driven_since_min_s;
                        acquired = true;
                        // The robot was at the milestone — where the next segment's first
                        // image was taught — at the MSE minimum, `since_min` frames ago:
                        // establish correspondence there, then catch up frame by frame.
                        let history = std::mem::take(&mut self.history);
                        let skip = history.len().saturating_sub(since_min);
                        let mut frames: Vec<&Pyramid> = history.iter().skip(skip).collect();
                        frames.push(&pyramid);
                        self.acquire_at_segment_start(&frames, frame.time_s);
                        self.history = history;
                    }
                }
            }
            ReplayState::Driving => {
                acquired = true;
                self.acquire_at_segment_start(&[&pyramid], frame.time_s);
            }
            ReplayState::OccludedStopped => {
                acquired = true;
                self.reacquire(&pyramid, frame.time_s);
            }
            ReplayState::Finished | ReplayState::Lost => unreachable!("handled above"),
        }
        self.history.push_back(pyramid);
        while self.history.len() > MILESTONE_HISTORY_FRAMES {
            self.history.pop_front();
        }
        let decision = self.decision(frame_index, frame.time_s, acquired, milestone);
        self.moving = decision.command != Command::Stop;
        Ok(decision)
    }

    /// How long the robot must have driven in the current segment before its milestone
    /// can be declared, seconds (see `min_segment_fraction`, `min_segment_length_fraction`
    /// and `taught_segments`).
    fn min_driven_s(&self) -> f64 {
        let replay_mps = self.config.control.forward_speed_mps;
        if let Some(m) = self.config.taught_segments.get(self.segment) {
            // Whichever takes longer at the replay's speeds: driving the segment's length
            // or turning its angle. A segment taught turning in place has no length, and
            // a turn moves every feature alike, so the heading-free error cannot mark its
            // milestone (see the module docs): the guard must then cover the whole turn
            // at the replay's turn rate, or each such milestone comes a little before the
            // turn is done and the robot falls behind the route's heading.
            let drive_s = self.config.min_segment_length_fraction * m.length_m / replay_mps;
            let turn_s = m.turn_deg / self.config.control.turn_rate_dps;
            return drive_s.max(turn_s);
        }
        match self.config.taught_speed_mps {
            Some(taught_mps) => {
                let seg = &self.route.segments[self.segment];
                let taught_s = seg.milestone_time_s - seg.first_time_s;
                self.config.min_segment_length_fraction * taught_s * taught_mps / replay_mps
            }
            None => self.config.min_segment_fraction * self.route.settings.segment_duration_s,
        }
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
        self.last_known = seg
            .features
            .iter()
            .map(|f| {
                let d = self.local_offset(f.first);
                Point::new(f.first.x + d.x, f.first.y + d.y)
            })
            .collect();
        self.active.clear();
        self.needs_acquire = true;
        self.segment_driven_s = 0.0;
        self.rises = 0;
        self.level = None;
        self.level_changes.clear();
        self.risen_by_margin = false;
        self.recent_counts.clear();
    }

    /// The tracker settings for finding stored patches again: a finer stop and more
    /// iterations than frame-to-frame tracking, since a patch starts further from home.
    fn acquire_klt(&self) -> KltConfig {
        let mut klt = self.config.klt.clone();
        klt.min_displacement_px = klt
            .min_displacement_px
            .min(self.config.acquire_min_displacement_px);
        klt.max_iterations = klt.max_iterations.max(50);
        klt
    }

    /// Tracks each stored patch of the segment from `guesses` into the frame; returns
    /// the found ones.
    fn find_patches(&self, pyramid: &Pyramid, guesses: &[Point]) -> Vec<Active> {
        let half = (self.route.settings.patch_size / 2) as f32;
        let center = [Point::new(half, half)];
        let klt = self.acquire_klt();
        let mut found = Vec::new();
        for (index, (patch, guess)) in self.patches.iter().zip(guesses).enumerate() {
            let track = track_features(
                &klt,
                patch,
                pyramid,
                &center,
                Some(std::slice::from_ref(guess)),
            );
            if let Some(t) = track.first()
                && t.status.is_tracked()
                && patch_ncc(patch.level(0), pyramid.level(0), t.point)
                    .is_some_and(|ncc| ncc >= self.config.acquire_min_ncc)
            {
                found.push(Active {
                    index,
                    current: t.point,
                    previous_sq_err: None,
                });
            }
        }
        found
    }

    /// A segment's stored features at its start: first tracked from their predicted
    /// positions and tested at `acquire_min_ncc`; if fewer than `needed` are found, by
    /// the consensus search ([`Replayer::find_by_consensus`]); if still too few, from
    /// the predicted positions shifted by each of `acquire_search_px`. Returns the
    /// largest set found.
    fn find_at_start(&self, pyramid: &Pyramid, needed: usize) -> Vec<Active> {
        let mut best = self.find_patches(pyramid, &self.last_known);
        if best.len() >= needed {
            return best;
        }
        let by_consensus = self.find_by_consensus(pyramid, &best);
        if by_consensus.len() > best.len() {
            best = by_consensus;
        }
        if best.len() >= needed {
            return best;
        }
        for &dx in &self.config.acquire_search_px {
            let guesses: Vec<Point> = self
                .last_known
                .iter()
                .map(|p| Point::new(p.x + dx, p.y))
                .collect();
            let found = self.find_patches(pyramid, &guesses);
            if found.len() > best.len() {
                best = found;
            }
            if best.len() >= needed {
                break;
            }
        }
        best
    }

    /// The consensus search of `acquire_scan_x_px` (see its docs): every stored patch not
    /// in `found` is correlated over the window around its predicted position; the
    /// displacement (match − prediction) on which most features agree — the best matches
    /// at `acquire_consensus_min_ncc` or better, and the features already `found` — is
    /// taken as the start's image motion, and each feature whose best match near that
    /// displacement correlates at `acquire_consensus_min_ncc` or better is accepted
    /// there, refined by the gain/bias tracker. Returns `found` plus the accepted ones.
    fn find_by_consensus(&self, pyramid: &Pyramid, found: &[Active]) -> Vec<Active> {
        let (rx, ry) = (
            i64::from(self.config.acquire_scan_x_px),
            i64::from(self.config.acquire_scan_y_px),
        );
        if rx == 0 {
            return found.to_vec();
        }
        let image = pyramid.level(0);
        let sums = WindowSums::new(image);
        let min_ncc = self.config.acquire_consensus_min_ncc;
        let tol = self.config.acquire_consensus_tolerance_px;
        let mut is_found = vec![false; self.patches.len()];
        // (displacement x, y) of each vote.
        let mut votes: Vec<(f32, f32)> = Vec::new();
        for a in found {
            is_found[a.index] = true;
            let g = self.last_known[a.index];
            votes.push((a.current.x - g.x, a.current.y - g.y));
        }
        let scans: Vec<Option<Scan>> = self
            .patches
            .iter()
            .enumerate()
            .map(|(index, patch)| {
                (!is_found[index]).then(|| {
                    Scan::new(patch.level(0), image, &sums, self.last_known[index], rx, ry)
                })
            })
            .collect();
        for (index, scan) in scans.iter().enumerate() {
            let Some(scan) = scan else { continue };
            if let Some((p, score)) = scan.best_within(scan.guess, rx as f32, ry as f32)
                && score >= min_ncc
            {
                let g = self.last_known[index];
                votes.push((p.x - g.x, p.y - g.y));
            }
        }
        // The displacement with the most votes within the tolerance of it.
        let agreeing = |d: (f32, f32)| -> Vec<(f32, f32)> {
            votes
                .iter()
                .copied()
                .filter(|v| (v.0 - d.0).abs() <= tol && (v.1 - d.1).abs() <= tol)
                .collect()
        };
        let Some(support) = votes
            .iter()
            .map(|&d| agreeing(d))
            .max_by_key(|s| s.len())
            .filter(|s| s.len() >= MIN_CONSENSUS_VOTES)
        else {
            return found.to_vec();
        };
        let (mut sx, mut sy): (Vec<f32>, Vec<f32>) = support.into_iter().unzip();
        let consensus = Point::new(median(&mut sx), median(&mut sy));
        let half = (self.route.settings.patch_size / 2) as f32;
        let center = [Point::new(half, half)];
        let klt = self.acquire_klt();
        let mut all = found.to_vec();
        for (index, scan) in scans.iter().enumerate() {
            let Some(scan) = scan else { continue };
            let g = self.last_known[index];
            let expected = Point::new(g.x + consensus.x, g.y + consensus.y);
            let Some((peak, score)) = scan.best_within(expected, tol, tol) else {
                continue;
            };
            if score < min_ncc {
                continue;
            }
            // Subpixel position: the gain/bias tracker from the correlation peak, kept
            // only if it stays on the peak (on noisy texture the 7×7 window may wander).
            let track = track_features(
                &klt,
                &self.patches[index],
                pyramid,
                &center,
                Some(std::slice::from_ref(&peak)),
            );
            let current = match track.first() {
                Some(t) if t.status.is_tracked() && t.point.distance(peak) <= 1.0 => t.point,
                _ => peak,
            };
            all.push(Active {
                index,
                current,
                previous_sq_err: None,
            });
        }
        all.sort_by_key(|a| a.index);
        all
    }

    /// Finds the segment's stored features in `frames[0]` and tracks them through the
    /// rest of `frames` (the last is the current frame).
    fn acquire_at_segment_start(&mut self, frames: &[&Pyramid], time_s: f64) {
        let stored = self.patches.len();
        let needed = self.acquire_threshold(stored);
        let mut best = self.find_at_start(frames[0], needed);
        for pair in frames.windows(2) {
            let points: Vec<Point> = best.iter().map(|a| a.current).collect();
            let tracks = track_features(&self.config.klt, pair[0], pair[1], &points, None);
            best = best
                .into_iter()
                .zip(tracks)
                .filter(|(_, t)| t.status.is_tracked())
                .map(|(mut a, t)| {
                    a.current = t.point;
                    a
                })
                .collect();
        }
        if best.len() >= needed {
            self.activate(best);
            self.needs_acquire = false;
        } else {
            // Not enough of the segment in view: stand still and keep looking.
            self.count_before_loss = stored;
            self.stop(time_s);
        }
    }

    fn acquire_threshold(&self, stored: usize) -> usize {
        let by_fraction = (self.config.acquire_fraction * stored as f32).ceil() as usize;
        by_fraction.max(self.config.min_features.min(stored)).max(1)
    }

    fn activate(&mut self, found: Vec<Active>) {
        for a in &found {
            self.last_known[a.index] = a.current;
        }
        self.active = found;
        self.rises = 0;
        self.recent_counts.clear();
        self.recent_counts.push_back(self.active.len());
        self.stopped_since_s = None;
        self.state = ReplayState::Driving;
    }

    fn stop(&mut self, time_s: f64) {
        if self.state != ReplayState::OccludedStopped {
            if self.state == ReplayState::Driving && !self.needs_acquire {
                self.count_before_loss = self.recent_counts.iter().copied().max().unwrap_or(0);
            }
            self.state = ReplayState::OccludedStopped;
            self.stopped_since_s = Some(time_s);
        }
        self.active.clear();
    }

    fn reacquire(&mut self, pyramid: &Pyramid, time_s: f64) {
        let stored = self.patches.len();
        let (found, needed) = if self.needs_acquire {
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
            self.needs_acquire = false;
            return;
        }
        let since = self.stopped_since_s.unwrap_or(time_s);
        if time_s - since > self.config.lost_timeout_s {
            self.state = ReplayState::Lost;
            self.active.clear();
        }
    }

    /// Tracks the active features into the new frame and updates the rise count.
    fn track(&mut self, pyramid: &Pyramid, frame_index: u64, time_s: f64) {
        let Some(previous) = self.history.back() else {
            return;
        };
        let points: Vec<Point> = self.active.iter().map(|a| a.current).collect();
        let mut tracks = track_features(&self.config.klt, previous, pyramid, &points, None);
        self.drop_slipped(&points, &mut tracks);
        let seg = &self.route.segments[self.segment];
        // The heading part of the error: a turn shifts every feature sideways by about
        // the same amount, approaching the milestone spreads them (see module docs).
        let mut errors: Vec<f32> = self
            .active
            .iter()
            .zip(&tracks)
            .filter(|(_, t)| t.status.is_tracked())
            .map(|(a, t)| t.point.x - seg.features[a.index].milestone.x)
            .collect();
        let shift = median(&mut errors);
        // Each feature's change of squared error since the previous frame.
        let mut changes: Vec<f32> = Vec::with_capacity(self.active.len());
        let mut kept = Vec::with_capacity(self.active.len());
        for (mut a, t) in self.active.iter().copied().zip(tracks) {
            if !t.status.is_tracked() {
                continue;
            }
            a.current = t.point;
            let err = t.point.x - seg.features[a.index].milestone.x - shift;
            let sq = err * err;
            if let Some(prev) = a.previous_sq_err {
                changes.push(sq - prev);
            }
            a.previous_sq_err = Some(sq);
            self.last_known[a.index] = a.current;
            kept.push(a);
        }
        let mean_sq = if kept.is_empty() {
            0.0
        } else {
            kept.iter()
                .filter_map(|a| a.previous_sq_err)
                .map(f64::from)
                .sum::<f64>()
                / kept.len() as f64
        };
        self.active = kept;
        let level = match self.level {
            None => {
                self.level_min = mean_sq;
                self.level_peak = mean_sq;
                self.level_fall = 0.0;
                self.min_frame = frame_index;
                self.min_time_s = time_s;
                self.at_min = self.active.iter().map(|a| (a.index, a.current)).collect();
                mean_sq
            }
            Some(level) => {
                let change = if changes.is_empty() {
                    0.0
                } else {
                    changes.iter().map(|&c| f64::from(c)).sum::<f64>() / changes.len() as f64
                };
                self.level_changes.push_back(change);
                while self.level_changes.len() > LEVEL_NOISE_WINDOW {
                    self.level_changes.pop_front();
                }
                level + change
            }
        };
        self.level = Some(level);
        self.level_peak = self.level_peak.max(level);
        if level <= self.level_min {
            self.level_min = level;
            self.level_fall = self.level_peak - level;
            self.min_frame = frame_index;
            self.min_time_s = time_s;
            self.at_min.clear();
            self.at_min
                .extend(self.active.iter().map(|a| (a.index, a.current)));
        }
        self.margin = (RISE_FRACTION_OF_FALL * self.level_fall)
            .max(NOISE_FACTOR * change_noise(&self.level_changes));
        self.rises = (frame_index - self.min_frame) as usize;
        self.risen_by_margin = level - self.level_min > self.margin;
        self.recent_counts.push_back(self.active.len());
        while self.recent_counts.len() > self.config.loss_window_frames.max(1) + 1 {
            self.recent_counts.pop_front();
        }
    }

    /// Marks as lost the tracks whose displacement from `points` departs from the median
    /// displacement by more than `max_motion_deviation_px` (see its docs).
    fn drop_slipped(&self, points: &[Point], tracks: &mut [Track]) {
        let limit = self.config.max_motion_deviation_px;
        if limit <= 0.0 {
            return;
        }
        let moved = |p: &Point, t: &Track| Point::new(t.point.x - p.x, t.point.y - p.y);
        let (mut dx, mut dy): (Vec<f32>, Vec<f32>) = points
            .iter()
            .zip(tracks.iter())
            .filter(|(_, t)| t.status.is_tracked())
            .map(|(p, t)| {
                let d = moved(p, t);
                (d.x, d.y)
            })
            .unzip();
        // With fewer than three there is no majority to tell the slipped one by.
        if dx.len() < 3 {
            return;
        }
        let typical = Point::new(median(&mut dx), median(&mut dy));
        for (p, t) in points.iter().zip(tracks.iter_mut()) {
            if t.status.is_tracked() && moved(p, t).distance(typical) > limit {
                t.status = TrackStatus::Lost(LostReason::Inconsistent);
            }
        }
    }

    fn occlusion_detected(&self) -> bool {
        let now = self.active.len();
        if now < self.config.min_features.min(self.patches.len()).max(1) {
            return true;
        }
        let most = self.recent_counts.iter().copied().max().unwrap_or(now);
        most > 0 && (most - now) as f32 >= self.config.sudden_loss_fraction * most as f32
    }

    /// The median offset (current − milestone) of the features of the segment just
    /// completed in the frame of its minimum — the frame the next segment is acquired in.
    fn carry_offset(&mut self) {
        let seg = &self.route.segments[self.segment];
        let mut dx: Vec<f32> = Vec::with_capacity(self.at_min.len());
        let mut dy: Vec<f32> = Vec::with_capacity(self.at_min.len());
        for &(index, current) in &self.at_min {
            let m = seg.features[index].milestone;
            dx.push(current.x - m.x);
            dy.push(current.y - m.y);
        }
        self.offset = Point::new(median(&mut dx), median(&mut dy));
        self.carried = self
            .at_min
            .iter()
            .map(|&(index, current)| {
                let m = seg.features[index].milestone;
                (m, Point::new(current.x - m.x, current.y - m.y))
            })
            .collect();
    }

    /// The predicted offset of a feature at `first` in the taught image: the median
    /// offset of the `acquire_neighbours` carried features nearest to it, or the median
    /// of all (see the field's docs).
    fn local_offset(&self, first: Point) -> Point {
        let k = self.config.acquire_neighbours;
        if k == 0 || self.carried.len() < k {
            return self.offset;
        }
        let mut by_distance: Vec<(f32, Point)> = self
            .carried
            .iter()
            .map(|&(m, d)| (m.distance(first), d))
            .collect();
        by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (mut dx, mut dy): (Vec<f32>, Vec<f32>) =
            by_distance[..k].iter().map(|(_, d)| (d.x, d.y)).unzip();
        Point::new(median(&mut dx), median(&mut dy))
    }

    fn decision(
        &self,
        frame_index: u64,
        time_s: f64,
        acquired: bool,
        milestone: Option<MilestoneEvent>,
    ) -> Decision {
        let seg = &self.route.segments[self.segment];
        let dz = self.config.control.dead_zone_px;
        let features: Vec<FeatureDecision> = self
            .active
            .iter()
            .map(|a| {
                let m = seg.features[a.index].milestone;
                let u_t = a.current.x - self.center_x;
                let u_d = m.x - self.center_x;
                FeatureDecision {
                    index: a.index,
                    current: a.current,
                    milestone: m,
                    u_current: u_t,
                    u_milestone: u_d,
                    vote: control::vote(u_t, u_d, dz),
                    normalized: normalized(u_t, u_d),
                }
            })
            .collect();
        let mse_px2 = (!features.is_empty()).then(|| {
            let sum: f64 = features
                .iter()
                .map(|f| f64::from(f.u_current - f.u_milestone).powi(2))
                .sum();
            (sum / features.len() as f64) as f32
        });
        let driving = self.state == ReplayState::Driving;
        let votes = if driving {
            VoteCount::tally(features.iter().map(|f| f.vote))
        } else {
            VoteCount::default()
        };
        let turn = votes.turn();
        let command = if driving {
            Command::from_turn(turn)
        } else {
            Command::Stop
        };
        let winning = match turn {
            Turn::Left => Vote::Left,
            Turn::Right => Vote::Right,
            Turn::Straight => Vote::None,
        };
        let mut violations: Vec<f32> = features
            .iter()
            .filter(|f| f.vote == winning && winning != Vote::None)
            .map(|f| violation_px(f.u_current, f.u_milestone, f.vote))
            .collect();
        let velocity = self
            .config
            .control
            .velocity(command, median(&mut violations));
        Decision {
            frame_index,
            time_s,
            segment: self.segment,
            state: self.state,
            command,
            velocity,
            turn,
            votes,
            features,
            mse_px2,
            tracked: self.active.len(),
            stored: seg.features.len(),
            acquired,
            milestone,
            level_px2: self.level,
            level_min_px2: self.level.map(|_| self.level_min),
            rise_margin_px2: self.level.map(|_| self.margin),
        }
    }
}

/// Normalized cross-correlation between a stored patch and the same-size window of
/// `image` centred on `at` (bilinear); `None` if the window leaves the image or either
/// side is flat.
fn patch_ncc(patch: &FloatImage, image: &FloatImage, at: Point) -> Option<f32> {
    let (w, h) = (patch.width(), patch.height());
    let (hx, hy) = ((w / 2) as f32, (h / 2) as f32);
    let n = (w * h) as f64;
    let (mut sp, mut si, mut spp, mut sii, mut spi) = (0.0f64, 0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for j in 0..h {
        for i in 0..w {
            let p = f64::from(patch.data()[j * w + i]);
            let v = f64::from(image.bilinear(at.x - hx + i as f32, at.y - hy + j as f32)?);
            sp += p;
            si += v;
            spp += p * p;
            sii += v * v;
            spi += p * v;
        }
    }
    let cov = spi - sp * si / n;
    let var_p = spp - sp * sp / n;
    let var_i = sii - si * si / n;
    if var_p <= 1e-6 || var_i <= 1e-6 {
        return None;
    }
    Some((cov / (var_p * var_i).sqrt()) as f32)
}

/// The consensus search accepts nothing unless at least this many features (votes)
/// agree on the displacement: with fewer there is no majority to tell a chance match by.
pub const MIN_CONSENSUS_VOTES: usize = 3;
/// Largest half-range of the consensus search, pixels (a wider one is a configuration
/// mistake: it would cost seconds per frame and span most of the image).
pub const MAX_ACQUIRE_SCAN_PX: u32 = 200;

/// Sums of an image and of its square over every rectangle, from integral images
/// (for the window statistics of [`Scan`]).
struct WindowSums {
    width: usize,
    height: usize,
    /// (width + 1) × (height + 1), row-major; entry (x, y) sums the pixels above-left.
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl WindowSums {
    fn new(image: &FloatImage) -> Self {
        let (w, h) = (image.width(), image.height());
        let stride = w + 1;
        let mut sum = vec![0.0f64; stride * (h + 1)];
        let mut sum_sq = vec![0.0f64; stride * (h + 1)];
        for y in 0..h {
            let (mut row, mut row_sq) = (0.0f64, 0.0f64);
            for x in 0..w {
                let v = f64::from(image.data()[y * w + x]);
                row += v;
                row_sq += v * v;
                sum[(y + 1) * stride + x + 1] = sum[y * stride + x + 1] + row;
                sum_sq[(y + 1) * stride + x + 1] = sum_sq[y * stride + x + 1] + row_sq;
            }
        }
        Self {
            width: w,
            height: h,
            sum,
            sum_sq,
        }
    }

    /// (Σ v, Σ v²) over the `side × side` window with top-left pixel (x0, y0), which
    /// must lie inside the image.
    fn window(&self, x0: usize, y0: usize, side: usize) -> (f64, f64) {
        let stride = self.width + 1;
        let at = |v: &[f64], x: usize, y: usize| v[y * stride + x];
        let rect = |v: &[f64]| {
            at(v, x0 + side, y0 + side) - at(v, x0, y0 + side) - at(v, x0 + side, y0)
                + at(v, x0, y0)
        };
        (rect(&self.sum), rect(&self.sum_sq))
    }
}

/// A stored patch's normalized cross-correlation with the image at every integer
/// position of a window around a predicted position.
struct Scan {
    /// The predicted position.
    guess: Point,
    /// Integer centre of the window (the rounded prediction).
    cx: i64,
    cy: i64,
    rx: i64,
    ry: i64,
    /// NCC per position, row-major over (2ry + 1) × (2rx + 1); NaN where the patch
    /// window leaves the image or is flat.
    scores: Vec<f32>,
}

impl Scan {
    fn new(
        patch: &FloatImage,
        image: &FloatImage,
        sums: &WindowSums,
        guess: Point,
        rx: i64,
        ry: i64,
    ) -> Self {
        let side = patch.width();
        let half = (side / 2) as i64;
        let n = (side * patch.height()) as f64;
        let mean_p = patch.data().iter().map(|&v| f64::from(v)).sum::<f64>() / n;
        let centred: Vec<f32> = patch.data().iter().map(|&v| v - mean_p as f32).collect();
        let var_p: f64 = centred.iter().map(|&v| f64::from(v) * f64::from(v)).sum();
        let (cx, cy) = if guess.x.is_finite() && guess.y.is_finite() {
            (guess.x.round() as i64, guess.y.round() as i64)
        } else {
            (i64::MIN / 4, i64::MIN / 4)
        };
        let cols = (2 * rx + 1) as usize;
        let mut scores = vec![f32::NAN; cols * (2 * ry + 1) as usize];
        let (w, h) = (image.width() as i64, image.height() as i64);
        let data = image.data();
        for dy in -ry..=ry {
            let y0 = cy + dy - half;
            if var_p <= 1e-6 || y0 < 0 || y0 + side as i64 > h {
                continue;
            }
            for dx in -rx..=rx {
                let x0 = cx + dx - half;
                if x0 < 0 || x0 + side as i64 > w {
                    continue;
                }
                let (x0, y0) = (x0 as usize, y0 as usize);
                let (s, ss) = sums.window(x0, y0, side);
                let var_i = ss - s * s / n;
                if var_i <= 1e-6 {
                    continue;
                }
                // Σ (p − p̄) I = Σ (p − p̄)(I − Ī): the patch side is centred.
                let mut cov = 0.0f32;
                for j in 0..patch.height() {
                    let row = &data[(y0 + j) * sums.width + x0..][..side];
                    let prow = &centred[j * side..][..side];
                    cov += row.iter().zip(prow).map(|(a, b)| a * b).sum::<f32>();
                }
                let ncc = f64::from(cov) / (var_p * var_i).sqrt();
                scores[((dy + ry) as usize) * cols + (dx + rx) as usize] = ncc as f32;
            }
        }
        debug_assert_eq!(sums.height, image.height());
        Self {
            guess,
            cx,
            cy,
            rx,
            ry,
            scores,
        }
    }

    fn score(&self, dx: i64, dy: i64) -> Option<f32> {
        if dx.abs() > self.rx || dy.abs() > self.ry {
            return None;
        }
        let cols = (2 * self.rx + 1) as usize;
        let v = self.scores[((dy + self.ry) as usize) * cols + (dx + self.rx) as usize];
        (!v.is_nan()).then_some(v)
    }

    /// The best-scoring position within ±(tx, ty) pixels of `around`, refined to
    /// subpixel by a parabola through its neighbours; with its score. `None` when there
    /// is none or it lies on the border of the scanned window.
    fn best_within(&self, around: Point, tx: f32, ty: f32) -> Option<(Point, f32)> {
        let lo_x = ((around.x - tx).ceil() as i64 - self.cx).max(-self.rx);
        let hi_x = ((around.x + tx).floor() as i64 - self.cx).min(self.rx);
        let lo_y = ((around.y - ty).ceil() as i64 - self.cy).max(-self.ry);
        let hi_y = ((around.y + ty).floor() as i64 - self.cy).min(self.ry);
        let mut best: Option<(i64, i64, f32)> = None;
        for dy in lo_y..=hi_y {
            for dx in lo_x..=hi_x {
                if let Some(v) = self.score(dx, dy)
                    && best.is_none_or(|b| v > b.2)
                {
                    best = Some((dx, dy, v));
                }
            }
        }
        let (dx, dy, v) = best?;
        // A best score on the window's border is no peak: the correlation may rise
        // further outside (a smooth shading gradient does), so it says nothing about
        // where the patch is.
        if dx.abs() == self.rx || dy.abs() == self.ry {
            return None;
        }
        let vertex = |a: Option<f32>, b: Option<f32>| match (a, b) {
            (Some(a), Some(b)) => {
                let curvature = a + b - 2.0 * v;
                if curvature < 0.0 {
                    (0.5 * (a - b) / curvature).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        };
        let sub_x = vertex(self.score(dx - 1, dy), self.score(dx + 1, dy));
        let sub_y = vertex(self.score(dx, dy - 1), self.score(dx, dy + 1));
        Some((
            Point::new((self.cx + dx) as f32 + sub_x, (self.cy + dy) as f32 + sub_y),
            v,
        ))
    }
}

/// Frame-to-frame changes of the error level needed before a milestone can be declared
/// (a noise estimate from fewer is meaningless).
pub const MIN_LEVEL_CHANGES: usize = 5;
/// Frame-to-frame changes the level's noise is estimated from.
pub const LEVEL_NOISE_WINDOW: usize = 10;
/// A rise must exceed this fraction of the level's fall from its peak to its minimum:
/// small enough that on clean data the milestone is still detected 2 frames after the
/// minimum, large enough to need a rise at all when the noise estimate is ~0.
pub const RISE_FRACTION_OF_FALL: f64 = 0.005;
/// A rise must exceed this many standard deviations of the level's frame-to-frame noise.
pub const NOISE_FACTOR: f64 = 3.0;
/// Frames kept to acquire the next segment in the frame of the MSE minimum (1 s at
/// 30 fps, 2 s at the simulator's 15 fps).
pub const MILESTONE_HISTORY_FRAMES: usize = 30;

/// The standard deviation of the noise in frame-to-frame changes, robustly: 1.4826 ×
/// the median absolute deviation of their differences, ÷ √3. Differencing the changes
/// removes the level's trend (its fall toward and rise after the minimum), which would
/// otherwise count as noise; for white noise of σ in the level, a change has σ√2 and a
/// difference of changes σ√6.
fn change_noise(changes: &VecDeque<f64>) -> f64 {
    let mut second: Vec<f32> = changes
        .iter()
        .zip(changes.iter().skip(1))
        .map(|(a, b)| (b - a) as f32)
        .collect();
    let m = median(&mut second);
    let mut dev: Vec<f32> = second.iter().map(|x| (x - m).abs()).collect();
    1.4826 * f64::from(median(&mut dev)) / 3f64.sqrt()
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
