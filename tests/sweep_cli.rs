//! `qualnav sweep` end to end on the test room's tiny trial: planned, run in shards as a
//! Slurm array task would (SLURM_ARRAY_TASK_ID), collected; the same sweep run locally
//! with two workers gives the same runs.csv; a sweep interrupted by Ctrl-C or SIGKILL at
//! several moments leaves no worker behind and nothing that looks finished, and the rerun
//! completes it without recomputing a finished run. Needs an off-screen wgpu adapter.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

fn qualnav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Four runs: two start offsets × two seeds of `experiments/tests/data/tiny.toml`.
fn sweep_file(dir: &Path) -> PathBuf {
    let trial = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/tests/data/tiny.toml");
    let path = dir.join("tiny-sweep.toml");
    std::fs::write(
        &path,
        format!(
            "description = \"two start offsets\"\ntrial = {:?}\nseeds = 2\n\n[[axis]]\nfield = \"replay.start_offset.lateral_m\"\nvalues = [0.0, 0.1]\n",
            trial.display().to_string()
        ),
    )
    .unwrap();
    path
}

/// runs.csv without its last column (wall time, the one machine-dependent number).
fn runs_without_wall(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let lines: Vec<String> = text
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect();
    assert!(text.lines().next().unwrap().ends_with(",wall_s"), "{text}");
    lines
}

fn run_dirs(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir.join("runs")) else {
        return Vec::new();
    };
    let mut v: Vec<String> = entries
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn modified(path: &Path) -> SystemTime {
    std::fs::metadata(path).unwrap().modified().unwrap()
}

fn ok(mut command: Command) -> Output {
    let out = command.output().unwrap();
    assert!(out.status.success(), "{:?}: {}", command, stderr(&out));
    out
}

#[test]
fn a_planned_sweep_runs_in_shards_and_matches_a_local_run() {
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(tmp.path());
    let shards = tmp.path().join("shards");
    let mut plan = qualnav();
    plan.args(["sweep", "plan"])
        .arg(&sweep)
        .arg("--out")
        .arg(&shards);
    let out = ok(plan);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("planned 4 runs (2 cells × 2 seeds)"),
        "{text}"
    );
    assert!(text.contains("sbatch --array=0-3"), "{text}");
    // Collecting before anything ran names every run and the command that runs it.
    let mut early = qualnav();
    early.args(["sweep", "collect"]).arg(&shards);
    let out = early.output().unwrap();
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(e.contains("0 runs failed, 4 not run"), "{e}");
    assert!(e.contains("--index 0 --count 4"), "{e}");
    // Two array tasks of two runs each, the task id from Slurm's variable.
    for task in ["0", "1"] {
        let mut shard = qualnav();
        shard
            .args(["sweep", "run"])
            .arg(&shards)
            .args(["--count", "2"])
            .env("SLURM_ARRAY_TASK_ID", task);
        ok(shard);
    }
    assert_eq!(run_dirs(&shards), ["00000", "00001", "00002", "00003"]);
    let mut collect = qualnav();
    collect.args(["sweep", "collect"]).arg(&shards);
    ok(collect);
    let rows = runs_without_wall(&shards);
    assert_eq!(rows.len(), 5, "{rows:?}");
    assert_eq!(
        rows[0],
        "index,cell,replay.start_offset.lateral_m,seed,outcome,segments_reached,segments,stops,max_error_m,final_error_m,mean_error_m,progress,\
         selected,dropped,stored,teach_checked,mistracked,replay_checked,off_target,\
         stored_on_edge,mistracked_on_edge,off_target_on_edge"
    );
    assert!(rows[1].starts_with("0,0,0,3,"), "{}", rows[1]);
    assert!(rows[4].starts_with("3,1,0.1,4,"), "{}", rows[4]);
    // Every run's census: features were selected, and each count is part of its whole.
    for row in &rows[1..] {
        let n: Vec<usize> = row
            .split(',')
            .skip(12)
            .map(|v| v.parse().unwrap())
            .collect();
        let [
            selected,
            dropped,
            stored,
            teach_checked,
            mistracked,
            replay_checked,
            off,
            stored_on_edge,
            mistracked_on_edge,
            off_on_edge,
        ] = n[..]
        else {
            panic!("ten census counts: {row}")
        };
        assert!(selected > 0 && stored > 0, "{row}");
        assert!(dropped + stored <= selected, "{row}");
        assert!(
            mistracked <= teach_checked && teach_checked <= stored,
            "{row}"
        );
        assert!(off <= replay_checked, "{row}");
        assert!(stored_on_edge <= stored, "{row}");
        assert!(mistracked_on_edge <= mistracked, "{row}");
        assert!(off_on_edge <= off, "{row}");
    }
    let summary = std::fs::read_to_string(shards.join("summary.md")).unwrap();
    assert!(
        summary.contains("| lateral_m | finished | success | 95 % interval"),
        "{summary}"
    );
    assert!(
        summary.contains("| stored per segment | dropped while teaching |"),
        "{summary}"
    );
    assert!(
        summary.contains("2 cells × 2 seeds = 4 runs: 4 with a result"),
        "{summary}"
    );
    for png in ["success-lateral_m.png", "max-error.png", "final-error.png"] {
        let image = image::open(shards.join(png)).unwrap();
        assert!(image.width() >= 400, "{png}");
    }

    // The same sweep on one machine, two workers: the same results.
    let local = tmp.path().join("local");
    let mut whole = qualnav();
    whole
        .arg("sweep")
        .arg(&sweep)
        .arg("--out")
        .arg(&local)
        .args(["--jobs", "2"]);
    ok(whole);
    assert_eq!(runs_without_wall(&local), rows);
    assert!(local.join("logs/00003.log").is_file());

    // A plan from other flags does not mix with this one.
    let mut other = qualnav();
    other
        .arg("sweep")
        .arg(&sweep)
        .arg("--out")
        .arg(&local)
        .args(["--seeds", "1"]);
    let out = other.output().unwrap();
    assert!(!out.status.success());
    assert!(
        stderr(&out).contains("holds another plan (seeds differ)"),
        "{}",
        stderr(&out)
    );
}

