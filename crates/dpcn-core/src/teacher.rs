//! Teachers (docs/design.md, teachers): "the next joint move from this configuration" for one env.
//! `pibt` is the expert (one PIBT step, `pibt.rs`); `lacam` follows a LaCAM plan from
//! the current positions. The LaCAM teacher caches its plan: as long as the env stays on
//! the plan (the teacher's own trajectory), each step reads the next configuration; any
//! deviation (a student's move, a lost negotiation) triggers a re-plan from where the
//! agents are. A re-plan at timestep t uses the stream keyed by (seed, episode, t), so
//! a plan is a function of (seed, episode, t, configuration) and a fresh teacher put in
//! the same state gives the same actions.
//!
//! The budget applies to each search, or with `per_episode` (`--policy lacam`, `dpcn
//! solve`, eval) to all the searches of an episode together: a planner that is complete
//! either reaches the goals or says "no solution within the budget" after at most that
//! budget, however many re-plans it made. Per search (the training teacher), a search
//! that finds nothing is followed by PIBT steps and another try.

use crate::dist::DistTable;
use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE};
use crate::lacam::{parallel, Budget, Lacam, Options, Outcome, Status};
use crate::pibt::{action_between, Pibt};
use crate::rng::Rng;

/// PIBT steps between two LaCAM tries after one found no plan.
pub const RETRY_AFTER: u32 = 8;

/// Which teacher labels the moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TeacherKind {
    /// PIBT, one step at a time (fast, incomplete).
    Pibt,
    /// LaCAM (complete), with a plan cache.
    Lacam,
}

impl TeacherKind {
    pub const NAMES: [&'static str; 2] = ["pibt", "lacam"];

    pub fn parse(s: &str) -> Result<TeacherKind> {
        match s {
            "pibt" | "expert" => Ok(TeacherKind::Pibt),
            "lacam" => Ok(TeacherKind::Lacam),
            _ => Err(Error::config("teacher", s, "expected pibt or lacam")),
        }
    }
}

/// One LaCAM call of a teacher, for time-to-solution reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanLog {
    pub env: u32,
    pub episode: u64,
    /// Timestep the plan starts from (0: from the starts).
    pub t: u32,
    pub outcome: Outcome,
    /// Timesteps of the plan (0 unless solved).
    pub makespan: u32,
    /// Makespan lower bound from this configuration: max over agents of the BFS
    /// distance to the goal.
    pub lb: u32,
}

/// With refinement, a budget per episode and a step limit: the share of the episode's
/// budget (time and nodes) after which a search still past the limit starts over.
const RESTART_SHARE: f64 = 0.25;

/// Per-env LaCAM teacher state.
#[derive(Debug, Clone, Default)]
pub struct LacamTeacher {
    /// The budget of each search, or of the episode's searches together (`per_episode`).
    pub budget: Budget,
    pub per_episode: bool,
    /// Nodes and seconds the episode's searches have used (`per_episode`).
    spent: (usize, f64),
    /// A search found no plan and the budget is per episode: no more searches, the
    /// agents stay, and the env ends the episode unsolved.
    gave_up: bool,
    lacam: Lacam,
    key: u64,
    /// Index in the plan of the configuration the env should be in now.
    cursor: usize,
    has_plan: bool,
    /// After a search that found no plan, PIBT steps until this timestep before the
    /// next try, so a hard state does not cost a full budget at every step.
    retry_at: u32,
    /// PIBT for the steps where LaCAM found no plan within its budget.
    fallback: Pibt,
    /// Every plan made since the last `take_log`.
    pub log: Vec<PlanLog>,
    /// The episode's step limit (0: none). With a budget per episode, a first plan that
    /// would run past it is refined (LaCAM*) with what is left of the budget until a
    /// plan fits, as lacam3's anytime search would shorten it; with refinement asked
    /// for, a search still past it after a share of the budget starts over with another
    /// stream ([`RESTART_SHARE`]).
    pub step_limit: u32,
    /// Refiners 1.. of a re-plan with several (`lacam::parallel`), kept for their arenas.
    refiners: Vec<LacamTeacher>,
    /// Refiners of a time-budgeted refinement when the options leave it to the world
    /// (`refiners` 0; `World::set_teacher_options`).
    pub auto_refiners: u32,
}

