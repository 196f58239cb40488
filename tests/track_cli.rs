//! End-to-end tests of `qualnav track` on generated PNG/JPEG files: tracks come out right
//! (CSV layout, ids, frame 0, accuracy, lost stays lost, gain/bias switch), and every bad
//! input gives one error line naming the file (and line), a non-zero exit and no --out.

#[path = "../nav/tests/klt_common/mod.rs"]
mod klt_common;

use klt_common::Texture;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const W: usize = 160;
const H: usize = 120;

fn qualnav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qualnav"))
        .args(args)
        .env("RUST_LOG", "warn")
        // The error line a user sees, without the backtrace a developer may have enabled.
        .env("RUST_BACKTRACE", "0")
        .env("RUST_LIB_BACKTRACE", "0")
        .output()
        .expect("run qualnav")
}

/// Writes the texture shifted by (dx, dy) under gain/bias as a gray PNG.
fn write_frame(dir: &Path, name: &str, dx: f32, dy: f32, gain: f32, bias: f32) -> PathBuf {
    let img = Texture::new(21).render(W, H, gain, bias, |x, y| (x - dx, y - dy));
    let path = dir.join(name);
    image::GrayImage::from_raw(W as u32, H as u32, img.pixels().to_vec())
        .unwrap()
        .save(&path)
        .unwrap();
    path
}

#[derive(Debug)]
struct Row {
    frame: usize,
    id: usize,
    x: f32,
    y: f32,
    status: String,
    reason: String,
}

