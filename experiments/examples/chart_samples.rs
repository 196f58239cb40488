//! Sample sweep charts for a look by eye, with made-up data covering the awkward cases
//! (categorical axes, a cell without runs, 36 and 40 cells, long labels):
//!
//! ```text
//! cargo run -p qualnav-experiments --example chart_samples -- OUT_DIR
//! ```
//!
//! writes `charts-*.png` into OUT_DIR (default: the system's temporary directory). The
//! charts' tests check what can be checked by machine; this is for the rest.

use qualnav_experiments::charts::sweep::{
    CellPoint, error_distribution_chart, success_heatmap, success_rate_chart,
};

fn cell(label: &str, x: Option<f64>, finished: usize, runs: usize) -> CellPoint {
    CellPoint {
        label: label.into(),
        x,
        finished,
        runs,
    }
}

fn ticks(labels: &[&str]) -> Vec<String> {
    labels.iter().map(|s| s.to_string()).collect()
}

fn main() {
    let dir = std::env::args_os()
        .nth(1)
        .map_or_else(std::env::temp_dir, std::path::PathBuf::from);
    std::fs::create_dir_all(&dir).expect("creating the output directory");
    let speeds = [0.1, 0.2, 0.3, 0.5, 0.8];
    let numeric: Vec<CellPoint> = speeds
        .iter()
        .zip([10, 10, 9, 6, 1])
        .map(|(&s, k)| cell(&format!("{s}"), Some(s), k, 10))
        .collect();
    success_rate_chart(
        "Replays that reached the goal vs speed",
        "Replay speed (m/s)",
        &numeric,
    )
    .unwrap()
    .save(dir.join("charts-success-numeric.png"))
    .unwrap();
    // The last scene has no runs.
    let scenes = [
        "corridor",
        "courtyard",
        "parking lot",
        "forest path",
        "atrium",
    ];
    let categorical: Vec<CellPoint> = scenes
        .iter()
        .zip([(8, 10), (5, 10), (10, 10), (0, 10), (0, 0)])
        .map(|(s, (k, n))| cell(s, None, k, n))
        .collect();
    success_rate_chart(
        "Replays that reached the goal by scene",
        "Scene",
        &categorical,
    )
    .unwrap()
    .save(dir.join("charts-success-categorical.png"))
    .unwrap();
    let x = ticks(&["0.1", "0.2", "0.3", "0.5", "0.8"]);
    let y = ticks(&["0", "200", "400", "800"]);
    let rates: Vec<Vec<Option<(usize, usize)>>> = (0..4)
        .map(|j| {
            (0..5)
                .map(|i| {
                    if i == 4 && j == 0 {
                        None
                    } else {
                        Some((5usize.saturating_sub(i + (3 - j) / 2), 5))
                    }
                })
                .collect()
        })
        .collect();
    success_heatmap(
        "Success over speed and feature budget",
        "Replay speed (m/s)",
        &x,
        "Features per frame",
        &y,
        &rates,
    )
    .unwrap()
    .save(dir.join("charts-heatmap.png"))
    .unwrap();
    let many_cells: Vec<CellPoint> = (0..36)
        .map(|i| {
            let runs = if i == 7 { 0 } else { 10 };
            cell(
                &format!(
                    "scene {i:02}, lighting {}",
                    ["dim", "bright", "mixed"][i % 3]
                ),
                None,
                (i * 7) % 11,
                runs,
            )
        })
        .collect();
    success_rate_chart(
        "Replays that reached the goal, 36 cells",
        "Scene and lighting",
        &many_cells,
    )
    .unwrap()
    .save(dir.join("charts-success-many.png"))
    .unwrap();
    let wide_x: Vec<String> = (0..12)
        .map(|i| format!("occluder width {}", 0.1 * f64::from(i)))
        .collect();
    let wide_y: Vec<String> = (0..9).map(|j| format!("lighting level {j}")).collect();
    let wide: Vec<Vec<Option<(usize, usize)>>> = (0..9)
        .map(|j| {
            (0..12)
                .map(|i| {
                    if (i + j) % 7 == 3 {
                        None
                    } else {
                        Some(((i * j + 3) % 21, 20))
                    }
                })
                .collect()
        })
        .collect();
    success_heatmap(
        "Success over occluder width and lighting",
        "Occluder width (m)",
        &wide_x,
        "Lighting",
        &wide_y,
        &wide,
    )
    .unwrap()
    .save(dir.join("charts-heatmap-large.png"))
    .unwrap();
    let errors: Vec<(String, Vec<f64>)> = speeds
        .iter()
        .enumerate()
        .map(|(i, &s)| {
            let runs = (0..10)
                .map(|k| 0.05 + 0.04 * i as f64 + 0.013 * f64::from((k * 7) % 10))
                .collect();
            (format!("{s} m/s"), runs)
        })
        .collect();
    error_distribution_chart("Lateral error at the goal", "Lateral error (m)", &errors)
        .unwrap()
        .save(dir.join("charts-errors.png"))
        .unwrap();
    let many: Vec<(String, Vec<f64>)> = (0..40)
        .map(|i| {
            let runs = (0..5)
                .map(|k| 0.02 * f64::from(i % 8) + 0.01 * f64::from(k))
                .collect();
            (
                format!(
                    "speed {:.1}, tilt {}°",
                    0.1 + 0.1 * f64::from(i % 5),
                    i / 5 * 2
                ),
                runs,
            )
        })
        .collect();
    error_distribution_chart(
        "Lateral error at the goal, all 40 cells",
        "Lateral error (m)",
        &many,
    )
    .unwrap()
    .save(dir.join("charts-errors-many.png"))
    .unwrap();
    println!("wrote charts-*.png in {}", dir.display());
}
