//! The POGEMA benchmark's files (Skrynnik et al., "POGEMA: A Benchmark Platform for
//! Cooperative Multi-Agent Pathfinding", ICLR 2025), MAPF mode: `maps.yaml` (named ASCII
//! maps) and `NN-*-mapf.yaml` (the evaluation grid: maps x agent counts, horizon, seeds,
//! and a `scenarios:` block of explicit starts and goals at the largest agent count).
//!
//! A restricted YAML reader for exactly the shapes these files use (block mappings by
//! indentation, `|-` literal blocks, flow sequences spanning lines, plain or double-quoted
//! scalars, `#` comments) keeps the core free of a YAML dependency; anything else is
//! refused with the file, the 1-based line and the key path.
//!
//! POGEMA's `x, y` are (row, column) of the unpadded map: the cells here are the core's
//! (row, col) as they are. Map characters (POGEMA's `GridConfig.str_map_to_list`): `.`
//! free, `#` obstacle, `@` free and a possible start only, `$` free and a possible goal
//! only, `!` free and neither. Maps with `@`/`$`/`!` (the warehouse) draw their starts and
//! goals from those lists by a seeded shuffle, which the Python side reproduces with
//! NumPy's generator; maps without draw them from the `scenarios:` block.

use std::collections::HashSet;
use std::path::Path;

use crate::error::{Error, Result};
use crate::grid::{check_no_bom, numbered_lines, Cell, Grid};

/// Deepest nesting of lists and mappings the reader follows (the files nest four deep);
/// deeper input is refused, never followed down the stack.
pub const MAX_DEPTH: usize = 64;

/// Longest key the reader takes: YAML's implicit keys end within 1024 characters.
const MAX_KEY_CHARS: usize = 1000;

/// A parsed YAML value: what the restricted reader knows. `Scalar` is a plain scalar,
/// `Quoted` a double-quoted one or a literal block: YAML reads `5` as a number and
/// `"5"` as a string, and so must this reader.
#[derive(Debug, Clone, PartialEq)]
pub enum Yaml {
    Scalar(String, usize),
    Quoted(String, usize),
    List(Vec<Yaml>, usize),
    Map(Vec<(String, Yaml)>, usize),
}

impl Yaml {
    pub fn line(&self) -> usize {
        match self {
            Yaml::Scalar(_, l) | Yaml::Quoted(_, l) | Yaml::List(_, l) | Yaml::Map(_, l) => *l,
        }
    }

    /// The value of `key` in a mapping.
    pub fn get(&self, key: &str) -> Option<&Yaml> {
        match self {
            Yaml::Map(entries, _) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }
}

struct Line<'a> {
    no: usize,
    indent: usize,
    text: &'a str, // without the indentation
    raw: &'a str,
}

/// Cut a `#` comment that starts the line or follows a space (YAML's rule), outside
/// double quotes.
fn strip_comment(text: &str) -> &str {
    let mut quoted = false;
    let mut prev = ' ';
    for (i, ch) in text.char_indices() {
        match ch {
            '"' => quoted = !quoted,
            '#' if !quoted && prev.is_whitespace() => return text[..i].trim_end(),
            _ => {}
        }
        prev = ch;
    }
    text.trim_end()
}

/// A scalar token as YAML reads it: `Quoted` for a double-quoted one, `Scalar` for a
/// plain one. Plain scalars that YAML would not read as one plain scalar are refused:
/// one that starts with an indicator (`-?:,[]{}#&*!|>'%@` and backquote: tags, anchors,
/// aliases, block scalars this reader does not know) or holds `: ` (a mapping).
fn scalar_token(text: &str, file: &str, line: usize, path: &str) -> Result<Yaml> {
    let t = text.trim();
    if t.starts_with('"') {
        return Ok(Yaml::Quoted(unquote(t, file, line, path)?, line));
    }
    if t.starts_with(|c: char| "-?:,[]{}#&*!|>'%@`".contains(c))
        || t.contains(": ")
        || t.ends_with(':')
    {
        return Err(Error::parse(
            file,
            line,
            format!("{path}: unsupported YAML value {t} (this reader knows plain and double-quoted scalars, [flow] lists and block mappings)"),
        ));
    }
    Ok(Yaml::Scalar(t.to_string(), line))
}

