//! Lifelong MAPF (the setting of POGEMA's lifelong benchmark and of the League of Robot
//! Runners): an agent that stands on its goal at the end of a timestep is handed the
//! next goal of its sequence at once, and the episode runs to its horizon without ever
//! being "solved". Its measure is the throughput, goals reached per timestep.
//!
//! A goal sequence is explicit (a scenario's `targets_xy` lists, taken in order and
//! cycled past the end as POGEMA 1.4.0 does) or drawn: goal k >= 1 of agent i in
//! episode g is a pure function of (seed, g, i, k) and the map, uniform over the cells
//! of the current goal's connected region other than the current goal, so the goals
//! handed out never depend on threads, env order or what the agents did.

use std::sync::Arc;

use crate::error::{Error, Result};
use crate::grid::{Cell, Grid, NONE};
use crate::mapgen::components;
use crate::rng::{Rng, Stream};

/// Every agent's whole goal sequence (its first goal, the instance's, included),
/// flattened: agent i's goals are `cells[offsets[i]..offsets[i + 1]]`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct GoalSequences {
    pub offsets: Vec<u32>,
    pub cells: Vec<Cell>,
}

impl GoalSequences {
    pub fn from_lists(lists: &[Vec<Cell>]) -> GoalSequences {
        let mut s = GoalSequences {
            offsets: vec![0],
            cells: vec![],
        };
        for l in lists {
            s.cells.extend_from_slice(l);
            s.offsets.push(s.cells.len() as u32);
        }
        s
    }

