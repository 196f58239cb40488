//! CSV outputs: rows are serde records written through the `csv` crate (quoting and
//! escaping done once, correctly), into a [`Staged`](crate::Staged) file like every
//! other output, so a CSV is complete or absent.
//!
//! Numbers keep the fixed number of decimals the tables have always had (readers diff
//! them and tests parse them): a field of type [`Fixed<D>`] writes its value with `D`
//! decimals; `Option<Fixed<D>>` writes `None` as an empty field.

use std::io::Write;
use std::path::Path;

use serde::{Serialize, Serializer};

use crate::{Staged, WriteError};

/// A number written with `D` decimals (`format!("{:.D$}")`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fixed<const D: usize>(pub f64);

impl<const D: usize> Serialize for Fixed<D> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&format_args!("{:.*}", D, self.0))
    }
}

/// CSV bytes: the `header` line, then one line per row.
///
/// The header is written even without rows (a `csv::Writer` writes the field names
/// only with the first row); the records' field names should match it, which each
/// table's tests check with [`header_of`].
pub fn csv_bytes<R: Serialize>(
    header: &[&str],
    rows: impl IntoIterator<Item = R>,
) -> Result<Vec<u8>, csv::Error> {
    let mut bytes = Vec::new();
    write_rows(&mut bytes, header, rows)?;
    Ok(bytes)
}

fn write_rows<W: Write, R: Serialize>(
    out: W,
    header: &[&str],
    rows: impl IntoIterator<Item = R>,
) -> Result<(), csv::Error> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(out);
    w.write_record(header)?;
    for row in rows {
        w.serialize(row)?;
    }
    w.flush()?;
    Ok(())
}

/// Writes the CSV of `header` and `rows` to `path` atomically (the parent directory
/// must exist, as for [`write_atomic`](crate::write_atomic)).
pub fn write_csv_atomic<R: Serialize>(
    path: &Path,
    header: &[&str],
    rows: impl IntoIterator<Item = R>,
) -> Result<(), WriteError> {
    let mut staged = Staged::begin(path)?;
    write_rows(staged.file(), header, rows).map_err(|e| WriteError::Io {
        path: path.to_path_buf(),
        action: "write",
        source: match e.into_kind() {
            csv::ErrorKind::Io(io) => io,
            other => std::io::Error::other(format!("{other:?}")),
        },
    })?;
    staged.commit()
}

/// The field names a record serialises with (the header `csv` would write for it).
pub fn header_of<R: Serialize>(row: &R) -> Vec<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    if w.serialize(row).is_err() {
        return Vec::new();
    }
    let bytes = w.into_inner().unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    let first = text.lines().next().unwrap_or("");
    first.split(',').map(str::to_string).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Row<'a> {
        name: &'a str,
        value: Fixed<3>,
        maybe: Option<Fixed<1>>,
    }

    const HEADER: &[&str] = &["name", "value", "maybe"];

    #[test]
    fn rows_keep_their_decimals_and_quote_only_what_needs_it() {
        let rows = [
            Row {
                name: "a,b",
                value: Fixed(1.0),
                maybe: None,
            },
            Row {
                name: "say \"hi\"",
                value: Fixed(-0.12345),
                maybe: Some(Fixed(2.26)),
            },
        ];
        let text = String::from_utf8(csv_bytes(HEADER, rows).unwrap()).unwrap();
        assert_eq!(
            text,
            "name,value,maybe\n\"a,b\",1.000,\n\"say \"\"hi\"\"\",-0.123,2.3\n"
        );
    }

    #[test]
    fn the_header_is_written_without_rows_and_matches_the_record() {
        let none: [Row; 0] = [];
        assert_eq!(csv_bytes(HEADER, none).unwrap(), b"name,value,maybe\n");
        let row = Row {
            name: "x",
            value: Fixed(0.0),
            maybe: None,
        };
        assert_eq!(header_of(&row), HEADER);
    }

    #[test]
    fn write_csv_atomic_writes_the_whole_table() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        let rows = [Row {
            name: "x",
            value: Fixed(0.5),
            maybe: Some(Fixed(1.0)),
        }];
        write_csv_atomic(&path, HEADER, rows).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap(),
            "name,value,maybe\nx,0.500,1.0\n"
        );
    }
}
