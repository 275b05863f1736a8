//! Iterative refinement of a plan's sum of costs (Okumura, Tamura and Défago, "Iterative
//! Refinement for Real-Time Multi-Robot Path Planning", IROS 2021; the refiners that
//! lacam3 runs beside LaCAM*, "Engineering LaCAM*", AAMAS 2024; a large-neighbourhood
//! search in the sense of MAPF-LNS, Li et al., IJCAI 2021).
//!
//! The plan is held as one path per agent, from its start to its arrival (the timestep
//! from which it stays on its goal; its cost, as POGEMA and lacam3 count the sum of
//! costs). A pass shuffles the agents and takes them in groups of a random size: a
//! group's paths are removed and re-planned one agent after the other by space-time A*
//! around every other path (vertex and swap conflicts, agents resting on their goals),
//! each arriving as early as it can; the new paths replace the old ones when their sum
//! is not larger. Every accepted step keeps the plan valid and its sum of costs never
//! rises. No path may end later than the plan's makespan when it was loaded, so the
//! makespan never rises either (a step limit that the plan met stays met).
//!
//! Memory: the space-time table holds one entry per (timestep, cell) up to the makespan;
//! a plan for which it would exceed [`MAX_TABLE`] entries is not refined.
//!
//! Randomness comes from the caller's stream, so with the same plan and stream the
//! passes give the same result.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::rng::Rng;

/// Most (timestep, cell) entries of the space-time table: one u32 and one bit each,
/// 136 MiB (a 256x256 map up to 512 timesteps).
pub const MAX_TABLE: usize = 1 << 25;

/// Group sizes are drawn from 1..=MAX_GROUP, at most a quarter of the agents (lacam3's
/// refiners draw from the same range).
pub const MAX_GROUP: usize = 30;

/// Without a time budget, refinement alone stops after this many whole passes in a row
/// that lowered nothing (groups are drawn afresh each pass, so a pass after an idle one
/// may still find something: under a time budget it goes on to the end).
pub const IDLE_PASSES: u32 = 8;

/// An open node of the A*: (f, h, index in the node arena), popped lowest f first and,
/// among equal f, nearest the goal first.
type OpenNode = Reverse<(u32, u32, u32)>;

#[derive(Debug, Clone, Copy)]
struct Node {
    cell: Cell,
    t: u32,
    parent: u32,
}

/// The plan being refined and the search scratch; keep one and reuse it.
#[derive(Debug, Clone, Default)]
pub struct IterativeRefinement {
    cells: usize,
    /// Latest arrival a path may have: the makespan of the plan when loaded.
    horizon: usize,
    /// `occ[t * cells + c]`: the agent on cell c at timestep t, for t up to its arrival.
    occ: Vec<u32>,
    /// Per cell: the agent that rests there from its arrival on (NONE: none).
    rest: Vec<u32>,
    goals: Vec<Cell>,
    /// Agent i's path, start first, arrival last (`paths[i].len() - 1` is its cost).
    paths: Vec<Vec<Cell>>,
    soc: u64,
    /// The current pass: agents in shuffled order, the next group's first index in it,
    /// and the group size.
    order: Vec<u32>,
    next: usize,
    group: usize,
    /// A*: a bit per (timestep, cell) reached in the current search, its nodes and
    /// open list.
    seen: Vec<u64>,
    /// Words of `seen` set by the current search, cleared before the next.
    seen_words: Vec<u32>,
    nodes: Vec<Node>,
    heap: BinaryHeap<OpenNode>,
    /// A group's old paths while its new ones are tried.
    kept: Vec<Vec<Cell>>,
    /// Whole passes in a row that lowered nothing (sum of costs or makespan), and the
    /// plan's (makespan, sum) when the current pass began.
    pub idle_passes: u32,
    pass_start: (usize, u64),
}

