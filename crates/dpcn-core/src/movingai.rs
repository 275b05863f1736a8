//! MovingAI `.map` / `.scen` reading and writing: the only place where the files'
//! (x = column, y = row) coordinates meet the core's (row, col) cells (docs/design.md, conventions,
//! "Coordinates" and "Evaluation instances"). Map rows use the character table of
//! `grid` (shared with ASCII maps). Errors carry the file name and the 1-based line;
//! columns in messages are 1-based too, as editors show them.

use std::collections::HashMap;
use std::path::Path;

use crate::dist::bfs;
use crate::error::{Error, Result};
use crate::grid::{
    check_no_bom, is_blank, make_grid, numbered_lines, push_row, Cell, Grid, MapChars, NONE,
};

/// Parse `keyword VALUE` as a positive integer.
fn header_usize(line: usize, text: Option<&str>, keyword: &str, file: &str) -> Result<usize> {
    let text = text.unwrap_or("");
    let mut parts = text.split_whitespace();
    if parts.next() != Some(keyword) {
        return Err(Error::parse(
            file,
            line,
            format!("expected '{keyword} N' header line, got '{}'", text.trim()),
        ));
    }
    let value = parts.next().unwrap_or("");
    match value.parse::<usize>() {
        Ok(v) if v > 0 && parts.next().is_none() => Ok(v),
        _ => Err(Error::parse(
            file,
            line,
            format!(
                "{keyword}: expected a positive integer, got '{}'",
                text.trim()
            ),
        )),
    }
}

/// A MovingAI `.map` file: `type octile`, `height H`, `width W`, `map`, then exactly H
/// rows of W characters. The `type` value is not checked: every map is read 4-connected.
pub fn parse_map(text: &str, file: &str) -> Result<Grid> {
    parse_map_chars(text, MapChars::MovingAi, file)
}

/// `parse_map` with the map characters of `chars` (the League of Robot Runners' maps are
/// MovingAI files with their own characters).
pub fn parse_map_chars(text: &str, chars: MapChars, file: &str) -> Result<Grid> {
    check_no_bom(text, file)?;
    let lines: Vec<&str> = numbered_lines(text).map(|(_, l)| l).collect();
    // lines[i] is line i + 1
    let get = |i: usize| lines.get(i).copied();

    let type_line = get(0).unwrap_or("");
    let mut parts = type_line.split_whitespace();
    if parts.next() != Some("type") || parts.next().is_none() || parts.next().is_some() {
        return Err(Error::parse(
            file,
            1,
            format!(
                "expected 'type octile' header line, got '{}'",
                type_line.trim()
            ),
        ));
    }
    let height = header_usize(2, get(1), "height", file)?;
    let width = header_usize(3, get(2), "width", file)?;
    let map_line = get(3).unwrap_or("");
    if map_line.trim() != "map" {
        return Err(Error::parse(
            file,
            4,
            format!("expected 'map' header line, got '{}'", map_line.trim()),
        ));
    }

    let first_row = 4; // index into `lines`
                       // Check the header against what the file holds before sizing anything from it: a
                       // header of 4294967295 rows once aborted the process on the allocation.
    let Some(cells) = crate::limits::cells_within(height, width, crate::limits::MAX_CELLS) else {
        return Err(Error::parse(
            file,
            3,
            format!(
                "map size {height}x{width} is too large: at most {} cells are supported",
                crate::limits::MAX_CELLS
            ),
        ));
    };
    // `split('\n')` yields an empty piece after a final newline: not a line of the file.
    let lines_held = lines.len() - usize::from(text.ends_with('\n'));
    let rows_held = lines_held.saturating_sub(first_row);
    if height > rows_held {
        return Err(Error::parse(
            file,
            2,
            format!(
                "too few rows: height is {height} but only {rows_held} {} the header",
                if rows_held == 1 {
                    "line follows"
                } else {
                    "lines follow"
                }
            ),
        ));
    }
    // Grows per row past what the text can hold (one byte per cell at least).
    let mut blocked = Vec::with_capacity(cells.min(text.len()));
    for r in 0..height {
        let i = first_row + r;
        let rest_blank = lines[i.min(lines.len())..].iter().all(|l| is_blank(l));
        if rest_blank {
            return Err(Error::parse(
                file,
                i + 1,
                format!("too few rows: height is {height} but the file has only {r} map rows"),
            ));
        }
        let row = lines[i];
        let len = row.chars().count();
        if len != width {
            return Err(Error::parse(
                file,
                i + 1,
                format!("row {} has {len} characters, expected width {width}", r + 1),
            ));
        }
        push_row(row, chars, file, i + 1, &mut blocked)?;
    }
    if let Some(extra) = (first_row + height..lines.len()).find(|&i| !is_blank(lines[i])) {
        return Err(Error::parse(
            file,
            extra + 1,
            format!("too many rows: height is {height} but more non-blank lines follow the map"),
        ));
    }
    make_grid(height, width, blocked, file, first_row + 1)
}

