//! LaCAM, lazy constraints addition search for MAPF (Okumura, AAAI 2023): the complete
//! planner of the core, the classical baseline and the imitation teacher
//! (docs/design.md, teachers).
//!
//! A depth-first search over configurations (every agent's cell at one timestep). A
//! high-level node holds a configuration; its successors are produced one at a time by
//! PIBT ([`PibtCore`], the same generator the expert uses) under low-level constraints
//! "agent i goes to cell v". The constraints of a node form a tree grown lazily,
//! breadth-first over the agents in the node's priority order: the root (no constraint)
//! gives PIBT's own choice, deeper constraints force the alternatives. Since the tree of
//! a node eventually lists every successor configuration and configurations already
//! explored are never re-created, the search ends: with a solution whenever one exists,
//! or having exhausted the reachable configurations (unsolvable). A node and a time
//! budget bound it in practice.
//!
//! Allocation: nodes live in flat arenas (configuration, priorities and order: n entries
//! each per node), constraints in one arena with per-node queues as linked lists, and the
//! explored set maps a configuration hash to a chain of nodes; nothing is allocated per
//! node beyond arena growth. Randomness (PIBT's tie-breaks, the order in which a
//! constraint's cells are tried) comes from the caller's stream, so a plan is a function
//! of (instance, start configuration, stream).

use std::collections::{HashMap, VecDeque};
use std::hash::{BuildHasherDefault, Hasher};
use std::time::Instant;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::pibt::{
    initial_priorities, priority_order, update_priority, CandidateOrder, DistOrder, PibtCore,
};
use crate::rng::Rng;

/// What ranks the generator's candidates node by node: PIBT's distance order alone
/// ([`DistRanker`]), or a shield's policy evaluated on each node's configuration.
pub trait NodeRanker {
    /// Node `node` with configuration `q` was created as a successor of `parent`, whose
    /// configuration is `from` (the root: `parent == NONE`, `from == q`). Called once per
    /// node, parents before children.
    fn node_created(&mut self, node: u32, parent: u32, from: &[Cell], q: &[Cell]);
    /// Re-rank agent `i`'s candidate cells from `from` at node `node`; `cells` holds
    /// PIBT's distance order on entry.
    fn rank(&mut self, node: u32, i: usize, from: Cell, cells: &mut [Cell], rng: &mut Rng);
}

/// PIBT's own order, unchanged (the classical LaCAM).
pub struct DistRanker;

impl NodeRanker for DistRanker {
    fn node_created(&mut self, _: u32, _: u32, _: &[Cell], _: &[Cell]) {}
    fn rank(&mut self, _: u32, _: usize, _: Cell, _: &mut [Cell], _: &mut Rng) {}
}

/// Limits of one search. Zero means "no limit" for either.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// High-level nodes (distinct configurations) the search may create.
    pub max_nodes: usize,
    /// Wall-clock seconds. A time limit only decides whether a search finishes, never
    /// which plan it returns, so solved results stay a function of the seed.
    pub max_seconds: f64,
}

/// How the search generates and refines; the defaults are the planner of `--policy lacam`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// PIBT with the swap operation as the configuration generator (lacam3's default):
    /// pairs that must pass each other in a corridor exchange by pulling, instead of the
    /// search backtracking through their push-backs.
    pub swap: bool,
    /// LaCAM* (Okumura, IJCAI 2023): after the first solution keep searching while the
    /// budget lasts, keep the graph of transitions between explored configurations,
    /// rewrite parents whenever a shorter way to a configuration appears, prune nodes
    /// that cannot beat the best plan, and return the shortest plan found (makespan:
    /// one per timestep). Ends early, with a plan optimal over the explored graph, when
    /// nothing is left to prune. Off by default: the search stops at the first solution.
    /// Under a time budget the refined plan depends on how far the search got, so it is
    /// a function of the seed only with a node budget (`max_seconds = 0`).
    pub refine: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            swap: true,
            refine: false,
        }
    }
}

/// Low-level constraints a search may create per high-level node of its budget.
pub const CONSTRAINTS_PER_NODE: usize = 16;

impl Default for Budget {
    fn default() -> Self {
        // The one LaCAM budget default of every entry point.
        Budget {
            max_nodes: 0,
            max_seconds: 10.0,
        }
    }
}

