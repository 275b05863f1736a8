//! Space-utilization optimization ("scatter"; Han and Yu, ICRA 2022, as LaCAM* uses it:
//! Okumura, "Engineering LaCAM*: Towards Real-Time, Large-Scale, and Near-Optimal
//! Multi-Agent Pathfinding", AAMAS 2024).
//!
//! Before LaCAM's search, every agent gets a single-agent path from its start to its goal
//! that avoids the cells and timesteps the other agents' paths use: a best-first search
//! ranking (collisions with the paths of the others, then path length), within the
//! agent's shortest distance plus a margin. The paths are re-planned agent by agent in
//! random order, round after round, while the total collision count drops. PIBT then
//! tries the next cell of the agent's path first (the rest of its candidates keep the
//! distance order), so the configurations the search generates spread the agents over
//! the free space instead of sending all of them down the same shortest corridors; the
//! plan's sum of costs drops (docs/results.md).
//!
//! The paths are a function of (instance, stream): the rounds end on convergence or at
//! [`MAX_ROUNDS`], never on the clock; only the search's clock can stop them (its
//! deadline, or `SCATTER_SHARE` of its time budget, after which it runs without them).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::rng::Rng;

/// Extra timesteps a path may take beyond the agent's shortest distance (lacam3's
/// default margin).
pub const MARGIN: u32 = 10;

/// Rounds of re-planning at most (two at least; the collision count usually stops
/// dropping after a few).
pub const MAX_ROUNDS: usize = 8;

/// An open node of the best-first search: (collisions, f = g + distance left, deeper
/// first, cell, parent cell), in the order the search pops them.
type OpenNode = (u32, u32, Reverse<u32>, Cell, Cell);

/// Each agent's preferred next cell, from the collision-avoiding paths.
#[derive(Debug, Clone, Default)]
pub struct Scatter {
    /// Agent i's (cell, next cell) pairs, sorted by cell, in `next[offset[i]..offset[i+1]]`.
    next: Vec<(Cell, Cell)>,
    offset: Vec<u32>,
    /// The paths (start first), one per agent; empty where none fits the margin.
    paths: Vec<Vec<Cell>>,
    table: CollisionTable,
    /// Best-first search scratch: each cell's parent once closed (NONE: open), the cells
    /// closed by the current search, and the open list.
    closed: Vec<Cell>,
    used: Vec<Cell>,
    /// The best (collisions, f, -g) key pushed for each cell in this search (u64::MAX:
    /// none), so worse duplicates stay off the open list; `seen` lists the cells set.
    pushed: Vec<u64>,
    seen: Vec<Cell>,
    heap: BinaryHeap<Reverse<OpenNode>>,
    order: Vec<u32>,
    rounds: usize,
}

/// Which agents' paths use each (cell, timestep), and at which timesteps paths end on
/// each cell (agents stay on their goals after that).
#[derive(Debug, Clone, Default)]
struct CollisionTable {
    /// Per cell, the (timestep, agent) pairs of the paths through it, sorted: sparse,
    /// as a long trip's cells are each used at one late timestep (a vector per timestep
    /// held 2.8 MB an agent for 1,000 agents on a 1912 x 1800 map).
    body: Vec<Vec<(u32, u32)>>,
    ends: Vec<Vec<u32>>,
    /// Cells with entries, to clear between searches.
    touched: Vec<Cell>,
    /// Collisions between the registered paths.
    collisions: u64,
}

impl CollisionTable {
    fn reset(&mut self, cells: usize) {
        // Emptied, not just cleared per timestep: `add` tells a cell seen before from a
        // fresh one by its empty body, and a cell missed there would keep stale entries
        // into the next build.
        for &v in &self.touched {
            self.body[v as usize].clear();
            self.ends[v as usize].clear();
        }
        self.touched.clear();
        if self.body.len() != cells {
            self.body = vec![Vec::new(); cells];
            self.ends = vec![Vec::new(); cells];
        }
        self.collisions = 0;
    }

