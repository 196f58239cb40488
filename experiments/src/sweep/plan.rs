//! The run list of a sweep (`DIR/plan.json`): every run's index, cell, settings and
//! seed, with the texts of the base trial and its world as they were when the plan was
//! made. Each run is rebuilt from the plan alone (plus the world's texture and mesh
//! files), so shards of one plan run anywhere that sees `DIR` and give the same results
//! as one machine would; a trial file edited after planning changes nothing already
//! planned.
//!
//! Every run's trial and world are parsed while planning, by the same strict parsers a
//! trial file goes through: a value a field would refuse is reported against the sweep
//! file's line before anything runs.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use qualnav_scenes::{Scene, SceneError};
use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use super::file::{Axis, AxisPoint, SweepFile, value_label};
use super::{SweepError, overrides};
use crate::spec::TrialSpec;

/// The plan file inside a sweep's directory.
pub const PLAN_FILE: &str = "plan.json";

/// Version of the plan format; a plan of another version is refused, not misread.
const FORMAT: u32 = 1;

/// Prefix of the fields that belong to the trial's world file.
const SCENE_PREFIX: &str = "scene.";

/// A sweep's run list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub format: u32,
    /// The sweep's name.
    pub name: String,
    pub description: String,
    /// The sweep file, relative to the sweep's directory.
    pub sweep_file: PathBuf,
    /// The base trial file, relative to the sweep's directory (its directory is where
    /// the trial's relative paths resolve).
    pub trial_file: PathBuf,
    pub trial_text: String,
    /// The trial's world file, relative to the sweep's directory (its directory is
    /// where textures and meshes resolve).
    pub scene_file: PathBuf,
    pub scene_text: String,
    /// Every run cut to its first 3 m (`--quick`).
    pub quick: bool,
    /// Every run cut to its path's first metres (the sweep file's `length_m`).
    pub length_m: Option<f64>,
    /// Runs per cell.
    pub seeds: u32,
    pub axes: Vec<PlanAxis>,
    pub runs: Vec<PlannedRun>,
}

/// An axis as the reports need it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanAxis {
    pub name: String,
    pub fields: Vec<String>,
    /// Each point's label.
    pub labels: Vec<String>,
    /// Each point as a number (one numeric field), for numeric plot axes.
    pub x: Vec<Option<f64>>,
}

/// One run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlannedRun {
    pub index: usize,
    /// The cell (the combination of axis points) among the plan's cells, 0-based.
    pub cell: usize,
    /// The point of each axis.
    pub point: Vec<usize>,
    pub seed: u64,
    /// Every field the run sets, in axis order.
    pub settings: Vec<Setting>,
}

/// One field set to one value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Setting {
    pub field: String,
    pub value: toml::Value,
}

impl Plan {
    /// Plans `sweep` for results in `dir`: checks every run's trial and world.
    /// `seeds` overrides the sweep file's runs per cell.
    pub fn make(
        sweep: &SweepFile,
        dir: &Path,
        quick: bool,
        seeds: Option<u32>,
    ) -> Result<Plan, SweepError> {
        let trial_path = sweep.trial_path();
        let trial_text = read(&trial_path)?;
        let base = TrialSpec::parse(&trial_text, &trial_path, parent(&trial_path))?;
        let scene_path = base.scene_path();
        let scene_text = read(&scene_path)?;
        Scene::parse(&scene_text, &scene_path, parent(&scene_path))?;
        let seeds = seeds.unwrap_or(sweep.seeds);
        let cells = cells(sweep);
        let mut plan = Plan {
            format: FORMAT,
            name: sweep.name.clone(),
            description: sweep.description.clone(),
            sweep_file: relative_to(dir, &sweep.file),
            trial_file: relative_to(dir, &trial_path),
            trial_text,
            scene_file: relative_to(dir, &scene_path),
            scene_text,
            quick,
            length_m: sweep.length_m,
            seeds,
            axes: sweep
                .axes
                .iter()
                .map(|a| PlanAxis {
                    name: a.name.clone(),
                    fields: a.fields.clone(),
                    labels: a.points.iter().map(|p| p.label.clone()).collect(),
                    x: a.points.iter().map(|p| p.x).collect(),
                })
                .collect(),
            runs: Vec::new(),
        };
        plan.check_points(sweep, dir)?;
        for (cell, point) in cells.iter().enumerate() {
            let settings: Vec<Setting> = sweep
                .axes
                .iter()
                .zip(point)
                .flat_map(|(axis, &p)| point_settings(axis, &axis.points[p]))
                .collect();
            for k in 0..u64::from(seeds) {
                plan.runs.push(PlannedRun {
                    index: plan.runs.len(),
                    cell,
                    point: point.clone(),
                    seed: base.seed.wrapping_add(k),
                    settings: settings.clone(),
                });
            }
        }
        plan.check_cells(sweep, dir)?;
        Ok(plan)
    }

