//! Pixel-format conversion for the cameras: YUYV (take the luma), MJPEG (decode, keep the
//! luma) and any-size gray to the navigator's working size (320×240, the paper's
//! resolution, §V) by area averaging, which does not alias when shrinking.

use image::ImageFormat;
use qualnav::image::GrayImage;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum ConvertError {
    #[error("YUYV frame of {got} bytes is too small for {width}×{height} (stride {stride})")]
    ShortYuyv {
        got: usize,
        width: usize,
        height: usize,
        stride: usize,
    },
    #[error("MJPEG frame could not be decoded: {0}")]
    Jpeg(String),
    #[error("image of {width}×{height} has no pixels")]
    Empty { width: usize, height: usize },
}

/// The luma channel of a packed YUYV (Y0 U Y1 V) frame.
pub fn yuyv_to_gray(
    data: &[u8],
    width: usize,
    height: usize,
    stride: usize,
) -> Result<GrayImage, ConvertError> {
    let stride = stride.max(width * 2);
    let needed = if height == 0 {
        0
    } else {
        stride * (height - 1) + width * 2
    };
    if width == 0 || height == 0 {
        return Err(ConvertError::Empty { width, height });
    }
    if data.len() < needed {
        return Err(ConvertError::ShortYuyv {
            got: data.len(),
            width,
            height,
            stride,
        });
    }
    Ok(GrayImage::from_fn(width, height, |x, y| {
        data[y * stride + 2 * x]
    }))
}

/// Webcams often send MJPEG without Huffman tables (the AVI1 convention: the standard
/// tables are implied). When a frame has no DHT segment, an APP0 "AVI1" marker is
/// inserted after SOI so the decoder supplies the standard tables.
fn with_mjpeg_marker(data: &[u8]) -> Option<Vec<u8>> {
    let has_dht = data.windows(2).any(|w| w == [0xFF, 0xC4]);
    if has_dht || data.len() < 2 || data[..2] != [0xFF, 0xD8] {
        return None;
    }
    let mut out = Vec::with_capacity(data.len() + 9);
    out.extend_from_slice(&data[..2]);
    out.extend_from_slice(&[0xFF, 0xE0, 0x00, 0x07, b'A', b'V', b'I', b'1', 0x00]);
    out.extend_from_slice(&data[2..]);
    Some(out)
}

/// Decodes one (M)JPEG frame to gray.
pub fn mjpeg_to_gray(data: &[u8]) -> Result<GrayImage, ConvertError> {
    let patched = with_mjpeg_marker(data);
    let bytes = patched.as_deref().unwrap_or(data);
    let decoded = image::load_from_memory_with_format(bytes, ImageFormat::Jpeg)
        .map_err(|e| ConvertError::Jpeg(e.to_string()))?
        .to_luma8();
    let (w, h) = (decoded.width() as usize, decoded.height() as usize);
    GrayImage::new(w, h, decoded.into_raw()).map_err(|_| ConvertError::Empty {
        width: w,
        height: h,
    })
}

