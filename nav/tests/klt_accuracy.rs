//! Subpixel accuracy of the symmetric pyramidal tracker (§III) under known warps — the
//! "Must show" accuracy items of issue 2. Frames are area-sampled renderings of a
//! continuous texture at warped coordinates (see `klt_common`), so no interpolation bias
//! favours the tracker.

mod klt_common;

use klt_common::{Rng, Texture, Warp, quantile};
use qualnav::image::Pyramid;
use qualnav::klt::{KltConfig, Point, select_features, track_features};

const W: usize = 320;
const H: usize = 240;

struct Outcome {
    /// Error of every feature that could be tracked (its true position keeps the window
    /// inside the second frame); lost ones count as infinite error.
    errors: Vec<f32>,
}

impl Outcome {
    fn within(&self, px: f32) -> f32 {
        self.errors.iter().filter(|&&e| e <= px).count() as f32 / self.errors.len() as f32
    }
}

/// Selects features in a rendering of `texture`, renders the same scene under `warp`,
/// tracks, and returns the errors against the warp's ground truth.
fn run(texture: Texture, warp: Warp, config: &KltConfig, out: &mut Outcome) {
    let first = texture.render(W, H, 1.0, 0.0, |x, y| (x, y));
    let second = texture.render(W, H, 1.0, 0.0, |x, y| {
        let p = warp.invert(Point::new(x, y));
        (p.x, p.y)
    });
    let (pa, pb) = (
        Pyramid::new(&first, config.pyramid_levels),
        Pyramid::new(&second, config.pyramid_levels),
    );
    let selected = select_features(&pa, config, 150, &[]);
    assert!(
        selected.len() >= 100,
        "texture too poor: {}",
        selected.len()
    );
    let points: Vec<Point> = selected.iter().map(|s| s.point).collect();
    let tracks = track_features(config, &pa, &pb, &points, None);
    let margin = (config.effective_window() / 2 + 2) as f32;
    for (p, t) in points.iter().zip(&tracks) {
        let truth = warp.apply(*p);
        if truth.x < margin
            || truth.y < margin
            || truth.x > W as f32 - 1.0 - margin
            || truth.y > H as f32 - 1.0 - margin
        {
            continue; // nobody could track it: its window is not in the second frame
        }
        let e = if t.status.is_tracked() {
            t.point.distance(truth)
        } else {
            f32::INFINITY
        };
        out.errors.push(e);
    }
}

fn report(name: &str, o: &Outcome) {
    eprintln!(
        "{name}: n={} median={:.4} p95={:.4} within0.5={:.3}",
        o.errors.len(),
        quantile(&o.errors, 0.5),
        quantile(&o.errors, 0.95),
        o.within(0.5)
    );
}

#[test]
fn small_translations_are_tracked_to_subpixel_accuracy() {
    let config = KltConfig::default();
    let mut rng = Rng::new(1);
    let mut o = Outcome { errors: Vec::new() };
    for seed in 0..4 {
        let warp = Warp::translation(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
        run(Texture::new(seed), warp, &config, &mut o);
    }
    report("±2 px", &o);
    assert!(quantile(&o.errors, 0.5) <= 0.05);
    assert!(quantile(&o.errors, 0.95) <= 0.15);
}

#[test]
fn large_translations_are_tracked_with_the_default_pyramid() {
    // The default (4 levels, gain/bias on); the issue asks for ≥ 3 levels.
    let config = KltConfig::default();
    assert!(config.pyramid_levels >= 3);
    let mut rng = Rng::new(2);
    let mut o = Outcome { errors: Vec::new() };
    for seed in 10..14 {
        let warp = Warp::translation(rng.range(-15.0, 15.0), rng.range(-15.0, 15.0));
        run(Texture::new(seed), warp, &config, &mut o);
    }
    // The issue's own reference point: OpenCV's case, (12.3, −8.6) px.
    run(
        Texture::new(20),
        Warp::translation(12.3, -8.6),
        &config,
        &mut o,
    );
    report("±15 px", &o);
    assert!(o.within(0.5) >= 0.90);
    assert!(quantile(&o.errors, 0.5) <= 0.06);
}

#[test]
fn plain_tracker_reaches_15_px_with_exactly_three_levels() {
    // With exactly 3 levels the plain symmetric tracker meets the same bar; the gain/bias
    // model narrows the basin of a 7×7 window (about 88 % within 0.5 px at 3 levels), which
    // is why the default pyramid has 4 levels.
    let config = KltConfig {
        pyramid_levels: 3,
        illumination: qualnav::klt::Illumination::Constant,
        ..KltConfig::default()
    };
    let mut rng = Rng::new(2);
    let mut o = Outcome { errors: Vec::new() };
    for seed in 10..14 {
        let warp = Warp::translation(rng.range(-15.0, 15.0), rng.range(-15.0, 15.0));
        run(Texture::new(seed), warp, &config, &mut o);
    }
    run(
        Texture::new(20),
        Warp::translation(12.3, -8.6),
        &config,
        &mut o,
    );
    report("±15 px, plain, 3 levels", &o);
    assert!(o.within(0.5) >= 0.90);
    assert!(quantile(&o.errors, 0.5) <= 0.06);
}

#[test]
fn small_rotations_and_scalings_are_tracked() {
    let config = KltConfig::default();
    let mut rng = Rng::new(3);
    let mut o = Outcome { errors: Vec::new() };
    for seed in 30..34 {
        let warp = Warp {
            centre: Point::new(W as f32 / 2.0, H as f32 / 2.0),
            angle_deg: rng.range(-3.0, 3.0),
            scale: rng.range(0.97, 1.03),
            shift: Point::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0)),
        };
        run(Texture::new(seed), warp, &config, &mut o);
    }
    report("rot/scale", &o);
    assert!(quantile(&o.errors, 0.5) <= 0.1);
}