impl IterativeRefinement {
    /// Take the plan `configs` (`steps` configurations of `goals.len()` cells, start
    /// first, every agent on its goal in the last). False, leaving nothing loaded, when
    /// the space-time table would exceed [`MAX_TABLE`].
    pub fn load(&mut self, grid: &Grid, goals: &[Cell], configs: &[Cell], steps: usize) -> bool {
        let n = goals.len();
        // The table is emptied path by path (a new best plan is loaded often, and the
        // table can be large), wholly only for another map.
        if self.cells == grid.cells() {
            let paths = std::mem::take(&mut self.paths);
            for (i, p) in paths.iter().enumerate() {
                if !p.is_empty() {
                    self.clear(i as u32, p);
                }
            }
        } else {
            self.cells = grid.cells();
            self.occ.clear();
            self.rest.clear();
        }
        self.paths.clear();
        self.goals.clear();
        self.soc = 0;
        if n == 0 || steps == 0 || steps.saturating_mul(self.cells) > MAX_TABLE {
            return false;
        }
        self.horizon = steps - 1;
        self.goals.extend_from_slice(goals);
        if self.occ.len() < steps * self.cells {
            self.occ.resize(steps * self.cells, NONE);
        }
        self.rest.resize(self.cells, NONE);
        for &w in &self.seen_words {
            self.seen[w as usize] = 0;
        }
        self.seen_words.clear();
        let words = (steps * self.cells).div_ceil(64);
        if self.seen.len() < words {
            self.seen.resize(words, 0);
        }
        self.paths.resize(n, Vec::new());
        for i in 0..n {
            // Arrival: the first timestep from which the agent stays on its goal.
            let mut arrival = steps - 1;
            while arrival > 0 && configs[(arrival - 1) * n + i] == goals[i] {
                arrival -= 1;
            }
            let path = &mut self.paths[i];
            path.extend((0..=arrival).map(|t| configs[t * n + i]));
        }
        for i in 0..n {
            self.soc += (self.paths[i].len() - 1) as u64;
            let path = std::mem::take(&mut self.paths[i]);
            self.enroll(i as u32, &path);
            self.paths[i] = path;
        }
        self.order.clear();
        self.next = 0;
        self.idle_passes = 0;
        true
    }

    /// Whether a plan is loaded.
    pub fn loaded(&self) -> bool {
        !self.paths.is_empty()
    }

    /// Sum of the agents' arrivals.
    pub fn soc(&self) -> u64 {
        self.soc
    }

    /// The plan's makespan (latest arrival).
    pub fn makespan(&self) -> usize {
        self.paths.iter().map(|p| p.len() - 1).max().unwrap_or(0)
    }

    /// Agent i's path, start first, arrival last.
    pub fn path(&self, i: usize) -> &[Cell] {
        &self.paths[i]
    }

    /// The plan as configurations (start first, `makespan + 1` of them) into `out`.
    pub fn write_configs(&self, out: &mut Vec<Cell>) {
        let n = self.paths.len();
        let steps = self.makespan() + 1;
        out.clear();
        out.resize(steps * n, NONE);
        for (i, p) in self.paths.iter().enumerate() {
            for t in 0..steps {
                out[t * n + i] = p[t.min(p.len() - 1)];
            }
        }
    }

    /// Refine the plan `configs` (configurations of `goals.len()` cells, start first,
    /// every agent on its goal in the last) in place: passes until `deadline`, or without
    /// one until [`IDLE_PASSES`] in a row lower nothing, or until an interruption;
    /// unchanged when it is too large to refine or nothing got lower.
    pub fn refine_configs(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        goals: &[Cell],
        configs: &mut Vec<Cell>,
        rng: &mut Rng,
        deadline: Option<std::time::Instant>,
    ) {
        let steps = configs.len() / goals.len().max(1);
        if !self.load(grid, goals, configs, steps) {
            return;
        }
        let before = self.soc;
        let mut stop = || {
            crate::interrupt::requested()
                || deadline.is_some_and(|d| std::time::Instant::now() >= d)
        };
        let mut abort = stop;
        while !stop() && (deadline.is_some() || self.idle_passes < IDLE_PASSES) {
            self.run_pass(grid, dist, rng, &mut stop, &mut abort);
        }
        if self.soc < before {
            self.write_configs(configs);
        }
    }

    /// Re-plan groups until `stop` says so (asked between groups) or the current pass
    /// ends; `abort` ends a group's searches too (a deadline: the group is then put
    /// back).
    pub fn run_pass(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        rng: &mut Rng,
        stop: &mut dyn FnMut() -> bool,
        abort: &mut dyn FnMut() -> bool,
    ) {
        if !self.loaded() {
            return;
        }
        let n = self.paths.len();
        if self.next == 0 {
            self.pass_start = (self.makespan(), self.soc);
            self.order.clear();
            self.order.extend(0..n as u32);
            rng.shuffle(&mut self.order);
            let most = MAX_GROUP.min(n / 4).max(1);
            self.group = 1 + rng.below(most as u64) as usize;
        }
        while self.next + self.group <= n {
            if stop() {
                break;
            }
            let (a, b) = (self.next, self.next + self.group);
            self.next = b;
            self.refine_group(grid, dist, a, b, abort);
        }
        if self.next + self.group > n {
            self.next = 0;
            let (m, s) = self.pass_start;
            let lowered = self.soc < s || self.makespan() < m;
            self.idle_passes = if lowered { 0 } else { self.idle_passes + 1 };
        }
    }

