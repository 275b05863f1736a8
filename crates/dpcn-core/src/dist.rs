//! Shortest-path distance fields (BFS on the static 4-connected map) and the
//! heuristic bits behind observation channels 4..7 (appendix A, Fig. A1).
//!
//! Two modes behind the same accessors: dense (a whole BFS field per goal, what every
//! instance gets whose fields fit the memory budget) and lazy (`lazy_field`: a
//! resumable reverse A* per goal, exact for the cells asked for, storage growing with
//! what was searched) for instances such as 10,000 agents on a 2.2M-cell map.

use std::sync::{Mutex, MutexGuard};

use crate::grid::{Cell, Grid, NONE};
use crate::lazy_field::{Bound, Geometry, LazyField, FAR, LANDMARKS};
use crate::limits::{dense_dist_fits, lazy_band_cells, DEFAULT_DIST_MEMORY};

/// Distance (in moves) from every cell to `goal`; `NONE` where unreachable or blocked.
pub fn bfs(grid: &Grid, goal: Cell) -> Vec<u32> {
    let mut dist = vec![NONE; grid.cells()];
    let mut queue = Vec::with_capacity(grid.cells());
    bfs_into(grid, goal, &mut dist, &mut queue);
    dist
}

/// The 4 neighbours of `cell` in action order (up, down, left, right); NONE where the
/// move leaves the map or enters an obstacle. Inlined into the BFS loops, which run
/// once per goal at every reset.
#[inline(always)]
fn neighbours(grid: &Grid, cell: Cell) -> [Cell; 4] {
    let w = grid.width as u32;
    let (r, c) = (cell / w, cell % w);
    let free = |n: Cell| if grid.blocked[n as usize] { NONE } else { n };
    [
        if r > 0 { free(cell - w) } else { NONE },
        if (r as usize) + 1 < grid.height {
            free(cell + w)
        } else {
            NONE
        },
        if c > 0 { free(cell - 1) } else { NONE },
        if c + 1 < w { free(cell + 1) } else { NONE },
    ]
}

/// BFS into caller-owned buffers (`dist.len() == grid.cells()`), so resets allocate nothing.
pub fn bfs_into(grid: &Grid, goal: Cell, dist: &mut [u32], queue: &mut Vec<Cell>) {
    dist.fill(NONE);
    queue.clear();
    if !grid.is_free(goal) {
        return;
    }
    dist[goal as usize] = 0;
    queue.push(goal);
    let mut head = 0;
    while head < queue.len() {
        let c = queue[head];
        head += 1;
        let d = dist[c as usize] + 1;
        for n in neighbours(grid, c) {
            if n != NONE && dist[n as usize] == NONE {
                dist[n as usize] = d;
                queue.push(n);
            }
        }
    }
}

/// The landmark table of `grid` (`LANDMARKS` distances per cell, `FAR` where unknown):
/// landmarks by farthest-point selection in the largest connected region (where
/// agents are), each the cell farthest from those chosen before, so their bounds
/// cover the region's extremes.
pub fn landmark_table(grid: &Grid, out: &mut Vec<u16>) {
    let cells = grid.cells();
    out.clear();
    out.resize(cells * LANDMARKS, FAR);
    let Some(&first) = crate::mapgen::largest_component(grid).first() else {
        return;
    };
    let (mut dist, mut queue, mut near) = (vec![NONE; cells], Vec::new(), vec![NONE; cells]);
    bfs_into(grid, first, &mut dist, &mut queue);
    let farthest = |d: &[u32]| (0..cells).filter(|&c| d[c] != NONE).max_by_key(|&c| d[c]);
    let mut next = farthest(&dist).unwrap_or(first as usize) as Cell;
    for k in 0..LANDMARKS {
        bfs_into(grid, next, &mut dist, &mut queue);
        for c in 0..cells {
            let d = dist[c];
            if d != NONE {
                if d < FAR as u32 {
                    out[c * LANDMARKS + k] = d as u16;
                }
                near[c] = near[c].min(d);
            }
        }
        next = farthest(&near).unwrap_or(first as usize) as Cell;
    }
}

/// The free neighbours of every cell in action order (NONE off the map or blocked):
/// made once per map, it spares the per-goal searches of a reset the row/column
/// arithmetic and the obstacle lookups.
pub fn neighbour_table_into(grid: &Grid, out: &mut Vec<[Cell; 4]>) {
    out.clear();
    out.extend((0..grid.cells() as Cell).map(|c| neighbours(grid, c)));
}

/// `bfs_into` and `heuristic_bits_into` in one pass (what every reset runs per goal):
/// when a cell at distance d is taken from the queue, each free neighbour at distance
/// d + 1 (found now or earlier in this layer) gets the bit of the move back towards it.
/// BFS takes a layer's cells out before the next layer's, so that neighbour's distance
/// is final then, and the bits equal `heuristic_bits_into`'s (a test checks it).
/// `nb` is the map's `neighbour_table`, built once for all of its goals.
pub fn bfs_bits_into(
    grid: &Grid,
    nb: &[[Cell; 4]],
    goal: Cell,
    dist: &mut [u32],
    bits: &mut [u8],
    queue: &mut Vec<Cell>,
) {
    dist.fill(NONE);
    bits.fill(0);
    queue.clear();
    if !grid.is_free(goal) {
        return;
    }
    dist[goal as usize] = 0;
    queue.push(goal);
    let mut head = 0;
    while head < queue.len() {
        let c = queue[head];
        head += 1;
        let d = dist[c as usize] + 1;
        for (a, &n) in nb[c as usize].iter().enumerate() {
            if n == NONE {
                continue;
            }
            let dn = &mut dist[n as usize];
            if *dn == NONE {
                *dn = d;
                queue.push(n);
            }
            if *dn == d {
                // the move from n back to c is the opposite of a: up<->down, left<->right
                bits[n as usize] |= 1 << (a ^ 1);
            }
        }
    }
}

