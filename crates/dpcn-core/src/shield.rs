//! Shields (issue 15): a learned policy's preferences inside a planner that cannot
//! collide (`pibt`) or that is also complete (`lacam`).
//!
//! `pibt` (CS-PIBT, Veerapaneni et al., ICAPS 2024): a policy's p_i order each agent's
//! PIBT candidates, PIBT's priority inheritance and priorities decide who yields, so the
//! joint move is collision-free by construction while following the policy where it can.
//! Candidates are sorted by p_i, or sampled without replacement in proportion to p_i (an
//! exponential race); moves of probability 0 come last, nearer to the goal first.
//!
//! `lacam` ([`LacamShield`]): LaCAM whose configuration generator is that policy-ordered
//! PIBT, measured against the core's LaCAM. Every search node's p_i come from the
//! intention network evaluated on the node's own configuration (observations written by
//! the core's observation code from the node's positions, the LSTM state and messages
//! carried from the parent node), so the search's first successors are the policy's
//! choices. The network's state costs memory per node, so only the first
//! [`NET_NODE_FLOATS`] floats' worth of nodes are ranked by it; later nodes keep PIBT's
//! distance order. Before that search, the shield plays the core's LaCAM policy (what
//! `--policy lacam` executes) offline to the step limit, and the env follows the
//! network-ranked plan only where it is no worse in EL and TM (and better in one) or
//! where LaCAM alone does not reach the goals: SR, EL and TM are never worse than
//! LaCAM's on the same instance, by construction, and the learned preferences decide
//! where they find a better plan.

use crate::dist::DistTable;
use crate::error::{Error, Result};
use crate::expert::{action_between, sort_by_key, CandidateOrder};
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::lacam::{Budget, Lacam, NodeRanker, Outcome, Status};
use crate::negotiate::{Negotiation, MAX_SET};
use crate::nets::planner::VEC_DIST;
use crate::nets::pnse::{Member, PnseScratch};
use crate::nets::{softmax, IntentionNet, IntentionScratch, Pnse};
use crate::obs::{obs_len, write_observations, VEC_LEN};
use crate::reward::{compute_rewards, BlockScratch};
use crate::rng::Rng;
use crate::state::{State, View};
use crate::teacher::LacamTeacher;

/// Which shield stands between the policy and the env.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shield {
    /// The paper's DPCN: intentions negotiated, no shield.
    None,
    /// PIBT with candidates sorted by p_i.
    Pibt,
    /// PIBT with candidates sampled from p_i without replacement.
    PibtSample,
    /// LaCAM with the policy-ordered PIBT as configuration generator (complete).
    Lacam,
}

impl Shield {
    /// Every shield, in the order CLIs list them: the one list the binding exports
    /// (`dpcn._core.SHIELDS`).
    pub const ALL: [Shield; 4] = [
        Shield::None,
        Shield::Pibt,
        Shield::PibtSample,
        Shield::Lacam,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Shield::None => "none",
            Shield::Pibt => "pibt",
            Shield::PibtSample => "pibt-sample",
            Shield::Lacam => "lacam",
        }
    }

    /// One line for help texts.
    pub fn help(self) -> &'static str {
        match self {
            Shield::None => "the paper's DPCN: intentions and negotiation, no shield",
            Shield::Pibt => {
                "PIBT whose candidate moves per agent are sorted by the policy's p_i, \
                 sampled from p_i for an agent without progress for 3 steps (collision-free)"
            }
            Shield::PibtSample => {
                "PIBT whose candidate order per agent is sampled from p_i \
                 without replacement (collision-free)"
            }
            Shield::Lacam => {
                "LaCAM whose configuration generator is the policy-ordered PIBT, the \
                 network evaluated at the search nodes; its plan is followed where it beats \
                 LaCAM alone's in EL and TM (complete, never worse than LaCAM)"
            }
        }
    }

    pub fn parse(s: &str) -> Result<Shield> {
        Shield::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| Error::config("shield", s, "expected none, pibt, pibt-sample or lacam"))
    }
}

/// Timesteps without progress (no new closest distance to the goal since it was last on
/// the goal) after which the sorted `pibt` shield samples an agent's order from p_i
/// (as `pibt-sample` does) instead of sorting it: the sorted order is deterministic, so
/// two agents that push each other back and forth (a corridor swap) would repeat the
/// same cycle forever; sampling breaks it. Picked on seed-1 ablation instances among
/// 2, 3, 4 and 8, and over mixing the stalled agents' p_i with the uniform distribution
/// (docs/results.md).
pub const STALL_STEPS: u32 = 3;

/// Which agents' candidate orders are sampled from p_i rather than sorted by it.
#[derive(Debug, Clone, Copy)]
pub enum Sampling<'a> {
    /// None: sorted by p_i.
    Never,
    /// Every agent (`pibt-sample`).
    Always,
    /// Agents whose entry (timesteps without progress) is at least [`STALL_STEPS`].
    Stalled(&'a [u32]),
}

/// Candidate order from p_i (5 floats per agent, action order).
pub struct ProbOrder<'a> {
    pub grid: &'a Grid,
    pub dist: &'a DistTable,
    pub probs: &'a [f32],
    /// Who samples; the samples come from `rng`.
    pub sampling: Sampling<'a>,
    pub rng: &'a mut Rng,
}

