//! The temporaries that are alive in this process, and those a killed process left.
//!
//! Every [`crate::Staged`] file and [`crate::StagedDir`] registers its temporary here
//! while it exists, so that a Ctrl-C or SIGTERM handler can remove them all
//! ([`remove_live_temps`]) before the process exits; a `kill -9` leaves them behind for
//! [`remove_stale_temps`], which the next run into the same directory calls.
//!
//! The handler runs on its own thread while the writers go on, so every step that
//! creates, renames or fills in a temporary's place runs under the registry's lock
//! ([`guarded`]) and is refused once removal has begun: otherwise a writer could
//! recreate a directory the handler has just removed, or rename a half-removed
//! directory into place.

use std::collections::BTreeSet;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use crate::TEMP_MARKER;

/// The temporaries alive now, and whether a signal handler has begun removing them.
pub(crate) struct Registry {
    live: BTreeSet<PathBuf>,
    stopping: bool,
}

impl Registry {
    pub(crate) fn register(&mut self, path: &Path) {
        self.live.insert(path.to_path_buf());
    }

    pub(crate) fn unregister(&mut self, path: &Path) {
        self.live.remove(path);
    }
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    live: BTreeSet::new(),
    stopping: false,
});

fn lock() -> MutexGuard<'static, Registry> {
    REGISTRY.lock().unwrap_or_else(|e| e.into_inner())
}

/// Runs `step` so that it never overlaps [`remove_live_temps`]; once removal has begun
/// the step is refused with [`io::ErrorKind::Interrupted`] and nothing is created.
pub(crate) fn guarded<T>(step: impl FnOnce(&mut Registry) -> io::Result<T>) -> io::Result<T> {
    let mut registry = lock();
    if registry.stopping {
        return Err(io::Error::new(
            io::ErrorKind::Interrupted,
            "the process is stopping on a signal",
        ));
    }
    step(&mut registry)
}

pub(crate) fn unregister(path: &Path) {
    lock().unregister(path);
}

/// Removes every temporary file and directory this process has open for writing, for a
/// signal handler to call before it exits. From then on no temporary can be created
/// or committed in this process: writers whose temporary disappears fail, and nothing
/// is ever renamed into place afterwards. Returns how many were removed.
pub fn remove_live_temps() -> usize {
    let mut registry = lock();
    registry.stopping = true;
    let live = std::mem::take(&mut registry.live);
    // The lock is held until every removal is done, so no guarded step runs meanwhile.
    live.iter().filter(|p| remove_live(p)).count()
}

/// Removes a temporary whose writer may still be running: a writer outside the guard
/// (a plain file written into a staged directory) can add an entry while the directory
/// is being emptied, and a few retries outlast it.
fn remove_live(path: &Path) -> bool {
    for _ in 0..20 {
        match remove_any(path) {
            Some(true) => return true,
            None => return false,
            Some(false) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    false
}

/// Whether `path` was removed; `None` when there was nothing there.
fn remove_any(path: &Path) -> Option<bool> {
    let removed = match std::fs::symlink_metadata(path) {
        Ok(meta) if meta.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
        Err(_) => return None,
    };
    Some(removed.is_ok())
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
        if !process_alive(pid) && remove_any(&entry.path()) == Some(true) {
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
