//! The success rate over two swept axes as a heatmap.

use image::RgbImage;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::draw_empty;
use crate::charts::{
    AXIS_LABEL_PX, Area, ChartError, INK, LABEL_GAP, MARGIN, MAX_LABEL_PX, NO_DATA, NOTE_PX, SIZE,
    TICK_PX, draw_axis_descs, draw_header, draw_text, draw_tick_labels, draw_x_categories,
    fit_text, header_height, layout_x_categories, render, text_colour_on, text_style, text_width,
    viridis, x_area_height, y_area_width,
};

/// Heatmap of the success rate over two axes.
///
/// `rates[y][x]` is `Some((finished, runs))` or `None` (no runs); row `y` is drawn at
/// `y_ticks[y]`, bottom to top, column `x` at `x_ticks[x]`, left to right. Each cell is
/// coloured by its rate on the viridis map (dark purple 0 % to yellow 100 %, shown in
/// a colour bar) with "k/n" written in it; cells without runs are gray.
pub fn success_heatmap(
    title: &str,
    x_label: &str,
    x_ticks: &[String],
    y_label: &str,
    y_ticks: &[String],
    rates: &[Vec<Option<(usize, usize)>>],
) -> Result<RgbImage, ChartError> {
    if rates.len() != y_ticks.len() {
        return Err(ChartError::Data(format!(
            "{} heatmap rows for {} y ticks",
            rates.len(),
            y_ticks.len()
        )));
    }
    if let Some((y, row)) = rates
        .iter()
        .enumerate()
        .find(|(_, r)| r.len() != x_ticks.len())
    {
        return Err(ChartError::Data(format!(
            "heatmap row {y} has {} cells for {} x ticks",
            row.len(),
            x_ticks.len()
        )));
    }
    const BAR_AREA: u32 = 150;
    render(SIZE, |root| {
        let (w, _) = root.dim_in_pixel();
        let note = "Share of runs that finished, k/n in each cell. Gray: no runs.";
        draw_header(root, w as i32, title, Some(note))?;
        let (_, body) = root.split_vertically(header_height(true));
        let (main, _) = body.split_horizontally(w - BAR_AREA);
        let tick = text_style(TICK_PX, INK);
        let y_labels: Vec<String> = y_ticks
            .iter()
            .map(|t| fit_text(t, &tick, MAX_LABEL_PX))
            .collect();
        let widest_y = y_labels.iter().max_by_key(|l| text_width(l, &tick));
        let y_area = y_area_width(widest_y.map_or("", String::as_str));
        let (nx, ny) = (x_ticks.len().max(1), y_ticks.len().max(1));
        let plot_w = f64::from(w - BAR_AREA) - f64::from(2 * MARGIN) - f64::from(y_area);
        let layout = layout_x_categories(x_ticks, plot_w / nx as f64);
        let x_area = x_area_height(layout.depth);
        let mut chart = ChartBuilder::on(&main)
            .margin(MARGIN)
            .x_label_area_size(x_area)
            .y_label_area_size(y_area)
            .build_cartesian_2d(0.0..nx as f64, 0.0..ny as f64)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .disable_axes()
            .x_labels(0)
            .y_labels(0)
            .axis_style(INK)
            .label_style(tick.clone())
            .draw()?;
        let plot = chart.plotting_area().get_pixel_range();
        draw_axis_descs(
            root,
            &plot,
            Some((x_label, plot.1.end + x_area as i32)),
            Some((y_label, plot.0.start - y_area as i32)),
        )?;
        if x_ticks.is_empty() || y_ticks.is_empty() {
            return draw_empty(root, plot);
        }
        let cell_w = f64::from(plot.0.end - plot.0.start) / nx as f64;
        let cell_h = f64::from(plot.1.end - plot.1.start) / ny as f64;
        for (j, row) in rates.iter().enumerate() {
            for (i, cell) in row.iter().enumerate() {
                let corners = [(i as f64, j as f64), (i as f64 + 1.0, j as f64 + 1.0)];
                let (colour, text) = match *cell {
                    Some((k, n)) if n > 0 => {
                        let k = k.min(n);
                        (viridis(k as f64 / n as f64), format!("{k}/{n}"))
                    }
                    _ => (NO_DATA, "–".to_string()),
                };
                chart.draw_series([
                    Rectangle::new(corners, colour.filled()),
                    Rectangle::new(corners, WHITE.stroke_width(2)),
                ])?;
                let mut size = (cell_h * 0.4).min(AXIS_LABEL_PX + 4.0);
                let at = |s: f64| text_style(s, text_colour_on(colour));
                let width = f64::from(text_width(&text, &at(size)));
                if width > cell_w * 0.85 {
                    size *= cell_w * 0.85 / width;
                }
                if size >= 10.0 {
                    let style = at(size).pos(Pos::new(HPos::Center, VPos::Center));
                    let centre = chart.backend_coord(&(i as f64 + 0.5, j as f64 + 0.5));
                    draw_text(root, &text, centre, &style)?;
                }
            }
        }
        let y_step = ((TICK_PX * 1.15 / cell_h).ceil() as usize).max(1);
        let y_pos: Vec<(i32, String)> = y_labels
            .iter()
            .enumerate()
            .step_by(y_step)
            .map(|(j, l)| (chart.backend_coord(&(0.0, j as f64 + 0.5)).1, l.clone()))
            .collect();
        for (y, _) in &y_pos {
            root.draw(&PathElement::new(
                vec![(plot.0.start - 5, *y), (plot.0.start, *y)],
                INK,
            ))?;
        }
        draw_tick_labels(root, &plot, &[], &y_pos)?;
        let xs: Vec<i32> = (0..nx)
            .map(|i| chart.backend_coord(&(i as f64 + 0.5, 0.0)).0)
            .collect();
        draw_x_categories(root, &layout, &xs, plot.1.end, LABEL_GAP)?;
        let any_empty = rates
            .iter()
            .flatten()
            .any(|c| !matches!(c, Some((_, n)) if *n > 0));
        draw_colour_bar(root, (w - BAR_AREA) as i32 + 10, plot.1, any_empty)
    })
}