impl CandidateOrder for ProbOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let sample = match self.sampling {
            Sampling::Never => false,
            Sampling::Always => true,
            Sampling::Stalled(s) => s[i] >= STALL_STEPS,
        };
        let mut key = [0u64; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            let Some(v) = self.grid.step(from, a) else {
                continue;
            };
            let p = self.probs[i * NUM_ACTIONS + a].max(0.0) as f64;
            // Smaller key first. Positive p: 1 - p (sorted) or Exp(1) / p (sampled; the
            // order of an exponential race is sampling without replacement); then the
            // distance to the goal.
            let primary: u64 = if p > 0.0 {
                let k = if sample {
                    -(1.0 - self.rng.next_f64()).ln() / p
                } else {
                    1.0 - p
                };
                (k.clamp(0.0, 4e6) * 1e6) as u64
            } else {
                (1 << 43) - 1
            };
            let d = (self.dist.dist(i, v) as u64).min((1 << 20) - 1);
            key[len] = (primary << 20) | d;
            out[len] = v;
            len += 1;
        }
        sort_by_key(&mut out[..len], &mut key[..len]);
        len
    }
}

/// Per agent, timesteps without progress toward its goal (see [`STALL_STEPS`]): `best`
/// holds the closest distance reached since the agent last settled on its goal (stood
/// on it at two timesteps in a row). Call once per timestep before planning; `reset` at
/// the episode's start.
///
/// A visit of one timestep to the goal is not progress: in the livelocks the sorted
/// shield left on paper-random 256a (docs/results.md), two agents next to each other's
/// goals cycle with period 4, each on its goal for one timestep per cycle and pushed off
/// it at the next; counting those visits as progress kept the stall counter below
/// [`STALL_STEPS`] forever.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    pub best: Vec<u32>,
    pub stall: Vec<u32>,
    /// On the goal at the previous update.
    pub on_goal: Vec<bool>,
}

impl Progress {
    pub fn update(&mut self, dist: &DistTable, pos: &[Cell], goals: &[Cell], reset: bool) {
        if reset || self.best.len() != pos.len() {
            self.best.clear();
            self.best
                .extend((0..pos.len()).map(|i| dist.dist(i, pos[i])));
            self.stall.clear();
            self.stall.resize(pos.len(), 0);
            self.on_goal.clear();
            self.on_goal
                .extend(pos.iter().zip(goals).map(|(p, g)| p == g));
            return;
        }
        for i in 0..pos.len() {
            let d = dist.dist(i, pos[i]);
            let on_goal = pos[i] == goals[i];
            if on_goal && self.on_goal[i] {
                // Settled on the goal: once pushed off, any step back counts.
                self.best[i] = u32::MAX;
                self.stall[i] = 0;
            } else if d < self.best[i] {
                self.best[i] = d;
                self.stall[i] = 0;
            } else {
                self.stall[i] += 1;
            }
            self.on_goal[i] = on_goal;
        }
    }
}

/// How a PIBT shield breaks ties between agents of equal PIBT priority (equal time since
/// the goal was last reached, the priority's integer part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ShieldTies {
    /// The initial distance to the goal (PIBT's own tie-break), kept all episode.
    #[default]
    Distance,
    /// PNSE's scores reorder the members of each conflict set the agents' most likely
    /// intentions would form this timestep ([`PnseTies`]); other agents keep the
    /// distance order.
    Pnse,
}

impl ShieldTies {
    /// Every tie-break, in the order CLIs list them (`dpcn._core.SHIELD_TIES`).
    pub const ALL: [ShieldTies; 2] = [ShieldTies::Distance, ShieldTies::Pnse];

    pub fn name(self) -> &'static str {
        match self {
            ShieldTies::Distance => "distance",
            ShieldTies::Pnse => "pnse",
        }
    }

    /// One line for help texts.
    pub fn help(self) -> &'static str {
        match self {
            ShieldTies::Distance => {
                "the initial distance to the goal, farther first (PIBT's own tie-break)"
            }
            ShieldTies::Pnse => {
                "PNSE's scores order the members of each conflict set the agents' most \
                 likely intentions would form, likely winners first; other agents keep the \
                 distance order (needs PNSE weights; pibt and pibt-sample only)"
            }
        }
    }

    pub fn parse(s: &str) -> Result<ShieldTies> {
        ShieldTies::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| Error::config("shield-ties", s, "expected distance or pnse"))
    }

    /// Clear errors for combinations that cannot work: PNSE ties need PNSE weights and a
    /// shield whose priorities they break (`pibt`, `pibt-sample`; the `lacam` shield's
    /// generator keeps LaCAM's own priorities).
    pub fn check(self, shield: Shield, has_pnse: bool) -> Result<()> {
        if self == ShieldTies::Distance {
            return Ok(());
        }
        if !matches!(shield, Shield::Pibt | Shield::PibtSample) {
            return Err(Error::config(
                "shield-ties",
                self.name(),
                format!(
                    "PNSE breaks the ties of PIBT shield priorities: use --shield pibt or \
                     pibt-sample, not {}",
                    shield.name()
                ),
            ));
        }
        if !has_pnse {
            return Err(Error::config(
                "shield-ties",
                self.name(),
                "PNSE tie-breaking needs PNSE weights (--pnse FILE)",
            ));
        }
        Ok(())
    }
}