    /// Re-plan the agents `order[a..b]` in that order; keep the new paths when their sum
    /// is at most the old one's, else put the old ones back.
    fn refine_group(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        a: usize,
        b: usize,
        abort: &mut dyn FnMut() -> bool,
    ) {
        let mut old_cost = 0u64;
        self.kept.clear();
        for k in a..b {
            let i = self.order[k];
            let path = std::mem::take(&mut self.paths[i as usize]);
            self.clear(i, &path);
            old_cost += (path.len() - 1) as u64;
            self.kept.push(path);
        }
        // Lower bounds of the agents still to plan, so each search is cut at what the
        // group can still afford.
        let mut left_lb: u64 = (a..b)
            .map(|k| {
                let i = self.order[k] as usize;
                dist.dist(i, self.kept[k - a][0]) as u64
            })
            .sum();
        let mut new_cost = 0u64;
        let mut ok = true;
        for k in a..b {
            let i = self.order[k] as usize;
            let start = self.kept[k - a][0];
            left_lb -= dist.dist(i, start) as u64;
            let Some(bound) = old_cost.checked_sub(new_cost + left_lb) else {
                ok = false;
                break;
            };
            match self.plan_one(
                grid,
                dist,
                i,
                start,
                bound.min(u32::MAX as u64) as u32,
                abort,
            ) {
                Some(path) => {
                    new_cost += (path.len() - 1) as u64;
                    self.enroll(i as u32, &path);
                    self.paths[i] = path;
                }
                None => {
                    ok = false;
                    break;
                }
            }
        }
        if ok && new_cost <= old_cost {
            self.soc = self.soc - old_cost + new_cost;
            return;
        }
        // Every new path leaves the table before an old one returns: an old path may
        // cross a new path of a later agent of the group.
        for k in a..b {
            let i = self.order[k];
            let path = std::mem::take(&mut self.paths[i as usize]);
            if !path.is_empty() {
                self.clear(i, &path);
            }
        }
        for k in a..b {
            let i = self.order[k];
            let old = std::mem::take(&mut self.kept[k - a]);
            self.enroll(i, &old);
            self.paths[i as usize] = old;
        }
    }

    fn enroll(&mut self, i: u32, path: &[Cell]) {
        for (t, &c) in path.iter().enumerate() {
            self.occ[t * self.cells + c as usize] = i;
        }
        self.rest[*path.last().expect("a path") as usize] = i;
    }

    fn clear(&mut self, i: u32, path: &[Cell]) {
        for (t, &c) in path.iter().enumerate() {
            let o = &mut self.occ[t * self.cells + c as usize];
            debug_assert_eq!(*o, i);
            *o = NONE;
        }
        let r = &mut self.rest[*path.last().expect("a path") as usize];
        debug_assert_eq!(*r, i);
        *r = NONE;
    }

    /// Mark (timestep, cell) entry `s` as reached by the current search.
    fn mark(&mut self, s: usize) {
        let w = &mut self.seen[s >> 6];
        if *w == 0 {
            self.seen_words.push((s >> 6) as u32);
        }
        *w |= 1 << (s & 63);
    }

    /// Another agent is on `c` at timestep t (on its path, or resting there).
    fn taken(&self, c: Cell, t: usize) -> bool {
        if self.occ[t * self.cells + c as usize] != NONE {
            return true;
        }
        let r = self.rest[c as usize];
        r != NONE && self.paths[r as usize].len() - 1 <= t
    }

    /// The move `from -> to` between t and t + 1 meets another agent coming the other
    /// way.
    fn swaps(&self, from: Cell, to: Cell, t: usize) -> bool {
        let j = self.occ[t * self.cells + to as usize];
        j != NONE && self.paths[j as usize].get(t + 1) == Some(&from)
    }

