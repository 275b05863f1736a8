//! The shields: a learned policy's preferences inside a planner that cannot collide.
//!
//! `pibt` (CS-PIBT, Veerapaneni et al., "Improving Learnt Local MAPF Policies with
//! Heuristic Search", ICAPS 2024): a policy's p_i order each agent's PIBT candidates;
//! PIBT's priority inheritance decides who yields, so the joint move is collision-free
//! by construction. The `lacam` shield, which drives the networks, is
//! `nets::lacam_shield`; the PNSE tie-break of the PIBT shields is `nets::shield_ties`.

use crate::dist::DistTable;
use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NUM_ACTIONS};
use crate::guide::Guides;
use crate::pibt::{put_first, sort_by_key, CandidateOrder};
use crate::rng::Rng;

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
                 sampled from p_i for an agent without progress for 3 steps; in lifelong \
                 MAPF with a guided network, its teacher's guided PIBT: the guide's cell \
                 first, then p_i (collision-free)"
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
    /// Guides whose next cell goes first in a sorted order (the lifelong shield of a
    /// guided network, as in its teacher's `guide::GuideOrder`); None: p_i alone.
    pub guides: Option<&'a Guides>,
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
        if !sample {
            if let Some(v) = self.guides.and_then(|g| g.next(i)) {
                put_first(&mut out[..len], v);
            }
        }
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
    /// The goal at the previous update: a new one (lifelong MAPF) starts its progress
    /// afresh rather than reading as a stall.
    pub goal: Vec<Cell>,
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
            self.goal.clear();
            self.goal.extend_from_slice(goals);
            return;
        }
        for i in 0..pos.len() {
            let d = dist.dist(i, pos[i]);
            let on_goal = pos[i] == goals[i];
            if goals[i] != self.goal[i] {
                self.goal[i] = goals[i];
                self.best[i] = d;
                self.stall[i] = 0;
            } else if on_goal && self.on_goal[i] {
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::NONE;
    use crate::instance::random_agents;
    use crate::lacam::{Budget, Lacam, NodeRanker, Status};
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;
    use crate::pibt::action_between;
    use crate::pibt::Pibt;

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
                guides: None,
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

    /// A guided order is the p_i order with the guide's next cell moved to the front;
    /// a sampled order ignores the guides (and draws the same stream).
    #[test]
    fn a_guided_order_puts_the_guide_cell_first_and_p_i_orders_the_rest() {
        let mut rng = Rng::from_keys(&[13]);
        let (mut moved, mut checked) = (0, 0);
        for _ in 0..20 {
            let g = random_grid(12, 12, 0.2, Placement::Exact, &mut rng).unwrap();
            let (pos, goals) = random_agents(&g, 20, &mut rng).unwrap();
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            let mut guides = Guides::default();
            guides.update(&g, &d, &pos, &goals);
            let probs: Vec<f32> = (0..pos.len() * NUM_ACTIONS)
                .map(|_| rng.next_f32())
                .collect();
            for sampling in [Sampling::Never, Sampling::Always] {
                let (mut a, mut b) = (Rng::from_keys(&[5]), Rng::from_keys(&[5]));
                let mut plain = ProbOrder {
                    grid: &g,
                    dist: &d,
                    probs: &probs,
                    sampling,
                    rng: &mut a,
                    guides: None,
                };
                let mut guided = ProbOrder {
                    grid: &g,
                    dist: &d,
                    probs: &probs,
                    sampling,
                    rng: &mut b,
                    guides: Some(&guides),
                };
                for (i, &from) in pos.iter().enumerate() {
                    let (mut x, mut y) = ([NONE; NUM_ACTIONS], [NONE; NUM_ACTIONS]);
                    let n = plain.order(i, from, &mut x);
                    assert_eq!(guided.order(i, from, &mut y), n);
                    let mut want = x;
                    if let (Sampling::Never, Some(v)) = (sampling, guides.next(i)) {
                        put_first(&mut want[..n], v);
                        assert_eq!(y[0], v, "agent {i}: the guide's next cell first");
                        moved += (x[0] != v) as usize;
                    }
                    assert_eq!(y[..n], want[..n], "agent {i}");
                    checked += 1;
                }
            }
        }
        assert!(
            checked > 500 && moved > 50,
            "{checked} orders, {moved} moved"
        );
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
