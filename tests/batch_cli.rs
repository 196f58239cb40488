//! `qualnav batch` / `qualnav run` the way a user runs them: a tiny trial file in, a
//! results directory with the summary, metrics, trajectories and plots (Figs. 5, 6, 8,
//! 9) out, and with the `rerun` feature a Rerun recording; a `--rerun` file in a missing
//! directory and `--rerun-spawn` without a viewer are refused before the trial runs; a
//! bad trial
//! file is refused with its file, line and field, a non-zero exit, and nothing written;
//! trials run at once (`--jobs`) write what they write one at a time.
//! Needs an off-screen wgpu adapter (llvmpipe/lavapipe where there is no GPU).

use std::path::{Path, PathBuf};
use std::process::Command;

fn qualnav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
}

fn tiny() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/tests/data/tiny.toml")
}

#[test]
fn batch_on_a_tiny_trial_writes_the_summary_and_every_per_trial_file() {
    let out = tempfile::tempdir().unwrap();
    let mut cmd = qualnav();
    cmd.arg("batch").arg(tiny()).arg("--out").arg(out.path());
    #[cfg(feature = "rerun")]
    cmd.args(["--rerun", "--rerun-every", "2"]);
    let status = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "{stderr}");
    // stderr is no terminal here: no bars, no per-frame lines, one line for the trial
    // (trial i/N and its result) and one for the batch.
    assert!(stderr.contains("[1/1] tiny: finished"), "{stderr}");
    assert!(!stderr.contains("replay: segment"), "{stderr}");
    let trial_lines = stderr.lines().filter(|l| l.contains("tiny")).count();
    #[cfg(not(feature = "rerun"))]
    assert_eq!(trial_lines, 1, "{stderr}");
    #[cfg(feature = "rerun")]
    assert_eq!(trial_lines, 2, "the result and the recording: {stderr}");
    let summary = std::fs::read_to_string(out.path().join("summary.md")).unwrap();
    assert!(summary.contains("| [tiny](tiny/summary.md) |"), "{summary}");
    assert!(summary.contains("**finished**"), "{summary}");
    for name in [
        "summary.md",
        "metrics.json",
        "trajectory.csv",
        "decisions.csv",
        "trajectory.png",
        "error.png",
        "mse.png",
        "features.png",
    ] {
        let p = out.path().join("tiny").join(name);
        let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
        assert!(len > 100, "{} missing or empty", p.display());
    }
    // Fig. 5 and Fig. 8 are plots of this run: the MSE with a zoomed second panel when
    // more than eight milestones were found (decisions.csv's last column), three segments
    // over two rows.
    let csv = std::fs::read_to_string(out.path().join("tiny/decisions.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",milestone_frame"));
    let milestones = csv.lines().skip(1).filter(|l| !l.ends_with(',')).count();
    assert!(milestones > 0);
    let mse = image::open(out.path().join("tiny/mse.png"))
        .unwrap()
        .to_rgb8();
    let panels = if milestones > 8 { 2 } else { 1 };
    assert_eq!(
        mse.dimensions(),
        (1200, panels * 500),
        "{milestones} milestones"
    );
    let features = image::open(out.path().join("tiny/features.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(features.dimensions(), (3 * 640, 2 * 480), "three segments");
    let trial_md = std::fs::read_to_string(out.path().join("tiny/summary.md")).unwrap();
    assert!(trial_md.contains("![MSE vs frame](mse.png)"), "{trial_md}");
    #[cfg(feature = "rerun")]
    {
        let rrd = out.path().join("tiny/recording.rrd");
        qualnav_experiments::recording::check_complete(&rrd).unwrap();
        assert!(std::fs::metadata(&rrd).unwrap().len() > 100_000);
        assert!(
            trial_md.contains("[`recording.rrd`](recording.rrd)"),
            "{trial_md}"
        );
        assert!(stderr.contains("open it with `rerun "), "{stderr}");
    }
    #[cfg(not(feature = "rerun"))]
    assert!(!trial_md.contains(".rrd"), "{trial_md}");
    let names: Vec<String> = std::fs::read_dir(out.path().join("tiny"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        names.iter().all(|n| !n.starts_with('.')),
        "temporary files left: {names:?}"
    );
    let json = std::fs::read_to_string(out.path().join("tiny/metrics.json")).unwrap();
    assert!(json.contains("\"outcome\": \"finished\""), "{json}");
}

/// `--seeds 2` runs the trial with the file's seed and the next, each into its own
/// folder, and the summary counts how many finished; the seeds really differ (the
/// sensor noise changes the replay's numbers).
#[test]
fn batch_with_seeds_runs_every_seed_and_counts_the_finished_ones() {
    let out = tempfile::tempdir().unwrap();
    let status = qualnav()
        .arg("batch")
        .arg(tiny())
        .args(["--seeds", "2", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(status.status.success(), "{stderr}");
    assert!(stderr.contains("[1/2] tiny/seed-3"), "{stderr}");
    assert!(stderr.contains("[2/2] tiny/seed-4"), "{stderr}");
    let metrics: Vec<String> = ["seed-3", "seed-4"]
        .iter()
        .map(|s| {
            std::fs::read_to_string(out.path().join("tiny").join(s).join("metrics.json")).unwrap()
        })
        .collect();
    assert_ne!(metrics[0], metrics[1], "two seeds, two different replays");
    let summary = std::fs::read_to_string(out.path().join("summary.md")).unwrap();
    assert!(
        summary.contains("| [tiny/seed-3](tiny/seed-3/summary.md) |"),
        "{summary}"
    );
    assert!(summary.contains("## Across seeds"), "{summary}");
    let row = summary
        .lines()
        .find(|l| l.starts_with("| tiny | succeeds |"))
        .unwrap_or_else(|| panic!("no across-seeds row: {summary}"));
    assert!(
        row.contains("**2/2**") && row.contains("3: finished") && row.contains("4: finished"),
        "{row}"
    );
    let refused = qualnav()
        .arg("batch")
        .arg(tiny())
        .args(["--seeds", "0"])
        .output()
        .unwrap();
    assert!(!refused.status.success());
}

/// `--jobs 2` runs two trials at once and writes the very trajectories and decisions that
/// one at a time writes: a trial's result depends on the trial alone, not on what else
/// the machine renders meanwhile. `backend` is `WGPU_BACKEND`'s value (None: the
/// default pick); returns `--jobs 2`'s log.
fn jobs_2_writes_what_jobs_1_writes(backend: Option<&str>) -> String {
    let runs: Vec<(tempfile::TempDir, String)> = ["2", "1"]
        .iter()
        .map(|jobs| {
            let out = tempfile::tempdir().unwrap();
            let mut cmd = qualnav();
            cmd.arg("batch")
                .arg(tiny())
                .args(["--seeds", "2", "--jobs", jobs, "--out"])
                .arg(out.path());
            if let Some(backend) = backend {
                cmd.env("WGPU_BACKEND", backend);
            }
            let status = cmd.output().unwrap();
            let stderr = String::from_utf8_lossy(&status.stderr).into_owned();
            assert!(status.status.success(), "{stderr}");
            assert!(stderr.contains(&format!("{jobs} at a time")), "{stderr}");
            (out, stderr)
        })
        .collect();
    for seed in ["seed-3", "seed-4"] {
        for file in ["trajectory.csv", "decisions.csv"] {
            let read = |out: &tempfile::TempDir| {
                std::fs::read(out.path().join("tiny").join(seed).join(file)).unwrap()
            };
            assert!(
                read(&runs[0].0) == read(&runs[1].0),
                "{seed}/{file} differs between --jobs 2 and --jobs 1"
            );
        }
    }
    let summary = std::fs::read_to_string(runs[0].0.path().join("summary.md")).unwrap();
    assert!(summary.contains("2 trial(s) at a time"), "{summary}");
    runs.into_iter().next().expect("two runs").1
}

#[test]
fn trials_run_at_once_write_what_one_at_a_time_writes() {
    jobs_2_writes_what_jobs_1_writes(None);
}

/// Under GL the workers share the process's one device (two GL devices drawing at once
/// crash Mesa's llvmpipe now and then) and still write what one at a time writes.
#[test]
fn gl_workers_share_one_device_and_write_what_one_at_a_time_writes() {
    let log = jobs_2_writes_what_jobs_1_writes(Some("gl"));
    assert!(log.contains("(Gl, "), "GL did not run: {log}");
    assert!(log.contains("share the process's one GL device"), "{log}");
    assert_eq!(log.matches("renderer adapter:").count(), 1, "{log}");
}

#[test]
fn a_bad_trial_file_is_refused_with_file_line_and_field_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(tiny()).unwrap();
    let bad = text.replace("turn_rate_dps = 3.0", "turn_rate_dps = \"slow\"");
    assert_ne!(bad, text);
    let line = bad.lines().position(|l| l.contains("\"slow\"")).unwrap() + 1;
    let file = dir.path().join("bad.toml");
    std::fs::write(&file, bad).unwrap();
    let out = dir.path().join("results");
    for sub in ["batch", "run"] {
        let status = qualnav()
            .arg(sub)
            .arg(&file)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&status.stderr);
        assert!(!status.status.success(), "{sub}: {stderr}");
        assert!(
            stderr.contains(&format!("bad.toml:{line}")),
            "{sub}: {stderr}"
        );
        assert!(stderr.contains("replay.turn_rate_dps"), "{sub}: {stderr}");
        assert!(!out.exists(), "{sub} wrote {}", out.display());
    }
}

/// `qualnav run` with Rerun arguments that cannot work: refused with `message`, before
/// the trial ran (no progress) and with nothing written.
#[cfg(feature = "rerun")]
fn refused_before_the_trial(args: &[&std::ffi::OsStr], path_env: Option<&Path>, message: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let mut cmd = qualnav();
    cmd.arg("run").arg(tiny()).arg("--out").arg(&out).args(args);
    if let Some(p) = path_env {
        cmd.env("PATH", p);
    }
    let status = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&status.stderr);
    assert!(!status.status.success(), "{stderr}");
    assert!(stderr.contains(message), "{stderr}");
    assert!(
        !stderr.contains("teach: segment"),
        "the trial ran: {stderr}"
    );
    assert!(!out.exists(), "results written");
}

#[cfg(feature = "rerun")]
#[test]
fn a_rerun_file_in_a_missing_directory_is_refused_before_the_trial_runs() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("no-such-dir/lab.rrd");
    refused_before_the_trial(
        &["--rerun".as_ref(), rrd.as_os_str()],
        None,
        &format!("{}: the directory", rrd.display()),
    );
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "files left"
    );
}

#[cfg(feature = "rerun")]
#[test]
fn rerun_spawn_without_a_viewer_says_how_to_install_one() {
    let dir = tempfile::tempdir().unwrap();
    let empty_path = dir.path().join("bin");
    std::fs::create_dir(&empty_path).unwrap();
    refused_before_the_trial(
        &["--rerun-spawn".as_ref()],
        Some(&empty_path),
        "pip install rerun-sdk==0.36.3",
    );
}

#[test]
fn batch_help_explains_inputs_and_outputs() {
    let status = qualnav().args(["batch", "--help"]).output().unwrap();
    let help = String::from_utf8_lossy(&status.stdout);
    assert!(status.status.success());
    for s in [
        "experiments/*.toml",
        "summary.md",
        "metrics.json",
        "mse.png",
        "features.png",
        "--quick",
        "--out",
    ] {
        assert!(help.contains(s), "help lacks {s}: {help}");
    }
    #[cfg(feature = "rerun")]
    for sub in ["batch", "run"] {
        let status = qualnav().args([sub, "--help"]).output().unwrap();
        let help = String::from_utf8_lossy(&status.stdout);
        for s in [
            "--rerun",
            "--rerun-every",
            "rerun FILE.rrd",
            "pip install rerun-sdk==0.36.3",
            "replay/votes",
            "replay_time",
        ] {
            assert!(help.contains(s), "{sub} help lacks {s}: {help}");
        }
    }
    #[cfg(not(feature = "rerun"))]
    assert!(help.contains("without the `rerun` feature"), "{help}");
}
