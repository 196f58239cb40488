use super::*;
use crate::charts::test_util::{count, dark};

fn is(c: Rgb<u8>) -> impl Fn([u8; 3]) -> bool {
    move |p| p == c.0
}

#[test]
fn a_line_is_drawn_in_its_colour_with_title_legend_and_axis_labels() {
    let points: Vec<[f64; 2]> = (0..50).map(|i| [f64::from(i), f64::from(i % 7)]).collect();
    let img = panel(
        &Panel {
            title: "A line",
            x_label: "Frame",
            y_label: "Value (px)",
            size: (800, 400),
            ..Panel::default()
        },
        &[Series {
            points: &points,
            colour: RED,
            label: "value",
            style: Style::Line,
        }],
    )
    .unwrap();
    assert_eq!(img.dimensions(), (800, 400));
    assert!(count(&img, (0, 0, 800, 400), is(RED)) > 400, "the line");
    assert!(dark(&img, (250, 0, 550, 45)) > 100, "title");
    assert!(
        count(&img, (300, 50, 500, 90), is(RED)) > 20,
        "legend swatch"
    );
    assert!(dark(&img, (0, 100, 40, 350)) > 80, "y-axis label");
    assert!(dark(&img, (200, 360, 600, 400)) > 80, "x-axis label");
}

#[test]
fn points_beyond_a_fixed_range_are_drawn_at_its_edge() {
    let img = panel(
        &Panel {
            size: (400, 300),
            x_range: Some([0.0, 10.0]),
            y_range: Some([0.0, 1.0]),
            ..Panel::default()
        },
        &[Series {
            points: &[[5.0, 100.0]],
            colour: BLUE,
            label: "",
            style: Style::Dots(4),
        }],
    )
    .unwrap();
    let blue: Vec<u32> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 == BLUE.0)
        .map(|(_, y, _)| y)
        .collect();
    assert!(!blue.is_empty());
    // The header and the top margin are above the plot area; the dot sits on its top.
    let top = header_height(true) + MARGIN as u32;
    assert!(blue.iter().all(|&y| y.abs_diff(top) <= 5), "{blue:?}");
}

#[test]
fn equal_aspect_gives_both_axes_one_scale() {
    // A square 0..1 × 0..1 drawn as a line: its width and height in pixels match.
    let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]];
    let img = panel(
        &Panel {
            size: (900, 500),
            equal_aspect: true,
            ..Panel::default()
        },
        &[Series {
            points: &square,
            colour: BLUE,
            label: "",
            style: Style::Line,
        }],
    )
    .unwrap();
    let (mut x0, mut x1, mut y0, mut y1) = (u32::MAX, 0, u32::MAX, 0);
    for (x, y, p) in img.enumerate_pixels() {
        if p.0 == BLUE.0 {
            (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
        }
    }
    let (w, h) = (f64::from(x1 - x0), f64::from(y1 - y0));
    assert!((w - h).abs() <= 3.0, "{w} × {h}");
}

#[test]
fn a_shade_fills_the_plot_area_by_data_coordinates() {
    let shade = |_x: f64, y: f64| (y < 0.0).then_some(Rgb([250, 222, 222]));
    let img = panel(
        &Panel {
            size: (400, 300),
            y_range: Some([-1.0, 1.0]),
            x_range: Some([0.0, 1.0]),
            shade: Some(&shade),
            ..Panel::default()
        },
        &[],
    )
    .unwrap();
    let pink = count(&img, (0, 0, 400, 300), is(Rgb([250, 222, 222])));
    assert!(pink > 5000, "{pink}");
}

#[test]
fn tile_sets_panels_in_a_grid() {
    let a = RgbImage::from_pixel(10, 5, Rgb([0, 0, 0]));
    let out = tile(&[a.clone(), a.clone(), a], 2);
    assert_eq!(out.dimensions(), (20, 10));
    assert_eq!(out.get_pixel(15, 7).0, [255, 255, 255]);
    assert_eq!(out.get_pixel(5, 7).0, [0, 0, 0]);
}

#[test]
fn a_noisy_trace_stays_inside_the_plot() {
    // An MSE-like trace: thousands of samples, several to a pixel column, jumping between
    // zero and values beyond the axis top. Joins between such steep segments must not
    // reach below the x axis into the tick labels: compared with a flat line at zero.
    let lowest_red_row = |noisy: bool| {
        let mut state = 12345u64;
        let points: Vec<[f64; 2]> = (0..9000)
            .map(|i| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = (state >> 33) as f64 / f64::from(1u32 << 31);
                let level = if noisy { 5000.0 * u * u * u } else { 0.0 };
                [f64::from(i), level]
            })
            .collect();
        let img = panel(
            &Panel {
                size: (1200, 400),
                y_range: Some([0.0, 3800.0]),
                ..Panel::default()
            },
            &[Series {
                points: &points,
                colour: RED,
                label: "",
                style: Style::Line,
            }],
        )
        .unwrap();
        img.enumerate_pixels()
            .filter(|(_, _, p)| p.0 == RED.0)
            .map(|(_, y, _)| y)
            .max()
            .unwrap()
    };
    let (flat, noisy) = (lowest_red_row(false), lowest_red_row(true));
    assert!(
        noisy <= flat + 1,
        "the trace reaches row {noisy}, the flat line {flat}"
    );
}

#[test]
fn a_mark_near_the_right_edge_is_labelled_towards_the_middle() {
    let marks = [Mark {
        at: [9.8, 5.0],
        text: "a label that would not fit",
        colour: GREEN,
    }];
    let img = panel(
        &Panel {
            size: (600, 300),
            x_range: Some([0.0, 10.0]),
            y_range: Some([0.0, 10.0]),
            marks: &marks,
            ..Panel::default()
        },
        &[],
    )
    .unwrap();
    let (mx, my) = centre_of(&img, GREEN);
    // The label's text lies left of the mark, on its row, inside the image.
    let left = (
        mx.saturating_sub(220),
        my.saturating_sub(30),
        mx - 10,
        my + 30,
    );
    assert!(
        dark(&img, left) > 50,
        "no label left of the mark at ({mx}, {my})"
    );
}

/// The mean position of the pixels of a colour.
fn centre_of(img: &RgbImage, c: Rgb<u8>) -> (u32, u32) {
    let at: Vec<(u32, u32)> = img
        .enumerate_pixels()
        .filter(|(_, _, p)| p.0 == c.0)
        .map(|(x, y, _)| (x, y))
        .collect();
    assert!(!at.is_empty());
    let n = at.len() as u32;
    (
        at.iter().map(|p| p.0).sum::<u32>() / n,
        at.iter().map(|p| p.1).sum::<u32>() / n,
    )
}