/// PNSE tie-breaking for the PIBT shields (issue 15: "priorities as in PIBT, ties broken
/// by PNSE scores where a PNSE is given"). A shield never forms conflict sets itself, so
/// each timestep the sets that the agents' most likely intentions (argmax p_i over the
/// executable moves, the top of the sorted shield's candidate lists) would form in a
/// first negotiation round (eq. B1, the negotiation's own code) are scored by PNSE as
/// the negotiation scores a set (same member features). Within each set, the members'
/// tie-break fractions (the fraction of the PIBT priority, [0, 0.5] from the initial
/// distance) are dealt out again in the order of PNSE's scores: the likeliest winner
/// takes the highest fraction of the set, the next the second, and so on (an agent in
/// two sets: the sets in turn). The integer part (timesteps since the goal) is PIBT's
/// and every other agent keeps its fraction, so PNSE only decides the order among
/// agents of equal waiting time that want one cell (or each other's cells), and the
/// fractions are for this timestep only (the priorities kept across timesteps are not
/// changed).
///
/// The other design measured (docs/results.md): members' fractions 0.5 + 0.49 q (q the
/// softmax of the set's scores), above every distance fraction, so contested agents go
/// before all others of equal waiting time. It moved the distance order more and had
/// the worse EL/LB of the two.
///
/// No stream is drawn (the same seed gives the same run at any thread count) and the
/// buffers are reused.
#[derive(Debug, Clone, Default)]
pub struct PnseTies {
    neg: Negotiation,
    intentions: Vec<u8>,
    pnse: PnseScratch,
    /// Per agent: this timestep's tie-break fraction, or a negative value for an agent
    /// in no conflict set (it keeps its priority).
    pub ties: Vec<f32>,
}

impl PnseTies {
    /// This timestep's tie-break fractions from p_i (5 per agent), c_i (`hidden`, `l` per
    /// agent), v_i (`vec`, [`VEC_LEN`] per agent: PNSE reads the distance) and the PIBT
    /// priorities (`priority`, whose fractions are dealt out again).
    #[allow(clippy::too_many_arguments)]
    pub fn compute(
        &mut self,
        pnse: &Pnse,
        view: &View,
        probs: &[f32],
        hidden: &[f32],
        l: usize,
        vec: &[f32],
        priority: &[f32],
    ) -> &[f32] {
        let n = view.pos.len();
        debug_assert_eq!(priority.len(), n);
        self.intentions.clear();
        self.intentions.extend((0..n).map(|i| {
            let p = &probs[i * NUM_ACTIONS..(i + 1) * NUM_ACTIONS];
            let mut best = 0;
            for a in 1..NUM_ACTIONS {
                if view.grid.step(view.pos[i], a).is_some() && p[a] > p[best] {
                    best = a;
                }
            }
            best as u8
        }));
        self.ties.clear();
        self.ties.resize(n, -1.0);
        let Self {
            neg,
            intentions,
            pnse: scratch,
            ties,
        } = self;
        for set in neg.first_round_sets(view, intentions) {
            let ms = set.members();
            let len = ms.len();
            let mut members = [Member {
                hidden: &[],
                intention: 0,
                dist: 0.0,
            }; MAX_SET];
            let mut frac = [0f32; MAX_SET];
            for (j, &m) in ms.iter().enumerate() {
                let m = m as usize;
                members[j] = Member {
                    hidden: &hidden[m * l..(m + 1) * l],
                    intention: intentions[m],
                    dist: vec[m * VEC_LEN + VEC_DIST],
                };
                frac[j] = if ties[m] >= 0.0 {
                    ties[m]
                } else {
                    priority[m].fract()
                };
            }
            let mut scores = [0f32; MAX_SET];
            pnse.scores_with(scratch, &members[..len], set.kind, &mut scores);
            // Highest fraction to the highest score; equal scores by member order (ids
            // ascend), so the result is a function of the scores alone.
            frac[..len].sort_by(|a, b| b.total_cmp(a));
            let mut rank: [usize; MAX_SET] = std::array::from_fn(|j| j);
            rank[..len].sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
            for (&j, &f) in rank[..len].iter().zip(&frac[..len]) {
                ties[ms[j] as usize] = f;
            }
        }
        &self.ties
    }
}

/// Floats of network state (h, c, messages, p_i) one LaCAM shield search may hold for its
/// nodes: 32 MB, e.g. 390 nodes at 128 agents with the shipped network.
pub const NET_NODE_FLOATS: usize = 8 << 20;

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
        write_observations(&view, &mut nn.obs, &mut nn.vec);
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
/// LaCAM teacher of `teacher.rs`, same per-episode key, same budget, its PIBT steps
/// after a search that found nothing) to the step limit, offline: that is the reference
/// trajectory, exactly what LaCAM alone executes on the instance (with a node budget;
/// a time budget may end a search at another point). Then the network-ranked search
/// runs from the same configuration with its own budget, and the env follows its plan
/// only where it reaches the goals within the step limit and is no worse than the
/// reference in both EL (timesteps) and TM (moves) and better in one, or where the
/// reference does not reach the goals. So SR, EL and TM are never worse than LaCAM's on
/// the same instance, by construction.
#[derive(Debug, Clone, Default)]
pub struct LacamShield {
    pub budget: Budget,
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

/// A trajectory's EL and TM: (timesteps, moves) of `traj` (configurations of n cells).
fn traj_cost(traj: &[Cell], n: usize) -> (usize, usize) {
    let steps = traj.len() / n.max(1);
    let moves = (1..steps)
        .map(|t| {
            let (a, b) = (&traj[(t - 1) * n..t * n], &traj[t * n..(t + 1) * n]);
            a.iter().zip(b).filter(|(x, y)| x != y).count()
        })
        .sum();
    (steps.saturating_sub(1), moves)
}

/// One plan of the LaCAM shield: the reference (LaCAM alone) and the network-ranked
/// search from the same configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShieldSearch {
    pub env: u32,
    pub episode: u64,
    /// Timestep the plan starts from (0: from the starts).
    pub t: u32,
    /// Both searches together: solved when the trajectory followed reaches the goals
    /// within the step limit; nodes and seconds of every search (the reference's
    /// re-plans included).
    pub outcome: Outcome,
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
    /// Timesteps of the trajectory followed from `t` (0 unless solved).
    pub makespan: u32,
}