    /// Space-time A* for agent i from `start` at 0 to its goal, arriving as early as it
    /// can (at the latest `bound` and the horizon), then resting there undisturbed.
    /// None when no such path exists or `abort` says so.
    fn plan_one(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        i: usize,
        start: Cell,
        bound: u32,
        abort: &mut dyn FnMut() -> bool,
    ) -> Option<Vec<Cell>> {
        let goal = self.goals[i];
        if self.rest[goal as usize] != NONE {
            return None;
        }
        // The agent may stop on its goal only after every other agent has left it.
        let cells = self.cells;
        let free_from = (0..=self.horizon)
            .rev()
            .find(|&t| self.occ[t * cells + goal as usize] != NONE)
            .map_or(0, |t| t + 1);
        let limit = (self.horizon as u32).min(bound);
        let h0 = dist.dist(i, start);
        if h0 > limit || free_from as u32 > limit || self.taken(start, 0) {
            return None;
        }
        for &w in &self.seen_words {
            self.seen[w as usize] = 0;
        }
        self.seen_words.clear();
        self.nodes.clear();
        self.heap.clear();
        self.nodes.push(Node {
            cell: start,
            t: 0,
            parent: NONE,
        });
        self.mark(start as usize);
        self.heap.push(Reverse((h0, h0, 0)));
        let mut pops = 0u32;
        while let Some(Reverse((_, _, k))) = self.heap.pop() {
            pops += 1;
            if pops.is_multiple_of(1024) && abort() {
                return None;
            }
            let Node { cell, t, .. } = self.nodes[k as usize];
            if cell == goal && t as usize >= free_from {
                let mut path = vec![NONE; t as usize + 1];
                let mut k = k;
                while k != NONE {
                    let nd = self.nodes[k as usize];
                    path[nd.t as usize] = nd.cell;
                    k = nd.parent;
                }
                return Some(path);
            }
            let t1 = t as usize + 1;
            if t1 > limit as usize {
                continue;
            }
            for a in 0..NUM_ACTIONS {
                let Some(to) = grid.step(cell, a) else {
                    continue;
                };
                let h = dist.dist(i, to);
                let f = t1 as u32 + h;
                if f > limit {
                    continue;
                }
                let s = t1 * cells + to as usize;
                if self.seen[s >> 6] & (1 << (s & 63)) != 0
                    || self.taken(to, t1)
                    || self.swaps(cell, to, t as usize)
                {
                    continue;
                }
                self.mark(s);
                self.nodes.push(Node {
                    cell: to,
                    t: t1 as u32,
                    parent: k,
                });
                self.heap.push(Reverse((f, h, self.nodes.len() as u32 - 1)));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::random_agents;
    use crate::lacam::{Budget, Lacam, Options};
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;

    fn random_instance(seed: u64, n: usize) -> (Grid, Vec<Cell>, Vec<Cell>) {
        let mut rng = Rng::from_keys(&[seed, 7]);
        let g = random_grid(16, 16, 0.2, Placement::Exact, &mut rng).unwrap();
        let (starts, goals) = random_agents(&g, n, &mut rng).unwrap();
        (g, starts, goals)
    }

    /// Refinement keeps every plan valid, never raises the sum of costs or the
    /// makespan, and lowers the sum of costs of LaCAM's first plans.
    #[test]
    fn passes_keep_the_plan_valid_and_lower_its_sum_of_costs() {
        let (mut lowered, mut tried) = (0, 0);
        for seed in 0..12u64 {
            let (g, starts, goals) = random_instance(seed, 40);
            let mut dist = DistTable::default();
            dist.rebuild(&g, &goals);
            let mut lacam = Lacam {
                options: Options::CLASSIC,
                ..Lacam::default()
            };
            let mut rng = Rng::from_keys(&[seed]);
            let out = lacam.solve(&g, &dist, &starts, &goals, &mut rng, Budget::default());
            if out.status != crate::lacam::Status::Solved {
                continue;
            }
            tried += 1;
            let steps = lacam.plan_steps();
            let configs: Vec<Cell> = (0..steps)
                .flat_map(|t| lacam.plan_config(t).to_vec())
                .collect();
            let mut r = IterativeRefinement::default();
            assert!(r.load(&g, &goals, &configs, steps));
            let soc0 = r.soc();
            let mut last = soc0;
            for _ in 0..6 {
                r.run_pass(&g, &dist, &mut rng, &mut || false, &mut || false);
                assert!(r.soc() <= last);
                last = r.soc();
                let mut out = Vec::new();
                r.write_configs(&mut out);
                let plan: Vec<Vec<Cell>> = out.chunks(goals.len()).map(|c| c.to_vec()).collect();
                validate_solution(&g, &starts, Some(&goals), &plan).expect("valid refined plan");
                assert!(plan.len() <= steps);
                let soc: u64 = (0..goals.len()).map(|i| (r.path(i).len() - 1) as u64).sum();
                assert_eq!(soc, r.soc());
            }
            if r.soc() < soc0 {
                lowered += 1;
            }
        }
        assert!(
            tried >= 6 && lowered * 10 >= tried * 9,
            "lowered {lowered} of {tried}"
        );
    }
}
