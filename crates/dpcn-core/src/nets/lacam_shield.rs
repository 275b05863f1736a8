//! The LaCAM shield: LaCAM (Okumura, "LaCAM: Search-Based Algorithm for Quick
//! Multi-Agent Pathfinding", AAAI 2023) whose configuration generator is PIBT with each
//! node's candidates ranked by the intention network evaluated on that node's own
//! configuration. Its plan is followed only where it beats LaCAM alone's (complete,
//! never worse than LaCAM in SR, EL, TM and SOC on the same instance).

use crate::grid::{Cell, NONE, NUM_ACTIONS};
use crate::guide::Guides;
use crate::lacam::iterative_refinement::IterativeRefinement;
use crate::lacam::{Budget, Lacam, NodeRanker, Outcome, Status};
use crate::nets::{softmax, IntentionNet, IntentionScratch};
use crate::obs::{obs_len, write_observations, VEC_LEN};
use crate::pibt::{action_between, sort_by_key};
use crate::reward::{compute_rewards, BlockScratch};
use crate::rng::Rng;
use crate::state::{State, View};
use crate::teacher::{LacamTeacher, PlanLog};

/// Floats of network state (h, c, messages, p_i) one LaCAM shield search may hold for its
/// nodes: 32 MB, e.g. 390 nodes at 128 agents with the shipped network.
pub const NET_NODE_FLOATS: usize = 8 << 20;

/// With refinement under a time budget: the share of an episode's budget the
/// network-ranked searches may use together; the rest refines the trajectory chosen.
/// Their plans are seldom chosen there (the reference's refined sum of costs is what
/// counts), and at 256 agents all four took half of a one-second budget.
pub const NET_SHARE_REFINED: f64 = 0.2;

/// The network's state at the current configuration: the root of a search.
#[derive(Clone, Copy)]
pub struct RootNet<'a> {
    pub h: &'a [f32],
    pub c: &'a [f32],
    pub msg: &'a [f32],
    pub probs: &'a [f32],
}

/// Per-node network state of one search, in flat arenas indexed by slot, and the
/// scratch buffers of one node's observation.
#[derive(Debug, Clone, Default)]
struct NodeNets {
    slot_of: Vec<u32>,
    slots: usize,
    max_slots: usize,
    h: Vec<f32>,
    c: Vec<f32>,
    msg: Vec<f32>,
    probs: Vec<f32>,
    occ: Vec<u32>,
    last_action: Vec<u8>,
    last_reward: Vec<f32>,
    reward_out: Vec<f32>,
    obs: Vec<f32>,
    vec: Vec<f32>,
    logits: Vec<f32>,
    hidden: Vec<f32>,
    block: BlockScratch,
    net: IntentionScratch,
}

/// The view of `state` with the agents at `q` (a search node's configuration).
fn node_view<'a>(
    st: &'a State,
    q: &'a [Cell],
    occ: &'a [u32],
    last_action: &'a [u8],
    last_reward: &'a [f32],
    fov: usize,
) -> View<'a> {
    View {
        grid: &st.grid,
        pos: q,
        goals: &st.goals,
        goal_rc: &st.goal_rc,
        occ,
        dist: &st.dist,
        last_reward,
        last_action,
        fov,
    }
}

/// The LaCAM generator's ranking by the intention network (see the module comment).
struct NetRanker<'a> {
    net: &'a IntentionNet,
    state: &'a State,
    fov: usize,
    /// The root's guides where the network reads guided channels: a node's agents are
    /// near the root's cells, so the guides still pass through their windows.
    guides: Option<&'a Guides>,
    root: RootNet<'a>,
    nn: &'a mut NodeNets,
    ranking: Ranking,
}

/// How a network-ranked search orders a node's candidates by the node's p_i.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ranking {
    /// Highest p_i first.
    Sorted,
    /// PIBT's distance order, p_i breaking its ties.
    TieBreak,
    /// Sampled from p_i without replacement.
    Sampled,
}

