//! The teaching database of §IV-A: per segment, per feature that survived the segment,
//! its 25×25 gray-level patch from the segment's first image and its image coordinates
//! in the first and the last (milestone) image; plus the settings it was taught with.
//!
//! A route is stored as a versioned, integrity-checked byte string (this crate does no
//! file I/O; the CLI writes the bytes atomically):
//!
//! ```text
//! offset  size  field
//!      0     8  magic  b"QNAVRTE\0"
//!      8     2  format version, u16 little-endian (currently 1)
//!     10     2  reserved, zero
//!     12     8  payload length in bytes, u64 little-endian
//!     20     4  CRC-32 (IEEE) of the payload, u32 little-endian
//!     24     …  payload: the `Route` encoded with postcard (serde)
//! ```
//!
//! Loading checks, in order: magic (a foreign file), version (a file from a newer
//! qualnav), length (a truncated or padded file), checksum (a corrupted byte), decoding,
//! and the route's own invariants (patch sizes, finite coordinates). Every failure is a
//! [`RouteError`]; nothing panics and nothing silently wrong is returned.

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::klt::Point;

/// First bytes of every route file.
pub const MAGIC: [u8; 8] = *b"QNAVRTE\0";
/// The format version this build writes and the newest it reads.
pub const FORMAT_VERSION: u16 = 1;
/// Size of the fixed header before the payload.
pub const HEADER_LEN: usize = 24;

/// Why a byte string is not a usable route.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum RouteError {
    /// The bytes do not start with [`MAGIC`].
    #[error("not a qualnav route file (expected magic bytes {expected:?} at the start)")]
    NotARoute {
        /// The magic bytes, escaped.
        expected: String,
    },
    /// Written by a newer qualnav.
    #[error(
        "route file format version {found} is newer than this qualnav supports (up to {supported}); upgrade qualnav"
    )]
    UnsupportedVersion {
        /// The file's format version.
        found: u16,
        /// [`FORMAT_VERSION`].
        supported: u16,
    },
    /// Format version 0, which no qualnav writes.
    #[error("route file format version 0 is not a valid version")]
    InvalidVersion,
    /// Fewer bytes than the header or its payload length says.
    #[error("route file is truncated: {needed} bytes expected, {actual} present")]
    Truncated {
        /// Bytes the header promises.
        needed: u64,
        /// Bytes present.
        actual: u64,
    },
    /// Bytes after the payload.
    #[error("route file has {extra} unexpected bytes after the payload")]
    TrailingBytes {
        /// How many.
        extra: u64,
    },
    /// The payload does not match its checksum.
    #[error(
        "route file is corrupted: payload checksum {computed:#010x} does not match the stored {stored:#010x}"
    )]
    ChecksumMismatch {
        /// The checksum in the header.
        stored: u32,
        /// The checksum of the payload read.
        computed: u32,
    },
    /// The payload is not a route.
    #[error("route payload could not be decoded: {0}")]
    Decode(String),
    /// The route fails [`Route::validate`] (the message says why).
    #[error("route is inconsistent: {0}")]
    Invalid(String),
    /// The route could not be serialized.
    #[error("route could not be encoded: {0}")]
    Encode(String),
}

/// The settings a route was taught with; replay checks its frames against them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RouteSettings {
    /// Width of the teaching images, pixels (paper: 320).
    pub image_width: u32,
    /// Height of the teaching images, pixels (paper: 240).
    pub image_height: u32,
    /// Travel time per segment, seconds (paper: 0.8 s).
    pub segment_duration_s: f64,
    /// Side of the stored square patches, pixels (paper: 25).
    pub patch_size: u32,
    /// Most features selected per segment (paper: 50).
    pub max_features: u32,
}

/// One stored feature (§IV-A).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredFeature {
    /// The `patch_size × patch_size` gray-level patch from the segment's first image,
    /// row-major, centred on `first` (pixel (half, half) of the patch is the feature).
    pub patch: Vec<u8>,
    /// Position in the segment's first image, pixels.
    pub first: Point,
    /// Position in the segment's last (milestone) image, pixels.
    pub milestone: Point,
}