/// How a search ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Solved,
    /// Every configuration reachable from the start was explored: no solution exists.
    Unsolvable,
    BudgetExceeded,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Solved => "solved",
            Status::Unsolvable => "unsolvable",
            Status::BudgetExceeded => "budget-exceeded",
        }
    }
}

/// What one search did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub status: Status,
    /// High-level nodes created (distinct configurations).
    pub nodes: usize,
    /// Configuration-generator calls (low-level nodes tried).
    pub generated: usize,
    pub seconds: f64,
}

/// A low-level node: "agent `who` goes to `cell`" on top of the constraints of `parent`.
#[derive(Debug, Clone, Copy)]
struct Constraint {
    parent: u32,
    who: u32,
    cell: Cell,
    depth: u32,
    /// Next constraint in the owning high-level node's queue.
    next: u32,
}

/// The explored set's keys are configuration hashes already; hash them no further.
#[derive(Default)]
struct IdHasher(u64);

impl Hasher for IdHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 << 8) | b as u64;
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = x;
    }
}

fn config_hash(q: &[Cell]) -> u64 {
    let mut h: u64 = 0xCBF2_9CE4_8422_2325;
    for &c in q {
        h = (h.rotate_left(5) ^ c as u64).wrapping_mul(0x517C_C1B7_2722_0A95);
    }
    // Final avalanche so the low bits the map uses depend on every cell.
    h ^= h >> 33;
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^ (h >> 33)
}

/// The search state; keep one per env and reuse it (its arenas keep their capacity).
#[derive(Debug, Clone, Default)]
pub struct Lacam {
    pub options: Options,
    n: usize,
    configs: Vec<Cell>,
    priority: Vec<f32>,
    order: Vec<u32>,
    parent: Vec<u32>,
    /// Timestep of each node (its distance from the start in the search tree).
    depth: Vec<u32>,
    /// Head and tail of each node's constraint queue (NONE when empty).
    head: Vec<u32>,
    tail: Vec<u32>,
    /// Next node with the same configuration hash.
    same_hash: Vec<u32>,
    constraints: Vec<Constraint>,
    explored: HashMap<u64, u32, BuildHasherDefault<IdHasher>>,
    open: Vec<u32>,
    pibt: PibtCore,
    occ: Vec<u32>,
    prio_scratch: Vec<f32>,
    order_scratch: Vec<u32>,
    /// The last solution: `plan_steps` configurations of n cells, start first.
    plan: Vec<Cell>,
    /// Configurations in the first solution of the last search (before refinement).
    first_steps: usize,
    /// Refinement only: each node's makespan lower bound (max distance to the goals),
    /// its outgoing transitions (head of a list in `edges`: (to, next)), and the queue
    /// of the parent rewriting.
    h: Vec<u32>,
    adj_head: Vec<u32>,
    edges: Vec<(u32, u32)>,
    rewire_queue: VecDeque<u32>,
}

impl std::fmt::Debug for IdHasher {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "IdHasher")
    }
}

impl Lacam {
    /// Search from configuration `starts` to `goals` with PIBT's distance order.
    pub fn solve(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        starts: &[Cell],
        goals: &[Cell],
        rng: &mut Rng,
        budget: Budget,
    ) -> Outcome {
        self.solve_with(grid, dist, starts, goals, rng, budget, &mut DistRanker)
    }

