//! A grammar-aware mutator for the fuzz targets: random bytes choose a seed input and a
//! few edits a hostile or careless user makes (a number replaced by an extreme or
//! non-finite value, an array element added or removed, a line dropped, duplicated or
//! swapped, a key invented, the file cut short, a byte flipped). Random bytes alone
//! almost never parse as TOML; edits of real files reach the validators behind the parser.

/// Reads choices from the fuzzer's bytes; past the end every choice is 0.
pub struct Choices<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Choices<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Choices { bytes, at: 0 }
    }

    pub fn byte(&mut self) -> u8 {
        let b = self.bytes.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }

    /// A choice in `0..n` (`n` > 0).
    pub fn below(&mut self, n: usize) -> usize {
        let v = u32::from_le_bytes([self.byte(), self.byte(), self.byte(), 0]) as usize;
        v % n
    }

    pub fn exhausted(&self) -> bool {
        self.at >= self.bytes.len()
    }
}

/// Values that a number in a file could be replaced with: extremes, non-finite values,
/// signs, wrong types.
const HOSTILE: &[&str] = &[
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "0",
    "-0.0",
    "1e-320",
    "-1",
    "1e9",
    "1e300",
    "0.0001",
    "9223372036854775807",
    "-9223372036854775808",
    "18446744073709551616",
    "\"x\"",
    "[]",
    "[1, 2, 3, 4]",
    "true",
    "{}",
    "1979-05-27",
];

/// Text a string value could be replaced with.
const HOSTILE_STRINGS: &[&str] = &[
    "\"\"",
    "\"no-such-file.png\"",
    "\"../../../../etc/passwd\"",
    "\"/dev/null\"",
    "\"webcam\"",
    "\"bogus\"",
    "\"\\u0000\"",
    "\"ünïcödé\"",
];

/// Byte spans of number literals in `text` (a light lexer: good enough to aim edits).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts = b[i].is_ascii_digit()
            || (matches!(b[i], b'-' | b'+') && b.get(i + 1).is_some_and(u8::is_ascii_digit));
        let after_word = i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_');
        if starts && !after_word {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || matches!(b[i], b'.' | b'_')) {
                i += 1;
            }
            spans.push((s, i));
        } else {
            i += 1;
        }
    }
    spans
}

/// Byte spans of double-quoted strings (without escapes across lines).
fn strings(text: &str) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = None;
    for (i, c) in text.char_indices() {
        match (c, start) {
            ('"', None) => start = Some(i),
            ('"', Some(s)) => {
                spans.push((s, i + 1));
                start = None;
            }
            ('\n', Some(_)) => start = None,
            _ => {}
        }
    }
    spans
}

fn replace(text: &mut String, (s, e): (usize, usize), with: &str) {
    text.replace_range(s..e, with);
}

/// One edit of `text`, chosen by `c`.
pub fn mutate_once(text: &mut String, c: &mut Choices) {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let line_count = lines.len().max(1);
    match c.below(11) {
        0 | 1 => {
            let spans = numbers(text);
            if !spans.is_empty() {
                let span = spans[c.below(spans.len())];
                replace(text, span, HOSTILE[c.below(HOSTILE.len())]);
            }
            return;
        }
        2 => {
            let spans = strings(text);
            if !spans.is_empty() {
                let span = spans[c.below(spans.len())];
                replace(text, span, HOSTILE_STRINGS[c.below(HOSTILE_STRINGS.len())]);
            }
            return;
        }
        3 => {
            // One more array element, or one fewer.
            let closes: Vec<usize> = text.match_indices(']').map(|(i, _)| i).collect();
            if !closes.is_empty() {
                let at = closes[c.below(closes.len())];
                if c.byte().is_multiple_of(2) {
                    text.insert_str(at, ", 99");
                } else if let Some(comma) = text[..at].rfind(',')
                    && !text[comma..at].contains('[')
                {
                    text.replace_range(comma..at, "");
                }
            }
            return;
        }
        4 if !lines.is_empty() => {
            lines.remove(c.below(lines.len()));
        }
        5 if !lines.is_empty() => {
            let i = c.below(lines.len());
            let dup = lines[i].clone();
            lines.insert(i, dup);
        }
        6 if lines.len() > 1 => {
            let (i, j) = (c.below(lines.len()), c.below(lines.len()));
            lines.swap(i, j);
        }
        7 => {
            let keys = [
                "bogus = 1",
                "[bogus]",
                "[[box]]",
                "size_m = [1, 1, 1]",
                "x = ",
            ];
            lines.insert(c.below(line_count), keys[c.below(keys.len())].to_owned());
        }
        8 => {
            let at = c.below(text.len().max(1));
            let at = (0..=at)
                .rev()
                .find(|&i| text.is_char_boundary(i))
                .unwrap_or(0);
            text.truncate(at);
            return;
        }
        9 => {
            // A byte replaced by printable ASCII or a control character.
            if !text.is_empty() {
                let at = c.below(text.len());
                if text.is_char_boundary(at) && text.is_char_boundary(at + 1) {
                    let ch = match c.byte() {
                        b @ 0x20..=0x7e => b as char,
                        b => char::from(b % 0x20),
                    };
                    text.replace_range(at..at + 1, &ch.to_string());
                }
            }
            return;
        }
        _ => {
            // A whole table duplicated: the same object twice, or an array of tables grown.
            if let Some(i) = lines.iter().position(|l| l.starts_with('[')) {
                let end = lines[i + 1..]
                    .iter()
                    .position(|l| l.starts_with('['))
                    .map_or(lines.len(), |p| i + 1 + p);
                let block: Vec<String> = lines[i..end].to_vec();
                let at = c.below(lines.len() + 1);
                for (k, l) in block.into_iter().enumerate() {
                    lines.insert(at + k, l);
                }
            }
        }
    }
    *text = lines.join("\n");
    text.push('\n');
}

/// A seed text with one to eight edits chosen by `bytes`.
pub fn mutated(seeds: &[String], bytes: &[u8]) -> String {
    let mut c = Choices::new(bytes);
    let mut text = seeds[c.below(seeds.len())].clone();
    let edits = 1 + c.below(8);
    for _ in 0..edits {
        mutate_once(&mut text, &mut c);
        if c.exhausted() {
            break;
        }
    }
    text
}

/// Every `*.toml` in `dir`, as text: the fuzzer's seeds.
pub fn seed_files(dir: &std::path::Path) -> Vec<String> {
    let mut paths: Vec<_> = std::fs::read_dir(dir)
        .expect("seed directory")
        .map(|e| e.expect("seed entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| std::fs::read_to_string(p).expect("seed file"))
        .collect()
}
