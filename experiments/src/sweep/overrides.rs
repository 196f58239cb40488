//! Setting a field of a TOML document by its dotted path (`replay.start_offset.yaw_deg`,
//! `box[3].material.contrast`): how a sweep turns its base trial and world into each
//! run's. The edited document is then parsed by the trial's or world's own strict parser,
//! so a sweep can set exactly what a file could say, and is refused what a file would be.

/// One step of a field path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Step {
    Key(String),
    Index(usize),
}

/// Splits `a.b[2].c` into its steps; refuses empty keys and malformed indices.
pub fn parse_path(path: &str) -> Result<Vec<Step>, String> {
    let bad = |why: &str| Err(format!("field path `{path}`: {why}"));
    let mut steps = Vec::new();
    for part in path.split('.') {
        let (key, mut rest) = part
            .split_once('[')
            .map_or((part, ""), |(k, _)| (k, &part[k.len()..]));
        if key.is_empty()
            || !key
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        {
            return bad(
                "expected keys of letters, digits, '_' or '-' joined by '.', e.g. replay.start_offset.yaw_deg",
            );
        }
        steps.push(Step::Key(key.to_string()));
        while !rest.is_empty() {
            let Some(inner) = rest.strip_prefix('[').and_then(|r| r.split_once(']')) else {
                return bad("expected an index in brackets, e.g. box[3]");
            };
            let Ok(i) = inner.0.parse::<usize>() else {
                return bad("expected an index in brackets, e.g. box[3]");
            };
            steps.push(Step::Index(i));
            rest = inner.1;
        }
    }
    Ok(steps)
}

/// Sets the field at `path` in `doc` to `value`. Missing tables on the way are created
/// (`nav.replay.x` in a file without `[nav]`); arrays must hold the index. The value's
/// type is not checked here: the document's parser does that.
pub fn set(doc: &mut toml::Table, path: &str, value: toml::Value) -> Result<(), String> {
    let steps = parse_path(path)?;
    let (last, walk) = steps.split_last().expect("a path has at least one key");
    let mut here = Place::Table(doc);
    let mut seen = String::new();
    for step in walk {
        here = here.child(step, &seen)?;
        push_step(&mut seen, step);
    }
    match (here, last) {
        (Place::Table(t), Step::Key(k)) => {
            t.insert(k.clone(), value);
            Ok(())
        }
        (Place::Array(a), Step::Index(i)) => match a.get_mut(*i) {
            Some(slot) => {
                *slot = value;
                Ok(())
            }
            None => Err(out_of_range(&seen, *i, a.len())),
        },
        (Place::Table(_), Step::Index(_)) => Err(format!("`{seen}` is a table, not an array")),
        (Place::Array(_), Step::Key(_)) => Err(format!(
            "`{seen}` is an array: give an index, e.g. {seen}[0]"
        )),
    }
}

enum Place<'a> {
    Table(&'a mut toml::Table),
    Array(&'a mut Vec<toml::Value>),
}

impl<'a> Place<'a> {
    fn child(self, step: &Step, seen: &str) -> Result<Place<'a>, String> {
        let value = match (self, step) {
            (Place::Table(t), Step::Key(k)) => t
                .entry(k.clone())
                .or_insert_with(|| toml::Value::Table(toml::Table::new())),
            (Place::Array(a), Step::Index(i)) => {
                let len = a.len();
                a.get_mut(*i).ok_or_else(|| out_of_range(seen, *i, len))?
            }
            (Place::Table(_), Step::Index(_)) => {
                return Err(format!("`{seen}` is a table, not an array"));
            }
            (Place::Array(_), Step::Key(_)) => {
                return Err(format!(
                    "`{seen}` is an array: give an index, e.g. {seen}[0]"
                ));
            }
        };
        let mut path = seen.to_string();
        push_step(&mut path, step);
        match value {
            toml::Value::Table(t) => Ok(Place::Table(t)),
            toml::Value::Array(a) => Ok(Place::Array(a)),
            other => Err(format!(
                "`{path}` is a {}, not a table or an array",
                other.type_str()
            )),
        }
    }
}

fn push_step(path: &mut String, step: &Step) {
    match step {
        Step::Key(k) => {
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(k);
        }
        Step::Index(i) => path.push_str(&format!("[{i}]")),
    }
}

fn out_of_range(path: &str, i: usize, len: usize) -> String {
    format!("`{path}` has {len} elements: no index {i}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(text: &str) -> toml::Table {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn sets_nested_inline_and_array_fields() {
        let mut d = doc(
            "[replay]\nstart_offset = { lateral_m = 0.2 }\n[[box]]\nsize_m = [1, 2, 3]\n[[box]]\nsize_m = [4, 5, 6]\n",
        );
        set(
            &mut d,
            "replay.start_offset.lateral_m",
            toml::Value::Float(0.5),
        )
        .unwrap();
        set(&mut d, "box[1].size_m[2]", toml::Value::Integer(9)).unwrap();
        set(&mut d, "nav.replay.lost_timeout_s", toml::Value::Integer(7)).unwrap();
        assert_eq!(
            d["replay"]["start_offset"]["lateral_m"].as_float(),
            Some(0.5)
        );
        assert_eq!(d["box"][1]["size_m"][2].as_integer(), Some(9));
        assert_eq!(d["box"][0]["size_m"][2].as_integer(), Some(3));
        assert_eq!(d["nav"]["replay"]["lost_timeout_s"].as_integer(), Some(7));
    }

    #[test]
    fn refuses_paths_that_do_not_fit_the_document() {
        let mut d = doc("[replay]\nforward_mps = 0.3\n[[box]]\nsize_m = [1, 2, 3]\n");
        let v = toml::Value::Integer(1);
        let e = set(&mut d, "replay.forward_mps.x", v.clone()).unwrap_err();
        assert!(e.contains("`replay.forward_mps` is a float"), "{e}");
        let e = set(&mut d, "box[4].size_m", v.clone()).unwrap_err();
        assert!(e.contains("has 1 elements: no index 4"), "{e}");
        let e = set(&mut d, "box.size_m", v.clone()).unwrap_err();
        assert!(e.contains("is an array: give an index"), "{e}");
        let e = set(&mut d, "replay[0]", v).unwrap_err();
        assert!(e.contains("is a table, not an array"), "{e}");
    }

    #[test]
    fn parses_and_refuses_path_syntax() {
        assert_eq!(
            parse_path("a.b[2][0].c").unwrap(),
            vec![
                Step::Key("a".into()),
                Step::Key("b".into()),
                Step::Index(2),
                Step::Index(0),
                Step::Key("c".into())
            ]
        );
        for bad in ["", "a..b", "a.b[", "a[x]", "a[1]b", ".a", "a b"] {
            assert!(parse_path(bad).is_err(), "{bad:?} should be refused");
        }
    }
}
