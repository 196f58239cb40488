//! `qualnav sweep`: one trial over a grid of settings × seeds — start offsets, speeds,
//! light, camera, navigator knobs — on this machine with N worker processes, or planned
//! here and run as a Slurm job array (crate `qualnav-experiments`, module `sweep`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Process, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::{Args as ClapArgs, Subcommand};
use qualnav_experiments::Progress;
use qualnav_experiments::sweep::plan::PlanFile;
use qualnav_experiments::sweep::report::{self, Collected};
use qualnav_experiments::sweep::{Plan, RunState, SweepFile, store};

use crate::console::{note, outln};
use crate::{interrupt, progress};

const SWEEP_HELP: &str = "\
A sweep file (experiments/sweeps/*.toml) names a base trial and the axes to vary, each a
trial field by its dotted path (replay.start_offset.lateral_m, camera.preset,
nav.replay.lost_timeout_s, nav.teach.max_features) or a field of the trial's world
(scene.lighting.sun_elevation_deg, scene.lighting.clouds.cover), with a list of values or
a range; several fields may change together (e.g. the light from noon to dusk). Each cell
of the grid (or of a seeded random sample of it) runs `seeds` times with the seeds S,
S+1, … (S: the trial's seed). Every run's trial and world are checked before any runs:
an unknown field, a wrong type or a value the trial would refuse is reported with the
sweep file's line.

DIR holds plan.json (the run list), runs/NNNNN/ (one finished run each, moved into place
complete: result.json, trial.json), logs/NNNNN.log, and the reports: runs.csv (one row per
run, with its feature census in counts), summary.md (success rate per cell with its 95 %
Wilson interval, median errors, the census pooled over the cell),
success-<axis>.png, success-<x>-<y>.png (heatmap), max-error.png, final-error.png.

The sweep is resumable: a finished run is never run again, and a run cut off by Ctrl-C
or kill -9 leaves nothing that looks finished; run the same command again to complete
it. DIR holds one plan: changing the sweep file, the trial, its world or the flags and
reusing DIR is refused.

Examples:
  qualnav sweep experiments/sweeps/lab-start-offset.toml --out /tmp/lab
  qualnav sweep experiments/sweeps/lab-start-offset.toml --out /tmp/q --quick --seeds 1
  qualnav sweep plan experiments/sweeps/lab-start-offset.toml --out /shared/lab
  sbatch --array=0-47%8 experiments/slurm/sweep.sbatch /shared/lab 1
  qualnav sweep collect /shared/lab
(experiments/slurm/README.md: running sweeps on a Slurm cluster.)";

/// Run a trial over a grid of settings × seeds; plan, run shards, collect (Slurm).
#[derive(ClapArgs)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    after_long_help = SWEEP_HELP
)]
pub struct Args {
    #[command(subcommand)]
    command: Option<SweepCommand>,
    /// The sweep file.
    #[arg(required = true)]
    sweep: Option<PathBuf>,
    /// The sweep's directory (plan, runs, reports).
    #[arg(long, value_name = "DIR", required = true)]
    out: Option<PathBuf>,
    /// Worker processes [default: what this machine runs usefully; see --help].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=256))]
    jobs: Option<u32>,
    #[command(flatten)]
    plan: PlanFlags,
}

#[derive(ClapArgs)]
struct PlanFlags {
    /// Cut every run to its first 3 m (a smoke version of the sweep).
    #[arg(long)]
    quick: bool,
    /// Runs per cell, instead of the sweep file's `seeds`.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1000))]
    seeds: Option<u32>,
}

