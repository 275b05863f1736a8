//! Congestion-aware guide paths for PIBT in lifelong MAPF.
//!
//! PIBT alone sends every agent down its shortest path, so in a warehouse the trips
//! between shelf rows meet head-on in the same corridors and throughput saturates (POGEMA's
//! warehouse: 2.9 goals per timestep at 192 agents, where Follower reaches 3.9). As
//! Follower plans each agent's route around the cells other agents' routes use (Skrynnik
//! et al., "Learn to Follow: Decentralized Lifelong Multi-agent Pathfinding via Planning
//! and Learning", AAAI 2024), and as LaCAM*'s space-utilization scatter does for one-shot
//! MAPF, every agent here keeps a guide path to its goal: a cheapest path where entering a
//! cell costs one step plus `WEIGHT / 4` per other guide path still ahead through it,
//! within the agent's distance plus `MARGIN`. PIBT tries the guide's next cell first and
//! the rest by distance (`GuideOrder`), so agents spread over parallel corridors and
//! queue behind each other instead of pushing back and forth. A guide is re-planned when
//! its agent gets a new goal or leaves it (pushed aside); cells are released as the agent
//! passes them. Guides are a function of the episode alone (cleared on every reset).

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::interrupt;
use crate::pibt::{put_first, CandidateOrder, DistOrder};
use crate::rng::Rng;

/// Extra cost of entering a cell, in quarter steps, per other guide still ahead through
/// it (2: half a step; 1-8 measured on POGEMA's warehouse within 2% of each other at 192
/// agents, docs/results.md).
pub const WEIGHT: u32 = 2;
/// Cells more than this far beyond the agent's distance from its position are not
/// searched (as lacam3's scatter margin).
pub const MARGIN: u32 = 16;

/// Trips from this distance on search with the distance heuristic (`Guides::plan`): on
/// POGEMA's warehouse (trips of about 30) the plain Dijkstra was 25% faster.
pub const AIM_FROM: u32 = 64;

/// Every agent's guide path, the cursor on it, and how many guides still use each cell.
#[derive(Debug, Clone, Default)]
pub struct Guides {
    paths: Vec<Vec<Cell>>,
    cursor: Vec<usize>,
    goal: Vec<Cell>,
    heat: Vec<u32>,
    /// Search scratch: cost and parent per cell, the cells set, the open list (f, cost, cell).
    cost: Vec<u32>,
    parent: Vec<Cell>,
    touched: Vec<Cell>,
    heap: BinaryHeap<Reverse<(u32, u32, Cell)>>,
}

impl Guides {
    /// Forget every guide (a new episode).
    pub fn clear(&mut self) {
        self.paths.iter_mut().for_each(Vec::clear);
        self.cursor.iter_mut().for_each(|c| *c = 0);
        self.goal.iter_mut().for_each(|g| *g = NONE);
        self.heat.iter_mut().for_each(|h| *h = 0);
    }

    /// Bring the guides up to date with this timestep's positions and goals: advance
    /// along them, re-plan those whose goal changed or whose agent left them.
    pub fn update(&mut self, grid: &Grid, dist: &DistTable, pos: &[Cell], goals: &[Cell]) {
        let n = pos.len();
        if self.paths.len() != n || self.heat.len() != grid.cells() {
            *self = Guides {
                paths: vec![Vec::new(); n],
                cursor: vec![0; n],
                goal: vec![NONE; n],
                heat: vec![0; grid.cells()],
                cost: vec![u32::MAX; grid.cells()],
                parent: vec![NONE; grid.cells()],
                ..Guides::default()
            };
        }
        for i in 0..n {
            let (path, k) = (&self.paths[i], self.cursor[i]);
            let here = path.get(k) == Some(&pos[i]);
            let moved_on = path.get(k + 1) == Some(&pos[i]);
            if self.goal[i] == goals[i] && (here || moved_on) {
                if moved_on {
                    self.heat[path[k] as usize] -= 1;
                    self.cursor[i] = k + 1;
                }
                continue;
            }
            for &v in &self.paths[i][k.min(self.paths[i].len())..] {
                self.heat[v as usize] -= 1;
            }
            self.plan(grid, dist, i, pos[i], goals[i]);
            for &v in &self.paths[i] {
                self.heat[v as usize] += 1;
            }
            self.cursor[i] = 0;
            self.goal[i] = goals[i];
            if interrupt::requested() {
                // Ctrl-C (the caller's result is dropped; the binding raises): this
                // search may have been cut, so no goal and the next update re-plans it,
                // as it does the guides after it (they keep their old goals).
                self.goal[i] = NONE;
                return;
            }
        }
    }