/// Resamples to `width`×`height` by averaging the source area under each output pixel
/// (with fractional coverage at the edges), or copies when the size already matches.
pub fn resize_gray(src: &GrayImage, width: usize, height: usize) -> GrayImage {
    let (sw, sh) = (src.width(), src.height());
    if sw == width && sh == height {
        return src.clone();
    }
    let sx = sw as f64 / width as f64;
    let sy = sh as f64 / height as f64;
    let px = src.pixels();
    // Per output column: the source columns it covers and their weights.
    let spans = |scale: f64, n_out: usize, n_in: usize| -> Vec<Vec<(usize, f64)>> {
        (0..n_out)
            .map(|o| {
                let a = o as f64 * scale;
                let b = ((o + 1) as f64 * scale).min(n_in as f64);
                let mut v = Vec::new();
                let mut i = a.floor() as usize;
                while (i as f64) < b && i < n_in {
                    let lo = a.max(i as f64);
                    let hi = b.min((i + 1) as f64);
                    if hi > lo {
                        v.push((i, hi - lo));
                    }
                    i += 1;
                }
                if v.is_empty() {
                    v.push(((a as usize).min(n_in - 1), 1.0));
                }
                v
            })
            .collect()
    };
    let xs = spans(sx, width, sw);
    let ys = spans(sy, height, sh);
    let mut out = vec![0u8; width * height];
    for (oy, yspan) in ys.iter().enumerate() {
        for (ox, xspan) in xs.iter().enumerate() {
            let mut sum = 0.0;
            let mut weight = 0.0;
            for &(iy, wy) in yspan {
                let row = &px[iy * sw..(iy + 1) * sw];
                for &(ix, wx) in xspan {
                    sum += f64::from(row[ix]) * wx * wy;
                    weight += wx * wy;
                }
            }
            out[oy * width + ox] = (sum / weight).round().clamp(0.0, 255.0) as u8;
        }
    }
    GrayImage::new(width, height, out).expect("buffer sized width × height")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_keeps_luma_and_honours_stride() {
        // 2×2 image, stride 6 (2 bytes padding per row).
        let data = [10, 128, 20, 128, 0, 0, 30, 128, 40, 128, 0, 0];
        let g = yuyv_to_gray(&data, 2, 2, 6).unwrap();
        assert_eq!(g.pixels(), &[10, 20, 30, 40]);
        assert!(matches!(
            yuyv_to_gray(&data[..9], 2, 2, 6),
            Err(ConvertError::ShortYuyv { .. })
        ));
        assert!(yuyv_to_gray(&data, 0, 2, 6).is_err());
    }

    #[test]
    fn area_resize_averages_blocks() {
        // 4×2 → 2×1: each output pixel averages a 2×2 block.
        let src = GrayImage::new(4, 2, vec![0, 10, 100, 200, 20, 30, 100, 0]).unwrap();
        let out = resize_gray(&src, 2, 1);
        assert_eq!(out.pixels(), &[15, 100]);
        // 640×480 → 320×240 keeps a constant image constant.
        let flat = GrayImage::from_fn(640, 480, |_, _| 77);
        let out = resize_gray(&flat, 320, 240);
        assert_eq!((out.width(), out.height()), (320, 240));
        assert!(out.pixels().iter().all(|&p| p == 77));
        // Non-integer ratio (1280×720 → 320×240) still covers every source pixel.
        let ramp = GrayImage::from_fn(1280, 720, |x, _| (x / 5) as u8);
        let out = resize_gray(&ramp, 320, 240);
        assert!(out.get(0, 0).unwrap() <= 1 && out.get(319, 239).unwrap() >= 254);
    }

    #[test]
    fn mjpeg_decodes_to_gray() {
        let rgb = image::RgbImage::from_fn(64, 48, |x, _| {
            image::Rgb([(x * 4) as u8, (x * 4) as u8, (x * 4) as u8])
        });
        let mut jpeg = Vec::new();
        image::DynamicImage::ImageRgb8(rgb)
            .write_to(&mut std::io::Cursor::new(&mut jpeg), ImageFormat::Jpeg)
            .unwrap();
        let g = mjpeg_to_gray(&jpeg).unwrap();
        assert_eq!((g.width(), g.height()), (64, 48));
        let left = i32::from(g.get(2, 24).unwrap());
        let right = i32::from(g.get(61, 24).unwrap());
        assert!(left < 30 && right > 220, "{left} {right}");
        assert!(matches!(
            mjpeg_to_gray(b"not a jpeg"),
            Err(ConvertError::Jpeg(_))
        ));
    }

    #[test]
    fn mjpeg_without_huffman_tables_gets_the_standard_ones() {
        // Encode with the standard tables, then strip every DHT segment, as a webcam
        // would send it.
        let gray = image::GrayImage::from_fn(32, 32, |x, y| image::Luma([((x + y) * 4) as u8]));
        let mut jpeg = Vec::new();
        image::DynamicImage::ImageLuma8(gray)
            .write_to(&mut std::io::Cursor::new(&mut jpeg), ImageFormat::Jpeg)
            .unwrap();
        let mut stripped = Vec::new();
        let mut i = 0;
        while i + 1 < jpeg.len() {
            if jpeg[i] == 0xFF && jpeg[i + 1] == 0xC4 {
                let len = usize::from(u16::from_be_bytes([jpeg[i + 2], jpeg[i + 3]]));
                i += 2 + len;
                continue;
            }
            if jpeg[i] == 0xFF && jpeg[i + 1] == 0xDA {
                stripped.extend_from_slice(&jpeg[i..]);
                break;
            }
            stripped.push(jpeg[i]);
            i += 1;
        }
        assert!(!stripped.windows(2).any(|w| w == [0xFF, 0xC4]));
        let g = mjpeg_to_gray(&stripped).unwrap();
        assert_eq!((g.width(), g.height()), (32, 32));
    }
}
