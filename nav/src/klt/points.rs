//! Starting points for the tracker as text: the CSV of `qualnav track --points`.
//!
//! The format is a header line `x,y` and one point per line, in pixels of the first
//! frame (origin top-left). Parsing is here, beside the tracker that uses the points,
//! so the fuzz tests can reach it; reading the file is the caller's job.

use thiserror::Error;

use super::Point;

/// Why a points CSV was refused; `line` is 1-based.
#[derive(Clone, Debug, Error, PartialEq)]
pub enum PointsError {
    /// The first line is not `x,y`.
    #[error("expected the header `x,y`, got `{got}`")]
    Header {
        /// The first line as written.
        got: String,
    },
    /// A line is not two finite numbers.
    #[error("expected two numbers `x,y`, got `{got}`")]
    NotTwoNumbers {
        /// The line number.
        line: usize,
        /// The line as written, trimmed.
        got: String,
    },
    /// A point lies outside the frames.
    #[error("point ({x}, {y}) is outside the {width}×{height} frames")]
    Outside {
        /// The line number.
        line: usize,
        /// The point's x, pixels.
        x: f32,
        /// The point's y, pixels.
        y: f32,
        /// The frames' width, pixels.
        width: usize,
        /// The frames' height, pixels.
        height: usize,
    },
    /// Nothing follows the header.
    #[error("no points after the header `x,y`")]
    Empty,
}

impl PointsError {
    /// The 1-based line the error is on, if it is about one line.
    pub fn line(&self) -> Option<usize> {
        match self {
            PointsError::Header { .. } => Some(1),
            PointsError::NotTwoNumbers { line, .. } | PointsError::Outside { line, .. } => {
                Some(*line)
            }
            PointsError::Empty => None,
        }
    }
}

/// Parses a points CSV for frames of `width` × `height` pixels. Blank lines are
/// skipped; every point must lie inside the frames.
pub fn parse_points_csv(
    text: &str,
    width: usize,
    height: usize,
) -> Result<Vec<Point>, PointsError> {
    let mut lines = text.lines().enumerate();
    let header = lines.next().map(|(_, l)| l.trim());
    if header != Some("x,y") {
        return Err(PointsError::Header {
            got: header.unwrap_or("").to_owned(),
        });
    }
    let max_x = width.saturating_sub(1) as f32;
    let max_y = height.saturating_sub(1) as f32;
    let mut points = Vec::new();
    for (i, line) in lines {
        let line_no = i + 1;
        let trimmed = line.trim();
        if trimmed.is_empty() {
            continue;
        }
        let fields: Vec<&str> = trimmed.split(',').map(str::trim).collect();
        let parsed = match fields.as_slice() {
            [x, y] => x.parse::<f32>().ok().zip(y.parse::<f32>().ok()),
            _ => None,
        };
        let Some((x, y)) = parsed.filter(|(x, y)| x.is_finite() && y.is_finite()) else {
            return Err(PointsError::NotTwoNumbers {
                line: line_no,
                got: trimmed.to_owned(),
            });
        };
        if width == 0 || height == 0 || x < 0.0 || y < 0.0 || x > max_x || y > max_y {
            return Err(PointsError::Outside {
                line: line_no,
                x,
                y,
                width,
                height,
            });
        }
        points.push(Point::new(x, y));
    }
    if points.is_empty() {
        return Err(PointsError::Empty);
    }
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_points_and_names_the_line_of_a_bad_one() {
        let p = parse_points_csv("x,y\n1,2\n\n 3.5 , 4 \n", 10, 10).unwrap();
        assert_eq!(p, [Point::new(1.0, 2.0), Point::new(3.5, 4.0)]);
        assert_eq!(
            parse_points_csv("x,y\n1,2\n1,nan\n", 10, 10),
            Err(PointsError::NotTwoNumbers {
                line: 3,
                got: "1,nan".into()
            })
        );
        assert!(matches!(
            parse_points_csv("x,y\n9.5,1\n", 10, 10),
            Err(PointsError::Outside { line: 2, .. })
        ));
        assert_eq!(parse_points_csv("x,y\n", 10, 10), Err(PointsError::Empty));
        assert!(matches!(
            parse_points_csv("", 10, 10),
            Err(PointsError::Header { .. })
        ));
        assert!(parse_points_csv("x,y\n0,0\n", 0, 0).is_err());
    }
}