/// The text of a plain or double-quoted key or scalar.
fn unquote(text: &str, file: &str, line: usize, path: &str) -> Result<String> {
    let t = text.trim();
    if let Some(rest) = t.strip_prefix('"') {
        let Some(inner) = rest.strip_suffix('"') else {
            return Err(Error::parse(
                file,
                line,
                format!("{path}: unterminated quoted string {t}"),
            ));
        };
        if inner.contains('\\') || inner.contains('"') {
            return Err(Error::parse(
                file,
                line,
                format!("{path}: escapes in quoted strings are not supported: {t}"),
            ));
        }
        return Ok(inner.to_string());
    }
    if t.starts_with('\'') || t.starts_with('{') || t.starts_with('&') || t.starts_with('*') {
        return Err(Error::parse(
            file,
            line,
            format!("{path}: unsupported YAML value {t} (this reader knows plain and double-quoted scalars, [flow] lists and block mappings)"),
        ));
    }
    Ok(t.to_string())
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

struct Reader<'a> {
    lines: Vec<Line<'a>>,
    pos: usize,
    file: &'a str,
}

impl<'a> Reader<'a> {
    fn new(text: &'a str, file: &'a str) -> Result<Self> {
        check_no_bom(text, file)?;
        let mut lines = Vec::new();
        for (no, raw) in numbered_lines(text) {
            if let Some(ch) = raw.chars().find(|&c| !yaml_printable(c)) {
                return Err(Error::parse(
                    file,
                    no,
                    format!(
                        "character U+{:04X} is not allowed in a YAML file (a control \
                         character or a line break other than \\n)",
                        ch as u32
                    ),
                ));
            }
            if raw.contains('\t') {
                return Err(Error::parse(
                    file,
                    no,
                    "tab character: YAML indents with spaces",
                ));
            }
            let text = raw.trim_start_matches(' ');
            lines.push(Line {
                no,
                indent: raw.len() - text.len(),
                text,
                raw,
            });
        }
        Ok(Reader {
            lines,
            pos: 0,
            file,
        })
    }

    /// Skip blank and comment-only lines.
    fn skip(&mut self) {
        while let Some(l) = self.lines.get(self.pos) {
            let t = strip_comment(l.text);
            if !t.is_empty() {
                break;
            }
            self.pos += 1;
        }
    }

    fn document(&mut self) -> Result<Yaml> {
        self.skip();
        match self.lines.get(self.pos) {
            None => Err(Error::parse(
                self.file,
                1,
                "empty file: expected a YAML mapping",
            )),
            Some(l) if l.indent != 0 => Err(Error::parse(
                self.file,
                l.no,
                "the top-level mapping must start at column 1",
            )),
            Some(_) => {
                let v = self.mapping(0, "", 1)?;
                self.skip();
                if let Some(l) = self.lines.get(self.pos) {
                    return Err(Error::parse(self.file, l.no, "unexpected indentation"));
                }
                Ok(v)
            }
        }
    }