#[derive(Subcommand)]
enum SweepCommand {
    /// Write DIR/plan.json, every run with its index, and print the sbatch line.
    Plan {
        /// The sweep file.
        sweep: PathBuf,
        /// The sweep's directory.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        #[command(flatten)]
        plan: PlanFlags,
    },
    /// Run runs I…I+K−1 of a planned sweep (one Slurm array task); finished ones are skipped.
    Run {
        /// The sweep's directory (made by `sweep plan`).
        dir: PathBuf,
        /// First run [default: $SLURM_ARRAY_TASK_ID × K].
        #[arg(long, value_name = "I")]
        index: Option<usize>,
        /// How many runs.
        #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
        count: u64,
    },
    /// Merge the runs into runs.csv, summary.md and plots; list missing or failed runs.
    Collect {
        /// The sweep's directory.
        dir: PathBuf,
    },
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if args.command.is_none() {
        stop_workers_on_signal();
    }
    interrupt::remove_temporaries_on_signal();
    match args.command {
        Some(SweepCommand::Plan { sweep, out, plan }) => plan_only(&sweep, &out, &plan),
        Some(SweepCommand::Run { dir, index, count }) => run_shard(&dir, index, count as usize),
        Some(SweepCommand::Collect { dir }) => collect(&dir),
        None => {
            let (Some(sweep), Some(out)) = (args.sweep, args.out) else {
                bail!("give a sweep file and --out DIR (see qualnav sweep --help)");
            };
            let jobs = args.jobs.map_or_else(default_jobs, |j| j as usize);
            local(&sweep, &out, &args.plan, jobs)
        }
    }
}

/// Worker processes when `--jobs` is not given. Each run renders on Mesa's llvmpipe,
/// which spreads a frame over every core; but physics and navigation are serial, so a
/// second process fills the cores while the first is not rendering. More processes than
/// cores gains nothing and costs memory (docs/performance.md, "Sweep workers").
fn default_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn make_plan(sweep: &Path, out: &Path, flags: &PlanFlags) -> anyhow::Result<Plan> {
    let file = SweepFile::load(sweep)?;
    let plan = Plan::make(&file, out, flags.quick, flags.seeds)?;
    qualnav_files::check_writable_dir(out).context("--out")?;
    Ok(plan)
}

fn plan_only(sweep: &Path, out: &Path, flags: &PlanFlags) -> anyhow::Result<()> {
    let plan = make_plan(sweep, out, flags)?;
    let written = plan.save_or_check(out)?;
    let n = plan.runs.len();
    outln!(
        "{} {n} runs ({} cells × {} seeds) in {}",
        if written == PlanFile::Written {
            "planned"
        } else {
            "already planned:"
        },
        plan.cells(),
        plan.seeds,
        out.join(qualnav_experiments::sweep::plan::PLAN_FILE)
            .display()
    )?;
    // One run per task up to a thousand tasks (a common MaxArraySize), then shards.
    let per_task = n.div_ceil(1000).max(1);
    let tasks = n.div_ceil(per_task);
    outln!(
        "on this machine:   qualnav sweep {} --out {}{}",
        sweep.display(),
        out.display(),
        flag_text(flags)
    )?;
    outln!(
        "on a Slurm cluster: mkdir -p {d}/logs && sbatch --array=0-{}%16 --output={d}/logs/slurm-%A_%a.out experiments/slurm/sweep.sbatch {d} {per_task}",
        tasks - 1,
        d = out.display()
    )?;
    outln!("then:              qualnav sweep collect {}", out.display())?;
    Ok(())
}

fn flag_text(flags: &PlanFlags) -> String {
    let mut s = String::new();
    if flags.quick {
        s.push_str(" --quick");
    }
    if let Some(n) = flags.seeds {
        s.push_str(&format!(" --seeds {n}"));
    }
    s
}

/// One line about a run's result.
fn run_line(plan: &Plan, state: &RunState, index: usize) -> String {
    let run = &plan.runs[index];
    let cell = plan.cell_labels(run).join(", ");
    match state {
        RunState::Finished(r) => format!(
            "run {index} ({cell}, seed {}): {} ({}/{} segments, {} stops), max error {:.3} m, final {:.3} m, {:.0} s",
            run.seed,
            r.outcome,
            r.segments_reached,
            r.segments,
            r.stops,
            r.max_error_m,
            r.final_error_m,
            r.wall_s
        ),
        RunState::Failed(m) => format!("run {index} ({cell}, seed {}): error: {m}", run.seed),
        RunState::Missing => format!("run {index} ({cell}, seed {}): not finished", run.seed),
    }
}

