//! What a Ctrl-C handler does: remove every temporary this process is writing. In its own
//! test binary because it removes the temporaries of every thread of the process.

use std::io::Write;
use std::path::Path;

use qualnav_files::{Staged, StagedDir, create_dir_all, remove_live_temps};

fn names(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect()
}

#[test]
fn live_temporaries_are_removed_on_request_and_never_land() {
    let dir = tempfile::tempdir().unwrap();
    let mut staged = Staged::begin(&dir.path().join("a.png")).unwrap();
    staged.file().write_all(b"partial").unwrap();
    let run = StagedDir::begin(&dir.path().join("run")).unwrap();
    std::fs::write(run.path().join("x"), b"").unwrap();
    let inside = run.path().join("plots");
    assert_eq!(remove_live_temps(), 2);
    assert!(names(dir.path()).is_empty());
    // A writer that goes on after the handler has begun cannot make the removed
    // staging directory again, nor start a new temporary.
    assert!(create_dir_all(&inside).is_err());
    assert!(Staged::begin(&dir.path().join("b.png")).is_err());
    assert!(StagedDir::begin(&dir.path().join("other")).is_err());
    assert!(names(dir.path()).is_empty());
    assert!(staged.commit().is_err(), "a removed temporary never lands");
    assert!(run.commit().is_err());
    assert!(names(dir.path()).is_empty());
}