impl LacamTeacher {
    /// Start an episode; `key` is drawn from the episode's teacher stream.
    pub fn reset(&mut self, key: u64) {
        self.key = key;
        self.has_plan = false;
        self.cursor = 0;
        self.retry_at = 0;
        self.fallback = Pibt::default();
        self.spent = (0, 0.0);
        self.gave_up = false;
    }

    /// The episode's budget is spent, or a search proved the instance unsolvable, with
    /// the budget per episode: the episode ends unsolved.
    pub fn gave_up(&self) -> bool {
        self.gave_up
    }

    /// The budget of the next search: the whole `budget` per search; per episode, what
    /// its searches left (None: nothing left).
    fn next_budget(&self) -> Option<Budget> {
        if self.per_episode {
            self.budget.left(self.spent.0, self.spent.1)
        } else {
            Some(self.budget)
        }
    }

    /// How LaCAM searches (swap, scatter, PIBT runs, LaCAM* refinement); the next plan
    /// uses it.
    pub fn set_options(&mut self, options: Options) {
        self.lacam.options = options;
        self.has_plan = false;
    }

    /// Whether the cached plan continues from `pos` (no re-plan needed).
    pub fn on_plan(&self, pos: &[Cell]) -> bool {
        self.has_plan
            && self.cursor + 1 < self.lacam.plan_steps()
            && self.lacam.plan_config(self.cursor) == pos
    }

    /// The teacher's actions for every agent from `pos` at timestep `t`. Returns the
    /// status of the plan followed (`BudgetExceeded`/`Unsolvable`: PIBT's step instead).
    #[allow(clippy::too_many_arguments)]
    pub fn actions(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        goals: &[Cell],
        occ: &[u32],
        ids: (u32, u64, u32),
        actions: &mut [u8],
    ) -> Status {
        let (env, episode, t) = ids;
        if pos == goals {
            actions.fill(0);
            return Status::Solved;
        }
        if self.gave_up {
            actions.fill(0);
            return Status::BudgetExceeded;
        }
        if !self.on_plan(pos) && t < self.retry_at {
            let mut rng = Rng::from_keys(&[self.key, t as u64, 1]);
            self.fallback
                .plan(grid, pos, goals, occ, dist, &mut rng, actions);
            return Status::BudgetExceeded;
        }
        if !self.on_plan(pos) {
            let Some(budget) = self.next_budget() else {
                self.gave_up = true;
                actions.fill(0);
                return Status::BudgetExceeded;
            };
            let outcome = if parallel::refiners(&self.lacam.options, budget, self.auto_refiners) > 1
            {
                self.replan_parallel(grid, dist, pos, goals, t, budget)
            } else {
                self.replan(grid, dist, pos, goals, t, budget)
            };
            let lb = (0..pos.len())
                .map(|i| dist.dist(i, pos[i]))
                .filter(|&d| d != NONE)
                .max()
                .unwrap_or(0);
            self.has_plan = outcome.status == Status::Solved;
            self.cursor = 0;
            self.log.push(PlanLog {
                env,
                episode,
                t,
                outcome,
                makespan: self.lacam.plan_steps().saturating_sub(1) as u32,
                lb,
            });
            if !self.has_plan && self.per_episode {
                // Unsolvable from here is unsolvable (moves are reversible), and a
                // search over budget spent what was left.
                self.gave_up = true;
                actions.fill(0);
                return outcome.status;
            }
            if !self.has_plan {
                self.retry_at = t + RETRY_AFTER;
                let mut rng = Rng::from_keys(&[self.key, t as u64, 1]);
                self.fallback
                    .plan(grid, pos, goals, occ, dist, &mut rng, actions);
                return outcome.status;
            }
        }
        let next = self.lacam.plan_config(self.cursor + 1);
        for i in 0..pos.len() {
            actions[i] = action_between(grid, pos[i], next[i]);
        }
        self.cursor += 1;
        Status::Solved
    }

    /// One re-plan from `pos` at timestep `t`: the search, then a refit or restarts
    /// under the step limit; the nodes and seconds go to the episode's spending.
    fn replan(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        goals: &[Cell],
        t: u32,
        budget: Budget,
    ) -> Outcome {
        let mut rng = Rng::from_keys(&[self.key, t as u64]);
        self.lacam.step_limit = if self.per_episode {
            self.step_limit.saturating_sub(t) as usize
        } else {
            0
        };
        self.lacam.restart_after = self.restart_after();
        let mut outcome = self.lacam.solve(grid, dist, pos, goals, &mut rng, budget);
        self.spent.0 += outcome.nodes;
        self.spent.1 += outcome.seconds;
        if let Some(fit) = self.past_the_limit(&outcome, t) {
            outcome = self.refit(grid, dist, pos, goals, t, fit, outcome);
        } else if self.lacam.restart_after.is_some() {
            outcome = self.restart(grid, dist, pos, goals, t, outcome);
        }
        outcome
    }

