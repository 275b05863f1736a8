//! One distance field computed on demand: the lazy mode of `dist::DistTable`, for
//! instances whose dense fields (a u32 and a byte per cell for every goal) do not fit
//! the memory budget, such as 10,000 agents on a 2.2M-cell map.
//!
//! The field is a resumable reverse A* (Silver 2005, "Cooperative Pathfinding": RRA*):
//! a search from the goal towards the agent's start, with the Manhattan distance to
//! the start as its heuristic. A query for a cell runs the search only until that cell
//! is closed, and keeps the open list, so the next query goes on where this one
//! stopped. The heuristic is consistent (4-connected unit moves), so a closed cell's
//! distance is exact; so is that of an open cell whose f is at most the open list's
//! least f (any shorter path would leave the closed set through an open cell of
//! smaller f), which answers most of the queries around a shortest path at once.
//!
//! Manhattan distance alone is weak on maps with much terrain (iron_harvest: about
//! 149,000 cells closed per agent to reach its start), and a neighbour of the start
//! that lies off every shortest path cannot be closed before the whole band of cells
//! on shortest paths is. Two things fix both: the heuristic is the larger of the
//! Manhattan distance and the ALT bound of a few landmarks (Goldberg and Harrelson
//! 2005, "Computing the shortest path: A* search meets graph theory": |d(L, x) -
//! d(L, start)| for a landmark L, from one BFS per landmark shared by every field),
//! and an open cell whose tentative distance equals a lower bound on its distance (the
//! same ALT bound towards the goal, rounded up to the grid's parity: on a 4-connected
//! grid d(x) has the parity of the Manhattan distance) is exact at once, so the
//! neighbour one step farther from the goal needs no search.
//!
//! Storage grows with what was searched: 4 x 4 blocks of cells (a u32 each) allocated
//! on first touch, found through a hash map from block to slot. On iron_harvest a
//! field holds about 22 bytes per closed cell (the open list and partly used blocks
//! beside the closed cells' 4).

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use crate::grid::{Cell, NONE};

/// Landmarks of the ALT bounds: 16 u16 per cell (32 bytes, one cache line per cell;
/// on iron_harvest 16 close about 17,000 cells per agent to reach its start, 8 twice
/// as many, none 149,000).
pub const LANDMARKS: usize = 16;
/// A landmark distance not known: another component, or 65,535 moves or more.
pub const FAR: u16 = u16::MAX;

/// The ALT bound |d(L, cell) - d(L, other)| over the landmarks both know (0: none).
#[inline]
fn alt(lm: &[u16], cell: Cell, other: &[u16; LANDMARKS]) -> u32 {
    let Some(row) = lm.get(cell as usize * LANDMARKS..(cell as usize + 1) * LANDMARKS) else {
        return 0;
    };
    let mut best = 0;
    for k in 0..LANDMARKS {
        let (a, b) = (row[k], other[k]);
        if a != FAR && b != FAR {
            best = best.max(a.abs_diff(b));
        }
    }
    best as u32
}

fn landmarks_of(lm: &[u16], cell: Cell) -> [u16; LANDMARKS] {
    let mut v = [FAR; LANDMARKS];
    if let Some(row) = lm.get(cell as usize * LANDMARKS..(cell as usize + 1) * LANDMARKS) {
        v.copy_from_slice(row);
    }
    v
}

/// Cells per side of a block (a power of two): 4 x 4 u32 are 64 bytes, one cache line
/// (8 x 8 blocks held 2% more on iron_harvest: searches there follow thin corridors).
const SIDE_SHIFT: u32 = 2;
const SIDE_MASK: u32 = (1 << SIDE_SHIFT) - 1;
const BLOCK: usize = 1 << (2 * SIDE_SHIFT);
/// Set in a stored distance once the cell is closed (exact). Distances stay below 2^26
/// (`limits::MAX_CELLS`), far from this bit.
const CLOSED: u32 = 1 << 31;

/// Block ids are small distinct integers: one multiply spreads them over the table's
/// buckets (low bits) and its tag bits (high bits) alike.
#[derive(Default, Clone, Copy)]
pub struct BlockHasher(u64);

impl Hasher for BlockHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0.rotate_left(8) ^ b as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        }
    }
    fn write_u32(&mut self, x: u32) {
        self.0 = (x as u64 ^ self.0).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }
}

/// The map as the searches see it: its width, the blocks per row, and every cell's
/// free neighbours (`dist::neighbour_table_into`, shared with the dense mode) and the landmark
/// distances (`dist::landmark_table`).
#[derive(Debug, Clone, Copy)]
pub struct Geometry<'a> {
    pub width: u32,
    pub block_cols: u32,
    pub nb: &'a [[Cell; 4]],
    pub blocked: &'a [bool],
    /// `landmark_table` (empty: Manhattan bounds only).
    pub lm: &'a [u16],
}

impl<'a> Geometry<'a> {
    pub fn new(
        width: usize,
        nb: &'a [[Cell; 4]],
        blocked: &'a [bool],
        lm: &'a [u16],
    ) -> Geometry<'a> {
        let width = width as u32;
        Geometry {
            width,
            block_cols: width.div_ceil(1 << SIDE_SHIFT),
            nb,
            blocked,
            lm,
        }
    }

    #[inline]
    fn row_col(&self, cell: Cell) -> (u32, u32) {
        (cell / self.width, cell % self.width)
    }

    /// (block id, offset inside the block) of `cell`.
    #[inline]
    fn block_of(&self, cell: Cell) -> (u32, usize) {
        let (r, c) = self.row_col(cell);
        let block = (r >> SIDE_SHIFT) * self.block_cols + (c >> SIDE_SHIFT);
        (
            block,
            (((r & SIDE_MASK) << SIDE_SHIFT) | (c & SIDE_MASK)) as usize,
        )
    }
}

