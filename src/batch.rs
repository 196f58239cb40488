//! `qualnav batch` and `qualnav run`: the paper's trials (§V) in simulation, teach then
//! replay, measured against ground truth, with the paper's numbers beside ours
//! (crate `qualnav-experiments`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use clap::Args as ClapArgs;
use qualnav_experiments::report::{self, SummaryRow};
use qualnav_experiments::{Progress, QUICK_LENGTH_M, TrialSpec, discover, run_trial};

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
features.png (normalized feature coordinates vs frame and the decision space, Fig. 8).
Files are written atomically (temporary file + rename); a trial's metrics.json appears
last.

Examples:
  qualnav batch                          every experiments/*.toml into results/
  qualnav batch --quick --out /tmp/q     smoke run: each trial cut to its first 3 m
  qualnav batch experiments/indoor-lab.toml

Rendering needs a wgpu adapter; without a GPU, Mesa's llvmpipe/lavapipe (choose with
WGPU_BACKEND=gl|vulkan, WGPU_ADAPTER_NAME). Exit status is non-zero when a trial file is
bad or a trial could not run; a replay that gets lost is a result, not an error.";

/// What `qualnav run --help` adds below the options.
const RUN_HELP: &str = "\
Writes DIR/<trial>/{summary.md, metrics.json, trajectory.csv, decisions.csv,
trajectory.png, error.png, mse.png, features.png} and prints the measured numbers beside
the paper's.

Example:
  qualnav run experiments/indoor-lab.toml --out results";

/// Run the paper's trials in simulation and write a results directory.
#[derive(ClapArgs)]
#[command(after_long_help = BATCH_HELP)]
pub struct Args {
    /// Trial files; default: every *.toml in experiments/.
    trials: Vec<PathBuf>,
    /// Results directory.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Cut every trial to its first 3 m (a smoke run; not comparable with the paper).
    #[arg(long)]
    quick: bool,
}

/// Run one trial (teach then replay in simulation) and write its results.
#[derive(ClapArgs)]
#[command(after_long_help = RUN_HELP)]
pub struct RunArgs {
    /// The trial file.
    trial: PathBuf,
    /// Results directory (the trial's files go to DIR/<trial>/).
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Cut the trial to its first 3 m.
    #[arg(long)]
    quick: bool,
}

/// Prints progress on stderr at most every two seconds, and at every phase change.
struct Reporter {
    label: String,
    last: Option<Instant>,
    last_phase: &'static str,
}

impl Reporter {
    fn report(&mut self, p: &Progress) {
        let due = self.last.is_none_or(|t| t.elapsed().as_secs_f64() >= 2.0)
            || p.phase != self.last_phase;
        if !due {
            return;
        }
        self.last = Some(Instant::now());
        self.last_phase = p.phase;
        if p.phase == "replay" {
            eprintln!(
                "{} replay: segment {}/{}, frame {}, sim {:.1}/{:.0} s",
                self.label, p.segment, p.segments, p.frame, p.sim_time_s, p.sim_time_limit_s
            );
        } else {
            eprintln!(
                "{} teach: segment {}, frame {}, sim {:.1} s",
                self.label, p.segment, p.frame, p.sim_time_s
            );
        }
    }
}

fn load_all(paths: &[PathBuf]) -> anyhow::Result<Vec<TrialSpec>> {
    let mut specs = Vec::new();
    for p in paths {
        specs.push(TrialSpec::load(p).with_context(|| format!("trial file {}", p.display()))?);
    }
    let mut names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
    names.sort();
    if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
        bail!(
            "two trial files have the name {:?}; each trial needs its own results directory",
            w[0]
        );
    }
    Ok(specs)
}

fn run_one_trial(
    spec: &TrialSpec,
    label: String,
    out: &Path,
    quick: bool,
) -> anyhow::Result<qualnav_experiments::TrialResult> {
    let spec = if quick {
        spec.quick(QUICK_LENGTH_M)
    } else {
        spec.clone()
    };
    let mut reporter = Reporter {
        label,
        last: None,
        last_phase: "",
    };
    let result = run_trial(&spec, quick, &mut |p| reporter.report(p))
        .with_context(|| format!("trial {} ({})", spec.name, spec.file.display()))?;
    let dir = out.join(&result.name);
    report::write_trial(&dir, &result).with_context(|| format!("writing {}", dir.display()))?;
    let m = &result.metrics;
    eprintln!(
        "{}: {} ({}/{} segments, {} stops), max error {:.3} m, final {:.3} m, {:.0} % < 0.2 m; paper: {} max {} final {}; {:.0} s wall -> {}",
        result.name,
        result.replay.outcome.as_str(),
        result.replay.segments_reached,
        result.replay.segments,
        result.replay.stops,
        m.max_error_m,
        m.final_error_m,
        100.0 * m.share_below_0_2_m,
        if result.paper.outcome.is_empty() {
            "—"
        } else {
            &result.paper.outcome
        },
        result
            .paper
            .max_error_m
            .map_or("—".into(), |v| format!("{v} m")),
        result
            .paper
            .final_error_m
            .map_or("—".into(), |v| format!("{v} m")),
        result.wall.total_s,
        dir.display()
    );
    Ok(result)
}

pub fn run(args: Args) -> anyhow::Result<()> {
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
    let specs = load_all(&paths)?;
    let started = Instant::now();
    let n = specs.len();
    let mut results = Vec::new();
    let mut failed = Vec::new();
    for (i, spec) in specs.iter().enumerate() {
        let label = format!("[{}/{n}] {}", i + 1, spec.name);
        eprintln!(
            "{label}: {} m, scene {}",
            format_len(spec, args.quick),
            spec.scene_path().display()
        );
        match run_one_trial(spec, label, &args.out, args.quick) {
            Ok(r) => results.push(Ok(r)),
            Err(e) => {
                eprintln!("error: {e:#}");
                failed.push(spec.name.clone());
                results.push(Err((
                    spec.name.clone(),
                    spec.paper.clone(),
                    format!("{e:#}"),
                )));
            }
        }
    }
    let adapter = results
        .iter()
        .find_map(|r| r.as_ref().ok().map(|r| r.adapter.clone()))
        .unwrap_or_else(|| "—".into());
    let rows: Vec<SummaryRow> = results
        .iter()
        .map(|r| match r {
            Ok(r) => SummaryRow::Ran(r),
            Err((name, paper, error)) => SummaryRow::Failed {
                name: name.clone(),
                paper: paper.clone(),
                error: error.clone(),
            },
        })
        .collect();
    let wall_s = started.elapsed().as_secs_f64();
    let summary = report::summary_md(&rows, args.quick, wall_s, &adapter);
    let path = args.out.join("summary.md");
    report::write_atomic(&path, summary.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!(
        "batch: {n} trials in {wall_s:.0} s wall; summary {}",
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
    let spec = TrialSpec::load(&args.trial)
        .with_context(|| format!("trial file {}", args.trial.display()))?;
    let label = spec.name.clone();
    run_one_trial(&spec, label, &args.out, args.quick).map(|_| ())
}