    /// The (timestep, agent) pairs of cell `v` at timestep `t`.
    fn at(&self, v: Cell, t: usize) -> &[(u32, u32)] {
        let (b, t) = (&self.body[v as usize], t as u32);
        let lo = b.partition_point(|&(s, _)| s < t);
        let hi = lo + b[lo..].partition_point(|&(s, _)| s == t);
        &b[lo..hi]
    }

    /// Collisions of a move `from -> to` between timesteps `t` and `t + 1` with the
    /// registered paths: someone at `to` at t + 1 (vertex), someone coming the other way
    /// (edge), or someone resting on `to` by then (a path that ended there).
    fn cost(&self, from: Cell, to: Cell, t: usize) -> u32 {
        let mut c = self.at(to, t + 1).len() as u32;
        let back = self.at(to, t);
        for &(_, j) in self.at(from, t + 1) {
            c += back.iter().filter(|&&(_, k)| k == j).count() as u32;
        }
        c + self.ends[to as usize]
            .iter()
            .filter(|&&e| (t + 1) as u32 > e)
            .count() as u32
    }

    /// All collisions of `path` with the registered paths (it is not registered): its
    /// moves, and the others that pass its goal after it has arrived.
    fn path_cost(&self, path: &[Cell]) -> u64 {
        let Some(&goal) = path.last() else {
            return 0;
        };
        let moves: u64 = (1..path.len())
            .map(|t| self.cost(path[t - 1], path[t], t - 1) as u64)
            .sum();
        let b = &self.body[goal as usize];
        let later = (b.len() - b.partition_point(|&(s, _)| (s as usize) < path.len())) as u64;
        moves + later
    }

    fn add(&mut self, i: u32, path: &[Cell]) {
        let Some(&goal) = path.last() else {
            return;
        };
        self.collisions += self.path_cost(path);
        for (t, &v) in path.iter().enumerate() {
            let b = &mut self.body[v as usize];
            if b.is_empty() && self.ends[v as usize].is_empty() {
                self.touched.push(v);
            }
            let k = b.partition_point(|&e| e < (t as u32, i));
            b.insert(k, (t as u32, i));
        }
        if self.body[goal as usize].is_empty() && self.ends[goal as usize].is_empty() {
            self.touched.push(goal);
        }
        self.ends[goal as usize].push(path.len() as u32 - 1);
    }

    /// Unregister `path`; returns its collisions with the others.
    fn remove(&mut self, i: u32, path: &[Cell]) -> u64 {
        let Some(&goal) = path.last() else {
            return 0;
        };
        for (t, &v) in path.iter().enumerate() {
            let b = &mut self.body[v as usize];
            if let Ok(k) = b.binary_search(&(t as u32, i)) {
                b.remove(k);
            }
        }
        let e = &mut self.ends[goal as usize];
        if let Some(k) = e.iter().position(|&x| x == path.len() as u32 - 1) {
            e.swap_remove(k);
        }
        let c = self.path_cost(path);
        self.collisions -= c;
        c
    }
}

impl Scatter {
    /// Plan every agent's path from `starts` (see the module comment), drawing the
    /// re-planning orders from `rng`. False when `expired` said so between two agents
    /// (the paths are then incomplete and must not be used).
    pub fn build(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        starts: &[Cell],
        goals: &[Cell],
        rng: &mut Rng,
        expired: &mut dyn FnMut() -> bool,
    ) -> bool {
        let n = starts.len();
        let cells = grid.cells();
        self.table.reset(cells);
        self.paths.resize_with(n, Vec::new);
        self.paths.iter_mut().for_each(Vec::clear);
        if self.closed.len() != cells {
            self.closed = vec![NONE; cells];
            self.pushed = vec![u64::MAX; cells];
        }
        self.order.clear();
        self.order.extend(0..n as u32);
        let mut last = u64::MAX;
        self.rounds = 0;
        for round in 0..MAX_ROUNDS {
            if round >= 2 && self.table.collisions >= last {
                break;
            }
            last = self.table.collisions;
            self.rounds += 1;
            rng.shuffle(&mut self.order);
            for k in 0..n {
                if expired() {
                    return false;
                }
                let i = self.order[k] as usize;
                let mut path = std::mem::take(&mut self.paths[i]);
                self.table.remove(i as u32, &path);
                self.search(grid, dist, i, starts[i], goals[i], &mut path);
                self.table.add(i as u32, &path);
                self.paths[i] = path;
            }
            if self.table.collisions == 0 {
                break;
            }
        }
        self.index(n);
        true
    }