/// The file as UTF-8 text; invalid UTF-8 is a parse error naming the line.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| Error::io(&file, e))?;
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let bytes = e.as_bytes();
        let line = 1 + bytes[..at].iter().filter(|&&b| b == b'\n').count();
        Error::parse(
            &file,
            line,
            format!(
                "not valid UTF-8 text (byte 0x{:02x} at offset {at}); map and scenario files are plain text",
                bytes[at]
            ),
        )
    })
}

/// Read and parse a `.map` file; errors name the path.
pub fn read_map(path: &Path) -> Result<Grid> {
    parse_map(&read_text(path)?, &path.display().to_string())
}

/// One row of a `.scen` file, with start and goal already converted to cells.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenEntry {
    pub bucket: u32,
    pub map: String,
    pub start: Cell,
    pub goal: Cell,
    /// As written in the file: MovingAI's own files give the 8-connected octile length,
    /// `write_scen` the 4-connected distance; -1 marks "no path" in `write_scen` output.
    pub optimal_length: f64,
}

const SCEN_FIELDS: [&str; 9] = [
    "bucket",
    "map file",
    "map width",
    "map height",
    "start x",
    "start y",
    "goal x",
    "goal y",
    "optimal length",
];

/// Context for the checks of one scenario row.
struct Row<'a> {
    file: &'a str,
    line: usize,
}

impl Row<'_> {
    fn err(&self, msg: impl Into<String>) -> Error {
        Error::parse(self.file, self.line, msg)
    }

    fn uint<T: std::str::FromStr>(&self, fields: &[&str], k: usize) -> Result<T> {
        fields[k].parse::<T>().map_err(|_| {
            self.err(format!(
                "{}: expected a non-negative integer, got '{}'",
                SCEN_FIELDS[k], fields[k]
            ))
        })
    }

    /// A point (x = column, y = row) as a free cell of `grid`.
    fn cell(&self, fields: &[&str], kx: usize, grid: &Grid, what: &str) -> Result<Cell> {
        let coord = |k: usize| -> Result<i64> {
            fields[k].parse::<i64>().map_err(|_| {
                self.err(format!(
                    "{}: expected an integer, got '{}'",
                    SCEN_FIELDS[k], fields[k]
                ))
            })
        };
        let (x, y) = (coord(kx)?, coord(kx + 1)?);
        if x < 0 || y < 0 || x as u64 >= grid.width as u64 || y as u64 >= grid.height as u64 {
            return Err(self.err(format!(
                "{what} (x={x}, y={y}) is outside the map ({} wide, {} high)",
                grid.width, grid.height
            )));
        }
        let cell = grid.cell(y as usize, x as usize);
        if !grid.is_free(cell) {
            return Err(self.err(format!("{what} (x={x}, y={y}) is on an obstacle")));
        }
        Ok(cell)
    }
}

