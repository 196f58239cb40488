//! Milestone detection (§IV-B, Fig. 5): when the robot has reached the milestone image
//! of the segment it follows.
//!
//! The error of the x-coordinates against the milestone falls while the robot
//! approaches the milestone and rises after it; the milestone is where it starts to
//! rise. Taken literally ("the MSE rose on 2 frames") this fires early when the replay
//! is slower than the teaching — as the paper's always is (100 → 40 mm/s indoors): per
//! frame the error then changes 2.5× less than when taught, and the changes caused by
//! the bang-bang steering and by noise dominate it. So, with no absolute threshold (the
//! paper found none that works everywhere):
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
//!   duration ([`guard`]): the replay is slower than the teaching (§V), so an
//!   earlier rise is noise. Each early milestone leaves the robot a little further short
//!   of the next segment's first image, never past it, until that segment's features can
//!   no longer be found.
//! - The minimum's frame is where the milestone was: the next segment is acquired there
//!   (the last [`MILESTONE_HISTORY_FRAMES`] frames are kept) and tracked forward.

use std::collections::VecDeque;

use super::{ReplayConfig, median};
use crate::klt::Point;
use crate::route::Route;

/// Frame-to-frame changes of the error level needed before a milestone can be declared
/// (a noise estimate from fewer is meaningless).
pub(crate) const MIN_LEVEL_CHANGES: usize = 5;
/// Frame-to-frame changes the level's noise is estimated from.
pub(crate) const LEVEL_NOISE_WINDOW: usize = 10;
/// A rise must exceed this fraction of the level's fall from its peak to its minimum:
/// small enough that on clean data the milestone is still detected 2 frames after the
/// minimum, large enough to need a rise at all when the noise estimate is ~0.
pub(crate) const RISE_FRACTION_OF_FALL: f64 = 0.005;
/// A rise must exceed this many standard deviations of the level's frame-to-frame noise.
pub(crate) const NOISE_FACTOR: f64 = 3.0;
/// Frames kept to acquire the next segment in the frame of the MSE minimum (1 s at
/// 30 fps, 2 s at the simulator's 15 fps).
pub(crate) const MILESTONE_HISTORY_FRAMES: usize = 30;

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

/// The milestone state of the segment being followed: its error level, the level's
/// minimum, peak and noise, and how long the robot has driven in the segment.
#[derive(Clone, Debug, Default)]
pub(super) struct MilestoneDetector {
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
    /// Positions of the tracked features (index, position) in the frame of the level's
    /// minimum.
    at_min: Vec<(usize, Point)>,
    /// How far the robot has driven in this segment, as seconds at the replay's full
    /// speed (the final approach counts at its reduced speed); the segment is entered
    /// at the previous milestone's minimum frame.
    segment_driven_s: f64,
    /// Time the robot has been commanded to move in this segment, seconds (it turns at
    /// the full turn rate in the final approach too).
    segment_moving_s: f64,
    /// The last step's forward speed as a fraction of the replay's (0: stopped), so the
    /// time to this frame was driven at it.
    speed_fraction: f64,
    /// Recent frame-to-frame changes of the level, for its noise.
    level_changes: VecDeque<f64>,
    /// The rise above `level_min` that marks the milestone (last computed).
    margin: f64,
    risen_by_margin: bool,
}

impl MilestoneDetector {
    /// A new segment: no level yet, nothing driven in it.
    pub(super) fn enter_segment(&mut self) {
        self.segment_driven_s = 0.0;
        self.segment_moving_s = 0.0;
        self.rises = 0;
        self.level = None;
        self.level_changes.clear();
        self.risen_by_margin = false;
    }

    /// The features were (re-)acquired: the rise count starts again.
    pub(super) fn restart_rises(&mut self) {
        self.rises = 0;
    }

    /// The forward speed the last step commanded, as a fraction of the replay's speed
    /// (0 for a stop).
    pub(super) fn set_speed_fraction(&mut self, fraction: f64) {
        self.speed_fraction = fraction;
    }

    /// `dt_s` seconds passed since the last frame: driven at the last commanded speed.
    pub(super) fn advance(&mut self, dt_s: f64) {
        if self.speed_fraction > 0.0 {
            self.segment_driven_s += dt_s * self.speed_fraction;
            self.segment_moving_s += dt_s;
        }
    }

