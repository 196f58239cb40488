use super::*;

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_a_new_file_and_replaces_an_old_one_leaving_no_temporary() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("a.csv");
    write_atomic(&out, b"one").unwrap();
    write_atomic(&out, b"two").unwrap();
    assert_eq!(std::fs::read(&out).unwrap(), b"two");
    assert_eq!(names(dir.path()), ["a.csv"]);
}

#[test]
fn refuses_a_directory_and_leaves_it_alone() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("sub");
    std::fs::create_dir(&sub).unwrap();
    let err = write_atomic(&sub, b"x").unwrap_err();
    assert!(
        matches!(
            err,
            WriteError::NotRegular {
                kind: "a directory",
                ..
            }
        ),
        "{err}"
    );
    assert!(sub.is_dir());
    assert_eq!(names(dir.path()), ["sub"]);
}

#[cfg(unix)]
#[test]
fn refuses_a_device_instead_of_renaming_over_it() {
    let err = Staged::begin(Path::new("/dev/null")).unwrap_err();
    assert!(err.to_string().contains("character device"), "{err}");
    assert!(!std::fs::metadata("/dev/null").unwrap().is_file());
}

#[cfg(unix)]
#[test]
fn follows_a_symbolic_link_and_keeps_it() {
    let dir = tempfile::tempdir().unwrap();
    let real = dir.path().join("real.png");
    std::fs::write(&real, b"old").unwrap();
    let link = dir.path().join("link.png");
    std::os::unix::fs::symlink("real.png", &link).unwrap();
    write_atomic(&link, b"new").unwrap();
    assert!(
        std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink()
    );
    assert_eq!(std::fs::read(&real).unwrap(), b"new");
    // A dangling link gets its target created.
    let dangling = dir.path().join("dangling");
    std::os::unix::fs::symlink("made.txt", &dangling).unwrap();
    write_atomic(&dangling, b"x").unwrap();
    assert_eq!(std::fs::read(dir.path().join("made.txt")).unwrap(), b"x");
}

#[test]
fn a_missing_directory_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("no/such/dir/a.png");
    let err = write_atomic(&out, b"x").unwrap_err();
    assert!(matches!(err, WriteError::NoDirectory { .. }), "{err}");
    assert!(err.to_string().contains("does not exist"));
}

#[test]
fn a_dropped_stage_leaves_nothing_and_the_old_file_intact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r.rrd");
    std::fs::write(&out, b"previous").unwrap();
    {
        let mut staged = Staged::begin(&out).unwrap();
        staged.file().write_all(b"half").unwrap();
        assert!(staged.temp_path().exists());
    }
    assert_eq!(std::fs::read(&out).unwrap(), b"previous");
    assert_eq!(names(dir.path()), ["r.rrd"]);
}

#[test]
fn check_writable_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    check_writable_dir(&dir.path().join("not/yet")).unwrap();
    assert!(names(dir.path()).is_empty());
    let file = dir.path().join("f");
    std::fs::write(&file, b"").unwrap();
    assert!(check_writable_dir(&file).is_err());
    assert!(check_writable_dir(&file.join("below")).is_err());
}

#[test]
fn stale_temporaries_of_dead_processes_are_removed_live_ones_kept() {
    let dir = tempfile::tempdir().unwrap();
    // Pid 0 is never a user process; our own pid is alive.
    let dead = dir.path().join(format!(".a.csv{TEMP_MARKER}0"));
    let live = dir
        .path()
        .join(format!(".b.csv{TEMP_MARKER}{}", std::process::id()));
    let other = dir.path().join("c.csv");
    for p in [&dead, &live, &other] {
        std::fs::write(p, b"").unwrap();
    }
    if cfg!(target_os = "linux") {
        assert_eq!(remove_stale_temps(dir.path()), 1);
        assert!(!dead.exists());
    }
    assert!(live.exists() && other.exists());
}

/// A directory holding a trial's previous run (`trial/metrics.json`, "old").
fn previous_run() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("trial");
    std::fs::create_dir(&run).unwrap();
    std::fs::write(run.join("metrics.json"), b"old").unwrap();
    (dir, run)
}

#[test]
fn a_staged_directory_replaces_the_previous_run_whole() {
    let (dir, run) = previous_run();
    std::fs::write(run.join("only-in-old.csv"), b"old").unwrap();
    let staged = StagedDir::begin(&run).unwrap();
    write_atomic(&staged.path().join("metrics.json"), b"new").unwrap();
    // Until the commit the previous run is untouched.
    assert_eq!(std::fs::read(run.join("metrics.json")).unwrap(), b"old");
    staged.commit().unwrap();
    assert_eq!(names(&run), ["metrics.json"]);
    assert_eq!(std::fs::read(run.join("metrics.json")).unwrap(), b"new");
    assert_eq!(names(dir.path()), ["trial"]);
}

#[test]
fn a_dropped_staged_directory_leaves_the_previous_run() {
    let (dir, run) = previous_run();
    {
        let staged = StagedDir::begin(&run).unwrap();
        std::fs::write(staged.path().join("decisions.csv"), b"half").unwrap();
    }
    assert_eq!(names(&run), ["metrics.json"]);
    assert_eq!(names(dir.path()), ["trial"]);
    let file = dir.path().join("file");
    std::fs::write(&file, b"").unwrap();
    assert!(matches!(
        StagedDir::begin(&file),
        Err(WriteError::NotADirectory { .. })
    ));
}

#[test]
fn a_commit_that_cannot_move_the_results_in_puts_the_previous_run_back() {
    let (dir, run) = previous_run();
    let staged = StagedDir::begin(&run).unwrap();
    // The staging directory vanishes (as a signal handler removes it): the second
    // rename fails after the first has set the previous run aside.
    std::fs::remove_dir_all(staged.path()).unwrap();
    let err = staged.commit().unwrap_err().to_string();
    assert!(err.contains("move the results into place"), "{err}");
    assert_eq!(std::fs::read(run.join("metrics.json")).unwrap(), b"old");
    assert_eq!(names(dir.path()), ["trial"]);
}