    /// [`LacamTeacher::replan`] by every refiner (`lacam/parallel.rs`): refiner 0 is this
    /// teacher, the others clones of it keyed apart, each with the budget this one has
    /// left. The plan kept ranks best (within the step limit first, then the sum of
    /// costs, then the lower refiner); its outcome is the one logged. The episode's
    /// spending becomes the most any refiner spent (they ran side by side).
    fn replan_parallel(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        goals: &[Cell],
        t: u32,
        budget: Budget,
    ) -> Outcome {
        let k = parallel::refiners(&self.lacam.options, budget, self.auto_refiners);
        let mut others = std::mem::take(&mut self.refiners);
        others.resize_with(k - 1, LacamTeacher::default);
        for (r, o) in others.iter_mut().enumerate() {
            o.budget = self.budget;
            o.per_episode = self.per_episode;
            o.spent = self.spent;
            o.step_limit = self.step_limit;
            o.key = parallel::refiner_key(self.key, r + 1);
            o.lacam.options = self.lacam.options;
            o.lacam.options.refiners = 1;
        }
        let left = self.step_limit.saturating_sub(t) as usize;
        let limited = self.per_episode && self.step_limit > 0;
        let mut all: Vec<(&mut LacamTeacher, Outcome)> = std::iter::once(&mut *self)
            .chain(others.iter_mut())
            .map(|x| (x, Outcome::empty(Status::BudgetExceeded)))
            .collect();
        parallel::run_all(&mut all, |_, (x, out)| {
            *out = x.replan(grid, dist, pos, goals, t, budget);
        });
        let keys: Vec<_> = all
            .iter()
            .map(|e| {
                let solved = e.1.status == Status::Solved;
                let over = if limited {
                    e.0.lacam
                        .plan_steps()
                        .saturating_sub(1)
                        .saturating_sub(left)
                } else {
                    0
                };
                (!solved, over, e.1.final_solution_soc)
            })
            .collect();
        let spent = all.iter().fold((0usize, 0f64), |(n, s), e| {
            (n.max(e.0.spent.0), s.max(e.0.spent.1))
        });
        let outcomes: Vec<Outcome> = all.iter().map(|e| e.1).collect();
        drop(all);
        let win = parallel::best(keys).unwrap_or(0);
        if win > 0 {
            std::mem::swap(&mut self.lacam, &mut others[win - 1].lacam);
            // The options stay this teacher's own (the clone's say one refiner).
            std::mem::swap(&mut self.lacam.options, &mut others[win - 1].lacam.options);
        }
        self.spent = spent;
        self.refiners = others;
        outcomes[win]
    }

    /// The timesteps left before the step limit when the plan just found would run past
    /// them (budget per episode, no refinement asked for); None otherwise.
    fn past_the_limit(&self, outcome: &Outcome, t: u32) -> Option<usize> {
        let left = self.step_limit.checked_sub(t)? as usize;
        let over = self.lacam.plan_steps().saturating_sub(1) > left;
        (self.per_episode
            && outcome.status == Status::Solved
            && !self.lacam.options.refine
            && over
            && left > 0)
            .then_some(left)
    }

    /// The share of the episode's budget after which a refining search whose plan is
    /// still past the step limit starts over (refinement, a budget per episode and a
    /// step limit; else none).
    fn restart_after(&self) -> Option<Budget> {
        let on = self.per_episode && self.step_limit > 0 && self.lacam.options.refine;
        on.then_some(Budget {
            max_nodes: (RESTART_SHARE * self.budget.max_nodes as f64) as usize,
            max_seconds: RESTART_SHARE * self.budget.max_seconds,
        })
    }