/// For every cell, bit `a-1` is set when action `a` (1..=4) leads to a free cell one
/// step closer to the goal. Several bits may be set (several shortest paths).
pub fn heuristic_bits_into(grid: &Grid, dist: &[u32], bits: &mut [u8]) {
    for cell in 0..grid.cells() as Cell {
        let d = dist[cell as usize];
        let mut b = 0u8;
        if d != NONE && d > 0 {
            for (a, n) in neighbours(grid, cell).into_iter().enumerate() {
                if n != NONE && dist[n as usize] == d - 1 {
                    b |= 1 << a;
                }
            }
        }
        bits[cell as usize] = b;
    }
}

/// One lazy field behind a mutex: the accessors take `&self` (planners share the table
/// read-only) while a query advances the search. The core runs an env on one thread at
/// a time, so the lock is never contended; a mutex rather than a `RefCell` keeps the
/// table `Sync`, which the Python binding's `World` must be.
#[derive(Debug)]
struct LazySlot(Mutex<LazyField>);

impl LazySlot {
    fn get(&self) -> MutexGuard<'_, LazyField> {
        // A panic inside a search leaves at worst a partly relaxed open list whose
        // closed cells are still exact; go on with it.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Clone for LazySlot {
    fn clone(&self) -> Self {
        LazySlot(Mutex::new(self.get().clone()))
    }
}

/// What a table holds, for reports: its mode, its fields and, in lazy mode, what the
/// searches closed and the bytes they hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DistStats {
    pub lazy: bool,
    pub fields: usize,
    pub expanded: u64,
    pub bytes: usize,
}

/// Distance fields for the distinct goals of one instance: agents with the same goal
/// share one field (benchmark scenarios never repeat goals, training might).
///
/// In lifelong MAPF the goals change on every arrival: `set_goal` points an agent at the
/// field of its new goal cell, computing that field only the first time the cell is a
/// goal on this map (`field_at`), so a goal seen before costs an index update.
///
/// `load` picks the mode: dense while agents x cells x 5 bytes fit `budget`, else lazy
/// (then `dist` and `bits` are empty and the accessors ask the lazy fields).
#[derive(Debug, Clone)]
pub struct DistTable {
    pub cells: usize,
    /// `field_of[agent]` indexes the fields below.
    pub field_of: Vec<u32>,
    /// Concatenated fields, `cells` entries each (empty in lazy mode).
    pub dist: Vec<u32>,
    /// Concatenated heuristic bits, `cells` entries each (empty in lazy mode).
    pub bits: Vec<u8>,
    /// Bytes the dense fields may take (`WorldConfig::dist_memory`); past it, lazy.
    pub budget: usize,
    goals: Vec<Cell>,
    queue: Vec<Cell>,
    nb: Vec<[Cell; 4]>,
    /// Goal cell -> its field (NONE: not computed); kept by `set_goal` and `rebuild`.
    field_at: Vec<u32>,
    /// Lazy mode: one search per distinct goal (empty in dense mode).
    lazy: Vec<LazySlot>,
    is_lazy: bool,
    width: usize,
    blocked: Vec<bool>,
    /// Lazy mode: the landmark distances of the searches' bounds (`landmark_table`),
    /// kept while the map stays the same.
    lm: Vec<u16>,
}

impl Default for DistTable {
    fn default() -> Self {
        DistTable {
            cells: 0,
            field_of: Vec::new(),
            dist: Vec::new(),
            bits: Vec::new(),
            budget: DEFAULT_DIST_MEMORY,
            goals: Vec::new(),
            queue: Vec::new(),
            nb: Vec::new(),
            field_at: Vec::new(),
            lazy: Vec::new(),
            is_lazy: false,
            width: 0,
            blocked: Vec::new(),
            lm: Vec::new(),
        }
    }
}

/// Most cells over all fields one lifelong table keeps (about 5 bytes each); past it
/// the fields no agent points at are dropped (`compact`). 2^25 cells is 160 MiB:
/// every goal of a 64x64 map, or 512 goals of a 256x256 one.
pub const MAX_CACHED_CELLS: usize = 1 << 25;

/// Rounds of `grow_bands`: after the first equal shares, the cells the fields that
/// finished left over go to the others this many times at most.
const BAND_ROUNDS: usize = 4;

/// Dense fields of at least this many cells in all are searched across the cores.
const PAR_FIELDS_FROM: usize = 1 << 22;

