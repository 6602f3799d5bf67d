//! The small YAML subset of the two ROS files HPPS reads, parsed by hand (no YAML crate, most
//! of which are deprecated or heavy): `map_server` map metadata and `sensor_msgs/CameraInfo`
//! calibrations. Every value keeps its line number, so the readers above can name the file,
//! the line and the key at fault.
//!
//! Understood: `key: value` mappings nested by indentation (spaces only), plain or quoted
//! scalars, `# comments`, a leading `---`, flow lists `[a, b, c]` and flow mappings
//! `{rows: 3, data: [..]}` that may wrap over several lines, and block lists (`key:` then
//! `- item` lines, indented or at the key's own indentation). Lists hold scalars only.
use crate::error::{Error, Result};
use std::path::Path;

/// A parsed value.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Value {
    /// A scalar, unquoted; an empty value (`key:` with nothing under it) is `Scalar("")`.
    Scalar(String),
    /// A list of scalars, each with its line.
    List(Vec<(String, usize)>),
    /// A mapping, in file order.
    Map(Vec<Entry>),
}

/// One `key: value` pair of a mapping.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Entry {
    pub key: String,
    /// Line of the key (1-based).
    pub line: usize,
    pub value: Value,
}

/// The error type of this module: "`path`: line `line`: `msg`".
pub(crate) fn err(path: &Path, line: usize, msg: impl std::fmt::Display) -> Error {
    Error::Parse { path: path.to_path_buf(), msg: format!("line {line}: {msg}") }
}

/// Removes matching surrounding quotes.
pub(crate) fn unquote(s: &str) -> &str {
    let s = s.trim();
    if s.len() >= 2 && ((s.starts_with('"') && s.ends_with('"')) || (s.starts_with('\'') && s.ends_with('\''))) {
        &s[1..s.len() - 1]
    } else {
        s
    }
}

/// Cuts a `#` comment (a `#` at the start or after a space, outside quotes).
fn strip_comment(line: &str) -> &str {
    let mut in_q: Option<char> = None;
    let mut prev = ' ';
    for (i, ch) in line.char_indices() {
        match (ch, in_q) {
            ('"' | '\'', None) => in_q = Some(ch),
            (c, Some(q)) if c == q => in_q = None,
            ('#', None) if prev.is_whitespace() => return &line[..i],
            _ => {}
        }
        prev = ch;
    }
    line
}

struct Line<'a> {
    no: usize,
    indent: usize,
    text: &'a str,
}

/// Parses a whole document, whose top level must be a mapping.
pub(crate) fn parse(text: &str, path: &Path) -> Result<Vec<Entry>> {
    let mut lines = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let no = i + 1;
        let body = strip_comment(raw).trim_end();
        let text = body.trim_start();
        if text.is_empty() {
            continue;
        }
        if text == "---" && lines.is_empty() {
            continue;
        }
        if text == "..." {
            break;
        }
        let lead = &body[..body.len() - text.len()];
        if lead.contains('\t') {
            return Err(err(path, no, "a tab in the indentation (YAML indents with spaces)"));
        }
        lines.push(Line { no, indent: lead.len(), text });
    }
    let Some(first) = lines.first() else {
        return Ok(Vec::new());
    };
    let mut pos = 0;
    let map = parse_map(&lines, &mut pos, first.indent, path)?;
    if let Some(l) = lines.get(pos) {
        return Err(err(path, l.no, format!("unexpected indentation at `{}`", l.text)));
    }
    Ok(map)
}

/// Splits `key: rest` at the first colon outside quotes that ends the line or is followed by
/// a space (a colon inside a plain value, as in a URL, stays in the value).
fn split_key(text: &str) -> Option<(&str, &str)> {
    let mut in_q: Option<char> = None;
    let b = text.as_bytes();
    for (i, ch) in text.char_indices() {
        match (ch, in_q) {
            ('"' | '\'', None) if i == 0 => in_q = Some(ch),
            (c, Some(q)) if c == q => in_q = None,
            (':', None) if i + 1 == b.len() || b[i + 1] == b' ' => return Some((&text[..i], &text[i + 1..])),
            _ => {}
        }
    }
    None
}

fn is_item(text: &str) -> bool {
    text == "-" || text.starts_with("- ")
}