    /// With refinement under the step limit: while the best plan runs past the limit
    /// and the budget lasts, search again from `pos` with another stream, and follow
    /// the plan that ranks best (within the limit first, then the sum of costs). The
    /// outcome adds every search's nodes and seconds and keeps the first solution's
    /// record.
    fn restart(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        goals: &[Cell],
        t: u32,
        first: Outcome,
    ) -> Outcome {
        let left = self.step_limit.saturating_sub(t) as usize;
        let over = |steps: usize| steps.saturating_sub(1).saturating_sub(left);
        let mut out = first;
        let mut best = (over(self.lacam.plan_steps()), out.final_solution_soc);
        let mut kept = Vec::new();
        for j in 0.. {
            if out.status != Status::Solved || best.0 == 0 {
                break;
            }
            let Some(budget) = self.next_budget() else {
                break;
            };
            self.lacam.swap_plan(&mut kept);
            let mut rng = Rng::from_keys(&[self.key, t as u64, 3 + j]);
            // Every other restart searches without the scatter: its paths are what
            // lengthens some plans past the limit, where the plain search's fit.
            let options = self.lacam.options;
            self.lacam.options.scatter &= j % 2 == 1;
            let next = self.lacam.solve(grid, dist, pos, goals, &mut rng, budget);
            self.lacam.options = options;
            self.spent.0 += next.nodes;
            self.spent.1 += next.seconds;
            let key = (over(self.lacam.plan_steps()), next.final_solution_soc);
            if next.status == Status::Solved && key < best {
                best = key;
                out.final_solution_s = out.seconds + next.final_solution_s;
                out.final_solution_soc = next.final_solution_soc;
            } else {
                self.lacam.swap_plan(&mut kept);
            }
            out.nodes += next.nodes;
            out.generated += next.generated;
            out.seconds += next.seconds;
        }
        out
    }

    /// Search again from `pos` with LaCAM*'s refinement until a plan takes at most `fit`
    /// timesteps or the episode's budget is spent, and follow its best plan (the first
    /// one again when the second search found none). The outcome adds both searches'
    /// nodes and seconds and keeps the first solution's record.
    #[allow(clippy::too_many_arguments)]
    fn refit(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        goals: &[Cell],
        t: u32,
        fit: usize,
        first: Outcome,
    ) -> Outcome {
        let Some(budget) = self.next_budget() else {
            return first;
        };
        let mut kept = Vec::new();
        self.lacam.swap_plan(&mut kept);
        let options = self.lacam.options;
        self.lacam.options.refine = true;
        self.lacam.fit = fit;
        let mut rng = Rng::from_keys(&[self.key, t as u64, 2]);
        let second = self.lacam.solve(grid, dist, pos, goals, &mut rng, budget);
        self.lacam.options = options;
        self.lacam.fit = 0;
        self.spent.0 += second.nodes;
        self.spent.1 += second.seconds;
        let mut out = Outcome {
            nodes: first.nodes + second.nodes,
            generated: first.generated + second.generated,
            seconds: first.seconds + second.seconds,
            ..first
        };
        if second.status == Status::Solved {
            out.final_solution_s = first.seconds + second.final_solution_s;
            out.final_solution_soc = second.final_solution_soc;
        } else {
            self.lacam.swap_plan(&mut kept);
        }
        out
    }