/// A MovingAI `.scen` file: `version 1` (or `version 1.0`), then tab-separated rows
/// `bucket, map file, map width, map height, start x, start y, goal x, goal y, optimal
/// length`. Takes the first `agents` rows (None: all) and checks every row it takes
/// against `grid`: any problem is an error naming the line and field, never a skip.
pub fn parse_scen(
    text: &str,
    file: &str,
    grid: &Grid,
    agents: Option<usize>,
) -> Result<Vec<ScenEntry>> {
    if agents == Some(0) {
        return Err(Error::config("agents", 0, "at least one agent is needed"));
    }
    check_no_bom(text, file)?;
    let mut lines: Vec<(usize, &str)> = numbered_lines(text).collect();
    while lines.last().is_some_and(|(_, l)| is_blank(l)) {
        lines.pop();
    }
    let header = lines.first().map_or("", |(_, l)| *l);
    let mut parts = header.split_whitespace();
    let ok = parts.next() == Some("version")
        && matches!(parts.next(), Some("1") | Some("1.0"))
        && parts.next().is_none();
    if !ok {
        return Err(Error::parse(
            file,
            1,
            format!("expected 'version 1' header line, got '{}'", header.trim()),
        ));
    }
    let rows = &lines[1..];
    if rows.is_empty() {
        return Err(Error::parse(file, 2, "the scenario has no rows"));
    }
    let take = match agents {
        None => rows.len(),
        Some(n) if n <= rows.len() => n,
        Some(n) => {
            return Err(Error::parse(
                file,
                rows[rows.len() - 1].0 + 1,
                format!(
                    "asked for {n} agents but the file has only {} scenario rows",
                    rows.len()
                ),
            ))
        }
    };

    let mut entries = Vec::with_capacity(take);
    let mut start_line: HashMap<Cell, usize> = HashMap::with_capacity(take);
    let mut goal_line: HashMap<Cell, usize> = HashMap::with_capacity(take);
    for &(line, text) in &rows[..take] {
        let row = Row { file, line };
        let fields: Vec<&str> = text.split('\t').map(str::trim).collect();
        if fields.len() != SCEN_FIELDS.len() {
            return Err(row.err(format!(
                "expected {} tab-separated fields ({}), got {}",
                SCEN_FIELDS.len(),
                SCEN_FIELDS.join(", "),
                fields.len()
            )));
        }
        let bucket: u32 = row.uint(&fields, 0)?;
        let map = fields[1];
        if map.is_empty() {
            return Err(row.err("map file: empty"));
        }
        let width: usize = row.uint(&fields, 2)?;
        let height: usize = row.uint(&fields, 3)?;
        if width != grid.width {
            return Err(row.err(format!(
                "map width: {width} does not match the map's width {}",
                grid.width
            )));
        }
        if height != grid.height {
            return Err(row.err(format!(
                "map height: {height} does not match the map's height {}",
                grid.height
            )));
        }
        let start = row.cell(&fields, 4, grid, "start")?;
        let goal = row.cell(&fields, 6, grid, "goal")?;
        let optimal_length = match fields[8].parse::<f64>() {
            Ok(v) if v.is_finite() => v,
            _ => {
                return Err(row.err(format!(
                    "optimal length: expected a number, got '{}'",
                    fields[8]
                )))
            }
        };
        if let Some(other) = start_line.insert(start, line) {
            return Err(row.err(format!(
                "start (x={}, y={}): duplicate start, same as the agent on line {other}",
                fields[4], fields[5]
            )));
        }
        if let Some(other) = goal_line.insert(goal, line) {
            return Err(row.err(format!(
                "goal (x={}, y={}): duplicate goal, same as the agent on line {other}",
                fields[6], fields[7]
            )));
        }
        entries.push(ScenEntry {
            bucket,
            map: map.to_string(),
            start,
            goal,
            optimal_length,
        });
    }
    Ok(entries)
}

/// Read and parse a `.scen` file; errors name the path.
pub fn read_scen(path: &Path, grid: &Grid, agents: Option<usize>) -> Result<Vec<ScenEntry>> {
    parse_scen(&read_text(path)?, &path.display().to_string(), grid, agents)
}

/// A warning when a scenario names another map than the one given (compared by file
/// name, as MovingAI writes bare names): agents placed on the wrong map still parse
/// when the sizes match, and would silently give wrong results.
pub fn scen_map_mismatch(entries: &[ScenEntry], map_path: &Path) -> Option<String> {
    let given = map_path.file_name()?.to_string_lossy().into_owned();
    let bad = entries.iter().find(|e| {
        let named = e.map.rsplit(['/', '\\']).next().unwrap_or(&e.map);
        named != given
    })?;
    Some(format!(
        "the scenario names map '{}' but the map given is '{given}'",
        bad.map
    ))
}

/// The grid as a MovingAI `.map` file (`@` blocked, `.` free).
pub fn write_map(grid: &Grid) -> String {
    format!(
        "type octile\nheight {}\nwidth {}\nmap\n{}",
        grid.height,
        grid.width,
        grid.to_ascii()
    )
}