    fn mapping(&mut self, indent: usize, path: &str, depth: usize) -> Result<Yaml> {
        let first = self.lines[self.pos].no;
        if depth > MAX_DEPTH {
            return Err(too_deep(self.file, first, path));
        }
        let mut entries: Vec<(String, Yaml)> = Vec::new();
        let mut seen = HashSet::new();
        loop {
            self.skip();
            let Some(l) = self.lines.get(self.pos) else {
                break;
            };
            if l.indent < indent {
                break;
            }
            let (no, line_indent) = (l.no, l.indent);
            if line_indent > indent {
                return Err(Error::parse(
                    self.file,
                    no,
                    format!("{path}: unexpected indentation"),
                ));
            }
            let text = strip_comment(l.text);
            if text.starts_with("- ") || text == "-" {
                return Err(Error::parse(
                    self.file,
                    no,
                    format!("{path}: block sequences ('- item') are not supported; use [a, b]"),
                ));
            }
            let (key, rest) = split_key(text).ok_or_else(|| {
                Error::parse(
                    self.file,
                    no,
                    format!("{path}: expected 'key: value', got '{text}'"),
                )
            })?;
            if key.chars().count() > MAX_KEY_CHARS {
                // YAML's simple keys end within 1024 characters of their start.
                return Err(Error::parse(
                    self.file,
                    no,
                    format!("{path}: a key longer than {MAX_KEY_CHARS} characters"),
                ));
            }
            let key = match scalar_token(key, self.file, no, path)? {
                Yaml::Scalar(k, _) if !plain_is_string(&k) => {
                    return Err(Error::parse(
                        self.file,
                        no,
                        format!(
                            "{path}: key {k:?} is not a string to YAML ({}); quote it",
                            yaml_kind(&k)
                        ),
                    ))
                }
                Yaml::Scalar(k, _) | Yaml::Quoted(k, _) => k,
                _ => unreachable!("scalar_token returns a scalar"),
            };
            let here = join(path, &key);
            if !seen.insert(key.clone()) {
                return Err(Error::parse(
                    self.file,
                    no,
                    format!("{here}: duplicate key"),
                ));
            }
            self.pos += 1;
            let rest = rest.trim();
            let value = if rest.is_empty() {
                self.skip();
                match self.lines.get(self.pos) {
                    Some(n) if n.indent > indent => {
                        let child = n.indent;
                        // A nested mapping's line is its key's: errors about it point there.
                        match self.mapping(child, &here, depth + 1)? {
                            Yaml::Map(entries, _) => Yaml::Map(entries, no),
                            other => other,
                        }
                    }
                    _ => Yaml::Scalar(String::new(), no),
                }
            } else if rest == "|-" || rest == "|" {
                self.literal(indent, no, &here, rest == "|")?
            } else if rest.starts_with('[') {
                self.flow(rest, no, &here, depth)?
            } else {
                scalar_token(rest, self.file, no, &here)?
            };
            entries.push((key, value));
        }
        Ok(Yaml::Map(entries, first))
    }

    /// A `|-` (or `|`) literal block: the following lines indented deeper than the key,
    /// de-indented by the first one's indentation; `#` is content here.
    fn literal(
        &mut self,
        indent: usize,
        no: usize,
        path: &str,
        keep_newline: bool,
    ) -> Result<Yaml> {
        let mut rows: Vec<&str> = Vec::new();
        let mut block_indent = None;
        while let Some(l) = self.lines.get(self.pos) {
            if l.text.is_empty() {
                rows.push("");
                self.pos += 1;
                continue;
            }
            if l.indent <= indent {
                break;
            }
            let bi = *block_indent.get_or_insert(l.indent);
            if l.indent < bi {
                return Err(Error::parse(
                    self.file,
                    l.no,
                    format!("{path}: literal block line indented less than its first line"),
                ));
            }
            rows.push(&l.raw[bi..]);
            self.pos += 1;
        }
        while rows.last() == Some(&"") {
            rows.pop();
        }
        if rows.is_empty() {
            return Err(Error::parse(
                self.file,
                no,
                format!("{path}: empty literal block"),
            ));
        }
        let mut text = rows.join("\n");
        if keep_newline {
            text.push('\n');
        }
        // A block scalar is a string whatever it holds, as a quoted one is.
        Ok(Yaml::Quoted(text, no + 1))
    }

