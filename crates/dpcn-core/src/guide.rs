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
//! its agent gets a new goal or leaves it (pushed aside; one cell off a long guide, it
//! steps back onto it instead, `REJOIN_FROM`); cells are released as the agent
//! passes them. Guides are a function of the episode alone (cleared on every reset).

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

/// An agent pushed one cell off a guide with at least this many cells still ahead steps
/// back onto it instead of re-planning (`Guides::update`). A guide's search covers an
/// ellipse around the whole trip, so on a large map re-planning the long trips of the
/// agents pushed aside was most of a later timestep, for a route one or two steps
/// shorter; below this (every trip on POGEMA's maps) guides re-plan as before.
pub const REJOIN_FROM: usize = 512;

/// Trips from this distance on search with the distance heuristic (`Guides::plan`): on
/// POGEMA's warehouse (trips of about 30) the plain Dijkstra was 25% faster.
pub const AIM_FROM: u32 = 64;

/// Trips from this distance on search greedily (`Guides::plan`): their heuristic is
/// inflated to `INFLATED` quarter steps a move (a weighted A*, Pohl 1970, weight 1.5),
/// and the first path that reaches the goal is the guide, at most 1.5 times the
/// cheapest. The exact search of such a trip under congestion covers most of an ellipse
/// around it; the weighted one halved the first timestep of 2,000 agents on
/// iron_harvest. (At 10,000 agents there a move costs about three times what it credits,
/// and it gains nothing: docs/solve.md.) Every trip on POGEMA's maps is shorter.
pub const INFLATE_FROM: u32 = 512;
/// The inflated heuristic's quarter steps a move (4: the exact A*'s).
pub const INFLATED: u32 = 6;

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
    /// Expanded already (read by the inflated search alone, which never reopens a cell).
    closed: Vec<bool>,
    touched: Vec<Cell>,
    open: Buckets,
}

/// The search's open list: a bucket per f (quarter steps from the first), each a
/// stack of (cost, cell). f never falls below the last one popped (the heuristic is
/// consistent; the inflated one's lower f go in the bucket popped next), and which of
/// the cells of one f comes first does not change the guide (see `Guides::plan`), so
/// this pops what a binary heap would, in O(1) (the heap's pops were a third of a long
/// guide's search).
#[derive(Debug, Clone, Default)]
struct Buckets {
    buckets: Vec<Vec<(u32, Cell)>>,
    base: u32,
    /// The bucket popped from last; those below it are empty.
    at: usize,
    /// Buckets in use since the last `clear` (the ones to empty).
    used: usize,
}

impl Buckets {
    fn clear(&mut self, base: u32) {
        for b in &mut self.buckets[..self.used] {
            b.clear();
        }
        (self.base, self.at, self.used) = (base, 0, 0);
    }

    fn push(&mut self, f: u32, cost: u32, cell: Cell) {
        // f below the bucket popped last (an inflated heuristic, or a landmark bound past
        // u16 that falls by more than one a move) goes in that bucket: popped next
        let k = (f.saturating_sub(self.base) as usize).max(self.at);
        if k >= self.buckets.len() {
            self.buckets.resize_with(k + 1, Vec::new);
        }
        self.buckets[k].push((cost, cell));
        self.used = self.used.max(k + 1);
    }