    /// The cached plan (for tests and solution files): configurations from the last
    /// re-plan on, `None` when there is none.
    pub fn plan(&self) -> Option<Vec<Vec<Cell>>> {
        self.has_plan.then(|| self.lacam.plan_paths())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::random_agents;
    use crate::mapgen::{random_grid, Placement};
    use crate::metrics::validate_solution;

    fn step(g: &Grid, pos: &mut [Cell], act: &[u8]) {
        for i in 0..pos.len() {
            pos[i] = g.step(pos[i], act[i] as usize).unwrap();
        }
    }

    fn occ_of(g: &Grid, pos: &[Cell]) -> Vec<u32> {
        let mut occ = vec![NONE; g.cells()];
        for (i, &p) in pos.iter().enumerate() {
            occ[p as usize] = i as u32;
        }
        occ
    }

    /// The default search with LaCAM*'s refinement.
    const REFINE: Options = Options {
        refine: true,
        ..Options::DEFAULT
    };

    /// A 14x14 grid at 25% obstacles with 40 agents, and its distance table.
    fn dense_instance(rng: &mut Rng) -> (Grid, Vec<Cell>, Vec<Cell>, DistTable) {
        let g = random_grid(14, 14, 0.25, Placement::Exact, rng).unwrap();
        let (starts, goals) = random_agents(&g, 40, rng).unwrap();
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        (g, starts, goals, d)
    }

    /// A fresh teacher's first call on the instance (episode key `k`, budget per episode
    /// under `step_limit`): its status, the plan it follows and the plan's log.
    fn first_plan(
        (g, starts, goals, d): (&Grid, &[Cell], &[Cell], &DistTable),
        budget: Budget,
        options: Options,
        step_limit: u32,
        k: u64,
    ) -> (Status, Option<Vec<Vec<Cell>>>, PlanLog) {
        let mut teacher = LacamTeacher {
            budget,
            per_episode: true,
            step_limit,
            ..LacamTeacher::default()
        };
        teacher.set_options(options);
        teacher.reset(k);
        let mut act = vec![0u8; starts.len()];
        let occ = occ_of(g, starts);
        let s = teacher.actions(g, d, starts, goals, &occ, (0, k, 0), &mut act);
        (s, teacher.plan(), teacher.log[0])
    }

    #[test]
    fn plan_reuse_gives_the_fresh_plan_along_the_teachers_own_trajectory() {
        let mut rng = Rng::from_keys(&[5]);
        for k in 0..10u64 {
            let g = random_grid(12, 12, 0.15, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 20, &mut rng).unwrap();
            let mut d = DistTable::default();
            d.rebuild(&g, &goals);
            let mut teacher = LacamTeacher::default();
            teacher.reset(k);
            let mut pos = starts.clone();
            let mut act = vec![0u8; pos.len()];
            let mut trajectory = vec![pos.clone()];
            let mut fresh: Option<Vec<Vec<Cell>>> = None;
            for t in 0..200u32 {
                if pos == goals {
                    break;
                }
                let occ = occ_of(&g, &pos);
                let s = teacher.actions(&g, &d, &pos, &goals, &occ, (0, k, t), &mut act);
                assert_eq!(s, Status::Solved);
                if t == 0 {
                    fresh = teacher.plan();
                }
                step(&g, &mut pos, &act);
                trajectory.push(pos.clone());
            }
            assert_eq!(
                teacher.log.len(),
                1,
                "instance {k}: only the first call plans"
            );
            assert_eq!(Some(trajectory.clone()), fresh, "instance {k}");
            validate_solution(&g, &starts, Some(&goals), &trajectory).unwrap();
        }
    }

    /// With a budget per episode, a first plan past the step limit is refined until one
    /// fits: the plan followed then ends within the limit, is valid, and the log keeps
    /// the first solution's record; without a limit the first plan stays.
    #[test]
    fn a_plan_past_the_step_limit_is_refined_until_it_fits() {
        let budget = Budget {
            max_nodes: 200_000,
            max_seconds: 0.0,
        };
        let mut rng = Rng::from_keys(&[11]);
        let (mut fitted, mut tried) = (0, 0);
        for k in 0..12u64 {
            let (g, starts, goals, d) = dense_instance(&mut rng);
            let inst = (&g, &starts[..], &goals[..], &d);
            let plan_of = |limit| first_plan(inst, budget, Options::default(), limit, k);
            let (s, free, log) = plan_of(0);
            assert_eq!(s, Status::Solved);
            let free = free.unwrap();
            let makespan = free.len() as u32 - 1;
            let lb = log.lb;
            if makespan <= lb + 1 {
                continue; // nothing to shorten
            }
            tried += 1;
            let limit = makespan - 1;
            let (s, plan, fit_log) = plan_of(limit);
            assert_eq!(s, Status::Solved, "instance {k}");
            let plan = plan.unwrap();
            validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
            assert_eq!(
                fit_log.outcome.first_solution_soc,
                log.outcome.first_solution_soc
            );
            assert!(fit_log.outcome.nodes > log.outcome.nodes);
            assert_eq!(fit_log.makespan, plan.len() as u32 - 1);
            if plan.len() as u32 - 1 <= limit {
                fitted += 1;
            }
            // a limit the first plan meets changes nothing
            let (_, same, _) = plan_of(makespan);
            assert_eq!(same.unwrap(), free);
        }
        assert!(
            tried >= 4 && fitted * 2 >= tried,
            "fitted {fitted} of {tried}"
        );
    }

    /// Refining under a time budget per episode, a plan past the step limit starts the
    /// search over with other streams while the budget lasts: the plan followed is valid,
    /// fits a limit halfway between the first plan's makespan and its lower bound on most
    /// instances (11 of 12 here; one search without restarts: 8), and ranks at
    /// least as well as the first search's; the log keeps the first solution's record.
    #[test]
    fn a_refining_teacher_past_the_step_limit_starts_over() {
        let budget = Budget {
            max_nodes: 0,
            max_seconds: 0.4,
        };
        let mut rng = Rng::from_keys(&[12]);
        let (mut fitted, mut tried) = (0, 0);
        for k in 0..12u64 {
            let (g, starts, goals, d) = dense_instance(&mut rng);
            let inst = (&g, &starts[..], &goals[..], &d);
            let plan_of = |limit| {
                let (s, plan, log) = first_plan(inst, budget, REFINE, limit, k);
                (s, plan.unwrap(), log)
            };
            // The first solution alone: the same stream, no refinement.
            let mut first = Lacam::default();
            let mut r = Rng::from_keys(&[k, 0]);
            let first_out = first.solve(&g, &d, &starts, &goals, &mut r, Budget::default());
            let makespan = first.plan_steps() as u32 - 1;
            // A refining search on a loaded machine may start over without the scatter
            // (lacam::SCATTER_SHARE of its clock): its first plan is then this one.
            let mut plain = Lacam::default();
            plain.options.scatter = false;
            let mut r = Rng::from_keys(&[k, 0]);
            let plain_soc = plain
                .solve(&g, &d, &starts, &goals, &mut r, Budget::default())
                .first_solution_soc;
            let lb = (0..starts.len())
                .map(|i| d.dist(i, starts[i]))
                .max()
                .unwrap();
            if makespan <= lb + 1 {
                continue; // nothing to shorten
            }
            tried += 1;
            let halfway = (lb + makespan) / 2;
            for limit in [halfway, lb - 1] {
                let (s, plan, log) = plan_of(limit);
                assert_eq!(s, Status::Solved, "instance {k}");
                validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
                assert_eq!(log.makespan, plan.len() as u32 - 1);
                let first_soc = first_out.first_solution_soc;
                let got = log.outcome.first_solution_soc;
                assert!(got == first_soc || got == plain_soc, "instance {k}: {got}");
                let first_soc = got;
                let over = |m: u32| m.saturating_sub(limit);
                assert!(
                    (over(log.makespan), log.outcome.final_solution_soc)
                        <= (over(makespan), first_soc),
                    "instance {k}"
                );
                assert!(log.outcome.seconds < budget.max_seconds + 0.5);
                if limit == halfway && log.makespan <= limit {
                    fitted += 1;
                }
            }
        }
        eprintln!("fitted {fitted} of {tried}");
        assert!(
            // (wall-clock budgets: a loaded machine fits fewer; 8 of 12 seen under load)
            tried >= 8 && fitted * 2 >= tried,
            "fitted {fitted} of {tried}"
        );
    }

    /// Under a node budget the restarts end at a share of the nodes, so the plan followed
    /// is a function of the episode's key: the same twice, valid, and within a limit
    /// halfway between the first plan's makespan and the lower bound on most instances.
    #[test]
    fn restarts_under_a_node_budget_are_reproducible() {
        let budget = Budget {
            max_nodes: 20_000,
            max_seconds: 0.0,
        };
        let mut rng = Rng::from_keys(&[13]);
        let (mut fitted, mut tried) = (0, 0);
        for k in 0..8u64 {
            let (g, starts, goals, d) = dense_instance(&mut rng);
            let inst = (&g, &starts[..], &goals[..], &d);
            let (_, free, log) = first_plan(inst, budget, Options::default(), 0, k);
            let makespan = free.unwrap().len() as u32 - 1;
            if makespan <= log.lb + 1 {
                continue;
            }
            tried += 1;
            let limit = (log.lb + makespan) / 2;
            let (s, plan, log) = first_plan(inst, budget, REFINE, limit, k);
            assert_eq!(s, Status::Solved, "instance {k}");
            let plan = plan.unwrap();
            validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
            assert_eq!(first_plan(inst, budget, REFINE, limit, k).1.unwrap(), plan);
            assert!(log.outcome.nodes <= budget.max_nodes + 64);
            fitted += (log.makespan <= limit) as usize;
        }
        eprintln!("fitted {fitted} of {tried}");
        // 7 of 8 here; without restarts 5.
        assert!(
            tried >= 6 && fitted * 4 >= tried * 3,
            "fitted {fitted} of {tried}"
        );
    }

    /// Parallel refiners under a node budget (`lacam::parallel`): one refiner is the
    /// plain search on the episode's stream; K refiners give the same plan every run,
    /// never rank below one refiner's (refiner 0 is that search), and somewhere rank
    /// above it; under a step limit the plan kept fits whenever one refiner's does.
    #[test]
    fn parallel_refiners_are_reproducible_and_never_worse_than_one() {
        let budget = Budget {
            max_nodes: 6_000,
            max_seconds: 0.0,
        };
        let with = |refiners| Options { refiners, ..REFINE };
        let mut rng = Rng::from_keys(&[14]);
        let mut better = 0;
        for k in 0..6u64 {
            let (g, starts, goals, d) = dense_instance(&mut rng);
            let inst = (&g, &starts[..], &goals[..], &d);
            let (s1, plan1, log1) = first_plan(inst, budget, with(1), 0, k);
            assert_eq!(s1, Status::Solved, "instance {k}");
            // One refiner: the search on the teacher's stream for timestep 0.
            let mut alone = Lacam::default();
            alone.options = with(1);
            let mut r = Rng::from_keys(&[k, 0]);
            let out = alone.solve(&g, &d, &starts, &goals, &mut r, budget);
            assert_eq!(Some(alone.plan_paths()), plan1, "instance {k}");
            assert_eq!(out.final_solution_soc, log1.outcome.final_solution_soc);
            let soc1 = log1.outcome.final_solution_soc;
            let (s2, plan2, log2) = first_plan(inst, budget, with(3), 0, k);
            assert_eq!(s2, Status::Solved);
            let plan2 = plan2.unwrap();
            validate_solution(&g, &starts, Some(&goals), &plan2).unwrap();
            assert_eq!(first_plan(inst, budget, with(3), 0, k).1.unwrap(), plan2);
            let soc2 = log2.outcome.final_solution_soc;
            assert!(
                soc2 <= soc1,
                "instance {k}: {soc2} with 3 refiners, {soc1} with 1"
            );
            better += (soc2 < soc1) as usize;
            // Under a step limit the three-refiner plan fits wherever the one-refiner
            // plan under the same limit does (the limit: halfway to the lower bound).
            let limit = (log1.lb + log1.makespan) / 2;
            let (_, _, one) = first_plan(inst, budget, with(1), limit, k);
            let (_, _, three) = first_plan(inst, budget, with(3), limit, k);
            let over = |m: u32| m.saturating_sub(limit);
            assert!(over(three.makespan) <= over(one.makespan), "instance {k}");
        }
        assert!(better > 0, "3 refiners never found a cheaper plan than 1");
    }

    #[test]
    fn a_deviation_triggers_a_replan_from_where_the_agents_are() {
        let g = Grid::from_ascii(".....\n.....\n.....\n").unwrap();
        let starts = [g.cell(1, 0), g.cell(1, 4)];
        let goals = [g.cell(1, 4), g.cell(1, 0)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let mut teacher = LacamTeacher::default();
        teacher.reset(9);
        let mut act = [0u8; 2];
        let occ = occ_of(&g, &starts);
        teacher.actions(&g, &d, &starts, &goals, &occ, (0, 0, 0), &mut act);
        // The env does not follow: everybody waited.
        let occ = occ_of(&g, &starts);
        teacher.actions(&g, &d, &starts, &goals, &occ, (0, 0, 1), &mut act);
        assert_eq!(teacher.log.len(), 2);
        assert_eq!(teacher.log[1].t, 1);
        let plan = teacher.plan().unwrap();
        validate_solution(&g, &starts, Some(&goals), &plan).unwrap();
    }

    /// LaCAM through the env and the negotiation: its plans are collision-free, so with
    /// one-hot p_i no conflict set ever forms; and results do not depend on threads.
    #[test]
    fn lacam_policy_runs_through_the_negotiation_without_conflicts_at_any_thread_count() {
        use crate::instance::parse_source;
        use crate::negotiate::WinnerRule;
        use crate::rollout::{run, RolloutOptions};
        use crate::world::{BuiltinPolicy, World, WorldConfig};
        let mut results = vec![];
        for threads in [1, 2] {
            let src = parse_source("random:16x16:0.2", 24).unwrap();
            let mut w = World::new(WorldConfig::default(), vec![src; 3], threads).unwrap();
            let opt = RolloutOptions {
                seed: 3,
                episodes: 6,
                policy: BuiltinPolicy::Lacam,
                winner: WinnerRule::MaxId,
                sample: true,
                observe: false,
            };
            let res = run(&mut w, &opt).unwrap();
            let log = w.take_teacher_log();
            assert_eq!(log.iter().filter(|p| p.t == 0).count(), 6);
            for r in &res.records {
                assert!(r.solved, "{r:?}");
                assert_eq!((r.conflict_sets, r.collisions, r.fallbacks), (0, 0, 0));
            }
            // Followed to the end: one plan per episode, and its makespan is the EL.
            assert_eq!(log.len(), 6, "{log:?}");
            for p in &log {
                let r = res.records.iter().find(|r| r.episode == p.episode).unwrap();
                assert_eq!(p.makespan, r.steps);
                assert!(p.lb <= p.makespan);
            }
            results.push(res.records);
        }
        assert_eq!(results[0], results[1]);
    }

    #[test]
    fn a_budget_per_episode_ends_an_unsolvable_instance_after_one_search() {
        use crate::instance::{Instance, InstanceSource};
        use crate::rollout::{run, RolloutOptions};
        use crate::world::{BuiltinPolicy, World, WorldConfig};
        use std::sync::Arc;
        // Two agents swapping the ends of a corridor (the search would explore ~90,000
        // configurations) and three on a 2x2 block where two must trade places
        // (exhausted at once: unsolvable).
        let g = Arc::new(Grid::from_ascii(&".".repeat(300)).unwrap());
        let corridor = Instance {
            grid: g.clone(),
            starts: vec![g.cell(0, 0), g.cell(0, 299)],
            goals: vec![g.cell(0, 299), g.cell(0, 0)],
        };
        let g = Arc::new(Grid::from_ascii("..\n..\n").unwrap());
        let block = Instance {
            grid: g.clone(),
            starts: vec![g.cell(0, 0), g.cell(0, 1), g.cell(1, 1)],
            goals: vec![g.cell(0, 1), g.cell(0, 0), g.cell(1, 1)],
        };
        let budget = Budget {
            max_nodes: 20_000,
            max_seconds: 0.0,
        };
        for per_episode in [true, false] {
            for (k, inst) in [corridor.clone(), block.clone()].into_iter().enumerate() {
                let cfg = WorldConfig {
                    max_steps: if per_episode { u32::MAX } else { 40 },
                    ..Default::default()
                };
                let src = InstanceSource::List(Arc::new(vec![inst]));
                let mut w = World::new(cfg, vec![src], 1).unwrap();
                w.set_teacher_budget_scope(budget, per_episode);
                let opt = RolloutOptions {
                    seed: 1,
                    episodes: 1,
                    policy: BuiltinPolicy::Lacam,
                    winner: crate::negotiate::WinnerRule::MaxId,
                    sample: false,
                    observe: false,
                };
                let r = run(&mut w, &opt).unwrap().records[0];
                let log = w.take_teacher_log();
                let status: Vec<Status> = log.iter().map(|p| p.outcome.status).collect();
                if per_episode {
                    // One search, then "no solution within the budget" at timestep 1.
                    let want = [Status::BudgetExceeded, Status::Unsolvable][k];
                    assert_eq!(status, [want], "case {k}");
                    assert!(log[0].outcome.nodes <= budget.max_nodes);
                    assert_eq!((r.solved, r.steps), (false, 1), "case {k}: {r:?}");
                } else {
                    // The training teacher: PIBT steps and a new search every
                    // RETRY_AFTER steps, to the step limit.
                    assert_eq!(status.len(), 40 / RETRY_AFTER as usize, "case {k}");
                    assert_eq!(r.steps, 40, "case {k}");
                }
            }
        }
    }

    #[test]
    fn a_budget_shared_by_searches_is_what_they_left() {
        let b = Budget {
            max_nodes: 100,
            max_seconds: 2.0,
        };
        let left = b.left(30, 0.5).unwrap();
        assert_eq!((left.max_nodes, left.max_seconds), (70, 1.5));
        assert_eq!(b.left(100, 0.5), None, "spent nodes are not 'no limit'");
        assert_eq!(b.left(10, 2.0), None);
        let unlimited = Budget {
            max_nodes: 0,
            max_seconds: 0.0,
        };
        assert_eq!(unlimited.left(1 << 40, 1e9), Some(unlimited));
    }

    #[test]
    fn kinds_parse_and_reject_unknown_names() {
        assert_eq!(TeacherKind::parse("lacam").unwrap(), TeacherKind::Lacam);
        assert_eq!(TeacherKind::parse("pibt").unwrap(), TeacherKind::Pibt);
        assert!(TeacherKind::parse("cbs")
            .unwrap_err()
            .to_string()
            .contains("cbs"));
    }
}
