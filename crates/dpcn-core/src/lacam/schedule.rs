//! Iterative refinement beside LaCAM* in one refining search: short slices of it while
//! LaCAM* runs (after the first solution), then the rest of the budget to it alone, as
//! lacam3 runs its refiner beside the search.

use super::iterative_refinement::IDLE_PASSES;
use super::{Budget, Lacam};
use crate::dist::DistTable;
use crate::grid::{Cell, Grid};
use crate::interrupt;
use crate::rng::Rng;
use std::time::Instant;

/// Share of a refining search's time after the first solution that goes to iterative
/// refinement, in slices of [`SLICE_S`] seconds (1.0 gave the same sums of costs on
/// POGEMA's densest random and warehouse cells); without a time budget, one pass of it
/// per [`ITERATIONS_PER_PASS`] iterations of LaCAM* (so a node budget keeps results a
/// function of the seed).
pub const REFINER_SHARE: f64 = 0.8;
pub const SLICE_S: f64 = 0.005;
pub const ITERATIONS_PER_PASS: u64 = 4096;

/// Whether LaCAM*'s turn is over and iterative refinement's is due.
pub(super) fn refiner_due(iter: u64, slice_start: Instant, budget: Budget) -> bool {
    if budget.max_seconds > 0.0 {
        iter.is_multiple_of(64)
            && slice_start.elapsed().as_secs_f64()
                >= SLICE_S * (1.0 - REFINER_SHARE) / REFINER_SHARE
    } else {
        iter.is_multiple_of(ITERATIONS_PER_PASS)
    }
}

impl Lacam {
    /// One slice of iterative refinement of the best plan (reloaded when LaCAM* found a
    /// better one): [`SLICE_S`] seconds under a time budget, else one pass. Its plan
    /// becomes the best when it ranks better ([`Lacam::plan_key`]).
    pub(super) fn refine_slice(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        goals: &[Cell],
        rng: &mut Rng,
        budget: Budget,
        t0: Instant,
    ) {
        if self.reload_refiner {
            self.reload_refiner = false;
            let steps = self.plan_steps();
            self.refiner.load(grid, goals, &self.plan, steps);
        }
        if !self.refiner.loaded() {
            return;
        }
        let mut r_rng = self
            .refiner_rng
            .take()
            .unwrap_or_else(|| Rng::from_keys(&[rng.next_u64()]));
        let timed = budget.max_seconds > 0.0;
        let until = Instant::now() + std::time::Duration::from_secs_f64(SLICE_S);
        // The slice ends between groups; only the budget (or an interruption) ends a
        // group's searches.
        let over = move || {
            interrupt::requested() || (timed && t0.elapsed().as_secs_f64() > budget.max_seconds)
        };
        let (mut abort, mut stop) = (over, move || over() || (timed && Instant::now() >= until));
        loop {
            self.refiner
                .run_pass(grid, dist, &mut r_rng, &mut stop, &mut abort);
            if !timed || stop() {
                break;
            }
        }
        self.refiner_rng = Some(r_rng);
        let (mine, best) = (
            self.plan_key(self.refiner.makespan() + 1, self.refiner.soc()),
            self.plan_key(self.plan_steps(), self.found.best_soc as u64),
        );
        if mine < best {
            self.refiner.write_configs(&mut self.plan);
            self.found.best_soc = self.refiner.soc() as u32;
            self.found.best_s = t0.elapsed().as_secs_f64();
        }
    }

    /// Iterative refinement alone once LaCAM* has ended: until the time budget ends, or
    /// without one, or when LaCAM* spent its node budget (`nodes_spent`), until
    /// [`IDLE_PASSES`] whole passes in a row lower nothing, whichever comes first. So a
    /// node budget binds beside a time budget too: `--lacam-seconds 1e12 --lacam-nodes
    /// 20000` ends once the nodes are spent and the refiner has nothing left to lower,
    /// not when the clock does; a LaCAM* that ended before its nodes (nothing left to
    /// prune) leaves the refiner the rest of the time, as lacam3 does.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn refine_rest(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        goals: &[Cell],
        rng: &mut Rng,
        budget: Budget,
        t0: Instant,
        nodes_spent: bool,
    ) {
        loop {
            self.refine_slice(grid, dist, goals, rng, budget, t0);
            if !self.refiner.loaded() || self.fits_plan() {
                return;
            }
            let timed = budget.max_seconds > 0.0;
            let counted = nodes_spent || !timed;
            if interrupt::requested()
                || (timed && t0.elapsed().as_secs_f64() > budget.max_seconds)
                || (counted && self.refiner.idle_passes >= IDLE_PASSES)
            {
                return;
            }
        }
    }
}