/// The heatmap's colour bar: 0–100 % from bottom to top over the plot's rows `ys`,
/// at column `x0`, with a gray "no runs" swatch under it when `no_runs_swatch`.
fn draw_colour_bar(
    root: &Area<'_>,
    x0: i32,
    ys: std::ops::Range<i32>,
    no_runs_swatch: bool,
) -> Result<(), ChartError> {
    const BAR_W: i32 = 28;
    let height = f64::from((ys.end - ys.start).max(1));
    for y in ys.clone() {
        let t = f64::from(ys.end - 1 - y) / (height - 1.0).max(1.0);
        root.draw(&Rectangle::new(
            [(x0, y), (x0 + BAR_W, y + 1)],
            viridis(t).filled(),
        ))?;
    }
    root.draw(&Rectangle::new([(x0, ys.start), (x0 + BAR_W, ys.end)], INK))?;
    let style = text_style(TICK_PX, INK).pos(Pos::new(HPos::Left, VPos::Center));
    for pct in [0, 25, 50, 75, 100] {
        let y = ys.end - 1 - (f64::from(pct) / 100.0 * (height - 1.0)).round() as i32;
        root.draw(&PathElement::new(
            vec![(x0 + BAR_W, y), (x0 + BAR_W + 6, y)],
            INK,
        ))?;
        draw_text(root, &format!("{pct} %"), (x0 + BAR_W + 10, y), &style)?;
    }
    if no_runs_swatch {
        let top = ys.end + 24;
        root.draw(&Rectangle::new(
            [(x0, top), (x0 + BAR_W, top + 22)],
            NO_DATA.filled(),
        ))?;
        let note = text_style(NOTE_PX, INK).pos(Pos::new(HPos::Left, VPos::Center));
        draw_text(root, "no runs", (x0 + BAR_W + 10, top + 11), &note)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::charts::test_util::{
        assert_frame, assert_x_label, clusters, count, dark, is, ticks,
    };

    #[test]
    fn heatmap_colours_cells_by_rate() {
        let rates = vec![
            vec![Some((0, 3)), Some((3, 3)), None],
            vec![Some((1, 3)), Some((2, 3)), Some((0, 0))],
        ];
        let img = success_heatmap(
            "Success over speed and light",
            "Speed (m/s)",
            &ticks(&["0.2", "0.4", "0.6"]),
            "Light",
            &ticks(&["dim", "bright"]),
            &rates,
        )
        .unwrap();
        assert_frame(&img);
        assert_x_label(&img);
        let plot = (0, 0, 1040, 800);
        let zero = count(&img, plot, is(viridis(0.0)));
        let full = count(&img, plot, is(viridis(1.0)));
        let gray = count(&img, plot, is(NO_DATA));
        assert!(
            zero > 20_000 && full > 20_000 && gray > 2 * 20_000,
            "{zero} {full} {gray}"
        );
        assert_ne!(viridis(0.0), viridis(1.0));
        // 0/3 is bottom left, 3/3 bottom middle.
        let (z, f) = (clusters(&img, viridis(0.0)), clusters(&img, viridis(1.0)));
        assert!(
            z[0].0 < f[0].0 && z[0].1 > 400.0 && f[0].1 > 400.0,
            "{z:?} {f:?}"
        );
        // "k/n" is written in the yellow 3/3 cell (dark text on light).
        let (fx, fy) = (f[0].0 as u32, f[0].1 as u32);
        assert!(dark(&img, (fx - 40, fy - 30, fx + 40, fy + 30)) > 50);
        // The colour bar runs from the 0 % colour (bottom) to the 100 % colour (top).
        let near = |c: RGBColor| {
            move |p: [u8; 3]| {
                [c.0, c.1, c.2]
                    .iter()
                    .zip(p)
                    .all(|(&a, b)| a.abs_diff(b) <= 8)
            }
        };
        let top_half = count(&img, (1040, 0, 1200, 400), near(viridis(1.0)));
        let bottom_half = count(&img, (1040, 400, 1200, 800), near(viridis(0.0)));
        assert!(
            top_half > 100 && bottom_half > 100,
            "{top_half} {bottom_half}"
        );
    }

    #[test]
    fn heatmap_checks_its_shape_and_draws_degenerate_grids() {
        let x = ticks(&["a", "b"]);
        let y = ticks(&["c"]);
        let short = vec![vec![Some((1, 1))]];
        assert!(matches!(
            success_heatmap("t", "x", &x, "y", &y, &short),
            Err(ChartError::Data(_))
        ));
        assert!(matches!(
            success_heatmap("t", "x", &x, "y", &[], &short),
            Err(ChartError::Data(_))
        ));
        let one = success_heatmap(
            "A heatmap of one cell",
            "Replay speed (m/s)",
            &y,
            "Features per frame",
            &y,
            &[vec![Some((2, 3))]],
        )
        .unwrap();
        assert_frame(&one);
        let empty =
            success_heatmap("An empty heatmap", "Speed", &[], "Features", &[], &[]).unwrap();
        assert_frame(&empty);
    }
}
