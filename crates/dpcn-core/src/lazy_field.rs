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
//! Storage grows with what was searched: 4 x 4 blocks of cells (a u16 each: 15 bits of
//! distance and the closed bit; the rare distance past 32,765 moves is kept in a side
//! map) allocated on first touch, found through a hash map from block to slot. Blocks
//! and the open list (a 4-ary heap) live in fixed-size pages (`paged`), never
//! reallocated: the fields are most of a large instance's memory, and thousands of
//! growing `Vec`s left the allocator's heap a quarter larger than what was live.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap};
use std::hash::{BuildHasherDefault, Hasher};

use crate::grid::{Cell, NONE};
use crate::interrupt;
use crate::paged::{Paged, PagedHeap};

/// Landmarks of the ALT bounds: 16 u16 per cell (32 bytes, one cache line per cell;
/// on iron_harvest 16 close about 17,000 cells per agent to reach its start, 8 twice
/// as many, none 149,000).
pub const LANDMARKS: usize = 16;
/// A landmark distance not known: another component, or 65,535 moves or more.
pub const FAR: u16 = u16::MAX;

/// The ALT bound |d(L, cell) - d(L, other)| over the landmarks both know (0: none).
/// It runs for every cell a search pushes (twice: towards the goal and the target), and
/// was a third of LaCAM's search time at 2,000 agents on iron_harvest.
#[inline]
fn alt(lm: &[u16], cell: Cell, other: &[u16; LANDMARKS]) -> u32 {
    let Some(row) = lm.get(cell as usize * LANDMARKS..(cell as usize + 1) * LANDMARKS) else {
        return 0;
    };
    alt_lanes(row.try_into().expect("a landmark row"), other)
}

/// `alt` over two landmark rows, lane by lane.
#[cfg_attr(target_arch = "x86_64", allow(dead_code))]
fn alt_lanes_scalar(row: &[u16; LANDMARKS], other: &[u16; LANDMARKS]) -> u32 {
    let mut best = 0u16;
    for k in 0..LANDMARKS {
        let (a, b) = (row[k], other[k]);
        if a != FAR && b != FAR {
            best = best.max(a.abs_diff(b));
        }
    }
    best as u32
}

/// `alt_lanes_scalar` in SSE2 (every x86_64 has it): the compiler left the 16 lanes
/// scalar, about 7x slower. Unsigned 16-bit lanes: |a - b| as the two saturating
/// differences or-ed, max(x, y) as (x -sat y) + y.
#[cfg(target_arch = "x86_64")]
#[inline]
fn alt_lanes(row: &[u16; LANDMARKS], other: &[u16; LANDMARKS]) -> u32 {
    use std::arch::x86_64::*;
    const _: () = assert!(LANDMARKS == 16, "two 8-lane registers per row");
    // SAFETY: SSE2 is part of the x86_64 baseline; the loads are unaligned reads of
    // exactly the two 16-lane arrays.
    unsafe {
        let (p, q) = (
            row.as_ptr() as *const __m128i,
            other.as_ptr() as *const __m128i,
        );
        let far = _mm_set1_epi16(-1); // FAR = u16::MAX
        let lane = |a, b| {
            let d = _mm_or_si128(_mm_subs_epu16(a, b), _mm_subs_epu16(b, a));
            let unknown = _mm_or_si128(_mm_cmpeq_epi16(a, far), _mm_cmpeq_epi16(b, far));
            _mm_andnot_si128(unknown, d)
        };
        let umax = |x, y| _mm_add_epi16(_mm_subs_epu16(x, y), y);
        let m = umax(
            lane(_mm_loadu_si128(p), _mm_loadu_si128(q)),
            lane(_mm_loadu_si128(p.add(1)), _mm_loadu_si128(q.add(1))),
        );
        let m = umax(m, _mm_srli_si128::<8>(m));
        let m = umax(m, _mm_srli_si128::<4>(m));
        let m = umax(m, _mm_srli_si128::<2>(m));
        (_mm_cvtsi128_si32(m) as u32) & 0xffff
    }
}

#[cfg(not(target_arch = "x86_64"))]
#[inline]
fn alt_lanes(row: &[u16; LANDMARKS], other: &[u16; LANDMARKS]) -> u32 {
    alt_lanes_scalar(row, other)
}

fn landmarks_of(lm: &[u16], cell: Cell) -> [u16; LANDMARKS] {
    let mut v = [FAR; LANDMARKS];
    if let Some(row) = lm.get(cell as usize * LANDMARKS..(cell as usize + 1) * LANDMARKS) {
        v.copy_from_slice(row);
    }
    v
}

