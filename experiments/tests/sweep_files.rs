//! Sweep files and plans: the grid, the seeds, the random sample, fields that change
//! together, settings reaching the trial and its world, and every kind of bad sweep
//! refused with the sweep file's line and field before anything is written.

use std::path::{Path, PathBuf};

use qualnav_experiments::sweep::plan::PlanFile;
use qualnav_experiments::sweep::{Plan, SweepError, SweepFile};

/// A sweep file beside the test trial `data/tiny.toml`.
fn sweep_file(dir: &Path, body: &str) -> PathBuf {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny.toml");
    let path = dir.join("s.toml");
    std::fs::write(
        &path,
        format!("trial = {:?}\n{body}", data.display().to_string()),
    )
    .unwrap();
    path
}

fn plan(body: &str) -> Result<Plan, SweepError> {
    let dir = tempfile::tempdir().unwrap();
    let file = SweepFile::load(&sweep_file(dir.path(), body))?;
    Plan::make(&file, &dir.path().join("out"), false, None)
}

/// The error's line and field, and its message.
fn refused(body: &str) -> (usize, String, String) {
    match plan(body) {
        Err(SweepError::File {
            line,
            field,
            message,
            ..
        }) => (line, field, message),
        other => panic!("expected a sweep-file error, got {other:?}"),
    }
}

const OFFSETS: &str = r#"seeds = 2

[[axis]]
field = "replay.start_offset.lateral_m"
values = [0.0, 0.1, 0.2]

[[axis]]
field = "replay.start_offset.yaw_deg"
range = { from = -4, to = 4, steps = 2 }
"#;

#[test]
fn the_grid_runs_first_axis_slowest_with_consecutive_seeds() {
    let p = plan(OFFSETS).unwrap();
    assert_eq!(p.runs.len(), 3 * 2 * 2);
    assert_eq!(p.cells(), 6);
    let cells: Vec<(usize, Vec<usize>, u64)> = p
        .runs
        .iter()
        .map(|r| (r.cell, r.point.clone(), r.seed))
        .collect();
    // tiny.toml has seed = 3.
    assert_eq!(cells[0], (0, vec![0, 0], 3));
    assert_eq!(cells[1], (0, vec![0, 0], 4));
    assert_eq!(cells[2], (1, vec![0, 1], 3));
    assert_eq!(cells[11], (5, vec![2, 1], 4));
    assert!(p.runs.iter().enumerate().all(|(i, r)| r.index == i));
    assert_eq!(p.axes[1].labels, ["-4", "4"]);
    assert_eq!(p.axes[0].x, [Some(0.0), Some(0.1), Some(0.2)]);
}

#[test]
fn each_run_gets_its_settings_and_seed_in_the_trial_and_the_world() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let file = SweepFile::load(&sweep_file(
        dir.path(),
        r#"
[[axis]]
field = "replay.start_offset.lateral_m"
values = [0.0, 0.25]

[[axis]]
name = "light"
labels = ["day", "dusk"]
together."scene.lighting.sun_intensity" = [0.9, 0.2]
together."scene.lighting.ambient_intensity" = [0.3, 0.05]

[[axis]]
field = "nav.teach.max_features"
values = [25, 50]
"#,
    ))
    .unwrap();
    let here = Plan::make(&file, &out, false, Some(2)).unwrap();
    assert_eq!(here.runs.len(), 16, "8 cells, --seeds 2");
    // Cell (0.25, dusk, 25), second seed.
    let run = here
        .runs
        .iter()
        .find(|r| r.point == [1, 1, 0] && r.seed == 4)
        .unwrap();
    assert_eq!(
        here.cell_labels(run),
        ["lateral_m=0.25", "light=dusk", "max_features=25"]
    );
    let (spec, scene) = here.run(&out, run.index).unwrap();
    assert_eq!(spec.replay.start_offset.lateral_m, 0.25);
    // What the sweep does not set stays the base trial's.
    assert_eq!(spec.replay.start_offset.yaw_deg, -2.0);
    assert_eq!(spec.nav.teach.max_features, 25);
    assert_eq!(spec.seed, 4);
    assert_eq!(spec.camera_model().seed, 4);
    assert_eq!(scene.lighting.sun_intensity, 0.2);
    assert_eq!(scene.lighting.ambient_intensity, 0.05);
    // The world's assets still resolve against the world file's directory.
    assert!(
        scene.base_dir.ends_with("tests/data"),
        "{:?}",
        scene.base_dir
    );
}

#[test]
fn a_random_sample_is_reproducible_and_a_subset_of_the_grid() {
    let body = |seed: u64| {
        format!(
            "sample = {{ random = 5, seed = {seed} }}\n[[axis]]\nfield = \"replay.start_offset.lateral_m\"\nrange = {{ from = 0, to = 0.5, steps = 6 }}\n[[axis]]\nfield = \"replay.start_offset.yaw_deg\"\nvalues = [0, 2, 4]\n"
        )
    };
    let a = plan(&body(7)).unwrap();
    let b = plan(&body(7)).unwrap();
    let c = plan(&body(8)).unwrap();
    assert_eq!(a.runs, b.runs);
    assert_eq!(a.runs.len(), 5);
    let points = |p: &Plan| p.runs.iter().map(|r| r.point.clone()).collect::<Vec<_>>();
    assert_ne!(points(&a), points(&c), "another seed, another sample");
    let mut sorted = points(&a);
    sorted.sort();
    sorted.dedup();
    assert_eq!(sorted, points(&a), "distinct cells, in grid order");
    assert!(points(&a).iter().all(|p| p[0] < 6 && p[1] < 3));
    assert_eq!(a.axes[0].labels, ["0", "0.1", "0.2", "0.3", "0.4", "0.5"]);
}

