//! The replayer's knobs ([`ReplayConfig`]), what it may know of how the route was taught
//! ([`TaughtMotion`]), and the one check of them all ([`ReplayConfig::validate`]).

use serde::{Deserialize, Serialize};

use super::ReplayError;
use super::consensus::MAX_ACQUIRE_SCAN_PX;
use crate::control::{ControlConfig, Steering};
use crate::klt::KltConfig;
use crate::route::Route;

/// Replay parameters; `Default` gives the paper's values where it has them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// Dead zone, speeds and steering (§II-D; paper indoor replay: 5 px, 40 mm/s, 3°/s).
    pub control: ControlConfig,
    /// Tracking knobs; default `KltConfig::for_camera_frames()` (tuned for sensor noise).
    pub klt: KltConfig,
    /// Frames the error level must have stayed above its minimum (and risen above it by
    /// the noise margin) to mark the milestone (see the `milestone` module). Default 2.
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
    /// rightly fail the correlation test, so half of all stored features is out of reach.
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
    /// its commanded speed × time while it accelerates and on slopes, so a guard of the
    /// whole length comes late and leaves it behind the route. Default 0.8; the cost of a
    /// fraction below 1 is a later last milestone (the robot stops a little further past
    /// the end of the path).
    pub min_segment_length_fraction: f64,
    /// The forward speed the route was taught at, m/s, when it is known (the simulator
    /// knows it; a person teaching with a joystick does not). Taught time alone bounds a
    /// segment's replay from below only by its taught time: at the paper's 40 mm/s replay
    /// of a 100 mm/s teaching that is 40 % of its length, and every milestone declared that
    /// early leaves the robot further behind the route, until the next segment's stored
    /// features are no longer in view. Default None (the taught-time guard).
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
    /// approach lowers it in a frame, which the rise test would take for the milestone.
    /// 0 keeps every tracked feature. Default 6 px.
    pub max_motion_deviation_px: f32,
    /// When the predicted positions find fewer than `acquire_fraction` of the stored
    /// features, each stored patch is correlated (NCC over the whole patch, gain- and
    /// bias-free like §III-A's model) at every integer position within this many pixels
    /// horizontally of its predicted position, and the features are accepted by the
    /// consensus of their displacements (see `acquire_consensus_tolerance_px`). A start a
    /// few centimetres off the taught one moves near features by 10–40 px, past the reach
    /// of the 7×7 tracking window on fine texture. 0 turns the consensus search off.
    /// Default 40 px, which covers the near features' motion after the paper's start
    /// offsets; 0 switches the search off. A wider search also finds more chance
    /// matches, which the consensus test (below) is there to reject.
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
    /// than distant ones, so one offset for all can put half the features out of the
    /// search's reach. 0 uses the median of all. Default 5, the setting meant to go with
    /// the consensus search (`acquire_scan_x_px`).
    pub acquire_neighbours: usize,
    /// The final approach starts this long before the end of the path at the replay's
    /// speed, seconds: at the segment that begins at least `final_approach_s` ×
    /// `control.forward_speed_mps` of taught path before the end (the taught motion tells
    /// the lengths; unknown, the approach is the last segment). The last milestone is
    /// seen only once its error level has risen (so after the robot passed it), and the
    /// base then needs its latency and braking distance to stop: at the paper's outdoor
    /// 0.35 m/s that is about 0.3 m past the end of the path. Default 2 s, which covers
    /// the braking from the replay's speed at the P3-AT's 0.3 m/s².
    pub final_approach_s: f64,
    /// In the final approach the robot drives at this fraction of its replay speed (its
    /// turn rate unchanged), so that detecting the last milestone and stopping carry it
    /// this fraction as far (braking: its square). 1 turns the final approach off.
    /// Default 0.25.
    pub final_approach_speed_fraction: f64,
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
            acquire_scan_x_px: 40,
            acquire_scan_y_px: 10,
            acquire_consensus_min_ncc: 0.5,
            acquire_consensus_tolerance_px: 5.0,
            acquire_neighbours: 5,
            final_approach_s: 2.0,
            final_approach_speed_fraction: 0.25,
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

