//! A sweep's plots: the success rate against each axis (and over the first two), the
//! max and final error per cell.

use std::path::{Path, PathBuf};

use super::{CellStats, Collected, cell_stats};
use crate::charts::sweep::{
    CellPoint, error_distribution_chart, success_heatmap, success_rate_chart,
};
use crate::sweep::SweepError;

/// A file name part from an axis name.
fn slug(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// Draws the plots into `dir`; returns (title, file name) of each.
pub(super) fn write_plots(c: &Collected, dir: &Path) -> Result<Vec<(String, PathBuf)>, SweepError> {
    let p = &c.plan;
    let cells = cell_stats(c);
    let mut out = Vec::new();
    let mut save =
        |title: String, name: String, image: image::RgbImage| -> Result<(), SweepError> {
            let file = PathBuf::from(name);
            crate::report::write_png(&dir.join(&file), &image)?;
            out.push((title, file));
            Ok(())
        };
    let pooled = |axis: usize, point: usize| -> (usize, usize) {
        cells
            .iter()
            .filter(|s| s.run.point[axis] == point)
            .fold((0, 0), |(k, n), s| (k + s.finished(), n + s.records.len()))
    };
    for (a, axis) in p.axes.iter().enumerate() {
        let points: Vec<CellPoint> = axis
            .labels
            .iter()
            .enumerate()
            .map(|(i, label)| {
                let (finished, runs) = pooled(a, i);
                CellPoint {
                    label: label.clone(),
                    x: axis.x[i],
                    finished,
                    runs,
                }
            })
            .collect();
        let others = if p.axes.len() > 1 {
            " (pooled over the other axes)"
        } else {
            ""
        };
        let title = format!("Success rate against {}{others}", axis.name);
        let image = success_rate_chart(&title, &axis.fields.join(" + "), &points)?;
        save(title, format!("success-{}.png", slug(&axis.name)), image)?;
    }
    if let [x, y, ..] = p.axes.as_slice() {
        let rates: Vec<Vec<Option<(usize, usize)>>> = (0..y.labels.len())
            .map(|j| {
                (0..x.labels.len())
                    .map(|i| {
                        let (k, n) = cells
                            .iter()
                            .filter(|s| s.run.point[0] == i && s.run.point[1] == j)
                            .fold((0, 0), |(k, n), s| (k + s.finished(), n + s.records.len()));
                        (n > 0).then_some((k, n))
                    })
                    .collect()
            })
            .collect();
        let title = format!("Success rate over {} and {}", x.name, y.name);
        let image = success_heatmap(
            &title,
            &x.fields.join(" + "),
            &x.labels,
            &y.fields.join(" + "),
            &y.labels,
            &rates,
        )?;
        save(
            title,
            format!("success-{}-{}.png", slug(&x.name), slug(&y.name)),
            image,
        )?;
    }
    let label = |s: &CellStats| {
        p.axes
            .iter()
            .zip(&s.run.point)
            .map(|(a, &i)| a.labels[i].clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let max: Vec<(String, Vec<f64>)> = cells
        .iter()
        .map(|s| (label(s), s.records.iter().map(|r| r.max_error_m).collect()))
        .collect();
    let title = "Max error per cell (every run with a result)".to_string();
    save(
        title.clone(),
        "max-error.png".into(),
        error_distribution_chart(&title, "max error (m)", &max)?,
    )?;
    let fin: Vec<(String, Vec<f64>)> = cells
        .iter()
        .map(|s| {
            let v = s
                .records
                .iter()
                .filter(|r| r.finished())
                .map(|r| r.final_error_m);
            (label(s), v.collect())
        })
        .collect();
    let title = "Final error per cell (finished runs)".to_string();
    save(
        title.clone(),
        "final-error.png".into(),
        error_distribution_chart(&title, "final error (m)", &fin)?,
    )?;
    Ok(out)
}
