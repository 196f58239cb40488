//! Sweep files (`experiments/sweeps/*.toml`): a base trial, the axes to vary, the seeds
//! per cell and, optionally, a seeded random sample of the grid's cells.
//!
//! ```toml
//! trial = "../indoor-lab.toml"
//! seeds = 3
//! length_m = 5        # optional: every run cut to the path's first 5 m
//!
//! [[axis]]
//! field = "replay.start_offset.lateral_m"
//! values = [0.0, 0.25, 0.5, 1.0]
//!
//! [[axis]]
//! field = "replay.start_offset.yaw_deg"
//! range = { from = 0, to = 20, steps = 5 }
//!
//! [[axis]]            # several fields that change together
//! name = "light"
//! labels = ["noon", "dusk"]
//! together."scene.lighting.sun_elevation_deg" = [60, 6]
//! together."scene.lighting.sun_intensity" = [0.85, 0.25]
//! ```
//!
//! A field is the dotted path of a trial-file field (`nav.replay.lost_timeout_s`,
//! `camera.preset`) or, under `scene.`, of the trial's world file
//! (`scene.lighting.clouds.cover`, `scene.box[3].material.contrast`). Parsing here checks
//! the file's own shape; whether every value is one the trial accepts is checked when
//! the plan is made ([`super::plan`]), before anything runs.

use std::path::{Path, PathBuf};

use qualnav_scenes::toml_locate;
use serde::Deserialize;

use super::SweepError;

/// Grid cells a sweep may have: a typo in `steps` must not plan a billion runs.
pub const MAX_CELLS: usize = 100_000;

/// A parsed sweep file.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepFile {
    /// The sweep's name (default: the file stem).
    pub name: String,
    pub description: String,
    /// The sweep file itself.
    pub file: PathBuf,
    /// The base trial file, as written (relative to the sweep file's directory).
    pub trial: PathBuf,
    /// Runs per cell, with the seeds S, S+1, … (S: the trial's `seed`).
    pub seeds: u32,
    /// Cut every run to the first metres of its path (`TrialSpec::quick`); the whole
    /// path when absent.
    pub length_m: Option<f64>,
    /// Run only this many cells, drawn without replacement with this seed.
    pub sample: Option<Sample>,
    pub axes: Vec<Axis>,
}

/// A seeded random sample of the grid's cells.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sample {
    /// How many cells.
    pub random: u32,
    pub seed: u64,
}

/// One axis of the grid: its points, each setting one or more fields.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// For tables and plots: `name`, or the field's last part (`lateral_m`).
    pub name: String,
    /// The fields the axis sets (one, or several with `together`).
    pub fields: Vec<String>,
    pub points: Vec<AxisPoint>,
    /// Where the axis is written in the sweep file (for errors).
    pub line: usize,
}

/// One value of an axis.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisPoint {
    /// How tables and plots show it.
    pub label: String,
    /// The value of each of the axis's fields, in the order of [`Axis::fields`].
    pub values: Vec<toml::Value>,
    /// The value as a number, when the axis has one numeric field (plots draw it on a
    /// numeric axis).
    pub x: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepToml {
    #[serde(default)]
    name: String,
    #[serde(default)]
    description: String,
    trial: PathBuf,
    #[serde(default = "one")]
    seeds: u32,
    length_m: Option<f64>,
    #[serde(default)]
    sample: Option<Sample>,
    #[serde(rename = "axis")]
    axes: Vec<AxisToml>,
}

