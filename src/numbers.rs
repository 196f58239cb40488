//! Value parsers for the command line's numbers: every one rejects NaN and infinity,
//! and says what it expected. Options that take them also allow a leading `-`, so
//! `--time -5` reaches the parser and gets a clear message instead of clap's advice to
//! write `-- -5` (which does not work for an option's value).

fn number(text: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("expected a number, got `{text}`"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("expected a finite number, got `{text}`"))
    }
}

/// A finite number ≥ 0.
pub fn non_negative(text: &str) -> Result<f64, String> {
    let v = number(text)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("expected a number ≥ 0, got {v}"))
    }
}

/// A finite number > 0.
pub fn positive(text: &str) -> Result<f64, String> {
    let v = number(text)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("expected a number > 0, got {v}"))
    }
}

/// [`non_negative`], as pixels in `f32`.
pub fn non_negative_f32(text: &str) -> Result<f32, String> {
    non_negative(text).map(|v| v as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_and_out_of_range_numbers_are_refused_with_a_reason() {
        assert!(number("nan").unwrap_err().contains("finite"));
        assert!(positive("inf").unwrap_err().contains("finite"));
        assert!(positive("x").unwrap_err().contains("expected a number"));
        assert!(non_negative("-5").unwrap_err().contains("≥ 0"));
        assert_eq!(non_negative("0"), Ok(0.0));
        assert!(positive("0").unwrap_err().contains("> 0"));
        assert_eq!(non_negative_f32("2.5"), Ok(2.5));
    }
}
