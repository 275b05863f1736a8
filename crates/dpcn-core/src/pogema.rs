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

/// A parsed YAML value: what the restricted reader knows.
#[derive(Debug, Clone, PartialEq)]
pub enum Yaml {
    Scalar(String, usize),
    List(Vec<Yaml>, usize),
    Map(Vec<(String, Yaml)>, usize),
}

impl Yaml {
    pub fn line(&self) -> usize {
        match self {
            Yaml::Scalar(_, l) | Yaml::List(_, l) | Yaml::Map(_, l) => *l,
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
                let v = self.mapping(0, "")?;
                self.skip();
                if let Some(l) = self.lines.get(self.pos) {
                    return Err(Error::parse(self.file, l.no, "unexpected indentation"));
                }
                Ok(v)
            }
        }
    }

    fn mapping(&mut self, indent: usize, path: &str) -> Result<Yaml> {
        let first = self.lines[self.pos].no;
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
            let key = unquote(key, self.file, no, path)?;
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
                        match self.mapping(child, &here)? {
                            Yaml::Map(entries, _) => Yaml::Map(entries, no),
                            other => other,
                        }
                    }
                    _ => Yaml::Scalar(String::new(), no),
                }
            } else if rest == "|-" || rest == "|" {
                self.literal(indent, no, &here, rest == "|")?
            } else if rest.starts_with('[') {
                self.flow(rest, no, &here)?
            } else {
                Yaml::Scalar(unquote(rest, self.file, no, &here)?, no)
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
        Ok(Yaml::Scalar(text, no + 1))
    }

    /// A flow sequence `[...]`, continued over the following lines until its brackets close.
    fn flow(&mut self, first: &str, no: usize, path: &str) -> Result<Yaml> {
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
        let v = parse_flow(&chars, &mut i, no, path, self.file)?;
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

fn parse_flow(c: &[char], i: &mut usize, line: usize, path: &str, file: &str) -> Result<Yaml> {
    let err = |msg: &str| Error::parse(file, line, format!("{path}: {msg}"));
    debug_assert_eq!(c[*i], '[');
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
            parse_flow(c, i, line, path, file)?
        } else {
            let start = *i;
            while *i < c.len() && c[*i] != ',' && c[*i] != ']' {
                if c[*i] == '[' || c[*i] == '{' {
                    return Err(err("unexpected bracket inside a list item"));
                }
                *i += 1;
            }
            let tok: String = c[start..*i].iter().collect();
            if tok.trim().is_empty() {
                return Err(err("empty list item"));
            }
            Yaml::Scalar(unquote(&tok, file, line, path)?, line)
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
            Yaml::Scalar(s, line) if !s.is_empty() => parse_map_text(name, s, file, *line),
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

    fn scalar<'y>(&self, v: &'y Yaml, path: &str) -> Result<(&'y str, usize)> {
        match v {
            Yaml::Scalar(s, l) => Ok((s, *l)),
            other => Err(Error::parse(
                self.file,
                other.line(),
                format!("{path}: expected a value"),
            )),
        }
    }

    fn int<T: std::str::FromStr>(&self, v: &Yaml, path: &str) -> Result<T> {
        let (s, l) = self.scalar(v, path)?;
        s.parse::<T>().map_err(|_| {
            Error::parse(
                self.file,
                l,
                format!("{path}: expected a non-negative integer, got {s:?}"),
            )
        })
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
