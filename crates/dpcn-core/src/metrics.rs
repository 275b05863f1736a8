//! Metrics with one set of names everywhere (DESIGN §6) and the feasibility checker
//! that every executed plan must pass (as lacam3's `is_feasible_solution`).

use crate::dist::bfs_into;
use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE};
use crate::negotiate::StepReport;

/// One finished episode.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EpisodeRecord {
    /// Env slot that ran it.
    pub env: u32,
    /// Global episode index: the instance and all randomness are a function of it.
    pub episode: u64,
    pub agents: u32,
    /// All agents on their goals at once within the step limit.
    pub solved: bool,
    /// Timesteps taken (EL when solved; the step limit otherwise).
    pub steps: u32,
    /// Total moves: executed non-stay actions (TM).
    pub moves: u64,
    /// Executed vertex/swap/obstacle collisions. Must be 0: counted, not assumed.
    pub collisions: u64,
    pub conflict_sets: u64,
    pub decisions: u64,
    pub rounds: u64,
    pub resamples: u64,
    pub fallbacks: u64,
    /// Sum of all agents' rewards (0 unless rewards were computed).
    pub reward: f64,
}

impl EpisodeRecord {
    pub fn add_report(&mut self, r: &StepReport) {
        self.conflict_sets += r.conflict_sets as u64;
        self.decisions += r.decisions as u64;
        self.rounds += r.rounds as u64;
        self.resamples += r.resamples as u64;
        self.fallbacks += r.fallbacks as u64;
    }
}

/// Aggregates over many episodes, as the rollout binary prints them.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Summary {
    pub episodes: u64,
    pub success_rate: f64,
    /// Means over solved episodes (NaN when none solved).
    pub mean_el: f64,
    pub mean_tm: f64,
    pub collisions: u64,
    /// Negotiation rounds per timestep.
    pub mean_rounds: f64,
    pub conflict_sets_per_step: f64,
    pub fallbacks_per_step: f64,
    pub agent_steps: u64,
    pub env_steps: u64,
}

pub fn summarize(records: &[EpisodeRecord]) -> Summary {
    let mut s = Summary {
        episodes: records.len() as u64,
        ..Default::default()
    };
    let (mut solved, mut el, mut tm) = (0u64, 0.0, 0.0);
    let (mut rounds, mut sets, mut fallbacks) = (0u64, 0u64, 0u64);
    for r in records {
        if r.solved {
            solved += 1;
            el += r.steps as f64;
            tm += r.moves as f64;
        }
        s.collisions += r.collisions;
        s.env_steps += r.steps as u64;
        s.agent_steps += r.steps as u64 * r.agents as u64;
        rounds += r.rounds;
        sets += r.conflict_sets;
        fallbacks += r.fallbacks;
    }
    let n = records.len().max(1) as f64;
    s.success_rate = solved as f64 / n;
    s.mean_el = if solved > 0 {
        el / solved as f64
    } else {
        f64::NAN
    };
    s.mean_tm = if solved > 0 {
        tm / solved as f64
    } else {
        f64::NAN
    };
    let steps = s.env_steps.max(1) as f64;
    s.mean_rounds = rounds as f64 / steps;
    s.conflict_sets_per_step = sets as f64 / steps;
    s.fallbacks_per_step = fallbacks as f64 / steps;
    s
}

/// Check a joint plan: `paths[t][i]` is agent i's cell at timestep t. Starts must match,
/// every move is to a 4-neighbour or stays, no obstacle is entered, no two agents share
/// a cell and no two swap. Goals are checked only when `goals` is given. Every error
/// names the agent(s) and the timestep, so a user can find the bad line of a solution
/// file; a cell index past the map (`NONE`) reads as "off the map".
pub fn validate_solution(
    grid: &Grid,
    starts: &[Cell],
    goals: Option<&[Cell]>,
    paths: &[Vec<Cell>],
) -> Result<()> {
    let n = starts.len();
    let first = paths
        .first()
        .ok_or_else(|| Error::Infeasible("empty plan".into()))?;
    if first.len() == n {
        if let Some(i) = (0..n).find(|&i| first[i] != starts[i]) {
            return Err(Error::Infeasible(format!(
                "agent {i} is not at its start at timestep 0"
            )));
        }
    }
    let mut seen = vec![u32::MAX; grid.cells()];
    for (t, config) in paths.iter().enumerate() {
        if config.len() != n {
            return Err(Error::Infeasible(format!(
                "timestep {t} has {} agents, expected {n}",
                config.len()
            )));
        }
        for (i, &c) in config.iter().enumerate() {
            if c as usize >= grid.cells() || !grid.is_free(c) {
                return Err(Error::Infeasible(format!(
                    "agent {i} is on an obstacle or off the map at timestep {t}"
                )));
            }
            let key = seen[c as usize];
            if key != u32::MAX && (key >> 20) as usize == t % 4096 && (key & 0xFFFFF) as usize != i
            {
                return Err(Error::Infeasible(format!(
                    "vertex collision of agents {} and {i} at timestep {t}",
                    key & 0xFFFFF
                )));
            }
            seen[c as usize] = (((t % 4096) as u32) << 20) | i as u32;
        }
        if t == 0 {
            continue;
        }
        let prev = &paths[t - 1];
        for i in 0..n {
            let (a, b) = (prev[i], config[i]);
            let (ra, ca) = grid.row_col(a);
            let (rb, cb) = grid.row_col(b);
            if ra.abs_diff(rb) + ca.abs_diff(cb) > 1 {
                return Err(Error::Infeasible(format!(
                    "agent {i} jumps from {a} to {b} at timestep {t}"
                )));
            }
        }
        // A swap is a pair (i, j) with prev[i] == config[j] and prev[j] == config[i].
        let mut at_prev = vec![u32::MAX; grid.cells()];
        for (i, &c) in prev.iter().enumerate() {
            at_prev[c as usize] = i as u32;
        }
        for i in 0..n {
            if prev[i] == config[i] {
                continue;
            }
            let j = at_prev[config[i] as usize];
            if j != u32::MAX && j as usize != i && config[j as usize] == prev[i] {
                return Err(Error::Infeasible(format!(
                    "swap collision of agents {i} and {j} at timestep {t}"
                )));
            }
        }
    }
    if let Some(goals) = goals {
        let last = paths.last().unwrap();
        let t = paths.len() - 1;
        for i in 0..n {
            if last[i] != goals[i] {
                return Err(Error::Infeasible(format!(
                    "agent {i} is not at its goal at the last timestep {t}"
                )));
            }
        }
    }
    Ok(())
}