impl DistTable {
    /// Build for an instance: dense fields when `goals.len()` fields fit `budget`, else
    /// lazy ones whose searches aim at the agents' `starts`.
    pub fn load(&mut self, grid: &Grid, starts: &[Cell], goals: &[Cell]) {
        if dense_dist_fits(goals.len(), grid.cells(), self.budget) {
            self.rebuild(grid, goals);
        } else {
            self.rebuild_lazy(grid, starts, goals);
        }
    }

    /// Lazy mode for `goals` (see `load`); each field's heuristic aims at the start of
    /// the first agent with that goal.
    pub fn rebuild_lazy(&mut self, grid: &Grid, starts: &[Cell], goals: &[Cell]) {
        let first = self.index_goals(grid, goals);
        self.is_lazy = true;
        // the dense buffers of an earlier instance go: lazy mode is for tight memory
        self.dist = Vec::new();
        self.bits = Vec::new();
        let same_map = self.width == grid.width && self.blocked == grid.blocked;
        if !same_map || self.lm.is_empty() {
            landmark_table(grid, &mut self.lm);
        }
        self.width = grid.width;
        self.blocked.clone_from(&grid.blocked);
        neighbour_table_into(grid, &mut self.nb);
        self.lazy.clear();
        let geo = Geometry::new(self.width, &self.nb, &self.blocked, &self.lm);
        for (f, &g) in self.goals.iter().enumerate() {
            let target = starts.get(first[f] as usize).copied().unwrap_or(g);
            self.lazy
                .push(LazySlot(Mutex::new(LazyField::new(&geo, g, target))));
            self.field_at[g as usize] = f as u32;
        }
        // Every field is first asked about its start (the lower bounds, the first
        // timestep): those searches, most of the set-up on a large map, are
        // independent, so they go across the cores (the same fields in any order).
        use rayon::prelude::*;
        self.lazy.par_iter().for_each(|slot| slot.get().warm(&geo));
        self.grow_bands(&geo);
    }

    /// Close each lazy field's band (`LazyField::grow_band`) within `lazy_band_cells`
    /// cells in all: first an equal share each, then what the fields that finished
    /// left shared among those that did not, for a few rounds. A function of the fields
    /// alone, not of the order the threads took them in.
    fn grow_bands(&self, geo: &Geometry) {
        use rayon::prelude::*;
        let total = lazy_band_cells(self.budget, self.goals.len(), self.cells);
        let closed = |slots: &[LazySlot]| -> u64 { slots.iter().map(|s| s.get().expanded()).sum() };
        let mut open: Vec<usize> = (0..self.lazy.len()).collect();
        for _ in 0..BAND_ROUNDS {
            let left = total.saturating_sub(closed(&self.lazy));
            if open.is_empty() || left < open.len() as u64 {
                break;
            }
            let share = left / open.len() as u64;
            let done: Vec<bool> = open
                .par_iter()
                .map(|&f| {
                    let mut field = self.lazy[f].get();
                    let limit = field.expanded() + share;
                    let done = field.grow_band(geo, limit);
                    // at once, so that the open lists of only a few fields are whole
                    field.compact(geo);
                    done
                })
                .collect();
            open = open
                .into_iter()
                .zip(done)
                .filter(|&(_, d)| !d)
                .map(|(f, _)| f)
                .collect();
        }
    }

    /// `field_of`, `goals` and a cleared `field_at` for `goals`; returns the first agent
    /// of each distinct goal.
    fn index_goals(&mut self, grid: &Grid, goals: &[Cell]) -> Vec<u32> {
        self.cells = grid.cells();
        self.field_of.clear();
        self.goals.clear();
        self.field_at.clear();
        self.field_at.resize(self.cells, NONE);
        // Goals are distinct in almost every instance; a linear scan over the few
        // repeats is cheaper than a map and keeps field order deterministic.
        let mut order: Vec<(Cell, u32)> = goals
            .iter()
            .enumerate()
            .map(|(i, &g)| (g, i as u32))
            .collect();
        order.sort_unstable();
        self.field_of.resize(goals.len(), 0);
        let mut first = Vec::new();
        for (k, &(g, i)) in order.iter().enumerate() {
            if k == 0 || order[k - 1].0 != g {
                self.goals.push(g);
                first.push(i);
            }
            self.field_of[i as usize] = (self.goals.len() - 1) as u32;
        }
        first
    }

    /// Dense fields for `goals`, reusing the allocations of the previous instance.
    pub fn rebuild(&mut self, grid: &Grid, goals: &[Cell]) {
        self.index_goals(grid, goals);
        self.is_lazy = false;
        self.lazy.clear();
        self.lm = Vec::new();
        let n = self.goals.len() * self.cells;
        self.dist.resize(n, NONE);
        self.bits.resize(n, 0);
        neighbour_table_into(grid, &mut self.nb);
        for (f, &g) in self.goals.iter().enumerate() {
            self.field_at[g as usize] = f as u32;
        }
        let (cells, nb) = (self.cells, &self.nb);
        let fields = self.dist.chunks_mut(cells).zip(self.bits.chunks_mut(cells));
        if n < PAR_FIELDS_FROM {
            for ((dist, bits), &g) in fields.zip(&self.goals) {
                bfs_bits_into(grid, nb, g, dist, bits, &mut self.queue);
            }
        } else {
            // One BFS per goal, independent: across the cores on a large instance (most
            // of its set-up: 10,000 goals on a 200 x 200 map).
            use rayon::prelude::*;
            let fields: Vec<_> = fields.zip(&self.goals).collect();
            fields
                .into_par_iter()
                .for_each_init(Vec::new, |queue, ((dist, bits), &g)| {
                    bfs_bits_into(grid, nb, g, dist, bits, queue)
                });
        }
    }

