//! Configuration errors that say what is wrong, where (file, line, column, key) and what is allowed.
//!
//! Not here: the schema (`raw.rs`) or the checks (`lower.rs`).

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::de::{DeTable, DeValue};

/// A rejected configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// The file (or a name for in-memory text).
    pub file: PathBuf,
    /// 1-based line and column of the offending key or value, when known.
    pub position: Option<(usize, usize)>,
    /// Dotted key path, e.g. `geometry.chain[2].elbow.length_m` (chains numbered from 1, as in the thesis).
    pub key: String,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some((line, column)) = self.position {
            write!(f, ":{line}:{column}")?;
        }
        if self.key.is_empty() {
            write!(f, ": {}", self.message)
        } else {
            write!(f, ": `{}`: {}", self.key, self.message)
        }
    }
}

impl std::error::Error for ConfigError {}

/// Maps between byte offsets, key paths and line numbers of one TOML document: positions every rejection of the
/// configuration, and of other files validated the same way (the scenario files of `tau-setup`).
pub struct SourceMap<'a> {
    file: &'a Path,
    text: &'a str,
    root: Option<DeTable<'a>>,
}

/// One step of a key path.
enum Step<'p> {
    Key(&'p str),
    /// 0-based array index.
    Index(usize),
}

/// Splits `a.b[2].c` into steps; indices in paths are 1-based (as printed), converted to 0-based here.
fn steps(path: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    for part in path.split('.') {
        let (name, rest) = part.split_once('[').unwrap_or((part, ""));
        if !name.is_empty() {
            out.push(Step::Key(name));
        }
        for idx in rest.split('[') {
            if let Ok(i) = idx.trim_end_matches(']').parse::<usize>() {
                out.push(Step::Index(i.saturating_sub(1)));
            }
        }
    }
    out
}