/// The lazy fields' heuristic as a lower bound on the distance from any cell to one
/// cell `to` (the larger of the Manhattan distance and the landmarks' ALT bound), for
/// searches beside the fields: consistent, as it changes by at most one per move.
#[derive(Debug, Clone, Copy)]
pub struct Bound<'a> {
    lm: &'a [u16],
    width: u32,
    to: (u32, u32),
    lm_to: [u16; LANDMARKS],
}

impl<'a> Bound<'a> {
    /// The bound towards `to` on a map `width` cells wide with the landmark table `lm`
    /// (`dist::landmark_table`; empty: Manhattan alone).
    pub fn new(lm: &'a [u16], width: usize, to: Cell) -> Bound<'a> {
        let width = width as u32;
        Bound {
            lm,
            width,
            to: (to / width, to % width),
            lm_to: landmarks_of(lm, to),
        }
    }

    #[inline]
    pub fn at(&self, cell: Cell) -> u32 {
        let (r, c) = (cell / self.width, cell % self.width);
        let m = r.abs_diff(self.to.0) + c.abs_diff(self.to.1);
        m.max(alt(self.lm, cell, &self.lm_to))
    }
}

/// Cells per side of a block (a power of two): 4 x 4 u16 are 32 bytes, half a cache line
/// (8 x 8 blocks held 2% more on iron_harvest: searches there follow thin corridors).
const SIDE_SHIFT: u32 = 2;
const SIDE_MASK: u32 = (1 << SIDE_SHIFT) - 1;
const BLOCK: usize = 1 << (2 * SIDE_SHIFT);
/// Set in a distance once the cell is closed (exact). Distances stay below 2^26
/// (`limits::MAX_CELLS`), far from this bit.
const CLOSED: u32 = 1 << 31;
/// A store entry never touched.
const UNSEEN: u16 = u16::MAX;
/// The closed bit of a store entry.
const CLOSED16: u16 = 1 << 15;
/// Distances from this on are kept in `LazyField::long` (the entry holds this and the
/// closed bit); below it the entry holds the distance itself. 0x7FFF is never stored,
/// so UNSEEN is not a closed long entry.
const LONG: u16 = 0x7FFE;
/// Page sizes of a field's store and open list, in entries (8 KB each): a field's spare
/// room is less than a page of each, where growing `Vec`s by an eighth left an eighth,
/// and the heap's holes besides (`paged`).
const STORE_PAGE: usize = 4096;
const OPEN_PAGE: usize = 1024;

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
    /// The open lists' keys (`Geometry::key`): bits of the cell, and of h below them.
    key_cell_bits: u32,
    key_h_bits: u32,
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
        // f = g + h is below 2 cells + rows + columns (g below the cells, h the
        // Manhattan distance or an ALT bound, itself below the cells); the bits left
        // under f and the cell go to h
        let cells = nb.len() as u64;
        let rows = cells / (width.max(1) as u64);
        let bits = |x: u64| 64 - x.leading_zeros();
        let key_cell_bits = bits(cells);
        let key_h_bits = 64 - key_cell_bits - bits(2 * cells + rows + width as u64);
        Geometry {
            width,
            block_cols: width.div_ceil(1 << SIDE_SHIFT),
            key_cell_bits,
            key_h_bits,
            nb,
            blocked,
            lm,
        }
    }

    #[inline]
    fn row_col(&self, cell: Cell) -> (u32, u32) {
        (cell / self.width, cell % self.width)
    }

    /// An open list entry as one u64 ordered as (f, h, cell): 8 bytes where the tuple
    /// took 12, as the open lists are a third of the fields' memory. h saturates at the
    /// bits left (2^19 on a map of up to 4 million cells; at least 2^8 up to
    /// `limits::MAX_CELLS`), which only changes the order among equal f beyond it.
    #[inline]
    fn key(&self, f: u32, h: u32, cell: Cell) -> u64 {
        let hmax = (1u64 << self.key_h_bits) - 1;
        ((f as u64) << (self.key_h_bits + self.key_cell_bits))
            | ((h as u64).min(hmax) << self.key_cell_bits)
            | cell as u64
    }

    /// The same map with `bits` of h in the keys, to test saturated keys on small maps.
    #[cfg(test)]
    pub fn with_key_h_bits(mut self, bits: u32) -> Geometry<'a> {
        self.key_h_bits = bits.min(self.key_h_bits);
        self
    }

    /// The saturated h of a key: the true h is this or more.
    #[inline]
    fn h_max(&self) -> u32 {
        ((1u64 << self.key_h_bits) - 1) as u32
    }

    /// (f, h or its saturated value, cell) of a key.
    #[inline]
    fn unkey(&self, key: u64) -> (u32, u32, Cell) {
        let hmax = (1u64 << self.key_h_bits) - 1;
        (
            (key >> (self.key_h_bits + self.key_cell_bits)) as u32,
            ((key >> self.key_cell_bits) & hmax) as u32,
            (key & ((1u64 << self.key_cell_bits) - 1)) as Cell,
        )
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

/// Cells a search from the asked cell to the closed ones may expand (`search_from`).
const SIDE_STEPS: u32 = 1024;
/// Cells the main search closes between two reads of the stop flag (`interrupt`): a
/// field's search can run for seconds on a large map, and a timestep of 10,000 agents
/// for minutes, which Ctrl-C must not wait for.
const INTERRUPT_EVERY: u32 = 4096;

/// The consistent heuristic from `cell` towards `target` (with its landmark row):
/// Manhattan or ALT, the larger.
#[inline]
fn h_towards(geo: &Geometry, cell: Cell, target: (u32, u32), lm_target: &[u16; LANDMARKS]) -> u32 {
    let (r, c) = geo.row_col(cell);
    let m = r.abs_diff(target.0) + c.abs_diff(target.1);
    m.max(alt(geo.lm, cell, lm_target))
}

/// Scratch of `search_from`: tentative distances from the asked cell (by cell, `seen`
/// the ones set) and its open list (f, u32::MAX - g, cell; 0 instead of u32::MAX - g:
/// the way through a closed cell, ended).
#[derive(Default)]
struct Side {
    g: Vec<u32>,
    seen: Vec<Cell>,
    open: BinaryHeap<Reverse<(u32, u32, Cell)>>,
}

thread_local! {
    static SIDE: std::cell::RefCell<Side> = std::cell::RefCell::new(Side::default());
}

/// The resumable search of one goal (see the module comment).
#[derive(Debug, Clone)]
pub struct LazyField {
    /// The cell the heuristic points at: first the start of the first agent with this
    /// goal, then the last cell asked for that the search had to go on for.
    target_cell: Cell,
    target: (u32, u32),
    goal: (u32, u32),
    lm_target: [u16; LANDMARKS],
    lm_goal: [u16; LANDMARKS],
    /// Keys (f, h, cell), least f first and, among equal f, least h (deepest) first, so
    /// the search dives towards the target instead of widening along a band of equal f.
    open: PagedHeap<OPEN_PAGE>,
    blocks: HashMap<u32, u32, BuildHasherDefault<BlockHasher>>,
    /// `BLOCK` entries per slot: UNSEEN, else g (or LONG), with `CLOSED16` once exact.
    store: Paged<u16, STORE_PAGE>,
    /// Distances of LONG entries (g, with `CLOSED` once exact), by cell.
    long: HashMap<Cell, u32, BuildHasherDefault<BlockHasher>>,
    /// The last block looked up and its slot: queries come in neighbourhoods.
    last: (u32, u32),
    expanded: u64,
}

impl LazyField {
    /// The search of `goal` (a free cell, or NONE everywhere), its heuristic aimed at
    /// `target`.
    pub fn new(geo: &Geometry, goal: Cell, target: Cell) -> LazyField {
        let mut f = LazyField {
            target_cell: target,
            target: geo.row_col(target),
            goal: geo.row_col(goal),
            lm_target: landmarks_of(geo.lm, target),
            lm_goal: landmarks_of(geo.lm, goal),
            open: PagedHeap::new(),
            blocks: HashMap::default(),
            store: Paged::new(UNSEEN),
            long: HashMap::default(),
            last: (NONE, NONE),
            expanded: 0,
        };
        if !geo.blocked[goal as usize] {
            let i = f.index_mut(geo, goal);
            f.put(i, goal, 0);
            let h = f.h(geo, goal);
            f.open.push(geo.key(h, h, goal));
        }
        f
    }

    /// The consistent heuristic towards the target: Manhattan or ALT, the larger.
    #[inline]
    fn h(&self, geo: &Geometry, cell: Cell) -> u32 {
        h_towards(geo, cell, self.target, &self.lm_target)
    }

    /// A lower bound on the distance from `cell` to the goal, for a cell not closed, of
    /// the grid's parity: the Manhattan and ALT bounds, and `fmin - h(cell)` (`fmin`
    /// the open list's least f): every cell whose f by its true distance is below
    /// `fmin` is closed already, which bounds the cells beside what the search closed
    /// far better than the landmarks do.
    #[inline]
    fn lower_bound(&self, geo: &Geometry, cell: Cell, fmin: u32) -> u32 {
        let (r, c) = geo.row_col(cell);
        let m = r.abs_diff(self.goal.0) + c.abs_diff(self.goal.1);
        let b = m
            .max(alt(geo.lm, cell, &self.lm_goal))
            .max(fmin.saturating_sub(self.h(geo, cell)));
        b + ((b ^ m) & 1)
    }

    /// The open list's least f (NONE: the search is over).
    #[inline]
    fn fmin(&self, geo: &Geometry) -> u32 {
        self.open.peek().map_or(NONE, |k| geo.unkey(k).0)
    }

    /// (f, cell) of the open list's top.
    #[inline]
    fn top(&self, geo: &Geometry) -> Option<(u32, Cell)> {
        self.open.peek().map(|k| {
            let (f, _, c) = geo.unkey(k);
            (f, c)
        })
    }

    /// Whether an open list entry (keyed with the heuristic towards `target`) is its
    /// cell's best (not closed since, nor pushed again with a smaller g); h of a
    /// saturated key is computed again.
    #[inline]
    fn is_live(
        &self,
        geo: &Geometry,
        key: u64,
        target: (u32, u32),
        lm_target: &[u16; LANDMARKS],
    ) -> bool {
        let (f, h, c) = geo.unkey(key);
        let h = if h == geo.h_max() {
            h_towards(geo, c, target, lm_target)
        } else {
            h
        };
        // every open cell's block exists; its stored value is its best g
        self.stored(geo, c) == f - h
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
            self.store.extend_fill(BLOCK);
        }
        self.last = (block, slot);
        slot as usize * BLOCK + off
    }

    /// The entry at store index `i` (of `cell`) as a distance: NONE unseen, else g,
    /// with `CLOSED` once exact.
    #[inline]
    fn get(&self, i: usize, cell: Cell) -> u32 {
        let e = self.store.get(i);
        if e == UNSEEN {
            return NONE;
        }
        if e & !CLOSED16 < LONG {
            return (e & !CLOSED16) as u32 | ((e & CLOSED16) as u32) << 16;
        }
        self.long[&cell]
    }

    /// Set the entry at store index `i` (of `cell`) to `v` (g, with `CLOSED` once exact).
    #[inline]
    fn put(&mut self, i: usize, cell: Cell, v: u32) {
        let (g, closed) = (v & !CLOSED, ((v & CLOSED) >> 16) as u16);
        if g < LONG as u32 {
            self.store.set(i, g as u16 | closed);
        } else {
            self.store.set(i, LONG | closed);
            self.long.insert(cell, v);
        }
    }

    /// Close `cell` at distance `g` and relax its neighbours.
    fn close(&mut self, geo: &Geometry, cell: Cell, g: u32) {
        let i = self.index_mut(geo, cell);
        self.put(i, cell, g | CLOSED);
        self.expanded += 1;
        for n in geo.nb[cell as usize] {
            if n == NONE {
                continue;
            }
            let i = self.index_mut(geo, n);
            let e = self.get(i, n);
            // open entries hold g without CLOSED; NONE (unseen) is larger than any g
            if e == NONE || (e & CLOSED == 0 && g + 1 < e) {
                self.put(i, n, g + 1);
                let h = self.h(geo, n);
                self.open.push(geo.key(g + 1 + h, h, n));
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
        let e = self.get(i, cell);
        if e != NONE && e & CLOSED != 0 {
            return e & !CLOSED;
        }
        let fmin = self.fmin(geo);
        if fmin == NONE {
            return NONE; // the search is over and never reached the cell
        }
        if e != NONE && e <= self.lower_bound(geo, cell, fmin) {
            self.close(geo, cell, e);
            return e;
        }
        if let Some(d) = self.search_from(geo, cell, fmin) {
            self.close(geo, cell, d);
            return d;
        }
        self.aim(geo, cell);
        let mut popped = 0u32;
        loop {
            if popped.is_multiple_of(INTERRUPT_EVERY) && interrupt::requested() {
                // A stop was asked for (Ctrl-C): the caller's result is dropped (the
                // binding raises), and the field stays exact, its search resumable.
                return NONE;
            }
            popped = popped.wrapping_add(1);
            let Some((fmin, top)) = self.top(geo) else {
                return NONE;
            };
            let i = self.index_mut(geo, cell);
            let g = self.get(i, cell);
            // open at a lower bound: exact (the heuristic now aims at the cell, so the
            // bound holds fmin itself)
            if g != NONE && g <= self.lower_bound(geo, cell, fmin) {
                self.close(geo, cell, g);
                return g;
            }
            self.open.pop();
            let j = self.index_mut(geo, top);
            let e = self.get(j, top);
            if e & CLOSED != 0 {
                continue; // a stale entry of a cell closed through a shorter path
            }
            self.close(geo, top, e);
            if top == cell {
                return e;
            }
        }
    }

    /// The distance of `cell` by a small A* from it to the closed cells (exact ones):
    /// d(cell) is the least dist(cell, c) + d(c) over closed cells c reached through
    /// cells that are not closed, and the lower bound towards the goal is a consistent
    /// heuristic for it. Most questions are about a cell a step or two beside what the
    /// search has closed (an agent pushed aside), which this answers in a few dozen
    /// steps where the main search would close a whole band of near-shortest paths.
    /// None past `SIDE_STEPS` cells (the main search answers then). Its memory is
    /// scratch shared by every field of the thread, by cell: a hash map of the cells
    /// seen was most of a later lifelong timestep on iron_harvest. (Closing the whole
    /// way found as well made the 10,000-agent LaCAM run's fields twice as large.)
    fn search_from(&self, geo: &Geometry, cell: Cell, fmin: u32) -> Option<u32> {
        SIDE.with(|side| {
            let side = &mut *side.borrow_mut();
            if side.g.len() != geo.nb.len() {
                side.g = vec![NONE; geo.nb.len()];
                side.seen.clear();
            }
            for &v in &side.seen {
                side.g[v as usize] = NONE;
            }
            side.seen.clear();
            side.open.clear();
            side.g[cell as usize] = 0;
            side.seen.push(cell);
            side.open
                .push(Reverse((self.lower_bound(geo, cell, fmin), u32::MAX, cell)));
            let mut steps = 0;
            while let Some(Reverse((f, depth, y))) = side.open.pop() {
                if depth == 0 {
                    return Some(f); // a closed cell's exact distance, plus the way there
                }
                let g = u32::MAX - depth;
                if side.g[y as usize] < g {
                    continue;
                }
                steps += 1;
                if steps > SIDE_STEPS {
                    return None;
                }
                for n in geo.nb[y as usize] {
                    if n == NONE {
                        continue;
                    }
                    let e = self.stored(geo, n);
                    if e != NONE && e & CLOSED != 0 {
                        // the way ends here: popped before any entry of the same f
                        side.open.push(Reverse((g + 1 + (e & !CLOSED), 0, y)));
                        continue;
                    }
                    if g + 1 < side.g[n as usize] {
                        if side.g[n as usize] == NONE {
                            side.seen.push(n);
                        }
                        side.g[n as usize] = g + 1;
                        let f = g + 1 + self.lower_bound(geo, n, fmin);
                        side.open.push(Reverse((f, u32::MAX - (g + 1), n)));
                    }
                }
            }
            None
        })
    }

    /// Answer the cell the search first aims at (an agent's start), then `compact`.
    pub fn warm(&mut self, geo: &Geometry) {
        self.dist(geo, self.target_cell);
        self.compact(geo);
    }

    /// Go on through the band of cells whose f is at most the target's distance (every
    /// shortest path from the goal to the target, and the cells the heuristic cannot
    /// tell from them) while the field has closed fewer than `limit` cells; true once
    /// the band is closed. An agent walking its path asks about the cells beside it:
    /// inside the band each is closed or exact at a lower bound, where outside it each
    /// costs a small search (`search_from`, a few hundred cells on iron_harvest). On a
    /// grid f has the target's parity, so the band ends where f first exceeds the
    /// distance. Closed cells stay exact, so the answers do not change, only their cost.
    pub fn grow_band(&mut self, geo: &Geometry, limit: u64) -> bool {
        let d = self.stored(geo, self.target_cell);
        if d == NONE || d & CLOSED == 0 {
            return true; // unreachable, or not asked yet: no band to close
        }
        let d = d & !CLOSED;
        let mut popped = 0u32;
        while let Some((f, top)) = self.top(geo) {
            if f > d {
                return true;
            }
            if self.expanded >= limit
                || (popped.is_multiple_of(INTERRUPT_EVERY) && interrupt::requested())
            {
                return false;
            }
            popped = popped.wrapping_add(1);
            self.open.pop();
            let j = self.index_mut(geo, top);
            let e = self.get(j, top);
            if e & CLOSED == 0 {
                self.close(geo, top, e);
            }
        }
        true
    }

    /// Drop the open list's stale entries (cells closed since, or pushed again with a
    /// smaller g) and the pages they leave empty: after a long search they were more
    /// than half of a field's memory.
    pub fn compact(&mut self, geo: &Geometry) {
        let mut open = std::mem::take(&mut self.open);
        let (target, lm) = (self.target, self.lm_target);
        open.retain_map(|k| self.is_live(geo, k, target, &lm), |k| k);
        self.open = open;
    }

    /// Point the heuristic at `cell`, re-keying the open list (and dropping its stale
    /// entries). A search aimed at the start alone must close the whole band of cells
    /// on near-shortest paths before it can close a cell beside the start that lies
    /// off them (16,000 cells a goal on iron_harvest); aimed at that cell it closes
    /// little more than the cells between it and the search's frontier. Closed cells
    /// stay exact under any consistent heuristic, so the answers do not change.
    fn aim(&mut self, geo: &Geometry, cell: Cell) {
        if cell == self.target_cell {
            return;
        }
        let mut open = std::mem::take(&mut self.open);
        let (old, old_lm) = (self.target, self.lm_target);
        self.target_cell = cell;
        self.target = geo.row_col(cell);
        self.lm_target = landmarks_of(geo.lm, cell);
        open.retain_map(
            |k| self.is_live(geo, k, old, &old_lm),
            |k| {
                let c = geo.unkey(k).2;
                let (g, h) = (self.stored(geo, c), self.h(geo, c));
                geo.key(g + h, h, c)
            },
        );
        self.open = open;
    }

    /// The stored value of `cell` (NONE where its block was never touched).
    #[inline]
    fn stored(&self, geo: &Geometry, cell: Cell) -> u32 {
        let (block, off) = geo.block_of(cell);
        match self.blocks.get(&block) {
            Some(&slot) => self.get(slot as usize * BLOCK + off, cell),
            None => NONE,
        }
    }

    /// Whether `cell`'s distance is closed (exact) already.
    pub fn is_closed(&self, geo: &Geometry, cell: Cell) -> bool {
        let e = self.stored(geo, cell);
        e != NONE && e & CLOSED != 0
    }

    /// Cells closed so far.
    pub fn expanded(&self) -> u64 {
        self.expanded
    }

    /// Bytes held: the blocks, their index and the open list.
    pub fn bytes(&self) -> usize {
        self.store.bytes()
            + self.long.capacity() * (8 + 1)
            + self.blocks.capacity() * (8 + 1)
            + self.open.bytes()
            + std::mem::size_of::<Self>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The vector ALT bound equals the lane-by-lane one, FAR lanes and the extremes
    /// (0, 65,534, one lane known) included.
    #[test]
    fn alt_lanes_equal_the_scalar_bound() {
        let mut rng = Rng::from_keys(&[21]);
        let lane = |rng: &mut Rng| match rng.next_u64() % 8 {
            0 => FAR,
            1 => 0,
            2 => FAR - 1,
            _ => (rng.next_u64() % 5000) as u16,
        };
        let mut nonzero = 0;
        for _ in 0..20_000 {
            let (mut a, mut b) = ([0u16; LANDMARKS], [0u16; LANDMARKS]);
            for k in 0..LANDMARKS {
                a[k] = lane(&mut rng);
                b[k] = lane(&mut rng);
            }
            let want = alt_lanes_scalar(&a, &b);
            assert_eq!(alt_lanes(&a, &b), want, "{a:?} {b:?}");
            nonzero += (want > 0) as usize;
        }
        let far = [FAR; LANDMARKS];
        let mut one = [FAR; LANDMARKS];
        one[LANDMARKS - 1] = FAR - 1;
        assert_eq!(alt_lanes(&far, &[0; LANDMARKS]), 0);
        assert_eq!(alt_lanes(&one, &[0; LANDMARKS]), (FAR - 1) as u32);
        assert!(nonzero > 19_000);
    }
}