#[test]
fn bad_sweeps_are_refused_with_line_and_field() {
    // An unknown field, found by the trial's own parser (line of the values).
    let (line, field, message) =
        refused("\n[[axis]]\nfield = \"replay.start_offset.latral_m\"\nvalues = [0.1]\n");
    assert_eq!((line, field.as_str()), (5, "replay.start_offset.latral_m"));
    assert!(message.contains("unknown field `latral_m`"), "{message}");
    // A value the trial refuses.
    let (line, _, message) =
        refused("\n[[axis]]\nfield = \"replay.start_offset.lateral_m\"\nvalues = [0, 25]\n");
    assert_eq!(line, 5);
    assert!(
        message.contains("value 25") && message.contains("within ±10"),
        "{message}"
    );
    // A wrong type.
    let (_, _, message) = refused("[[axis]]\nfield = \"camera.preset\"\nvalues = [3]\n");
    assert!(message.contains("expected a string"), "{message}");
    // A value the world refuses.
    let (line, _, message) =
        refused("[[axis]]\nfield = \"scene.lighting.sun_elevation_deg\"\nvalues = [30, 120]\n");
    assert_eq!(line, 4, "the values' line, below the trial's");
    assert!(message.contains("the world would be refused"), "{message}");
    assert!(
        !message.contains(".toml:"),
        "no line of the edited text: {message}"
    );
    // A path through a number.
    let (_, _, message) = refused("[[axis]]\nfield = \"replay.forward_mps.x\"\nvalues = [1]\n");
    assert!(message.contains("is a float, not a table"), "{message}");
    // Fields that change together need as many values each.
    let (_, field, message) = refused(
        "[[axis]]\ntogether.\"replay.forward_mps\" = [0.1, 0.2]\ntogether.\"replay.turn_rate_dps\" = [3]\n",
    );
    assert_eq!(field, "axis[0].together");
    assert!(message.contains("has 1 values"), "{message}");
    // Settings fine alone but not together (a time limit the speed cannot meet).
    let (_, _, message) = refused(
        "[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.2, 0.1]\n[[axis]]\nfield = \"replay.time_limit_s\"\nvalues = [10, 60]\n",
    );
    assert!(
        message.contains("cell (forward_mps=0.1, time_limit_s=10)"),
        "{message}"
    );
    // The sweep's own fields.
    for (body, expect) in [
        (
            "[[axis]]\nfield = \"seed\"\nvalues = [1, 2]\n",
            "use the sweep's `seeds`",
        ),
        (
            "[[axis]]\nfield = \"a..b\"\nvalues = [1]\n",
            "field path `a..b`",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1, 0.1]\n",
            "appears twice",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\nvalues = []\n",
            "at least one value",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\n",
            "expected `field` with `values` or `range`",
        ),
        (
            "seeds = 0\n[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1]\n",
            "1 to 1000 runs per cell",
        ),
        (
            "sample = { random = 3, seed = 1 }\n[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1]\n",
            "1 to 1 cells",
        ),
        ("axis = []\n", "at least one [[axis]]"),
        (
            "seedz = 2\n[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1]\n",
            "unknown field `seedz`",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\nrange = { from = 0.1, to = 0.2, steps = 1 }\n",
            "steps from 2",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1]\nlabels = [\"a\", \"b\"]\n",
            "expected 1 labels",
        ),
        (
            "[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.1]\n[[axis]]\nfield = \"replay.forward_mps\"\nvalues = [0.2]\n",
            "already swept by axis[0]",
        ),
    ] {
        let (_, _, message) = refused(body);
        assert!(message.contains(expect), "{body:?}: {message}");
    }
}

#[test]
fn a_directory_holds_one_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let file = SweepFile::load(&sweep_file(dir.path(), OFFSETS)).unwrap();
    let p = Plan::make(&file, &out, false, None).unwrap();
    assert_eq!(p.save_or_check(&out).unwrap(), PlanFile::Written);
    assert_eq!(p.save_or_check(&out).unwrap(), PlanFile::Existing);
    assert_eq!(
        Plan::load(&out).unwrap(),
        p,
        "plan.json reads back as written"
    );
    let quick = Plan::make(&file, &out, true, None).unwrap();
    let e = quick.save_or_check(&out).unwrap_err().to_string();
    assert!(
        e.contains("holds another plan") && e.contains("--quick"),
        "{e}"
    );
    let fewer = Plan::make(&file, &out, false, Some(1)).unwrap();
    let e = fewer.save_or_check(&out).unwrap_err().to_string();
    assert!(e.contains("seeds"), "{e}");
    std::fs::write(out.join("plan.json"), "{ not json").unwrap();
    let e = Plan::load(&out).unwrap_err().to_string();
    assert!(e.contains("not a sweep plan"), "{e}");
}

#[test]
fn every_shipped_sweep_plans() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("sweeps");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let file = SweepFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
            let tmp = tempfile::tempdir().unwrap();
            let p = Plan::make(&file, tmp.path(), false, None).unwrap_or_else(|e| panic!("{e}"));
            assert!(!p.runs.is_empty(), "{}", path.display());
            n += 1;
        }
    }
    assert!(n >= 1, "no sweep files in {}", dir.display());
}