impl<'a> SourceMap<'a> {
    /// The map of `text`, read from `file` (or a name for in-memory text).
    pub fn new(file: &'a Path, text: &'a str) -> SourceMap<'a> {
        let root = DeTable::parse(text).ok().map(|t| t.into_inner());
        SourceMap { file, text, root }
    }

    /// 1-based (line, column) of a byte offset.
    pub(crate) fn line_col(&self, offset: usize) -> (usize, usize) {
        let before = &self.text[..offset.min(self.text.len())];
        let line = before.matches('\n').count() + 1;
        let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
        (line, column)
    }

    /// Span of the value at `path` (or of its nearest existing parent key).
    pub(crate) fn span_of(&self, path: &str) -> Option<Range<usize>> {
        let mut table = self.root.as_ref()?;
        let mut span = None;
        let mut value: Option<&DeValue<'_>> = None;
        for step in steps(path) {
            match step {
                Step::Key(k) => {
                    let t = match value {
                        None => table,
                        Some(v) => v.as_table()?,
                    };
                    let Some((key, v)) = t.iter().find(|(key, _)| key.get_ref().as_ref() == k) else { break };
                    span = Some(key.span());
                    table = t;
                    value = Some(v.get_ref());
                }
                Step::Index(i) => {
                    let Some(arr) = value.and_then(|v| v.as_array()) else { break };
                    let Some(item) = arr.get(i) else { break };
                    span = Some(item.span());
                    value = Some(item.get_ref());
                }
            }
        }
        let _ = table;
        span
    }

    /// Key path at a byte offset (for errors reported by the TOML parser with a span only): the innermost key
    /// whose key or scalar value contains the offset, searched over the whole document.
    pub(crate) fn key_at(&self, offset: usize) -> String {
        fn walk(v: &DeValue<'_>, offset: usize, path: &str, best: &mut Option<(usize, String)>) {
            if let Some(t) = v.as_table() {
                for (key, value) in t.iter() {
                    let here =
                        if path.is_empty() { key.get_ref().to_string() } else { format!("{path}.{}", key.get_ref()) };
                    let (ks, vs) = (key.span(), value.span());
                    let scalar = value.get_ref().as_table().is_none() && value.get_ref().as_array().is_none();
                    if ks.contains(&offset)
                        || (scalar && vs.contains(&offset))
                        || (vs.contains(&offset) && value.get_ref().as_array().is_some())
                    {
                        let depth = here.len();
                        if best.as_ref().is_none_or(|(d, _)| depth >= *d) {
                            *best = Some((depth, here.clone()));
                        }
                    }
                    walk(value.get_ref(), offset, &here, best);
                }
            } else if let Some(a) = v.as_array() {
                for (i, item) in a.iter().enumerate() {
                    walk(item.get_ref(), offset, &format!("{path}[{}]", i + 1), best);
                }
            }
        }
        let mut best = None;
        if let Some(root) = &self.root {
            let root = DeValue::Table(root.clone());
            walk(&root, offset, "", &mut best);
        }
        best.map(|(_, p)| p).unwrap_or_default()
    }

    /// An error at `path` (a dotted key such as `control.period_s`, array items numbered from 1 as in
    /// `wall[2].normal`), with the line and column of that key (or of its nearest parent in the text).
    pub fn error(&self, path: &str, message: impl Into<String>) -> ConfigError {
        ConfigError {
            file: self.file.to_path_buf(),
            position: self.span_of(path).map(|s| self.line_col(s.start)),
            key: path.to_string(),
            message: message.into(),
        }
    }

    /// An error reported by the TOML parser or deserializer, with the configuration's hints on what to do.
    pub(crate) fn toml_error(&self, e: &toml::de::Error) -> ConfigError {
        let mut error = self.parse_error(e);
        error.message = with_hint(&error.message);
        error
    }

    /// An error reported by the TOML parser or deserializer (syntax, an unknown or missing key, a wrong type),
    /// positioned and keyed, with the parser's own message.
    pub fn parse_error(&self, e: &toml::de::Error) -> ConfigError {
        let span = e.span();
        let message = e.message().trim();
        if let (Some(span), true) = (&span, message.starts_with("duplicate key")) {
            // The document does not parse, so there is no key map: the key is the span's text, in the table of
            // the last header above it.
            let (key, table) = self.duplicate_key(span.clone());
            let message = if table {
                "duplicate table: it is already defined above; merge the two into one"
            } else {
                "duplicate key: it is already set above in the same table; keep one of the two"
            };
            return ConfigError {
                file: self.file.to_path_buf(),
                position: Some(self.line_col(span.start)),
                key,
                message: message.to_string(),
            };
        }
        if let Some(open) = span.as_ref().and_then(|s| self.unclosed_array(s.start)) {
            // The parser notices an unclosed array only at the next key, lines later: point at the array.
            let (found_line, _) = span.as_ref().map_or((0, 0), |s| self.line_col(s.start));
            let key = self.key_of_line(open);
            return ConfigError {
                file: self.file.to_path_buf(),
                position: Some(self.line_col(open)),
                key,
                message: format!(
                    "this array is not closed: add the `]` at its end (the parser stopped at line {found_line}: \
                     {message})"
                ),
            };
        }
        ConfigError {
            file: self.file.to_path_buf(),
            position: span.as_ref().map(|s| self.line_col(s.start)),
            // An empty span at the start is the document itself (a missing top-level key): no key to name, not
            // the first key of the file.
            key: span.filter(|s| *s != (0..0)).map(|s| self.key_at(s.start)).unwrap_or_default(),
            message: message.to_string(),
        }
    }

    /// The byte offset of the value array (`key = [`) that is open at `upto` and never closed up to the end of
    /// the file, if any (a missing comma inside an array that is closed later is not that).
    fn unclosed_array(&self, upto: usize) -> Option<usize> {
        let open = *self.open_brackets(upto)?.first()?;
        (self.open_brackets(self.text.len())?.first() == Some(&open)).then_some(open)
    }

    /// The value brackets still open at byte `upto`, outermost first: counted outside strings and comments, table
    /// headers (`[t]`, `[[t]]` at depth 0, first on their line) left out.
    fn open_brackets(&self, upto: usize) -> Option<Vec<usize>> {
        let text = self.text.get(..upto)?;
        let mut open: Vec<usize> = Vec::new();
        let mut line_start = true;
        let mut chars = text.char_indices().peekable();
        while let Some((i, c)) = chars.next() {
            match c {
                '#' => while chars.next_if(|&(_, c)| c != '\n').is_some() {},
                '"' | '\'' => {
                    let triple = text[i..].starts_with(if c == '"' { "\"\"\"" } else { "\'\'\'" });
                    let quote: &str = if triple { &text[i..i + 3] } else { &text[i..i + 1] };
                    let body = i + quote.len();
                    let mut end = body;
                    let mut escaped = false;
                    for (j, d) in text[body..].char_indices() {
                        let at = body + j;
                        if escaped {
                            escaped = false;
                        } else if d == '\\' && c == '"' {
                            escaped = true;
                        } else if text[at..].starts_with(quote) {
                            end = at + quote.len();
                            break;
                        } else if d == '\n' && !triple {
                            end = at;
                            break;
                        }
                        end = text.len();
                    }
                    while chars.next_if(|&(k, _)| k < end).is_some() {}
                }
                '[' if line_start && open.is_empty() => {
                    // A table header: closed on its line.
                    while chars.next_if(|&(_, c)| c != '\n').is_some() {}
                }
                '[' => open.push(i),
                ']' => {
                    open.pop();
                }
                _ => {}
            }
            if c == '\n' {
                line_start = true;
            } else if !c.is_whitespace() {
                line_start = false;
            }
        }
        Some(open)
    }

    /// The dotted key set on the line holding byte `at` (`key = …`, under the nearest table header above).
    fn key_of_line(&self, at: usize) -> String {
        let line_start = self.text[..at].rfind('\n').map_or(0, |i| i + 1);
        let name = self.text[line_start..at].split('=').next().unwrap_or("").trim();
        let header = self.text[..line_start].lines().rev().map(str::trim).find(|l| l.starts_with('['));
        match header.map(|h| h.split('#').next().unwrap_or(h).trim().trim_matches(['[', ']']).trim()) {
            Some(table) if !table.is_empty() && !name.is_empty() => format!("{table}.{name}"),
            _ => name.to_string(),
        }
    }

    /// The dotted key a "duplicate key" span names: a table header (`[control]` twice) or a key under the
    /// nearest header above it; and whether it is a table.
    fn duplicate_key(&self, span: Range<usize>) -> (String, bool) {
        let Some(name) = self.text.get(span.clone()) else { return (String::new(), false) };
        let name = name.trim().trim_matches(['[', ']']).trim();
        let line_start = self.text[..span.start].rfind('\n').map_or(0, |i| i + 1);
        if self.text[line_start..].trim_start().starts_with('[') {
            return (name.to_string(), true);
        }
        let header = self.text[..line_start].lines().rev().map(str::trim).find(|l| l.starts_with('['));
        let key = match header.map(|h| h.split('#').next().unwrap_or(h).trim().trim_matches(['[', ']']).trim()) {
            Some(table) if !table.is_empty() => format!("{table}.{name}"),
            _ => name.to_string(),
        };
        (key, false)
    }
}

/// Adds what to do to the parser's terse messages.
fn with_hint(message: &str) -> String {
    if message.starts_with("missing field") {
        format!("{message}: add it (every key is documented in the shipped config/tau.toml)")
    } else if message.starts_with("unknown field") {
        format!("{message}; check the spelling (unknown keys are rejected so that a typo cannot be ignored)")
    } else {
        message.to_string()
    }
}

/// A number as messages print it: plain for everyday magnitudes, in exponent form (`1e308`, `1.5e-9`) from 1e6 up
/// and below 1e-4, where `{}` would write every digit (1e308 is 309 of them).
pub fn num(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) { format!("{x:e}") } else { format!("{x}") }
}

/// A length in metres as messages print it in millimetres, to the micrometre (`4.999999999999999` mm is `5`).
pub fn num_mm(m: f64) -> String {
    num((m * 1e6).round() / 1e3)
}
