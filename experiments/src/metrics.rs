//! Path-following metrics from ground truth (paper §V, Figs. 6 and 9): the error of a
//! replayed position is its distance to the taught path — the polyline through the
//! taught ground-truth positions — plotted against the distance travelled in replay.
//! The simulator supplies the poses; nothing here looks at what the navigator believes.

use serde::Serialize;

/// A ground-truth sample on the floor plane.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PoseSample {
    pub time_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// Height, metres (ramps).
    pub z_m: f64,
    pub yaw_deg: f64,
}

/// One replayed sample with its error.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct ErrorSample {
    pub time_s: f64,
    /// Distance travelled in replay so far, metres.
    pub distance_m: f64,
    /// Distance to the taught path, metres.
    pub error_m: f64,
}

/// The summary numbers of one replay against its taught path.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PathMetrics {
    /// Length of the taught path (ground truth), metres.
    pub taught_length_m: f64,
    /// Distance travelled in replay, metres.
    pub replayed_length_m: f64,
    /// Largest distance from the taught path, metres.
    pub max_error_m: f64,
    /// Mean distance from the taught path over distance travelled, metres.
    pub mean_error_m: f64,
    /// Distance from the taught path where the replay ended, metres.
    pub final_error_m: f64,
    /// Distance from where the replay ended to where teaching ended, metres.
    pub final_to_taught_end_m: f64,
    /// Share of the replayed distance with error below 0.2 m (0–1; the paper's "80 %").
    pub share_below_0_2_m: f64,
    /// How far along the taught path the replay got, over the taught length (0–1): the
    /// arc length of the replay's end, followed along the path from its start (see
    /// [`Polyline::follow`]), so that the end of a loop is not taken for its start.
    pub progress: f64,
}