fn parse_map(lines: &[Line], pos: &mut usize, indent: usize, path: &Path) -> Result<Vec<Entry>> {
    let mut out: Vec<Entry> = Vec::new();
    while let Some(l) = lines.get(*pos) {
        if l.indent < indent {
            break;
        }
        if l.indent > indent {
            let why = match out.last() {
                Some(e) if matches!(&e.value, Value::Scalar(s) if !s.is_empty()) => {
                    format!(" (`{}` on line {} already has its value)", e.key, e.line)
                }
                _ => String::new(),
            };
            return Err(err(path, l.no, format!("unexpected indentation at `{}`{why}", l.text)));
        }
        if is_item(l.text) {
            return Err(err(path, l.no, format!("a list item `{}` where a `key: value` was expected", l.text)));
        }
        let Some((key, rest)) = split_key(l.text) else {
            return Err(err(path, l.no, format!("expected `key: value`, got `{}`", l.text)));
        };
        let key = unquote(key).to_string();
        if key.is_empty() {
            return Err(err(path, l.no, "empty key"));
        }
        if let Some(prev) = out.iter().find(|e| e.key == key) {
            return Err(err(path, l.no, format!("duplicate key `{key}` (first on line {})", prev.line)));
        }
        let line = l.no;
        let rest = rest.trim();
        *pos += 1;
        let value = if rest.is_empty() {
            match lines.get(*pos) {
                Some(n) if is_item(n.text) && n.indent >= indent => parse_list(lines, pos, n.indent, path)?,
                Some(n) if n.indent > indent => Value::Map(parse_map(lines, pos, n.indent, path)?),
                _ => Value::Scalar(String::new()),
            }
        } else if rest.starts_with('[') || rest.starts_with('{') {
            parse_flow_block(lines, pos, line, rest, indent, path)?
        } else {
            Value::Scalar(unquote(rest).to_string())
        };
        out.push(Entry { key, line, value });
    }
    Ok(out)
}

fn parse_list(lines: &[Line], pos: &mut usize, indent: usize, path: &Path) -> Result<Value> {
    let mut items = Vec::new();
    while let Some(l) = lines.get(*pos) {
        if l.indent != indent || !is_item(l.text) {
            break;
        }
        let item = l.text[1..].trim();
        if item.is_empty() || item.starts_with('[') || item.starts_with('{') || split_key(item).is_some() {
            return Err(err(path, l.no, format!("list items must be plain values, got `{item}`")));
        }
        items.push((unquote(item).to_string(), l.no));
        *pos += 1;
    }
    Ok(Value::List(items))
}

/// Joins a flow collection that may continue on the next lines (more indented than its key)
/// until its brackets close, remembering where each source line starts in the joined text.
fn parse_flow_block(
    lines: &[Line],
    pos: &mut usize,
    line: usize,
    first: &str,
    indent: usize,
    path: &Path,
) -> Result<Value> {
    let mut joined = first.to_string();
    let mut starts = vec![(0usize, line)];
    while !balanced(&joined) {
        match lines.get(*pos) {
            Some(l) if l.indent > indent => {
                joined.push(' ');
                starts.push((joined.len(), l.no));
                joined.push_str(l.text);
                *pos += 1;
            }
            _ => return Err(err(path, line, format!("`{}` is not closed", &first[..1]))),
        }
    }
    let line_at = |off: usize| starts.iter().rev().find(|(s, _)| *s <= off).map_or(line, |(_, n)| *n);
    let (v, end) = parse_flow(&joined, 0, &line_at, path)?;
    let tail = joined[end..].trim();
    if !tail.is_empty() {
        return Err(err(path, line_at(end), format!("unexpected `{tail}` after the closing bracket")));
    }
    Ok(v)
}

/// Whether every bracket opened outside quotes is closed.
fn balanced(s: &str) -> bool {
    let mut depth = 0i64;
    let mut in_q: Option<char> = None;
    for ch in s.chars() {
        match (ch, in_q) {
            ('"' | '\'', None) => in_q = Some(ch),
            (c, Some(q)) if c == q => in_q = None,
            ('[' | '{', None) => depth += 1,
            (']' | '}', None) => {
                depth -= 1;
                if depth == 0 {
                    return true;
                }
            }
            _ => {}
        }
    }
    depth <= 0
}