/// The resumable search of one goal (see the module comment).
#[derive(Debug, Clone)]
pub struct LazyField {
    /// (row, col) the heuristic points at: the start of the first agent with this goal.
    target: (u32, u32),
    goal: (u32, u32),
    lm_target: [u16; LANDMARKS],
    lm_goal: [u16; LANDMARKS],
    /// (f, h, cell), least f first and, among equal f, least h (deepest) first, so the
    /// search dives towards the target instead of widening along a band of equal f.
    open: BinaryHeap<Reverse<(u32, u32, Cell)>>,
    blocks: HashMap<u32, u32, BuildHasherDefault<BlockHasher>>,
    /// `BLOCK` entries per slot: NONE unseen, else g, with `CLOSED` once exact.
    store: Vec<u32>,
    /// The last block looked up and its slot: queries come in neighbourhoods.
    last: (u32, u32),
    expanded: u64,
}

impl LazyField {
    /// The search of `goal` (a free cell, or NONE everywhere), its heuristic aimed at
    /// `target`.
    pub fn new(geo: &Geometry, goal: Cell, target: Cell) -> LazyField {
        let mut f = LazyField {
            target: geo.row_col(target),
            goal: geo.row_col(goal),
            lm_target: landmarks_of(geo.lm, target),
            lm_goal: landmarks_of(geo.lm, goal),
            open: BinaryHeap::new(),
            blocks: HashMap::default(),
            store: Vec::new(),
            last: (NONE, NONE),
            expanded: 0,
        };
        if !geo.blocked[goal as usize] {
            let i = f.index_mut(geo, goal);
            f.store[i] = 0;
            let h = f.h(geo, goal);
            f.open.push(Reverse((h, h, goal)));
        }
        f
    }

    /// The consistent heuristic towards the target: Manhattan or ALT, the larger.
    #[inline]
    fn h(&self, geo: &Geometry, cell: Cell) -> u32 {
        let (r, c) = geo.row_col(cell);
        let m = r.abs_diff(self.target.0) + c.abs_diff(self.target.1);
        m.max(alt(geo.lm, cell, &self.lm_target))
    }

    /// A lower bound on the distance from `cell` to the goal, of the grid's parity.
    #[inline]
    fn lower_bound(&self, geo: &Geometry, cell: Cell) -> u32 {
        let (r, c) = geo.row_col(cell);
        let m = r.abs_diff(self.goal.0) + c.abs_diff(self.goal.1);
        let b = m.max(alt(geo.lm, cell, &self.lm_goal));
        b + ((b ^ m) & 1)
    }

    /// The store index of `cell`, allocating its block on first touch.
    #[inline]
    fn index_mut(&mut self, geo: &Geometry, cell: Cell) -> usize {
        let (block, off) = geo.block_of(cell);
        if self.last.0 == block {
            return self.last.1 as usize * BLOCK + off;
        }
        let next = (self.store.len() / BLOCK) as u32;
        let slot = *self.blocks.entry(block).or_insert(next);
        if slot == next {
            self.store.resize(self.store.len() + BLOCK, NONE);
        }
        self.last = (block, slot);
        slot as usize * BLOCK + off
    }

    /// Close `cell` at distance `g` and relax its neighbours.
    fn close(&mut self, geo: &Geometry, cell: Cell, g: u32) {
        let i = self.index_mut(geo, cell);
        self.store[i] = g | CLOSED;
        self.expanded += 1;
        for n in geo.nb[cell as usize] {
            if n == NONE {
                continue;
            }
            let i = self.index_mut(geo, n);
            let e = self.store[i];
            // open entries hold g without CLOSED; NONE (unseen) is larger than any g
            if e == NONE || (e & CLOSED == 0 && g + 1 < e) {
                self.store[i] = g + 1;
                let h = self.h(geo, n);
                self.open.push(Reverse((g + 1 + h, h, n)));
            }
        }
    }

    /// The exact distance from `cell` to the goal; NONE when blocked or unreachable (an
    /// unreachable free cell exhausts the search once; later queries answer at once).
    pub fn dist(&mut self, geo: &Geometry, cell: Cell) -> u32 {
        if geo.blocked[cell as usize] {
            return NONE;
        }
        let i = self.index_mut(geo, cell);
        let e = self.store[i];
        if e != NONE && e & CLOSED != 0 {
            return e & !CLOSED;
        }
        let (h, lb) = (self.h(geo, cell), self.lower_bound(geo, cell));
        loop {
            let i = self.index_mut(geo, cell);
            let g = self.store[i];
            // open at its lower bound: exact (see the module comment)
            if g != NONE && g <= lb {
                self.close(geo, cell, g);
                return g;
            }
            let Some(&Reverse((fmin, _, top))) = self.open.peek() else {
                return NONE;
            };
            // open with f at most the least open f: exact (see the module comment)
            if g != NONE && g + h <= fmin {
                self.close(geo, cell, g);
                return g;
            }
            self.open.pop();
            let j = self.index_mut(geo, top);
            let e = self.store[j];
            if e & CLOSED != 0 {
                continue; // a stale entry of a cell closed through a shorter path
            }
            self.close(geo, top, e);
            if top == cell {
                return e;
            }
        }
    }

    /// Cells closed so far.
    pub fn expanded(&self) -> u64 {
        self.expanded
    }

    /// Bytes held: the blocks, their index and the open list.
    pub fn bytes(&self) -> usize {
        self.store.capacity() * 4
            + self.blocks.capacity() * (8 + 1)
            + self.open.capacity() * std::mem::size_of::<Reverse<(u32, u32, Cell)>>()
            + std::mem::size_of::<Self>()
    }
}
