//! `qualnav batch` and `qualnav run`: the paper's trials (§V) in simulation, teach then
//! replay, measured against ground truth, with the paper's numbers beside ours
//! (crate `qualnav-experiments`).

use crate::console::note;
use crate::interrupt;
use qualnav_files::StagedDir;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args as ClapArgs;
use qualnav_experiments::report::{self, SeedRuns, SummaryRow};
use qualnav_experiments::{
    NoObserver, QUICK_LENGTH_M, TrialResult, TrialSpec, discover, run_trial_on,
};
use qualnav_sim::render::Gpu;

use crate::progress::TrialBars;
use rerun_plan::{RerunPlan, record_trial, with_rerun_help};

mod rerun_plan;
use qualnav_scenes::Scene;

/// What `qualnav batch --help` adds below the options.
const BATCH_HELP: &str = "\
Each trial file (experiments/*.toml) names a world (scenes/*.toml), a camera, the taught
path (waypoints) with teaching speeds, replay speeds, a start perturbation, the base's
latency and limits, navigator overrides, and the paper's reported numbers. For each trial
a simulated person drives the path while the navigator learns it from the rendered camera;
then the robot is put back at the start (plus the perturbation) and the navigator replays
the route from the images alone, until it finishes, is lost, or the trial's simulated-time
limit runs out. Error = distance from the replayed ground-truth position to the taught
ground-truth path.

