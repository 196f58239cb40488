//! What a hostile but fair user does to the outputs: devices, pipes, links and
//! directories given as `--out`, a closed or full stdout, non-finite and negative
//! numbers, and runs killed half-way. Every case gives a clear error (or the documented
//! behaviour) and leaves nothing half-written. Needs an off-screen wgpu adapter.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn qualnav() -> Command {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn render(out: &Path, extra: &[&str]) -> Output {
    qualnav()
        .arg("render")
        .arg(repo().join("experiments/tests/data/room.toml"))
        .args(["--pose", "0,0,0", "--size", "64x48", "--out"])
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn a_named_pipe_or_a_directory_as_out_is_refused_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("pipe.png");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let out = render(&fifo, &[]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("a named pipe"), "{}", stderr(&out));
    let sub = dir.path().join("frames");
    std::fs::create_dir(&sub).unwrap();
    let out = render(&sub, &[]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("a directory"), "{}", stderr(&out));
    // Both are still what they were, and no temporary is left beside them.
    use std::os::unix::fs::FileTypeExt;
    assert!(
        std::fs::symlink_metadata(&fifo)
            .unwrap()
            .file_type()
            .is_fifo()
    );
    assert!(sub.is_dir());
    assert_eq!(names(dir.path()), ["frames", "pipe.png"]);
}

#[test]
fn a_symbolic_link_as_out_is_followed_and_kept() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("latest.png");
    std::os::unix::fs::symlink("frame.png", &link).unwrap();
    let out = render(&link, &[]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    let png = std::fs::read(dir.path().join("frame.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    assert_eq!(names(dir.path()), ["frame.png", "latest.png"]);
}

#[test]
fn non_finite_and_negative_numbers_get_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("f.png");
    for (value, expected) in [("nan", "finite"), ("-5", "≥ 0"), ("inf", "finite")] {
        let out = render(&png, &["--time", value]);
        assert!(!out.status.success(), "--time {value} was accepted");
        let e = stderr(&out);
        assert!(e.contains(expected) && e.contains("--time"), "{e}");
        assert!(
            !e.contains("-- -5"),
            "clap's advice does not work for options: {e}"
        );
    }
    assert!(names(dir.path()).is_empty());
}

/// A route long enough that `route inspect` prints more than a pipe holds.
fn sample_route(dir: &Path) -> PathBuf {
    let path = dir.join("r.route");
    std::fs::write(&path, common::sample_route(200).to_bytes().unwrap()).unwrap();
    path
}

#[test]
fn a_closed_stdout_ends_quietly_and_a_full_one_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let route = sample_route(dir.path());
    // The reader goes away at once (`| head -0`): exit 0, no panic.
    let mut child = qualnav()
        .args(["route", "inspect"])
        .arg(&route)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
    // A full device: one line naming stdout, exit 1.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = qualnav()
        .args(["route", "inspect"])
        .arg(&route)
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("cannot write to stdout"),
        "{}",
        stderr(&out)
    );
    assert!(!stderr(&out).contains("panicked"), "{}", stderr(&out));
}

fn tiny() -> PathBuf {
    repo().join("experiments/tests/data/tiny.toml")
}

#[test]
fn run_refuses_an_out_it_cannot_write_before_teaching() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("results");
    std::fs::write(&file, b"not a directory").unwrap();
    let started = Instant::now();
    let out = qualnav()
        .arg("run")
        .arg(tiny())
        .arg("--out")
        .arg(&file)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let e = stderr(&out);
    assert!(e.contains("--out") && e.contains("results"), "{e}");
    assert!(
        !e.contains("teach: segment"),
        "the trial ran before the check: {e}"
    );
    assert!(started.elapsed() < Duration::from_secs(10));
    assert_eq!(std::fs::read(&file).unwrap(), b"not a directory");
}

/// Makes `dir` unwritable, also for root (who ignores permission bits): the immutable
/// attribute (`chattr +i`) where the process is root, else mode 0555. Returns false when
/// neither works here (root on a filesystem without the attribute).
fn make_read_only(dir: &Path) -> bool {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    if root {
        let ok = Command::new("chattr")
            .arg("+i")
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            return false;
        }
    } else {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o555)).unwrap();
    }
    std::fs::write(dir.join("probe"), b"").is_err()
}

fn make_writable(dir: &Path) {
    let _ = Command::new("chattr").arg("-i").arg(dir).status();
    use std::os::unix::fs::PermissionsExt;
    let _ = std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755));
}