    /// The cheapest path from `from` to agent `i`'s goal `to` under the congestion
    /// costs; the guide is `[from]` alone when the goal is out of reach within the
    /// margin. An A* with 4 x the distance to the goal as its heuristic (consistent: a
    /// step costs at least 4 quarter steps), run through every cell of f at most the
    /// optimum, with each cell's parent the least (cost, cell) among its predecessors on
    /// a cheapest path: exactly the path a Dijkstra from `from` that stops at `to` finds
    /// (it pops cells in (cost, cell) order, so the first of those sets the parent),
    /// while searching only around the cheapest paths instead of every cell within
    /// reach of the margin (a whole half disc of a long trip's radius on a large map).
    /// Short trips keep the heuristic at 0 (the Dijkstra itself): there the cells of f
    /// at most the optimum are most of the disc anyway, and the heuristic only costs.
    fn plan(&mut self, grid: &Grid, dist: &DistTable, i: usize, from: Cell, to: Cell) {
        let k = if dist.dist(i, from) >= AIM_FROM { 4 } else { 0 };
        self.search(grid, dist, i, from, to, k);
    }

    /// `plan`'s search with the heuristic k x the distance (k 0 or 4).
    fn search(&mut self, grid: &Grid, dist: &DistTable, i: usize, from: Cell, to: Cell, k: u32) {
        for &v in &self.touched {
            self.cost[v as usize] = u32::MAX;
            self.parent[v as usize] = NONE;
        }
        self.touched.clear();
        self.heap.clear();
        let d_from = dist.dist(i, from);
        let limit = d_from.saturating_add(MARGIN);
        self.cost[from as usize] = 0;
        self.touched.push(from);
        self.heap.push(Reverse((d_from.saturating_mul(k), 0, from)));
        let mut best = u32::MAX;
        let mut popped = 0u32;
        while let Some(Reverse((f, c, v))) = self.heap.pop() {
            if f > best {
                break;
            }
            // Ctrl-C: one guide's search on a large map with lazy fields takes seconds
            // (each cell it reaches may cost a field's search)
            popped = popped.wrapping_add(1);
            if popped.is_multiple_of(64) && interrupt::requested() {
                break;
            }
            if c > self.cost[v as usize] {
                continue;
            }
            if v == to {
                best = c;
                continue;
            }
            for a in 1..NUM_ACTIONS {
                let Some(u) = grid.step(v, a) else { continue };
                let d = dist.dist(i, u);
                if d > limit {
                    continue;
                }
                let nc = c + 4 + WEIGHT * self.heat[u as usize];
                let old = self.cost[u as usize];
                if nc < old {
                    if old == u32::MAX {
                        self.touched.push(u);
                    }
                    self.cost[u as usize] = nc;
                    self.parent[u as usize] = v;
                    self.heap.push(Reverse((nc + k * d, nc, u)));
                } else if nc == old {
                    let p = self.parent[u as usize];
                    if (c, v) < (self.cost[p as usize], p) {
                        self.parent[u as usize] = v;
                    }
                }
            }
        }
        let p = &mut self.paths[i];
        p.clear();
        if self.cost[to as usize] == u32::MAX {
            p.push(from);
            return;
        }
        let mut v = to;
        while v != from {
            p.push(v);
            v = self.parent[v as usize];
        }
        p.push(from);
        p.reverse();
    }

    /// Agent `i`'s next cell on its guide (None at its end).
    pub fn next(&self, i: usize) -> Option<Cell> {
        self.paths[i].get(self.cursor[i] + 1).copied()
    }

    /// Agent `i`'s guide from its current cell on (for tests).
    pub fn ahead(&self, i: usize) -> &[Cell] {
        &self.paths[i][self.cursor[i].min(self.paths[i].len())..]
    }