    /// The lifelong start of an episode on `grid`: like `rebuild`, but with `keep` (the
    /// previous episode ran on this same map) the fields computed then stay, so a map's
    /// goals are searched once for all of its episodes. The buffers are reserved for
    /// every free cell up to `MAX_CACHED_CELLS`, so `set_goal` allocates nothing. Past
    /// the budget the fields are lazy (`load`), their searches aimed at `starts`.
    pub fn rebuild_lifelong(&mut self, grid: &Grid, starts: &[Cell], goals: &[Cell], keep: bool) {
        let lazy = !dense_dist_fits(goals.len(), grid.cells(), self.budget);
        if !keep
            || self.cells != grid.cells()
            || self.field_at.len() != grid.cells()
            || lazy != self.is_lazy
        {
            if lazy {
                self.rebuild_lazy(grid, starts, goals);
                return;
            }
            self.rebuild(grid, goals);
            let fields = grid.free_cells().min(MAX_CACHED_CELLS / self.cells.max(1));
            let want = fields * self.cells;
            self.dist.reserve(want.saturating_sub(self.dist.len()));
            self.bits.reserve(want.saturating_sub(self.bits.len()));
            self.goals.reserve(fields.saturating_sub(self.goals.len()));
            return;
        }
        self.field_of.clear();
        self.field_of.resize(goals.len(), 0);
        for (i, &g) in goals.iter().enumerate() {
            self.set_goal_from(grid, i, g, starts.get(i).copied().unwrap_or(g));
        }
    }

    /// Point `agent` at the distance field of `goal`, computing it the first time that
    /// cell is a goal on this map (the table was built by `rebuild` or
    /// `rebuild_lifelong` for `grid`).
    pub fn set_goal(&mut self, grid: &Grid, agent: usize, goal: Cell) {
        self.set_goal_from(grid, agent, goal, goal);
    }

    /// `set_goal` for an agent standing on `from`: a new lazy field aims its search
    /// there (dense fields do not use it).
    pub fn set_goal_from(&mut self, grid: &Grid, agent: usize, goal: Cell, from: Cell) {
        let mut f = self.field_at[goal as usize];
        if f == NONE && self.is_lazy {
            // Lazy fields grow with their searches: drop those no agent points at once
            // there are twice as many fields as agents.
            if self.goals.len() >= 2 * self.field_of.len() + 64 {
                self.compact(agent);
            }
            f = self.goals.len() as u32;
            self.goals.push(goal);
            let geo = Geometry::new(self.width, &self.nb, &self.blocked, &self.lm);
            self.lazy
                .push(LazySlot(Mutex::new(LazyField::new(&geo, goal, from))));
            self.field_at[goal as usize] = f;
        } else if f == NONE {
            if (self.goals.len() + 1) * self.cells > MAX_CACHED_CELLS.max(self.cells) {
                self.compact(agent);
            }
            f = self.goals.len() as u32;
            self.goals.push(goal);
            let n = self.goals.len() * self.cells;
            self.dist.resize(n, NONE);
            self.bits.resize(n, 0);
            let range = f as usize * self.cells..n;
            let (dist, bits) = (&mut self.dist[range.clone()], &mut self.bits[range]);
            bfs_bits_into(grid, &self.nb, goal, dist, bits, &mut self.queue);
            self.field_at[goal as usize] = f;
        }
        self.field_of[agent] = f;
    }

    /// Drop the fields no agent but `except` points at, moving the others to the front
    /// in their order (the cache past `MAX_CACHED_CELLS`; rare, and allocation-free).
    fn compact(&mut self, except: usize) {
        let mut used = std::mem::take(&mut self.queue);
        used.clear();
        used.resize(self.goals.len(), NONE);
        for (i, &f) in self.field_of.iter().enumerate() {
            if i != except {
                used[f as usize] = 0;
            }
        }
        let mut next = 0usize;
        for f in 0..self.goals.len() {
            let g = self.goals[f];
            if used[f] == NONE {
                self.field_at[g as usize] = NONE;
                continue;
            }
            used[f] = next as u32;
            if next != f {
                if self.is_lazy {
                    // next < f: the slot at next was dropped or already moved
                    self.lazy.swap(next, f);
                } else {
                    let c = self.cells;
                    self.dist.copy_within(f * c..(f + 1) * c, next * c);
                    self.bits.copy_within(f * c..(f + 1) * c, next * c);
                }
                self.goals[next] = g;
            }
            self.field_at[g as usize] = next as u32;
            next += 1;
        }
        for (i, f) in self.field_of.iter_mut().enumerate() {
            if i != except {
                *f = used[*f as usize];
            }
        }
        self.goals.truncate(next);
        self.dist.truncate(next * self.cells);
        self.bits.truncate(next * self.cells);
        self.lazy.truncate(if self.is_lazy { next } else { 0 });
        self.queue = used;
    }