#[test]
fn run_batch_and_sweep_refuse_a_read_only_out_before_working() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("read-only");
    std::fs::create_dir(&out).unwrap();
    if !make_read_only(&out) {
        make_writable(&out);
        eprintln!("cannot make a read-only directory here: nothing to test");
        return;
    }
    let sweep = dir.path().join("s.toml");
    std::fs::write(
        &sweep,
        format!(
            "trial = {:?}\n[[axis]]\nfield = \"replay.start_offset.lateral_m\"\nvalues = [0.0]\n",
            tiny().display().to_string()
        ),
    )
    .unwrap();
    let commands: [Vec<std::ffi::OsString>; 3] = [
        vec![
            "run".into(),
            tiny().into(),
            "--out".into(),
            out.clone().into(),
        ],
        vec![
            "batch".into(),
            tiny().into(),
            "--out".into(),
            out.clone().into(),
        ],
        vec![
            "sweep".into(),
            sweep.into(),
            "--out".into(),
            out.clone().into(),
        ],
    ];
    let results: Vec<Output> = commands
        .iter()
        .map(|args| qualnav().args(args).output().unwrap())
        .collect();
    make_writable(&out);
    for (args, result) in commands.iter().zip(&results) {
        let e = stderr(result);
        assert!(!result.status.success(), "{args:?} succeeded");
        assert!(
            e.contains("--out") && e.contains("cannot create files in it"),
            "{args:?}: {e}"
        );
        assert!(
            !e.contains("teach: segment") && !e.contains("worker"),
            "{args:?} ran first: {e}"
        );
    }
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        0,
        "nothing was written"
    );
}

/// The files of a complete run of the tiny trial.
const COMPLETE: [&str; 8] = [
    "decisions.csv",
    "error.png",
    "features.png",
    "metrics.json",
    "mse.png",
    "summary.md",
    "trajectory.csv",
    "trajectory.png",
];

fn run_tiny(out: &Path) -> std::process::Child {
    qualnav()
        .arg("run")
        .arg(tiny())
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// Sends `signal` to `child` unless it has already exited.
fn send(child: &std::process::Child, signal: libc::c_int) {
    // SAFETY: kill(2) on our own child's pid; the child is not reaped until `wait`.
    let rc = unsafe { libc::kill(child.id() as libc::pid_t, signal) };
    assert_eq!(rc, 0, "kill: {}", std::io::Error::last_os_error());
}

/// The trial's directory holds one complete run, or nothing.
fn complete_or_absent(out: &Path, reference: &Path) {
    let run = out.join("tiny");
    if !run.exists() {
        return;
    }
    assert_eq!(names(&run), COMPLETE, "{}", run.display());
    for name in ["decisions.csv", "trajectory.csv"] {
        assert_eq!(
            std::fs::read(run.join(name)).unwrap(),
            std::fs::read(reference.join(name)).unwrap(),
            "{name} differs from a complete run's"
        );
    }
}

#[test]
fn a_run_killed_at_any_moment_leaves_the_previous_result_or_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    // A complete run first: the previous result, and the time a run takes.
    let started = Instant::now();
    assert!(run_tiny(&out).wait().unwrap().success());
    let full = started.elapsed();
    let reference = dir.path().join("reference");
    std::fs::rename(out.join("tiny"), &reference).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    // Killed early, mid-way and late (the final write), by SIGKILL and by SIGINT.
    for fraction in [0.1, 0.5, 0.8, 0.9, 0.95, 0.99] {
        for signal in [libc::SIGKILL, libc::SIGINT] {
            let mut child = run_tiny(&out);
            std::thread::sleep(full.mul_f64(fraction));
            send(&child, signal);
            let status = child.wait().unwrap();
            complete_or_absent(&out, &reference);
            let leftovers: Vec<String> = names(&out)
                .into_iter()
                .filter(|n| n.contains(".qualnav-tmp."))
                .collect();
            if signal == libc::SIGINT && !status.success() {
                // A Ctrl-C that comes before the handler is installed (while the
                // process is still starting: a loaded machine can stretch that past
                // the earliest moment tried here) ends it by the signal itself, before
                // it has written anything; afterwards the handler exits with 130.
                use std::os::unix::process::ExitStatusExt as _;
                let before_the_handler = status.signal() == Some(libc::SIGINT);
                assert!(
                    before_the_handler || status.code() == Some(130),
                    "Ctrl-C exits with 130, got {status:?}"
                );
                assert!(leftovers.is_empty(), "Ctrl-C left {leftovers:?}");
            }
        }
    }
    // A rerun completes and clears what the killed runs left.
    assert!(run_tiny(&out).wait().unwrap().success());
    complete_or_absent(&out, &reference);
    assert!(out.join("tiny/metrics.json").exists());
    assert_eq!(names(&out), ["tiny"]);
}

#[test]
fn a_killed_batch_leaves_complete_trials_and_summaries_or_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("results");
    let batch = || {
        qualnav()
            .arg("batch")
            .arg(tiny())
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let started = Instant::now();
    assert!(batch().wait().unwrap().success());
    let full = started.elapsed();
    let reference = dir.path().join("reference");
    std::fs::rename(out.join("tiny"), &reference).unwrap();
    for fraction in [0.5, 0.9, 0.97, 1.02] {
        let mut child = batch();
        std::thread::sleep(full.mul_f64(fraction));
        let _ = child.kill();
        let _ = child.wait();
        complete_or_absent(&out, &reference);
        let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
        assert!(summary.contains("[tiny](tiny/summary.md)"), "{summary}");
    }
    assert!(batch().wait().unwrap().success());
    complete_or_absent(&out, &reference);
    assert_eq!(names(&out), ["summary.md", "tiny"]);
}
