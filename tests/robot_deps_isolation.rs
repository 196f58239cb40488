//! The default build carries none of the real robot's dependencies: without
//! `--features robot`, `cargo tree` of the `qualnav` binary's package must not list the
//! robot crate, the serial port, V4L2 or terminal crates. With the feature on,
//! they must be there (so this test can tell the difference). Likewise the Rerun SDK:
//! only `--features rerun` brings it (about 350 crates: arrow, tokio, tonic, ...).
//!
//! Runs `cargo tree --locked` on the workspace: a second or so once the crates are in
//! Cargo's cache. Not `--offline`: on a fresh machine whose cache never held the Rerun
//! SDK's crates (the default build does not need them) cargo must fetch them from the
//! registry first, exactly as `cargo build --features rerun` would.

use std::process::Command;

/// Crates only the robot needs. Not ctrlc: every command that writes outputs uses it to
/// remove unfinished ones on Ctrl-C (src/interrupt.rs).
const ROBOT_ONLY: [&str; 5] = [
    "qualnav-robot",
    "serialport",
    "linux-video",
    "linux-video-core",
    "crossterm",
];

/// Crates only Rerun recordings need (`--features rerun`). Not crossterm: the SDK's
/// table printer pulls it in, so it is "robot only" in the default build alone.
const RERUN_ONLY: [&str; 5] = ["rerun", "re_sdk", "re_log_encoding", "arrow", "tonic"];

fn tree(features: &[&str]) -> Vec<String> {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.current_dir(env!("CARGO_MANIFEST_DIR")).args([
        "tree",
        "--locked",
        "-p",
        "qualnav-cli",
        "-e",
        "normal",
        "--prefix",
        "none",
        "--format",
        "{p}",
    ]);
    cmd.args(features);
    let out = cmd.output().expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_string))
        .collect()
}

#[test]
fn default_build_has_none_of_the_robot_dependencies() {
    let crates = tree(&[]);
    assert!(
        crates.iter().any(|c| c == "qualnav"),
        "tree looks wrong: {crates:?}"
    );
    for name in ROBOT_ONLY {
        assert!(
            !crates.iter().any(|c| c == name),
            "{name} is in the default build's dependency tree"
        );
    }
}

#[cfg(feature = "robot")]
#[test]
fn robot_feature_brings_the_robot_dependencies() {
    let crates = tree(&["--features", "robot"]);
    for name in ROBOT_ONLY {
        assert!(
            crates.iter().any(|c| c == name),
            "{name} missing with --features robot"
        );
    }
}

#[test]
fn default_build_has_no_rerun_sdk_and_the_rerun_feature_brings_it() {
    let default = tree(&[]);
    for name in RERUN_ONLY {
        assert!(
            !default.iter().any(|c| c == name),
            "{name} is in the default build's dependency tree"
        );
    }
    let with = tree(&["--features", "rerun"]);
    for name in RERUN_ONLY {
        assert!(
            with.iter().any(|c| c == name),
            "{name} missing with --features rerun"
        );
    }
}
