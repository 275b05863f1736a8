//! What a LaCAM search is told (its [`Options`] and [`Budget`]) and what it reports
//! ([`Status`], [`Outcome`]): plain data, checked once (`check`), shared by every entry
//! point (`--policy lacam`, the shields, the teacher).

use crate::error::{Error, Result};

/// Limits of one search. Zero means "no limit" for either.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Budget {
    /// High-level nodes (distinct configurations) the search may create.
    pub max_nodes: usize,
    /// Wall-clock seconds. Without refinement a time limit only decides whether a
    /// search finishes, never which plan it returns, so solved results stay a function
    /// of the seed; a refining search returns the best plan found in the time.
    pub max_seconds: f64,
}

/// How the search generates and refines; the defaults are the planner of `--policy lacam`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Options {
    /// PIBT with the swap operation as the configuration generator (lacam3's default):
    /// pairs that must pass each other in a corridor exchange by pulling, instead of the
    /// search backtracking through their push-backs.
    pub swap: bool,
    /// LaCAM*'s refinement of the sum of costs (Okumura, IJCAI 2023; lacam3's anytime
    /// search, "Engineering LaCAM*", AAMAS 2024): after the first solution keep
    /// searching while the budget lasts, keep the graph of transitions between explored
    /// configurations with their costs (the agents that pay at that step), rewrite
    /// parents whenever a cheaper way to a configuration appears, prune nodes whose cost
    /// plus sum-of-costs lower bound cannot beat the goal's, and return the plan of
    /// lowest sum of costs found (`refine.rs`). Ends early, with a plan optimal
    /// over the explored graph, when nothing is left to prune. Off by default: the
    /// search stops at the first solution. Under a time budget the refined plan depends
    /// on how far the search got, so it is a function of the seed only with a node
    /// budget (`max_seconds = 0`).
    pub refine: bool,
    /// Space-utilization optimization before the search (`scatter.rs` here; Okumura,
    /// "Engineering LaCAM*", AAMAS 2024): PIBT tries the next cell of each agent's
    /// collision-avoiding path first, which spreads the agents over the free space and
    /// lowers the plan's sum of costs.
    pub scatter: bool,
    /// PIBT runs per successor (each with its own tie-breaks), keeping the configuration
    /// with the lowest sum-of-costs estimate: agents not resting on their goals plus the
    /// sum of their distances to the goals. 1: PIBT's one run. lacam3 uses 10; with the
    /// scatter, 3 gave the same sum of costs at less time (docs/results.md).
    pub pibt_runs: u32,
    /// With `refine`: iterative refinement beside LaCAM* (`iterative_refinement.rs`;
    /// Okumura et al., IROS 2021, as lacam3's refiners): groups of agents re-planned
    /// by space-time A* around the others' paths, kept when their sum of costs is not
    /// larger. It gets most of the time after the first solution ([`REFINER_SHARE`]);
    /// LaCAM*'s better plans replace the one it refines.
    pub iterative_refinement: bool,
    /// With `refine`: independent refiners of the instance, each with its own stream
    /// and budget, the best plan kept (`parallel.rs`; refiner 0 is the one-refiner
    /// search). 0: one per worker thread of a one-env world under a time budget, 1
    /// elsewhere (`parallel::refiners`).
    pub refiners: u32,
}

/// Most PIBT runs per successor ([`Options::pibt_runs`]): 100 times lacam3's 10, room
/// for experiments, while a typo (1000000) cannot turn one node into a million PIBT
/// passes.
pub const MAX_PIBT_RUNS: u32 = 1000;

impl Options {
    /// The planner of `--policy lacam`, the LaCAM teacher and the LaCAM shield.
    pub const DEFAULT: Options = Options {
        swap: true,
        refine: false,
        scatter: true,
        pibt_runs: 3,
        iterative_refinement: true,
        refiners: 0,
    };
    /// LaCAM as it was before the scatter and the best-of-k runs (swap on, one PIBT run).
    pub const CLASSIC: Options = Options {
        scatter: false,
        pibt_runs: 1,
        ..Options::DEFAULT
    };
}

impl Options {
    /// Refuse a number of PIBT runs above [`MAX_PIBT_RUNS`], of refiners above
    /// [`super::parallel::MAX_REFINERS`].
    pub fn check(&self) -> Result<()> {
        let most = super::parallel::MAX_REFINERS;
        if self.refiners > most {
            return Err(Error::config(
                "lacam-refiners",
                self.refiners,
                format!("at most {most} is supported"),
            ));
        }
        if self.pibt_runs > MAX_PIBT_RUNS {
            return Err(Error::config(
                "lacam-pibt-runs",
                self.pibt_runs,
                format!("at most {MAX_PIBT_RUNS} is supported"),
            ));
        }
        Ok(())
    }
}

impl Default for Options {
    fn default() -> Self {
        Options::DEFAULT
    }
}

/// Low-level constraints a search may create per high-level node of its budget.
pub const CONSTRAINTS_PER_NODE: usize = 16;

impl Budget {
    /// Refuse seconds that are not a finite number >= 0, and a budget with neither limit
    /// (a search on a hard or unsolvable instance would then run until memory runs out).
    pub fn check(&self) -> Result<()> {
        if !self.max_seconds.is_finite() || self.max_seconds < 0.0 {
            return Err(Error::config(
                "lacam-seconds",
                self.max_seconds,
                "must be a finite number of seconds >= 0 (0: no time limit)",
            ));
        }
        if self.max_seconds == 0.0 && self.max_nodes == 0 {
            return Err(Error::config(
                "lacam-nodes",
                0,
                "with --lacam-seconds 0 LaCAM has no budget at all: give a node limit \
                 (--lacam-nodes N) or a time limit (--lacam-seconds S)",
            ));
        }
        Ok(())
    }

    /// What is left of this budget after searches that used `nodes` and `seconds`
    /// (one budget shared by several searches: a solve's re-plans); None when a limit
    /// is spent. Zero means no limit, so a spent limit never becomes 0.
    pub fn left(&self, nodes: usize, seconds: f64) -> Option<Budget> {
        let max_nodes = match self.max_nodes {
            0 => 0,
            m => m.checked_sub(nodes).filter(|&l| l > 0)?,
        };
        let max_seconds = if self.max_seconds > 0.0 {
            Some(self.max_seconds - seconds).filter(|&l| l > 0.0)?
        } else {
            0.0
        };
        Some(Budget {
            max_nodes,
            max_seconds,
        })
    }
}

impl Default for Budget {
    fn default() -> Self {
        // The one LaCAM budget default of every entry point.
        // The node limit bounds the search's memory where a time limit alone would not.
        Budget {
            max_nodes: 1_000_000,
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
    /// Seconds from the search's start to its first solution, and that plan's sum of
    /// costs (each agent's first timestep from which it stays on its goal); 0 without
    /// a plan.
    pub first_solution_s: f64,
    pub first_solution_soc: u32,
    /// The same for the plan returned: the first one, or the best that refinement
    /// found (never costlier than the first).
    pub final_solution_s: f64,
    pub final_solution_soc: u32,
}

impl Outcome {
    /// No search yet: nothing created, no plan.
    pub fn empty(status: Status) -> Outcome {
        Outcome {
            status,
            nodes: 0,
            generated: 0,
            seconds: 0.0,
            first_solution_s: 0.0,
            first_solution_soc: 0,
            final_solution_s: 0.0,
            final_solution_soc: 0,
        }
    }
}