    /// The segment was entered `moving_s` seconds ago (at the previous minimum), driven
    /// at the last commanded speed since.
    pub(super) fn set_driven_since_entry(&mut self, moving_s: f64) {
        self.segment_moving_s = moving_s;
        self.segment_driven_s = moving_s * self.speed_fraction;
    }

    /// Frame index of the level's minimum.
    pub(super) fn minimum_frame(&self) -> u64 {
        self.min_frame
    }

    /// Time of the frame of the level's minimum, seconds.
    pub(super) fn minimum_time_s(&self) -> f64 {
        self.min_time_s
    }

    /// The features (index, position) in the frame of the level's minimum.
    pub(super) fn at_minimum(&self) -> &[(usize, Point)] {
        &self.at_min
    }

    /// The level, its minimum and the rise margin, px², for the decision; `None` before
    /// the segment's first tracked frame.
    pub(super) fn report(&self) -> (Option<f64>, Option<f64>, Option<f64>) {
        (
            self.level,
            self.level.map(|_| self.level_min),
            self.level.map(|_| self.margin),
        )
    }

    /// One tracked frame: `mean_sq` is the heading-free MSE of the tracked features
    /// (which starts the level), `changes` each feature's change of squared error since
    /// the previous frame, over the features tracked in both; `tracked` the features'
    /// (index, position) in this frame.
    pub(super) fn update(
        &mut self,
        mean_sq: f64,
        changes: &[f32],
        frame_index: u64,
        time_s: f64,
        tracked: impl Iterator<Item = (usize, Point)> + Clone,
    ) {
        let level = match self.level {
            None => {
                self.level_min = mean_sq;
                self.level_peak = mean_sq;
                self.level_fall = 0.0;
                self.min_frame = frame_index;
                self.min_time_s = time_s;
                self.at_min = tracked.clone().collect();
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
            self.at_min.extend(tracked);
        }
        self.margin = (RISE_FRACTION_OF_FALL * self.level_fall)
            .max(NOISE_FACTOR * change_noise(&self.level_changes));
        self.rises = (frame_index - self.min_frame) as usize;
        self.risen_by_margin = level - self.level_min > self.margin;
    }

    /// The milestone is reached: the level has stayed above its minimum for
    /// `rise_frames` frames and risen above it by the margin, enough changes were seen
    /// to tell noise, and the robot has driven and turned for as long as `guard` asks.
    pub(super) fn reached(&self, rise_frames: usize, guard: Guard) -> bool {
        self.rises >= rise_frames
            && self.risen_by_margin
            && self.level_changes.len() >= MIN_LEVEL_CHANGES
            && self.guard_met(guard)
    }

    /// The robot has driven and turned in this segment for as long as `guard` asks.
    fn guard_met(&self, guard: Guard) -> bool {
        self.segment_driven_s + 1e-9 >= guard.drive_s
            && self.segment_moving_s + 1e-9 >= guard.turn_s
    }
}

/// How long the robot must have driven in a segment before its milestone can be
/// declared: `drive_s` at the replay's full forward speed (time at a reduced speed
/// counts in proportion) and `turn_s` of moving at its turn rate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Guard {
    pub(super) drive_s: f64,
    pub(super) turn_s: f64,
}

/// How long the robot must have driven in `segment` before its milestone can be
/// declared (see `min_segment_fraction`, `min_segment_length_fraction` and
/// `taught_segments`).
pub(super) fn guard(config: &ReplayConfig, route: &Route, segment: usize) -> Guard {
    let replay_mps = config.control.forward_speed_mps;
    if let Some(m) = config.taught_segments.get(segment) {
        // Whichever takes longer at the replay's speeds: driving the segment's length
        // or turning its angle. A segment taught turning in place has no length, and
        // a turn moves every feature alike, so the heading-free error cannot mark its
        // milestone: the guard must then cover the whole turn at the replay's turn
        // rate, or each such milestone comes a little before the turn is done and the
        // robot falls behind the route's heading.
        return Guard {
            drive_s: config.min_segment_length_fraction * m.length_m / replay_mps,
            turn_s: m.turn_deg / config.control.turn_rate_dps,
        };
    }
    let drive_s = match config.taught_speed_mps {
        Some(taught_mps) => {
            let seg = &route.segments[segment];
            let taught_s = seg.milestone_time_s - seg.first_time_s;
            config.min_segment_length_fraction * taught_s * taught_mps / replay_mps
        }
        None => config.min_segment_fraction * route.settings.segment_duration_s,
    };
    Guard {
        drive_s,
        turn_s: 0.0,
    }
}