    /// Each axis point alone on the base: an error is the axis's.
    fn check_points(&self, sweep: &SweepFile, dir: &Path) -> Result<(), SweepError> {
        for axis in &sweep.axes {
            for point in &axis.points {
                let settings = point_settings(axis, point);
                // Only what the point changes needs parsing again: the base trial and
                // world were checked by `make`.
                let checked = if scene_settings(&settings).is_empty() {
                    self.trial(dir, &settings, None).map(drop)
                } else {
                    self.world(dir, &settings).map(drop)
                };
                checked.map_err(|message| SweepError::File {
                    file: sweep.file.clone(),
                    line: axis.line,
                    field: axis.fields.join(", "),
                    message: format!("value {}: {message}", point.label),
                })?;
            }
        }
        Ok(())
    }

    /// Every cell: settings that are fine alone may clash together (a time limit and a
    /// speed). Worlds are parsed once per distinct world setting.
    fn check_cells(&self, sweep: &SweepFile, dir: &Path) -> Result<(), SweepError> {
        let mut worlds: HashSet<String> = HashSet::new();
        for run in self.runs.iter().filter(|r| r.seed == self.runs[0].seed) {
            let world_key = format!("{:?}", scene_settings(&run.settings));
            let check_world = !worlds.contains(&world_key);
            self.trial(dir, &run.settings, None)
                .map(drop)
                .and_then(|()| {
                    if check_world {
                        self.world(dir, &run.settings).map(drop)
                    } else {
                        Ok(())
                    }
                })
                .map_err(|message| {
                    let labels = self.cell_labels(run).join(", ");
                    let axis = sweep
                        .axes
                        .iter()
                        .find(|a| a.fields.iter().any(|f| message.contains(&format!("`{f}`"))));
                    SweepError::File {
                        file: sweep.file.clone(),
                        line: axis.unwrap_or(&sweep.axes[0]).line,
                        field: "axis".into(),
                        message: format!("cell ({labels}): {message}"),
                    }
                })?;
            worlds.insert(world_key);
        }
        Ok(())
    }

    /// The run's trial (seeded) and world.
    pub fn run(&self, dir: &Path, index: usize) -> Result<(TrialSpec, Scene), SweepError> {
        let run = self.runs.get(index).ok_or_else(|| SweepError::Run {
            index,
            message: format!(
                "the plan has {} runs (0 to {})",
                self.runs.len(),
                self.runs.len().saturating_sub(1)
            ),
        })?;
        self.build(dir, &run.settings, Some(run.seed))
            .map_err(|message| SweepError::Run { index, message })
    }

    fn build(
        &self,
        dir: &Path,
        settings: &[Setting],
        seed: Option<u64>,
    ) -> Result<(TrialSpec, Scene), String> {
        Ok((self.trial(dir, settings, seed)?, self.world(dir, settings)?))
    }

    /// The world with the settings under `scene.` applied.
    fn world(&self, dir: &Path, settings: &[Setting]) -> Result<Scene, String> {
        let scene_path = dir.join(&self.scene_file);
        let fields = scene_settings(settings);
        let text = if fields.is_empty() {
            std::borrow::Cow::Borrowed(self.scene_text.as_str())
        } else {
            std::borrow::Cow::Owned(edited(&self.scene_text, &fields, "world file")?)
        };
        // The error's line is of the edited text, which no one has seen: name the field.
        Scene::parse(&text, &scene_path, parent(&scene_path)).map_err(|e| match e {
            SceneError::Parse { field, message, .. }
            | SceneError::Invalid { field, message, .. }
            | SceneError::Asset { field, message, .. } => {
                format!("the world would be refused: field `{field}`: {message}")
            }
            other => format!("the world would be refused: {other}"),
        })
    }

