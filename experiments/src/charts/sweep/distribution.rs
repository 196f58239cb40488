//! The distribution of one error per cell of a sweep.

use image::RgbImage;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{draw_empty, draw_no_runs};
use crate::charts::{
    ACCENT, ChartError, DESC_PX, GRID, HIGHLIGHT, INK, LABEL_GAP, MARGIN, SIZE, TICK_PX,
    draw_axis_descs, draw_header, draw_tick_labels, draw_x_categories, header_height,
    layout_x_categories, render, text_style, text_width, tick_labels, x_area_height, y_area_width,
};

/// The median of `values` (not empty, no NaN).
fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let mid = v.len() / 2;
    if v.len() % 2 == 1 {
        v[mid]
    } else {
        0.5 * (v[mid - 1] + v[mid])
    }
}

/// Horizontal pixel offsets for dots of radius `r` at pixel rows `ys`, so that they do
/// not overlap where `half_width` pixels each side of the centre line leave room: dot
/// by dot, bottom up, each goes to the free place nearest the centre line (or, when
/// none is free, the one farthest from the dots already placed).
fn swarm_offsets(ys: &[i32], r: i32, half_width: i32) -> Vec<i32> {
    let d = f64::from(2 * r + 1);
    let step = (r + 1).max(1);
    let steps = (half_width / step).max(0);
    let candidates: Vec<i32> = std::iter::once(0)
        .chain((1..=steps).flat_map(|k| [k * step, -k * step]))
        .collect();
    let mut order: Vec<usize> = (0..ys.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(ys[i]));
    let mut placed: Vec<(i32, i32)> = Vec::with_capacity(ys.len());
    let mut offsets = vec![0; ys.len()];
    for i in order {
        let y = ys[i];
        let clearance = |x: i32| {
            placed
                .iter()
                .map(|&(px, py)| f64::from(px - x).hypot(f64::from(py - y)))
                .fold(f64::INFINITY, f64::min)
        };
        let x = candidates
            .iter()
            .copied()
            .find(|&x| clearance(x) >= d)
            .unwrap_or_else(|| {
                candidates
                    .iter()
                    .copied()
                    .max_by(|&a, &b| clearance(a).total_cmp(&clearance(b)))
                    .unwrap_or(0)
            });
        placed.push((x, y));
        offsets[i] = x;
    }
    offsets
}