/// The network-ranked searches of one plan, in order; each runs only while the ones
/// before it ended within their budget (on a hard configuration one search that runs
/// out is enough). Four: eight gave the same EL/LB on seed-1 64a 30% (1.061 vs 1.062).
pub const RANKINGS: [Ranking; 4] = [
    Ranking::Sorted,
    Ranking::TieBreak,
    Ranking::Sampled,
    Ranking::Sampled,
];

impl NetRanker<'_> {
    /// A new slot with the state of `parent_slot` (NONE: the root's), or None when the
    /// memory bound is reached.
    fn new_slot(&mut self, parent_slot: u32) -> Option<usize> {
        let nn = &mut *self.nn;
        if nn.slots >= nn.max_slots {
            return None;
        }
        let k = nn.slots;
        nn.slots += 1;
        let n = self.state.agents();
        let (l, m) = (self.net.cfg.lstm, self.net.cfg.msg_dim);
        for (arena, width, root) in [
            (&mut nn.h, l, self.root.h),
            (&mut nn.c, l, self.root.c),
            (&mut nn.msg, m, self.root.msg),
            (&mut nn.probs, NUM_ACTIONS, self.root.probs),
        ] {
            let w = n * width;
            arena.resize((k + 1) * w, 0.0);
            if parent_slot == NONE {
                arena[k * w..].copy_from_slice(root);
            } else {
                arena.copy_within(
                    parent_slot as usize * w..(parent_slot as usize + 1) * w,
                    k * w,
                );
            }
        }
        Some(k)
    }

    /// Observe configuration `q` reached from `from` and run the network in slot `k`.
    fn evaluate(&mut self, k: usize, from: &[Cell], q: &[Cell]) {
        let nn = &mut *self.nn;
        let st = self.state;
        let n = q.len();
        let (l, m) = (self.net.cfg.lstm, self.net.cfg.msg_dim);
        if nn.occ.len() != st.grid.cells() {
            nn.occ.clear();
            nn.occ.resize(st.grid.cells(), NONE);
        }
        for (i, &c) in q.iter().enumerate() {
            nn.occ[c as usize] = i as u32;
        }
        nn.last_action.clear();
        nn.last_action
            .extend((0..n).map(|i| action_between(&st.grid, from[i], q[i])));
        nn.reward_out.resize(n, 0.0);
        nn.last_reward.resize(n, 0.0);
        nn.obs.resize(n * obs_len(self.fov), 0.0);
        nn.vec.resize(n * VEC_LEN, 0.0);
        nn.logits.resize(n * NUM_ACTIONS, 0.0);
        nn.hidden.resize(n * l, 0.0);
        // The planned move is collision-free, so its reward is Table A1's without a
        // collision term; v_i reads it as the env's would after executing the move.
        let fov = self.fov;
        compute_rewards(
            &node_view(st, q, &nn.occ, &nn.last_action, &nn.last_reward, fov),
            &nn.last_action,
            &nn.last_action,
            false,
            &mut nn.block,
            &mut nn.reward_out,
        );
        let view = node_view(st, q, &nn.occ, &nn.last_action, &nn.reward_out, fov);
        write_observations(&view, self.guides, &mut nn.obs, &mut nn.vec);
        for &c in q {
            nn.occ[c as usize] = NONE;
        }
        self.net.forward(
            &mut nn.net,
            n,
            &nn.obs,
            &nn.vec,
            &mut nn.h[k * n * l..(k + 1) * n * l],
            &mut nn.c[k * n * l..(k + 1) * n * l],
            &mut nn.msg[k * n * m..(k + 1) * n * m],
            &mut nn.logits,
            &mut nn.hidden,
            None,
        );
        let p = &mut nn.probs[k * n * NUM_ACTIONS..(k + 1) * n * NUM_ACTIONS];
        for (lg, pr) in nn
            .logits
            .chunks_exact(NUM_ACTIONS)
            .zip(p.chunks_exact_mut(NUM_ACTIONS))
        {
            softmax(lg, pr);
        }
    }
}