    fn trial(
        &self,
        dir: &Path,
        settings: &[Setting],
        seed: Option<u64>,
    ) -> Result<TrialSpec, String> {
        let trial_path = dir.join(&self.trial_file);
        let mut fields: Vec<(&str, toml::Value)> = settings
            .iter()
            .filter(|s| !s.field.starts_with(SCENE_PREFIX))
            .map(|s| (s.field.as_str(), s.value.clone()))
            .collect();
        if let Some(seed) = seed {
            let seed = i64::try_from(seed).map_err(|_| format!("seed {seed} is too large"))?;
            fields.push(("seed", toml::Value::Integer(seed)));
        }
        let text = edited(&self.trial_text, &fields, "trial file")?;
        let spec =
            TrialSpec::parse(&text, &trial_path, parent(&trial_path)).map_err(|e| match e {
                crate::spec::SpecError::Parse { field, message, .. }
                | crate::spec::SpecError::Invalid { field, message, .. } => {
                    format!("the trial would be refused: field `{field}`: {message}")
                }
                other => other.to_string(),
            })?;
        Ok(match self.cut_m() {
            Some(length_m) => spec.quick(length_m),
            None => spec,
        })
    }

    /// The length every run is cut to, if any: `--quick` wins over `length_m`.
    pub fn cut_m(&self) -> Option<f64> {
        if self.quick {
            Some(crate::QUICK_LENGTH_M)
        } else {
            self.length_m
        }
    }

    /// Each axis's label for `run`'s cell, as `name=label`.
    pub fn cell_labels(&self, run: &PlannedRun) -> Vec<String> {
        self.axes
            .iter()
            .zip(&run.point)
            .map(|(a, &p)| format!("{}={}", a.name, a.labels[p]))
            .collect()
    }

    /// "9 cells × 2 seeds", in words.
    pub fn shape(&self) -> String {
        let plural = |n: usize, word: &str| {
            if n == 1 {
                format!("1 {word}")
            } else {
                format!("{n} {word}s")
            }
        };
        format!(
            "{} × {}",
            plural(self.cells(), "cell"),
            plural(self.seeds as usize, "seed")
        )
    }

    /// Number of cells planned.
    pub fn cells(&self) -> usize {
        self.runs.last().map_or(0, |r| r.cell + 1)
    }

    /// Reads `DIR/plan.json`.
    pub fn load(dir: &Path) -> Result<Plan, SweepError> {
        let file = dir.join(PLAN_FILE);
        let text = read(&file)?;
        let plan: Plan = serde_json::from_str(&text).map_err(|e| SweepError::Plan {
            file: file.clone(),
            message: format!("not a sweep plan: {e}"),
        })?;
        if plan.format != FORMAT {
            return Err(SweepError::Plan {
                file,
                message: format!(
                    "plan format {} (this qualnav reads format {FORMAT}): plan it again",
                    plan.format
                ),
            });
        }
        Ok(plan)
    }

    /// Writes `DIR/plan.json`, or checks that the one there is this plan: a sweep
    /// directory holds the runs of one plan only.
    pub fn save_or_check(&self, dir: &Path) -> Result<PlanFile, SweepError> {
        let file = dir.join(PLAN_FILE);
        if file.exists() {
            let old = Plan::load(dir)?;
            if &old == self {
                return Ok(PlanFile::Existing);
            }
            return Err(SweepError::Plan {
                file,
                message: format!(
                    "holds another plan ({}): the sweep file, the base trial, its world or the flags changed since; \
                     use a new --out, or delete {} to start over",
                    self.difference(&old),
                    dir.display()
                ),
            });
        }
        std::fs::create_dir_all(dir).map_err(|source| SweepError::Io {
            file: dir.to_path_buf(),
            source,
        })?;
        let json = serde_json::to_string_pretty(self).expect("a plan serialises");
        qualnav_files::write_atomic(&file, json.as_bytes())?;
        Ok(PlanFile::Written)
    }

    /// What differs from `old`, in words.
    fn difference(&self, old: &Plan) -> String {
        let mut what = Vec::new();
        if self.trial_text != old.trial_text || self.trial_file != old.trial_file {
            what.push("base trial");
        }
        if self.scene_text != old.scene_text || self.scene_file != old.scene_file {
            what.push("world");
        }
        if self.quick != old.quick || self.length_m != old.length_m {
            what.push("--quick or length_m");
        }
        if self.seeds != old.seeds {
            what.push("seeds");
        }
        if self.axes != old.axes || self.name != old.name {
            what.push("axes");
        }
        // Seeds and axes change the runs too; the sample alone changes only them.
        if what.is_empty() && self.runs != old.runs {
            what.push("runs (sample)");
        }
        if what.is_empty() {
            what.push("sweep file");
        }
        format!("{} differ", what.join(", "))
    }
}

