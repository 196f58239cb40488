//! Where in a TOML file a field is written, for errors that name the file, the line and
//! the field: scene files here, trial files in `qualnav-experiments`.
//!
//! - [`parse_error_at`]: the line and dotted field of a `toml` parse error.
//! - [`line_of_field`]: the line of a dotted field path (`box[2].material.tile_m`), for
//!   values that parse but are invalid.
//! - [`field_at`], [`line_of`]: the field and the line at a byte offset.

use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// 1-based line of a byte offset.
pub fn line_of(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The line and the dotted field of a parse error of `text` (`(file)` where the error
/// has no field).
pub fn parse_error_at(text: &str, error: &toml::de::Error) -> (usize, String) {
    let span = error.span().unwrap_or(0..0);
    let mut offset = span.start;
    // An empty span just after a line break (an unclosed table) belongs to the line it
    // ends.
    if span.is_empty() && offset > 0 && text.as_bytes().get(offset - 1) == Some(&b'\n') {
        offset -= 1;
    }
    let field = field_at(text, offset);
    // A key missing from the top level has no place in the file; toml points at its
    // start, which is often a comment. Name the missing key, on the first line that
    // says something.
    if let Some(missing) = missing_top_level_key(error.message())
        && field == "(file)"
    {
        let first = text
            .lines()
            .position(|l| !(l.trim().is_empty() || l.trim_start().starts_with('#')))
            .map_or(1, |i| i + 1);
        return (first, missing.to_owned());
    }
    (line_of(text, offset), field)
}

/// The key of a serde "missing field `key`" message.
fn missing_top_level_key(message: &str) -> Option<&str> {
    message
        .trim()
        .strip_prefix("missing field `")?
        .strip_suffix('`')
}

/// The line where the dotted field `path` is written: its value, or the deepest part of
/// the path present in the file (the table that lacks the key); 1 when nothing is.
/// Array elements are written `[i]`: `occluder[0].path[2].at_m`.
pub fn line_of_field(text: &str, path: &str) -> usize {
    let Ok(doc) = DeTable::parse(text) else {
        return 1;
    };
    let mut offset = doc.span().start;
    let mut node: Option<&DeValue> = None;
    let mut table: Option<&DeTable> = Some(doc.get_ref());
    for seg in segments(path) {
        let next = match (seg, table, node) {
            (Seg::Key(k), Some(t), _) => t.get(k),
            (Seg::Index(i), _, Some(DeValue::Array(a))) => a.get(i),
            _ => None,
        };
        let Some(next) = next else { break };
        offset = next.span().start;
        node = Some(next.get_ref());
        table = next.get_ref().as_table();
    }
    line_of(text, offset)
}

/// One step of a field path: a key or an array index.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Seg<'a> {
    Key(&'a str),
    Index(usize),
}

/// `a.b[2].c` as `a`, `b`, `[2]`, `c`.
fn segments(path: &str) -> impl Iterator<Item = Seg<'_>> {
    path.split('.').flat_map(|part| {
        let (key, indices) = part
            .split_once('[')
            .map_or((part, ""), |(k, _)| (k, &part[k.len()..]));
        let indices = indices
            .split(['[', ']'])
            .filter(|s| !s.is_empty())
            .map(|i| i.parse().map_or(Seg::Key(i), Seg::Index));
        (!key.is_empty())
            .then_some(Seg::Key(key))
            .into_iter()
            .chain(indices)
    })
}

/// The dotted path of the field at byte `offset` (for parse errors), or `(file)`.
pub fn field_at(text: &str, offset: usize) -> String {
    let (doc, _) = DeTable::parse_recoverable(text);
    let mut best: Option<(usize, String)> = None;
    walk_table(doc.get_ref(), "", offset, &mut best);
    best.map_or_else(|| "(file)".to_string(), |(_, p)| p)
}

/// Finds the deepest key whose key or value span contains `offset`; failing that the
/// closest key that starts before it on the same entry.
fn walk_table(t: &DeTable, prefix: &str, offset: usize, best: &mut Option<(usize, String)>) {
    for (k, v) in t.iter() {
        let path = if prefix.is_empty() {
            k.get_ref().to_string()
        } else {
            format!("{prefix}.{}", k.get_ref())
        };
        walk_value(v, &path, k.span(), offset, best);
    }
}

fn walk_value(
    v: &Spanned<DeValue>,
    path: &str,
    key_span: std::ops::Range<usize>,
    offset: usize,
    best: &mut Option<(usize, String)>,
) {
    let vs = v.span();
    let hit = key_span.contains(&offset) || vs.contains(&offset) || vs.start == offset;
    let score = key_span.start.min(vs.start);
    // Closest key at or before the offset, deeper paths win on ties.
    if (hit || key_span.start <= offset)
        && best.as_ref().is_none_or(|(s, p)| {
            score > *s || (score == *s && p.len() < path.len()) || (hit && score >= *s)
        })
    {
        *best = Some((score, path.to_string()));
    }
    match v.get_ref() {
        DeValue::Table(t) => walk_table(t, path, offset, best),
        DeValue::Array(a) => {
            for (i, item) in a.iter().enumerate() {
                let ip = format!("{path}[{i}]");
                walk_value(item, &ip, item.span(), offset, best);
            }
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_path_splits_into_keys_and_indices() {
        let segs: Vec<Seg> = segments("occluder[0].path[2].at_m").collect();
        assert_eq!(
            segs,
            [
                Seg::Key("occluder"),
                Seg::Index(0),
                Seg::Key("path"),
                Seg::Index(2),
                Seg::Key("at_m")
            ]
        );
    }

    #[test]
    fn fields_are_found_on_their_lines() {
        let text = "name = \"x\"\n[replay]\nforward_mps = -1\n[[box]]\nsize_m = [1, 2]\n[[box]]\nsize_m = [0, 2]\n";
        let offset = text.find("-1").unwrap();
        assert_eq!(field_at(text, offset), "replay.forward_mps");
        assert_eq!(line_of(text, offset), 3);
        assert_eq!(line_of_field(text, "replay.forward_mps"), 3);
        assert_eq!(line_of_field(text, "name"), 1);
        assert_eq!(line_of_field(text, "box[1].size_m"), 7);
    }
}

#[cfg(test)]
mod missing_key_tests {
    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct T {
        scene: String,
        name: String,
    }

    #[test]
    fn a_missing_top_level_key_is_named_on_the_first_line_with_content() {
        let text = "# a trial\n# more words\n\nname = \"t\"\n";
        let e = toml::from_str::<T>(text).unwrap_err();
        assert_eq!(super::parse_error_at(text, &e), (4, "scene".to_owned()));
    }
}
