//! The static map: a 4-connected grid of free and blocked cells, and ASCII maps.
//! Convention (docs/design.md, conventions): cells are (row, col), row 0 at the top; a cell is also
//! addressed by its flat index `row * width + col` (type `Cell`).
//!
//! Map characters (ASCII maps and MovingAI `.map` rows alike):
//!
//! | char | meaning |
//! | --- | --- |
//! | `.` `G` | passable |
//! | `@` `O` | out of bounds (blocked) |
//! | `T` | tree (blocked) |
//! | `S` `W` | swamp, water (blocked: our agents only walk on plain ground) |
//!
//! Anything else is a parse error naming the file, the 1-based line and column.

use crate::error::{Error, Result};

/// Flat cell index, `row * width + col`.
pub type Cell = u32;

/// Sentinel for "no cell" / "no agent" in u32 arrays.
pub const NONE: u32 = u32::MAX;

/// The five primitive actions (docs/design.md, conventions): 0 stay, 1 up (row-1), 2 down (row+1),
/// 3 left (col-1), 4 right (col+1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Action {
    Stay = 0,
    Up = 1,
    Down = 2,
    Left = 3,
    Right = 4,
}

pub const NUM_ACTIONS: usize = 5;

/// Row and column offset of each action, indexed by `Action as usize`.
pub const ACTION_DELTA: [(i32, i32); NUM_ACTIONS] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

impl Action {
    pub const ALL: [Action; NUM_ACTIONS] = [
        Action::Stay,
        Action::Up,
        Action::Down,
        Action::Left,
        Action::Right,
    ];

    pub fn from_index(i: usize) -> Option<Action> {
        Action::ALL.get(i).copied()
    }
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grid {
    pub height: usize,
    pub width: usize,
    /// `blocked[cell]` is true for obstacles.
    pub blocked: Vec<bool>,
}

impl Grid {
    /// An all-free grid.
    pub fn new(height: usize, width: usize) -> Result<Grid> {
        if height == 0 || width == 0 {
            return Err(Error::config(
                "map size",
                format!("{height}x{width}"),
                "height and width must be at least 1",
            ));
        }
        let limit = crate::limits::MAX_CELLS;
        if crate::limits::cells_within(height, width, limit).is_none() {
            return Err(Error::config(
                "map size",
                format!("{height}x{width}"),
                format!("too many cells: at most {limit} are supported"),
            ));
        }
        Ok(Grid {
            height,
            width,
            blocked: vec![false; height * width],
        })
    }

    pub fn cells(&self) -> usize {
        self.height * self.width
    }

    pub fn cell(&self, row: usize, col: usize) -> Cell {
        (row * self.width + col) as Cell
    }

    pub fn row_col(&self, cell: Cell) -> (usize, usize) {
        // 32-bit division: several times cheaper than 64-bit on x86, and cells fit u32.
        let w = self.width as u32;
        ((cell / w) as usize, (cell % w) as usize)
    }

    /// True for a cell inside the map that is not an obstacle.
    pub fn is_free_rc(&self, row: i32, col: i32) -> bool {
        row >= 0
            && col >= 0
            && (row as usize) < self.height
            && (col as usize) < self.width
            && !self.blocked[row as usize * self.width + col as usize]
    }

    pub fn is_free(&self, cell: Cell) -> bool {
        !self.blocked[cell as usize]
    }

    /// The cell reached by `action` from `cell`, or None when it leaves the map or
    /// enters an obstacle. `Stay` always returns `cell`.
    pub fn step(&self, cell: Cell, action: usize) -> Option<Cell> {
        let (r, c) = self.row_col(cell);
        let (dr, dc) = ACTION_DELTA[action];
        let (nr, nc) = (r as i32 + dr, c as i32 + dc);
        if self.is_free_rc(nr, nc) {
            Some((nr as usize * self.width + nc as usize) as Cell)
        } else {
            None
        }
    }

    pub fn free_cells(&self) -> usize {
        self.blocked.iter().filter(|&&b| !b).count()
    }

    /// Fraction of cells that are obstacles.
    pub fn density(&self) -> f64 {
        (self.cells() - self.free_cells()) as f64 / self.cells() as f64
    }

    /// Parse rows of `.` (free) and `@` (blocked); the full character table is in the
    /// module comment. Rows are separated by newlines; blank lines are ignored.
    pub fn from_ascii(text: &str) -> Result<Grid> {
        parse_ascii(text, "<string>")
    }

    /// The map as rows of `.` and `@`.
    pub fn to_ascii(&self) -> String {
        let mut s = String::with_capacity((self.width + 1) * self.height);
        for r in 0..self.height {
            for c in 0..self.width {
                s.push(if self.blocked[r * self.width + c] {
                    '@'
                } else {
                    '.'
                });
            }
            s.push('\n');
        }
        s
    }
}

/// Which characters of a map file are free: MovingAI's benchmark maps, or the League of
/// Robot Runners' (whose `E` endpoints and `S` shelf-side cells are where robots go, where
/// MovingAI's `S` is swamp).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MapChars {
    #[default]
    MovingAi,
    Lorr,
}

