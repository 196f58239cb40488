//! The paper's figures from a trial: Figs. 6 and 9 (the taught and replayed paths from
//! above), the error against distance travelled, Fig. 5 (the MSE of the feature
//! x-coordinates against the milestone vs frame, milestones marked) and Fig. 8 (the
//! normalized coordinates of eq. (1) vs frame for three segments, and their decision
//! space, Fig. 4). The data is picked here; the panels are drawn by [`crate::charts::xy`].

use image::{Rgb, RgbImage};
use qualnav::control::{self, Vote};

use crate::charts::ChartError;
use crate::charts::xy::{self, Dashed, Mark, Panel, Series, Style};
use crate::runner::{DecisionRow, TrialResult};

/// Size of each of Fig. 8's six panels, and of Fig. 5's panels, pixels.
pub const FIG8_PANEL: (u32, u32) = (640, 480);
pub const MSE_PANEL: (u32, u32) = (1200, 500);
/// Size of the top view (Figs. 6, 9) and of the error plot, pixels.
pub const TOP_VIEW: (u32, u32) = (1000, 800);
pub const ERROR_PLOT: (u32, u32) = (1200, 500);

/// Background of the vote regions: turn left, no vote, turn right (the dots' colours,
/// lighter).
pub(super) const LEFT_SHADE: Rgb<u8> = Rgb([250, 222, 222]);
pub(super) const NONE_SHADE: Rgb<u8> = Rgb([236, 236, 236]);
pub(super) const RIGHT_SHADE: Rgb<u8> = Rgb([220, 230, 250]);

/// Fig. 5's data: `(frame, MSE px²)` for every replay frame (NaN where no feature was
/// tracked) and the frames where milestones were found (the MSE minima).
pub fn mse_series(r: &TrialResult) -> (Vec<[f64; 2]>, Vec<f64>) {
    let points = r
        .decisions
        .iter()
        .map(|d| [d.frame as f64, d.mse_px2.map_or(f64::NAN, f64::from)])
        .collect();
    let milestones = r
        .decisions
        .iter()
        .filter_map(|d| d.milestone_frame.map(|f| f as f64))
        .collect();
    (points, milestones)
}

/// The top of the MSE axis: the largest value, unless a few spikes (acquisitions far
/// from the stored positions) would flatten everything else — then 1.2 × the 98th
/// percentile, and the spikes are drawn at the edge. Returns the top and whether it
/// clips.
pub(super) fn mse_axis_top(values: &[f64]) -> (f64, bool) {
    let mut v: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    if v.is_empty() {
        return (1.0, false);
    }
    v.sort_by(f64::total_cmp);
    let max = v[v.len() - 1];
    let p98 = v[((v.len() - 1) as f64 * 0.98).round() as usize];
    if max > 2.0 * p98 && p98 > 0.0 {
        (1.2 * p98, true)
    } else {
        (max.max(1e-3) * 1.05, false)
    }
}

/// Fig. 5: the MSE between the current and the milestone feature x-coordinates vs
/// frame, milestones marked; with more than eight milestones a second panel zooms in
/// on five segments in the middle of the run.
pub fn mse_figure(r: &TrialResult) -> Result<RgbImage, ChartError> {
    let (points, milestones) = mse_series(r);
    let values: Vec<f64> = points.iter().map(|p| p[1]).collect();
    let (top, clipped) = mse_axis_top(&values);
    let panel = |title: &str, pts: &[[f64; 2]], x_range: Option<[f64; 2]>| {
        xy::panel(
            &Panel {
                title,
                x_label: "Replay frame",
                y_label: "MSE (px²)",
                size: MSE_PANEL,
                x_range,
                y_range: Some([0.0, top]),
                vertical: Some(Dashed {
                    at: &milestones,
                    label: "milestone found",
                }),
                ..Panel::default()
            },
            &[Series {
                points: pts,
                colour: xy::RED,
                label: "MSE of feature x vs the milestone image",
                style: Style::Line,
            }],
        )
    };
    let clip_note = if clipped {
        format!(" (above {top:.0} px² drawn at the top)")
    } else {
        String::new()
    };
    let title = format!("{}: MSE vs frame{clip_note}", r.name);
    let whole = panel(&title, &points, None)?;
    if milestones.len() <= 8 {
        return Ok(whole);
    }
    // Five segments around the middle: from the milestone before to the one after.
    let mid = milestones.len() / 2;
    let (a, b) = (
        milestones[mid - 3],
        milestones[(mid + 2).min(milestones.len() - 1)],
    );
    let zoom: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[0] >= a && p[0] <= b)
        .collect();
    let title = format!("Zoom: frames {a:.0} to {b:.0}");
    let detail = panel(&title, &zoom, Some([a, b]))?;
    Ok(xy::tile(&[whole, detail], 1))
}