    /// Agent `i`'s preferred cell from `from` (None off its path or at its end).
    pub fn next(&self, i: usize, from: Cell) -> Option<Cell> {
        let pairs = &self.next[self.offset[i] as usize..self.offset[i + 1] as usize];
        pairs
            .binary_search_by_key(&from, |p| p.0)
            .ok()
            .map(|k| pairs[k].1)
    }

    /// Collisions left between the paths (for tests and reports).
    pub fn collisions(&self) -> u64 {
        self.table.collisions
    }

    /// Re-planning rounds the last build ran.
    pub fn rounds(&self) -> usize {
        self.rounds
    }

    /// Agent `i`'s path (start first; empty where none fits the margin).
    pub fn path(&self, i: usize) -> &[Cell] {
        &self.paths[i]
    }

    /// Best-first search for agent `i` into `path`: fewest collisions first, then the
    /// shortest, then the deepest (on a 4-connected grid every cell of the rectangle
    /// between start and goal lies on a shortest path: depth first reaches the goal
    /// without expanding them all); a cell is closed on its first expansion; the start is never re-entered
    /// and no path is longer than the shortest distance plus [`MARGIN`]. Leaves the old
    /// path where no path is found (the start cut off from the goal cannot happen on a
    /// connected instance).
    fn search(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        i: usize,
        start: Cell,
        goal: Cell,
        path: &mut Vec<Cell>,
    ) {
        let d0 = dist.dist(i, start);
        if d0 == NONE {
            return;
        }
        let bound = d0 + MARGIN;
        self.heap.clear();
        self.heap.push(Reverse((0, d0, Reverse(0), start, NONE)));
        let mut found = false;
        while let Some(Reverse((coll, _, Reverse(g), v, parent))) = self.heap.pop() {
            if self.closed[v as usize] != NONE || (v == start && parent != NONE) {
                continue;
            }
            // The start's parent is itself, so "closed" holds for it too.
            self.closed[v as usize] = if parent == NONE { v } else { parent };
            self.used.push(v);
            if v == goal {
                found = true;
                break;
            }
            for a in 1..NUM_ACTIONS {
                let Some(u) = grid.step(v, a) else {
                    continue;
                };
                let du = dist.dist(i, u);
                if u == start || self.closed[u as usize] != NONE || du == NONE {
                    continue;
                }
                if g + 1 + du > bound {
                    continue;
                }
                let c = coll + self.table.cost(v, u, g as usize);
                // Keys compare as the heap orders them (g + 1 < 2^16 under any bound
                // a grid allows: distances are below the cell count).
                let key = ((c as u64) << 40)
                    | (((g + 1 + du) as u64) << 16)
                    | (0xFFFF - (g as u64 + 1).min(0xFFFF));
                if key >= self.pushed[u as usize] {
                    continue;
                }
                if self.pushed[u as usize] == u64::MAX {
                    self.seen.push(u);
                }
                self.pushed[u as usize] = key;
                self.heap
                    .push(Reverse((c, g + 1 + du, Reverse(g + 1), u, v)));
            }
        }
        if found {
            path.clear();
            let mut v = goal;
            loop {
                path.push(v);
                if v == start {
                    break;
                }
                v = self.closed[v as usize];
            }
            path.reverse();
        }
        for &v in &self.used {
            self.closed[v as usize] = NONE;
        }
        self.used.clear();
        for &v in &self.seen {
            self.pushed[v as usize] = u64::MAX;
        }
        self.seen.clear();
    }

