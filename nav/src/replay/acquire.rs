//! Finding a segment's stored features at its start (§IV-B).
//!
//! Stored patches are tracked from their first-image position, shifted by the image
//! offset (current − milestone) of the features of the segment just completed, taken in
//! the frame of its error minimum — where the robot was at the milestone, i.e. where the
//! next segment's first image was taught (the milestone image of one segment is the
//! first image of the next). The offset is the median of the `acquire_neighbours`
//! features nearest to the feature in the taught image ([`StartPrediction`]), so that
//! near ground features, which move more after a lateral offset, are predicted apart
//! from distant ones. A patch counts as found at `acquire_min_ncc`: the 7×7 tracking
//! window with its gain/bias model fits almost any smooth patch, the whole 25×25 patch
//! tells the right place from a wrong one. If too few are found, the consensus search
//! runs (see [`consensus`](super::consensus)); if still too few, a small set of
//! horizontal offsets is searched (a yawed start).

use super::{Active, Replayer, median};
use crate::image::{FloatImage, Pyramid};
use crate::klt::{KltConfig, Point, track_features};
use crate::route::Segment;

/// Where a segment's stored features are predicted in the frame it starts in, from the
/// features of the segment before it at its milestone.
#[derive(Clone, Debug)]
pub(super) struct StartPrediction {
    /// Image offset (current − milestone) of all of them: their median.
    offset: Point,
    /// The previous segment's features at its milestone: (milestone position in the
    /// taught image, offset current − milestone), for the local prediction of
    /// `acquire_neighbours`.
    carried: Vec<(Point, Point)>,
}

impl StartPrediction {
    /// No offset: the first segment's features are predicted where they were taught.
    pub(super) fn none() -> Self {
        Self {
            offset: Point::new(0.0, 0.0),
            carried: Vec::new(),
        }
    }

    /// Carries the offsets of `at_min` — the features of the segment `seg` just
    /// completed (index, position) in the frame of its minimum, the frame the next
    /// segment is acquired in — to the next segment's start.
    pub(super) fn carry(&mut self, seg: &Segment, at_min: &[(usize, Point)]) {
        let mut dx: Vec<f32> = Vec::with_capacity(at_min.len());
        let mut dy: Vec<f32> = Vec::with_capacity(at_min.len());
        for &(index, current) in at_min {
            let m = seg.features[index].milestone;
            dx.push(current.x - m.x);
            dy.push(current.y - m.y);
        }
        self.offset = Point::new(median(&mut dx), median(&mut dy));
        self.carried = at_min
            .iter()
            .map(|&(index, current)| {
                let m = seg.features[index].milestone;
                (m, Point::new(current.x - m.x, current.y - m.y))
            })
            .collect();
    }

    /// The predicted offset of a feature at `first` in the taught image: the median
    /// offset of the `neighbours` carried features nearest to it, or the median of all
    /// (see `ReplayConfig::acquire_neighbours`).
    pub(super) fn local_offset(&self, first: Point, neighbours: usize) -> Point {
        let k = neighbours;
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
}

impl Replayer {
    /// The tracker settings for finding stored patches again: a finer stop and more
    /// iterations than frame-to-frame tracking, since a patch starts further from home.
    pub(super) fn acquire_klt(&self) -> KltConfig {
        let mut klt = self.config.klt.clone();
        klt.min_displacement_px = klt
            .min_displacement_px
            .min(self.config.acquire_min_displacement_px);
        klt.max_iterations = klt.max_iterations.max(50);
        klt
    }

    /// Tracks each stored patch of the segment from `guesses` into the frame; returns
    /// the found ones.
    pub(super) fn find_patches(&self, pyramid: &Pyramid, guesses: &[Point]) -> Vec<Active> {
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
    pub(super) fn find_at_start(&self, pyramid: &Pyramid, needed: usize) -> Vec<Active> {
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

    /// Finds the segment's stored features in `frames[0]` and tracks them through the
    /// rest of `frames` (the last is the current frame).
    pub(super) fn acquire_at_segment_start(&mut self, frames: &[&Pyramid], time_s: f64) {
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
        } else {
            // Not enough of the segment in view: stand still and keep looking.
            self.count_before_loss = stored;
            self.stop(time_s);
        }
    }

    pub(super) fn acquire_threshold(&self, stored: usize) -> usize {
        let by_fraction = (self.config.acquire_fraction * stored as f32).ceil() as usize;
        by_fraction.max(self.config.min_features.min(stored)).max(1)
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