/// The segments Fig. 8 shows: three spread over the replay (at 20 %, 50 % and 80 % of
/// the segments that were driven with features for at least 3 frames), like the
/// paper's a, b and c.
pub fn fig8_segments(r: &TrialResult) -> Vec<usize> {
    let mut frames_with_features: Vec<(usize, usize)> = Vec::new();
    for d in r.decisions.iter().filter(|d| !d.features.is_empty()) {
        match frames_with_features.last_mut() {
            Some((seg, n)) if *seg == d.segment => *n += 1,
            _ => frames_with_features.push((d.segment, 1)),
        }
    }
    let mut candidates: Vec<usize> = frames_with_features
        .iter()
        .filter(|(_, n)| *n >= 3)
        .map(|(s, _)| *s)
        .collect();
    candidates.dedup();
    if candidates.len() <= 3 {
        return candidates;
    }
    let last = (candidates.len() - 1) as f64;
    let mut picked: Vec<usize> = [0.2, 0.5, 0.8]
        .iter()
        .map(|q| candidates[(q * last).round() as usize])
        .collect();
    picked.dedup();
    picked
}

/// The frame of a segment that Fig. 8's bottom panel shows: its second frame with
/// tracked features (the paper's "frame 2 of each segment"), or its first if it has
/// only one.
fn fig8_snapshot(r: &TrialResult, segment: usize) -> Option<&DecisionRow> {
    let mut rows = r
        .decisions
        .iter()
        .filter(|d| d.segment == segment && !d.features.is_empty());
    let first = rows.next();
    rows.next().or(first)
}

/// Where the robot was (replayed ground truth, x and y) at the snapshot frame of each of
/// Fig. 8's segments: the locations a, b, c marked in the top view (Fig. 6).
pub fn fig8_locations(r: &TrialResult) -> Vec<(usize, [f64; 2])> {
    fig8_segments(r)
        .into_iter()
        .filter_map(|segment| {
            let t = fig8_snapshot(r, segment)?.time_s;
            let p = r
                .replayed
                .iter()
                .min_by(|a, b| (a.time_s - t).abs().total_cmp(&(b.time_s - t).abs()))?;
            Some((segment, [p.x_m, p.y_m]))
        })
        .collect()
}

/// Background of Fig. 8's top panels: the bands of eq. (1).
fn band(_x: f64, y: f64) -> Option<Rgb<u8>> {
    Some(if y < 0.0 {
        LEFT_SHADE
    } else if y <= 1.0 {
        NONE_SHADE
    } else {
        RIGHT_SHADE
    })
}

/// Fig. 8: for three segments, the normalized coordinate y of eq. (1) of every tracked
/// feature vs frame (y < 0 votes turn left, 0..1 no turn, > 1 turn right; coloured by
/// the vote cast, which also honours the dead zone), and below each, the features of
/// the segment's second frame in the decision space of Fig. 4 (u_d across, u_t up),
/// shaded by the vote the rule gives there.
pub fn features_figure(r: &TrialResult) -> Result<RgbImage, ChartError> {
    let segments = fig8_segments(r);
    if segments.is_empty() {
        let title = format!("{}: no segment with tracked features", r.name);
        return xy::panel(
            &Panel {
                title: &title,
                size: FIG8_PANEL,
                ..Panel::default()
            },
            &[],
        );
    }
    let half_width = r
        .decisions
        .iter()
        .flat_map(|d| d.features.iter())
        .map(|f| f.u_current.abs().max(f.u_milestone.abs()))
        .filter(|u| u.is_finite())
        .fold(20.0f32, f32::max);
    let half = f64::from((half_width / 20.0).ceil() * 20.0);
    let dead_zone_px = r.dead_zone_px;
    let region = move |u_d: f64, u_t: f64| -> Option<Rgb<u8>> {
        Some(match control::vote(u_t as f32, u_d as f32, dead_zone_px) {
            Vote::Left => LEFT_SHADE,
            Vote::Right => RIGHT_SHADE,
            Vote::None => NONE_SHADE,
        })
    };
    let mut top = Vec::new();
    let mut bottom = Vec::new();
    for (k, &segment) in segments.iter().enumerate() {
        let rows: Vec<&DecisionRow> = r
            .decisions
            .iter()
            .filter(|d| d.segment == segment && !d.features.is_empty())
            .collect();
        let mut by_vote: [Vec<[f64; 2]>; 3] = Default::default();
        for d in &rows {
            for f in &d.features {
                by_vote[vote_slot(f.vote)].push([d.frame as f64, f64::from(f.normalized)]);
            }
        }
        let letter = ['a', 'b', 'c'][k.min(2)];
        let title = format!("({letter}) segment {segment}: y vs frame");
        let (f0, f1) = (
            rows.first().map_or(0.0, |d| d.frame as f64),
            rows.last().map_or(1.0, |d| d.frame as f64),
        );
        top.push(xy::panel(
            &Panel {
                title: &title,
                x_label: "Replay frame",
                y_label: "Normalized y, eq. (1)",
                size: FIG8_PANEL,
                x_range: Some([f0 - 0.5, f1 + 0.5]),
                y_range: Some([-1.5, 2.5]),
                shade: Some(&band),
                ..Panel::default()
            },
            &vote_series(&by_vote, 3),
        )?);
        let snapshot = fig8_snapshot(r, segment);
        let mut by_vote: [Vec<[f64; 2]>; 3] = Default::default();
        if let Some(d) = snapshot {
            for f in &d.features {
                by_vote[vote_slot(f.vote)].push([f64::from(f.u_milestone), f64::from(f.u_current)]);
            }
        }
        let title = format!(
            "({letter}) frame {}: decision space",
            snapshot.map_or(0, |d| d.frame)
        );
        bottom.push(xy::panel(
            &Panel {
                title: &title,
                x_label: "u_d: milestone x (px)",
                y_label: "u_t: current x (px)",
                size: FIG8_PANEL,
                x_range: Some([-half, half]),
                y_range: Some([-half, half]),
                shade: Some(&region),
                ..Panel::default()
            },
            &vote_series(&by_vote, 4),
        )?);
    }
    let columns = top.len();
    top.extend(bottom);
    Ok(xy::tile(&top, columns))
}