    /// Guides still ahead through `cell` (for tests).
    pub fn heat(&self, cell: Cell) -> u32 {
        self.heat[cell as usize]
    }
}

/// PIBT's candidate order with guides: the guide's next cell first, then PIBT's own
/// distance order (`DistOrder`, its tie-breaks drawn from `rng`).
pub struct GuideOrder<'a> {
    pub grid: &'a Grid,
    pub dist: &'a DistTable,
    pub rng: &'a mut Rng,
    pub guides: &'a Guides,
}

impl CandidateOrder for GuideOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let mut inner = DistOrder {
            grid: self.grid,
            dist: self.dist,
            rng: &mut *self.rng,
        };
        let len = inner.order(i, from, out);
        if let Some(v) = self.guides.next(i) {
            put_first(&mut out[..len], v);
        }
        len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::random_agents;
    use crate::mapgen::{random_grid, Placement};

    /// The A* (k = 4) finds exactly the Dijkstra's (k = 0) guide, under random heat, on
    /// random maps, for trips of every length (`plan`'s choice of k is speed alone).
    #[test]
    fn the_a_star_guide_is_the_dijkstra_guide() {
        let mut rng = Rng::from_keys(&[11]);
        let mut compared = 0;
        for map in 0..12 {
            let (h, w) = (12 + map % 5 * 6, 12 + map % 4 * 7);
            let g = random_grid(
                h,
                w,
                0.1 + 0.05 * (map % 4) as f64,
                Placement::Exact,
                &mut rng,
            )
            .unwrap();
            let (pos, goals) = random_agents(&g, 24, &mut rng).unwrap();
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            let mut guides = Guides::default();
            guides.update(&g, &d, &pos, &goals);
            for v in 0..g.cells() {
                guides.heat[v] = rng.below(4) as u32 * (rng.below(3) as u32);
            }
            for i in 0..pos.len() {
                guides.search(&g, &d, i, pos[i], goals[i], 0);
                let dijkstra = guides.paths[i].clone();
                guides.search(&g, &d, i, pos[i], goals[i], 4);
                assert_eq!(guides.paths[i], dijkstra, "map {map} agent {i}");
                compared += (dijkstra.len() > 1) as usize;
            }
        }
        assert!(compared > 200, "only {compared} guides compared");
    }

    /// Guides are paths from each agent's cell to its goal over free cells, and the
    /// heat is exactly the count of guides still ahead through each cell, also after
    /// agents move on, leave their guides and get new goals.
    #[test]
    fn guides_are_paths_and_heat_counts_them() {
        let mut rng = Rng::from_keys(&[3]);
        let g = random_grid(16, 16, 0.2, Placement::Exact, &mut rng).unwrap();
        let (mut pos, mut goals) = random_agents(&g, 30, &mut rng).unwrap();
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut guides = Guides::default();
        for t in 0..40 {
            guides.update(&g, &d, &pos, &goals);
            let mut heat = vec![0u32; g.cells()];
            for i in 0..pos.len() {
                let p = guides.ahead(i);
                assert_eq!(p[0], pos[i], "t {t} agent {i}");
                assert_eq!(*p.last().unwrap(), goals[i], "t {t} agent {i}");
                for w in p.windows(2) {
                    assert!((1..NUM_ACTIONS).any(|a| g.step(w[0], a) == Some(w[1])));
                }
                for &v in p {
                    heat[v as usize] += 1;
                }
            }
            for c in 0..g.cells() as Cell {
                assert_eq!(guides.heat(c), heat[c as usize], "t {t} cell {c}");
            }
            // every third agent follows its guide, the others jump to a neighbour or
            // stay; now and then an agent gets a new goal
            for i in 0..pos.len() {
                if i % 3 == t % 3 {
                    if let Some(v) = guides.next(i) {
                        pos[i] = v;
                    }
                } else if let Some(v) = g.step(pos[i], 1 + (t + i) % 4) {
                    pos[i] = v;
                }
            }
            if t % 5 == 0 {
                goals.swap(0, 1);
                d.rebuild(&g, &goals);
            }
        }
    }
}
