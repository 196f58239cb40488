//! Route files (§IV-A's database on disk): round trip and every corrupt-file case.

use qualnav::klt::Point;
use qualnav::route::{
    FORMAT_VERSION, HEADER_LEN, Route, RouteError, RouteSettings, Segment, StoredFeature,
};

fn route() -> Route {
    let segments = (0..4u64)
        .map(|s| Segment {
            first_frame: 24 * s,
            milestone_frame: 24 * (s + 1),
            first_time_s: 0.8 * s as f64,
            milestone_time_s: 0.8 * (s + 1) as f64,
            features: (0..50u32)
                .map(|k| StoredFeature {
                    patch: (0..625u32)
                        .map(|i| ((i * 7 + k * 13 + s as u32) % 251) as u8)
                        .collect(),
                    first: Point::new(20.0 + 5.0 * k as f32, 30.5 + k as f32),
                    milestone: Point::new(18.25 + 5.5 * k as f32, 29.0 + k as f32),
                })
                .collect(),
        })
        .collect();
    Route {
        settings: RouteSettings {
            image_width: 320,
            image_height: 240,
            segment_duration_s: 0.8,
            patch_size: 25,
            max_features: 50,
        },
        segments,
    }
}

#[test]
fn route_round_trips_bit_exactly() {
    let route = route();
    let bytes = route.to_bytes().unwrap();
    let back = Route::from_bytes(&bytes).unwrap();
    assert_eq!(back, route);
    assert_eq!(back.to_bytes().unwrap(), bytes);
    assert_eq!(back.feature_count(), 200);
}

#[test]
fn truncated_file_is_reported_as_truncated() {
    let bytes = route().to_bytes().unwrap();
    for len in [
        0,
        5,
        HEADER_LEN - 1,
        HEADER_LEN,
        bytes.len() / 2,
        bytes.len() - 1,
    ] {
        let err = Route::from_bytes(&bytes[..len]).unwrap_err();
        assert!(matches!(err, RouteError::Truncated { .. }), "{len}: {err}");
        assert!(err.to_string().contains("truncated"));
    }
}

#[test]
fn corrupted_byte_is_caught_by_the_checksum() {
    let mut bytes = route().to_bytes().unwrap();
    let i = bytes.len() / 3;
    bytes[i] = bytes[i].wrapping_add(1);
    let err = Route::from_bytes(&bytes).unwrap_err();
    assert!(matches!(err, RouteError::ChecksumMismatch { .. }), "{err}");
}

#[test]
fn foreign_file_is_not_a_route() {
    let png = b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0\x01\x40\0\0\0\xf0\x08\0\0\0\0\0\0\0";
    let err = Route::from_bytes(png).unwrap_err();
    assert!(matches!(err, RouteError::NotARoute { .. }), "{err}");
    let err = Route::from_bytes(b"hello").unwrap_err();
    assert!(matches!(err, RouteError::NotARoute { .. }), "{err}");
}

#[test]
fn newer_version_asks_for_an_upgrade() {
    let mut bytes = route().to_bytes().unwrap();
    bytes[8..10].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    let err = Route::from_bytes(&bytes).unwrap_err();
    assert_eq!(
        err,
        RouteError::UnsupportedVersion {
            found: FORMAT_VERSION + 1,
            supported: FORMAT_VERSION
        }
    );
    assert!(err.to_string().contains("newer"));
}

#[test]
fn padded_file_is_rejected() {
    let mut bytes = route().to_bytes().unwrap();
    bytes.extend_from_slice(b"junk");
    assert_eq!(
        Route::from_bytes(&bytes).unwrap_err(),
        RouteError::TrailingBytes { extra: 4 }
    );
}

#[test]
fn a_non_finite_segment_time_is_invalid() {
    // NaN compares false with everything, so it would pass the order check.
    for bad in [f64::NAN, f64::INFINITY] {
        let mut r = route();
        r.segments[0].milestone_time_s = bad;
        let bytes = r.to_bytes().unwrap();
        let e = Route::from_bytes(&bytes).unwrap_err();
        assert!(e.to_string().contains("must be finite"), "{e}");
    }
}