/// Figs. 6 and 9: the taught and the replayed ground-truth paths seen from above, with
/// the locations of Fig. 8's segments (a, b, c) where the replay drove them.
pub fn top_view_figure(r: &TrialResult) -> Result<RgbImage, ChartError> {
    let teach: Vec<[f64; 2]> = r.taught.iter().map(|p| [p.x_m, p.y_m]).collect();
    let replay: Vec<[f64; 2]> = r.replayed.iter().map(|p| [p.x_m, p.y_m]).collect();
    let title = format!("{}: top view", r.name);
    let locations = fig8_locations(r);
    let letters: Vec<String> = locations
        .iter()
        .zip(["a", "b", "c"])
        .map(|((segment, _), l)| format!("{l} (segment {segment})"))
        .collect();
    let marks: Vec<Mark> = locations
        .iter()
        .zip(&letters)
        .map(|((_, at), text)| Mark {
            at: *at,
            text,
            colour: xy::GREEN,
        })
        .collect();
    xy::panel(
        &Panel {
            title: &title,
            x_label: "x (m)",
            y_label: "y (m)",
            size: TOP_VIEW,
            equal_aspect: true,
            marks: &marks,
            ..Panel::default()
        },
        &[
            Series {
                points: &teach,
                colour: xy::BLUE,
                label: "taught path",
                style: Style::Line,
            },
            Series {
                points: &replay,
                colour: xy::RED,
                label: "replayed path",
                style: Style::Line,
            },
        ],
    )
}

/// The error plot: distance from the replayed to the taught path vs distance
/// travelled, with the paper's 0.2 m mark.
pub fn error_figure(r: &TrialResult) -> Result<RgbImage, ChartError> {
    let err: Vec<[f64; 2]> = r.errors.iter().map(|e| [e.distance_m, e.error_m]).collect();
    let title = format!("{}: error vs distance", r.name);
    xy::panel(
        &Panel {
            title: &title,
            x_label: "Distance travelled (m)",
            y_label: "Error (m)",
            size: ERROR_PLOT,
            horizontal: Some(Dashed {
                at: &[0.2],
                label: "0.2 m",
            }),
            ..Panel::default()
        },
        &[Series {
            points: &err,
            colour: xy::RED,
            label: "distance to the taught path",
            style: Style::Line,
        }],
    )
}

fn vote_slot(v: Vote) -> usize {
    match v {
        Vote::Left => 0,
        Vote::None => 1,
        Vote::Right => 2,
    }
}

fn vote_series(by_vote: &[Vec<[f64; 2]>; 3], radius: u32) -> [Series<'_>; 3] {
    let labels = ["turn left", "no vote", "turn right"];
    let colours = [xy::RED, xy::GRAY, xy::BLUE];
    std::array::from_fn(|i| Series {
        points: &by_vote[i],
        colour: colours[i],
        label: labels[i],
        style: Style::Dots(radius),
    })
}