    /// A flow sequence `[...]`, continued over the following lines until its brackets close.
    fn flow(&mut self, first: &str, no: usize, path: &str, nest: usize) -> Result<Yaml> {
        let mut text = first.to_string();
        let mut depth = bracket_depth(&text);
        while depth > 0 {
            let Some(l) = self.lines.get(self.pos) else {
                return Err(Error::parse(self.file, no, format!("{path}: unclosed '['")));
            };
            text.push(' ');
            text.push_str(strip_comment(l.text));
            depth = bracket_depth(&text);
            self.pos += 1;
        }
        if depth < 0 {
            return Err(Error::parse(
                self.file,
                no,
                format!("{path}: unbalanced ']'"),
            ));
        }
        let chars: Vec<char> = text.chars().collect();
        let mut i = 0;
        let v = parse_flow(&chars, &mut i, (no, nest + 1), path, self.file)?;
        if chars[i..].iter().any(|c| !c.is_whitespace()) {
            return Err(Error::parse(
                self.file,
                no,
                format!("{path}: unexpected text after the closing ']'"),
            ));
        }
        Ok(v)
    }
}

fn split_key(text: &str) -> Option<(&str, &str)> {
    if let Some(rest) = text.strip_prefix('"') {
        let end = rest.find('"')? + 1;
        let after = text[end + 1..].strip_prefix(':')?;
        return (after.is_empty() || after.starts_with(' ')).then_some((&text[..end + 1], after));
    }
    let i = text
        .find(": ")
        .or_else(|| text.strip_suffix(':').map(|t| t.len()))?;
    Some((&text[..i], &text[i + 1..]))
}

fn bracket_depth(text: &str) -> i64 {
    text.chars().fold(0, |d, c| match c {
        '[' => d + 1,
        ']' => d - 1,
        _ => d,
    })
}

/// A flow list at `c[*i]` (`[`), nested `depth` deep (lists and mappings above it
/// included); deeper than [`MAX_DEPTH`] is refused before it recurses.
fn parse_flow(
    c: &[char],
    i: &mut usize,
    (line, depth): (usize, usize),
    path: &str,
    file: &str,
) -> Result<Yaml> {
    let err = |msg: &str| Error::parse(file, line, format!("{path}: {msg}"));
    debug_assert_eq!(c[*i], '[');
    if depth > MAX_DEPTH {
        return Err(too_deep(file, line, path));
    }
    *i += 1;
    let mut items = Vec::new();
    loop {
        while *i < c.len() && c[*i].is_whitespace() {
            *i += 1;
        }
        if *i >= c.len() {
            return Err(err("unclosed '['"));
        }
        if c[*i] == ']' && items.is_empty() {
            *i += 1;
            return Ok(Yaml::List(items, line));
        }
        let item = if c[*i] == '[' {
            parse_flow(c, i, (line, depth + 1), path, file)?
        } else {
            let start = *i;
            while *i < c.len() && c[*i] != ',' && c[*i] != ']' {
                // YAML's flow indicators, and `:` (a mapping inside the list, or an
                // error to YAML), end or break a plain item.
                if matches!(c[*i], '[' | '{' | '}' | ':') {
                    return Err(err(&format!("unexpected {:?} inside a list item", c[*i])));
                }
                *i += 1;
            }
            let tok: String = c[start..*i].iter().collect();
            if tok.trim().is_empty() {
                return Err(err("empty list item"));
            }
            scalar_token(&tok, file, line, path)?
        };
        items.push(item);
        while *i < c.len() && c[*i].is_whitespace() {
            *i += 1;
        }
        match c.get(*i) {
            Some(',') => *i += 1,
            Some(']') => {
                *i += 1;
                return Ok(Yaml::List(items, line));
            }
            _ => return Err(err("expected ',' or ']' in a list")),
        }
    }
}

/// YAML's printable characters (tab included; the tab is refused apart) minus its
/// other line breaks (`\r` alone, NEL, U+2028, U+2029), which this reader does not take
/// as line ends as YAML does.
fn yaml_printable(c: char) -> bool {
    matches!(c, '\t' | ' '..='~' | '\u{a0}'..='\u{2027}' | '\u{202a}'..='\u{d7ff}' | '\u{e000}'..='\u{fffd}')
        || c >= '\u{10000}'
}