/// Whether [`Plan::save_or_check`] wrote the plan or found it there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanFile {
    Written,
    Existing,
}

/// The grid's cells (one point index per axis), first axis slowest, or the seeded
/// sample of them in grid order.
fn cells(sweep: &SweepFile) -> Vec<Vec<usize>> {
    let sizes: Vec<usize> = sweep.axes.iter().map(|a| a.points.len()).collect();
    let total = sweep.grid_cells();
    let chosen: Vec<usize> = match sweep.sample {
        None => (0..total).collect(),
        Some(s) => {
            // ChaCha8 gives the same sample on every platform and rand version.
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(s.seed);
            let mut picked =
                rand::seq::index::sample(&mut rng, total, s.random as usize).into_vec();
            picked.sort_unstable();
            picked
        }
    };
    chosen
        .into_iter()
        .map(|mut flat| {
            let mut point = vec![0; sizes.len()];
            for (k, &n) in sizes.iter().enumerate().rev() {
                point[k] = flat % n;
                flat /= n;
            }
            point
        })
        .collect()
}

/// What one axis point sets: each of the axis's fields to its value.
fn point_settings(axis: &Axis, point: &AxisPoint) -> Vec<Setting> {
    axis.fields
        .iter()
        .zip(&point.values)
        .map(|(field, value)| Setting {
            field: field.clone(),
            value: value.clone(),
        })
        .collect()
}

/// The settings for the world file, without their `scene.` prefix.
fn scene_settings(settings: &[Setting]) -> Vec<(&str, toml::Value)> {
    settings
        .iter()
        .filter_map(|s| {
            s.field
                .strip_prefix(SCENE_PREFIX)
                .map(|f| (f, s.value.clone()))
        })
        .collect()
}

/// `text` with `fields` set.
fn edited(text: &str, fields: &[(&str, toml::Value)], what: &str) -> Result<String, String> {
    let mut doc: toml::Table =
        toml::from_str(text).map_err(|e| format!("the {what} is not TOML: {}", e.message()))?;
    for (field, value) in fields {
        overrides::set(&mut doc, field, value.clone())
            .map_err(|m| format!("in the {what}: {m}"))?;
    }
    toml::to_string(&doc).map_err(|e| format!("the edited {what} cannot be written: {e}"))
}

fn read(path: &Path) -> Result<String, SweepError> {
    std::fs::read_to_string(path).map_err(|source| SweepError::Io {
        file: path.to_path_buf(),
        source,
    })
}

fn parent(path: &Path) -> PathBuf {
    path.parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// `path` relative to `dir` (both made absolute), so that a plan and the files it names
/// move together, e.g. a repository checkout on a cluster's shared disk.
fn relative_to(dir: &Path, path: &Path) -> PathBuf {
    let absolute = |p: &Path| real_path(p).unwrap_or_else(|| normalise(p));
    let (dir, path) = (absolute(dir), absolute(path));
    let common = dir
        .components()
        .zip(path.components())
        .take_while(|(a, b)| a == b)
        .count();
    let mut out = PathBuf::new();
    for _ in dir.components().skip(common) {
        out.push("..");
    }
    for c in path.components().skip(common) {
        out.push(c);
    }
    out
}

/// `path` with its symbolic links resolved as far as it exists (the sweep directory may
/// not exist yet).
fn real_path(path: &Path) -> Option<PathBuf> {
    let absolute = std::path::absolute(path).ok()?;
    let mut existing = normalise(&absolute);
    let mut rest = Vec::new();
    while !existing.exists() {
        rest.push(existing.file_name()?.to_owned());
        existing.pop();
    }
    let mut real = std::fs::canonicalize(&existing).ok()?;
    real.extend(rest.iter().rev());
    Some(real)
}

/// `a/b/../c` as `a/c`, without touching the disk (the directory may not exist yet).
fn normalise(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// How a setting's value is shown (CSV columns, labels).
pub fn setting_label(s: &Setting) -> String {
    value_label(&s.value)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn relative_paths_climb_out_of_the_sweep_directory() {
        assert_eq!(
            relative_to(
                Path::new("/r/results/sweeps/lab"),
                Path::new("/r/experiments/../experiments/lab.toml")
            ),
            PathBuf::from("../../../experiments/lab.toml")
        );
        assert_eq!(
            relative_to(Path::new("/r/out"), Path::new("/r/out/x.toml")),
            PathBuf::from("x.toml")
        );
    }
}