    /// Search with a ranker that may re-order the generator's candidates at every node
    /// (a shield puts a policy's preferences here).
    #[allow(clippy::too_many_arguments)]
    pub fn solve_with(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        starts: &[Cell],
        goals: &[Cell],
        rng: &mut Rng,
        budget: Budget,
        ranker: &mut dyn NodeRanker,
    ) -> Outcome {
        let t0 = Instant::now();
        let n = starts.len();
        self.clear(n);
        self.plan.clear();
        if self.occ.len() != grid.cells() {
            self.occ.clear();
            self.occ.resize(grid.cells(), NONE);
        }
        let mut outcome = Outcome {
            status: Status::Solved,
            nodes: 0,
            generated: 0,
            seconds: 0.0,
        };
        initial_priorities(dist, starts, &mut self.prio_scratch);
        let refine = self.options.refine;
        let root = self.push_node(starts, NONE);
        if refine {
            self.push_refine_data(dist, root);
        }
        ranker.node_created(root, NONE, starts, starts);
        self.open.push(root);
        if starts == goals {
            self.write_plan(root);
            self.first_steps = 1;
            outcome.nodes = 1;
            outcome.seconds = t0.elapsed().as_secs_f64();
            return outcome;
        }
        // The best goal node so far (refinement only; without it the first one ends
        // the search).
        let mut goal = NONE;
        // Once a plan exists, running out of budget or of nodes to try ends refinement.
        let ended = |goal: u32, otherwise: Status| {
            if goal != NONE {
                Status::Solved
            } else {
                otherwise
            }
        };
        let mut iter: u64 = 0;
        let status = loop {
            let Some(&node) = self.open.last() else {
                break ended(goal, Status::Unsolvable);
            };
            iter += 1;
            if budget.max_seconds > 0.0
                && iter.is_multiple_of(64)
                && t0.elapsed().as_secs_f64() > budget.max_seconds
            {
                break ended(goal, Status::BudgetExceeded);
            }
            if goal != NONE && !self.may_improve(node, goal) {
                self.open.pop();
                continue;
            }
            let Some(c) = self.pop_constraint(node) else {
                self.open.pop();
                continue;
            };
            self.expand_constraint(grid, node, c, rng);
            outcome.generated += 1;
            // The node budget bounds the constraint tree too: a search whose successors
            // keep landing on explored configurations creates constraints without new
            // nodes, and its memory would otherwise grow without bound.
            if budget.max_nodes > 0
                && outcome.generated >= budget.max_nodes.saturating_mul(CONSTRAINTS_PER_NODE)
            {
                break ended(goal, Status::BudgetExceeded);
            }
            let generated = {
                let mut cand = RankedOrder {
                    grid,
                    dist,
                    rng: &mut *rng,
                    ranker: &mut *ranker,
                    node,
                };
                self.generate(grid, dist, node, c, &mut cand)
            };
            if !generated {
                continue;
            }
            let (h, found) = self.lookup();
            if let Some(old) = found {
                if refine {
                    self.add_edge(node, old);
                    self.rewire(node, goal);
                }
                // Seen before: go back there (LaCAM*'s re-insertion keeps the DFS moving
                // instead of retrying this node's constraints first).
                if goal == NONE || self.may_improve(old, goal) {
                    self.open.push(old);
                }
                continue;
            }
            if budget.max_nodes > 0 && self.parent.len() >= budget.max_nodes {
                break ended(goal, Status::BudgetExceeded);
            }
            // Child priorities: the parent's, advanced by one step of PIBT's rule.
            let base = node as usize * n;
            self.prio_scratch.clear();
            self.prio_scratch
                .extend_from_slice(&self.priority[base..base + n]);
            for i in 0..n {
                let at_goal = self.pibt.next()[i] == goals[i];
                update_priority(&mut self.prio_scratch[i], at_goal);
            }
            let child = self.push_node_from_pibt(node, h);
            if refine {
                self.push_refine_data(dist, child);
                self.add_edge(node, child);
            }
            let (p, q) = self.configs.split_at(child as usize * n);
            ranker.node_created(
                child,
                node,
                &p[node as usize * n..(node as usize + 1) * n],
                q,
            );
            if &self.configs[child as usize * n..(child as usize + 1) * n] == goals {
                self.first_steps = self.depth[child as usize] as usize + 1;
                if !refine {
                    self.write_plan(child);
                    break Status::Solved;
                }
                // The goal configuration is created once; shorter ways to it come from
                // rewriting parents.
                goal = child;
                continue;
            }
            if goal == NONE || self.may_improve(child, goal) {
                self.open.push(child);
            }
        };
        if goal != NONE {
            self.write_plan(goal);
        }
        outcome.status = status;
        outcome.nodes = self.parent.len();
        outcome.seconds = t0.elapsed().as_secs_f64();
        outcome
    }

    /// Number of configurations in the last plan (timesteps + 1); 0 without a plan.
    pub fn plan_steps(&self) -> usize {
        self.plan.len().checked_div(self.n).unwrap_or(0)
    }