/// One segment of the taught path.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// Teaching frame index of the segment's first image (counted from 0).
    pub first_frame: u64,
    /// Teaching frame index of the milestone image (the segment's last).
    pub milestone_frame: u64,
    /// Time of the first image, seconds on the teaching clock.
    pub first_time_s: f64,
    /// Time of the milestone image, seconds on the teaching clock.
    pub milestone_time_s: f64,
    /// The features that were tracked through the whole segment.
    pub features: Vec<StoredFeature>,
}

/// A taught route: what replay needs, and nothing more.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Route {
    /// How the route was taught.
    pub settings: RouteSettings,
    /// The segments in order; each one's milestone image is the next one's first.
    pub segments: Vec<Segment>,
}

impl Route {
    /// Checks the invariants replay relies on.
    pub fn validate(&self) -> Result<(), RouteError> {
        let s = &self.settings;
        if s.image_width == 0 || s.image_height == 0 {
            return Err(RouteError::Invalid(format!(
                "image size {}×{} must be positive",
                s.image_width, s.image_height
            )));
        }
        if s.patch_size == 0 || s.patch_size.is_multiple_of(2) {
            return Err(RouteError::Invalid(format!(
                "patch size {} must be odd and positive",
                s.patch_size
            )));
        }
        if !(s.segment_duration_s.is_finite() && s.segment_duration_s > 0.0) {
            return Err(RouteError::Invalid(format!(
                "segment duration {} s must be positive",
                s.segment_duration_s
            )));
        }
        let patch_len = (s.patch_size as usize).pow(2);
        let (w, h) = (s.image_width as f32, s.image_height as f32);
        let inside = |p: Point| {
            p.x.is_finite() && p.y.is_finite() && (0.0..w).contains(&p.x) && (0.0..h).contains(&p.y)
        };
        for (i, seg) in self.segments.iter().enumerate() {
            // NaN compares false with everything: check finiteness before order, or a
            // NaN time passes both.
            if !(seg.first_time_s.is_finite() && seg.milestone_time_s.is_finite()) {
                return Err(RouteError::Invalid(format!(
                    "segment {i}: times {} s and {} s must be finite",
                    seg.first_time_s, seg.milestone_time_s
                )));
            }
            if seg.milestone_frame < seg.first_frame || seg.milestone_time_s < seg.first_time_s {
                return Err(RouteError::Invalid(format!(
                    "segment {i} ends (frame {}, {} s) before it starts (frame {}, {} s)",
                    seg.milestone_frame, seg.milestone_time_s, seg.first_frame, seg.first_time_s
                )));
            }
            for (j, f) in seg.features.iter().enumerate() {
                if f.patch.len() != patch_len {
                    return Err(RouteError::Invalid(format!(
                        "segment {i} feature {j}: patch has {} pixels, expected {patch_len}",
                        f.patch.len()
                    )));
                }
                if !inside(f.first) || !inside(f.milestone) {
                    return Err(RouteError::Invalid(format!(
                        "segment {i} feature {j}: coordinates {:?} / {:?} outside the {}×{} image",
                        f.first, f.milestone, s.image_width, s.image_height
                    )));
                }
            }
        }
        Ok(())
    }

    /// Total number of stored features.
    pub fn feature_count(&self) -> usize {
        self.segments.iter().map(|s| s.features.len()).sum()
    }