/// Parses the flow collection starting at byte `at` (a `[` or `{`); returns it and the
/// byte after its closing bracket.
fn parse_flow(s: &str, at: usize, line_at: &dyn Fn(usize) -> usize, path: &Path) -> Result<(Value, usize)> {
    let open = s.as_bytes()[at];
    let close = if open == b'[' { b']' } else { b'}' };
    let b = s.as_bytes();
    let mut i = at + 1;
    let mut list = Vec::new();
    let mut map: Vec<Entry> = Vec::new();
    loop {
        // One element: from i to the next top-level ',' or the closing bracket.
        while i < b.len() && b[i] == b' ' {
            i += 1;
        }
        let start = i;
        if i < b.len() && b[i] == close && list.is_empty() && map.is_empty() {
            return Ok((if open == b'[' { Value::List(list) } else { Value::Map(map) }, i + 1));
        }
        let mut in_q: Option<u8> = None;
        // A nested collection (a mapping's value): its value, where it opens and ends.
        let mut nested: Option<(Value, usize, usize)> = None;
        while i < b.len() {
            let c = b[i];
            match in_q {
                Some(q) if c == q => in_q = None,
                Some(_) => {}
                None if c == b'"' || c == b'\'' => in_q = Some(c),
                None if c == b',' || c == close => break,
                None if c == b'[' || c == b'{' => {
                    if open == b'[' {
                        return Err(err(path, line_at(i), "nested lists are not supported"));
                    }
                    if nested.is_some() {
                        return Err(err(path, line_at(i), "two collections in one value"));
                    }
                    let (v, end) = parse_flow(s, i, line_at, path)?;
                    nested = Some((v, i, end));
                    i = end;
                    continue;
                }
                None if c == b']' || c == b'}' => {
                    return Err(err(path, line_at(i), format!("unexpected `{}`", c as char)));
                }
                None => {}
            }
            i += 1;
        }
        if i >= b.len() {
            return Err(err(path, line_at(start), format!("`{}` is not closed", open as char)));
        }
        let item = s[start..i].trim();
        let line = line_at(start);
        if item.is_empty() && b[i] == close && !(list.is_empty() && map.is_empty()) {
            // A trailing comma, as in `[1, 2, ]`.
        } else if open == b'[' {
            if item.is_empty() {
                return Err(err(path, line, "empty list item"));
            }
            list.push((unquote(item).to_string(), line));
        } else {
            let Some((key, rest)) = split_key(item) else {
                return Err(err(path, line, format!("expected `key: value` in `{{..}}`, got `{item}`")));
            };
            let key = unquote(key).to_string();
            if map.iter().any(|e| e.key == key) {
                return Err(err(path, line, format!("duplicate key `{key}`")));
            }
            let value = match nested.take() {
                Some((v, at, end)) if s[start..at].trim_end().ends_with(':') && s[end..i].trim().is_empty() => v,
                Some(_) => return Err(err(path, line, format!("unexpected bracket in `{item}`"))),
                None => Value::Scalar(unquote(rest).to_string()),
            };
            map.push(Entry { key, line, value });
        }
        if b[i] == close {
            return Ok((if open == b'[' { Value::List(list) } else { Value::Map(map) }, i + 1));
        }
        i += 1; // the comma
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(t: &str) -> Result<Vec<Entry>> {
        parse(t, Path::new("t.yaml"))
    }

    fn scalar(s: &str, line: usize) -> (String, usize) {
        (s.to_string(), line)
    }

    #[test]
    fn the_subset() {
        let doc = p("---\n# head\na: 'x # not a comment'  # a comment\nurl: http://h:1/p\nb#c: 2\nl: [1, 2, ]\n\
                     m:\n  n: {k: v, d: [3,\n      4]}\n  e:\nz: \"q\"\n...\nignored: [\n")
        .unwrap();
        let keys: Vec<&str> = doc.iter().map(|e| e.key.as_str()).collect();
        assert_eq!(keys, ["a", "url", "b#c", "l", "m", "z"]);
        assert_eq!(doc[0].value, Value::Scalar("x # not a comment".into()));
        assert_eq!(doc[1].value, Value::Scalar("http://h:1/p".into()));
        assert_eq!(doc[3].value, Value::List(vec![scalar("1", 6), scalar("2", 6)]));
        let Value::Map(m) = &doc[4].value else { panic!("{:?}", doc[4]) };
        let Value::Map(n) = &m[0].value else { panic!("{:?}", m[0]) };
        assert_eq!(n[1].value, Value::List(vec![scalar("3", 8), scalar("4", 9)]));
        assert_eq!(m[1].value, Value::Scalar(String::new()));
        assert_eq!(doc[5].value, Value::Scalar("q".into()));
        assert!(p("").unwrap().is_empty());
    }

    #[test]
    fn errors_name_the_line() {
        for (t, want) in [
            ("a: 1\n  b: 2\n", "line 2: unexpected indentation at `b: 2` (`a` on line 1 already has its value)"),
            ("a: 1\n- 2\n", "line 2: a list item"),
            ("a: [1, [2]]\n", "line 1: nested lists"),
            ("a: {b 1}\n", "line 1: expected `key: value` in"),
            ("a: [1, 2\nb: 3\n", "line 1: `[` is not closed"),
            ("a: [1]]\n", "line 1: unexpected `]`"),
            ("a:\n  - [1]\n", "line 2: list items must be plain values"),
            ("a:\n  - 1\n  b: 2\n", "line 3: unexpected indentation"),
            ("just text\n", "line 1: expected `key: value`"),
            ("a: 1\na: 2\n", "line 2: duplicate key `a` (first on line 1)"),
            ("a: [1,,2]\n", "line 1: empty list item"),
        ] {
            let e = p(t).unwrap_err().to_string();
            assert!(e.starts_with("t.yaml: ") && e.contains(want), "{t:?}: {e}");
        }
    }
}