    /// Configurations in the first solution of the last search (`plan_steps` unless
    /// refinement shortened the plan); 0 without a plan.
    pub fn first_plan_steps(&self) -> usize {
        if self.plan.is_empty() {
            0
        } else {
            self.first_steps
        }
    }

    /// Configuration `t` of the last plan.
    pub fn plan_config(&self, t: usize) -> &[Cell] {
        &self.plan[t * self.n..(t + 1) * self.n]
    }

    /// The last plan as one configuration per timestep (for `validate_solution`).
    pub fn plan_paths(&self) -> Vec<Vec<Cell>> {
        (0..self.plan_steps())
            .map(|t| self.plan_config(t).to_vec())
            .collect()
    }

    fn clear(&mut self, n: usize) {
        self.n = n;
        self.configs.clear();
        self.priority.clear();
        self.order.clear();
        self.parent.clear();
        self.depth.clear();
        self.head.clear();
        self.tail.clear();
        self.same_hash.clear();
        self.constraints.clear();
        self.explored.clear();
        self.open.clear();
        self.first_steps = 0;
        self.h.clear();
        self.adj_head.clear();
        self.edges.clear();
    }

    /// Node `node`'s makespan lower bound and an empty transition list (refinement).
    fn push_refine_data(&mut self, dist: &DistTable, node: u32) {
        let n = self.n;
        let q = &self.configs[node as usize * n..(node as usize + 1) * n];
        let h = (0..n).map(|i| dist.dist(i, q[i])).max().unwrap_or(0);
        self.h.push(h);
        self.adj_head.push(NONE);
    }

    /// Whether a plan through `node` could be shorter than the one to `goal`.
    fn may_improve(&self, node: u32, goal: u32) -> bool {
        (self.depth[node as usize] as u64 + self.h[node as usize] as u64)
            < self.depth[goal as usize] as u64
    }

    fn add_edge(&mut self, from: u32, to: u32) {
        let e = self.edges.len() as u32;
        self.edges.push((to, self.adj_head[from as usize]));
        self.adj_head[from as usize] = e;
    }

    /// LaCAM*'s parent rewriting after a transition out of `from` was added: shortest
    /// timesteps from the start over the explored transitions (unit costs, so a FIFO
    /// queue is Dijkstra). Nodes that became promising again go back on the stack.
    fn rewire(&mut self, from: u32, goal: u32) {
        self.rewire_queue.clear();
        self.rewire_queue.push_back(from);
        while let Some(u) = self.rewire_queue.pop_front() {
            let g = self.depth[u as usize] + 1;
            let mut e = self.adj_head[u as usize];
            while e != NONE {
                let (v, next) = self.edges[e as usize];
                if g < self.depth[v as usize] {
                    self.depth[v as usize] = g;
                    self.parent[v as usize] = u;
                    self.rewire_queue.push_back(v);
                    if goal != NONE && v != goal && self.may_improve(v, goal) {
                        self.open.push(v);
                    }
                }
                e = next;
            }
        }
    }

    /// A new node for configuration `q` with priorities in `prio_scratch`, registered in
    /// the explored set, with the root constraint queued.
    fn push_node(&mut self, q: &[Cell], parent: u32) -> u32 {
        let h = config_hash(q);
        self.configs.extend_from_slice(q);
        self.finish_node(parent, h)
    }

    fn push_node_from_pibt(&mut self, parent: u32, h: u64) -> u32 {
        self.configs.extend_from_slice(self.pibt.next());
        self.finish_node(parent, h)
    }

    fn finish_node(&mut self, parent: u32, h: u64) -> u32 {
        let id = self.parent.len() as u32;
        self.priority.extend_from_slice(&self.prio_scratch);
        priority_order(&self.prio_scratch, &mut self.order_scratch);
        self.order.extend_from_slice(&self.order_scratch);
        self.parent.push(parent);
        self.depth.push(if parent == NONE {
            0
        } else {
            self.depth[parent as usize] + 1
        });
        let root = self.constraints.len() as u32;
        self.constraints.push(Constraint {
            parent: NONE,
            who: NONE,
            cell: NONE,
            depth: 0,
            next: NONE,
        });
        self.head.push(root);
        self.tail.push(root);
        let prev = self.explored.insert(h, id).unwrap_or(NONE);
        self.same_hash.push(prev);
        id
    }