fn parse(csv: &str) -> Vec<Row> {
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("frame,id,x,y,status,alpha,beta,residue,contrast,reason")
    );
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 10, "{l}");
            Row {
                frame: f[0].parse().unwrap(),
                id: f[1].parse().unwrap(),
                x: f[2].parse().unwrap(),
                y: f[3].parse().unwrap(),
                status: f[4].to_string(),
                reason: f[9].to_string(),
            }
        })
        .collect()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn tracks_a_shifted_sequence_to_subpixel_accuracy() {
    let dir = tempfile::tempdir().unwrap();
    let shifts = [(0.0, 0.0), (1.5, -0.5), (3.2, -1.1)];
    let frames: Vec<PathBuf> = shifts
        .iter()
        .enumerate()
        .map(|(k, &(dx, dy))| write_frame(dir.path(), &format!("f{k}.png"), dx, dy, 1.0, 0.0))
        .collect();
    let out = dir.path().join("tracks.csv");
    let o = qualnav(&[
        "track",
        s(&frames[0]),
        s(&frames[1]),
        s(&frames[2]),
        "--max-features",
        "20",
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(o.stdout.is_empty(), "with --out nothing goes to stdout");
    let csv = std::fs::read_to_string(&out).unwrap();
    let rows = parse(&csv);
    assert_eq!(rows.len(), 3 * 20);
    let mut good = 0;
    for id in 0..20 {
        let r: Vec<&Row> = rows.iter().filter(|r| r.id == id).collect();
        assert_eq!(r.iter().map(|r| r.frame).collect::<Vec<_>>(), [0, 1, 2]);
        assert_eq!(r[0].status, "tracked");
        for (k, &(dx, dy)) in shifts.iter().enumerate() {
            let e = ((r[k].x - r[0].x - dx).powi(2) + (r[k].y - r[0].y - dy).powi(2)).sqrt();
            if r[k].status == "tracked" && e < 0.1 {
                good += 1;
            }
        }
    }
    assert!(good >= 57, "{good} of 60 positions within 0.1 px");

    // Without --out the same CSV goes to stdout.
    let o = qualnav(&[
        "track",
        s(&frames[0]),
        s(&frames[1]),
        s(&frames[2]),
        "--max-features",
        "20",
    ]);
    assert!(o.status.success());
    assert_eq!(String::from_utf8(o.stdout).unwrap(), csv);
}

#[test]
fn points_file_sets_ids_and_a_lost_feature_stays_lost() {
    let dir = tempfile::tempdir().unwrap();
    // The scene moves 6 px left per frame: a feature at x = 10 leaves the image.
    let f0 = write_frame(dir.path(), "a.png", 0.0, 0.0, 1.0, 0.0);
    let f1 = write_frame(dir.path(), "b.png", -6.0, 0.0, 1.0, 0.0);
    let f2 = write_frame(dir.path(), "c.png", -12.0, 0.0, 1.0, 0.0);
    let points = dir.path().join("p.csv");
    std::fs::write(&points, "x,y\n80,60\n10,60\n\n100.5,30.25\n").unwrap();
    let o = qualnav(&["track", s(&f0), s(&f1), s(&f2), "--points", s(&points)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = parse(&String::from_utf8(o.stdout).unwrap());
    assert_eq!(rows.len(), 9);
    let at = |frame, id| {
        rows.iter()
            .find(|r| r.frame == frame && r.id == id)
            .unwrap()
    };
    assert_eq!((at(0, 2).x, at(0, 2).y), (100.5, 30.25));
    assert_eq!(at(1, 1).status, "lost");
    assert_eq!(at(1, 1).reason, "out_of_image");
    assert_eq!(at(2, 1).status, "lost");
    for id in [0, 2] {
        let r = at(2, id);
        assert_eq!(r.status, "tracked");
        assert!((r.x - (at(0, id).x - 12.0)).abs() < 0.1);
        assert!((r.y - at(0, id).y).abs() < 0.1);
    }
}

#[test]
fn no_gain_bias_switches_the_illumination_model_off() {
    let dir = tempfile::tempdir().unwrap();
    let f0 = write_frame(dir.path(), "a.png", 0.0, 0.0, 1.0, 0.0);
    let f1 = write_frame(dir.path(), "b.png", 1.2, 0.8, 0.6, 30.0);
    let count = |extra: &[&str]| {
        let mut args = vec!["track", s(&f0), s(&f1)];
        args.extend_from_slice(extra);
        let o = qualnav(&args);
        assert!(o.status.success());
        parse(&String::from_utf8(o.stdout).unwrap())
            .iter()
            .filter(|r| r.frame == 1 && r.status == "tracked")
            .count()
    };
    let (with, without) = (count(&[]), count(&["--no-gain-bias"]));
    assert!(with >= 45, "gain/bias kept {with}");
    assert!(without <= with / 2, "plain kept {without}");
}

#[test]
fn colour_png_and_jpeg_frames_are_read_as_gray() {
    let dir = tempfile::tempdir().unwrap();
    let gray0 = Texture::new(5).render(W, H, 1.0, 0.0, |x, y| (x, y));
    let gray1 = Texture::new(5).render(W, H, 1.0, 0.0, |x, y| (x - 1.0, y));
    let rgb = |g: &qualnav::image::GrayImage| {
        image::RgbImage::from_fn(W as u32, H as u32, |x, y| {
            let v = g.get(x as usize, y as usize).unwrap();
            image::Rgb([v, v, v])
        })
    };
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.jpg"));
    rgb(&gray0).save(&a).unwrap();
    rgb(&gray1).save(&b).unwrap();
    let o = qualnav(&["track", s(&a), s(&b), "--max-features", "10"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = parse(&String::from_utf8(o.stdout).unwrap());
    let moved: Vec<f32> = (0..10)
        .filter_map(|id| {
            let r0 = rows.iter().find(|r| r.frame == 0 && r.id == id)?;
            let r1 = rows.iter().find(|r| r.frame == 1 && r.id == id)?;
            (r1.status == "tracked").then_some(r1.x - r0.x)
        })
        .collect();
    assert!(moved.len() >= 8);
    assert!(moved.iter().all(|dx| (dx - 1.0).abs() < 0.25), "{moved:?}");
}

/// Runs a failing command with `--out` and checks the error names `needle`, is one line,
/// and nothing was written.
fn fails(args: &[&str], needles: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never.csv");
    let mut all: Vec<&str> = args.to_vec();
    all.extend_from_slice(&["--out", s(&out)]);
    let o = qualnav(&all);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "should fail: {args:?}");
    for n in needles {
        assert!(err.contains(n), "error `{err}` should name `{n}`");
    }
    assert_eq!(err.trim().lines().count(), 1, "one error line: `{err}`");
    assert!(o.stdout.is_empty());
    assert!(!out.exists(), "nothing may be written to --out");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        0,
        "no temp files left"
    );
}

#[test]
fn bad_inputs_fail_cleanly_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let f0 = write_frame(dir.path(), "a.png", 0.0, 0.0, 1.0, 0.0);
    let f1 = write_frame(dir.path(), "b.png", 1.0, 0.0, 1.0, 0.0);
    let missing = dir.path().join("missing.png");
    fails(&["track", s(&f0), s(&missing)], &["missing.png"]);

    let garbage = dir.path().join("garbage.png");
    std::fs::write(&garbage, b"this is not an image").unwrap();
    fails(&["track", s(&garbage), s(&f1)], &["garbage.png"]);

    let small = dir.path().join("small.png");
    image::GrayImage::from_pixel(80, 60, image::Luma([9]))
        .save(&small)
        .unwrap();
    fails(
        &["track", s(&f0), s(&small)],
        &["small.png", "80×60", "160×120"],
    );

    let points = |name: &str, text: &str| {
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let cases = [
        (points("header.csv", "u,v\n1,2\n"), "header.csv:1"),
        (points("number.csv", "x,y\n10,20\n30,abc\n"), "number.csv:3"),
        (points("fields.csv", "x,y\n10,20,30\n"), "fields.csv:2"),
        (points("nan.csv", "x,y\n40,40\nNaN,3\n"), "nan.csv:3"),
        (
            points("outside.csv", "x,y\n40,40\n\n500,3\n"),
            "outside.csv:4",
        ),
        (points("empty.csv", ""), "empty.csv"),
        (points("only_header.csv", "x,y\n"), "only_header.csv"),
    ];
    for (path, needle) in &cases {
        fails(&["track", s(&f0), s(&f1), "--points", s(path)], &[needle]);
    }
    let nowhere = dir.path().join("nowhere.csv");
    fails(
        &["track", s(&f0), s(&f1), "--points", s(&nowhere)],
        &["nowhere.csv"],
    );
    fails(&["track", s(&f0), s(&f1), "--window", "6"], &["--window"]);
    fails(&["track", s(&f0), s(&f1), "--window", "129"], &["--window"]);
    fails(&["track", s(&f0), s(&f1), "--levels", "0"], &["--levels"]);
}

#[test]
fn a_single_frame_is_a_usage_error() {
    let o = qualnav(&["track", "only.png"]);
    assert!(!o.status.success());
}

#[test]
fn help_explains_input_and_output() {
    let o = qualnav(&["track", "--help"]);
    assert!(o.status.success());
    let help = String::from_utf8(o.stdout).unwrap();
    for needle in [
        "frame,id,x,y,status,alpha,beta,residue,contrast,reason",
        "--points",
        "x,y",
        "--no-gain-bias",
        "lost feature stays lost",
        "out_of_image",
    ] {
        assert!(help.contains(needle), "help should mention `{needle}`");
    }
}