/// A configuration value that must be a finite number for which `ok` holds; `what` says
/// which, for the error.
fn finite_and<T: Copy + Into<f64> + std::fmt::Display>(
    name: &str,
    value: T,
    what: &str,
    ok: impl Fn(f64) -> bool,
) -> Result<(), ReplayError> {
    let v: f64 = value.into();
    if v.is_finite() && ok(v) {
        Ok(())
    } else {
        Err(ReplayError::Config(format!(
            "{name} must be {what}, got {value}"
        )))
    }
}

/// A configuration value that must be a finite number ≥ 0.
fn non_negative<T: Copy + Into<f64> + std::fmt::Display>(
    name: &str,
    value: T,
) -> Result<(), ReplayError> {
    finite_and(name, value, "a non-negative number", |v| v >= 0.0)
}

/// A configuration value that must be a finite number > 0 (a divisor).
fn positive(name: &str, value: f64) -> Result<(), ReplayError> {
    finite_and(name, value, "a positive number", |v| v > 0.0)
}

impl ReplayConfig {
    /// This configuration for frames that were recorded beforehand (image files, a
    /// directory played at its own frame rate): they arrive at the pace they were taken
    /// whatever the replay commands, so the final approach is off. Slowing down there
    /// would only make the milestone guard, which expects the slower progress, wait past
    /// the frames that show the last milestone.
    pub fn for_recorded_frames(self) -> Self {
        Self {
            final_approach_speed_fraction: 1.0,
            ..self
        }
    }

    /// Checks every field for replaying `route` (whose segments `taught_segments`, when
    /// given, must match); [`Replayer::new`](super::Replayer::new) calls it. The error
    /// names the first offending field.
    pub fn validate(&self, route: &Route) -> Result<(), ReplayError> {
        self.validate_settings()?;
        let taught = &self.taught_segments;
        if !taught.is_empty() && taught.len() != route.segments.len() {
            return Err(ReplayError::Config(format!(
                "taught_segments has {} entries for a route of {} segments",
                taught.len(),
                route.segments.len()
            )));
        }
        Ok(())
    }