    fn pop_constraint(&mut self, node: u32) -> Option<u32> {
        let c = self.head[node as usize];
        if c == NONE {
            return None;
        }
        let next = self.constraints[c as usize].next;
        self.head[node as usize] = next;
        if next == NONE {
            self.tail[node as usize] = NONE;
        }
        Some(c)
    }

    /// Queue the children of constraint `c`: the next agent in the node's order, in each
    /// of its cells, tried in random order.
    fn expand_constraint(&mut self, grid: &Grid, node: u32, c: u32, rng: &mut Rng) {
        let n = self.n;
        let depth = self.constraints[c as usize].depth as usize;
        if depth >= n {
            return;
        }
        let base = node as usize * n;
        let i = self.order[base + depth];
        let from = self.configs[base + i as usize];
        let mut cells = [NONE; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            if let Some(v) = grid.step(from, a) {
                cells[len] = v;
                len += 1;
            }
        }
        rng.shuffle(&mut cells[..len]);
        for &v in &cells[..len] {
            let id = self.constraints.len() as u32;
            self.constraints.push(Constraint {
                parent: c,
                who: i,
                cell: v,
                depth: depth as u32 + 1,
                next: NONE,
            });
            let t = self.tail[node as usize];
            if t == NONE {
                self.head[node as usize] = id;
            } else {
                self.constraints[t as usize].next = id;
            }
            self.tail[node as usize] = id;
        }
    }

    /// Run the generator from `node` under constraint chain `c`; on success the
    /// configuration is in `self.pibt.next()`.
    fn generate(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        node: u32,
        c: u32,
        cand: &mut impl CandidateOrder,
    ) -> bool {
        let n = self.n;
        let base = node as usize * n;
        let q = &self.configs[base..base + n];
        for (i, &p) in q.iter().enumerate() {
            self.occ[p as usize] = i as u32;
        }
        self.pibt.begin(grid.cells(), n);
        let mut ok = true;
        let mut k = c;
        while ok && self.constraints[k as usize].depth > 0 {
            let con = self.constraints[k as usize];
            ok = self.pibt.fix(con.who as usize, con.cell, q, &self.occ);
            k = con.parent;
        }
        if ok {
            let order = &self.order[base..base + n];
            ok = if self.options.swap {
                self.pibt
                    .run_with_swap(grid, dist, q, &self.occ, order, cand)
            } else {
                self.pibt.run(grid, q, &self.occ, order, cand)
            };
        }
        self.pibt.end();
        for &p in q {
            self.occ[p as usize] = NONE;
        }
        ok
    }

    /// The generated configuration's hash and the node that already holds it, if any.
    fn lookup(&self) -> (u64, Option<u32>) {
        let q = self.pibt.next();
        let h = config_hash(q);
        let n = self.n;
        let mut k = self.explored.get(&h).copied().unwrap_or(NONE);
        while k != NONE {
            if &self.configs[k as usize * n..(k as usize + 1) * n] == q {
                return (h, Some(k));
            }
            k = self.same_hash[k as usize];
        }
        (h, None)
    }

    fn write_plan(&mut self, goal_node: u32) {
        let n = self.n;
        let mut chain = Vec::new();
        let mut k = goal_node;
        while k != NONE {
            chain.push(k);
            k = self.parent[k as usize];
        }
        self.plan.clear();
        for &k in chain.iter().rev() {
            self.plan
                .extend_from_slice(&self.configs[k as usize * n..(k as usize + 1) * n]);
        }
    }
}

/// The distance order with a ranker's re-ordering on top.
struct RankedOrder<'a> {
    grid: &'a Grid,
    dist: &'a DistTable,
    rng: &'a mut Rng,
    ranker: &'a mut dyn NodeRanker,
    node: u32,
}

