//! Frame-to-frame tracking of the segment's features while driving (§III): the test for
//! features that slipped to a wrong place, the heading-free error fed to the milestone
//! detector, and the sudden-loss test of §III-B.

use super::{Replayer, median};
use crate::image::Pyramid;
use crate::klt::{LostReason, Point, Track, TrackStatus, track_features};

impl Replayer {
    /// Tracks the active features into the new frame and updates the milestone state.
    pub(super) fn track(&mut self, pyramid: &Pyramid, frame_index: u64, time_s: f64) {
        let Some(previous) = self.history.back() else {
            return;
        };
        let points: Vec<Point> = self.active.iter().map(|a| a.current).collect();
        let mut tracks = track_features(&self.config.klt, previous, pyramid, &points, None);
        self.drop_slipped(&points, &mut tracks);
        let seg = &self.route.segments[self.segment];
        // The heading part of the error: a turn shifts every feature sideways by about
        // the same amount, approaching the milestone spreads them (see `milestone.rs`).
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
        self.milestone.update(
            mean_sq,
            &changes,
            frame_index,
            time_s,
            self.active.iter().map(|a| (a.index, a.current)),
        );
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

    /// Too few features left, or too many lost within `loss_window_frames` frames: an
    /// occlusion (§III-B).
    pub(super) fn occlusion_detected(&self) -> bool {
        let now = self.active.len();
        if now < self.config.min_features.min(self.patches.len()).max(1) {
            return true;
        }
        let most = self.recent_counts.iter().copied().max().unwrap_or(now);
        most > 0 && (most - now) as f32 >= self.config.sudden_loss_fraction * most as f32
    }
}