    fn index(&mut self, n: usize) {
        self.next.clear();
        self.offset.clear();
        self.offset.push(0);
        for i in 0..n {
            let from = self.next.len();
            let p = &self.paths[i];
            self.next.extend(p.windows(2).map(|w| (w[0], w[1])));
            self.next[from..].sort_unstable();
            self.offset.push(self.next.len() as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::random_agents;
    use crate::mapgen::{random_grid, Placement};

    fn build(g: &Grid, starts: &[Cell], goals: &[Cell], seed: u64) -> (Scatter, DistTable) {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut s = Scatter::default();
        assert!(s.build(
            g,
            &d,
            starts,
            goals,
            &mut Rng::from_keys(&[seed]),
            &mut || false
        ));
        (s, d)
    }

    #[test]
    fn paths_are_valid_within_the_margin_and_the_next_cells_follow_them() {
        let mut rng = Rng::from_keys(&[7]);
        for k in 0..10u64 {
            let g = random_grid(16, 16, 0.2, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 30, &mut rng).unwrap();
            let (s, d) = build(&g, &starts, &goals, k);
            for i in 0..starts.len() {
                let p = s.path(i);
                assert_eq!((p[0], *p.last().unwrap()), (starts[i], goals[i]), "{k}/{i}");
                assert!(p.len() as u32 - 1 <= d.dist(i, starts[i]) + MARGIN);
                for w in p.windows(2) {
                    assert!((1..NUM_ACTIONS).any(|a| g.step(w[0], a) == Some(w[1])));
                    assert_eq!(s.next(i, w[0]), Some(w[1]));
                }
                assert_eq!(s.next(i, goals[i]), None);
            }
            // The count kept through the rounds' removals and additions is the count
            // of the final paths registered from scratch, in any order.
            let mut t = CollisionTable::default();
            t.reset(g.cells());
            for i in (0..starts.len()).rev() {
                t.add(i as u32, s.path(i));
            }
            assert_eq!(t.collisions, s.collisions(), "instance {k}");
        }
    }

    #[test]
    fn two_agents_heading_the_same_way_spread_over_two_lanes() {
        // Two lanes, both agents start and end on the top one: the shortest paths
        // share every cell a step apart (no collision), but head-on agents would
        // collide on one lane, so the scatter sends one down the other lane.
        let g = Grid::from_ascii("........\n........\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(0, 7)];
        let goals = [g.cell(0, 7), g.cell(0, 0)];
        let (s, _) = build(&g, &starts, &goals, 1);
        assert_eq!(s.collisions(), 0);
        let lower = |i: usize| s.path(i).iter().any(|&c| (0..8).any(|x| c == g.cell(1, x)));
        assert!(lower(0) || lower(1), "{:?} {:?}", s.path(0), s.path(1));
        // The table counted what it says: re-registering a path adds its collisions.
        let mut t = s.table.clone();
        t.remove(0, s.path(0));
        assert_eq!(t.collisions, 0);
        assert_eq!(t.path_cost(s.path(0)), 0);
        let straight: Vec<Cell> = (0..8).map(|c| g.cell(0, c)).collect();
        let reverse: Vec<Cell> = straight.iter().rev().copied().collect();
        let mut t = CollisionTable::default();
        t.reset(g.cells());
        t.add(0, &straight);
        t.add(1, &reverse);
        assert!(t.collisions >= 1, "head-on on one lane collides");
        t.remove(1, &reverse);
        assert_eq!(t.collisions, 0);
    }

    #[test]
    fn the_same_stream_gives_the_same_paths_and_a_deadline_stops_the_build() {
        let mut rng = Rng::from_keys(&[8]);
        let g = random_grid(20, 20, 0.2, Placement::Exact, &mut rng).unwrap();
        let (starts, goals) = random_agents(&g, 60, &mut rng).unwrap();
        let (a, d) = build(&g, &starts, &goals, 3);
        let (b, _) = build(&g, &starts, &goals, 3);
        assert_eq!(a.next, b.next);
        let mut s = Scatter::default();
        let mut calls = 0;
        let mut expired = || {
            calls += 1;
            calls > 5
        };
        assert!(!s.build(
            &g,
            &d,
            &starts,
            &goals,
            &mut Rng::from_keys(&[3]),
            &mut expired
        ));
    }
}