fn too_deep(file: &str, line: usize, path: &str) -> Error {
    Error::parse(
        file,
        line,
        format!("{path}: nested more than {MAX_DEPTH} deep (these files nest four deep)"),
    )
}

/// What YAML 1.1 (PyYAML's safe loader, which POGEMA's toolbox reads these files
/// with) makes of a plain scalar that is not a string: its implicit types (null,
/// booleans, integers in any base, floats, timestamps, the merge and value keys).
/// None for a string. A slight over-approximation: anything that looks numeric is
/// taken as not a string.
fn plain_kind(s: &str) -> Option<&'static str> {
    const BOOLS: [&str; 18] = [
        "yes", "Yes", "YES", "no", "No", "NO", "true", "True", "TRUE", "false", "False", "FALSE",
        "on", "On", "ON", "off", "Off", "OFF",
    ];
    if matches!(s, "" | "~" | "null" | "Null" | "NULL") {
        return Some("null");
    }
    if BOOLS.contains(&s) {
        return Some("a boolean");
    }
    if matches!(s, "<<" | "=") {
        return Some("a merge or value key");
    }
    let body = s.strip_prefix(['-', '+']).unwrap_or(s);
    let numeric = body
        .chars()
        .all(|c| c.is_ascii_hexdigit() || "_:.xXoObB".contains(c));
    let starts = body.starts_with(|c: char| c.is_ascii_digit() || c == '.');
    if starts && numeric {
        return Some("a number");
    }
    if matches!(body, ".inf" | ".Inf" | ".INF" | ".nan" | ".NaN" | ".NAN") {
        return Some("a number");
    }
    // Timestamps: yyyy-mm-dd, with or without a time.
    let b = s.as_bytes();
    if b.len() >= 8
        && b[..4].iter().all(u8::is_ascii_digit)
        && b[4] == b'-'
        && b[5].is_ascii_digit()
    {
        return Some("a date");
    }
    None
}

fn plain_is_string(s: &str) -> bool {
    plain_kind(s).is_none()
}

fn yaml_kind(s: &str) -> &'static str {
    plain_kind(s).unwrap_or("a string")
}

/// Parse the restricted YAML subset (see the module comment) into a mapping.
pub fn parse_yaml(text: &str, file: &str) -> Result<Yaml> {
    Reader::new(text, file)?.document()
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        file: path.display().to_string(),
        source,
    })
}

/// One map of `maps.yaml`: its grid and the cells its markers allow for starts and
/// goals (row-major, as POGEMA lists them).
#[derive(Debug, Clone)]
pub struct PogemaMap {
    pub name: String,
    pub grid: Grid,
    /// `.` and `@` cells: where starts may be drawn.
    pub start_cells: Vec<Cell>,
    /// `.` and `$` cells: where goals may be drawn.
    pub goal_cells: Vec<Cell>,
    /// True when the map has `@`, `$` or `!`: POGEMA then draws starts and goals from
    /// the two lists above (seeded shuffle) instead of its connected-pairs generator.
    pub has_markers: bool,
}