Writes OUT/summary.md (paper vs measured table) and per trial OUT/<trial>/: summary.md
(the trial's numbers and plots), metrics.json, trajectory.csv, decisions.csv,
trajectory.png (Figs. 6/9), error.png, mse.png (MSE vs frame with the milestones, Fig. 5),
features.png (normalized feature coordinates vs frame and the decision space, Fig. 8), and
with --rerun recording.rrd. Files are written atomically (temporary file + rename); a
trial's metrics.json appears last.

Examples:
  qualnav batch                          every experiments/*.toml into results/
  qualnav batch --quick --out /tmp/q     smoke run: each trial cut to its first 3 m
  qualnav batch --seeds 3 --out /tmp/s   each trial with 3 noise seeds, and how many finished
  qualnav batch --jobs 1                 one trial at a time (e.g. to time each trial alone)
  qualnav batch experiments/indoor-lab.toml
  qualnav batch --quick --rerun          ... and a Rerun recording per trial (feature rerun)

Rendering needs a wgpu adapter; without a GPU, Mesa's llvmpipe/lavapipe (choose with
WGPU_BACKEND=gl|vulkan, WGPU_ADAPTER_NAME). Exit status is non-zero when a trial file is
bad or a trial could not run; a replay that gets lost is a result, not an error.";

/// What `qualnav run --help` adds below the options.
const RUN_HELP: &str = "\
Writes DIR/<trial>/{summary.md, metrics.json, trajectory.csv, decisions.csv,
trajectory.png, error.png, mse.png, features.png} and prints the measured numbers beside
the paper's.

Examples:
  qualnav run experiments/indoor-lab.toml --out results
  qualnav run experiments/indoor-lab.toml --quick --rerun lab.rrd     then: rerun lab.rrd
  qualnav run experiments/indoor-lab.toml --quick --rerun-spawn       live in the viewer
(the last two with the `rerun` feature)";

/// Run the paper's trials in simulation and write a results directory.
#[derive(ClapArgs)]
#[command(after_long_help = with_rerun_help(BATCH_HELP))]
pub struct Args {
    /// Trial files; default: every *.toml in experiments/.
    trials: Vec<PathBuf>,
    /// Results directory.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Cut every trial to its first 3 m (a smoke run; not comparable with the paper).
    #[arg(long)]
    quick: bool,
    /// Run each trial N times with the sensor-noise seeds S, S+1, …, S+N-1 (S: the trial
    /// file's `seed`), into OUT/<trial>/seed-<seed>/; summary.md then also counts, per
    /// trial, the seeds that finished. Outdoor trials sit near the edge of failure, so one
    /// seed is not a verdict.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    seeds: u32,
    /// Trials run at once, each on its own rendering device (under GL all on one: two GL
    /// devices drawing at once in one process crash Mesa's llvmpipe now and then)
    /// [default: the number of CPU cores]. Results do not depend on it (a trial's numbers
    /// and files are the same with any N); each trial's wall time does, as trials share the machine. On Mesa's
    /// software rasterisers two at once on two cores finish a batch sooner than one
    /// (rendering leaves a core partly idle while the navigator and physics run). With
    /// N > 1 the longest trials (by their expected frames) start first.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    jobs: Option<u32>,
    /// Record each trial to OUT/<trial>/recording.rrd (Rerun; open with `rerun FILE`).
    #[cfg(feature = "rerun")]
    #[arg(long)]
    rerun: bool,
    /// Log the camera image and features every N-th frame only (poses and scalars every
    /// frame).
    #[cfg(feature = "rerun")]
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    rerun_every: u32,
}

/// Run one trial (teach then replay in simulation) and write its results.
#[derive(ClapArgs)]
#[command(after_long_help = with_rerun_help(RUN_HELP))]
pub struct RunArgs {
    /// The trial file.
    trial: PathBuf,
    /// Results directory (the trial's files go to DIR/<trial>/).
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Cut the trial to its first 3 m.
    #[arg(long)]
    quick: bool,
    /// Record the trial to this Rerun file (.rrd; open with `rerun FILE`).
    #[cfg(feature = "rerun")]
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
    /// Spawn the Rerun viewer (`rerun` on PATH) and stream the trial to it live.
    #[cfg(feature = "rerun")]
    #[arg(long)]
    rerun_spawn: bool,
    /// Log the camera image and features every N-th frame only (poses and scalars every
    /// frame).
    #[cfg(feature = "rerun")]
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    rerun_every: u32,
}

/// Loads every trial file and its world, and checks that `out` can take the results,
/// before any trial runs: a typo in the last of ten files is reported in a second, not
/// after an hour of simulation. Reports every bad file, not only the first. The worlds
/// loaded here are the ones the trials run in.
fn load_all(paths: &[PathBuf], out: &Path) -> anyhow::Result<Vec<(TrialSpec, Scene)>> {
    let mut specs = Vec::new();
    let mut problems = Vec::new();
    for p in paths {
        match TrialSpec::load(p) {
            Ok(spec) => match Scene::load(spec.scene_path()) {
                Ok(scene) => specs.push((spec, scene)),
                Err(e) => problems.push(format!("trial file {}: world: {e}", p.display())),
            },
            Err(e) => problems.push(format!("trial file {}: {e}", p.display())),
        }
    }
    if let Err(e) = qualnav_files::check_writable_dir(out) {
        problems.push(format!("--out: {e}"));
    }
    match problems.as_slice() {
        [] => {}
        [one] => bail!("{one}"),
        many => bail!(
            "{} problems, nothing was run:\n  {}",
            many.len(),
            many.join("\n  ")
        ),
    }
    let mut names: Vec<&str> = specs.iter().map(|(s, _)| s.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!(
            "two trial files have the name {:?}; each trial needs its own results directory",
            w[0]
        );
    }
    Ok(specs)
}

/// What every trial of a batch (or the one of `run`) shares: where its results go, and
/// how it is run and recorded.
struct TrialPlan<'a> {
    out: &'a Path,
    quick: bool,
    rerun: &'a RerunPlan,
}

/// Who runs a trial: a worker with its rendering device and its progress bar.
struct Worker<'a> {
    gpu: &'a Arc<Gpu>,
    bars: &'a TrialBars,
    slot: usize,
}

/// Runs one trial and writes its directory; `label` starts its result line, which goes
/// out through the worker's bars, like every other line about it.
fn run_one_trial(
    spec: &TrialSpec,
    scene: &Scene,
    label: &str,
    plan: &TrialPlan,
    worker: &Worker,
) -> anyhow::Result<TrialResult> {
    let TrialPlan { out, quick, rerun } = *plan;
    let Worker { gpu, bars, slot } = *worker;
    let spec = if quick {
        spec.quick(QUICK_LENGTH_M)
    } else {
        spec.clone()
    };
    let dir = out.join(&spec.name);
    // The trial's files are written into a staging directory beside `dir` and moved
    // into place together: `dir` holds one complete run or nothing, never a mix.
    let staged = StagedDir::begin(&dir).with_context(|| format!("preparing {}", dir.display()))?;
    let context = || format!("trial {} ({})", spec.name, spec.file.display());
    let (result, recording) = if rerun.wanted() {
        record_trial(gpu, &spec, scene, quick, staged.path(), rerun, &mut |p| {
            bars.update(slot, p)
        })?
    } else {
        let result = run_trial_on(
            gpu,
            &spec,
            scene,
            quick,
            &mut |p| bars.update(slot, p),
            &mut NoObserver,
            Instant::now(),
        )
        .with_context(context)?;
        (result, None)
    };
    // The trial's summary links the recording: by name inside its directory.
    let link = recording
        .as_deref()
        .map(|p| p.strip_prefix(staged.path()).unwrap_or(p));
    report::write_trial_with_recording(staged.path(), &result, link)
        .with_context(|| format!("writing {}", dir.display()))?;
    let staging = staged.path().to_path_buf();
    staged
        .commit()
        .with_context(|| format!("writing {}", dir.display()))?;
    // A recording made inside the staging directory now lies in `dir`.
    let recording = recording.map(|p| match p.strip_prefix(&staging) {
        Ok(inside) => dir.join(inside),
        Err(_) => p,
    });
    if let Some(p) = &recording {
        bars.say(&format!(
            "{label}: Rerun recording {} (open it with `rerun {}`)",
            p.display(),
            p.display()
        ));
    }
    let m = &result.metrics;
    let [paper_max, paper_final] = result.paper.errors_text();
    bars.say(&format!(
        "{label}: {} ({}/{} segments, {} stops), max error {:.3} m, final {:.3} m, {:.0} % < 0.2 m; paper: {} max {} final {}; {:.0} s wall -> {}",
        result.replay.outcome.as_str(),
        result.replay.segments_reached,
        result.replay.segments,
        result.replay.stops,
        m.max_error_m,
        m.final_error_m,
        100.0 * m.share_below_0_2_m,
        result.paper.outcome_text(),
        paper_max,
        paper_final,
        result.wall.total_s,
        dir.display()
    ));
    Ok(result)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    #[cfg(feature = "rerun")]
    let plan = RerunPlan {
        per_trial_file: args.rerun,
        every: args.rerun_every,
        ..RerunPlan::default()
    };
    #[cfg(not(feature = "rerun"))]
    let plan = RerunPlan::default();
    let paths = if args.trials.is_empty() {
        let dir = Path::new("experiments");
        let found = discover(dir).with_context(|| {
            format!(
                "listing {} (run from the repository root, or name trial files)",
                dir.display()
            )
        })?;
        if found.is_empty() {
            bail!("no trial files (*.toml) in {}", dir.display());
        }
        found
    } else {
        args.trials.clone()
    };
    interrupt::remove_temporaries_on_signal();
    let specs = load_all(&paths, &args.out)?;
    // Each trial once, or once per seed (trial index, the run's spec).
    let runs: Vec<(usize, TrialSpec)> = specs
        .iter()
        .enumerate()
        .flat_map(|(i, (spec, _))| {
            (0..args.seeds as u64).map(move |k| {
                let mut run = spec.clone();
                if args.seeds > 1 {
                    run.seed = spec.seed.wrapping_add(k);
                    run.name = format!("{}/seed-{}", spec.name, run.seed);
                }
                (i, run)
            })
        })
        .collect();
    let started = Instant::now();
    let n = runs.len();
    let jobs = args
        .jobs
        .map_or_else(default_jobs, |j| j as usize)
        .clamp(1, n.max(1));
    let bars = TrialBars::new(n, jobs);
    let plan = TrialPlan {
        out: &args.out,
        quick: args.quick,
        rerun: &plan,
    };
    let run_at = |i: usize, slot: usize, gpu: Result<&Arc<Gpu>, &str>| {
        let (trial, spec) = &runs[i];
        let label = format!("[{}/{n}] {}", i + 1, spec.name);
        bars.start(
            slot,
            &format!("{label} ({} m)", format_len(spec, args.quick)),
        );
        let result = match gpu {
            Ok(gpu) => {
                let worker = Worker {
                    gpu,
                    bars: &bars,
                    slot,
                };
                run_one_trial(spec, &specs[*trial].1, &label, &plan, &worker)
                    .map_err(|e| format!("{e:#}"))
            }
            Err(e) => Err(format!("rendering device: {e}")),
        };
        if let Err(e) = &result {
            bars.say(&format!("{label}: error: {e}"));
        }
        bars.done(slot);
        result
    };
    // With trials running at once, longest first: a long one taken last would run alone
    // at the end while the other cores idle. One at a time, in the files' order.
    let mut order: Vec<usize> = (0..n).collect();
    if jobs > 1 {
        let frames: Vec<f64> = runs
            .iter()
            .map(|(_, spec)| match args.quick {
                true => spec.quick(QUICK_LENGTH_M).expected_frames(),
                false => spec.expected_frames(),
            })
            .collect();
        order.sort_by(|&a, &b| frames[b].total_cmp(&frames[a]));
    }
    let results = run_in_parallel(&order, jobs, run_at);
    let failed: Vec<String> = runs
        .iter()
        .zip(&results)
        .filter(|(_, r)| r.is_err())
        .map(|((_, spec), _)| spec.name.clone())
        .collect();
    bars.finish();
    let adapter = results
        .iter()
        .find_map(|r| r.as_ref().ok().map(|r| r.adapter.clone()))
        .unwrap_or_else(|| "—".into());
    let rows: Vec<SummaryRow> = runs
        .iter()
        .zip(&results)
        .map(|((_, spec), r)| match r {
            Ok(r) => SummaryRow::Ran(r),
            Err(error) => SummaryRow::Failed {
                name: spec.name.clone(),
                paper: spec.paper.clone(),
                error: error.clone(),
            },
        })
        .collect();
    let wall_s = started.elapsed().as_secs_f64();
    let mut summary = report::summary_md(&rows, args.quick, wall_s, jobs, &adapter);
    if args.seeds > 1 {
        let groups: Vec<SeedRuns> = specs
            .iter()
            .enumerate()
            .map(|(i, (spec, _))| SeedRuns {
                name: spec.name.clone(),
                paper: spec.paper.clone(),
                runs: runs
                    .iter()
                    .zip(&results)
                    .filter(|((trial, _), _)| *trial == i)
                    .map(|((_, run), r)| (run.seed, r.as_ref().map_err(String::as_str)))
                    .collect(),
            })
            .collect();
        summary.push_str(&report::seeds_md(&groups));
    }
    let path = args.out.join("summary.md");
    // Every trial may have failed before making its directory: the summary still goes out.
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    qualnav_files::write_atomic(&path, summary.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    note!(
        "batch: {n} trials in {wall_s:.0} s wall, {jobs} at a time; summary {}",
        path.display()
    );
    if !failed.is_empty() {
        bail!(
            "{} of {n} trials did not run: {}",
            failed.len(),
            failed.join(", ")
        );
    }
    Ok(())
}

fn format_len(spec: &TrialSpec, quick: bool) -> String {
    let full = spec.path_length_m();
    if quick && full > QUICK_LENGTH_M {
        format!("{QUICK_LENGTH_M:.1} of {full:.1}")
    } else {
        format!("{full:.1}")
    }
}

pub fn run_single(args: RunArgs) -> anyhow::Result<()> {
    interrupt::remove_temporaries_on_signal();
    let (spec, scene) = load_all(std::slice::from_ref(&args.trial), &args.out)?
        .pop()
        .expect("one trial file gives one trial");
    #[cfg(feature = "rerun")]
    let plan = RerunPlan {
        file: args.rerun.clone(),
        spawn: args.rerun_spawn,
        every: args.rerun_every,
        ..RerunPlan::default()
    };
    #[cfg(not(feature = "rerun"))]
    let plan = RerunPlan::default();
    plan.check()?;
    let bars = TrialBars::new(1, 1);
    bars.start(
        0,
        &format!("{} ({} m)", spec.name, format_len(&spec, args.quick)),
    );
    let gpu = Gpu::shared()?;
    let plan = TrialPlan {
        out: &args.out,
        quick: args.quick,
        rerun: &plan,
    };
    let worker = Worker {
        gpu: &gpu,
        bars: &bars,
        slot: 0,
    };
    let result = run_one_trial(&spec, &scene, &spec.name, &plan, &worker);
    bars.finish();
    result.map(|_| ())
}

fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs `run(i, slot, device)` for every i in `order` on `jobs` worker threads
/// (slots), each with its own rendering device where the driver allows it (slot 0 the
/// process's shared one; `Gpu::for_another_worker`), taking the next i of `order` as it
/// becomes free; the results in the order of i (`order` is a permutation of 0..n).
/// Separate devices let two trials render at once: on Mesa's Vulkan each has its own
/// queue and rasteriser threads.
fn run_in_parallel(
    order: &[usize],
    jobs: usize,
    run: impl Fn(usize, usize, Result<&Arc<Gpu>, &str>) -> Result<TrialResult, String> + Sync,
) -> Vec<Result<TrialResult, String>> {
    let n = order.len();
    let next = AtomicUsize::new(0);
    let results: Vec<Mutex<Option<Result<TrialResult, String>>>> =
        (0..n).map(|_| Mutex::new(None)).collect();
    std::thread::scope(|scope| {
        for slot in 0..jobs {
            let (next, results, run) = (&next, &results, &run);
            scope.spawn(move || {
                let gpu = if slot == 0 {
                    Gpu::shared()
                } else {
                    Gpu::for_another_worker()
                }
                .map_err(|e| e.to_string());
                while let Some(&i) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                    let result = run(i, slot, gpu.as_ref().map_err(String::as_str));
                    *results[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(result);
                }
            });
        }
    });
    results
        .into_iter()
        .map(|r| {
            r.into_inner()
                .unwrap_or_else(|e| e.into_inner())
                .expect("every trial index is taken by a worker")
        })
        .collect()
}