    /// Checks every field that does not depend on the route, so that a trial can report
    /// a bad setting before it spends minutes teaching. The error names the first
    /// offending field.
    pub fn validate_settings(&self) -> Result<(), ReplayError> {
        if self.milestone_rise_frames == 0 {
            return Err(ReplayError::Config(
                "milestone_rise_frames must be at least 1".into(),
            ));
        }
        non_negative("max_motion_deviation_px", self.max_motion_deviation_px)?;
        non_negative(
            "min_segment_length_fraction",
            self.min_segment_length_fraction,
        )?;
        non_negative("min_segment_fraction", self.min_segment_fraction)?;
        non_negative("final_approach_s", self.final_approach_s)?;
        if !(self.final_approach_speed_fraction > 0.0 && self.final_approach_speed_fraction <= 1.0)
        {
            return Err(ReplayError::Config(format!(
                "final_approach_speed_fraction must lie in (0, 1], got {}",
                self.final_approach_speed_fraction
            )));
        }
        non_negative(
            "acquire_consensus_tolerance_px",
            self.acquire_consensus_tolerance_px,
        )?;
        if let Some(v) = self.taught_speed_mps
            && !(v.is_finite() && v > 0.0)
        {
            return Err(ReplayError::Config(format!(
                "taught_speed_mps must be a positive speed, got {v}"
            )));
        }
        if let Some((i, m)) = self.taught_segments.iter().enumerate().find(|(_, m)| {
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
        for (name, value) in [
            ("sudden_loss_fraction", self.sudden_loss_fraction),
            ("acquire_fraction", self.acquire_fraction),
            ("resume_fraction", self.resume_fraction),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(ReplayError::Config(format!(
                    "{name} must lie in [0, 1], got {value}"
                )));
            }
        }
        for (name, value) in [
            ("acquire_consensus_min_ncc", self.acquire_consensus_min_ncc),
            ("acquire_min_ncc", self.acquire_min_ncc),
        ] {
            if !(-1.0..=1.0).contains(&value) {
                return Err(ReplayError::Config(format!(
                    "{name} must lie in [-1, 1], got {value}"
                )));
            }
        }
        for (name, value) in [
            ("acquire_scan_x_px", self.acquire_scan_x_px),
            ("acquire_scan_y_px", self.acquire_scan_y_px),
        ] {
            if value > MAX_ACQUIRE_SCAN_PX {
                return Err(ReplayError::Config(format!(
                    "{name} must be at most {MAX_ACQUIRE_SCAN_PX} px, got {value}"
                )));
            }
        }
        if self.lost_timeout_s.is_nan() || self.lost_timeout_s < 0.0 {
            return Err(ReplayError::Config(format!(
                "lost_timeout_s must be non-negative, got {}",
                self.lost_timeout_s
            )));
        }
        // The milestone guard divides by the replay's speeds (see `min_driven_s`).
        positive("control.forward_speed_mps", self.control.forward_speed_mps)?;
        positive("control.turn_rate_dps", self.control.turn_rate_dps)?;
        non_negative("control.dead_zone_px", self.control.dead_zone_px)?;
        if let Steering::Proportional { gain_dps_per_px } = self.control.steering {
            non_negative("control.steering.gain_dps_per_px", gain_dps_per_px)?;
        }
        non_negative(
            "acquire_min_displacement_px",
            self.acquire_min_displacement_px,
        )?;
        if let Some(v) = self.acquire_search_px.iter().find(|v| !v.is_finite()) {
            return Err(ReplayError::Config(format!(
                "acquire_search_px must hold finite offsets, got {v}"
            )));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::route::RouteSettings;

    fn route() -> Route {
        Route {
            settings: RouteSettings {
                image_width: 64,
                image_height: 48,
                segment_duration_s: 0.8,
                patch_size: 25,
                max_features: 50,
            },
            segments: Vec::new(),
        }
    }

    fn error(config: ReplayConfig) -> String {
        match config.validate(&route()) {
            Err(ReplayError::Config(message)) => message,
            other => panic!("expected a configuration error, got {other:?}"),
        }
    }

    #[test]
    fn the_default_is_valid() {
        assert_eq!(ReplayConfig::default().validate(&route()), Ok(()));
    }

    #[test]
    fn a_replay_speed_that_would_divide_the_milestone_guard_by_zero_is_refused() {
        let mut config = ReplayConfig::default();
        config.control.forward_speed_mps = 0.0;
        assert!(error(config).starts_with("control.forward_speed_mps"));
        let mut config = ReplayConfig::default();
        config.control.turn_rate_dps = f64::NAN;
        assert!(error(config).starts_with("control.turn_rate_dps"));
    }

    #[test]
    fn the_first_offending_field_is_named() {
        let config = ReplayConfig {
            milestone_rise_frames: 0,
            acquire_fraction: 2.0,
            ..ReplayConfig::default()
        };
        assert_eq!(error(config), "milestone_rise_frames must be at least 1");
        let config = ReplayConfig {
            acquire_min_ncc: 1.5,
            ..ReplayConfig::default()
        };
        assert_eq!(
            error(config),
            "acquire_min_ncc must lie in [-1, 1], got 1.5"
        );
        let config = ReplayConfig {
            acquire_search_px: vec![8.0, f32::INFINITY],
            ..ReplayConfig::default()
        };
        assert!(error(config).starts_with("acquire_search_px"));
        for fraction in [0.0, 1.5, f64::NAN] {
            let config = ReplayConfig {
                final_approach_speed_fraction: fraction,
                ..ReplayConfig::default()
            };
            assert!(error(config).starts_with("final_approach_speed_fraction must lie in (0, 1]"));
        }
        let config = ReplayConfig {
            final_approach_s: -1.0,
            ..ReplayConfig::default()
        };
        assert!(error(config).starts_with("final_approach_s"));
    }
}