/// Distribution of one error per cell: each run a dot (side by side where dots would
/// overlap, so equal values stay visible), the median a red bar; cells along x in the
/// given order (labels rotated when long, thinned when crowded), y in `y_label`'s unit
/// from 0.
///
/// NaN and infinite errors are left out (the note under the title counts them); a cell
/// with no finite error is marked "no runs".
pub fn error_distribution_chart(
    title: &str,
    y_label: &str,
    cells: &[(String, Vec<f64>)],
) -> Result<RgbImage, ChartError> {
    let finite: Vec<Vec<f64>> = cells
        .iter()
        .map(|(_, v)| v.iter().copied().filter(|e| e.is_finite()).collect())
        .collect();
    let skipped: usize = cells.iter().map(|(_, v)| v.len()).sum::<usize>()
        - finite.iter().map(Vec::len).sum::<usize>();
    let all = finite.iter().flatten().copied();
    let max = all.clone().fold(0.0, f64::max);
    let min = all.fold(0.0, f64::min);
    let top = if max > 0.0 { max * 1.08 } else { 1.0 };
    // A little room under 0, so dots at 0 are drawn whole.
    let bottom = if min < 0.0 { min * 1.08 } else { -0.025 * top };
    let mut note =
        String::from("Dots: one run each, side by side where they would overlap. Red bar: median.");
    if skipped > 0 {
        let runs = if skipped == 1 { "run" } else { "runs" };
        note += &format!(" {skipped} {runs} without a value left out.");
    }
    render(SIZE, |root| {
        let (w, _) = root.dim_in_pixel();
        draw_header(root, w as i32, title, Some(&note))?;
        let (_, body) = root.split_vertically(header_height(true));
        let n = cells.len().max(1);
        let y_ticks: Vec<f64> = RangedCoordf64::from(bottom..top)
            .key_points(8usize)
            .into_iter()
            .filter(|&v| v >= min.min(0.0) - 1e-12)
            .collect();
        let y_text = tick_labels(&y_ticks);
        let tick = text_style(TICK_PX, INK);
        let widest = y_text.iter().max_by_key(|l| text_width(l, &tick));
        let y_area = y_area_width(widest.map_or("", String::as_str));
        let plot_w = f64::from(w) - f64::from(2 * MARGIN) - f64::from(y_area);
        let labels: Vec<String> = cells.iter().map(|(l, _)| l.clone()).collect();
        let layout = layout_x_categories(&labels, plot_w / n as f64);
        let x_area = x_area_height(layout.depth) - DESC_PX;
        let mut chart = ChartBuilder::on(&body)
            .margin(MARGIN)
            .x_label_area_size(x_area)
            .y_label_area_size(y_area)
            .build_cartesian_2d(-0.5..n as f64 - 0.5, bottom..top)?;
        let blank = |_: &f64| String::new();
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .bold_line_style(GRID)
            .light_line_style(WHITE)
            .axis_style(INK)
            .label_style(tick)
            .y_label_formatter(&blank)
            .y_labels(8)
            .draw()?;
        let plot = chart.plotting_area().get_pixel_range();
        let y_pos: Vec<(i32, String)> = y_ticks
            .iter()
            .zip(y_text)
            .map(|(&y, l)| (chart.backend_coord(&(0.0, y)).1, l))
            .collect();
        draw_tick_labels(root, &plot, &[], &y_pos)?;
        draw_axis_descs(
            root,
            &plot,
            None,
            Some((y_label, plot.0.start - y_area as i32)),
        )?;
        if cells.is_empty() {
            return draw_empty(root, plot);
        }
        let spacing = f64::from(plot.0.end - plot.0.start) / n as f64;
        let radius = (spacing * 0.12).clamp(3.0, 7.0) as i32;
        for (i, values) in finite.iter().enumerate() {
            let x = i as f64;
            if values.is_empty() {
                let (bx, by) = chart.backend_coord(&(x, 0.0_f64.max(bottom)));
                draw_no_runs(root, (bx, by - 4), spacing)?;
                continue;
            }
            let (cx, _) = chart.backend_coord(&(x, 0.0));
            let ys: Vec<i32> = values
                .iter()
                .map(|&e| chart.backend_coord(&(x, e)).1)
                .collect();
            let offsets = swarm_offsets(&ys, radius, (spacing * 0.4) as i32);
            for (&y, dx) in ys.iter().zip(offsets) {
                root.draw(&Circle::new((cx + dx, y), radius, ACCENT.mix(0.6).filled()))?;
            }
            let m = median(values);
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x - 0.34, m), (x + 0.34, m)],
                HIGHLIGHT.stroke_width(4),
            )))?;
        }
        let xs: Vec<i32> = (0..n)
            .map(|i| chart.backend_coord(&(i as f64, 0.0)).0)
            .collect();
        draw_x_categories(root, &layout, &xs, plot.1.end, LABEL_GAP)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::charts::MAX_LABEL_PX;
    use crate::charts::test_util::{assert_frame, count, dark, ticks};

    fn bluish([r, _, b]: [u8; 3]) -> bool {
        b > 150 && u32::from(b) > u32::from(r) + 40
    }

    fn reddish([r, g, b]: [u8; 3]) -> bool {
        r > 180 && g < 90 && b < 90
    }

    #[test]
    fn error_distribution_shows_runs_and_medians() {
        let cells = vec![
            ("tilt 0°".to_string(), vec![0.10, 0.20, 0.30]),
            ("tilt 5°".to_string(), vec![]),
            ("tilt 10°".to_string(), vec![f64::NAN, 0.50, f64::INFINITY]),
            ("tilt 15°".to_string(), vec![0.2, 0.2, 0.2]),
        ];
        let img =
            error_distribution_chart("Lateral error at the goal", "Error (m)", &cells).unwrap();
        assert_frame(&img);
        assert!(count(&img, (0, 0, 1200, 800), bluish) > 300);
        // Three medians, one per cell with values.
        let reds = count(&img, (0, 0, 1200, 800), reddish);
        assert!(reds > 3 * 100, "{reds}");
        // Labels under the axis.
        assert!(dark(&img, (100, 700, 1200, 800)) > 200);
    }

    #[test]
    fn error_distribution_degenerate_inputs() {
        let cases: Vec<Vec<(String, Vec<f64>)>> = vec![
            vec![],
            vec![("only".into(), vec![])],
            vec![("nan".into(), vec![f64::NAN, f64::NAN])],
            vec![("zero".into(), vec![0.0, 0.0])],
            vec![("same".into(), vec![0.4; 5])],
        ];
        for cells in cases {
            let img = error_distribution_chart("Degenerate", "Error (m)", &cells).unwrap();
            assert_frame(&img);
        }
    }

    #[test]
    fn many_cells_keep_labels_readable() {
        let cells: Vec<(String, Vec<f64>)> = (0..40)
            .map(|i| {
                (
                    format!("speed {:.1} m/s, tilt {i}°", 0.1 * f64::from(i % 5)),
                    vec![0.01 * f64::from(i); 3],
                )
            })
            .collect();
        let img = error_distribution_chart("Many cells", "Error (m)", &cells).unwrap();
        assert_frame(&img);
        assert!(dark(&img, (100, 560, 1200, 800)) > 500, "labels drawn");
        let labels: Vec<String> = cells.iter().map(|(l, _)| l.clone()).collect();
        for spacing in [25.0, 12.0, 5.0] {
            let layout = layout_x_categories(&labels, spacing);
            assert!(layout.rotated);
            assert!(layout.depth <= MAX_LABEL_PX);
            // Drawn labels are at least a line apart.
            assert!(layout.step as f64 * spacing >= TICK_PX * 1.15, "{spacing}");
        }
        let long =
            vec!["a label far too long to be drawn whole under one cell of a sweep".to_string()];
        let layout = layout_x_categories(&long, 25.0);
        assert!(layout.labels[0].ends_with('…'));
        assert!(text_width(&layout.labels[0], &text_style(TICK_PX, INK)) <= MAX_LABEL_PX);
        let short = layout_x_categories(&ticks(&["a", "b"]), 400.0);
        assert!(!short.rotated && short.step == 1);
    }

    #[test]
    fn swarm_spreads_equal_values_and_keeps_lone_dots_centred() {
        assert_eq!(swarm_offsets(&[100], 5, 40), [0]);
        assert_eq!(swarm_offsets(&[100, 20], 5, 40), [0, 0]);
        let same = swarm_offsets(&[100; 5], 5, 40);
        let mut sorted = same.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), 5, "{same:?}");
        assert!(same.iter().all(|x| x.abs() <= 40));
        // More dots than room: they stay within the cell.
        assert!(
            swarm_offsets(&[100; 50], 5, 20)
                .iter()
                .all(|x| x.abs() <= 20)
        );
    }
}