/// Whether process `pid` still exists.
fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Process ids of the `qualnav sweep run` workers whose parent is `parent`.
fn workers_of(parent: u32) -> Vec<u32> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Some(pid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u32>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // Fields after the command name (which is in parentheses): state, ppid, …
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|p| p.parse::<u32>().ok());
        if ppid == Some(parent) {
            found.push(pid);
        }
    }
    found
}

/// Every `runs/NNNNN` directory holds a complete run; temporaries are hidden names.
fn only_complete_runs(out: &Path) {
    for name in run_dirs(out) {
        if name.starts_with('.') || name.ends_with(".error") {
            continue;
        }
        let dir = out.join("runs").join(&name);
        for file in ["result.json", "trial.json"] {
            assert!(
                dir.join(file).is_file(),
                "{name} looks finished but lacks {file}"
            );
        }
    }
}

fn temporaries(out: &Path) -> Vec<String> {
    run_dirs(out)
        .into_iter()
        .filter(|n| n.contains(".qualnav-tmp."))
        .collect()
}

#[test]
fn a_sweep_interrupted_at_any_moment_resumes_without_recomputing_finished_runs() {
    use std::os::unix::process::CommandExt;
    let tmp = tempfile::tempdir().unwrap();
    let sweep = sweep_file(tmp.path());
    // An uninterrupted sweep: the reference, and how long one run takes.
    let whole = tmp.path().join("whole");
    let started = Instant::now();
    let mut uninterrupted = qualnav();
    uninterrupted
        .arg("sweep")
        .arg(&sweep)
        .arg("--out")
        .arg(&whole)
        .args(["--jobs", "1"]);
    ok(uninterrupted);
    let one_run = started.elapsed() / 4;

    let out = tmp.path().join("interrupted");
    let start = || {
        qualnav()
            .arg("sweep")
            .arg(&sweep)
            .arg("--out")
            .arg(&out)
            .args(["--jobs", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            // Its own process group, so that SIGINT reaches the sweep and its worker as
            // Ctrl-C in a terminal does.
            .process_group(0)
            .spawn()
            .unwrap()
    };
    // Early in a run, mid-run, near its end (the final write), between runs; by Ctrl-C
    // (SIGINT to the group) and by SIGKILL of the sweep alone.
    let moments = [0.2, 0.5, 0.8, 0.95, 1.0, 1.2];
    let signals = [libc::SIGKILL, libc::SIGINT];
    let mut finished_before: Vec<(PathBuf, SystemTime)> = Vec::new();
    let mut cut_mid_sweep = 0;
    for (k, fraction) in moments.iter().enumerate() {
        let signal = signals[k % 2];
        let mut sweeping = start();
        std::thread::sleep(one_run.mul_f64(*fraction));
        let workers = workers_of(sweeping.id());
        let target = if signal == libc::SIGINT {
            -(sweeping.id() as libc::pid_t)
        } else {
            sweeping.id() as libc::pid_t
        };
        // SAFETY: kill(2) on our own child (or its process group); not yet reaped.
        unsafe { libc::kill(target, signal) };
        let status = sweeping.wait().unwrap();
        if !status.success()
            && run_dirs(&out)
                .iter()
                .filter(|n| !n.starts_with('.'))
                .count()
                < 4
        {
            cut_mid_sweep += 1;
        }
        let deadline = Instant::now() + Duration::from_secs(10);
        while workers.iter().any(|&w| alive(w)) {
            assert!(
                Instant::now() < deadline,
                "workers {workers:?} outlived the sweep"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
        only_complete_runs(&out);
        if signal == libc::SIGINT && !status.success() {
            assert_eq!(status.code(), Some(130), "Ctrl-C exits with 130");
            assert_eq!(
                temporaries(&out),
                Vec::<String>::new(),
                "Ctrl-C left temporaries"
            );
        }
        for (path, time) in &finished_before {
            assert_eq!(&modified(path), time, "{} was run again", path.display());
        }
        finished_before = run_dirs(&out)
            .into_iter()
            .filter(|n| !n.starts_with('.'))
            .map(|n| {
                let p = out.join("runs").join(n).join("result.json");
                let t = modified(&p);
                (p, t)
            })
            .collect();
    }
    assert!(
        cut_mid_sweep >= 4,
        "only {cut_mid_sweep} of {} interruptions cut the sweep short",
        moments.len()
    );

    assert!(start().wait().unwrap().success());
    for (path, time) in &finished_before {
        assert_eq!(&modified(path), time, "{} was run again", path.display());
    }
    assert_eq!(
        run_dirs(&out),
        ["00000", "00001", "00002", "00003"],
        "no temporaries left"
    );
    let log = std::fs::read_to_string(out.join("logs/00003.log")).unwrap();
    assert!(log.contains("run 3 (lateral_m=0.1, seed 4)"), "{log}");
    // The interrupted-and-resumed sweep gives what the uninterrupted one did.
    assert_eq!(runs_without_wall(&out), runs_without_wall(&whole));
}

#[test]
fn bad_sweep_files_are_refused_before_anything_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let trial = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/tests/data/tiny.toml");
    let file = tmp.path().join("bad.toml");
    std::fs::write(
        &file,
        format!(
            "trial = {:?}\n\n[[axis]]\nfield = \"replay.start_offset.yaw_deg\"\nvalues = [0, 120]\n",
            trial.display().to_string()
        ),
    )
    .unwrap();
    let out = tmp.path().join("out");
    let mut command = qualnav();
    command.arg("sweep").arg(&file).arg("--out").arg(&out);
    let result = command.output().unwrap();
    assert!(!result.status.success());
    let e = stderr(&result);
    assert!(
        e.contains("bad.toml:5: field `replay.start_offset.yaw_deg`: value 120"),
        "{e}"
    );
    assert!(e.contains("within ±90"), "{e}");
    assert!(!out.exists(), "nothing is written for a bad sweep");
    // `sweep run` on a directory without a plan says so.
    let mut run = qualnav();
    run.args(["sweep", "run"]).arg(&out).args(["--index", "0"]);
    let result = run.output().unwrap();
    assert!(!result.status.success());
    assert!(
        stderr(&result).contains("plan.json: cannot read"),
        "{}",
        stderr(&result)
    );
}