    /// The least f and one (cost, cell) of it.
    fn pop(&mut self) -> Option<(u32, u32, Cell)> {
        while self.at < self.used {
            if let Some((c, v)) = self.buckets[self.at].pop() {
                return Some((self.base + self.at as u32, c, v));
            }
            self.at += 1;
        }
        None
    }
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
    /// along them, re-plan those whose goal changed or whose agent left them (or lead
    /// the agent back, `REJOIN_FROM`).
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
                closed: vec![false; grid.cells()],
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
            if self.goal[i] == goals[i]
                && k > 0
                && path.len() - k >= REJOIN_FROM
                && adjacent(grid, pos[i], path[k])
            {
                // pushed aside from path[k]: the cell passed before it becomes this
                // one, so the guide leads back (a walk, each of its cells counted)
                self.paths[i][k - 1] = pos[i];
                self.heat[pos[i] as usize] += 1;
                self.cursor[i] = k - 1;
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
    /// margin. An A* with 4 x a consistent lower bound on the distance to the goal as
    /// its heuristic (a step costs at least 4 quarter steps), run through every cell of
    /// f at most the optimum, with each cell's parent the least (cost, cell) among its
    /// predecessors on a cheapest path: exactly the path a Dijkstra from `from` that
    /// stops at `to` finds (it pops cells in (cost, cell) order, so the first of those
    /// sets the parent), while searching only around the cheapest paths instead of
    /// every cell within reach of the margin (a whole half disc of a long trip's radius
    /// on a large map). Short trips keep the heuristic at 0 (the Dijkstra itself):
    /// there the cells of f at most the optimum are most of the disc anyway, and the
    /// heuristic only costs.
    ///
    /// Dense fields give the exact distance, for the heuristic and the margin. Lazy
    /// fields give it exactly only where their search has closed, which the cells beside
    /// the shortest paths are not (asking each cost a search of its own), so there the
    /// lazy fields' landmark bound (`lazy_field::Bound`) is both: the margin then prunes
    /// by the bound, a superset of the cells the exact margin keeps, so a guide on a
    /// large map costs at most what the dense one would. Trips past `INFLATE_FROM`
    /// take the weighted A*'s first way instead.
    fn plan(&mut self, grid: &Grid, dist: &DistTable, i: usize, from: Cell, to: Cell) {
        let d_from = dist.dist(i, from);
        let k = match d_from {
            d if d >= INFLATE_FROM => INFLATED,
            d if d >= AIM_FROM => 4,
            _ => 0,
        };
        match dist.bound_to(to) {
            Some(b) => self.search(grid, |u| b.at(u), d_from, i, from, to, k),
            None => self.search(grid, |u| dist.dist(i, u), d_from, i, from, to, k),
        }
    }

    /// `plan`'s search with the heuristic k x `d` (k 0, 4 or `INFLATED`; `d` the distance to agent
    /// `i`'s goal or a consistent lower bound on it, which the margin reads too), and
    /// `d_from` the exact distance at `from`.
    #[allow(clippy::too_many_arguments)]
    fn search(
        &mut self,
        grid: &Grid,
        d: impl Fn(Cell) -> u32,
        d_from: u32,
        i: usize,
        from: Cell,
        to: Cell,
        k: u32,
    ) {
        for &v in &self.touched {
            self.cost[v as usize] = u32::MAX;
            self.parent[v as usize] = NONE;
            self.closed[v as usize] = false;
        }
        self.touched.clear();
        self.paths[i].clear();
        if d_from == NONE {
            // out of reach: the search would only exhaust `from`'s region
            self.paths[i].push(from);
            return;
        }
        let limit = d_from + MARGIN;
        self.cost[from as usize] = 0;
        self.touched.push(from);
        let f0 = k * d(from);
        self.open.clear(f0);
        self.open.push(f0, 0, from);
        let mut best = u32::MAX;
        let mut popped = 0u32;
        while let Some((f, c, v)) = self.open.pop() {
            if f > best {
                break;
            }
            // Ctrl-C: one guide's search on a large map takes a while
            popped = popped.wrapping_add(1);
            if popped.is_multiple_of(64) && interrupt::requested() {
                break;
            }
            if c > self.cost[v as usize] || (k > 4 && self.closed[v as usize]) {
                continue;
            }
            self.closed[v as usize] = true;
            if v == to {
                best = c;
                if k > 4 {
                    break; // inflated: the first way there, not the cheapest
                }
                continue;
            }
            for a in 1..NUM_ACTIONS {
                let Some(u) = grid.step(v, a) else { continue };
                let du = d(u);
                if du > limit {
                    continue;
                }
                if k > 4 && self.closed[u as usize] {
                    continue; // weighted A* without reopening (each cell expanded once)
                }
                let nc = c + 4 + WEIGHT * self.heat[u as usize];
                let old = self.cost[u as usize];
                if nc < old {
                    if old == u32::MAX {
                        self.touched.push(u);
                    }
                    self.cost[u as usize] = nc;
                    self.parent[u as usize] = v;
                    self.open.push(nc + k * du, nc, u);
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

/// Whether two cells are one move apart.
fn adjacent(grid: &Grid, a: Cell, b: Cell) -> bool {
    let w = grid.width as Cell;
    (a / w).abs_diff(b / w) + (a % w).abs_diff(b % w) == 1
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
                let mut plan_with = |k| {
                    let d_from = d.dist(i, pos[i]);
                    guides.search(&g, |u| d.dist(i, u), d_from, i, pos[i], goals[i], k);
                    guides.paths[i].clone()
                };
                let dijkstra = plan_with(0);
                let a_star = plan_with(4);
                assert_eq!(a_star, dijkstra, "map {map} agent {i}");
                compared += (dijkstra.len() > 1) as usize;
            }
        }
        assert!(compared > 200, "only {compared} guides compared");
    }

    /// Trips past `INFLATE_FROM` take the weighted A*'s guide: a path from the agent to
    /// its goal over free cells, within the margin, costing at least the cheapest guide
    /// and at most 1.5 times it (weighted A* without reopening, a consistent heuristic
    /// inflated by 1.5), under random heat on long maps.
    #[test]
    fn long_trips_take_a_guide_within_the_weighted_bound() {
        let mut rng = Rng::from_keys(&[17]);
        let mut compared = 0;
        for map in 0..4 {
            let g = random_grid(6 + map, 900, 0.1, Placement::Exact, &mut rng).unwrap();
            let (mut pos, mut goals) = random_agents(&g, 8, &mut rng).unwrap();
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            // agent 0 goes from one end to the other
            let ends: Vec<Cell> = (0..g.cells() as Cell).filter(|&c| g.is_free(c)).collect();
            (pos[0], goals[0]) = (ends[0], *ends.last().unwrap());
            d.rebuild(&g, &goals);
            let mut guides = Guides::default();
            guides.update(&g, &d, &pos, &goals);
            for v in 0..g.cells() {
                guides.heat[v] = rng.below(3) as u32 * (rng.below(6) as u32);
            }
            let cost = |heat: &[u32], p: &[Cell]| -> u32 {
                p[1..].iter().map(|&v| 4 + WEIGHT * heat[v as usize]).sum()
            };
            for i in 0..pos.len() {
                let d_from = d.dist(i, pos[i]);
                if d_from == NONE || d_from < INFLATE_FROM {
                    continue;
                }
                guides.search(&g, |u| d.dist(i, u), d_from, i, pos[i], goals[i], 0);
                let exact = cost(&guides.heat, &guides.paths[i]);
                guides.plan(&g, &d, i, pos[i], goals[i]);
                let p = guides.paths[i].clone();
                assert_eq!((p[0], *p.last().unwrap()), (pos[i], goals[i]));
                for w in p.windows(2) {
                    assert!(adjacent(&g, w[0], w[1]) && g.is_free(w[1]));
                }
                assert!(p.iter().all(|&v| d.dist(i, v) <= d_from + MARGIN));
                let weighted = cost(&guides.heat, &p);
                assert!(
                    exact <= weighted && 2 * weighted <= 3 * exact,
                    "{exact} {weighted}"
                );
                compared += 1;
            }
        }
        assert!(compared >= 4, "only {compared} long trips");
    }

    /// With lazy distance fields a guide is exactly the Dijkstra's under the landmark
    /// bound (heuristic and margin): without heat the dense guide (a shortest path keeps
    /// within either margin), under random heat at most the dense guide's cost; on maps
    /// large enough for trips past `AIM_FROM`, and with a goal shared by two agents.
    #[test]
    fn lazy_fields_plan_the_bound_margin_guides() {
        let mut rng = Rng::from_keys(&[5]);
        let mut long = 0;
        let cost = |heat: &[u32], p: &[Cell]| -> u32 {
            p[1..].iter().map(|&v| 4 + WEIGHT * heat[v as usize]).sum()
        };
        for map in 0..6 {
            let (h, w) = (40 + map * 9, 60 + map % 3 * 11);
            let g = random_grid(h, w, 0.2, Placement::Exact, &mut rng).unwrap();
            let (pos, mut goals) = random_agents(&g, 40, &mut rng).unwrap();
            goals[1] = goals[0];
            let mut dense = DistTable::default();
            dense.rebuild(&g, &goals);
            let mut lazy = DistTable::default();
            lazy.rebuild_lazy(&g, &pos, &goals);
            assert!(lazy.is_lazy());
            let hot = (map % 2) as u32;
            let heat: Vec<u32> = (0..g.cells())
                .map(|_| hot * rng.below(2) as u32 * (rng.below(40) as u32))
                .collect();
            let (mut a, mut b) = (Guides::default(), Guides::default());
            a.update(&g, &dense, &pos, &goals);
            b.update(&g, &lazy, &pos, &goals);
            a.heat.clone_from(&heat);
            b.heat.clone_from(&heat);
            for i in 0..pos.len() {
                a.plan(&g, &dense, i, pos[i], goals[i]);
                b.plan(&g, &lazy, i, pos[i], goals[i]);
                let d_from = dense.dist(i, pos[i]);
                let bound = lazy.bound_to(goals[i]).unwrap();
                a.search(&g, |u| bound.at(u), d_from, i, pos[i], goals[i], 0);
                assert_eq!(b.paths[i], a.paths[i], "map {map} agent {i}");
                let dense_guide = {
                    a.plan(&g, &dense, i, pos[i], goals[i]);
                    a.paths[i].clone()
                };
                if hot == 0 {
                    assert_eq!(b.paths[i], dense_guide, "map {map} agent {i}");
                } else {
                    let (lz, dn) = (cost(&heat, &b.paths[i]), cost(&heat, &dense_guide));
                    assert!(lz <= dn, "map {map} agent {i}: {lz} > {dn}");
                }
                long += (d_from >= AIM_FROM) as usize;
            }
        }
        assert!(long > 20, "only {long} trips past AIM_FROM");
    }

    /// The margin itself, with lazy fields: on a ring with the goal 4 cells ahead and
    /// those cells hot, the guide goes the long way round where every cell of it is
    /// within `MARGIN` of the agent's distance by the bound (11 x 11), and the hot way
    /// where the ring's far corner is past it (17 x 17: 16 + 12 > 4 + 16 by Manhattan
    /// alone).
    #[test]
    fn lazy_fields_keep_a_detour_out_to_the_margin() {
        for (side, len) in [(11, 37), (17, 5)] {
            let mut rows = vec![".".repeat(side)];
            let wall = format!(".{}.", "@".repeat(side - 2));
            rows.extend((0..side - 2).map(|_| wall.clone()));
            rows.push(".".repeat(side));
            let g = Grid::from_ascii(&rows.join("\n")).unwrap();
            let (from, to) = (g.cell(0, 0), g.cell(0, 4));
            let mut lazy = DistTable::default();
            lazy.rebuild_lazy(&g, &[from], &[to]);
            let mut guides = Guides::default();
            guides.update(&g, &lazy, &[from], &[to]);
            for c in 1..4 {
                guides.heat[g.cell(0, c) as usize] = 100;
            }
            guides.plan(&g, &lazy, 0, from, to);
            let path = &guides.paths[0];
            assert_eq!(path.len(), len, "{side} x {side}: {path:?}");
            let bound = lazy.bound_to(to).unwrap();
            assert!(path.iter().all(|&v| bound.at(v) <= 4 + MARGIN));
        }
    }

    /// An agent pushed one cell off a long guide steps back onto it (the guide, its
    /// cells ahead and their heat unchanged), where one off a short guide re-plans.
    #[test]
    fn an_agent_pushed_off_a_long_guide_steps_back_onto_it() {
        // 3 x 700: agent 0's trip is 699 moves (a long guide), agent 1's 10 (a short one)
        let g = Grid::new(3, 700).unwrap();
        let goals = vec![g.cell(1, 699), g.cell(1, 12)];
        let mut pos = vec![g.cell(1, 0), g.cell(1, 2)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut guides = Guides::default();
        guides.update(&g, &d, &pos, &goals);
        let mut start = pos.clone();
        for _ in 0..2 {
            start.clone_from(&pos);
            for i in 0..2 {
                pos[i] = guides.next(i).unwrap();
            }
            guides.update(&g, &d, &pos, &goals);
        }
        let before = guides.ahead(0).to_vec();
        assert!(before.len() > REJOIN_FROM && guides.ahead(1).len() < REJOIN_FROM);
        // both pushed aside: to a neighbour off the guide and not the cell they came from
        let was0 = pos[0];
        for i in 0..2 {
            pos[i] = (1..NUM_ACTIONS)
                .filter_map(|a| g.step(pos[i], a))
                .find(|v| !guides.ahead(i).contains(v) && *v != start[i])
                .unwrap();
        }
        guides.update(&g, &d, &pos, &goals);
        // the long guide leads back to the cell it left, and goes on as before
        assert_eq!(guides.ahead(0)[0], pos[0]);
        assert_eq!(guides.ahead(0)[1..], before[..]);
        for c in 0..g.cells() as Cell {
            let n = (0..2).map(|i| guides.ahead(i).iter().filter(|&&v| v == c).count());
            assert_eq!(guides.heat(c), n.sum::<usize>() as u32, "cell {c}");
        }
        assert_eq!(guides.ahead(0)[1], was0);
        // the cell passed before was0 is now pos[0]
        assert_eq!(guides.cursor[0], 1);
        // the short one is planned again from where the agent stands (a new path)
        assert_eq!(guides.ahead(1)[0], pos[1]);
        assert_eq!(guides.cursor[1], 0);
        assert_eq!(guides.ahead(1).last(), Some(&goals[1]));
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
