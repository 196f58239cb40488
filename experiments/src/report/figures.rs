//! The paper's figures from a trial's replay: Fig. 5 (the MSE of the feature
//! x-coordinates against the milestone vs frame, milestones marked) and Fig. 8 (the
//! normalized coordinates of eq. (1) vs frame for three segments, and their decision
//! space, Fig. 4).

use image::{Rgb, RgbImage};
use qualnav::control::{self, Vote};

use crate::plot::{self, Plot, Series, Style};
use crate::runner::{DecisionRow, TrialResult};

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
pub fn mse_figure(r: &TrialResult) -> RgbImage {
    let (points, milestones) = mse_series(r);
    let values: Vec<f64> = points.iter().map(|p| p[1]).collect();
    let (top, clipped) = mse_axis_top(&values);
    let panel = |title: &str, pts: &[[f64; 2]], x_range: Option<[f64; 2]>| {
        plot::render(
            &Plot {
                title,
                x_label: "REPLAY FRAME",
                y_label: "MSE (PX2)",
                x_range,
                y_range: Some([0.0, top]),
                vertical_lines_x: &milestones,
                width: 1000,
                height: 400,
                ..Plot::default()
            },
            &[Series {
                points: pts,
                color: plot::RED,
                label: "MSE OF X VS MILESTONE",
                style: Style::Line,
            }],
        )
    };
    let clip_note = if clipped {
        format!(", ABOVE {top:.0} CLIPPED")
    } else {
        String::new()
    };
    let title = format!("{} MSE VS FRAME, DASHED: MILESTONES{clip_note}", r.name);
    let whole = panel(&title, &points, None);
    if milestones.len() <= 8 {
        return whole;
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
    let title = format!("ZOOM: FRAMES {a:.0} TO {b:.0}");
    let detail = panel(&title, &zoom, Some([a, b]));
    plot::tile(&[whole, detail], 1)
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
        Rgb([250, 222, 222])
    } else if y <= 1.0 {
        Rgb([236, 236, 236])
    } else {
        Rgb([220, 230, 250])
    })
}

fn vote_color(v: Vote) -> Rgb<u8> {
    match v {
        Vote::Left => plot::RED,
        Vote::Right => plot::BLUE,
        Vote::None => plot::GRAY,
    }
}

/// Fig. 8: for three segments, the normalized coordinate y of eq. (1) of every tracked
/// feature vs frame (y < 0 votes turn left, 0..1 no turn, > 1 turn right; coloured by
/// the vote cast, which also honours the dead zone), and below each, the features of
/// the segment's second frame in the decision space of Fig. 4 (u_d across, u_t up),
/// shaded by the vote the rule gives there.
pub fn features_figure(r: &TrialResult) -> RgbImage {
    let segments = fig8_segments(r);
    if segments.is_empty() {
        let title = format!("{} NO SEGMENT WITH TRACKED FEATURES", r.name);
        return plot::render(
            &Plot {
                title: &title,
                width: 480,
                height: 360,
                ..Plot::default()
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
            Vote::Left => Rgb([250, 222, 222]),
            Vote::Right => Rgb([220, 230, 250]),
            Vote::None => Rgb([236, 236, 236]),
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
        let letter = ['A', 'B', 'C'][k.min(2)];
        let title = format!("({letter}) SEGMENT {segment}: Y VS FRAME");
        let series = vote_series(&by_vote, 2.5);
        let (f0, f1) = (
            rows.first().map_or(0.0, |d| d.frame as f64),
            rows.last().map_or(1.0, |d| d.frame as f64),
        );
        top.push(plot::render(
            &Plot {
                title: &title,
                x_label: "REPLAY FRAME",
                y_label: "NORMALIZED Y",
                x_range: Some([f0 - 0.5, f1 + 0.5]),
                y_range: Some([-1.5, 2.5]),
                shade: Some(&band),
                width: 480,
                height: 360,
                ..Plot::default()
            },
            &series,
        ));
        let snapshot = fig8_snapshot(r, segment);
        let mut by_vote: [Vec<[f64; 2]>; 3] = Default::default();
        if let Some(d) = snapshot {
            for f in &d.features {
                by_vote[vote_slot(f.vote)].push([f64::from(f.u_milestone), f64::from(f.u_current)]);
            }
        }
        let title = format!(
            "({letter}) FRAME {}: UT VS UD (PX)",
            snapshot.map_or(0, |d| d.frame)
        );
        bottom.push(plot::render(
            &Plot {
                title: &title,
                x_label: "UD: MILESTONE X (PX)",
                y_label: "UT (PX)",
                x_range: Some([-half, half]),
                y_range: Some([-half, half]),
                shade: Some(&region),
                width: 480,
                height: 360,
                ..Plot::default()
            },
            &vote_series(&by_vote, 3.0),
        ));
    }
    let columns = top.len();
    top.extend(bottom);
    plot::tile(&top, columns)
}

fn vote_slot(v: Vote) -> usize {
    match v {
        Vote::Left => 0,
        Vote::None => 1,
        Vote::Right => 2,
    }
}

fn vote_series(by_vote: &[Vec<[f64; 2]>; 3], radius: f64) -> [Series<'_>; 3] {
    let labels = ["LEFT", "NONE", "RIGHT"];
    let votes = [Vote::Left, Vote::None, Vote::Right];
    std::array::from_fn(|i| Series {
        points: &by_vote[i],
        color: vote_color(votes[i]),
        label: labels[i],
        style: Style::Dots(radius),
    })
}
