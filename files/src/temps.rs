//! The temporaries that are alive in this process, and those a killed process left.
//!
//! Every [`crate::Staged`] file and [`crate::StagedDir`] registers its temporary here
//! while it exists, so that a Ctrl-C or SIGTERM handler can remove them all
//! ([`remove_live_temps`]) before the process exits; a `kill -9` leaves them behind for
//! [`remove_stale_temps`], which the next run into the same directory calls.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::TEMP_MARKER;

static LIVE: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

pub(crate) fn register(path: &Path) {
    LIVE.lock()
        .unwrap_or_else(|e| e.into_inner())
        .insert(path.to_path_buf());
}

pub(crate) fn unregister(path: &Path) {
    LIVE.lock().unwrap_or_else(|e| e.into_inner()).remove(path);
}

/// Removes every temporary file and directory this process has open for writing, for a
/// signal handler to call before it exits. Writers whose temporary disappears fail, and
/// nothing is ever renamed into place afterwards. Returns how many were removed.
pub fn remove_live_temps() -> usize {
    let live = std::mem::take(&mut *LIVE.lock().unwrap_or_else(|e| e.into_inner()));
    live.iter().filter(|p| remove_any(p)).count()
}

fn remove_any(path: &Path) -> bool {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.is_dir() => std::fs::remove_dir_all(path).is_ok(),
        Ok(_) => std::fs::remove_file(path).is_ok(),
        Err(_) => false,
    }
}

/// Removes the temporary files and directories in `dir` that a killed qualnav process
/// left behind (those named with [`TEMP_MARKER`] whose process is no longer running).
/// Returns how many.
pub fn remove_stale_temps(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = name.to_str().and_then(temp_owner) else {
            continue;
        };
        if !process_alive(pid) && remove_any(&entry.path()) {
            removed += 1;
        }
    }
    removed
}

/// The pid in a temporary file's name, if the name is one of ours.
fn temp_owner(name: &str) -> Option<u32> {
    let (_, pid) = name.rsplit_once(TEMP_MARKER)?;
    pid.parse().ok()
}

fn process_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    if cfg!(target_os = "linux") {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        // Without /proc there is no cheap check; keep the file rather than delete a
        // running writer's work.
        true
    }
}
