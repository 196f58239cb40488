//! What several of the CLI's test files need.

use qualnav::klt::Point;
use qualnav::route::{Route, RouteSettings, Segment, StoredFeature};

/// A small valid route of `segments` segments, three features each, with textured
/// patches, at the webcam's 320×240 and the paper's 0.8 s segments.
pub fn sample_route(segments: u64) -> Route {
    let feature = |i: u32| StoredFeature {
        patch: (0..625).map(|p| ((p * 7 + i * 31) % 256) as u8).collect(),
        first: Point::new(40.0 + i as f32 * 20.0, 60.0),
        milestone: Point::new(42.0 + i as f32 * 21.0, 61.5),
    };
    let segment = |k: u64| Segment {
        first_frame: k * 12,
        milestone_frame: k * 12 + 11,
        first_time_s: k as f64 * 0.8,
        milestone_time_s: k as f64 * 0.8 + 0.73,
        features: (0..3).map(feature).collect(),
    };
    Route {
        settings: RouteSettings {
            image_width: 320,
            image_height: 240,
            segment_duration_s: 0.8,
            patch_size: 25,
            max_features: 50,
        },
        segments: (0..segments).map(segment).collect(),
    }
}
