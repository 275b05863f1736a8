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
//! Solution quality, as in lacam3 (Okumura, "Engineering LaCAM*", AAMAS 2024): before
//! the search, the space-utilization scatter (`scatter.rs` here) gives every agent a path
//! that avoids the others', and PIBT tries that path's next cell first; each successor
//! is the best of several PIBT runs (lowest sum-of-costs estimate). Both lower the
//! plan's sum of costs ([`Options`]).
//!
//! Allocation: nodes live in flat arenas (configuration, priorities and order: n entries
//! each per node), constraints in one arena with per-node queues as linked lists, and the
//! explored set maps a configuration hash to a chain of nodes; nothing is allocated per
//! node beyond arena growth. Randomness (PIBT's tie-breaks, the order in which a
//! constraint's cells are tried) comes from the caller's stream, so a plan is a function
//! of (instance, start configuration, stream).

use std::collections::{HashMap, VecDeque};
use std::hash::BuildHasherDefault;
use std::time::Instant;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE};
use crate::interrupt;
use crate::pibt::{initial_priorities, update_priority, PibtCore};
use crate::rng::Rng;
use iterative_refinement::IterativeRefinement;
use nodes::{Constraint, IdHasher};
use scatter::Scatter;
use schedule::refiner_due;
mod generate; // successors: PIBT under a node's constraints, the best of several runs
pub mod iterative_refinement; // a plan's sum of costs lowered by re-planning groups of agents
mod nodes; // high-level nodes in arenas, the explored set, the constraint trees
mod options; // what a search is told and what it reports
pub mod parallel; // independent refiners of one instance on threads, the best plan kept
mod refine; // LaCAM*: rewiring to cheaper parents, the best plan under a step limit
pub mod scatter; // space-utilization optimization: collision-avoiding paths PIBT prefers
mod schedule; // iterative refinement's slices beside LaCAM*, then the rest of the budget

pub use options::{Budget, Options, Outcome, Status, CONSTRAINTS_PER_NODE, MAX_PIBT_RUNS};
pub use schedule::{ITERATIONS_PER_PASS, REFINER_SHARE, SLICE_S};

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
    /// The search starts over from its root (node ids begin again at 0).
    fn restart(&mut self) {}
}

/// PIBT's own order, unchanged (the classical LaCAM).
pub struct DistRanker;

impl NodeRanker for DistRanker {
    fn node_created(&mut self, _: u32, _: u32, _: &[Cell], _: &[Cell]) {}
    fn rank(&mut self, _: u32, _: usize, _: Cell, _: &mut [Cell], _: &mut Rng) {}
}

/// The share of a search's node budget (refining, also of its time budget) after which
/// a scatter-guided search that has found no plan yet starts over without the scatter:
/// on some instances its paths send PIBT into corridors that jam (POGEMA mazes, 64
/// agents, instance 107: a first plan after 0.3 s with the scatter, 3 ms without;
/// room-32-32-4 with 400 agents: none in 10 s), and the plain search then keeps the
/// rest of the budget. Building the paths may take this share of the time budget in
/// any search.
pub const SCATTER_SHARE: f64 = 0.1;

/// Whether a scatter-guided search without a plan has spent its share of `budget`: of
/// its nodes, and (`by_time`: a refining search, whose plan the clock decides anyway,
/// or the paths' build) of its seconds. A search that does not refine and whose paths
/// were built in time stays a function of its stream under a time budget: only its
/// nodes can make it start over.
fn scatter_spent(budget: Budget, nodes: usize, t0: Instant, by_time: bool) -> bool {
    (budget.max_nodes > 0 && nodes as f64 >= SCATTER_SHARE * budget.max_nodes as f64)
        || (by_time
            && budget.max_seconds > 0.0
            && t0.elapsed().as_secs_f64() >= SCATTER_SHARE * budget.max_seconds)
}