/// Distance from `p` to segment `a`–`b`, and the parameter `t ∈ [0, 1]` of the nearest
/// point.
fn point_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> (f64, f64) {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * d[0] + (p[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let q = [a[0] + t * d[0], a[1] + t * d[1]];
    ((p[0] - q[0]).hypot(p[1] - q[1]), t)
}

/// A polyline with cumulative arc length.
pub struct Polyline {
    points: Vec<[f64; 2]>,
    arc_m: Vec<f64>,
}

impl Polyline {
    pub fn new(points: Vec<[f64; 2]>) -> Polyline {
        let mut arc_m = Vec::with_capacity(points.len());
        let mut s = 0.0;
        for (i, p) in points.iter().enumerate() {
            if i > 0 {
                s += (p[0] - points[i - 1][0]).hypot(p[1] - points[i - 1][1]);
            }
            arc_m.push(s);
        }
        Polyline { points, arc_m }
    }

    pub fn length_m(&self) -> f64 {
        self.arc_m.last().copied().unwrap_or(0.0)
    }

    /// Distance from `p` to the polyline and the arc length of the nearest point.
    pub fn nearest(&self, p: [f64; 2]) -> (f64, f64) {
        self.nearest_within(p, f64::NEG_INFINITY, f64::INFINITY)
    }

    /// The arc length along the polyline of `p`, a point that moved `step_m` since it was
    /// at `from_arc_m`: its nearest point among the pieces within [`FOLLOW_BACK_M`]
    /// behind and `step_m` + [`FOLLOW_AHEAD_M`] ahead. A path that passes near itself
    /// (a loop's end beside its start, a street driven there and back) has two nearest
    /// places; following picks the one the replay can have reached.
    pub fn follow(&self, p: [f64; 2], from_arc_m: f64, step_m: f64) -> f64 {
        let lo = from_arc_m - FOLLOW_BACK_M;
        let hi = from_arc_m + step_m + FOLLOW_AHEAD_M;
        self.nearest_within(p, lo, hi).1
    }

    /// As [`Polyline::nearest`], over the pieces that overlap arc lengths `lo_m..=hi_m`.
    fn nearest_within(&self, p: [f64; 2], lo_m: f64, hi_m: f64) -> (f64, f64) {
        match self.points.len() {
            0 => (f64::INFINITY, 0.0),
            1 => (
                (p[0] - self.points[0][0]).hypot(p[1] - self.points[0][1]),
                0.0,
            ),
            _ => {
                let mut best = (f64::INFINITY, lo_m.max(0.0).min(self.length_m()));
                for i in 0..self.points.len() - 1 {
                    if self.arc_m[i + 1] < lo_m || self.arc_m[i] > hi_m {
                        continue;
                    }
                    let (d, t) = point_segment(p, self.points[i], self.points[i + 1]);
                    if d < best.0 {
                        best = (d, self.arc_m[i] + t * (self.arc_m[i + 1] - self.arc_m[i]));
                    }
                }
                best
            }
        }
    }
}

/// How far behind its last place along the path [`Polyline::follow`] looks, metres
/// (a robot that turns back or slips).
const FOLLOW_BACK_M: f64 = 1.0;
/// How much further than it moved [`Polyline::follow`] looks ahead, metres: the replay's
/// place along the path moves faster than the robot where it cuts a bend.
const FOLLOW_AHEAD_M: f64 = 2.0;

/// Thins a trajectory to samples at least `spacing_m` apart (plus the last one), so
/// polylines stay small on long trials and standing still adds no samples.
pub fn thin(samples: &[PoseSample], spacing_m: f64) -> Vec<PoseSample> {
    let mut out: Vec<PoseSample> = Vec::new();
    for s in samples {
        match out.last() {
            Some(l) if (s.x_m - l.x_m).hypot(s.y_m - l.y_m) < spacing_m => {}
            _ => out.push(*s),
        }
    }
    if let (Some(last), Some(kept)) = (samples.last(), out.last())
        && last != kept
    {
        out.push(*last);
    }
    out
}

/// Error of every replayed sample against the taught path, and the summary.
pub fn path_metrics(
    taught: &[PoseSample],
    replayed: &[PoseSample],
) -> (PathMetrics, Vec<ErrorSample>) {
    let path = Polyline::new(taught.iter().map(|s| [s.x_m, s.y_m]).collect());
    let mut errors = Vec::with_capacity(replayed.len());
    let mut distance = 0.0;
    let mut below = 0.0;
    let mut weighted = 0.0;
    let mut prev: Option<(PoseSample, f64)> = None;
    let mut max_error: f64 = 0.0;
    // The replay's place along the path, followed from the path's start.
    let mut arc_m = 0.0;
    for s in replayed {
        let (e, _) = path.nearest([s.x_m, s.y_m]);
        if let Some((p, pe)) = prev {
            let step = (s.x_m - p.x_m).hypot(s.y_m - p.y_m);
            arc_m = path.follow([s.x_m, s.y_m], arc_m, step);
            distance += step;
            // The share below 0.2 m is over distance travelled (each step counts with
            // the mean of its two ends' errors).
            if 0.5 * (e + pe) < 0.2 {
                below += step;
            }
            weighted += step * 0.5 * (e + pe);
        }
        max_error = max_error.max(e);
        errors.push(ErrorSample {
            time_s: s.time_s,
            distance_m: distance,
            error_m: e,
        });
        if prev.is_none() {
            arc_m = path.follow([s.x_m, s.y_m], 0.0, 0.0);
        }
        prev = Some((*s, e));
    }
    let last = replayed.last();
    let final_error = last.map_or(f64::NAN, |s| path.nearest([s.x_m, s.y_m]).0);
    let final_arc = arc_m;
    let final_to_end = match (last, taught.last()) {
        (Some(a), Some(b)) => (a.x_m - b.x_m).hypot(a.y_m - b.y_m),
        _ => f64::NAN,
    };
    let metrics = PathMetrics {
        taught_length_m: path.length_m(),
        replayed_length_m: distance,
        max_error_m: max_error,
        mean_error_m: if distance > 0.0 {
            weighted / distance
        } else {
            errors.first().map_or(f64::NAN, |e| e.error_m)
        },
        final_error_m: final_error,
        final_to_taught_end_m: final_to_end,
        share_below_0_2_m: if distance > 0.0 {
            below / distance
        } else {
            0.0
        },
        progress: if path.length_m() > 0.0 {
            final_arc / path.length_m()
        } else {
            0.0
        },
    };
    (metrics, errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(y: f64, n: usize, length: f64) -> Vec<PoseSample> {
        (0..=n)
            .map(|i| PoseSample {
                time_s: i as f64,
                x_m: length * i as f64 / n as f64,
                y_m: y,
                z_m: 0.0,
                yaw_deg: 0.0,
            })
            .collect()
    }

    #[test]
    fn replay_offset_by_a_tenth_has_max_error_a_tenth() {
        let (m, errors) = path_metrics(&line(0.0, 10, 5.0), &line(0.1, 50, 5.0));
        assert!((m.max_error_m - 0.1).abs() < 1e-12, "{m:?}");
        assert!((m.final_error_m - 0.1).abs() < 1e-12);
        assert!((m.mean_error_m - 0.1).abs() < 1e-12);
        assert!((m.replayed_length_m - 5.0).abs() < 1e-12);
        assert!((m.taught_length_m - 5.0).abs() < 1e-12);
        assert_eq!(m.share_below_0_2_m, 1.0);
        assert!((m.progress - 1.0).abs() < 1e-12);
        assert!((errors.last().unwrap().distance_m - 5.0).abs() < 1e-12);
    }

    #[test]
    fn share_below_counts_distance_not_samples() {
        // Taught along y = 0; replay on y = 0 for 4 m, then 0.5 m off for the last 1 m
        // (sampled densely there), reaching the end.
        let mut replay = line(0.0, 4, 4.0);
        replay.extend((0..=10).map(|i| PoseSample {
            time_s: 10.0 + i as f64,
            x_m: 4.0 + 0.1 * i as f64,
            y_m: 0.5,
            z_m: 0.0,
            yaw_deg: 0.0,
        }));
        let (m, _) = path_metrics(&line(0.0, 5, 5.0), &replay);
        assert!((m.max_error_m - 0.5).abs() < 1e-12);
        assert!((m.final_error_m - 0.5).abs() < 1e-12);
        // 4 m below, the 0.5 m sideways jump (mean error 0.25) and the last 1 m above.
        let total = 4.0 + 0.5 + 1.0;
        assert!((m.share_below_0_2_m - 4.0 / total).abs() < 1e-9, "{m:?}");
    }

    #[test]
    fn progress_around_a_loop_is_not_mistaken_for_its_start() {
        // A closed 4 m square loop taught counter-clockwise from (0, 0): its end is its
        // start. A replay 5 cm right and 2 cm up of it ends nearer the loop's first side
        // than its last, yet went all the way round; one cut after the first side went a
        // quarter of the way.
        let corners = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]];
        let mut taught = Vec::new();
        for w in corners.windows(2) {
            for k in 0..40 {
                let t = k as f64 / 40.0;
                taught.push(PoseSample {
                    time_s: taught.len() as f64,
                    x_m: w[0][0] + t * (w[1][0] - w[0][0]),
                    y_m: w[0][1] + t * (w[1][1] - w[0][1]),
                    z_m: 0.0,
                    yaw_deg: 0.0,
                });
            }
        }
        taught.push(PoseSample {
            time_s: 160.0,
            x_m: 0.0,
            y_m: 0.0,
            z_m: 0.0,
            yaw_deg: 0.0,
        });
        let shifted: Vec<PoseSample> = taught
            .iter()
            .map(|s| PoseSample {
                x_m: s.x_m + 0.05,
                y_m: s.y_m + 0.02,
                ..*s
            })
            .collect();
        let (m, _) = path_metrics(&taught, &shifted);
        assert!(m.progress > 0.99, "progress {}", m.progress);
        let (m, _) = path_metrics(&taught, &shifted[..41]);
        assert!((m.progress - 0.25).abs() < 0.01, "progress {}", m.progress);
    }

    #[test]
    fn progress_is_how_far_along_the_taught_path_the_replay_stopped() {
        let (m, _) = path_metrics(&line(0.0, 10, 10.0), &line(0.0, 10, 2.5));
        assert!((m.progress - 0.25).abs() < 1e-12);
        assert!((m.final_to_taught_end_m - 7.5).abs() < 1e-12);
    }

    #[test]
    fn thinning_keeps_the_ends_and_drops_standing_still() {
        let mut s = line(0.0, 100, 1.0);
        s.extend(std::iter::repeat_n(*s.last().unwrap(), 20));
        let t = thin(&s, 0.1);
        assert_eq!(t.first(), s.first());
        assert_eq!(t.last().map(|p| p.x_m), Some(1.0));
        assert!(t.len() <= 12, "{}", t.len());
    }
}