fn run_shard(dir: &Path, index: Option<usize>, count: usize) -> anyhow::Result<()> {
    let plan = Plan::load(dir)?;
    let first = match index {
        Some(i) => i,
        None => {
            let task = std::env::var("SLURM_ARRAY_TASK_ID").map_err(|_| {
                anyhow::anyhow!("give --index I (or run inside a Slurm array job, which sets SLURM_ARRAY_TASK_ID)")
            })?;
            let task: usize = task
                .trim()
                .parse()
                .with_context(|| format!("SLURM_ARRAY_TASK_ID = {task:?} is not a task number"))?;
            task * count
        }
    };
    let n = plan.runs.len();
    if first >= n {
        bail!("run {first} is past the plan's {n} runs (0 to {})", n - 1);
    }
    let last = (first + count).min(n);
    let mut failed = Vec::new();
    for index in first..last {
        if let state @ RunState::Finished(_) = store::state(dir, index) {
            note!("{} (already finished)", run_line(&plan, &state, index));
            continue;
        }
        let mut last_note = Instant::now();
        let mut progress = |p: &Progress| {
            if last_note.elapsed() >= Duration::from_secs(10) {
                last_note = Instant::now();
                note!(
                    "run {index}: {} segment {}/{}, frame {}, sim {:.0} s",
                    p.phase,
                    p.segment,
                    p.segments,
                    p.frame,
                    p.sim_time_s
                );
            }
        };
        let state = match store::execute(&plan, dir, index, &mut progress) {
            Ok(r) => RunState::Finished(Box::new(r)),
            Err(e) => {
                failed.push(index);
                RunState::Failed(e.to_string())
            }
        };
        note!("{}", run_line(&plan, &state, index));
    }
    if !failed.is_empty() {
        bail!(
            "{} of {} runs failed: {}",
            failed.len(),
            last - first,
            report::index_ranges(&failed)
        );
    }
    Ok(())
}

fn collect(dir: &Path) -> anyhow::Result<()> {
    let c = Collected::read(dir)?;
    let files = report::write_reports(&c, dir)?;
    let done = c.records().count();
    let finished = c.records().filter(|r| r.finished()).count();
    outln!(
        "{}: {done} of {} runs have a result ({finished} finished the route); wrote {}",
        c.plan.name,
        c.plan.runs.len(),
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    if !c.complete() {
        bail!(
            "{} runs failed, {} not run; to run just those:\n{}",
            c.failed().len(),
            c.missing().len(),
            report::rerun_commands(&c, dir)
        );
    }
    Ok(())
}

/// The workers' process ids, for the signal handler.
static WORKERS: std::sync::Mutex<Vec<u32>> = std::sync::Mutex::new(Vec::new());

/// On Ctrl-C or SIGTERM, the local sweep passes SIGTERM to its workers and gives them a
/// few seconds to remove their unfinished run directories (their own handler), then
/// removes its own temporaries and exits with 130. (A `kill -9` of the sweep kills the
/// workers through `die_with_parent`; the next run there clears what they left.)
fn stop_workers_on_signal() {
    let _ = ctrlc::set_handler(|| {
        let pids = WORKERS.lock().map(|w| w.clone()).unwrap_or_default();
        for &pid in &pids {
            // SAFETY: kill(2) on a child of ours; a stale pid was reaped by us only
            // after we removed it from WORKERS.
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGTERM) };
        }
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline && pids.iter().any(|&p| is_running(p)) {
            std::thread::sleep(Duration::from_millis(20));
        }
        let removed = qualnav_files::remove_live_temps();
        note!(
            "interrupted: {} worker(s) stopped, {removed} unfinished output(s) removed; run the same command to resume",
            pids.len()
        );
        std::process::exit(130);
    });
}

/// Whether process `pid` is running (not gone, not a zombie waiting to be reaped).
fn is_running(pid: u32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
        stat.rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X")
    })
}

/// A worker: the child process running one run.
struct Worker {
    index: usize,
    child: Child,
}

