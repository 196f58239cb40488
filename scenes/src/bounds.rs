//! Bounds on every number in a scene or trial file, by the unit in its name.
//!
//! The files name units in their keys (`size_m`, `time_s`, `speed_mps`, `rate_hz`, …:
//! ARCHITECTURE.md, "Conventions"), so one walk over the parsed document can hold every
//! number to what the simulator can represent and draw, including fields added later.
//! A size of 1e308 m parses, but the renderer draws nothing beyond its far plane and
//! computes in f32; a turn rate of 1e6 °/s is no robot. Non-finite floats (`nan`,
//! `inf`, which TOML accepts) are rejected everywhere. Field-specific ranges (a
//! positive size, a fraction in 0..1) stay with each field's own checks.

use toml::de::{DeTable, DeValue};

/// The largest magnitude a number may have, by the unit suffix of its key.
struct Unit {
    suffix: &'static str,
    max: f64,
    unit: &'static str,
    why: &'static str,
}

const UNITS: &[Unit] = &[
    Unit {
        suffix: "_m",
        max: 10_000.0,
        unit: "m",
        why: "worlds are drawn in f32 to 1 km from the camera",
    },
    Unit {
        suffix: "_s",
        max: 1_000_000.0,
        unit: "s",
        why: "about 11 days of simulated time",
    },
    Unit {
        suffix: "_deg",
        max: 3_600.0,
        unit: "°",
        why: "ten turns",
    },
    Unit {
        suffix: "_dps",
        max: 3_600.0,
        unit: "°/s",
        why: "ten turns a second",
    },
    Unit {
        suffix: "_mps",
        max: 100.0,
        unit: "m/s",
        why: "a ground robot",
    },
    Unit {
        suffix: "_hz",
        max: 10_000.0,
        unit: "Hz",
        why: "simulated time is resolved to microseconds",
    },
    Unit {
        suffix: "_px",
        max: 100_000.0,
        unit: "px",
        why: "no camera image is larger",
    },
];

/// Floats in fields without a unit (intensities, fractions, gains, scales).
const UNITLESS_MAX: f64 = 1_000_000.0;

/// A number outside its bounds: where it is and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct OutOfBounds {
    /// The dotted field path, e.g. `box[2].size_m[0]`.
    pub field: String,
    /// Byte offset of the value in the file.
    pub offset: usize,
    /// What was expected, with the value found.
    pub message: String,
}

/// The first number in `doc` (in file order) that is not finite or is larger than its
/// unit allows.
pub fn check_numbers(doc: &DeTable) -> Result<(), OutOfBounds> {
    for (key, value) in doc {
        walk(
            value.get_ref(),
            value.span().start,
            key.get_ref(),
            key.get_ref(),
        )?;
    }
    Ok(())
}

fn walk(value: &DeValue, offset: usize, key: &str, path: &str) -> Result<(), OutOfBounds> {
    match value {
        DeValue::Float(f) => {
            let text = f.as_str().replace('_', "");
            let v: f64 = text.parse().unwrap_or(f64::NAN);
            check(v, true, offset, key, path)
        }
        DeValue::Integer(i) => {
            // Integers without a unit are counts and seeds: any u64 is fine.
            let digits = i.as_str().replace('_', "");
            let v = i128::from_str_radix(&digits, i.radix()).map_or(f64::INFINITY, |v| v as f64);
            check(v, false, offset, key, path)
        }
        DeValue::Array(items) => {
            for (i, item) in items.iter().enumerate() {
                walk(
                    item.get_ref(),
                    item.span().start,
                    key,
                    &format!("{path}[{i}]"),
                )?;
            }
            Ok(())
        }
        DeValue::Table(table) => {
            for (k, v) in table {
                let child = format!("{path}.{}", k.get_ref());
                walk(v.get_ref(), v.span().start, k.get_ref(), &child)?;
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

fn check(v: f64, is_float: bool, offset: usize, key: &str, path: &str) -> Result<(), OutOfBounds> {
    let fail = |message: String| {
        Err(OutOfBounds {
            field: path.to_owned(),
            offset,
            message,
        })
    };
    if !v.is_finite() {
        return fail("must be a finite number".into());
    }
    match UNITS.iter().find(|u| key.ends_with(u.suffix)) {
        Some(u) if v.abs() > u.max => fail(format!(
            "must be at most {} {} in magnitude ({}), got {v}",
            u.max, u.unit, u.why
        )),
        None if is_float && v.abs() > UNITLESS_MAX => fail(format!(
            "must be at most {UNITLESS_MAX} in magnitude, got {v}"
        )),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first(text: &str) -> Option<OutOfBounds> {
        let doc = DeTable::parse(text).expect("test TOML parses");
        check_numbers(doc.get_ref()).err()
    }

    #[test]
    fn every_unit_is_bounded_and_non_finite_floats_are_refused() {
        assert_eq!(
            first("[[box]]\nsize_m = [1, 2, 3]\nseed = 18446744073709551615\n"),
            None
        );
        let e = first("[[box]]\nsize_m = [1, 1e308, 3]\n").unwrap();
        assert_eq!(e.field, "box[0].size_m[1]");
        assert!(e.message.contains("10000 m"), "{}", e.message);
        let e = first("[teach]\nturn_rate_dps = 1e6\n").unwrap();
        assert_eq!(e.field, "teach.turn_rate_dps");
        let e = first("[camera]\nrate_hz = 1_000_000\n").unwrap();
        assert!(e.message.contains("Hz"), "{}", e.message);
        let e = first("[lighting]\nsun_intensity = nan\n").unwrap();
        assert_eq!(e.message, "must be a finite number");
        assert!(first("[lighting]\nsun_intensity = -inf\n").is_some());
        assert!(first("[lighting]\nsun_intensity = 1e7\n").is_some());
        assert_eq!(first("[lighting]\nsun_intensity = 1e5\n"), None);
    }

    #[test]
    fn the_offset_points_at_the_value() {
        let text = "a = 1\n[[plane]]\ncenter_m = [0, 0]\nsize_m = [1e9, 1]\n";
        let e = first(text).unwrap();
        assert!(text[e.offset..].starts_with("1e9"), "{}", &text[e.offset..]);
    }
}