impl NodeRanker for NetRanker<'_> {
    fn node_created(&mut self, node: u32, parent: u32, from: &[Cell], q: &[Cell]) {
        debug_assert_eq!(self.nn.slot_of.len(), node as usize);
        let slot = if parent == NONE {
            self.new_slot(NONE)
        } else {
            match self.nn.slot_of[parent as usize] {
                NONE => None,
                ps => self.new_slot(ps).inspect(|&k| self.evaluate(k, from, q)),
            }
        };
        self.nn.slot_of.push(slot.map_or(NONE, |k| k as u32));
    }

    fn restart(&mut self) {
        self.nn.slots = 0;
        self.nn.slot_of.clear();
    }

    fn rank(&mut self, node: u32, i: usize, from: Cell, cells: &mut [Cell], rng: &mut Rng) {
        let slot = self.nn.slot_of[node as usize];
        if slot == NONE {
            return;
        }
        let base = (slot as usize * self.state.agents() + i) * NUM_ACTIONS;
        let p = &self.nn.probs[base..base + NUM_ACTIONS];
        let grid = &self.state.grid;
        let pr = |c: Cell| p[action_between(grid, from, c) as usize];
        // Stable sorts, so equal keys keep PIBT's distance order.
        match self.ranking {
            Ranking::Sorted => cells.sort_by(|&a, &b| pr(b).total_cmp(&pr(a))),
            Ranking::TieBreak => {
                let d = |c: Cell| self.state.dist.dist(i, c);
                cells.sort_by(|&a, &b| d(a).cmp(&d(b)).then(pr(b).total_cmp(&pr(a))));
            }
            Ranking::Sampled => {
                // An exponential race: sampling without replacement in proportion to p_i.
                // Non-negative floats order like their bit patterns (`+ 0.0` turns a
                // -0.0 into +0.0), so the integer sort serves.
                let mut key = [0u64; NUM_ACTIONS];
                for (k, &c) in key.iter_mut().zip(cells.iter()) {
                    let e = -(1.0 - rng.next_f64()).ln();
                    *k = (e / (pr(c) as f64).max(1e-9) + 0.0).to_bits();
                }
                let len = cells.len();
                sort_by_key(cells, &mut key[..len]);
            }
        }
    }
}

/// Per-env state of the LaCAM shield (see the module comment).
///
/// At the start of an episode (and on any deviation from its trajectory, which a shield
/// never causes) the shield first plays the core's LaCAM policy (`--policy lacam`: the
/// LaCAM teacher of `teacher.rs`, same per-episode key, its budget per episode) to the
/// goals, the step limit or the end of its budget, offline: that is the reference
/// trajectory, exactly what LaCAM alone executes on the instance (with a node budget;
/// a time budget may end a search at another point). Then the network-ranked searches
/// run from the same configuration with what is left of the budget (`budget` bounds all
/// the searches of an episode together, re-plans included), and the env follows a plan
/// only where it reaches the goals within the step limit and is no worse than the
/// reference in EL (timesteps), TM (moves) and SOC (sum of costs) and better in one, or
/// where the reference does not reach the goals. So SR, EL, TM and SOC are never worse
/// than LaCAM's on the same instance, by construction.
#[derive(Debug, Clone, Default)]
pub struct LacamShield {
    /// The budget of all the searches of an episode together.
    pub budget: Budget,
    /// With refinement: the trajectory chosen is then refined by iterative
    /// refinement for what is left of the time budget (the searches stop at their first
    /// solutions, so the comparison with LaCAM alone stays as it is).
    pub refine: bool,
    refiner: IterativeRefinement,
    /// Nodes and seconds this episode's searches used.
    spent: (usize, f64),
    /// No trajectory to follow and the budget is spent (or the instance unsolvable):
    /// the episode ends unsolved.
    gave_up: bool,
    /// The network-ranked search.
    lacam: Lacam,
    /// LaCAM alone, played offline for the reference trajectory.
    teacher: LacamTeacher,
    nets: NodeNets,
    /// The trajectory followed: configurations from timestep `start` on.
    traj: Vec<Cell>,
    start: u32,
    has_plan: bool,
    occ: Vec<u32>,
    pos: Vec<Cell>,
    act: Vec<u8>,
    /// A network-ranked plan, and the best one so far.
    cand: Vec<Cell>,
    best: Vec<Cell>,
    /// Every plan since the last `take_shield_log`.
    pub log: Vec<ShieldSearch>,
}

