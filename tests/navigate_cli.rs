//! End to end: `qualnav teach`, `qualnav route inspect` and `qualnav replay` on
//! directories of PNG frames generated here (the nav crate's test corridor), the way a
//! researcher runs the navigator on recordings from any robot.

#[path = "../nav/tests/support/mod.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use support::*;

fn qualnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("the qualnav binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Writes the frames as frame_0000.png, ... into a new directory `dir/name`.
fn write_frames(dir: &Path, name: &str, frames: &[qualnav::drive::Frame]) -> PathBuf {
    let out = dir.join(name);
    std::fs::create_dir(&out).unwrap();
    for (i, f) in frames.iter().enumerate() {
        let img = image::GrayImage::from_raw(
            f.image.width() as u32,
            f.image.height() as u32,
            f.image.pixels().to_vec(),
        )
        .unwrap();
        img.save(out.join(format!("frame_{i:04}.png"))).unwrap();
    }
    out
}

/// Two 0.8 s segments at 30 fps along the corridor.
const TAUGHT: usize = 49;

#[test]
fn teach_inspect_and_replay_recorded_frames() {
    let tmp = tempfile::tempdir().unwrap();
    let scene = Scene::default();
    let taught = render_frames(
        &scene,
        &straight_path(TAUGHT, SPEED_MPS, 0.0, 0.0),
        Some(&Noise {
            sigma: SIGMA,
            seed: 1,
        }),
    );
    let teach_dir = write_frames(tmp.path(), "teach", &taught);
    // A non-image file in the directory is skipped, not decoded.
    std::fs::write(teach_dir.join("notes.txt"), "recorded on a sunny day").unwrap();
    let route = tmp.path().join("corridor.route");

    let out = qualnav(&[
        "teach",
        "--frames",
        teach_dir.to_str().unwrap(),
        "--fps",
        "30",
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(
        text(&out.stdout).contains("taught 2 segments"),
        "{}",
        text(&out.stdout)
    );
    assert!(route.is_file());

    let out = qualnav(&["route", "inspect", route.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let inspect = text(&out.stdout);
    assert!(inspect.contains("320×240"), "{inspect}");
    assert!(inspect.contains("segment length  0.8 s"), "{inspect}");
    assert!(inspect.contains("0..24"), "{inspect}");
    assert!(inspect.contains("24..48"), "{inspect}");

    // Replay: the same path with fresh noise, a few frames past the end.
    let replay = render_frames(
        &scene,
        &straight_path(TAUGHT + 5, SPEED_MPS, 0.0, 0.0),
        Some(&Noise {
            sigma: SIGMA,
            seed: 2,
        }),
    );
    let replay_dir = write_frames(tmp.path(), "replay", &replay);
    let csv_path = tmp.path().join("decisions.csv");
    let out = qualnav(&[
        "replay",
        "--route",
        route.to_str().unwrap(),
        "--frames",
        replay_dir.to_str().unwrap(),
        "--fps",
        "30",
        "--out",
        csv_path.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let summary = text(&out.stdout);
    assert!(
        summary.contains("replayed 54 frames against 2 segments"),
        "{summary}"
    );
    assert!(summary.contains("finished"), "{summary}");
    let csv = std::fs::read_to_string(&csv_path).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "frame,time_s,segment,state,n_left,n_right,command,mse_px2,tracked,file"
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 54);
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), 10);
        assert_eq!(row[0], i.to_string());
        let t: f64 = row[1].parse().unwrap();
        assert!((t - i as f64 / 30.0).abs() < 1e-5);
        assert_eq!(row[9], format!("frame_{i:04}.png"));
        assert!(["straight", "left", "right", "stop"].contains(&row[6]));
    }
    assert_eq!(rows[0][3], "driving");
    assert!(rows[0][7].parse::<f64>().unwrap() > 0.0);
    assert_eq!(rows.last().unwrap()[3], "finished");
    assert_eq!(rows.last().unwrap()[6], "stop");
    assert!(rows.iter().any(|r| r[2] == "1"), "reached segment 1");
    // No temporary file is left beside the outputs.
    let leftovers: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn bad_input_fails_clearly_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let route = tmp.path().join("out.route");

    // No frames.
    let out = qualnav(&[
        "teach",
        "--frames",
        empty.to_str().unwrap(),
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("no frames"),
        "{}",
        text(&out.stderr)
    );
    assert!(!route.exists());

    // A directory that does not exist.
    let out = qualnav(&[
        "teach",
        "--frames",
        tmp.path().join("missing").to_str().unwrap(),
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("cannot read the frames directory"));

    // Frames of two sizes: the message names the odd file.
    let mixed = tmp.path().join("mixed");
    std::fs::create_dir(&mixed).unwrap();
    image::GrayImage::from_fn(64, 48, |x, y| image::Luma([(x * 3 + y * 5) as u8]))
        .save(mixed.join("a.png"))
        .unwrap();
    image::GrayImage::from_fn(32, 24, |x, y| image::Luma([(x + y) as u8]))
        .save(mixed.join("b.png"))
        .unwrap();
    let out = qualnav(&[
        "teach",
        "--frames",
        mixed.to_str().unwrap(),
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("b.png") && err.contains("one size"), "{err}");
    assert!(!route.exists());

    // A file that is not an image, though named like one.
    let broken = tmp.path().join("broken");
    std::fs::create_dir(&broken).unwrap();
    std::fs::write(broken.join("frame_0000.png"), b"not a png").unwrap();
    let out = qualnav(&[
        "teach",
        "--frames",
        broken.to_str().unwrap(),
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        text(&out.stderr).contains("cannot decode frame"),
        "{}",
        text(&out.stderr)
    );

    // Route files that are not routes.
    let foreign = tmp.path().join("foreign.route");
    std::fs::copy(mixed.join("a.png"), &foreign).unwrap();
    let out = qualnav(&["route", "inspect", foreign.to_str().unwrap()]);
    assert!(!out.status.success());
    let err = text(&out.stderr);
    assert!(err.contains("not a qualnav route file"), "{err}");
    assert!(err.contains("foreign.route"), "{err}");

    let out = qualnav(&[
        "route",
        "inspect",
        tmp.path().join("nope.route").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("cannot read route file"));

    // Replay with a bad route writes no decisions.
    let csv = tmp.path().join("decisions.csv");
    let out = qualnav(&[
        "replay",
        "--route",
        foreign.to_str().unwrap(),
        "--frames",
        mixed.to_str().unwrap(),
        "--out",
        csv.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(!csv.exists());

    let out = qualnav(&[
        "teach",
        "--frames",
        mixed.to_str().unwrap(),
        "--fps",
        "0",
        "--out",
        route.to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(text(&out.stderr).contains("--fps"));
}
