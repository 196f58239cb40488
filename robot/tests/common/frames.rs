//! Synthetic camera frames for the robot tests (here and in the root's `tests/robot_cli.rs`,
//! which includes this file by path): a blob texture and a forward drive towards it.
//! No robot or libc types, so the root test can use it as it is.

#![allow(dead_code)]

use qualnav::image::GrayImage;

/// A deterministic texture: smooth blobs of many sizes, good KLT corners everywhere.
pub fn texture(width: usize, height: usize, seed: u32) -> GrayImage {
    let mut state = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
    let mut rand = move || {
        state ^= state << 13;
        state ^= state >> 17;
        state ^= state << 5;
        state
    };
    let blobs: Vec<(f32, f32, f32, f32)> = (0..400)
        .map(|_| {
            let x = (rand() % width as u32) as f32;
            let y = (rand() % height as u32) as f32;
            let r = 3.0 + (rand() % 20) as f32;
            let v = (rand() % 200) as f32 - 100.0;
            (x, y, r, v)
        })
        .collect();
    GrayImage::from_fn(width, height, |x, y| {
        let mut v = 128.0f32;
        for &(bx, by, r, a) in &blobs {
            let d2 = (x as f32 - bx).powi(2) + (y as f32 - by).powi(2);
            if d2 < r * r * 4.0 {
                v += a * (-d2 / (r * r)).exp();
            }
        }
        v.clamp(0.0, 255.0) as u8
    })
}

/// Frames of driving straight towards a textured wall: each frame is the world image
/// magnified about its centre a little more (the expansion of forward motion).
pub fn forward_frames(count: usize, zoom_per_frame: f32, seed: u32) -> Vec<GrayImage> {
    let world = texture(640, 480, seed);
    (0..count)
        .map(|i| {
            let zoom = 1.0 + zoom_per_frame * i as f32;
            GrayImage::from_fn(320, 240, |x, y| {
                // Output pixel → world pixel: centre, shrink by zoom, world centre.
                let wx = 320.0 + (x as f32 - 160.0) / zoom;
                let wy = 240.0 + (y as f32 - 120.0) / zoom;
                let (x0, y0) = (wx.floor(), wy.floor());
                let (fx, fy) = (wx - x0, wy - y0);
                let px =
                    |xx: f32, yy: f32| f32::from(world.get(xx as usize, yy as usize).unwrap_or(0));
                let v = px(x0, y0) * (1.0 - fx) * (1.0 - fy)
                    + px(x0 + 1.0, y0) * fx * (1.0 - fy)
                    + px(x0, y0 + 1.0) * (1.0 - fx) * fy
                    + px(x0 + 1.0, y0 + 1.0) * fx * fy;
                v.round() as u8
            })
        })
        .collect()
}