/// Shortest-path distance (4-connected BFS on the static map) of every agent from its
/// start to its goal: the per-agent lower bound behind `makespan_lb` (max) and `soc_lb`
/// (sum), as LaCAM3 reports them. `NONE` where the goal is unreachable.
pub fn start_goal_distances(grid: &Grid, starts: &[Cell], goals: &[Cell]) -> Vec<u32> {
    let mut dist = vec![NONE; grid.cells()];
    let mut queue = Vec::with_capacity(grid.cells());
    starts
        .iter()
        .zip(goals)
        .map(|(&s, &g)| {
            bfs_into(grid, g, &mut dist, &mut queue);
            dist[s as usize]
        })
        .collect()
}

/// `validate_solution` as a bool.
pub fn is_valid_solution(
    grid: &Grid,
    starts: &[Cell],
    goals: Option<&[Cell]>,
    paths: &[Vec<Cell>],
) -> bool {
    validate_solution(grid, starts, goals, paths).is_ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_finds_each_violation() {
        let g = Grid::from_ascii("...\n.@.\n").unwrap();
        let s = [g.cell(0, 0), g.cell(0, 2)];
        let ok = vec![s.to_vec(), vec![g.cell(0, 1), g.cell(1, 2)]];
        assert!(is_valid_solution(&g, &s, None, &ok));
        let vertex = vec![s.to_vec(), vec![g.cell(0, 1), g.cell(0, 1)]];
        assert!(validate_solution(&g, &s, None, &vertex)
            .unwrap_err()
            .to_string()
            .contains("vertex collision"));
        let s2 = [g.cell(0, 0), g.cell(0, 1)];
        let swap = vec![s2.to_vec(), vec![g.cell(0, 1), g.cell(0, 0)]];
        assert!(validate_solution(&g, &s2, None, &swap)
            .unwrap_err()
            .to_string()
            .contains("swap collision"));
        let obstacle = vec![s.to_vec(), vec![g.cell(1, 1), g.cell(0, 2)]];
        assert!(!is_valid_solution(&g, &s, None, &obstacle));
        let jump = vec![s.to_vec(), vec![g.cell(1, 0), g.cell(0, 2)]];
        assert!(validate_solution(&g, &s, None, &jump).is_ok());
        let jump = vec![s.to_vec(), vec![g.cell(1, 2), g.cell(0, 2)]];
        assert!(validate_solution(&g, &s, None, &jump)
            .unwrap_err()
            .to_string()
            .contains("jumps"));
        let late = vec![s.to_vec(), vec![g.cell(0, 1), g.cell(1, 2)]];
        let goals = [g.cell(0, 1), g.cell(1, 0)];
        let msg = validate_solution(&g, &s, Some(&goals), &late)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("agent 1") && msg.contains("timestep 1"),
            "{msg}"
        );
        let off = vec![s.to_vec(), vec![NONE, g.cell(0, 2)]];
        let msg = validate_solution(&g, &s, None, &off)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("agent 0") && msg.contains("off the map"),
            "{msg}"
        );
        let wrong_start = vec![vec![g.cell(0, 0), g.cell(1, 2)]];
        let msg = validate_solution(&g, &s, None, &wrong_start)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("agent 1") && msg.contains("timestep 0"),
            "{msg}"
        );
    }

    #[test]
    fn start_goal_distances_are_bfs_lengths() {
        let g = Grid::from_ascii("...\n.@.\n").unwrap();
        let s = [g.cell(1, 0), g.cell(0, 0)];
        let goals = [g.cell(1, 2), g.cell(0, 0)];
        assert_eq!(start_goal_distances(&g, &s, &goals), vec![4, 0]);
    }
}
