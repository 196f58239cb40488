//! Cloud shade on the ground: a tileable field of cloud cover baked once into a
//! texture, which drifts with the wind (`[lighting.clouds]` of a scene).
//!
//! Baked because llvmpipe shades every ground pixel: one filtered 8-bit lookup costs a
//! fraction of the twelve lattice hashes per pixel it replaces.

use qualnav_scenes::Clouds;

/// The cloud field is baked once into a tileable texture `CLOUD_PERIOD_CELLS` cloud
/// sizes across, `CLOUD_TEXELS` texels a side (0.6 m a texel for 40 m clouds: finer
/// than the soft edge of a cloud shadow, so bilinear filtering keeps its shape).
pub(super) const CLOUD_PERIOD_CELLS: f64 = 8.0;
pub(super) const CLOUD_TEXELS: u32 = 512;

/// The baked cloud field on the GPU and the sampler that reads it.
pub(super) fn cloud_field(
    device: &wgpu::Device,
    queue: &wgpu::Queue,
    clouds: Option<&Clouds>,
) -> (wgpu::TextureView, wgpu::Sampler) {
    let extent = wgpu::Extent3d {
        width: CLOUD_TEXELS,
        height: CLOUD_TEXELS,
        depth_or_array_layers: 1,
    };
    let cloud = device.create_texture(&wgpu::TextureDescriptor {
        label: Some("cloud cover"),
        size: extent,
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format: wgpu::TextureFormat::R8Unorm,
        usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        view_formats: &[],
    });
    queue.write_texture(
        wgpu::TexelCopyTextureInfo {
            texture: &cloud,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        &cloud_cover_texels(clouds),
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(CLOUD_TEXELS),
            rows_per_image: Some(CLOUD_TEXELS),
        },
        extent,
    );
    let view = cloud.create_view(&Default::default());
    // The cloud field has one level: a sampler without mipmap filtering, so the
    // rasteriser fetches 4 texels, not 8.
    let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
        label: Some("cloud cover"),
        address_mode_u: wgpu::AddressMode::Repeat,
        address_mode_v: wgpu::AddressMode::Repeat,
        mag_filter: wgpu::FilterMode::Linear,
        min_filter: wgpu::FilterMode::Linear,
        ..Default::default()
    });
    (view, sampler)
}

/// The shader's `cloud` and `cloud_offset` uniforms at `time_s`: where the baked field
/// lies over the ground now (it drifts with the wind), its scale and darkness.
pub(super) fn cloud_uniforms(clouds: Option<&Clouds>, time_s: f64) -> ([f32; 4], [f32; 4]) {
    match clouds {
        Some(c) => (
            [
                0.0,
                (1.0 / (c.scale_m * CLOUD_PERIOD_CELLS)) as f32,
                c.darkness as f32,
                1.0,
            ],
            [
                (c.velocity_mps[0] * time_s) as f32,
                (c.velocity_mps[1] * time_s) as f32,
                0.0,
                0.0,
            ],
        ),
        None => ([0.0; 4], [0.0; 4]),
    }
}

/// The cloud field, one tile of `CLOUD_PERIOD_CELLS` cloud sizes a side: how much of
/// each point is covered, 0..=255. Three octaves of tileable value noise, thresholded
/// softly at the level that leaves exactly the scene's `cover` of the tile in shade.
fn cloud_cover_texels(clouds: Option<&Clouds>) -> Vec<u8> {
    use qualnav_scenes::texture::value_noise;
    let side = CLOUD_TEXELS as usize;
    let Some(c) = clouds else {
        return vec![0; side * side];
    };
    let cells = CLOUD_PERIOD_CELLS as i64;
    let noise: Vec<f64> = (0..side * side)
        .map(|i| {
            let u = ((i % side) as f64 + 0.5) / side as f64;
            let v = ((i / side) as f64 + 0.5) / side as f64;
            0.5 * value_noise(u, v, cells, c.seed)
                + 0.3 * value_noise(u, v, 2 * cells, c.seed ^ 0x5bd1)
                + 0.2 * value_noise(u, v, 4 * cells, c.seed ^ 0x9e37)
        })
        .collect();
    // The level that `cover` of the field lies above.
    let mut sorted = noise.clone();
    sorted.sort_by(f64::total_cmp);
    let at = ((1.0 - c.cover.clamp(0.0, 1.0)) * (sorted.len() - 1) as f64).round() as usize;
    let threshold = sorted[at];
    // Soft edges: the shade ramps up over ±0.04 of noise around the level (a few metres).
    noise
        .iter()
        .map(|&n| {
            let t = ((n - (threshold - 0.04)) / 0.08).clamp(0.0, 1.0);
            (t * t * (3.0 - 2.0 * t) * 255.0).round() as u8
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clouds(cover: f64, seed: u64) -> Clouds {
        Clouds {
            cover,
            scale_m: 40.0,
            velocity_mps: [1.0, 0.0],
            darkness: 0.5,
            seed,
        }
    }

    /// The baked field keeps the scene's promise: `cover` is the fraction of the ground
    /// in cloud shadow (a texel counts when more than half covered), for light and
    /// heavy cloud and more than one seed; seeds give different fields; no clouds, no
    /// cover. The tile wraps without a seam: opposite edges differ no more than
    /// neighbouring texels inside do.
    #[test]
    fn baked_cloud_field_covers_the_scenes_fraction_and_tiles() {
        let side = CLOUD_TEXELS as usize;
        for seed in [3, 11] {
            for cover in [0.2, 0.3, 0.5, 0.7] {
                let t = cloud_cover_texels(Some(&clouds(cover, seed)));
                let shaded = t.iter().filter(|&&c| c > 127).count() as f64 / t.len() as f64;
                assert!(
                    (shaded - cover).abs() < 0.01,
                    "cover {cover}, seed {seed}: {shaded:.3} of the ground shaded"
                );
                let step = |a: u8, b: u8| (a as i32 - b as i32).abs();
                let inner = (0..side)
                    .map(|y| step(t[y * side + side / 2], t[y * side + side / 2 + 1]))
                    .max()
                    .unwrap();
                let seam = (0..side)
                    .map(|y| step(t[y * side + side - 1], t[y * side]))
                    .max()
                    .unwrap();
                assert!(seam <= inner.max(8), "seam step {seam} vs inner {inner}");
            }
        }
        assert_ne!(
            cloud_cover_texels(Some(&clouds(0.5, 3))),
            cloud_cover_texels(Some(&clouds(0.5, 11)))
        );
        assert!(cloud_cover_texels(None).iter().all(|&c| c == 0));
    }
}