    /// The route as a file: header + checksummed payload (see the module docs).
    pub fn to_bytes(&self) -> Result<Vec<u8>, RouteError> {
        let payload = postcard::to_stdvec(self).map_err(|e| RouteError::Encode(e.to_string()))?;
        let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        out.extend_from_slice(&0u16.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        out.extend_from_slice(&payload);
        Ok(out)
    }

    /// Reads a route written by [`Route::to_bytes`], checking every layer.
    pub fn from_bytes(bytes: &[u8]) -> Result<Route, RouteError> {
        let actual = bytes.len() as u64;
        // A foreign file: judge by as much of the magic as there is, so that a truncated
        // route is reported as truncated and a short foreign file as foreign.
        let magic_len = bytes.len().min(MAGIC.len());
        if bytes[..magic_len] != MAGIC[..magic_len] {
            return Err(RouteError::NotARoute {
                expected: String::from_utf8_lossy(&MAGIC[..7]).into_owned(),
            });
        }
        if bytes.len() < HEADER_LEN {
            return Err(RouteError::Truncated {
                needed: HEADER_LEN as u64,
                actual,
            });
        }
        let u16_at = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
        let version = u16_at(8);
        if version == 0 {
            return Err(RouteError::InvalidVersion);
        }
        if version > FORMAT_VERSION {
            return Err(RouteError::UnsupportedVersion {
                found: version,
                supported: FORMAT_VERSION,
            });
        }
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&bytes[12..20]);
        let payload_len = u64::from_le_bytes(len_bytes);
        let mut crc_bytes = [0u8; 4];
        crc_bytes.copy_from_slice(&bytes[20..24]);
        let stored = u32::from_le_bytes(crc_bytes);
        let needed = (HEADER_LEN as u64).saturating_add(payload_len);
        if actual < needed {
            return Err(RouteError::Truncated { needed, actual });
        }
        if actual > needed {
            return Err(RouteError::TrailingBytes {
                extra: actual - needed,
            });
        }
        let payload = &bytes[HEADER_LEN..];
        let computed = crc32fast::hash(payload);
        if computed != stored {
            return Err(RouteError::ChecksumMismatch { stored, computed });
        }
        let (route, rest): (Route, &[u8]) =
            postcard::take_from_bytes(payload).map_err(|e| RouteError::Decode(e.to_string()))?;
        if !rest.is_empty() {
            return Err(RouteError::Decode(format!(
                "{} bytes left over after the route",
                rest.len()
            )));
        }
        route.validate()?;
        Ok(route)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_route() -> Route {
        let feature = |k: u8| StoredFeature {
            patch: (0..625).map(|i| (i as u8).wrapping_mul(k)).collect(),
            first: Point::new(100.5 + f32::from(k), 80.25),
            milestone: Point::new(90.0, 70.0 + f32::from(k)),
        };
        Route {
            settings: RouteSettings {
                image_width: 320,
                image_height: 240,
                segment_duration_s: 0.8,
                patch_size: 25,
                max_features: 50,
            },
            segments: vec![
                Segment {
                    first_frame: 0,
                    milestone_frame: 12,
                    first_time_s: 0.0,
                    milestone_time_s: 0.8,
                    features: vec![feature(1), feature(2)],
                },
                Segment {
                    first_frame: 12,
                    milestone_frame: 24,
                    first_time_s: 0.8,
                    milestone_time_s: 1.6,
                    features: vec![feature(3)],
                },
            ],
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let route = sample_route();
        let bytes = route.to_bytes().unwrap();
        assert_eq!(&bytes[..8], &MAGIC);
        assert_eq!(Route::from_bytes(&bytes).unwrap(), route);
    }

    #[test]
    fn every_truncation_is_an_error() {
        let bytes = sample_route().to_bytes().unwrap();
        for len in 0..bytes.len() {
            let err = Route::from_bytes(&bytes[..len]).unwrap_err();
            assert!(
                matches!(err, RouteError::Truncated { .. }),
                "len {len}: {err}"
            );
        }
    }

    #[test]
    fn every_flipped_payload_byte_is_caught() {
        let bytes = sample_route().to_bytes().unwrap();
        for i in HEADER_LEN..bytes.len() {
            let mut bad = bytes.clone();
            bad[i] ^= 0x5a;
            assert!(matches!(
                Route::from_bytes(&bad),
                Err(RouteError::ChecksumMismatch { .. })
            ));
        }
    }

    #[test]
    fn invalid_content_with_a_valid_checksum_is_rejected() {
        let mut route = sample_route();
        route.segments[1].features[0].patch.pop();
        let bytes = route.to_bytes().unwrap();
        assert!(matches!(
            Route::from_bytes(&bytes),
            Err(RouteError::Invalid(_))
        ));
    }
}