    pub fn agents(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// Agent `agent`'s goals, in order.
    pub fn of(&self, agent: usize) -> &[Cell] {
        &self.cells[self.offsets[agent] as usize..self.offsets[agent + 1] as usize]
    }

    /// One non-empty sequence per agent (its first goal being `goals[i]`), every cell
    /// inside `grid` and free; errors name the agent and the position in its sequence.
    pub fn validate(&self, grid: &Grid, goals: &[Cell]) -> Result<()> {
        if self.agents() != goals.len() {
            return Err(Error::config(
                "goal sequences",
                self.agents(),
                format!("{} sequences for {} agents", self.agents(), goals.len()),
            ));
        }
        for i in 0..self.agents() {
            let seq = self.of(i);
            if seq.first() != Some(&goals[i]) {
                return Err(Error::config(
                    "goal sequences",
                    format!("[{i}]"),
                    format!("agent {i}'s sequence must start with its goal"),
                ));
            }
            for (k, &c) in seq.iter().enumerate() {
                if c as usize >= grid.cells() || !grid.is_free(c) {
                    return Err(Error::config(
                        "goal sequences",
                        format!("[{i}][{k}]"),
                        format!("goal {k} of agent {i} is off the map or on an obstacle"),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// One env's lifelong goal assignment: where the next goals come from, and how many
/// goals each agent has reached in this episode.
#[derive(Debug, Clone, Default)]
pub struct Tasks {
    /// Explicit sequences of the current instance (None: drawn).
    pub sequences: Option<Arc<GoalSequences>>,
    /// Goals reached per agent in this episode; agent i's current goal is number
    /// `reached[i]` of its sequence.
    pub reached: Vec<u32>,
    seed: u64,
    episode: u64,
    /// The map the regions below were built for.
    grid: Option<Arc<Grid>>,
    /// Region label of every cell (NONE for obstacles).
    label: Vec<u32>,
    /// The cells of every region, grouped by label: region l is
    /// `region_cells[region_start[l]..region_start[l + 1]]`.
    region_start: Vec<u32>,
    region_cells: Vec<Cell>,
}

impl Tasks {
    /// Start episode `episode` on `grid` with `agents` agents. Returns whether the map is
    /// the previous episode's (so its cached distance fields may stay).
    pub fn reset(
        &mut self,
        grid: &Arc<Grid>,
        agents: usize,
        sequences: Option<Arc<GoalSequences>>,
        seed: u64,
        episode: u64,
    ) -> bool {
        self.sequences = sequences;
        self.seed = seed;
        self.episode = episode;
        self.reached.clear();
        self.reached.resize(agents, 0);
        let same = self
            .grid
            .as_ref()
            .is_some_and(|g| Arc::ptr_eq(g, grid) || **g == **grid);
        if !same {
            self.build_regions(grid);
            self.grid = Some(grid.clone());
        }
        same
    }

    fn build_regions(&mut self, grid: &Grid) {
        let (label, sizes) = components(grid);
        self.region_start.clear();
        self.region_start.push(0);
        for &s in &sizes {
            let last = *self.region_start.last().unwrap();
            self.region_start.push(last + s as u32);
        }
        let mut fill: Vec<u32> = self.region_start[..sizes.len()].to_vec();
        self.region_cells.clear();
        self.region_cells.resize(grid.free_cells(), 0);
        for (c, &l) in label.iter().enumerate() {
            if l != NONE {
                self.region_cells[fill[l as usize] as usize] = c as Cell;
                fill[l as usize] += 1;
            }
        }
        self.label = label;
    }

    /// Agent `agent` reached its goal `current`: count it and return its next goal.
    pub fn next_goal(&mut self, agent: usize, current: Cell) -> Cell {
        self.reached[agent] += 1;
        let k = self.reached[agent];
        if let Some(seq) = &self.sequences {
            let s = seq.of(agent);
            return s[k as usize % s.len()];
        }
        drawn_goal(
            &self.label,
            &self.region_start,
            &self.region_cells,
            (self.seed, self.episode, agent, k),
            current,
        )
    }

    /// Goals reached in this episode, all agents together.
    pub fn total(&self) -> u64 {
        self.reached.iter().map(|&r| r as u64).sum()
    }
}

/// The goals a lifelong plan reaches, handed out as the world hands them out: `paths`
/// holds T + 1 configurations of n cells (starts first); an agent standing on its goal
/// after timestep t reached it at t and takes its next one (`sequences`, or drawn from
/// (seed, episode, agent, k)). Per agent: (timestep, cell) of each goal reached, in order.
pub fn replay_goals(
    grid: &Arc<Grid>,
    first_goals: &[Cell],
    sequences: Option<Arc<GoalSequences>>,
    (seed, episode): (u64, u64),
    paths: &[Cell],
) -> Vec<Vec<(u32, Cell)>> {
    let n = first_goals.len();
    let mut tasks = Tasks::default();
    tasks.reset(grid, n, sequences, seed, episode);
    let mut goals = first_goals.to_vec();
    let mut out = vec![Vec::new(); n];
    for (t, config) in paths.chunks_exact(n.max(1)).enumerate().skip(1) {
        for i in 0..n {
            if config[i] == goals[i] {
                out[i].push((t as u32, goals[i]));
                goals[i] = tasks.next_goal(i, goals[i]);
            }
        }
    }
    out
}

/// Goal k of an agent whose goal k - 1 was `current`: uniform over the other cells of
/// `current`'s region, from the (seed, episode, Goals, agent, k) stream alone.
fn drawn_goal(
    label: &[u32],
    region_start: &[u32],
    region_cells: &[Cell],
    (seed, episode, agent, k): (u64, u64, usize, u32),
    current: Cell,
) -> Cell {
    let l = label[current as usize];
    if l == NONE {
        return current;
    }
    let cells =
        &region_cells[region_start[l as usize] as usize..region_start[l as usize + 1] as usize];
    if cells.len() < 2 {
        return current;
    }
    let mut rng = Rng::from_keys(&[seed, episode, Stream::Goals as u64, agent as u64, k as u64]);
    // Uniform over the region without `current`: draw among len - 1 slots and let the
    // last cell stand in for `current`'s slot.
    let j = rng.below(cells.len() as u64 - 1) as usize;
    if cells[j] == current {
        cells[cells.len() - 1]
    } else {
        cells[j]
    }
}

/// LaCAM plans one-shot, to goals fixed for the whole episode: in lifelong MAPF its
/// plans would go stale at every arrival, so `--policy lacam` and `--shield lacam` are
/// refused there (`flag`: which of the two asked), with the planners that do run.
pub fn check_lacam(lifelong: bool, flag: &str) -> Result<()> {
    if lifelong {
        return Err(Error::config(
            flag,
            "lacam",
            format!(
                "--{flag} lacam plans one-shot MAPF and cannot run with --lifelong: use the \
                 full DPCN (--policy learned), --shield pibt or pibt-sample, or --policy \
                 expert (PIBT) or greedy"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Arc<Grid> {
        Arc::new(Grid::from_ascii("....@..\n....@..\n.......\n").unwrap())
    }

    #[test]
    fn drawn_goals_are_a_pure_function_of_seed_episode_agent_and_k() {
        let g = grid();
        let draw = |seed, episode, order: &[usize]| {
            let mut t = Tasks::default();
            t.reset(&g, 3, None, seed, episode);
            let mut goals = vec![vec![]; 3];
            let mut cur = [0 as Cell, 5, 20];
            // the agents reach their goals in a different order each time: goal k of an
            // agent must not depend on when the others reached theirs
            for _ in 0..20 {
                for &i in order {
                    cur[i] = t.next_goal(i, cur[i]);
                    goals[i].push(cur[i]);
                }
            }
            goals
        };
        let a = draw(7, 2, &[0, 1, 2]);
        assert_eq!(a, draw(7, 2, &[2, 0, 1]));
        assert_ne!(a, draw(8, 2, &[0, 1, 2]));
        assert_ne!(a, draw(7, 3, &[0, 1, 2]));
        for seq in &a {
            assert!(seq.iter().all(|&c| g.is_free(c)));
            // never the goal just reached
            assert!(seq.windows(2).all(|w| w[0] != w[1]));
        }
        // draws cover the region (uniform over 18 other cells in 60 draws)
        let distinct: std::collections::BTreeSet<_> = a.iter().flatten().collect();
        assert!(distinct.len() > 10, "{distinct:?}");
    }

    #[test]
    fn explicit_sequences_are_taken_in_order_and_cycled() {
        let g = grid();
        let seq = Arc::new(GoalSequences::from_lists(&[vec![1, 2, 3], vec![9]]));
        seq.validate(&g, &[1, 9]).unwrap();
        let mut t = Tasks::default();
        t.reset(&g, 2, Some(seq), 0, 0);
        let got: Vec<Cell> = (0..4).map(|_| t.next_goal(0, 0)).collect();
        assert_eq!(got, vec![2, 3, 1, 2]);
        assert_eq!(t.next_goal(1, 9), 9);
        assert_eq!((t.reached.clone(), t.total()), (vec![4, 1], 5));
    }

    #[test]
    fn bad_sequences_name_the_agent_and_the_goal() {
        let g = grid();
        let seq = GoalSequences::from_lists(&[vec![1, 4]]);
        let e = seq.validate(&g, &[1]).unwrap_err().to_string();
        assert!(e.contains("goal 1 of agent 0"), "{e}");
        let e = seq.validate(&g, &[2]).unwrap_err().to_string();
        assert!(e.contains("start with its goal"), "{e}");
        let e = seq.validate(&g, &[1, 2]).unwrap_err().to_string();
        assert!(e.contains("1 sequences for 2 agents"), "{e}");
    }
}
