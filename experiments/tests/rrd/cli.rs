//! The Rerun CLI (`rerun`, from `pip install rerun-sdk==0.36.3`): found on PATH, run,
//! and its `rrd stats` output read.

use std::path::{Path, PathBuf};

use qualnav_experiments::recording::{RERUN_VERSION, viewer_on_path};

/// The Rerun CLI (`pip install rerun-sdk==0.36.3`), if on PATH. Skipped without it,
/// except where `QUALNAV_REQUIRE_RERUN_CLI=1`: set it wherever the CLI is installed, so
/// that a run cannot pass by skipping.
pub fn rerun_cli() -> Option<PathBuf> {
    let required = std::env::var_os("QUALNAV_REQUIRE_RERUN_CLI").is_some_and(|v| v == "1");
    match viewer_on_path() {
        Some(cli) => Some(cli),
        None if required => panic!(
            "QUALNAV_REQUIRE_RERUN_CLI=1 but no `rerun` on PATH (pip install rerun-sdk=={RERUN_VERSION})"
        ),
        None => {
            eprintln!(
                "SKIPPED: no `rerun` on PATH (pip install rerun-sdk=={RERUN_VERSION}); \
                 set QUALNAV_REQUIRE_RERUN_CLI=1 to fail instead"
            );
            None
        }
    }
}

/// Runs the CLI; its stdout (stderr has its progress).
pub fn run_cli(cli: &Path, args: &[&std::ffi::OsStr]) -> String {
    let out = std::process::Command::new(cli).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "rerun {args:?}: {}\n{stdout}\n{stderr}",
        out.status
    );
    stdout + &stderr
}

/// The lines of a `rerun rrd stats` section (after its title and dashes).
pub fn stats_section<'a>(stats: &'a str, title: &str) -> Vec<&'a str> {
    let mut lines = stats.lines().skip_while(|l| *l != title).skip(2);
    let mut section = Vec::new();
    for l in lines.by_ref() {
        if l.trim().is_empty() {
            break;
        }
        section.push(l);
    }
    section
}