fn one() -> u32 {
    1
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AxisToml {
    name: Option<String>,
    field: Option<String>,
    values: Option<Vec<toml::Value>>,
    range: Option<RangeToml>,
    together: Option<toml::Table>,
    labels: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RangeToml {
    from: f64,
    to: f64,
    steps: u32,
}

impl SweepFile {
    /// Reads and checks a sweep file.
    pub fn load(path: &Path) -> Result<SweepFile, SweepError> {
        let text = std::fs::read_to_string(path).map_err(|source| SweepError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses `text` as if read from `file`.
    pub fn parse(text: &str, file: &Path) -> Result<SweepFile, SweepError> {
        let raw: SweepToml = toml::from_str(text).map_err(|e| {
            let (line, field) = toml_locate::parse_error_at(text, &e);
            SweepError::File {
                file: file.to_path_buf(),
                line,
                field,
                message: e.message().trim().to_string(),
            }
        })?;
        let error = |field: &str, message: String| SweepError::File {
            file: file.to_path_buf(),
            line: toml_locate::line_of_field(text, field),
            field: field.to_string(),
            message,
        };
        let name = if raw.name.is_empty() {
            file.file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "sweep".into())
        } else {
            raw.name
        };
        if !crate::spec::is_directory_name(&name) {
            return Err(error(
                "name",
                format!("expected letters, digits, '-' or '_', got {name:?}"),
            ));
        }
        if !(1..=1000).contains(&raw.seeds) {
            return Err(error(
                "seeds",
                format!("expected 1 to 1000 runs per cell, got {}", raw.seeds),
            ));
        }
        if let Some(l) = raw.length_m
            && !(l.is_finite() && l >= 0.5)
        {
            return Err(error(
                "length_m",
                format!("expected at least 0.5 m of path, got {l}"),
            ));
        }
        if raw.axes.is_empty() {
            return Err(error(
                "axis",
                "expected at least one [[axis]] (a sweep with nothing to vary is a trial: `qualnav batch --seeds N`)".into(),
            ));
        }
        let mut axes = Vec::new();
        for (i, a) in raw.axes.into_iter().enumerate() {
            let at = format!("axis[{i}]");
            let axis = parse_axis(a).map_err(|(part, message)| {
                let field = if part.is_empty() {
                    at.clone()
                } else {
                    format!("{at}.{part}")
                };
                error(&field, message)
            })?;
            // The line of the axis's values (or range, or fields), not of its header.
            let line = ["values", "range", "together"]
                .iter()
                .map(|part| toml_locate::line_of_field(text, &format!("{at}.{part}")))
                .max()
                .unwrap_or(1);
            axes.push(Axis { line, ..axis });
        }
        for (i, a) in axes.iter().enumerate() {
            for f in &a.fields {
                if let Some(j) = axes[..i].iter().position(|b| b.fields.contains(f)) {
                    return Err(error(
                        &format!("axis[{i}]"),
                        format!("field `{f}` is already swept by axis[{j}]"),
                    ));
                }
            }
        }
        let cells = axes
            .iter()
            .try_fold(1usize, |n, a| n.checked_mul(a.points.len()))
            .filter(|&n| n <= MAX_CELLS);
        let Some(cells) = cells else {
            return Err(error(
                "axis",
                format!("the grid has more than {MAX_CELLS} cells; use fewer points per axis"),
            ));
        };
        if let Some(s) = raw.sample
            && !(1..=cells).contains(&(s.random as usize))
        {
            return Err(error(
                "sample.random",
                format!(
                    "expected 1 to {cells} cells (the grid's size), got {}",
                    s.random
                ),
            ));
        }
        Ok(SweepFile {
            name,
            description: raw.description,
            file: file.to_path_buf(),
            trial: raw.trial,
            seeds: raw.seeds,
            length_m: raw.length_m,
            sample: raw.sample,
            axes,
        })
    }

    /// The base trial file's path.
    pub fn trial_path(&self) -> PathBuf {
        if self.trial.is_absolute() {
            self.trial.clone()
        } else {
            self.file
                .parent()
                .unwrap_or(Path::new("."))
                .join(&self.trial)
        }
    }

    /// Cells in the full grid.
    pub fn grid_cells(&self) -> usize {
        self.axes.iter().map(|a| a.points.len()).product()
    }
}

/// Fields a sweep may not set: they are the sweep's own business.
const RESERVED: [(&str, &str); 3] = [
    ("seed", "use the sweep's `seeds` (runs per cell)"),
    ("name", "runs are named by their index"),
    (
        "scene",
        "one sweep runs in one world; sweep a world's fields as `scene.<field>`",
    ),
];

/// An axis from its TOML; on error the part of the axis at fault (`values`, `range`, …)
/// and what is wrong.
fn parse_axis(a: AxisToml) -> Result<Axis, (String, String)> {
    let err = |part: &str, m: String| (part.to_string(), m);
    let (fields, columns): (Vec<String>, Vec<Vec<toml::Value>>) = match (
        a.field, a.values, a.range, a.together,
    ) {
        (Some(f), Some(v), None, None) => (vec![f], vec![v]),
        (Some(f), None, Some(r), None) => (
            vec![f],
            vec![range_values(&r).map_err(|m| err("range", m))?],
        ),
        (None, None, None, Some(t)) => {
            let mut fields = Vec::new();
            let mut columns = Vec::new();
            for (f, v) in t {
                match v {
                    toml::Value::Array(v) => {
                        fields.push(f);
                        columns.push(v);
                    }
                    other => {
                        return Err(err(
                            &format!("together.{f}"),
                            format!("expected an array of values, got {}", other.type_str()),
                        ));
                    }
                }
            }
            if fields.is_empty() {
                return Err(err("together", "expected at least one field".into()));
            }
            (fields, columns)
        }
        _ => {
            return Err(err(
                    "",
                    "expected `field` with `values` or `range`, or `together` (a table of fields and their values)".into(),
                ));
        }
    };
    for f in &fields {
        check_field_path(f).map_err(|m| err("field", m))?;
    }
    let n = columns[0].len();
    if n == 0 {
        return Err(err("values", "expected at least one value".into()));
    }
    if let Some(i) = columns.iter().position(|c| c.len() != n) {
        return Err(err(
            "together",
            format!(
                "`{}` has {} values, `{}` has {n}: fields that change together need one value each per point",
                fields[i],
                columns[i].len(),
                fields[0]
            ),
        ));
    }
    for (f, column) in fields.iter().zip(&columns) {
        if let Some(v) = column.iter().find(|v| v.is_table() || v.is_datetime()) {
            return Err(err(
                "values",
                format!(
                    "`{f}`: expected numbers, strings, booleans or arrays, got {}",
                    v.type_str()
                ),
            ));
        }
    }
    if let Some(labels) = &a.labels
        && labels.len() != n
    {
        return Err(err(
            "labels",
            format!("expected {n} labels (one per value), got {}", labels.len()),
        ));
    }
    let points: Vec<AxisPoint> = (0..n)
        .map(|i| {
            let values: Vec<toml::Value> = columns.iter().map(|c| c[i].clone()).collect();
            let x = match values.as_slice() {
                [toml::Value::Float(v)] => Some(*v),
                [toml::Value::Integer(v)] => Some(*v as f64),
                _ => None,
            };
            let label = a.labels.as_ref().map_or_else(
                || values.iter().map(value_label).collect::<Vec<_>>().join("/"),
                |l| l[i].clone(),
            );
            AxisPoint { label, values, x }
        })
        .collect();
    let mut labels: Vec<&str> = points.iter().map(|p| p.label.as_str()).collect();
    labels.sort();
    if let Some(w) = labels.windows(2).find(|w| w[0] == w[1]) {
        return Err(err("values", format!("the value {:?} appears twice", w[0])));
    }
    let name = a.name.unwrap_or_else(|| {
        if fields.len() == 1 {
            fields[0]
                .rsplit('.')
                .next()
                .unwrap_or(&fields[0])
                .to_string()
        } else {
            fields.join("+")
        }
    });
    Ok(Axis {
        name,
        fields,
        points,
        line: 0,
    })
}

/// `steps` evenly spaced values from `from` to `to`, both included.
fn range_values(r: &RangeToml) -> Result<Vec<toml::Value>, String> {
    if !(r.from.is_finite() && r.to.is_finite()) {
        return Err(format!("expected finite ends, got {} to {}", r.from, r.to));
    }
    if !(1..=10_000).contains(&r.steps) || (r.steps == 1 && r.from != r.to) {
        return Err(format!(
            "expected steps from 2 to 10000 (1 only when from = to), got {}",
            r.steps
        ));
    }
    Ok((0..r.steps)
        .map(|i| {
            let t = if r.steps == 1 {
                0.0
            } else {
                f64::from(i) / f64::from(r.steps - 1)
            };
            // Rounded to 1e-9 so that 0.1 steps print as 0.3, not 0.30000000000000004.
            let v = r.from + t * (r.to - r.from);
            toml::Value::Float((v * 1e9).round() / 1e9)
        })
        .collect())
}

/// A field path must name a field: `a.b[2].c`, not a reserved one.
fn check_field_path(path: &str) -> Result<(), String> {
    if let Some((_, why)) = RESERVED.iter().find(|(f, _)| *f == path) {
        return Err(format!("`{path}` cannot be swept: {why}"));
    }
    super::overrides::parse_path(path).map(|_| ())
}

/// How a value is shown in labels and CSV columns.
pub fn value_label(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        toml::Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}