/// Agents as a MovingAI `.scen` file for the map saved as `map_file` (a bare file name,
/// as MovingAI writes it): bucket = agent index / 10, x = column, y = row.
///
/// The optimal length column holds the 4-connected BFS distance, not MovingAI's
/// 8-connected octile length: our maps are 4-connected, so that is the number a
/// planner solving these instances should be compared with. An unreachable goal is
/// written as -1.
///
/// Panics when `starts` and `goals` differ in length or `map_file` holds a tab or
/// newline (programming errors: the file could not be read back).
pub fn write_scen(map_file: &str, grid: &Grid, starts: &[Cell], goals: &[Cell]) -> String {
    assert_eq!(starts.len(), goals.len(), "write_scen: one goal per start");
    assert!(
        !map_file.contains(['\t', '\n', '\r']),
        "write_scen: map file name {map_file:?} would break the tab-separated rows"
    );
    let mut out = String::from("version 1\n");
    for (i, (&s, &g)) in starts.iter().zip(goals).enumerate() {
        let (sr, sc) = grid.row_col(s);
        let (gr, gc) = grid.row_col(g);
        let d = bfs(grid, g)[s as usize];
        let length = if d == NONE { -1 } else { d as i64 };
        out.push_str(&format!(
            "{}\t{map_file}\t{}\t{}\t{sc}\t{sr}\t{gc}\t{gr}\t{length}\n",
            i / 10,
            grid.width,
            grid.height
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::parse_ascii;

    const MAP: &str = "type octile\nheight 3\nwidth 4\nmap\n.@..\n..T.\nG...\n";

    fn err_text<T: std::fmt::Debug>(r: Result<T>) -> String {
        r.expect_err("expected an error").to_string()
    }

    fn assert_err<T: std::fmt::Debug>(r: Result<T>, file_line: &str, what: &str) {
        let e = err_text(r);
        assert!(e.contains(file_line), "{e:?} should contain {file_line:?}");
        assert!(e.contains(what), "{e:?} should contain {what:?}");
    }

    #[test]
    fn huge_headers_are_parse_errors_not_aborts() {
        let head = |h: &str, w: &str| format!("type octile\nheight {h}\nwidth {w}\nmap\n....\n");
        assert_err(parse_map(&head("4294967295", "4"), "m"), "m:3", "too large");
        assert_err(parse_map(&head("1000000", "4"), "m"), "m:2", "too few rows");
        // The count is of the lines the file holds: the one row, with or without its
        // final newline.
        for text in [head("1000000", "4"), head("9", "4").trim_end().to_string()] {
            assert_err(
                parse_map(&text, "m"),
                "m:2",
                "only 1 line follows the header",
            );
        }
        let two = "type octile\nheight 5\nwidth 1\nmap\n.\n.\n";
        assert_err(parse_map(two, "m"), "m:2", "only 2 lines follow the header");
        assert_err(
            parse_map(&head("1", "1000000"), "m"),
            "m:5",
            "expected width 1000000",
        );
        assert_err(
            parse_map(&head("1000000", "1000000"), "m"),
            "m:3",
            "too large",
        );
        let max = usize::MAX.to_string();
        assert_err(parse_map(&head(&max, &max), "m"), "m:3", "too large");
    }

    #[test]
    fn bom_and_invalid_utf8_are_parse_errors() {
        assert_err(
            parse_map(&format!("\u{feff}{MAP}"), "m"),
            "m:1",
            "byte-order mark",
        );
        assert_err(
            crate::grid::parse_ascii("\u{feff}..\n", "a"),
            "a:1",
            "byte-order mark",
        );
        let g = parse_map(MAP, "m").unwrap();
        assert_err(
            parse_scen("\u{feff}version 1\n", "s", &g, None),
            "s:1",
            "byte-order mark",
        );
        let dir = std::env::temp_dir().join(format!("dpcn-utf8-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.map");
        std::fs::write(&p, b"type octile\nheight 1\nwidth 2\nmap\n.\xff\n").unwrap();
        assert_err(read_map(&p), ":5", "not valid UTF-8");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn scen_naming_another_map_is_reported() {
        let g = parse_map(MAP, "m").unwrap();
        let scen = "version 1\n0\tmaps/a.map\t4\t3\t0\t0\t2\t0\t2\n";
        let entries = parse_scen(scen, "s", &g, None).unwrap();
        assert_eq!(scen_map_mismatch(&entries, Path::new("/x/a.map")), None);
        let w = scen_map_mismatch(&entries, Path::new("/x/b.map")).unwrap();
        assert!(w.contains("'maps/a.map'") && w.contains("'b.map'"), "{w}");
    }

    #[test]
    fn map_good() {
        let g = parse_map(MAP, "m.map").unwrap();
        assert_eq!((g.height, g.width), (3, 4));
        assert!(g.blocked[g.cell(0, 1) as usize]);
        assert!(g.blocked[g.cell(1, 2) as usize]);
        assert!(!g.blocked[g.cell(2, 0) as usize]);
        assert_eq!(g.free_cells(), 10);
        // CRLF and trailing blank lines
        let crlf = MAP.replace('\n', "\r\n") + "\r\n\n";
        assert_eq!(parse_map(&crlf, "m.map").unwrap(), g);
    }

    #[test]
    fn map_errors() {
        let m = |s: &str| parse_map(s, "m.map");
        assert_err(m("typo octile\n"), "m.map:1", "expected 'type octile'");
        assert_err(m(""), "m.map:1", "expected 'type octile'");
        assert_err(
            m("type octile\nwidth 4\n"),
            "m.map:2",
            "expected 'height N'",
        );
        assert_err(
            m("type octile\nheight x3\nwidth 4\nmap\n"),
            "m.map:2",
            "height: expected a positive integer",
        );
        assert_err(
            m("type octile\nheight 3\nwidth 4.5\nmap\n"),
            "m.map:3",
            "width: expected a positive integer",
        );
        assert_err(
            m("type octile\nheight 3\nwidth 4\nmaps\n"),
            "m.map:4",
            "expected 'map'",
        );
        assert_err(
            m(&MAP.replace("..T.", "..T")),
            "m.map:6",
            "3 characters, expected width 4",
        );
        assert_err(
            m(&MAP.replace("..T.", "..T.?")),
            "m.map:6",
            "5 characters, expected width 4",
        );
        assert_err(
            m(&MAP.replace("..T.", "..x.")),
            "m.map:6",
            "'x' at column 3",
        );
        assert_err(
            m("type octile\nheight 3\nwidth 4\nmap\n....\n....\n\n"),
            "m.map:7",
            "too few rows",
        );
        assert_err(m(&format!("{MAP}....\n")), "m.map:8", "too many rows");
        // a blank line inside the map is a short row, not skipped
        assert_err(
            m("type octile\nheight 2\nwidth 2\nmap\n\n..\n"),
            "m.map:5",
            "0 characters",
        );
    }

    fn scen_grid() -> Grid {
        parse_map(MAP, "m.map").unwrap()
    }

    // (x, y): start (0,0) goal (3,2); start (2,0) goal (0,2)
    const SCEN: &str =
        "version 1\n0\tm.map\t4\t3\t0\t0\t3\t2\t5.5\n0\tm.map\t4\t3\t2\t0\t0\t2\t4\n\n";

    #[test]
    fn scen_good() {
        let g = scen_grid();
        let e = parse_scen(SCEN, "s.scen", &g, None).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e[0].start, g.cell(0, 0));
        assert_eq!(e[0].goal, g.cell(2, 3));
        assert_eq!(e[0].optimal_length, 5.5);
        assert_eq!(e[1].start, g.cell(0, 2));
        assert_eq!(e[1].map, "m.map");
        let one = parse_scen(SCEN, "s.scen", &g, Some(1)).unwrap();
        assert_eq!(one, e[..1]);
        let v10 = SCEN.replace("version 1\n", "version 1.0\r\n");
        assert_eq!(parse_scen(&v10, "s.scen", &g, None).unwrap(), e);
    }

    #[test]
    fn scen_errors() {
        let g = scen_grid();
        let row2 = "0\tm.map\t4\t3\t2\t0\t0\t2\t4";
        let with = |r: &str| SCEN.replace(row2, r);
        let s = |t: &str| parse_scen(t, "s.scen", &g, None);
        assert_err(s("version 2\n"), "s.scen:1", "expected 'version 1'");
        assert_err(s("version 1\n\n"), "s.scen:2", "no rows");
        assert_err(s(&with("0\tm.map\t4\t3\t2\t0\t0\t2")), "s.scen:3", "got 8");
        assert_err(
            s(&with("0\tm.map\t4\t3\ta\t0\t0\t2\t4")),
            "s.scen:3",
            "start x: expected an integer, got 'a'",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t2\t0\t0\t2y\t4")),
            "s.scen:3",
            "goal y: expected an integer",
        );
        assert_err(
            s(&with("b\tm.map\t4\t3\t2\t0\t0\t2\t4")),
            "s.scen:3",
            "bucket: expected",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t2\t0\t0\t2\tnan")),
            "s.scen:3",
            "optimal length: expected a number",
        );
        assert_err(
            s(&with("0\tm.map\t5\t3\t2\t0\t0\t2\t4")),
            "s.scen:3",
            "map width: 5 does not match",
        );
        assert_err(
            s(&with("0\tm.map\t4\t4\t2\t0\t0\t2\t4")),
            "s.scen:3",
            "map height: 4 does not match",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t4\t0\t0\t2\t4")),
            "s.scen:3",
            "start (x=4, y=0) is outside the map",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t2\t0\t0\t-1\t4")),
            "s.scen:3",
            "goal (x=0, y=-1) is outside the map",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t1\t0\t0\t2\t4")),
            "s.scen:3",
            "start (x=1, y=0) is on an obstacle",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t2\t0\t2\t1\t4")),
            "s.scen:3",
            "goal (x=2, y=1) is on an obstacle",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t0\t0\t0\t2\t4")),
            "s.scen:3",
            "duplicate start, same as the agent on line 2",
        );
        assert_err(
            s(&with("0\tm.map\t4\t3\t2\t0\t3\t2\t4")),
            "s.scen:3",
            "duplicate goal, same as the agent on line 2",
        );
        // a blank line inside the rows is a bad row, not skipped
        let gap = SCEN.replace("5.5\n", "5.5\n\n");
        assert_err(s(&gap), "s.scen:3", "got 1");
        assert_err(
            parse_scen(SCEN, "s.scen", &g, Some(3)),
            "s.scen:4",
            "asked for 3 agents but the file has only 2 scenario rows",
        );
        assert!(parse_scen(SCEN, "s.scen", &g, Some(0)).is_err());
        // rows past the ones taken are not checked
        let bad3 = format!("{}\nx\n", SCEN.trim_end());
        assert_eq!(parse_scen(&bad3, "s.scen", &g, Some(2)).unwrap().len(), 2);
        assert_err(s(&bad3), "s.scen:4", "got 1");
    }

    #[test]
    fn write_round_trip() {
        let g = parse_ascii("..@...\n.@@.@.\n......\n@.....\n", "a").unwrap();
        let text = write_map(&g);
        assert!(text.starts_with("type octile\nheight 4\nwidth 6\nmap\n..@...\n"));
        let back = parse_map(&text, "w.map").unwrap();
        assert_eq!(back, g);

        let starts = [g.cell(0, 0), g.cell(3, 5), g.cell(0, 3)];
        let goals = [g.cell(2, 0), g.cell(0, 0), g.cell(1, 3)];
        let scen = write_scen("w.map", &g, &starts, &goals);
        assert!(scen.starts_with("version 1\n0\tw.map\t6\t4\t0\t0\t0\t2\t2\n"));
        let e = parse_scen(&scen, "w.scen", &back, None).unwrap();
        assert_eq!(e.iter().map(|x| x.start).collect::<Vec<_>>(), starts);
        assert_eq!(e.iter().map(|x| x.goal).collect::<Vec<_>>(), goals);
        // (0,3) -> (1,3): direct step down
        assert_eq!(e[2].optimal_length, 1.0);
        assert_eq!(e[1].optimal_length, 8.0);
        assert_eq!(write_scen("w.map", &back, &starts, &goals), scen);
    }

    #[test]
    fn write_scen_buckets_and_unreachable() {
        let g = parse_ascii(".@.\n", "a").unwrap();
        let scen = write_scen("u.map", &g, &[g.cell(0, 0)], &[g.cell(0, 2)]);
        assert!(scen.ends_with("\t-1\n"), "{scen}");
        let g = Grid::new(4, 4).unwrap();
        let starts: Vec<Cell> = (0..12).collect();
        let goals: Vec<Cell> = (0..12).rev().collect();
        let scen = write_scen("b.map", &g, &starts, &goals);
        let e = parse_scen(&scen, "b.scen", &g, None).unwrap();
        assert_eq!(e[9].bucket, 0);
        assert_eq!(e[10].bucket, 1);
    }
}