impl LacamShield {
    /// Start an episode.
    pub fn reset(&mut self) {
        self.has_plan = false;
        self.traj.clear();
        self.start = 0;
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
    ) -> (bool, u32, Outcome) {
        let (grid, dist, goals) = (&state.grid, &state.dist, &state.goals);
        let n = state.pos.len();
        self.teacher.budget = self.budget;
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
        while t < max_steps && self.pos != *goals {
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
            self.traj.extend_from_slice(&self.pos);
            t += 1;
        }
        for &c in &self.pos {
            self.occ[c as usize] = NONE;
        }
        let mut sum = Outcome {
            status: Status::Solved,
            nodes: 0,
            generated: 0,
            seconds: 0.0,
        };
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
            let (ref_solved, searches, ref_out) =
                self.play_reference(state, t, key, max_steps, (env, episode));
            let ref_cost = traj_cost(&self.traj, n);
            // The network-ranked searches (RANKINGS): each with its own budget of the
            // reference's size; the network is evaluated on the first nodes only
            // (memory: NET_NODE_FLOATS), the nodes past them keep PIBT's distance order.
            // The best plan (EL, then TM) that reaches the goals within the step limit
            // and is no worse than the reference in both, and better in one, is kept;
            // any solved plan where the reference does not reach the goals.
            let per_node = n * (2 * net.cfg.lstm + net.cfg.msg_dim + NUM_ACTIONS);
            let limit = (max_steps - t) as usize;
            let (grid, dist) = (&state.grid, &state.dist);
            let mut best: Option<(usize, usize)> = None;
            let mut net_out = Outcome {
                status: Status::BudgetExceeded,
                nodes: 0,
                generated: 0,
                seconds: 0.0,
            };
            let (mut net_ok, mut net_nodes) = (false, 0);
            for (j, &ranking) in RANKINGS.iter().enumerate() {
                self.nets.max_slots = (NET_NODE_FLOATS / per_node.max(1)).max(1);
                self.nets.slots = 0;
                self.nets.slot_of.clear();
                let mut ranker = NetRanker {
                    net,
                    state,
                    fov,
                    root,
                    nn: &mut self.nets,
                    ranking,
                };
                let mut rng = Rng::from_keys(&[key, t as u64, 2 + j as u64]);
                let out = self.lacam.solve_with(
                    grid,
                    dist,
                    pos,
                    goals,
                    &mut rng,
                    self.budget,
                    &mut ranker,
                );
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
                let cost = traj_cost(&self.cand, n);
                let fits = !ref_solved
                    || (cost.0 <= ref_cost.0 && cost.1 <= ref_cost.1 && cost != ref_cost);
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
            let outcome = Outcome {
                status: if solved {
                    Status::Solved
                } else {
                    Status::BudgetExceeded
                },
                nodes: ref_out.nodes + net_out.nodes,
                generated: ref_out.generated + net_out.generated,
                seconds: ref_out.seconds + net_out.seconds,
            };
            self.log.push(ShieldSearch {
                env,
                episode,
                t,
                outcome,
                reference_searches: searches,
                reference_solved: ref_solved,
                reference_cost: (ref_cost.0 as u32, ref_cost.1 as u64),
                net_nodes,
                net_solved: net_ok,
                net_chosen,
                makespan: if solved {
                    traj_cost(&self.traj, n).0 as u32
                } else {
                    0
                },
            });
            self.start = t;
            self.has_plan = self.traj.len() >= 2 * n;
            if !self.on_plan(pos, t) {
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
#[cfg(test)]
mod tests {
    use super::*;
    use crate::expert::Pibt;
    use crate::instance::random_agents;
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;

    fn roll(
        g: &Grid,
        starts: &[Cell],
        goals: &[Cell],
        probs_of: &mut dyn FnMut(&[Cell], &mut [f32]),
        sample: bool,
        limit: usize,
    ) -> Vec<Vec<Cell>> {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut pibt = Pibt::default();
        let mut rng = Rng::from_keys(&[7]);
        let mut pos = starts.to_vec();
        let mut path = vec![pos.clone()];
        let mut act = vec![0u8; pos.len()];
        let mut probs = vec![0f32; pos.len() * NUM_ACTIONS];
        for _ in 0..limit {
            if pos == goals {
                break;
            }
            let mut occ = vec![NONE; g.cells()];
            for (i, &c) in pos.iter().enumerate() {
                occ[c as usize] = i as u32;
            }
            probs_of(&pos, &mut probs);
            let mut order = ProbOrder {
                grid: g,
                dist: &d,
                probs: &probs,
                sampling: if sample {
                    Sampling::Always
                } else {
                    Sampling::Never
                },
                rng: &mut rng,
            };
            pibt.plan_with(g, &pos, goals, &occ, &d, &mut order, &mut act);
            for i in 0..pos.len() {
                pos[i] = g.step(pos[i], act[i] as usize).unwrap();
            }
            path.push(pos.clone());
        }
        path
    }

    #[test]
    fn the_shield_never_collides_whatever_the_policy_says() {
        let mut rng = Rng::from_keys(&[11]);
        for k in 0..20 {
            let g = random_grid(10, 10, 0.2, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 25, &mut rng).unwrap();
            let mut noise = Rng::from_keys(&[k]);
            let mut random_policy = |_: &[Cell], p: &mut [f32]| {
                for x in p.iter_mut() {
                    *x = noise.next_f32();
                }
            };
            let path = roll(&g, &starts, &goals, &mut random_policy, k % 2 == 0, 60);
            validate_solution(&g, &starts, None, &path).unwrap();
        }
    }

    #[test]
    fn a_goal_visited_once_per_cycle_is_not_progress() {
        // The livelock of paper-random 256a: an agent cycles with period 4 through its
        // goal, on it for one timestep per cycle. Its stall count must reach
        // STALL_STEPS; an agent that settles on its goal, is pushed off for a step and
        // comes back must not count as stalled.
        let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
        let goal = [g.cell(1, 1)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goal);
        let cycle = [g.cell(1, 2), g.cell(1, 3), g.cell(1, 2), g.cell(1, 1)];
        let mut pr = Progress::default();
        pr.update(&d, &[g.cell(1, 3)], &goal, true);
        let mut most = 0;
        for t in 0..16 {
            pr.update(&d, &[cycle[t % 4]], &goal, false);
            most = most.max(pr.stall[0]);
        }
        assert!(most >= STALL_STEPS, "{most}");
        let visit = [g.cell(1, 1), g.cell(1, 1), g.cell(1, 2), g.cell(1, 1)];
        let mut pr = Progress::default();
        pr.update(&d, &[g.cell(1, 2)], &goal, true);
        for _ in 0..4 {
            for &c in &visit {
                pr.update(&d, &[c], &goal, false);
                assert!(pr.stall[0] < STALL_STEPS, "{pr:?}");
            }
        }
    }

    #[test]
    fn two_agents_on_each_others_goals_pass_when_the_policy_points_the_way() {
        // The policy only ever says "stay": pure DPCN stands still forever here; the
        // shield's priority inheritance still pushes one agent into the pocket.
        let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
        let starts = [g.cell(1, 1), g.cell(1, 2)];
        let goals = [g.cell(1, 2), g.cell(1, 1)];
        let mut stay = |_: &[Cell], p: &mut [f32]| {
            for (k, x) in p.iter_mut().enumerate() {
                *x = if k % NUM_ACTIONS == 0 { 1.0 } else { 0.0 };
            }
        };
        let path = roll(&g, &starts, &goals, &mut stay, false, 50);
        validate_solution(&g, &starts, None, &path).unwrap();
        // Stay is ranked first, so the agents only move when pushed: they stay.
        assert_eq!(path.last().unwrap().as_slice(), &starts);
        // A policy that prefers the goal direction: solved through the pocket.
        let d = {
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            d
        };
        let mut toward = |pos: &[Cell], p: &mut [f32]| {
            for (i, &c) in pos.iter().enumerate() {
                for a in 0..NUM_ACTIONS {
                    let closer = g.step(c, a).is_some_and(|v| d.dist(i, v) < d.dist(i, c));
                    p[i * NUM_ACTIONS + a] = if closer { 0.9 } else { 0.025 };
                }
            }
        };
        let path = roll(&g, &starts, &goals, &mut toward, false, 50);
        validate_solution(&g, &starts, None, &path).unwrap();
        // The LaCAM shield: the same preferences rank the generator's candidates inside
        // LaCAM, which is complete, so the swap through the pocket is found.
        let mut probs = vec![0f32; 2 * NUM_ACTIONS];
        toward(&starts, &mut probs);
        struct Fixed<'a>(&'a Grid, &'a [f32]);
        impl NodeRanker for Fixed<'_> {
            fn node_created(&mut self, _: u32, _: u32, _: &[Cell], _: &[Cell]) {}
            fn rank(&mut self, _: u32, i: usize, from: Cell, cells: &mut [Cell], _: &mut Rng) {
                let (g, probs) = (self.0, self.1);
                cells.sort_by(|&a, &b| {
                    let pa = probs[i * NUM_ACTIONS + action_between(g, from, a) as usize];
                    let pb = probs[i * NUM_ACTIONS + action_between(g, from, b) as usize];
                    pb.total_cmp(&pa)
                });
            }
        }
        let mut rank = Fixed(&g, &probs);
        let mut l = Lacam::default();
        let out = l.solve_with(
            &g,
            &d,
            &starts,
            &goals,
            &mut Rng::from_keys(&[1]),
            Budget::default(),
            &mut rank,
        );
        assert_eq!(out.status, Status::Solved);
        validate_solution(&g, &starts, Some(&goals), &l.plan_paths()).unwrap();
    }
}

/// PNSE tie-breaking of the PIBT shields' priorities, with a hand-built PNSE.
#[cfg(test)]
mod tie_tests {
    use std::collections::HashMap;
    use std::sync::Arc;

    use super::*;
    use crate::expert::Pibt;
    use crate::instance::Instance;
    use crate::nets::{Weights, MEMBER_FEATURES};

    /// A PNSE of width 1 whose score of a member is tanh(relu(c_i[0])): the member with
    /// the larger first hidden unit is the likelier winner.
    fn first_unit_pnse(hd: usize) -> Pnse {
        let mut t: HashMap<String, (Vec<usize>, Vec<f32>)> = HashMap::new();
        let inp = hd + MEMBER_FEATURES;
        let mut enc0 = vec![0.0; inp];
        enc0[0] = 1.0;
        t.insert("encode.0.weight".into(), (vec![1, inp], enc0));
        t.insert("encode.0.bias".into(), (vec![1], vec![0.0]));
        t.insert("encode.2.weight".into(), (vec![1, 1], vec![1.0]));
        t.insert("encode.2.bias".into(), (vec![1], vec![0.0]));
        t.insert("w_member.weight".into(), (vec![1, 1], vec![1.0]));
        t.insert("w_glimpse.weight".into(), (vec![1, 1], vec![0.0]));
        t.insert("w_glimpse.bias".into(), (vec![1], vec![0.0]));
        t.insert("v.weight".into(), (vec![1, 1], vec![1.0]));
        let cfg = serde_json::json!({"hidden_dim": hd, "width": 1});
        Pnse::from_weights(&Weights::from_tensors("hand-built", "pnse", cfg, t)).unwrap()
    }

    /// Agent 0 (3 from its goal) and agent 1 (2 from its goal) both want the centre of a
    /// 3x4 room; agent 2 stands apart. Their PIBT priorities tie in the integer part
    /// (timesteps since the goal: 0), and the distance fractions put agent 0 first.
    /// Returns who takes the centre, with the distance ties or with PNSE's, agent k's
    /// first hidden unit being `units[k]`; and the tie-break fractions used.
    fn who_takes_the_centre(units: Option<[f32; 3]>) -> (usize, Vec<f32>) {
        let g = Arc::new(Grid::from_ascii("....\n....\n....\n").unwrap());
        let centre = g.cell(1, 1);
        let inst = Instance {
            grid: g.clone(),
            starts: vec![g.cell(1, 0), g.cell(0, 1), g.cell(0, 3)],
            goals: vec![g.cell(1, 3), g.cell(2, 1), g.cell(2, 3)],
        };
        let state = State::new(inst);
        let n = 3;
        // Everyone's p_i: the move toward the goal (agent 0 right, 1 down, 2 down).
        let mut probs = vec![0.05f32; n * NUM_ACTIONS];
        for (i, a) in [4usize, 2, 2].into_iter().enumerate() {
            probs[i * NUM_ACTIONS + a] = 0.8;
        }
        let mut pibt = Pibt::default();
        pibt.swap = true;
        pibt.reset(&state.dist, &state.pos);
        let frac: Vec<f32> = pibt.priority.iter().map(|p| p.fract()).collect();
        assert!(frac[0] > frac[1], "{frac:?}");
        let mut tie = PnseTies::default();
        let hd = 2;
        let ties = units.map(|u| {
            let hidden: Vec<f32> = (0..n * hd)
                .map(|k| if k % hd == 0 { u[k / hd] } else { 0.0 })
                .collect();
            let vec = vec![0.0; n * VEC_LEN];
            let pnse = first_unit_pnse(hd);
            let view = state.view(3);
            tie.compute(&pnse, &view, &probs, &hidden, hd, &vec, &pibt.priority)
                .to_vec()
        });
        let mut rng = Rng::from_keys(&[3]);
        let mut order = ProbOrder {
            grid: &state.grid,
            dist: &state.dist,
            probs: &probs,
            sampling: Sampling::Never,
            rng: &mut rng,
        };
        let before = pibt.priority.clone();
        let mut act = vec![0u8; n];
        let v = state.view(3);
        pibt.plan_with_ties(
            v.grid,
            v.pos,
            v.goals,
            v.occ,
            v.dist,
            &mut order,
            ties.as_deref(),
            &mut act,
        );
        // The tie-break is this timestep's only: the priorities kept are PIBT's.
        for (b, a) in before.iter().zip(&pibt.priority) {
            assert_eq!(*a, b + 1.0);
        }
        let next: Vec<Cell> = (0..n)
            .map(|i| g.step(state.pos[i], act[i] as usize).unwrap())
            .collect();
        let who = (0..n).filter(|&i| next[i] == centre).collect::<Vec<_>>();
        assert_eq!(who.len(), 1, "{next:?}");
        (who[0], ties.unwrap_or_default())
    }

    #[test]
    fn pnse_scores_decide_who_of_two_tied_agents_goes_first() {
        let (who, _) = who_takes_the_centre(None);
        assert_eq!(who, 0, "the distance fraction puts the farther agent first");
        // PNSE prefers agent 1: it takes agent 0's (higher) fraction and the centre.
        let (who, ties) = who_takes_the_centre(Some([0.1, 2.0, 5.0]));
        assert_eq!(who, 1, "{ties:?}");
        // PNSE prefers agent 0: the distance order's choice, now PNSE's.
        let (who, kept) = who_takes_the_centre(Some([2.0, 0.1, 0.0]));
        assert_eq!(who, 0, "{kept:?}");
        // The two members' fractions are exchanged; agent 2 is in no conflict set.
        assert_eq!((ties[0], ties[1]), (kept[1], kept[0]));
        assert!(kept[0] > kept[1], "{kept:?}");
        assert!(ties[2] < 0.0 && kept[2] < 0.0, "{ties:?} {kept:?}");
    }

    #[test]
    fn pnse_ties_need_pnse_weights_and_a_pibt_shield() {
        for shield in Shield::ALL {
            ShieldTies::Distance.check(shield, false).unwrap();
        }
        ShieldTies::Pnse.check(Shield::Pibt, true).unwrap();
        ShieldTies::Pnse.check(Shield::PibtSample, true).unwrap();
        for shield in [Shield::None, Shield::Lacam] {
            let err = ShieldTies::Pnse
                .check(shield, true)
                .unwrap_err()
                .to_string();
            assert!(err.contains("--shield pibt or pibt-sample"), "{err}");
        }
        let err = ShieldTies::Pnse
            .check(Shield::Pibt, false)
            .unwrap_err()
            .to_string();
        assert!(err.contains("needs PNSE weights"), "{err}");
        let err = ShieldTies::parse("random").unwrap_err().to_string();
        assert!(err.contains("distance or pnse"), "{err}");
    }
}

/// The shields inside the native planner, with the shipped intention network.
#[cfg(test)]
mod native_tests {
    use std::sync::Arc;

    use super::{Shield, ShieldTies};
    use crate::grid::Grid;
    use crate::instance::{random_agents, Instance, InstanceSource};
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::EpisodeRecord;
    use crate::negotiate::WinnerRule;
    use crate::nets::{IntentionNet, NativePlanner, Pnse};
    use crate::rng::Rng;
    use crate::rollout::run_native;
    use crate::world::{World, WorldConfig};

    fn shipped_net() -> IntentionNet {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../python/dpcn/checkpoints/intention_small.safetensors"
        );
        IntentionNet::read(path).unwrap()
    }

    fn shipped_pnse() -> Pnse {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../python/dpcn/checkpoints/pnse.safetensors"
        );
        Pnse::read(path).unwrap()
    }

    fn play(insts: &[Instance], shield: Shield, threads: usize, envs: usize) -> Vec<EpisodeRecord> {
        play_with(insts, shield, None, threads, envs)
    }

    /// `play` with PNSE loaded and these tie-breaks (winners stay max-id's).
    fn play_with(
        insts: &[Instance],
        shield: Shield,
        ties: Option<ShieldTies>,
        threads: usize,
        envs: usize,
    ) -> Vec<EpisodeRecord> {
        let cfg = WorldConfig {
            max_steps: 128,
            ..Default::default()
        };
        let src = InstanceSource::List(Arc::new(insts.to_vec()));
        let mut w = World::new(cfg, vec![src; envs], threads).unwrap();
        let pnse = ties.map(|_| shipped_pnse());
        let mut p = NativePlanner::new(shipped_net(), pnse, WinnerRule::MaxId, true).unwrap();
        p.shield = shield;
        p.shield_ties = ties.unwrap_or_default();
        // A node budget only: a time budget could end a search at one thread count and
        // not at the other.
        p.lacam_budget = crate::lacam::Budget {
            max_nodes: 50_000,
            max_seconds: 0.0,
        };
        let mut records = run_native(&mut w, &mut p, 5, insts.len() as u64)
            .unwrap()
            .records;
        records.sort_by_key(|r| r.episode);
        records
    }

    fn corridor_cases() -> Vec<Instance> {
        // A corridor with one side pocket: the agents stand on each other's goals (next
        // to each other, then at both ends), so one must wait in the pocket.
        let g = Arc::new(Grid::from_ascii("@@.@@\n.....\n").unwrap());
        let case = |a: (usize, usize), b: (usize, usize)| Instance {
            grid: g.clone(),
            starts: vec![g.cell(a.0, a.1), g.cell(b.0, b.1)],
            goals: vec![g.cell(b.0, b.1), g.cell(a.0, a.1)],
        };
        vec![case((1, 1), (1, 2)), case((1, 0), (1, 4))]
    }

    #[test]
    fn native_shields_solve_the_corridor_swaps() {
        let cases = corridor_cases();
        let dpcn = play(&cases, Shield::None, 1, 1);
        // Reported, not asserted: what the paper's planner does here.
        eprintln!(
            "pure DPCN: solved {:?}, steps {:?}",
            dpcn.iter().map(|r| r.solved).collect::<Vec<_>>(),
            dpcn.iter().map(|r| r.steps).collect::<Vec<_>>()
        );
        for shield in [Shield::Pibt, Shield::PibtSample, Shield::Lacam] {
            for r in play(&cases, shield, 1, 1) {
                assert_eq!((r.collisions, r.conflict_sets), (0, 0));
                assert!(r.solved, "{} on case {}: {r:?}", shield.name(), r.episode);
            }
        }
    }

    /// LaCAM alone (`--policy lacam`) on `insts` with the node budget of `play`.
    fn lacam_alone(insts: &[Instance], envs: usize) -> Vec<EpisodeRecord> {
        let cfg = WorldConfig {
            max_steps: 128,
            ..Default::default()
        };
        let src = InstanceSource::List(Arc::new(insts.to_vec()));
        let mut w = World::new(cfg, vec![src; envs], 1).unwrap();
        w.set_teacher_budget(crate::lacam::Budget {
            max_nodes: 50_000,
            max_seconds: 0.0,
        });
        let opt = crate::rollout::RolloutOptions {
            seed: 5,
            episodes: insts.len() as u64,
            policy: crate::world::BuiltinPolicy::Lacam,
            rule: WinnerRule::MaxId,
            sample: true,
            observe: false,
        };
        let mut records = crate::rollout::run(&mut w, &opt).unwrap().records;
        records.sort_by_key(|r| r.episode);
        records
    }

    #[test]
    fn the_lacam_shield_is_never_worse_than_lacam_alone() {
        // The same instances, seed and node budget for LaCAM alone and the shield, per
        // episode: the shield solves what LaCAM solves, in no more timesteps (EL) and no
        // more moves (TM).
        for insts in [fuzzed(12), corridor_cases()] {
            let lacam = lacam_alone(&insts, 3);
            let shield = play(&insts, Shield::Lacam, 1, 3);
            assert_eq!(lacam.len(), shield.len());
            for (l, s) in lacam.iter().zip(&shield) {
                assert_eq!(l.episode, s.episode);
                assert!(s.solved || !l.solved, "{s:?} vs LaCAM {l:?}");
                if l.solved {
                    let better = s.steps <= l.steps && s.moves <= l.moves;
                    assert!(better, "{s:?} vs LaCAM {l:?}");
                }
            }
        }
    }

    fn fuzzed(count: u64) -> Vec<Instance> {
        let mut rng = Rng::from_keys(&[77]);
        (0..count)
            .map(|k| {
                // One agent count per world: 24 agents on 10x10 to 16x16 maps at 10-30%
                // obstacles (dense on the small ones).
                let side = 10 + (k % 4) as usize * 2;
                let density = [0.1, 0.2, 0.3][k as usize % 3];
                let g = random_grid(side, side, density, Placement::Exact, &mut rng).unwrap();
                let (starts, goals) = random_agents(&g, 24, &mut rng).unwrap();
                Instance {
                    grid: Arc::new(g),
                    starts,
                    goals,
                }
            })
            .collect()
    }

    #[test]
    fn shields_never_collide_and_do_not_depend_on_threads() {
        let insts = fuzzed(12);
        for shield in [Shield::Pibt, Shield::PibtSample, Shield::Lacam] {
            let one = collision_free_at_1_and_2_threads(&insts, shield, None);
            if shield == Shield::Lacam {
                let solved = one.iter().filter(|r| r.solved).count();
                assert_eq!(solved, insts.len(), "{one:?}");
            }
        }
    }

    /// One thread's records, after checking that they have no collision and equal two
    /// threads'.
    fn collision_free_at_1_and_2_threads(
        insts: &[Instance],
        shield: Shield,
        ties: Option<ShieldTies>,
    ) -> Vec<EpisodeRecord> {
        let one = play_with(insts, shield, ties, 1, 3);
        for r in &one {
            // Collisions are counted by the env's execution, not assumed; a shield's
            // joint move is collision-free, so no conflict set ever forms either.
            assert_eq!(
                (r.collisions, r.conflict_sets),
                (0, 0),
                "{}: {r:?}",
                shield.name()
            );
        }
        let two = play_with(insts, shield, ties, 2, 3);
        assert_eq!(key(&one), key(&two), "{}", shield.name());
        one
    }

    fn key(rs: &[EpisodeRecord]) -> Vec<(u64, bool, u32, u64)> {
        rs.iter()
            .map(|r| (r.episode, r.solved, r.steps, r.moves))
            .collect()
    }

    #[test]
    fn pnse_ties_never_collide_and_do_not_depend_on_threads() {
        let insts = fuzzed(12);
        for shield in [Shield::Pibt, Shield::PibtSample] {
            let one = collision_free_at_1_and_2_threads(&insts, shield, Some(ShieldTies::Pnse));
            // PNSE loaded but the distance ties: the run without PNSE, exactly (PNSE
            // picks no winners under max-id and breaks no ties).
            let kept = play_with(&insts, shield, Some(ShieldTies::Distance), 1, 3);
            let plain = play(&insts, shield, 1, 3);
            assert_eq!(key(&kept), key(&plain), "{}", shield.name());
            // And the PNSE ties do change the runs somewhere (they are not a no-op).
            assert_ne!(key(&one), key(&plain), "{}", shield.name());
        }
    }

    #[test]
    fn pnse_ties_without_pnse_or_with_another_shield_are_refused() {
        let insts = corridor_cases();
        let src = InstanceSource::List(Arc::new(insts.clone()));
        let mut w = World::new(WorldConfig::default(), vec![src; 1], 1).unwrap();
        w.reset(5, Some(insts.len() as u64)).unwrap();
        let mut dones = vec![0u8; 1];
        let mut p = NativePlanner::new(shipped_net(), None, WinnerRule::MaxId, true).unwrap();
        p.shield = Shield::Pibt;
        p.shield_ties = ShieldTies::Pnse;
        let err = p.step(&mut w, &mut dones).unwrap_err().to_string();
        assert!(err.contains("needs PNSE weights"), "{err}");
        let mut p =
            NativePlanner::new(shipped_net(), Some(shipped_pnse()), WinnerRule::MaxId, true)
                .unwrap();
        p.shield = Shield::Lacam;
        p.shield_ties = ShieldTies::Pnse;
        let err = p.step(&mut w, &mut dones).unwrap_err().to_string();
        assert!(err.contains("--shield pibt or pibt-sample"), "{err}");
    }
}