/// The taught length of the path from the start of each segment to the end of the
/// route, metres, when the taught motion is known (`taught_segments`, else taught time
/// × `taught_speed_mps`); `None` when it is not.
pub(super) fn remaining_lengths_m(config: &ReplayConfig, route: &Route) -> Option<Vec<f64>> {
    let lengths: Vec<f64> = if !config.taught_segments.is_empty() {
        config.taught_segments.iter().map(|m| m.length_m).collect()
    } else {
        let taught_mps = config.taught_speed_mps?;
        route
            .segments
            .iter()
            .map(|s| (s.milestone_time_s - s.first_time_s) * taught_mps)
            .collect()
    };
    let mut remaining = vec![0.0; lengths.len()];
    let mut sum = 0.0;
    for (r, l) in remaining.iter_mut().zip(&lengths).rev() {
        sum += l;
        *r = sum;
    }
    Some(remaining)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds a level that starts at 100, falls by `fall` a frame for `down` frames, then
    /// rises by `rise` a frame; returns the frame indices at which the milestone is
    /// reached (the robot always moving, no driving guard).
    fn reached_frames(down: u64, fall: f32, rise: f32, frames: u64) -> Vec<u64> {
        let mut detector = MilestoneDetector::default();
        detector.enter_segment();
        let mut reached = Vec::new();
        for frame in 0..frames {
            let change = match frame {
                0 => None,
                f if f <= down => Some(-fall),
                _ => Some(rise),
            };
            let changes: Vec<f32> = change.into_iter().collect();
            let tracked = [(0, Point::new(frame as f32, 0.0))];
            detector.update(
                100.0,
                &changes,
                frame,
                frame as f64 / 30.0,
                tracked.into_iter(),
            );
            if detector.reached(2, Guard::default()) {
                reached.push(frame);
            }
        }
        reached
    }

    #[test]
    fn on_clean_data_the_milestone_is_two_frames_after_the_minimum() {
        let reached = reached_frames(8, 10.0, 5.0, 12);
        assert_eq!(reached.first(), Some(&10));
    }

    #[test]
    fn a_level_that_keeps_falling_marks_no_milestone() {
        assert!(reached_frames(40, 1.0, 0.0, 40).is_empty());
    }

    #[test]
    fn the_minimum_frame_holds_the_features_where_the_milestone_was() {
        let mut detector = MilestoneDetector::default();
        for (frame, change) in [(0u64, 0.0f32), (1, -1.0), (2, -1.0), (3, 2.0)] {
            let tracked = [(7, Point::new(frame as f32, 1.0))];
            detector.update(50.0, &[change], frame, frame as f64, tracked.into_iter());
        }
        assert_eq!(detector.minimum_frame(), 2);
        assert_eq!(detector.at_minimum(), &[(7, Point::new(2.0, 1.0))]);
    }

    #[test]
    fn the_driving_guard_holds_the_milestone_back() {
        let mut detector = MilestoneDetector::default();
        detector.set_speed_fraction(1.0);
        for frame in 0..12u64 {
            let change = if frame <= 8 { -10.0 } else { 5.0 };
            detector.advance(0.1);
            let tracked = [(0, Point::new(0.0, 0.0))];
            detector.update(100.0, &[change], frame, frame as f64, tracked.into_iter());
        }
        let guard = |drive_s, turn_s| Guard { drive_s, turn_s };
        assert!(detector.reached(2, guard(1.0, 1.0)));
        assert!(!detector.reached(2, guard(1.5, 0.0)));
        assert!(!detector.reached(2, guard(0.0, 1.5)));
    }

    #[test]
    fn time_at_a_reduced_speed_counts_in_proportion_toward_the_length_guard() {
        let mut detector = MilestoneDetector::default();
        detector.set_speed_fraction(0.25);
        for _ in 0..10 {
            detector.advance(0.1);
        }
        // 1 s moving at a quarter of the speed drives what 0.25 s at full speed does,
        // and turns for the whole second.
        let guard = |drive_s, turn_s| Guard { drive_s, turn_s };
        assert!(detector.segment_driven_s < 0.26 && detector.segment_driven_s > 0.24);
        assert!(!detector.guard_met(guard(0.3, 0.0)));
        assert!(detector.guard_met(guard(0.2, 1.0)));
    }
}
