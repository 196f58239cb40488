use super::*;
use crate::charts::test_util::{assert_frame, assert_x_label, clusters, count, is};

fn round3((lo, hi): (f64, f64)) -> (f64, f64) {
    (
        (lo * 1000.0).round() / 1000.0,
        (hi * 1000.0).round() / 1000.0,
    )
}

#[test]
fn wilson_interval_known_values() {
    assert_eq!(round3(wilson_interval(0, 10, Z_95)), (0.0, 0.278));
    assert_eq!(round3(wilson_interval(10, 10, Z_95)), (0.722, 1.0));
    assert_eq!(round3(wilson_interval(5, 10, Z_95)), (0.237, 0.763));
    assert_eq!(round3(wilson_interval(1, 3, Z_95)), (0.061, 0.792));
}

#[test]
fn wilson_interval_edge_cases() {
    assert_eq!(wilson_interval(0, 0, Z_95), (0.0, 1.0));
    assert_eq!(wilson_interval(3, 0, Z_95), (0.0, 1.0));
    assert_eq!(wilson_interval(12, 10, Z_95), wilson_interval(10, 10, Z_95));
    let (lo, hi) = wilson_interval(0, 10, Z_95);
    assert_eq!(lo, 0.0);
    assert!(hi < 1.0);
    assert_eq!(wilson_interval(10, 10, Z_95).1, 1.0);
}

fn cell(label: &str, x: Option<f64>, finished: usize, runs: usize) -> CellPoint {
    CellPoint {
        label: label.into(),
        x,
        finished,
        runs,
    }
}

#[test]
fn success_rate_markers_sit_at_their_rates() {
    let cells = [
        cell("none", None, 0, 10),
        cell("half", None, 5, 10),
        cell("all", None, 10, 10),
        cell("empty", None, 0, 0),
    ];
    let img = success_rate_chart("Success by scene", "Scene", &cells).unwrap();
    assert_frame(&img);
    assert_x_label(&img);
    let marks = clusters(&img, ACCENT);
    assert_eq!(marks.len(), 3, "one marker per cell with runs: {marks:?}");
    let (y0, y5, y10) = (marks[0].1, marks[1].1, marks[2].1);
    assert!(y0 > y5 && y5 > y10, "{marks:?}");
    assert!((y5 - 0.5 * (y0 + y10)).abs() < 3.0, "{marks:?}");
    // 0 % to 100 % spans most of the plot height.
    assert!(y0 - y10 > 450.0, "{marks:?}");
    // The "no runs" cell is labelled, in gray, near the axis in the last quarter.
    assert!(count(&img, (900, 600, 1180, 720), is(MUTED)) > 20);
}

#[test]
fn success_rate_numeric_axis_is_to_scale() {
    let cells = [
        cell("a", Some(0.5), 9, 10),
        cell("b", Some(1.0), 6, 10),
        cell("c", Some(2.0), 2, 10),
    ];
    let img = success_rate_chart("Success vs speed", "Speed (m/s)", &cells).unwrap();
    assert_frame(&img);
    assert_x_label(&img);
    let marks = clusters(&img, ACCENT);
    assert_eq!(marks.len(), 3, "{marks:?}");
    let ratio = (marks[2].0 - marks[1].0) / (marks[1].0 - marks[0].0);
    assert!((ratio - 2.0).abs() < 0.05, "x spacing follows x: {marks:?}");
    assert!(marks[0].1 < marks[1].1 && marks[1].1 < marks[2].1);
}

#[test]
fn success_rate_single_and_empty() {
    let one = success_rate_chart(
        "A sweep of one cell",
        "Speed (m/s)",
        &[cell("a", Some(1.0), 1, 2)],
    )
    .unwrap();
    assert_frame(&one);
    assert_eq!(clusters(&one, ACCENT).len(), 1);
    let none = success_rate_chart("A sweep without cells", "Speed (m/s)", &[]).unwrap();
    assert_frame(&none);
    assert!(clusters(&none, ACCENT).is_empty());
    // A cell with a non-finite x makes the axis categorical.
    let mixed = [cell("a", Some(1.0), 1, 2), cell("b", Some(f64::NAN), 2, 2)];
    assert_eq!(
        clusters(
            &success_rate_chart("Mixed x values", "x", &mixed).unwrap(),
            ACCENT
        )
        .len(),
        2
    );
}