impl MapChars {
    /// Passable (`Some(false)` = not blocked), blocked (`Some(true)`) or unknown (`None`).
    fn blocked(self, ch: char) -> Option<bool> {
        match (self, ch) {
            (_, '.') | (MapChars::MovingAi, 'G') | (MapChars::Lorr, 'E' | 'S') => Some(false),
            (MapChars::MovingAi, '@' | 'O' | 'T' | 'S' | 'W') | (MapChars::Lorr, '@' | 'T') => {
                Some(true)
            }
            _ => None,
        }
    }

    fn expected(self) -> &'static str {
        match self {
            MapChars::MovingAi => ". G @ O T S W",
            MapChars::Lorr => ". E S @ T",
        }
    }
}

/// Append one map row to `blocked`, failing on the first unknown character.
pub(crate) fn push_row(
    row: &str,
    chars: MapChars,
    file: &str,
    line: usize,
    blocked: &mut Vec<bool>,
) -> Result<()> {
    for (col, ch) in row.chars().enumerate() {
        match chars.blocked(ch) {
            Some(b) => blocked.push(b),
            None => {
                return Err(Error::parse(
                    file,
                    line,
                    format!(
                        "unknown map character {ch:?} at column {} (expected one of {})",
                        col + 1,
                        chars.expected()
                    ),
                ))
            }
        }
    }
    Ok(())
}

/// Lines with their 1-based numbers; `\r` before `\n` is dropped so Windows files read
/// the same as Unix ones.
pub(crate) fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n')
        .enumerate()
        .map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
}

/// Refuse a leading UTF-8 byte-order mark with a plain message (it would otherwise show
/// up as an invisible character in "expected 'type octile'").
pub(crate) fn check_no_bom(text: &str, file: &str) -> Result<()> {
    if text.starts_with('\u{feff}') {
        return Err(Error::parse(
            file,
            1,
            "the file starts with a UTF-8 byte-order mark (BOM); save it as plain UTF-8 without one",
        ));
    }
    Ok(())
}

pub(crate) fn is_blank(line: &str) -> bool {
    line.trim().is_empty()
}

/// Build the grid, turning an impossible size into a parse error at `line`.
pub(crate) fn make_grid(
    height: usize,
    width: usize,
    blocked: Vec<bool>,
    file: &str,
    line: usize,
) -> Result<Grid> {
    let mut grid = Grid::new(height, width).map_err(|e| Error::parse(file, line, e.to_string()))?;
    grid.blocked = blocked;
    Ok(grid)
}

/// Rows of map characters (table in the module comment); blank lines are ignored and
/// every row must have the same length.
pub fn parse_ascii(text: &str, file: &str) -> Result<Grid> {
    check_no_bom(text, file)?;
    let mut width: Option<(usize, usize)> = None; // (width, line it was set by)
    let mut height = 0;
    let mut blocked = Vec::new();
    let mut last_line = 1;
    for (line, row) in numbered_lines(text) {
        if is_blank(row) {
            continue;
        }
        let row = row.trim_end();
        let len = row.chars().count();
        match width {
            None => width = Some((len, line)),
            Some((w, first)) if w != len => {
                return Err(Error::parse(
                    file,
                    line,
                    format!("row has {len} characters but the first row (line {first}) has {w}"),
                ))
            }
            Some(_) => {}
        }
        push_row(row, MapChars::MovingAi, file, line, &mut blocked)?;
        height += 1;
        last_line = line;
    }
    let Some((width, _)) = width else {
        return Err(Error::parse(file, 1, "no map rows"));
    };
    make_grid(height, width, blocked, file, last_line)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_err<T: std::fmt::Debug>(r: Result<T>, file_line: &str, what: &str) {
        let e = r.expect_err("expected an error").to_string();
        assert!(e.contains(file_line), "{e:?} should contain {file_line:?}");
        assert!(e.contains(what), "{e:?} should contain {what:?}");
    }

    #[test]
    fn ascii_good_and_character_table() {
        let g = parse_ascii("\n.G@\r\nOTS\n\nW..\n\n", "a.txt").unwrap();
        assert_eq!((g.height, g.width), (3, 3));
        let expect = [false, false, true, true, true, true, true, false, false];
        assert_eq!(g.blocked, expect);
        assert_eq!(Grid::from_ascii("..\n.@\n").unwrap().free_cells(), 3);
    }

    #[test]
    fn ascii_errors() {
        assert_err(parse_ascii("...\n..\n", "a.txt"), "a.txt:2", "2 characters");
        assert_err(parse_ascii("...\n..\n", "a.txt"), "a.txt:2", "has 3");
        assert_err(
            parse_ascii("...\n\n.x.\n", "a.txt"),
            "a.txt:3",
            "unknown map character 'x' at column 2",
        );
        assert_err(parse_ascii("\n\n", "a.txt"), "a.txt:1", "no map rows");
    }

    #[test]
    fn step_respects_edges_and_obstacles() {
        let g = Grid::from_ascii("..\n.@\n").unwrap();
        let c00 = g.cell(0, 0);
        assert_eq!(g.step(c00, Action::Stay as usize), Some(c00));
        assert_eq!(g.step(c00, Action::Up as usize), None);
        assert_eq!(g.step(c00, Action::Left as usize), None);
        assert_eq!(g.step(c00, Action::Right as usize), Some(g.cell(0, 1)));
        assert_eq!(g.step(g.cell(0, 1), Action::Down as usize), None);
        assert_eq!(g.free_cells(), 3);
    }
}