impl CandidateOrder for RankedOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let mut inner = DistOrder {
            grid: self.grid,
            dist: self.dist,
            rng: &mut *self.rng,
        };
        let len = inner.order(i, from, out);
        self.ranker
            .rank(self.node, i, from, &mut out[..len], &mut *self.rng);
        len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::random_agents;
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;
    use crate::pibt::Pibt;

    fn lacam(g: &Grid, starts: &[Cell], goals: &[Cell], seed: u64) -> (Outcome, Vec<Vec<Cell>>) {
        lacam_opt(g, starts, goals, seed, Options::default())
    }

    fn lacam_opt(
        g: &Grid,
        starts: &[Cell],
        goals: &[Cell],
        seed: u64,
        options: Options,
    ) -> (Outcome, Vec<Vec<Cell>>) {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut l = Lacam {
            options,
            ..Lacam::default()
        };
        let mut rng = Rng::from_keys(&[seed]);
        let out = l.solve(g, &d, starts, goals, &mut rng, Budget::default());
        (out, l.plan_paths())
    }

    const NO_SWAP: Options = Options {
        swap: false,
        refine: false,
    };

    /// Solved, and validly, with the swap operation and without; the plan with it.
    fn solved(g: &Grid, starts: &[Cell], goals: &[Cell]) -> Vec<Vec<Cell>> {
        solved_both(g, starts, goals).0
    }

    /// The plan with the swap operation, and the nodes created with and without it.
    fn solved_both(g: &Grid, starts: &[Cell], goals: &[Cell]) -> (Vec<Vec<Cell>>, [usize; 2]) {
        let mut plans = vec![];
        let mut nodes = [0; 2];
        for (k, options) in [Options::default(), NO_SWAP].into_iter().enumerate() {
            let (out, plan) = lacam_opt(g, starts, goals, 1, options);
            assert_eq!(out.status, Status::Solved, "{options:?}: {out:?}");
            validate_solution(g, starts, Some(goals), &plan).unwrap();
            nodes[k] = out.nodes;
            plans.push(plan);
        }
        (plans.swap_remove(0), nodes)
    }

    /// Does PIBT alone reach the goals within `limit` steps?
    fn pibt_solves(g: &Grid, starts: &[Cell], goals: &[Cell], limit: usize) -> bool {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut p = Pibt::default();
        let mut rng = Rng::from_keys(&[1]);
        let mut pos = starts.to_vec();
        let mut act = vec![0u8; pos.len()];
        for _ in 0..limit {
            if pos == goals {
                return true;
            }
            let mut occ = vec![NONE; g.cells()];
            for (i, &c) in pos.iter().enumerate() {
                occ[c as usize] = i as u32;
            }
            p.plan(g, &pos, goals, &occ, &d, &mut rng, &mut act);
            for i in 0..pos.len() {
                pos[i] = g.step(pos[i], act[i] as usize).unwrap();
            }
        }
        pos == goals
    }

    #[test]
    fn swaps_two_agents_in_a_corridor_with_one_side_pocket() {
        // Agents stand on each other's goals; one must step into the pocket to let the
        // other pass.
        let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
        let starts = [g.cell(1, 1), g.cell(1, 2)];
        let goals = [g.cell(1, 2), g.cell(1, 1)];
        let plan = solved(&g, &starts, &goals);
        assert!(plan.len() > 3);
        // Far apart, the same swap through the pocket.
        let starts = [g.cell(1, 0), g.cell(1, 4)];
        let goals = [g.cell(1, 4), g.cell(1, 0)];
        // PIBT alone oscillates here: each agent in turn pushes the other back.
        assert!(!pibt_solves(&g, &starts, &goals, 200));
        solved(&g, &starts, &goals);
    }

    #[test]
    fn rotates_four_agents_in_a_full_2x2_block() {
        let g = Grid::from_ascii("..\n..\n").unwrap();
        let ring = [g.cell(0, 0), g.cell(0, 1), g.cell(1, 1), g.cell(1, 0)];
        let goals = [ring[1], ring[2], ring[3], ring[0]];
        let plan = solved(&g, &ring, &goals);
        assert_eq!(plan.len(), 2, "one simultaneous rotation");
        // Half a turn: two rotations.
        let goals = [ring[2], ring[3], ring[0], ring[1]];
        assert_eq!(solved(&g, &ring, &goals).len(), 3);
    }

    #[test]
    fn pushes_a_blocker_out_of_a_dead_end() {
        let g = Grid::from_ascii("....\n@.@@\n@.@@\n").unwrap();
        let starts = [g.cell(2, 1), g.cell(1, 1)];
        let goals = [g.cell(0, 3), g.cell(2, 1)];
        // Agent 1's goal is where agent 0 starts, deep in the dead end: both must leave
        // and come back in the other order.
        solved(&g, &starts, &goals);
    }

    #[test]
    fn lets_an_agent_parked_on_its_goal_in_a_dead_end_make_way() {
        // Agent 1 rests on its goal at the mouth of the dead end whose tip is agent 0's
        // goal (PIBT alone livelocks; PIBT with swap solves it, see pibt.rs).
        let g = Grid::from_ascii("...\n@.@\n@.@\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(1, 1)];
        let goals = [g.cell(2, 1), g.cell(1, 1)];
        assert!(!pibt_solves(&g, &starts, &goals, 200));
        let plan = solved(&g, &starts, &goals);
        // Out of the way, agent 0 past it, back in: at least 4 steps.
        assert!(plan.len() >= 5, "{plan:?}");
        // Deeper: three agents parked on their goals along a dead end, a fourth must
        // reach the tip.
        let g = Grid::from_ascii(".....\n@@.@@\n@@.@@\n@@.@@\n@@.@@\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(1, 2), g.cell(2, 2), g.cell(3, 2)];
        let goals = [g.cell(4, 2), g.cell(1, 2), g.cell(2, 2), g.cell(3, 2)];
        let (_, nodes) = solved_both(&g, &starts, &goals);
        // With the swap the generator walks the parked agents out and back; without it
        // the search must find every such move by backtracking.
        assert!(nodes[0] < nodes[1], "nodes with / without swap: {nodes:?}");
    }

    #[test]
    fn reports_unsolvable_instances() {
        // Two agents swapping in a corridor with no room to pass.
        let g = Grid::from_ascii("...\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(0, 1)];
        let goals = [g.cell(0, 1), g.cell(0, 0)];
        let (out, plan) = lacam(&g, &starts, &goals, 3);
        assert_eq!(out.status, Status::Unsolvable);
        assert!(plan.is_empty());
        // Three agents on a 2x2 ring can only rotate, so a swap of two is impossible.
        let g = Grid::from_ascii("..\n..\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(0, 1), g.cell(1, 1)];
        let goals = [g.cell(0, 1), g.cell(0, 0), g.cell(1, 1)];
        for options in [Options::default(), NO_SWAP] {
            let (out, plan) = lacam_opt(&g, &starts, &goals, 3, options);
            assert_eq!(out.status, Status::Unsolvable, "{options:?}: {out:?}");
            assert!(plan.is_empty());
        }
    }

    #[test]
    fn a_node_budget_ends_the_search() {
        let g = Grid::from_ascii("...\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(0, 1)];
        let goals = [g.cell(0, 1), g.cell(0, 0)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut l = Lacam::default();
        let budget = Budget {
            max_nodes: 2,
            max_seconds: 0.0,
        };
        let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[1]), budget);
        assert_eq!(out.status, Status::BudgetExceeded);
    }

    #[test]
    fn random_dense_instances_are_solved_validly_and_reproducibly() {
        let mut rng = Rng::from_keys(&[42]);
        let mut l = Lacam::default();
        let mut d = DistTable::default();
        let budget = Budget {
            max_nodes: 20_000,
            max_seconds: 0.0,
        };
        let mut stats = [0usize; 3];
        for k in 0..40u64 {
            let size = 6 + (k % 5) as usize;
            let g = random_grid(size, size, 0.2, Placement::Exact, &mut rng).unwrap();
            let agents = (g.free_cells() / 4).max(2);
            let (starts, goals) = random_agents(&g, agents, &mut rng).unwrap();
            d.rebuild(&g, &goals);
            let out = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
            stats[out.status as usize] += 1;
            if out.status != Status::Solved {
                continue;
            }
            let plan = l.plan_paths();
            validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
            // The same stream gives the same plan.
            let again = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
            assert_eq!(again.status, Status::Solved);
            assert_eq!(l.plan_paths(), plan, "instance {k}");
        }
        eprintln!("solved, unsolvable, over budget: {stats:?}");
        assert!(stats[0] >= 30, "{stats:?}");
    }

    #[test]
    fn refinement_never_lengthens_the_first_solution_and_often_shortens_it() {
        let mut rng = Rng::from_keys(&[43]);
        let mut l = Lacam::default();
        let mut r = Lacam {
            options: Options {
                refine: true,
                ..Options::default()
            },
            ..Lacam::default()
        };
        let mut d = DistTable::default();
        // A node budget only, so the refined plan is a function of the stream.
        let budget = Budget {
            max_nodes: 5_000,
            max_seconds: 0.0,
        };
        let (mut shorter, mut solved) = (0, 0);
        for k in 0..30u64 {
            let size = 6 + (k % 4) as usize;
            let g = random_grid(size, size, 0.2, Placement::Exact, &mut rng).unwrap();
            let agents = (g.free_cells() / 4).max(2);
            let (starts, goals) = random_agents(&g, agents, &mut rng).unwrap();
            d.rebuild(&g, &goals);
            let first = l.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
            let out = r.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
            if first.status == Status::Unsolvable {
                assert_eq!(out.status, Status::Unsolvable, "instance {k}");
                continue;
            }
            if first.status != Status::Solved {
                continue;
            }
            assert_eq!(out.status, Status::Solved, "instance {k}: {out:?}");
            solved += 1;
            let plan = r.plan_paths();
            validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
            assert!(r.plan_steps() <= r.first_plan_steps(), "instance {k}");
            // Rewriting parents before the first goal only shortens it too.
            assert!(r.first_plan_steps() <= l.plan_steps(), "instance {k}");
            assert_eq!(l.first_plan_steps(), l.plan_steps());
            shorter += (r.plan_steps() < l.plan_steps()) as usize;
            // Makespan lower bound: the farthest agent.
            let lb = (0..starts.len())
                .map(|i| d.dist(i, starts[i]))
                .max()
                .unwrap();
            assert!(r.plan_steps() as u32 > lb);
            let again = r.solve(&g, &d, &starts, &goals, &mut Rng::from_keys(&[k]), budget);
            assert_eq!(
                again,
                Outcome {
                    seconds: again.seconds,
                    ..out
                }
            );
            assert_eq!(r.plan_paths(), plan, "instance {k}");
        }
        eprintln!("refinement shortened {shorter} of {solved} plans");
        assert!(solved >= 20 && shorter >= 1, "{shorter} of {solved}");
    }

    #[test]
    fn refinement_reaches_the_optimum_on_a_small_instance() {
        // Five agents on a 2x3 grid with one free cell, each going to the far side: the
        // first solutions shuffle them around for 4-13 steps; the optimum is the lower
        // bound, 3 steps, and exhausting the search finds it from every seed.
        let g = Grid::from_ascii("...\n...\n").unwrap();
        let starts = [
            g.cell(0, 0),
            g.cell(0, 1),
            g.cell(0, 2),
            g.cell(1, 2),
            g.cell(1, 1),
        ];
        let goals = [
            g.cell(1, 2),
            g.cell(1, 1),
            g.cell(1, 0),
            g.cell(0, 0),
            g.cell(0, 1),
        ];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut steps = vec![];
        for seed in 0..6 {
            let mut r = Lacam {
                options: Options {
                    refine: true,
                    ..Options::default()
                },
                ..Lacam::default()
            };
            let budget = Budget {
                max_nodes: 0,
                max_seconds: 0.0,
            };
            let out = r.solve(
                &g,
                &d,
                &starts,
                &goals,
                &mut Rng::from_keys(&[seed]),
                budget,
            );
            assert_eq!(out.status, Status::Solved);
            validate_solution(&g, &starts, Some(&goals), &r.plan_paths()).unwrap();
            steps.push((r.first_plan_steps(), r.plan_steps()));
        }
        eprintln!("first / refined configurations per seed: {steps:?}");
        let lb = (0..starts.len())
            .map(|i| d.dist(i, starts[i]))
            .max()
            .unwrap();
        assert_eq!(lb, 3);
        assert!(steps.iter().all(|s| s.1 == 4), "{steps:?}");
        assert!(steps.iter().any(|s| s.0 > 4), "{steps:?}");
    }
}
