//! Shi–Tomasi selection (§III): the "Must show" selection item of issue 2 — features are at
//! least the minimum distance apart, inside the border, none on a flat region, best first —
//! and top-up selection away from features already tracked.

mod klt_common;

use klt_common::Texture;
use qualnav::image::{GrayImage, Pyramid};
use qualnav::klt::{KltConfig, Point, Selected, select_features};

const W: usize = 320;
const H: usize = 240;

/// The texture with its left half replaced by flat gray: no feature may land there.
fn half_flat() -> GrayImage {
    let mut img = Texture::new(5).render(W, H, 1.0, 0.0, |x, y| (x, y));
    for y in 0..H {
        for x in 0..W / 2 {
            img.pixels_mut()[y * W + x] = 128;
        }
    }
    img
}

fn check_invariants(sel: &[Selected], config: &KltConfig, existing: &[Point]) {
    let border = config.border_px.max(config.effective_window() / 2 + 2) as f32;
    for (i, a) in sel.iter().enumerate() {
        let p = a.point;
        assert!(p.x >= border && p.y >= border, "{p:?} inside the border");
        assert!(p.x <= W as f32 - 1.0 - border && p.y <= H as f32 - 1.0 - border);
        assert!(a.min_eigenvalue >= config.min_eigenvalue);
        for b in &sel[i + 1..] {
            assert!(
                p.distance(b.point) >= config.min_distance_px,
                "{p:?} {:?}",
                b.point
            );
        }
        for e in existing {
            assert!(p.distance(*e) >= config.min_distance_px);
        }
    }
    for pair in sel.windows(2) {
        assert!(
            pair[0].min_eigenvalue >= pair[1].min_eigenvalue,
            "not best-first"
        );
    }
}

#[test]
fn selection_is_spaced_inside_the_border_best_first_and_off_flat_regions() {
    let config = KltConfig::default();
    let pyr = Pyramid::new(&half_flat(), 1);
    let sel = select_features(&pyr, &config, 50, &[]);
    assert_eq!(sel.len(), 50);
    check_invariants(&sel, &config, &[]);
    // The flat half (x < 160, minus the half window touching the texture) holds none.
    let half = (config.effective_window() / 2) as f32;
    assert!(sel.iter().all(|s| s.point.x > (W / 2) as f32 - 1.0 - half));
    // Best first really is "the best": the first is the largest eigenvalue anywhere.
    let all = select_features(
        &pyr,
        &KltConfig {
            min_distance_px: 0.0,
            ..config.clone()
        },
        1,
        &[],
    );
    assert_eq!(all[0].point, sel[0].point);
}

#[test]
fn flat_and_tiny_images_give_no_features() {
    let config = KltConfig::default();
    let flat = GrayImage::from_fn(W, H, |_, _| 77);
    assert!(select_features(&Pyramid::new(&flat, 3), &config, 50, &[]).is_empty());
    let tiny = GrayImage::from_fn(5, 5, |x, y| (x * 50 + y * 7) as u8);
    assert!(select_features(&Pyramid::new(&tiny, 3), &config, 50, &[]).is_empty());
    let texture = Texture::new(1).render(W, H, 1.0, 0.0, |x, y| (x, y));
    assert!(select_features(&Pyramid::new(&texture, 1), &config, 0, &[]).is_empty());
}

#[test]
fn top_up_selects_only_away_from_existing_features() {
    let config = KltConfig::default();
    let texture = Texture::new(9).render(W, H, 1.0, 0.0, |x, y| (x, y));
    let pyr = Pyramid::new(&texture, 1);
    let first: Vec<Point> = select_features(&pyr, &config, 30, &[])
        .iter()
        .map(|s| s.point)
        .collect();
    // Existing features also off the pixel grid and outside the image must be handled.
    let mut existing = first.clone();
    existing.push(Point::new(100.5, 50.25));
    existing.push(Point::new(-40.0, 1e9));
    existing.push(Point::new(f32::NAN, 3.0));
    let more = select_features(&pyr, &config, 30, &existing);
    assert_eq!(more.len(), 30);
    let finite: Vec<Point> = existing
        .iter()
        .copied()
        .filter(|p| p.x.is_finite())
        .collect();
    check_invariants(&more, &config, &finite);
}
