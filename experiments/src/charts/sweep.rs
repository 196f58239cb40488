//! The figures of a parameter sweep: the success rate against one swept axis with 95 %
//! Wilson intervals ([`success_rate_chart`], here), the success rate over two axes as a
//! heatmap ([`success_heatmap`], in `heatmap.rs`) and the distribution of one error per
//! cell ([`error_distribution_chart`], in `distribution.rs`).

mod distribution;
mod heatmap;

pub use distribution::error_distribution_chart;
pub use heatmap::success_heatmap;

use image::RgbImage;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{
    ACCENT, AXIS_LABEL_PX, Area, ChartError, GRID, INK, LABEL_GAP, MARGIN, MUTED, NOTE_PX, SIZE,
    TICK_PX, draw_axis_descs, draw_header, draw_text, draw_tick_labels, draw_x_categories,
    header_height, layout_x_categories, render, text_style, text_width, tick_labels, x_area_height,
    y_area_width,
};

/// The `z` of a two-sided 95 % interval.
pub const Z_95: f64 = 1.96;

/// Share of runs that finished, with its Wilson score interval (95 %: z = 1.96).
///
/// Returns `(low, high)` in 0..=1; no runs gives `(0, 1)`, and `successes` above
/// `runs` counts as `runs`.
pub fn wilson_interval(successes: usize, runs: usize, z: f64) -> (f64, f64) {
    if runs == 0 {
        return (0.0, 1.0);
    }
    let successes = successes.min(runs);
    let n = runs as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let denom = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denom;
    let low = if successes == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let high = if successes == runs {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (low, high)
}

/// One cell of a sweep as the plots need it.
#[derive(Clone, Debug, PartialEq)]
pub struct CellPoint {
    /// The cell's name on a categorical axis.
    pub label: String,
    /// Its value on a numeric axis, if the swept parameter is a number.
    pub x: Option<f64>,
    /// Runs that finished (counted as `runs` if above it).
    pub finished: usize,
    /// Runs in the cell; 0 draws no marker, only a "no runs" note.
    pub runs: usize,
}

/// A numeric range around `xs` with a little room at both ends.
fn padded_range(xs: &[f64]) -> (f64, f64) {
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let span = hi - lo;
    let pad = if span > 0.0 {
        span * 0.06
    } else {
        (lo.abs() * 0.1).max(1.0)
    };
    (lo - pad, hi + pad)
}

/// Smallest distance between neighbouring pixel columns (the whole width when there
/// is at most one).
fn min_spacing(xs: &[i32], width: f64) -> f64 {
    let mut sorted = xs.to_vec();
    sorted.sort_unstable();
    sorted
        .windows(2)
        .map(|w| f64::from(w[1] - w[0]))
        .fold(width, f64::min)
}

/// Marks a cell without runs at pixel `(x, y)`: "no runs" when it fits in `spacing`
/// pixels, else a dash.
fn draw_no_runs(root: &Area<'_>, (x, y): (i32, i32), spacing: f64) -> Result<(), ChartError> {
    let style = text_style(NOTE_PX, MUTED).pos(Pos::new(HPos::Center, VPos::Bottom));
    let text = if f64::from(text_width("no runs", &style)) + 4.0 <= spacing {
        "no runs"
    } else {
        "–"
    };
    draw_text(root, text, (x, y), &style)
}

/// "No data" in the middle of the plot area, for charts without cells.
fn draw_empty(
    root: &Area<'_>,
    (xs, ys): (std::ops::Range<i32>, std::ops::Range<i32>),
) -> Result<(), ChartError> {
    let style = text_style(AXIS_LABEL_PX, MUTED).pos(Pos::new(HPos::Center, VPos::Center));
    draw_text(
        root,
        "no data",
        ((xs.start + xs.end) / 2, (ys.start + ys.end) / 2),
        &style,
    )
}

/// Success rate (0–100 %) against one axis, with 95 % Wilson intervals as error bars.
///
/// The x axis is numeric when every cell has a finite `x` (points joined in x order),
/// else categorical (labels evenly spaced, in the given order). `title` and `x_label`
/// (with its unit) come from the caller. Cells without runs get no marker, only a
/// "no runs" note on the axis.
pub fn success_rate_chart(
    title: &str,
    x_label: &str,
    cells: &[CellPoint],
) -> Result<RgbImage, ChartError> {
    let numeric: Option<Vec<f64>> = cells
        .iter()
        .map(|c| c.x.filter(|x| x.is_finite()))
        .collect();
    let numeric = numeric.filter(|xs| !xs.is_empty());
    render(SIZE, |root| {
        let (w, _) = root.dim_in_pixel();
        let note =
            "Dots: share of runs that finished (k/n above). Bars: 95 % Wilson score interval.";
        draw_header(root, w as i32, title, Some(note))?;
        let (_, body) = root.split_vertically(header_height(true));
        let y_area = y_area_width("100");
        let plot_w = f64::from(w) - f64::from(2 * MARGIN) - f64::from(y_area);
        let n = cells.len().max(1);
        let (x_range, xs, categories) = match &numeric {
            Some(xs) => {
                let (lo, hi) = padded_range(xs);
                (lo..hi, xs.clone(), None)
            }
            None => {
                let labels: Vec<String> = cells.iter().map(|c| c.label.clone()).collect();
                let layout = layout_x_categories(&labels, plot_w / n as f64);
                let xs = (0..cells.len()).map(|i| i as f64).collect();
                (-0.5..n as f64 - 0.5, xs, Some(layout))
            }
        };
        let depth = categories
            .as_ref()
            .map_or((TICK_PX * 1.15) as u32, |l| l.depth);
        let x_area = x_area_height(depth);
        const Y_RANGE: std::ops::Range<f64> = -4.0..112.0;
        let y_ticks: Vec<f64> = RangedCoordf64::from(Y_RANGE)
            .key_points(7usize)
            .into_iter()
            .filter(|v| (-0.01..=100.01).contains(v))
            .collect();
        let x_ticks = if categories.is_none() {
            RangedCoordf64::from(x_range.clone()).key_points(10usize)
        } else {
            Vec::new()
        };
        let mut chart = ChartBuilder::on(&body)
            .margin(MARGIN)
            .x_label_area_size(x_area)
            .y_label_area_size(y_area)
            .build_cartesian_2d(x_range, Y_RANGE)?;
        let blank = |_: &f64| String::new();
        let mut mesh = chart.configure_mesh();
        mesh.bold_line_style(GRID)
            .light_line_style(WHITE)
            .axis_style(INK)
            .label_style(text_style(TICK_PX, INK))
            .x_label_formatter(&blank)
            .y_label_formatter(&blank)
            .y_labels(7);
        if categories.is_some() {
            mesh.disable_x_mesh().x_labels(0);
        } else {
            mesh.x_labels(10);
        }
        mesh.draw()?;

        let plot = chart.plotting_area().get_pixel_range();
        let x_labels: Vec<(i32, String)> = x_ticks
            .iter()
            .zip(tick_labels(&x_ticks))
            .map(|(&x, l)| (chart.backend_coord(&(x, 0.0)).0, l))
            .collect();
        let y_labels: Vec<(i32, String)> = y_ticks
            .iter()
            .zip(tick_labels(&y_ticks))
            .map(|(&y, l)| (chart.backend_coord(&(0.0, y)).1, l))
            .collect();
        draw_tick_labels(root, &plot, &x_labels, &y_labels)?;
        draw_axis_descs(
            root,
            &plot,
            Some((x_label, plot.1.end + x_area as i32)),
            Some(("Runs finished (%)", plot.0.start - y_area as i32)),
        )?;
        if cells.is_empty() {
            return draw_empty(root, plot);
        }
        let pixel_xs: Vec<i32> = xs
            .iter()
            .map(|&x| chart.backend_coord(&(x, 0.0)).0)
            .collect();
        let spacing = min_spacing(&pixel_xs, f64::from(plot.0.end - plot.0.start));

        if numeric.is_some() {
            let mut line: Vec<(f64, f64)> = cells
                .iter()
                .zip(&xs)
                .filter(|(c, _)| c.runs > 0)
                .map(|(c, &x)| (x, 100.0 * c.finished.min(c.runs) as f64 / c.runs as f64))
                .collect();
            line.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart.draw_series(LineSeries::new(line, ACCENT.mix(0.45).stroke_width(3)))?;
        }
        let count_style = text_style(NOTE_PX, INK).pos(Pos::new(HPos::Center, VPos::Bottom));
        let whisker = (spacing * 0.3).clamp(6.0, 18.0) as u32;
        let radius = (spacing * 0.12).clamp(4.0, 8.0) as i32;
        for (cell, &x) in cells.iter().zip(&xs) {
            if cell.runs == 0 {
                let (bx, by) = chart.backend_coord(&(x, 0.0));
                draw_no_runs(root, (bx, by - 4), spacing)?;
                continue;
            }
            let finished = cell.finished.min(cell.runs);
            let rate = 100.0 * finished as f64 / cell.runs as f64;
            let (lo, hi) = wilson_interval(finished, cell.runs, Z_95);
            chart.draw_series(std::iter::once(ErrorBar::new_vertical(
                x,
                100.0 * lo,
                rate,
                100.0 * hi,
                INK.stroke_width(2),
                whisker,
            )))?;
            chart.draw_series(std::iter::once(Circle::new(
                (x, rate),
                radius,
                ACCENT.filled(),
            )))?;
            let count = format!("{finished}/{}", cell.runs);
            if f64::from(text_width(&count, &count_style)) + 4.0 <= spacing {
                let (tx, whisker_top) = chart.backend_coord(&(x, 100.0 * hi));
                let marker_top = chart.backend_coord(&(x, rate)).1 - radius;
                draw_text(
                    root,
                    &count,
                    (tx, whisker_top.min(marker_top) - 6),
                    &count_style,
                )?;
            }
        }
        if let Some(layout) = &categories {
            draw_x_categories(root, layout, &pixel_xs, plot.1.end, LABEL_GAP)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests;