/// One ASCII map of POGEMA (rows separated by whitespace, as `str.split()` cuts them).
pub fn parse_map_text(name: &str, text: &str, file: &str, line: usize) -> Result<PogemaMap> {
    let rows: Vec<&str> = text.split_whitespace().collect();
    let Some(first) = rows.first() else {
        return Err(Error::parse(file, line, format!("map {name:?}: no rows")));
    };
    let width = first.chars().count();
    let mut grid = Grid::new(rows.len(), width)
        .map_err(|e| Error::parse(file, line, format!("map {name:?}: {e}")))?;
    let (mut start_cells, mut goal_cells, mut has_markers) = (Vec::new(), Vec::new(), false);
    for (r, row) in rows.iter().enumerate() {
        let at = line + r;
        if row.chars().count() != width {
            return Err(Error::parse(
                file,
                at,
                format!(
                    "map {name:?}: row {} has {} characters but the first row has {width}",
                    r + 1,
                    row.chars().count()
                ),
            ));
        }
        for (c, ch) in row.chars().enumerate() {
            let cell = grid.cell(r, c);
            match ch {
                '.' => {
                    start_cells.push(cell);
                    goal_cells.push(cell);
                }
                '#' => grid.blocked[cell as usize] = true,
                '@' => start_cells.push(cell),
                '$' => goal_cells.push(cell),
                '!' => {}
                _ => {
                    return Err(Error::parse(
                        file,
                        at,
                        format!(
                            "map {name:?}: unsupported map character {ch:?} at column {} \
                             (POGEMA maps here use . # @ $ !; agent letters are not supported)",
                            c + 1
                        ),
                    ))
                }
            }
            has_markers |= matches!(ch, '@' | '$' | '!');
        }
    }
    Ok(PogemaMap {
        name: name.to_string(),
        grid,
        start_cells,
        goal_cells,
        has_markers,
    })
}

/// Every map of a `maps.yaml` (a mapping of map name -> `|-` block), in file order.
pub fn parse_maps(text: &str, file: &str) -> Result<Vec<PogemaMap>> {
    let doc = parse_yaml(text, file)?;
    let Yaml::Map(entries, _) = doc else {
        unreachable!("parse_yaml returns a mapping")
    };
    entries
        .iter()
        .map(|(name, v)| match v {
            Yaml::Quoted(s, line) if !s.is_empty() => parse_map_text(name, s, file, *line),
            other => Err(Error::parse(
                file,
                other.line(),
                format!("{name}: expected a map as a '|-' block of rows"),
            )),
        })
        .collect()
}

pub fn read_maps(path: &Path) -> Result<Vec<PogemaMap>> {
    parse_maps(&read_text(path)?, &path.display().to_string())
}

/// One entry of the `scenarios:` block: explicit starts and goals (row, col) on a map.
#[derive(Debug, Clone, PartialEq)]
pub struct PogemaScenario {
    pub name: String,
    pub map_name: String,
    pub seed: u64,
    pub starts: Vec<(usize, usize)>,
    /// Every agent's goal; in a lifelong file (`on_target: restart`) the first of its
    /// sequence.
    pub goals: Vec<(usize, usize)>,
    /// Lifelong (`on_target: restart`): every agent's whole goal sequence, its goal
    /// first (POGEMA cycles it past the end). Empty in a MAPF file.
    pub sequences: Vec<Vec<(usize, usize)>>,
    pub line: usize,
}

/// The evaluation grid of a `NN-*-mapf.yaml` or, for lifelong MAPF, `NN-*-lmapf.yaml`.
#[derive(Debug, Clone, PartialEq)]
pub struct PogemaSpec {
    /// `environment.map_name`: a list (`grid_search`) or one name.
    pub map_names: Vec<String>,
    /// `environment.num_agents.grid_search`.
    pub agents: Vec<usize>,
    /// `environment.max_episode_steps`: the horizon (step limit).
    pub horizon: usize,
    /// `environment.seed`: a list (`grid_search`) or one seed.
    pub seeds: Vec<u64>,
    pub on_target: String,
    pub collision_system: String,
    pub scenarios: Vec<PogemaScenario>,
}

struct Ctx<'a> {
    file: &'a str,
}