/// The search state; keep one per env and reuse it (its arenas keep their capacity).
#[derive(Debug, Clone, Default)]
pub struct Lacam {
    pub options: Options,
    /// With refinement: end the search as soon as the plan takes at most `fit`
    /// timesteps (0: refine while the budget lasts). Set by a caller whose first plan
    /// ran past its step limit.
    pub fit: usize,
    /// With refinement: plans of at most `step_limit` timesteps are kept over longer ones
    /// whatever their sums of costs, and iterative refinement waits for one (0: no
    /// limit). Set by a caller that must end within a step limit.
    pub step_limit: usize,
    /// With refinement under a step limit: end the search once it has used up this
    /// budget (its seconds or its nodes) with its plan still past the limit, for the
    /// caller to start over with another stream (None: never). Rewiring seldom shortens
    /// a first plan by much; another first plan may fit.
    pub restart_after: Option<Budget>,
    n: usize,
    configs: Vec<Cell>,
    priority: Vec<f32>,
    order: Vec<u32>,
    parent: Vec<u32>,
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
    /// Refinement only: each node's cost from the start and sum-of-costs lower bound,
    /// its transitions (head of a list in `edges`), and the queue of the parent
    /// rewriting.
    g: Vec<u32>,
    h: Vec<u32>,
    adj_head: Vec<u32>,
    edges: Vec<refine::Edge>,
    rewire_queue: VecDeque<u32>,
    /// The first and the best plan's sums of costs and times; scratch of their count.
    found: refine::Found,
    chain: Vec<u32>,
    agent_done: Vec<bool>,
    /// The scatter's paths for this search, and whether PIBT follows them.
    scatter: Scatter,
    use_scatter: bool,
    /// Nodes of a scatter-guided attempt that started over without it (`SCATTER_SHARE`).
    scatter_nodes: usize,
    /// The generated configuration (the best of the PIBT runs).
    cand: Vec<Cell>,
    /// Iterative refinement of the best plan (refining with `iterative_refinement`),
    /// its stream, and whether the plan changed since it was loaded.
    refiner: IterativeRefinement,
    refiner_rng: Option<Rng>,
    reload_refiner: bool,
    /// When this search's time budget ends (None: no time limit, or one past what the
    /// clock can hold), and whether it ended inside a node's PIBT runs.
    deadline: Option<Instant>,
    expired: bool,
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
    ///
    /// The phases, as in LaCAM's loop: the scatter's paths (when on), then repeatedly
    /// [`Lacam::next_constraint`] (the top node's next low-level constraint, pruning
    /// nodes that cannot improve the plan), [`Lacam::generate`] (the best of the PIBT
    /// runs under it), then [`Lacam::on_known`] (a configuration seen before: rewrite
    /// parents, go back there) or [`Lacam::on_new`] (a new node, perhaps the goal).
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
        // An interruption ends the search as its clock would.
        let over_time = |t0: Instant| {
            interrupt::requested()
                || (budget.max_seconds > 0.0 && t0.elapsed().as_secs_f64() > budget.max_seconds)
        };
        self.deadline = (budget.max_seconds > 0.0)
            .then(|| t0.checked_add(std::time::Duration::from_secs_f64(budget.max_seconds)))
            .flatten();
        self.expired = false;
        self.scatter_nodes = 0;
        let mut outcome = Outcome::empty(Status::Solved);
        let root = self.start(grid, dist, goals, starts);
        ranker.node_created(root, NONE, starts, starts);
        // The best goal node so far (refinement only; without it the first one ends the
        // search). Once a plan exists, running out of budget or of nodes to try ends
        // refinement with it.
        let mut goal = NONE;
        let refiner_on = self.options.refine && self.options.iterative_refinement;
        // Whether the node budget is what ended LaCAM*.
        let mut nodes_spent = false;
        let status = 'search: {
            if starts == goals {
                self.offer_plan(root, goals, t0);
                break 'search Status::Solved;
            }
            // A search that starts over without the scatter takes the stream from here:
            // it is then the plain search itself, on what is left of the budget.
            let plain_rng = self.options.scatter.then(|| rng.clone());
            self.use_scatter = self.options.scatter && {
                // The paths may take their share of the time budget at most; past it
                // the plain search runs instead, on its own stream and the rest of the
                // budget (at 10,000 agents on a large map the paths alone took more
                // than the whole budget). Small instances build them in milliseconds.
                let share = Budget {
                    max_nodes: 0,
                    max_seconds: budget.max_seconds,
                };
                let mut expired = || over_time(t0) || scatter_spent(share, 0, t0, true);
                let built = self
                    .scatter
                    .build(grid, dist, starts, goals, rng, &mut expired);
                if !built && over_time(t0) {
                    break 'search Status::BudgetExceeded;
                }
                if !built {
                    if let Some(plain) = &plain_rng {
                        *rng = plain.clone();
                    }
                }
                built
            };
            let ended = |goal: u32, otherwise: Status| {
                if goal != NONE {
                    Status::Solved
                } else {
                    otherwise
                }
            };
            let mut iter: u64 = 0;
            let mut slice_start = t0;
            loop {
                iter += 1;
                if iter.is_multiple_of(64) && over_time(t0) {
                    break ended(goal, Status::BudgetExceeded);
                }
                if self.use_scatter
                    && goal == NONE
                    && iter.is_multiple_of(64)
                    && scatter_spent(budget, self.parent.len(), t0, self.options.refine)
                {
                    // Start over without the scatter (`SCATTER_SHARE`), as the plain
                    // search; the nodes spent count against the budget.
                    self.scatter_nodes = self.parent.len();
                    if let Some(plain) = &plain_rng {
                        *rng = plain.clone();
                    }
                    let root = self.start(grid, dist, goals, starts);
                    ranker.restart();
                    ranker.node_created(root, NONE, starts, starts);
                    continue;
                }
                if iter.is_multiple_of(64)
                    && self.restart_due(goal)
                    && self.restart_after.is_some_and(|after| {
                        after
                            .left(self.nodes(), t0.elapsed().as_secs_f64())
                            .is_none()
                    })
                {
                    break Status::Solved;
                }
                // Past a step limit, LaCAM* alone looks for a plan within it first
                // (iterative refinement never lengthens a plan, and seldom shortens it
                // enough).
                if refiner_on
                    && goal != NONE
                    && self.within_step_limit(self.plan_steps())
                    && refiner_due(iter, slice_start, budget)
                {
                    self.refine_slice(grid, dist, goals, rng, budget, t0);
                    slice_start = Instant::now();
                    if self.fits(goal) {
                        break Status::Solved;
                    }
                }
                let Some((node, c)) = self.next_constraint(goal, rng) else {
                    break ended(goal, Status::Unsolvable);
                };
                let depth = self.constraint_depth(c);
                self.expand_constraint(grid, node, c, depth, rng);
                outcome.generated += 1;
                // The node budget bounds the constraint tree too: a search whose
                // successors keep landing on explored configurations creates constraints
                // without new nodes, and its memory would otherwise grow without bound.
                if budget.max_nodes > 0
                    && outcome.generated >= budget.max_nodes.saturating_mul(CONSTRAINTS_PER_NODE)
                {
                    nodes_spent = true;
                    break ended(goal, Status::BudgetExceeded);
                }
                let generated = self.generate(grid, dist, goals, node, (c, depth), rng, ranker);
                if self.expired {
                    // The clock ran out inside the node's PIBT runs: their best is not the
                    // one a whole set of runs would give, so it is not used.
                    break ended(goal, Status::BudgetExceeded);
                }
                if !generated {
                    continue;
                }
                let (h, found) = self.lookup();
                if let Some(old) = found {
                    self.on_known(goals, node, old, goal, rng, t0);
                    if self.fits(goal) {
                        break Status::Solved;
                    }
                    continue;
                }
                if budget.max_nodes > 0 && self.nodes() >= budget.max_nodes {
                    nodes_spent = true;
                    break ended(goal, Status::BudgetExceeded);
                }
                if self.on_new(dist, goals, node, h, goal, ranker) {
                    let found = self.parent.len() as u32 - 1;
                    self.offer_plan(found, goals, t0);
                    if !self.options.refine {
                        break Status::Solved;
                    }
                    // The goal configuration is created once; cheaper ways to it come
                    // from rewriting parents.
                    goal = found;
                    if self.fits(goal) {
                        break Status::Solved;
                    }
                }
            }
        };
        if status == Status::Solved
            && refiner_on
            && !over_time(t0)
            && !self.fits_plan()
            && !self.restart_due(goal)
        {
            // LaCAM* ended (nothing left to prune, or its node budget) before the clock:
            // iterative refinement goes on alone.
            self.refine_rest(grid, dist, goals, rng, budget, t0, nodes_spent);
        }
        if !self.plan.is_empty() {
            outcome.first_solution_s = self.found.first_s;
            outcome.first_solution_soc = self.found.first_soc;
            outcome.final_solution_s = self.found.best_s;
            outcome.final_solution_soc = self.found.best_soc;
        }
        outcome.status = status;
        outcome.nodes = self.nodes();
        outcome.seconds = t0.elapsed().as_secs_f64();
        outcome
    }

    /// Restarts are on and the best plan is past the step limit.
    fn restart_due(&self, goal: u32) -> bool {
        self.restart_after.is_some() && goal != NONE && !self.within_step_limit(self.plan_steps())
    }

    /// A plan of `steps` configurations meets `step_limit`.
    fn within_step_limit(&self, steps: usize) -> bool {
        self.plan_key(steps, 0).0 == 0
    }

    /// How plans rank (lower is better): the timesteps past the step limit first, then
    /// the sum of costs. A plan within the limit beats one past it whatever their sums
    /// of costs.
    fn plan_key(&self, steps: usize, soc: u64) -> (usize, u64) {
        let over = if self.step_limit == 0 {
            0
        } else {
            steps.saturating_sub(1).saturating_sub(self.step_limit)
        };
        (over, soc)
    }

    fn fits_plan(&self) -> bool {
        self.fit > 0 && !self.plan.is_empty() && self.plan_steps().saturating_sub(1) <= self.fit
    }

    /// Exchange the last plan with `other` (configurations of this search's agents, start
    /// first): a caller keeps a plan aside while it searches again.
    pub fn swap_plan(&mut self, other: &mut Vec<Cell>) {
        std::mem::swap(&mut self.plan, other);
        self.first_steps = self.plan_steps();
    }

    /// A plan exists and `fit` asks no more of it.
    fn fits(&self, goal: u32) -> bool {
        goal != NONE && self.fits_plan()
    }

    /// Number of configurations in the last plan (timesteps + 1); 0 without a plan.
    pub fn plan_steps(&self) -> usize {
        self.plan.len().checked_div(self.n).unwrap_or(0)
    }

    /// Configurations in the first solution of the last search (`plan_steps` unless
    /// refinement replaced the plan); 0 without a plan.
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

    /// Nodes of the last search's scatter-guided attempt when it started over without
    /// the scatter (`SCATTER_SHARE`); 0 when it did not.
    pub fn scatter_fallback_nodes(&self) -> usize {
        self.scatter_nodes
    }

    /// Nodes this search created, a scatter-guided attempt before it started over
    /// included (what the node budget counts).
    fn nodes(&self) -> usize {
        self.scatter_nodes + self.parent.len()
    }

    /// Phase: reset the arenas for `starts` and create the root node.
    fn start(&mut self, grid: &Grid, dist: &DistTable, goals: &[Cell], starts: &[Cell]) -> u32 {
        self.clear(starts.len());
        self.plan.clear();
        self.use_scatter = false;
        if self.occ.len() != grid.cells() {
            self.occ.clear();
            self.occ.resize(grid.cells(), NONE);
        }
        initial_priorities(dist, starts, &mut self.prio_scratch);
        let root = self.push_node(starts, NONE);
        if self.options.refine {
            self.push_refine_data(dist, goals, root, NONE);
        }
        self.open.push(root);
        root
    }

    /// Phase: the node on top of the stack (refining, now and then another one on it)
    /// and its next low-level constraint. Nodes with no constraint left, or (refining)
    /// with no way to beat the plan to `goal`, leave the stack. None when the stack is
    /// empty: every reachable configuration has been explored.
    fn next_constraint(&mut self, goal: u32, rng: &mut Rng) -> Option<(u32, u32)> {
        loop {
            let k = self.pick_open(goal, rng)?;
            let node = self.open[k];
            if goal == NONE || self.may_improve(node, goal) {
                if let Some(c) = self.pop_constraint(node) {
                    return Some((node, c));
                }
            }
            self.open.remove(k);
        }
    }

    /// Phase: the successor of `node` is the known node `old`. Refining, record the
    /// transition and rewrite parents (keeping the goal's plan when it got cheaper);
    /// then go back to `old` (LaCAM*'s re-insertion keeps the depth-first search moving
    /// instead of retrying `node`'s constraints first), or now and then to the start.
    fn on_known(
        &mut self,
        goals: &[Cell],
        node: u32,
        old: u32,
        goal: u32,
        rng: &mut Rng,
        t0: Instant,
    ) {
        if self.options.refine && self.rewire(goals, node, old, goal) {
            self.offer_plan(goal, goals, t0);
        }
        let back = self.back_to(old, goal, rng);
        if goal == NONE || self.may_improve(back, goal) {
            self.open.push(back);
        }
    }

    /// Phase: the successor of `node` (in `self.cand`, hash `h`) is new: create its
    /// node with the parent's priorities advanced by one step of PIBT's rule and put it
    /// on the stack. True when it is the goal configuration (not put on the stack).
    fn on_new(
        &mut self,
        dist: &DistTable,
        goals: &[Cell],
        node: u32,
        h: u64,
        goal: u32,
        ranker: &mut dyn NodeRanker,
    ) -> bool {
        let n = self.n;
        let base = node as usize * n;
        self.prio_scratch.clear();
        self.prio_scratch
            .extend_from_slice(&self.priority[base..base + n]);
        for i in 0..n {
            update_priority(&mut self.prio_scratch[i], self.cand[i] == goals[i]);
        }
        let child = self.push_node_from_cand(node, h);
        if self.options.refine {
            self.push_refine_data(dist, goals, child, node);
        }
        let (p, q) = self.configs.split_at(child as usize * n);
        ranker.node_created(child, node, &p[base..base + n], q);
        if q == goals {
            return true;
        }
        if goal == NONE || self.may_improve(child, goal) {
            self.open.push(child);
        }
        false
    }
}

#[cfg(test)]
mod refine_tests;
#[cfg(test)]
mod tests;
