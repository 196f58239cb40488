use super::*;

fn pseudo_random(width: usize, height: usize, seed: u32) -> FloatImage {
    let mut state = seed.wrapping_mul(2_654_435_761).max(1);
    let data = (0..width * height)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            (state % 256) as f32
        })
        .collect();
    FloatImage::new(width, height, data).unwrap()
}

/// The 2-D binomial blur written directly, sampled at even pixels.
fn naive_downsample(img: &FloatImage) -> FloatImage {
    let k = [1.0, 4.0, 6.0, 4.0, 1.0].map(|v: f32| v / 16.0);
    let (w, h) = (img.width(), img.height());
    let (ow, oh) = (w.div_ceil(2), h.div_ceil(2));
    let mut data = Vec::new();
    for oy in 0..oh {
        for ox in 0..ow {
            let mut acc = 0.0;
            for (j, kj) in k.iter().enumerate() {
                for (i, ki) in k.iter().enumerate() {
                    let x = mirror(2 * ox as isize + i as isize - 2, w);
                    let y = mirror(2 * oy as isize + j as isize - 2, h);
                    acc += kj * ki * img.get(x, y).unwrap();
                }
            }
            data.push(acc);
        }
    }
    FloatImage::new(ow, oh, data).unwrap()
}

#[test]
fn downsample_matches_the_direct_2d_blur_for_every_small_size() {
    for w in 1..14 {
        for h in 1..9 {
            let img = pseudo_random(w, h, (w * 31 + h) as u32);
            let fast = img.downsample();
            let slow = naive_downsample(&img);
            assert_eq!((fast.width(), fast.height()), (slow.width(), slow.height()));
            for (a, b) in fast.data().iter().zip(slow.data()) {
                assert!((a - b).abs() < 1e-3, "{w}×{h}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn bilinear_interpolates_inside_and_refuses_outside() {
    let img = FloatImage::new(3, 2, vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0]).unwrap();
    assert_eq!(img.bilinear(0.0, 0.0), Some(0.0));
    assert_eq!(img.bilinear(2.0, 1.0), Some(50.0));
    assert_eq!(img.bilinear(0.5, 0.5), Some(20.0));
    assert_eq!(img.bilinear(1.25, 0.0), Some(12.5));
    assert_eq!(img.bilinear(-0.01, 0.0), None);
    assert_eq!(img.bilinear(2.01, 0.0), None);
    assert_eq!(img.bilinear(f32::NAN, 0.0), None);
    let single = FloatImage::new(1, 1, vec![7.0]).unwrap();
    assert_eq!(single.bilinear(0.0, 0.0), Some(7.0));
}

#[test]
fn gradients_of_a_ramp_are_its_slopes() {
    let img = FloatImage::new(
        6,
        5,
        (0..30)
            .map(|i| (2 * (i % 6) + 5 * (i / 6)) as f32)
            .collect(),
    )
    .unwrap();
    let (gx, gy) = img.gradients();
    assert!(gx.data().iter().all(|&g| g == 2.0));
    assert!(gy.data().iter().all(|&g| g == 5.0));
}

#[test]
fn pyramid_halves_and_stops_at_the_smallest_useful_level() {
    let img = GrayImage::from_fn(320, 240, |x, y| (x ^ y) as u8);
    let p = Pyramid::new(&img, 4);
    assert_eq!(p.levels(), 4);
    assert_eq!((p.level(3).width(), p.level(3).height()), (40, 30));
    let patch = GrayImage::from_fn(25, 25, |x, y| (x * y) as u8);
    let p = Pyramid::new(&patch, 6);
    // 25 → 13 → 7 → 4; a further level would be 2×2.
    assert_eq!(p.levels(), 4);
    assert_eq!(Pyramid::new(&patch, 0).levels(), 1);
    assert_eq!(p.level(0).data()[26], 1.0);
}

#[test]
fn gaussian_blur_keeps_flat_images_and_spreads_an_impulse_by_sigma() {
    let flat = FloatImage::new(9, 7, vec![42.0; 63]).unwrap();
    assert!(
        flat.gaussian_blur(0.7)
            .data()
            .iter()
            .all(|&v| (v - 42.0).abs() < 1e-4)
    );
    assert_eq!(flat.gaussian_blur(0.0), flat);
    let mut impulse = vec![0.0; 21 * 21];
    impulse[10 * 21 + 10] = 1.0;
    let blurred = FloatImage::new(21, 21, impulse).unwrap().gaussian_blur(1.5);
    let (mut sum, mut var_x) = (0.0, 0.0);
    for (k, &v) in blurred.data().iter().enumerate() {
        sum += v;
        var_x += v * ((k % 21) as f32 - 10.0).powi(2);
    }
    assert!((sum - 1.0).abs() < 1e-4, "{sum}");
    assert!((var_x - 1.5 * 1.5).abs() < 0.05, "{var_x}");
}

#[test]
fn gaussian_blur_is_the_direct_sum_bit_for_bit_at_every_size() {
    // The interior's vectorised pass must add the same terms in the same order as the
    // direct sum with mirrored indices: the tracker's results may not depend on it.
    for (w, h) in [(1, 1), (2, 5), (5, 3), (6, 6), (7, 9), (25, 25), (64, 17)] {
        let img = pseudo_random(w, h, (w * 31 + h) as u32);
        for sigma in [0.7, 1.3] {
            let taps = gaussian_taps(sigma).unwrap();
            let r = (taps.len() / 2) as isize;
            let tap_sum = |f: &dyn Fn(isize) -> f32| {
                let mut acc = 0.0;
                for (k, t) in taps.iter().enumerate() {
                    acc += t * f(k as isize - r);
                }
                acc
            };
            let rows: Vec<f32> = (0..w * h)
                .map(|i| {
                    let (x, y) = ((i % w) as isize, i / w);
                    tap_sum(&|d| img.data[y * w + mirror(x + d, w)])
                })
                .collect();
            let direct: Vec<f32> = (0..w * h)
                .map(|i| {
                    let (x, y) = (i % w, (i / w) as isize);
                    tap_sum(&|d| rows[mirror(y + d, h) * w + x])
                })
                .collect();
            assert_eq!(img.gaussian_blur(sigma).data, direct, "{w}×{h}, σ {sigma}");
        }
    }
}

#[test]
fn the_noise_gain_is_how_much_the_blur_shrinks_pixel_noise() {
    let noise = pseudo_random(200, 200, 3);
    let sd = |img: &FloatImage| {
        // The interior, away from the mirrored border.
        let v: Vec<f32> = (20..180)
            .flat_map(|y| (20..180).map(move |x| (x, y)))
            .map(|(x, y)| img.get(x, y).unwrap())
            .collect();
        let m = v.iter().sum::<f32>() / v.len() as f32;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32).sqrt()
    };
    let ratio = sd(&noise.gaussian_blur(0.7)) / sd(&noise);
    let gain = gaussian_noise_gain(0.7);
    assert!((ratio - gain).abs() < 0.02, "{ratio} vs {gain}");
    assert!((gain - 0.41).abs() < 0.01, "{gain}");
    assert_eq!(gaussian_noise_gain(0.0), 1.0);
}

#[test]
fn the_tracker_reads_level_0_smoothed_and_the_coarse_levels_as_they_are() {
    let img = GrayImage::from_fn(64, 48, |x, y| ((x * 37 + y * 91) % 251) as u8);
    let p = Pyramid::new(&img, 3);
    let smoothed = p
        .level(0)
        .gaussian_blur(Pyramid::TRACKING_SMOOTHING_SIGMA_PX);
    assert_eq!(p.tracking_level(0), &smoothed);
    assert_ne!(p.tracking_level(0), p.level(0));
    assert_eq!(p.tracking_level(2), p.level(2));
}

#[test]
fn float_image_rejects_wrong_sizes() {
    assert!(matches!(
        FloatImage::new(0, 3, vec![]),
        Err(ImageError::Empty { .. })
    ));
    assert!(matches!(
        FloatImage::new(2, 2, vec![0.0; 3]),
        Err(ImageError::WrongLength { .. })
    ));
}