impl Ctx<'_> {
    fn field<'y>(&self, v: &'y Yaml, key: &str, path: &str) -> Result<&'y Yaml> {
        v.get(key).ok_or_else(|| {
            Error::parse(
                self.file,
                v.line(),
                format!("{}: missing field", join(path, key)),
            )
        })
    }

    /// A string: a double-quoted scalar, or a plain one that YAML reads as a string (a
    /// plain `true`, `null` or `12` is not one).
    fn scalar<'y>(&self, v: &'y Yaml, path: &str) -> Result<(&'y str, usize)> {
        match v {
            Yaml::Quoted(s, l) => Ok((s, *l)),
            Yaml::Scalar(s, l) if !plain_is_string(s) => Err(Error::parse(
                self.file,
                *l,
                format!(
                    "{path}: {s:?} is {} to YAML, not a string; quote it",
                    yaml_kind(s)
                ),
            )),
            Yaml::Scalar(s, l) => Ok((s, *l)),
            other => Err(Error::parse(
                self.file,
                other.line(),
                format!("{path}: expected a value"),
            )),
        }
    }

    /// A non-negative integer as YAML reads it, written in decimal (`012` is octal to
    /// YAML 1.1, `"12"` a string: both refused) and below 2^63 (what every reader of
    /// these files, NumPy's int64 included, holds).
    fn int<T: std::str::FromStr>(&self, v: &Yaml, path: &str) -> Result<T> {
        let (s, l) = match v {
            Yaml::Scalar(s, l) => (s.as_str(), *l),
            other => {
                return Err(Error::parse(
                    self.file,
                    other.line(),
                    format!("{path}: expected a non-negative integer"),
                ))
            }
        };
        let err = |what: &str| Error::parse(self.file, l, format!("{path}: {what}, got {s:?}"));
        let decimal = !s.is_empty()
            && s.bytes().all(|b| b.is_ascii_digit())
            && (s == "0" || !s.starts_with('0'));
        if !decimal {
            return Err(err("expected a non-negative integer"));
        }
        match s.parse::<u64>() {
            Ok(x) if x <= i64::MAX as u64 => {}
            _ => return Err(err("out of range (at most 9223372036854775807)")),
        }
        s.parse::<T>().map_err(|_| err("out of range"))
    }

    /// A value or `{grid_search: [..]}` of values.
    fn one_or_grid<T>(
        &self,
        v: &Yaml,
        path: &str,
        each: impl Fn(&Yaml, &str) -> Result<T>,
    ) -> Result<Vec<T>> {
        if let Yaml::Map(..) = v {
            let g = self.field(v, "grid_search", path)?;
            let p = join(path, "grid_search");
            match g {
                Yaml::List(items, _) if !items.is_empty() => {
                    items.iter().map(|x| each(x, &p)).collect()
                }
                other => Err(Error::parse(
                    self.file,
                    other.line(),
                    format!("{p}: expected a non-empty [list]"),
                )),
            }
        } else {
            Ok(vec![each(v, path)?])
        }
    }

    fn pairs(&self, v: &Yaml, path: &str) -> Result<Vec<(usize, usize)>> {
        let Yaml::List(items, _) = v else {
            return Err(Error::parse(
                self.file,
                v.line(),
                format!("{path}: expected a [[x, y], ...] list"),
            ));
        };
        items
            .iter()
            .enumerate()
            .map(|(k, p)| match p {
                Yaml::List(xy, _) if xy.len() == 2 => {
                    let at = format!("{path}[{k}]");
                    Ok((self.int(&xy[0], &at)?, self.int(&xy[1], &at)?))
                }
                other => Err(Error::parse(
                    self.file,
                    other.line(),
                    format!("{path}[{k}]: expected an [x, y] pair"),
                )),
            })
            .collect()
    }
}