/// A trajectory's EL, TM and SOC: (timesteps, moves, sum over agents of the first
/// timestep from which the agent stays on its goal) of `traj` (configurations of n
/// cells, `goals` the n goals).
fn traj_cost(traj: &[Cell], goals: &[Cell]) -> (usize, usize, usize) {
    let n = goals.len();
    let steps = traj.len() / n.max(1);
    let mut moves = 0;
    let mut soc = 0;
    for i in 0..n {
        let at = |t: usize| traj[t * n + i];
        moves += (1..steps).filter(|&t| at(t) != at(t - 1)).count();
        soc += (0..steps)
            .rev()
            .find(|&t| at(t) != goals[i])
            .map_or(0, |t| t + 1);
    }
    (steps.saturating_sub(1), moves, soc)
}

/// One plan of the LaCAM shield: the reference (LaCAM alone) and the network-ranked
/// search from the same configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldSearch {
    /// The plan followed, logged as the LaCAM teacher logs its plans: solved when the
    /// trajectory followed reaches the goals within the step limit; nodes and seconds of
    /// every search (the reference's re-plans included); its makespan from `t`.
    pub plan: PlanLog,
    /// LaCAM searches of the reference (1 unless its first search found nothing).
    pub reference_searches: u32,
    /// The reference reaches the goals within the step limit, and its (EL, TM).
    pub reference_solved: bool,
    pub reference_cost: (u32, u64),
    /// Nodes whose candidates the network ranked (all searches), and whether a
    /// network-ranked search found a plan within its budget and the step limit.
    pub net_nodes: usize,
    pub net_solved: bool,
    /// The env follows the network-ranked plan (false: the reference).
    pub net_chosen: bool,
}

impl LacamShield {
    /// Start an episode.
    pub fn reset(&mut self) {
        self.has_plan = false;
        self.traj.clear();
        self.start = 0;
        self.spent = (0, 0.0);
        self.gave_up = false;
    }

    /// No trajectory to follow and no budget left, or the instance proved unsolvable:
    /// "no solution within the budget", the episode ends unsolved.
    pub fn gave_up(&self) -> bool {
        self.gave_up
    }

    fn on_plan(&self, pos: &[Cell], t: u32) -> bool {
        let n = pos.len();
        let k = (t - self.start.min(t)) as usize;
        self.has_plan
            && t >= self.start
            && (k + 2) * n <= self.traj.len()
            && &self.traj[k * n..(k + 1) * n] == pos
    }

    /// Play the core's LaCAM policy from `pos` at timestep `t0` to the goals or the
    /// step limit into `self.traj`; returns (reached the goals, searches, outcome).
    fn play_reference(
        &mut self,
        state: &State,
        t0: u32,
        key: u64,
        max_steps: u32,
        ids: (u32, u64),
        budget: Budget,
    ) -> (bool, u32, Outcome) {
        let (grid, dist, goals) = (&state.grid, &state.dist, &state.goals);
        let n = state.pos.len();
        self.teacher.budget = budget;
        self.teacher.per_episode = true;
        self.teacher.step_limit = max_steps;
        self.teacher.reset(key);
        self.teacher.log.clear();
        self.pos.clear();
        self.pos.extend_from_slice(&state.pos);
        self.act.resize(n, 0);
        self.occ.clear();
        self.occ.resize(grid.cells(), NONE);
        for (i, &c) in self.pos.iter().enumerate() {
            self.occ[c as usize] = i as u32;
        }
        self.traj.clear();
        self.traj.extend_from_slice(&self.pos);
        let mut t = t0;
        while t < max_steps && self.pos != *goals && !self.teacher.gave_up() {
            self.teacher.actions(
                grid,
                dist,
                &self.pos,
                goals,
                &self.occ,
                (ids.0, ids.1, t),
                &mut self.act,
            );
            // PIBT's and LaCAM's joint moves are collision-free: executing them is
            // moving every agent.
            for &c in &self.pos {
                self.occ[c as usize] = NONE;
            }
            for (i, (p, &a)) in self.pos.iter_mut().zip(&self.act).enumerate() {
                *p = grid.step(*p, a as usize).unwrap_or(*p);
                self.occ[*p as usize] = i as u32;
            }
            if self.teacher.gave_up() {
                break;
            }
            self.traj.extend_from_slice(&self.pos);
            t += 1;
        }
        for &c in &self.pos {
            self.occ[c as usize] = NONE;
        }
        let mut sum = Outcome::empty(Status::Solved);
        for p in &self.teacher.log {
            sum.nodes += p.outcome.nodes;
            sum.generated += p.outcome.generated;
            sum.seconds += p.outcome.seconds;
        }
        let searches = self.teacher.log.len() as u32;
        self.teacher.log.clear();
        (self.pos == *goals, searches, sum)
    }