fn spawn_worker(dir: &Path, index: usize) -> anyhow::Result<Worker> {
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("creating {}", logs.display()))?;
    let log_path = logs.join(format!("{index:05}.log"));
    let log = std::fs::File::create(&log_path)
        .with_context(|| format!("creating {}", log_path.display()))?;
    let mut command = Process::new(own_executable()?);
    command
        .args(["sweep", "run"])
        .arg(dir)
        .args(["--index", &index.to_string(), "--count", "1"])
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log);
    die_with_parent(&mut command);
    let child = command
        .spawn()
        .with_context(|| format!("starting the worker for run {index}"))?;
    if let Ok(mut w) = WORKERS.lock() {
        w.push(child.id());
    }
    Ok(Worker { index, child })
}

/// The executable every worker runs: this process's own. On Linux that is
/// `/proc/self/exe`, which names the file this process was started from even after a
/// rebuild replaced it at its path, so that a long sweep's later runs use the same
/// build as its first (and do not fail while the new file is being written).
fn own_executable() -> anyhow::Result<std::path::PathBuf> {
    #[cfg(target_os = "linux")]
    {
        let proc_exe = Path::new("/proc/self/exe");
        if proc_exe.exists() {
            return Ok(proc_exe.to_path_buf());
        }
    }
    std::env::current_exe().context("finding this qualnav's executable")
}

/// A worker must not outlive the sweep: after a `kill -9` of the sweep, an orphaned run
/// would race the rerun for the same run directory.
#[cfg(target_os = "linux")]
fn die_with_parent(command: &mut Process) {
    use std::os::unix::process::CommandExt;
    // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        command.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_command: &mut Process) {}

fn local(sweep: &Path, out: &Path, flags: &PlanFlags, jobs: usize) -> anyhow::Result<()> {
    let plan = make_plan(sweep, out, flags)?;
    plan.save_or_check(out)?;
    let n = plan.runs.len();
    let todo: Vec<usize> = (0..n)
        .filter(|&i| !matches!(store::state(out, i), RunState::Finished(_)))
        .collect();
    let jobs = jobs.min(todo.len()).max(1);
    note!(
        "sweep {}: {n} runs ({}); {} finished before, {} to run with {jobs} worker(s); logs in {}",
        plan.name,
        plan.shape(),
        n - todo.len(),
        todo.len(),
        out.join("logs").display()
    );
    let bar = progress::counter(n as u64, (n - todo.len()) as u64, "runs");
    let mut queue = todo.into_iter();
    let mut running: Vec<Worker> = Vec::new();
    let mut failed = Vec::new();
    let mut finished_here = 0;
    loop {
        while running.len() < jobs
            && let Some(index) = queue.next()
        {
            running.push(spawn_worker(out, index)?);
        }
        if running.is_empty() {
            break;
        }
        std::thread::sleep(Duration::from_millis(200));
        let mut k = 0;
        while k < running.len() {
            if running[k].child.try_wait()?.is_none() {
                k += 1;
                continue;
            }
            let worker = running.swap_remove(k);
            if let Ok(mut w) = WORKERS.lock() {
                w.retain(|&pid| pid != worker.child.id());
            }
            let state = store::state(out, worker.index);
            match &state {
                RunState::Finished(_) => finished_here += 1,
                _ => failed.push(worker.index),
            }
            let state = match state {
                RunState::Missing => RunState::Failed(format!(
                    "the worker ended without a result; see {}",
                    out.join("logs")
                        .join(format!("{:05}.log", worker.index))
                        .display()
                )),
                s => s,
            };
            let done = finished_here + failed.len();
            progress::say(
                &bar,
                &format!("[{done}] {}", run_line(&plan, &state, worker.index)),
            );
            bar.inc(1);
            bar.set_message(format!("{} failed", failed.len()));
        }
    }
    bar.finish_and_clear();
    failed.sort_unstable();
    note!(
        "sweep {}: {finished_here} runs done here, {} failed",
        plan.name,
        failed.len()
    );
    let c = Collected::read(out)?;
    let files = report::write_reports(&c, out)?;
    note!(
        "wrote {}",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    if !failed.is_empty() {
        bail!(
            "{} runs failed ({}); their logs are in {}; run the same command again to retry them",
            failed.len(),
            report::index_ranges(&failed),
            out.join("logs").display()
        );
    }
    Ok(())
}