/// The evaluation grid and scenarios of a `NN-*-mapf.yaml`.
pub fn parse_spec(text: &str, file: &str) -> Result<PogemaSpec> {
    let doc = parse_yaml(text, file)?;
    let cx = Ctx { file };
    let env = cx.field(&doc, "environment", "")?;
    let p = "environment";
    let string = |v: &Yaml, path: &str| cx.scalar(v, path).map(|(s, _)| s.to_string());
    let map_names = cx.one_or_grid(
        cx.field(env, "map_name", p)?,
        "environment.map_name",
        string,
    )?;
    let agents: Vec<usize> = cx.one_or_grid(
        cx.field(env, "num_agents", p)?,
        "environment.num_agents",
        |v, path| cx.int(v, path),
    )?;
    if let Some(bad) = agents.iter().find(|&&a| a == 0) {
        return Err(Error::parse(
            file,
            env.line(),
            format!("environment.num_agents: {bad} agents"),
        ));
    }
    let horizon: usize = cx.int(
        cx.field(env, "max_episode_steps", p)?,
        "environment.max_episode_steps",
    )?;
    if horizon == 0 {
        return Err(Error::parse(
            file,
            env.line(),
            "environment.max_episode_steps: must be at least 1",
        ));
    }
    let seeds = cx.one_or_grid(cx.field(env, "seed", p)?, "environment.seed", |v, path| {
        cx.int(v, path)
    })?;
    let on_target = string(cx.field(env, "on_target", p)?, "environment.on_target")?;
    if on_target != "nothing" && on_target != "restart" {
        let (_, l) = cx.scalar(cx.field(env, "on_target", p)?, "environment.on_target")?;
        return Err(Error::parse(
            file,
            l,
            format!("environment.on_target: {on_target:?}: only 'nothing' (MAPF: agents stay on their goals) and 'restart' (lifelong MAPF: the next goal on arrival) are supported"),
        ));
    }
    let lifelong = on_target == "restart";
    let collision_system = string(
        cx.field(env, "collision_system", p)?,
        "environment.collision_system",
    )?;
    let mut scenarios = Vec::new();
    if let Some(block) = doc.get("scenarios") {
        let Yaml::Map(entries, _) = block else {
            return Err(Error::parse(
                file,
                block.line(),
                "scenarios: expected a mapping",
            ));
        };
        for (name, s) in entries {
            let path = format!("scenarios.{name}");
            let starts = cx.pairs(
                cx.field(s, "agents_xy", &path)?,
                &format!("{path}.agents_xy"),
            )?;
            let targets = cx.field(s, "targets_xy", &path)?;
            let tpath = format!("{path}.targets_xy");
            let (goals, sequences) = if lifelong {
                let Yaml::List(items, _) = targets else {
                    return Err(Error::parse(
                        file,
                        targets.line(),
                        format!("{tpath}: expected one [[x, y], ...] goal sequence per agent"),
                    ));
                };
                let mut seqs = Vec::with_capacity(items.len());
                for (k, it) in items.iter().enumerate() {
                    let seq = cx.pairs(it, &format!("{tpath}[{k}]"))?;
                    if seq.is_empty() {
                        return Err(Error::parse(
                            file,
                            it.line(),
                            format!("{tpath}[{k}]: an empty goal sequence"),
                        ));
                    }
                    seqs.push(seq);
                }
                (seqs.iter().map(|q| q[0]).collect(), seqs)
            } else {
                (cx.pairs(targets, &tpath)?, vec![])
            };
            if starts.len() != goals.len() {
                return Err(Error::parse(
                    file,
                    s.line(),
                    format!(
                        "{path}: {} agents_xy but {} targets_xy",
                        starts.len(),
                        goals.len()
                    ),
                ));
            }
            scenarios.push(PogemaScenario {
                name: name.clone(),
                map_name: string(cx.field(s, "map_name", &path)?, &format!("{path}.map_name"))?,
                seed: cx.int(cx.field(s, "seed", &path)?, &format!("{path}.seed"))?,
                starts,
                goals,
                sequences,
                line: s.line(),
            });
        }
    }
    Ok(PogemaSpec {
        map_names,
        agents,
        horizon,
        seeds,
        on_target,
        collision_system,
        scenarios,
    })
}

pub fn read_spec(path: &Path) -> Result<PogemaSpec> {
    parse_spec(&read_text(path)?, &path.display().to_string())
}

#[cfg(test)]
#[path = "pogema_tests.rs"]
mod tests;