    /// The shield's joint move from `state` at timestep `t` into `actions`; false when
    /// there is no trajectory to follow (the caller then takes the PIBT shield's step;
    /// it does not happen before the step limit). `key` is the episode's teacher key
    /// (the one `--policy lacam` uses), `max_steps` the env's step limit.
    #[allow(clippy::too_many_arguments)]
    pub fn actions(
        &mut self,
        net: &IntentionNet,
        state: &State,
        fov: usize,
        guides: Option<&Guides>,
        root: RootNet<'_>,
        ids: (u32, u64, u32),
        key: u64,
        max_steps: u32,
        actions: &mut [u8],
    ) -> bool {
        let (pos, goals) = (&state.pos, &state.goals);
        let (env, episode, t) = ids;
        if pos == goals {
            actions.fill(0);
            return true;
        }
        if !self.on_plan(pos, t) {
            let n = pos.len();
            let Some(budget) = self.budget.left(self.spent.0, self.spent.1) else {
                self.gave_up = true;
                return false;
            };
            let (ref_solved, searches, ref_out) =
                self.play_reference(state, t, key, max_steps, (env, episode), budget);
            self.spent.0 += ref_out.nodes;
            self.spent.1 += ref_out.seconds;
            let ref_cost = traj_cost(&self.traj, goals);
            // The network-ranked searches (RANKINGS): each with what the reference and
            // the searches before it left of the budget; the network is evaluated on the first nodes only
            // (memory: NET_NODE_FLOATS), the nodes past them keep PIBT's distance order.
            // The best plan (EL, then TM, then SOC) that reaches the goals within the
            // step limit and is no worse than the reference in all three, and better in
            // one, is kept; any solved plan where the reference does not reach the goals.
            let per_node = n * (2 * net.cfg.lstm + net.cfg.msg_dim + NUM_ACTIONS);
            let limit = (max_steps - t) as usize;
            let (grid, dist) = (&state.grid, &state.dist);
            let mut best: Option<(usize, usize, usize)> = None;
            let mut net_out = Outcome::empty(Status::BudgetExceeded);
            let (mut net_ok, mut net_nodes) = (false, 0);
            // A reference at the sum-of-costs lower bound cannot be beaten in EL, TM or
            // SOC (every agent walks its shortest path without a wait), so the network's
            // searches could not change the plan: they are skipped (on small, sparse
            // instances they were most of the shield's time).
            let soc_lb: usize = (0..n).map(|i| dist.dist(i, pos[i]) as usize).sum();
            let can_improve = !ref_solved || ref_cost.2 > soc_lb;
            for (j, &ranking) in RANKINGS.iter().enumerate().filter(|_| can_improve) {
                let Some(mut budget) = self.budget.left(self.spent.0, self.spent.1) else {
                    break;
                };
                if self.refine && self.budget.max_seconds > 0.0 {
                    let share = NET_SHARE_REFINED * self.budget.max_seconds - net_out.seconds;
                    if share <= 0.0 {
                        break;
                    }
                    budget.max_seconds = budget.max_seconds.min(share);
                }
                self.nets.max_slots = (NET_NODE_FLOATS / per_node.max(1)).max(1);
                self.nets.slots = 0;
                self.nets.slot_of.clear();
                let mut ranker = NetRanker {
                    net,
                    state,
                    fov,
                    guides,
                    root,
                    nn: &mut self.nets,
                    ranking,
                };
                let mut rng = Rng::from_keys(&[key, t as u64, 2 + j as u64]);
                let out =
                    self.lacam
                        .solve_with(grid, dist, pos, goals, &mut rng, budget, &mut ranker);
                self.spent.0 += out.nodes;
                self.spent.1 += out.seconds;
                net_nodes += self.nets.slots;
                net_out.nodes += out.nodes;
                net_out.generated += out.generated;
                net_out.seconds += out.seconds;
                if out.status != Status::Solved {
                    break;
                }
                let steps = self.lacam.plan_steps();
                if steps.saturating_sub(1) > limit {
                    continue;
                }
                net_ok = true;
                self.cand.clear();
                for k in 0..steps {
                    self.cand.extend_from_slice(self.lacam.plan_config(k));
                }
                let cost = traj_cost(&self.cand, goals);
                let fits = !ref_solved
                    || (cost.0 <= ref_cost.0
                        && cost.1 <= ref_cost.1
                        && cost.2 <= ref_cost.2
                        && cost != ref_cost);
                if fits && best.is_none_or(|b| cost < b) {
                    best = Some(cost);
                    std::mem::swap(&mut self.best, &mut self.cand);
                }
            }
            let net_chosen = best.is_some();
            if net_chosen {
                std::mem::swap(&mut self.traj, &mut self.best);
            }
            let solved = ref_solved || net_ok;
            let mut seconds = ref_out.seconds + net_out.seconds;
            if self.refine && solved && self.traj.ends_with(goals) {
                let started = std::time::Instant::now();
                let deadline = self
                    .budget
                    .left(self.spent.0, self.spent.1)
                    .filter(|b| b.max_seconds > 0.0)
                    .map(|b| started + std::time::Duration::from_secs_f64(b.max_seconds));
                if deadline.is_some() || self.budget.max_seconds <= 0.0 {
                    let mut rng = Rng::from_keys(&[key, t as u64, 1]);
                    self.refiner.refine_configs(
                        grid,
                        dist,
                        goals,
                        &mut self.traj,
                        &mut rng,
                        deadline,
                    );
                }
                let s = started.elapsed().as_secs_f64();
                self.spent.1 += s;
                seconds += s;
            }
            // The shield's plan exists once all its searches ran: its first and final
            // solution are the trajectory it follows.
            let (plan_s, plan_soc) = if solved {
                (seconds, traj_cost(&self.traj, goals).2 as u32)
            } else {
                (0.0, 0)
            };
            let outcome = Outcome {
                status: if solved {
                    Status::Solved
                } else {
                    Status::BudgetExceeded
                },
                nodes: ref_out.nodes + net_out.nodes,
                generated: ref_out.generated + net_out.generated,
                seconds,
                first_solution_s: plan_s,
                first_solution_soc: plan_soc,
                final_solution_s: plan_s,
                final_solution_soc: plan_soc,
            };
            let makespan = if solved {
                traj_cost(&self.traj, goals).0 as u32
            } else {
                0
            };
            let lb = (0..n)
                .map(|i| state.dist.dist(i, pos[i]))
                .max()
                .unwrap_or(0);
            self.log.push(ShieldSearch {
                plan: PlanLog {
                    env,
                    episode,
                    t,
                    outcome,
                    makespan,
                    lb,
                },
                reference_searches: searches,
                reference_solved: ref_solved,
                reference_cost: (ref_cost.0 as u32, ref_cost.1 as u64),
                net_nodes,
                net_solved: net_ok,
                net_chosen,
            });
            self.start = t;
            self.has_plan = self.traj.len() >= 2 * n;
            if !self.on_plan(pos, t) {
                // Without a plan the reference either reached the step limit (the
                // caller's PIBT steps fill it) or found nothing within the budget.
                self.gave_up = self.teacher.gave_up();
                return false;
            }
        }
        let n = pos.len();
        let k = (t - self.start) as usize + 1;
        let next = &self.traj[k * n..(k + 1) * n];
        for i in 0..n {
            actions[i] = action_between(&state.grid, pos[i], next[i]);
        }
        true
    }
}
