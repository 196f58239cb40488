//! The real-photograph fixtures (`nav/tests/fixtures/photos/`): scikit-image's sample
//! images warped by known affine maps, the features to track, their true positions and
//! OpenCV's result. Shared by `nav/tests/klt_photos.rs` and `nav/examples/klt_photos.rs`.
#![allow(dead_code)] // each user takes a different part

use std::collections::BTreeMap;
use std::path::PathBuf;

use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{KltConfig, Point, Track, track_features};

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/photos")
        .join(name)
}

pub fn load(name: &str) -> Pyramid {
    let img = image::open(fixture(name))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .to_luma8();
    let (w, h) = img.dimensions();
    let gray = GrayImage::new(w as usize, h as usize, img.into_raw()).unwrap();
    Pyramid::new(&gray, 4)
}

/// One feature of `points.csv`.
pub struct Feature {
    pub start: Point,
    /// True position in frame 1; None for the unrelated-image cases.
    pub truth: Option<Point>,
    /// OpenCV's calcOpticalFlowPyrLK: status 1 and its position.
    pub opencv: Option<Point>,
}

/// (photo, case) → features, in file order.
pub fn cases() -> BTreeMap<(String, String), Vec<Feature>> {
    let text = std::fs::read_to_string(fixture("points.csv")).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("photo,case,id,x0,y0,x_true,y_true,opencv_status,opencv_x,opencv_y")
    );
    let mut out: BTreeMap<(String, String), Vec<Feature>> = BTreeMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 10, "{line}");
        let num = |s: &str| s.parse::<f32>().unwrap();
        let point = |x: &str, y: &str| (!x.is_empty()).then(|| Point::new(num(x), num(y)));
        let feature = Feature {
            start: Point::new(num(f[3]), num(f[4])),
            truth: point(f[5], f[6]),
            opencv: (f[7] == "1").then(|| Point::new(num(f[8]), num(f[9]))),
        };
        out.entry((f[0].to_string(), f[1].to_string()))
            .or_default()
            .push(feature);
    }
    out
}

pub fn track(config: &KltConfig, photo: &str, case: &str, features: &[Feature]) -> Vec<Track> {
    let from = load(&format!("{photo}.png"));
    let to_name = match case.strip_prefix("unrelated:") {
        Some(other) => format!("{other}.png"),
        None => format!("{photo}-{case}.png"),
    };
    let to = load(&to_name);
    let points: Vec<Point> = features.iter().map(|f| f.start).collect();
    track_features(config, &from, &to, &points, None)
}

pub fn within(p: Point, truth: Point) -> bool {
    p.distance(truth) < 0.5
}

/// The tracker as `qualnav track` runs it (7×7, 4 levels) and as the navigator runs it.
pub fn configs() -> [(&'static str, KltConfig); 2] {
    [
        ("default", KltConfig::default()),
        ("camera frames", KltConfig::for_camera_frames()),
    ]
}
