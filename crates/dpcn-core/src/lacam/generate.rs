//! LaCAM's configuration generator: PIBT under a node's low-level constraints, the best
//! of several runs, with the scatter's next cell and a ranker's order on top of the
//! distance order.

use super::scatter::Scatter;
use super::{Lacam, NodeRanker};
use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::interrupt;
use crate::pibt::{put_first, CandidateOrder, DistOrder};
use crate::rng::Rng;
use std::time::Instant;

impl Lacam {
    /// Phase: the configuration generator from `node` under constraint chain `c` (at
    /// `depth`), run `pibt_runs` times; the best configuration (lowest
    /// [`successor_cost`]) goes to `self.cand`. False when no run placed every agent.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn generate(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        goals: &[Cell],
        node: u32,
        (c, depth): (u32, usize),
        rng: &mut Rng,
        ranker: &mut dyn NodeRanker,
    ) -> bool {
        let n = self.n;
        let base = node as usize * n;
        let q = &self.configs[base..base + n];
        for (i, &p) in q.iter().enumerate() {
            self.occ[p as usize] = i as u32;
        }
        let runs = self.options.pibt_runs.max(1);
        // No successor scores below the parent's sum of distances (each agent one step
        // closer, or resting on its goal): a run that reaches it ends the runs.
        let floor: u64 = if runs > 1 {
            (0..n).map(|i| dist.dist(i, q[i]) as u64).sum()
        } else {
            0
        };
        let mut best = u64::MAX;
        for _ in 0..runs {
            self.pibt.begin(grid.cells(), n);
            let mut fixed = true;
            let (mut k, mut d) = (c, depth);
            while fixed && d > 0 {
                let con = self.constraints[k as usize];
                let who = self.order[base + d - 1] as usize;
                fixed = self.pibt.fix(who, con.cell, q, &self.occ);
                (k, d) = (con.parent, d - 1);
            }
            let ok = fixed && {
                let order = &self.order[base..base + n];
                let mut cand = RankedOrder {
                    grid,
                    dist,
                    rng: &mut *rng,
                    ranker: &mut *ranker,
                    node,
                    scatter: self.use_scatter.then_some(&self.scatter),
                };
                if self.options.swap {
                    self.pibt
                        .run_with_swap(grid, dist, q, &self.occ, order, &mut cand)
                } else {
                    self.pibt.run(grid, q, &self.occ, order, &mut cand)
                }
            };
            if ok {
                let cost = if runs == 1 {
                    0
                } else {
                    successor_cost(dist, goals, q, self.pibt.next())
                };
                if cost < best {
                    best = cost;
                    self.cand.clear();
                    self.cand.extend_from_slice(self.pibt.next());
                }
            }
            self.pibt.end();
            // Constraints that conflict do so in every run.
            if !fixed || best <= floor {
                break;
            }
            // One node's runs can take long (many agents, many runs): the clock is read
            // between them.
            if self.out_of_time() {
                self.expired = true;
                break;
            }
        }
        for &p in q {
            self.occ[p as usize] = NONE;
        }
        best != u64::MAX
    }

    /// The time budget is spent, or an interruption asked the search to stop.
    pub(super) fn out_of_time(&self) -> bool {
        interrupt::requested() || self.deadline.is_some_and(|d| Instant::now() >= d)
    }
}

/// The best-of-k runs' score of a successor `to` of `from` (lacam3's f of the new node):
/// the sum-of-costs step (agents not resting on their goals) plus the sum of the
/// distances left.
pub(super) fn successor_cost(dist: &DistTable, goals: &[Cell], from: &[Cell], to: &[Cell]) -> u64 {
    let mut f = 0u64;
    for i in 0..to.len() {
        f += (from[i] != goals[i] || to[i] != goals[i]) as u64 + dist.dist(i, to[i]) as u64;
    }
    f
}

/// The distance order (the scatter's next cell first, when on) with a ranker's
/// re-ordering on top.
pub(super) struct RankedOrder<'a> {
    grid: &'a Grid,
    dist: &'a DistTable,
    rng: &'a mut Rng,
    ranker: &'a mut dyn NodeRanker,
    node: u32,
    /// The scatter's paths, when PIBT follows them.
    scatter: Option<&'a Scatter>,
}

impl CandidateOrder for RankedOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let mut inner = DistOrder {
            grid: self.grid,
            dist: self.dist,
            rng: &mut *self.rng,
        };
        let len = inner.order(i, from, out);
        // The scatter's next cell first, the rest in the distance order.
        if let Some(v) = self.scatter.and_then(|s| s.next(i, from)) {
            put_first(&mut out[..len], v);
        }
        self.ranker
            .rank(self.node, i, from, &mut out[..len], &mut *self.rng);
        len
    }
}