    /// Lazy mode: the lazy fields' lower bound on the distance from any cell to `to`
    /// (`lazy_field::Bound`); None in dense mode, where the fields are whole.
    pub fn bound_to(&self, to: Cell) -> Option<Bound<'_>> {
        self.is_lazy.then(|| Bound::new(&self.lm, self.width, to))
    }

    /// Shortest-path distance from `cell` to the goal of `agent`.
    ///
    /// Dense mode reads the field; lazy mode has no `dist` vector, so the index is out of
    /// its (empty) bounds and the bounds check that indexing does anyway sends it to the
    /// lazy field: the dense path costs what it did.
    #[inline]
    pub fn dist(&self, agent: usize, cell: Cell) -> u32 {
        let f = self.field_of[agent];
        match self.dist.get(f as usize * self.cells + cell as usize) {
            Some(&d) => d,
            None => self.lazy_dist(f, cell),
        }
    }

    /// Heuristic bits of `agent` at `cell` (lazy mode: from the neighbours' distances).
    #[inline]
    pub fn bits(&self, agent: usize, cell: Cell) -> u8 {
        let f = self.field_of[agent];
        match self.bits.get(f as usize * self.cells + cell as usize) {
            Some(&b) => b,
            None => self.lazy_bits(f, cell),
        }
    }

    #[cold]
    #[inline(never)]
    fn lazy_dist(&self, f: u32, cell: Cell) -> u32 {
        let geo = Geometry::new(self.width, &self.nb, &self.blocked, &self.lm);
        self.lazy[f as usize].get().dist(&geo, cell)
    }

    /// Bit a-1 where move a leads one step closer (as `heuristic_bits_into`).
    #[cold]
    #[inline(never)]
    fn lazy_bits(&self, f: u32, cell: Cell) -> u8 {
        let geo = Geometry::new(self.width, &self.nb, &self.blocked, &self.lm);
        let mut field = self.lazy[f as usize].get();
        let d = field.dist(&geo, cell);
        let mut b = 0u8;
        if d != NONE && d > 0 {
            for (a, &n) in self.nb[cell as usize].iter().enumerate() {
                if n != NONE && field.dist(&geo, n) == d - 1 {
                    b |= 1 << a;
                }
            }
        }
        b
    }

    /// Lazy mode: no field is held whole, so `field` and the raw `dist` / `bits`
    /// vectors are empty; read through `dist` and `bits`.
    pub fn is_lazy(&self) -> bool {
        self.is_lazy
    }

    /// The whole distance field of `agent`; None in lazy mode (no field is whole).
    pub fn field(&self, agent: usize) -> Option<&[u32]> {
        if self.is_lazy {
            return None;
        }
        let f = self.field_of[agent] as usize;
        Some(&self.dist[f * self.cells..(f + 1) * self.cells])
    }

    pub fn num_fields(&self) -> usize {
        self.goals.len()
    }

    /// Mode, fields, and in lazy mode the cells closed and bytes held by the searches.
    pub fn stats(&self) -> DistStats {
        let (mut expanded, mut bytes) = (0, self.dist.capacity() * 4 + self.bits.capacity());
        for s in &self.lazy {
            let f = s.get();
            expanded += f.expanded();
            bytes += f.bytes();
        }
        DistStats {
            lazy: self.is_lazy,
            fields: self.goals.len(),
            expanded,
            bytes,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pass_bits_equal_the_two_passes() {
        use crate::rng::Rng;
        for seed in 0..40u64 {
            let mut rng = Rng::from_keys(&[seed, 99]);
            let (h, w) = (1 + (seed % 7) as usize * 3, 1 + (seed % 5) as usize * 4);
            let mut g = Grid::new(h, w).unwrap();
            for b in g.blocked.iter_mut() {
                *b = rng.next_f32() < 0.3;
            }
            let n = g.cells();
            let (mut d1, mut b1, mut d2, mut b2) = (vec![0; n], vec![0; n], vec![0; n], vec![7; n]);
            let (mut q, mut nb) = (Vec::new(), Vec::new());
            neighbour_table_into(&g, &mut nb);
            for goal in 0..n as Cell {
                bfs_into(&g, goal, &mut d1, &mut q);
                heuristic_bits_into(&g, &d1, &mut b1);
                bfs_bits_into(&g, &nb, goal, &mut d2, &mut b2, &mut q);
                assert_eq!((&d1, &b1), (&d2, &b2), "seed {seed} goal {goal}");
            }
        }
    }

    #[test]
    fn bfs_and_bits_on_a_small_map() {
        // goal at (0,2); wall in the middle column except row 0
        let g = Grid::from_ascii("...\n.@.\n...\n").unwrap();
        let goal = g.cell(0, 2);
        let d = bfs(&g, goal);
        assert_eq!(d[g.cell(0, 0) as usize], 2);
        assert_eq!(d[g.cell(2, 0) as usize], 4);
        assert_eq!(d[g.cell(1, 1) as usize], NONE);
        let mut bits = vec![0u8; g.cells()];
        heuristic_bits_into(&g, &d, &mut bits);
        // from (0,0) only Right helps; from (2,1) both Left (to 2,0: d=4?) no: (2,1) d=3,
        // Right -> (2,2) d=2 helps, Left -> (2,0) d=4 does not.
        assert_eq!(bits[g.cell(0, 0) as usize], 1 << 3);
        assert_eq!(bits[g.cell(2, 1) as usize], 1 << 3);
        // from (2,2): Up helps only
        assert_eq!(bits[g.cell(2, 2) as usize], 1 << 0);
        assert_eq!(bits[goal as usize], 0);
    }

    #[test]
    fn lifelong_goals_are_searched_once_per_map_and_compaction_keeps_the_fields_in_use() {
        let g = Grid::from_ascii("....\n.@..\n....\n").unwrap();
        let mut t = DistTable::default();
        t.rebuild_lifelong(&g, &[], &[g.cell(0, 0), g.cell(2, 3)], false);
        assert_eq!(t.num_fields(), 2);
        t.set_goal(&g, 0, g.cell(2, 3));
        assert_eq!((t.num_fields(), t.field_of[0], t.field_of[1]), (2, 1, 1));
        t.set_goal(&g, 1, g.cell(0, 2));
        assert_eq!(t.num_fields(), 3);
        assert_eq!(t.field(1).unwrap(), &bfs(&g, g.cell(0, 2))[..]);
        // a new episode on the same map keeps all three
        t.rebuild_lifelong(&g, &[], &[g.cell(0, 0), g.cell(0, 2)], true);
        assert_eq!((t.num_fields(), t.field_of.clone()), (3, vec![0, 2]));
        // agent 0 leaves cell (0,0): compaction drops that field and the unused (2,3)
        t.compact(0);
        assert_eq!(t.num_fields(), 1);
        t.set_goal(&g, 0, g.cell(1, 3));
        assert_eq!(t.num_fields(), 2);
        for (i, c) in [(0, g.cell(1, 3)), (1, g.cell(0, 2))] {
            let mut bits = vec![0; g.cells()];
            let d = bfs(&g, c);
            heuristic_bits_into(&g, &d, &mut bits);
            assert_eq!(t.field(i).unwrap(), &d[..]);
            let f = t.field_of[i] as usize * t.cells;
            assert_eq!(&t.bits[f..f + t.cells], &bits[..]);
        }
        assert_eq!(t.field_at[g.cell(0, 0) as usize], NONE);
    }

    /// A random map with obstacles, and `n` agents' starts and goals (goals may repeat).
    fn random_case(seed: u64) -> (Grid, Vec<Cell>, Vec<Cell>, crate::rng::Rng) {
        let mut rng = crate::rng::Rng::from_keys(&[seed, 5]);
        let (h, w) = (2 + rng.below(28) as usize, 2 + rng.below(28) as usize);
        let mut g = Grid::new(h, w).unwrap();
        let density = rng.next_f32() * 0.4;
        for b in g.blocked.iter_mut() {
            *b = rng.next_f32() < density;
        }
        let n = g.cells() as u64;
        let agents = 1 + rng.below(12) as usize;
        let starts = (0..agents).map(|_| rng.below(n) as Cell).collect();
        // a repeated goal now and then: those agents share one field
        let mut goals: Vec<Cell> = (0..agents).map(|_| rng.below(n) as Cell).collect();
        if agents > 2 && seed.is_multiple_of(3) {
            goals[1] = goals[0];
        }
        (g, starts, goals, rng)
    }

    fn shuffled(rng: &mut crate::rng::Rng, n: usize) -> Vec<Cell> {
        let mut v: Vec<Cell> = (0..n as Cell).collect();
        for i in (1..v.len()).rev() {
            v.swap(i, rng.below(i as u64 + 1) as usize);
        }
        v
    }

    #[test]
    fn lazy_tables_answer_what_dense_ones_hold_in_any_query_order() {
        for seed in 0..200u64 {
            let (g, starts, goals, mut rng) = random_case(seed);
            let mut dense = DistTable::default();
            dense.load(&g, &starts, &goals);
            assert!(!dense.is_lazy());
            let mut lazy = DistTable {
                budget: 0,
                ..DistTable::default()
            };
            lazy.load(&g, &starts, &goals);
            assert!(lazy.is_lazy() && lazy.field(0).is_none() && lazy.dist.is_empty());
            assert_eq!(lazy.num_fields(), dense.num_fields());
            // agents and cells interleaved at random, bits and distances mixed, twice
            let n = g.cells();
            for _ in 0..2 {
                for c in shuffled(&mut rng, n) {
                    let i = rng.below(goals.len() as u64) as usize;
                    if rng.below(2) == 0 {
                        assert_eq!(
                            lazy.bits(i, c),
                            dense.bits(i, c),
                            "seed {seed} agent {i} cell {c}"
                        );
                    }
                    assert_eq!(
                        lazy.dist(i, c),
                        dense.dist(i, c),
                        "seed {seed} agent {i} cell {c}"
                    );
                }
            }
            let s = lazy.stats();
            assert!(s.lazy && s.fields == dense.num_fields() && s.bytes > 0);
            assert!(s.expanded <= (s.fields * n) as u64);
        }
    }

    #[test]
    fn lazy_lifelong_goals_and_compaction_keep_exact_fields() {
        for seed in 0..60u64 {
            let (g, starts, goals, mut rng) = random_case(seed);
            let n = g.cells() as u64;
            let mut lazy = DistTable {
                budget: 0,
                ..DistTable::default()
            };
            lazy.rebuild_lifelong(&g, &starts, &goals, false);
            assert!(lazy.is_lazy());
            let mut now = goals.clone();
            // enough new goals to pass the compaction threshold (2 x agents + 64 fields)
            for step in 0..(4 * goals.len() + 200) {
                let i = rng.below(goals.len() as u64) as usize;
                let goal = rng.below(n) as Cell;
                lazy.set_goal_from(&g, i, goal, rng.below(n) as Cell);
                now[i] = goal;
                let c = rng.below(n) as Cell;
                let want = bfs(&g, now[i]);
                assert_eq!(lazy.dist(i, c), want[c as usize], "seed {seed} step {step}");
                assert!(lazy.num_fields() <= 2 * goals.len() + 65);
            }
            let mut dense = DistTable::default();
            dense.rebuild(&g, &now);
            for c in 0..n as Cell {
                for i in 0..now.len() {
                    assert_eq!(
                        (lazy.dist(i, c), lazy.bits(i, c)),
                        (dense.dist(i, c), dense.bits(i, c))
                    );
                }
            }
            // a new episode on the same map keeps the lazy fields of goals seen before
            let before = lazy.num_fields();
            lazy.rebuild_lifelong(&g, &starts, &now, true);
            assert!(lazy.is_lazy() && lazy.num_fields() == before);
        }
    }

    #[test]
    fn the_budget_picks_the_mode() {
        let g = Grid::from_ascii("....\n.@..\n....\n").unwrap();
        let (s, goals) = ([g.cell(0, 0), g.cell(2, 3)], [g.cell(2, 3), g.cell(0, 0)]);
        let mut t = DistTable::default();
        // two fields of 12 cells at 5 bytes: 120 bytes
        for (budget, lazy) in [(120, false), (119, true), (usize::MAX, false), (0, true)] {
            t.budget = budget;
            t.load(&g, &s, &goals);
            assert_eq!(t.is_lazy(), lazy, "{budget}");
            assert_eq!((t.dist(0, s[0]), t.dist(1, s[1])), (5, 5));
        }
    }

    /// A random map of sides `min_side` to `min_side + 29` and density below
    /// `max_density`, its neighbour table, and (`landmarks`) its landmark table, else
    /// none (Manhattan bounds alone).
    fn random_map_tables(
        rng: &mut crate::rng::Rng,
        min_side: usize,
        max_density: f32,
        landmarks: bool,
    ) -> (Grid, Vec<[Cell; 4]>, Vec<u16>) {
        let (h, w) = (
            min_side + rng.below(30) as usize,
            min_side + rng.below(30) as usize,
        );
        let mut g = Grid::new(h, w).unwrap();
        let density = rng.next_f32() * max_density;
        for b in g.blocked.iter_mut() {
            *b = rng.next_f32() < density;
        }
        let (mut nb, mut lm) = (Vec::new(), Vec::new());
        neighbour_table_into(&g, &mut nb);
        if landmarks {
            landmark_table(&g, &mut lm);
        }
        (g, nb, lm)
    }

    #[test]
    fn lazy_field_distances_equal_bfs_for_random_query_orders() {
        for seed in 0..300u64 {
            let mut rng = crate::rng::Rng::from_keys(&[seed, 7]);
            let (g, nb, lm) = random_map_tables(&mut rng, 1, 0.45, seed % 2 == 0);
            let geo = Geometry::new(g.width, &nb, &g.blocked, &lm);
            // now and then open list keys whose h saturates at 1 or 3
            let geo = match seed % 3 {
                0 => geo.with_key_h_bits(1 + (seed % 2) as u32),
                _ => geo,
            };
            let n = g.cells() as u64;
            for _ in 0..3 {
                let goal = rng.below(n) as Cell;
                let target = rng.below(n) as Cell;
                let want = bfs(&g, goal);
                let mut f = LazyField::new(&geo, goal, target);
                let mut order: Vec<Cell> = (0..n as Cell).filter(|&c| g.is_free(c)).collect();
                for i in (1..order.len()).rev() {
                    order.swap(i, rng.below(i as u64 + 1) as usize);
                }
                // the target first (an agent's start), then any order, twice
                for &c in std::iter::once(&target).chain(&order).chain(&order) {
                    assert_eq!(
                        f.dist(&geo, c),
                        want[c as usize],
                        "seed {seed} goal {goal} cell {c}"
                    );
                }
                // blocked cells answer NONE without searching
                for c in (0..n as Cell).filter(|&c| !g.is_free(c)) {
                    assert_eq!(f.dist(&geo, c), NONE);
                }
                assert!(f.expanded() <= n);
            }
        }
    }

    /// Distances past what a store entry holds (32,765 moves: a serpentine of 33,800
    /// cells) are kept beside it, exact, open or closed, in any query order.
    #[test]
    fn lazy_fields_keep_long_distances_exact() {
        let side = 260;
        let mut g = Grid::new(side, side).unwrap();
        // walls on odd rows, with a gap at alternate ends: one path through every row
        for r in (1..side).step_by(2) {
            let gap = if r % 4 == 1 { side - 1 } else { 0 };
            for c in (0..side).filter(|&c| c != gap) {
                g.blocked[r * side + c] = true;
            }
        }
        let (mut nb, mut lm) = (Vec::new(), Vec::new());
        neighbour_table_into(&g, &mut nb);
        for landmarks in [false, true] {
            lm.clear();
            if landmarks {
                landmark_table(&g, &mut lm);
            }
            let geo = Geometry::new(g.width, &nb, &g.blocked, &lm);
            let goal = g.cell(0, 0);
            let far = g.cell(side - 2, side - 1);
            let want = bfs(&g, goal);
            assert!(want[far as usize] > 33_000);
            let mut f = LazyField::new(&geo, goal, far);
            let mut rng = crate::rng::Rng::from_keys(&[side as u64]);
            let order = shuffled(&mut rng, g.cells());
            for &c in std::iter::once(&far).chain(&order) {
                assert_eq!(f.dist(&geo, c), want[c as usize], "cell {c}");
            }
        }
    }

    #[test]
    fn a_band_closes_every_shortest_path_to_the_start_and_stays_exact() {
        let mut bound = 0;
        for seed in 0..200u64 {
            let mut rng = crate::rng::Rng::from_keys(&[seed, 11]);
            let (g, nb, lm) = random_map_tables(&mut rng, 2, 0.4, seed % 2 == 0);
            let geo = Geometry::new(g.width, &nb, &g.blocked, &lm);
            let n = g.cells() as u64;
            let (goal, target) = (rng.below(n) as Cell, rng.below(n) as Cell);
            let (to_goal, to_target) = (bfs(&g, goal), bfs(&g, target));
            // a limit at what the search to the start closed: the band waits
            let mut cut = LazyField::new(&geo, goal, target);
            cut.warm(&geo);
            if !cut.grow_band(&geo, cut.expanded()) {
                bound += 1;
            }
            let mut f = LazyField::new(&geo, goal, target);
            f.warm(&geo);
            assert!(f.grow_band(&geo, u64::MAX));
            f.compact(&geo);
            let d = to_goal[target as usize];
            for c in (0..n as Cell).filter(|&c| g.is_free(c)) {
                let on_path = d != NONE
                    && to_goal[c as usize] != NONE
                    && to_goal[c as usize] + to_target[c as usize] == d;
                assert!(!on_path || f.is_closed(&geo, c), "seed {seed} cell {c}");
            }
            let mut order: Vec<Cell> = (0..n as Cell).collect();
            for i in (1..order.len()).rev() {
                order.swap(i, rng.below(i as u64 + 1) as usize);
            }
            for &c in &order {
                assert_eq!(f.dist(&geo, c), to_goal[c as usize], "seed {seed} cell {c}");
                assert_eq!(
                    cut.dist(&geo, c),
                    to_goal[c as usize],
                    "seed {seed} cell {c}"
                );
            }
        }
        assert!(bound > 20, "a limit stopped only {bound} bands");
    }

    #[test]
    fn lazy_tables_with_bands_answer_what_dense_ones_hold() {
        // many agents on a small map, a budget just below the dense fields: lazy, with
        // bands for part of what they would close (shared over the rounds)
        for seed in 0..40u64 {
            let (g, _, _, mut rng) = random_case(seed);
            let n = g.cells() as u64;
            let agents = 50 + rng.below(150) as usize;
            let starts: Vec<Cell> = (0..agents).map(|_| rng.below(n) as Cell).collect();
            let goals: Vec<Cell> = (0..agents).map(|_| rng.below(n) as Cell).collect();
            let mut dense = DistTable::default();
            dense.load(&g, &starts, &goals);
            let budget =
                crate::limits::dense_dist_bytes(dense.num_fields(), g.cells()).unwrap() - 1;
            let mut lazy = DistTable {
                budget,
                ..DistTable::default()
            };
            lazy.load(&g, &starts, &goals);
            assert!(lazy.is_lazy());
            let cap = lazy_band_cells(budget, lazy.num_fields(), g.cells());
            let closed: u64 = lazy.lazy.iter().map(|s| s.get().expanded()).sum();
            let starts_only = {
                let mut t = DistTable {
                    budget: 0,
                    ..DistTable::default()
                };
                t.load(&g, &starts, &goals);
                t.lazy.iter().map(|s| s.get().expanded()).sum::<u64>()
            };
            assert!(
                closed <= cap.max(starts_only) + lazy.num_fields() as u64,
                "seed {seed}"
            );
            for &c in &shuffled(&mut rng, g.cells()) {
                for i in 0..agents {
                    assert_eq!(lazy.dist(i, c), dense.dist(i, c), "seed {seed}");
                    assert_eq!(lazy.bits(i, c), dense.bits(i, c), "seed {seed}");
                }
            }
        }
    }

    #[test]
    fn shared_goals_share_a_field() {
        let g = Grid::from_ascii("....\n....\n").unwrap();
        let mut t = DistTable::default();
        t.rebuild(&g, &[g.cell(0, 0), g.cell(1, 3), g.cell(0, 0)]);
        assert_eq!(t.num_fields(), 2);
        assert_eq!(t.field_of[0], t.field_of[2]);
        assert_eq!(t.dist(1, g.cell(0, 0)), 4);
    }
}
