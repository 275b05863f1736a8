//! Metrics with one set of names everywhere (docs/design.md, metrics, the eval names) and the feasibility checker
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
    /// Agents on their goals when the episode ended: all of them when solved; for an
    /// unsolved one, how close it came (a few agents short is a livelock at the goals,
    /// many short a jam).
    pub on_goal: u32,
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
    /// A lifelong MAPF episode (`lifelong.rs`): never solved; measured by its goals.
    pub lifelong: bool,
    /// Lifelong: goals reached over all agents (each arrival hands out the next goal).
    /// 0 in one-shot episodes.
    pub goals_reached: u64,
}

/// One column of episode records, typed as the binding hands it to NumPy.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    Int(Vec<i64>),
    Bool(Vec<bool>),
    Float(Vec<f64>),
}

impl EpisodeRecord {
    /// The field names, in column order: the one definition that the binding's
    /// `take_episodes`, the Python per-instance records and the result schema follow.
    pub const FIELDS: [&'static str; 16] = [
        "env",
        "episode",
        "agents",
        "solved",
        "on_goal",
        "steps",
        "moves",
        "collisions",
        "conflict_sets",
        "decisions",
        "rounds",
        "resamples",
        "fallbacks",
        "reward",
        "lifelong",
        "goals_reached",
    ];

    /// Negotiation counters summed per episode and reported per timestep
    /// (`<field>_per_step` in the summary).
    pub const PER_STEP: [&'static str; 5] = [
        "conflict_sets",
        "decisions",
        "rounds",
        "resamples",
        "fallbacks",
    ];

    pub fn add_report(&mut self, r: &StepReport) {
        self.conflict_sets += r.conflict_sets as u64;
        self.decisions += r.decisions as u64;
        self.rounds += r.rounds as u64;
        self.resamples += r.resamples as u64;
        self.fallbacks += r.fallbacks as u64;
    }

    /// Field `name` (one of `FIELDS`) of every record, as a column.
    pub fn column(records: &[EpisodeRecord], name: &str) -> Option<Column> {
        let int = |f: fn(&EpisodeRecord) -> i64| Column::Int(records.iter().map(f).collect());
        Some(match name {
            "env" => int(|r| r.env as i64),
            "episode" => int(|r| r.episode as i64),
            "agents" => int(|r| r.agents as i64),
            "solved" => Column::Bool(records.iter().map(|r| r.solved).collect()),
            "on_goal" => int(|r| r.on_goal as i64),
            "steps" => int(|r| r.steps as i64),
            "moves" => int(|r| r.moves as i64),
            "collisions" => int(|r| r.collisions as i64),
            "conflict_sets" => int(|r| r.conflict_sets as i64),
            "decisions" => int(|r| r.decisions as i64),
            "rounds" => int(|r| r.rounds as i64),
            "resamples" => int(|r| r.resamples as i64),
            "fallbacks" => int(|r| r.fallbacks as i64),
            "reward" => Column::Float(records.iter().map(|r| r.reward).collect()),
            "lifelong" => Column::Bool(records.iter().map(|r| r.lifelong).collect()),
            "goals_reached" => int(|r| r.goals_reached as i64),
            _ => return None,
        })
    }

    fn per_step_count(&self, name: &str) -> u64 {
        match name {
            "conflict_sets" => self.conflict_sets,
            "decisions" => self.decisions,
            "rounds" => self.rounds,
            "resamples" => self.resamples,
            _ => self.fallbacks,
        }
    }
}

/// Aggregates over many episodes, under the names of the eval results (docs/design.md, metrics,
/// `dpcn eval`'s JSON): the binary's --json, `dpcn rollout --json` and `dpcn eval` all
/// report these keys (`dpcn eval` adds `et`, the per-instance execution time).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Summary {
    /// Episodes (instances) summarized.
    pub instances: u64,
    pub solved: u64,
    /// SR: solved / instances (0 for none).
    pub sr: f64,
    /// EL and TM: mean and population std over solved episodes (None when none solved).
    pub el: Option<f64>,
    pub el_std: Option<f64>,
    pub tm: Option<f64>,
    pub tm_std: Option<f64>,
    pub collisions: u64,
    /// Env-steps (timesteps over all episodes) and agent-steps.
    pub steps: u64,
    pub agent_steps: u64,
    /// `EpisodeRecord::PER_STEP` totals over all episodes / `steps`, in that order.
    pub per_step: [f64; 5],
    /// Mean number of agents off their goals at the end of the unsolved episodes (None
    /// when every episode was solved).
    pub off_goal_unsolved: Option<f64>,
    /// Lifelong MAPF: mean over the lifelong episodes of goals reached per timestep
    /// (POGEMA's `avg_throughput`), and of goals reached per agent (None when none ran).
    pub throughput: Option<f64>,
    pub goals_per_agent: Option<f64>,
}

impl Summary {
    /// The keys of `fields()`, in order.
    pub fn keys() -> Vec<String> {
        let mut k: Vec<String> = [
            "instances",
            "solved",
            "sr",
            "el",
            "el_std",
            "tm",
            "tm_std",
            "collisions",
            "steps",
            "agent_steps",
            "off_goal_unsolved",
            "throughput",
            "goals_per_agent",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        k.extend(
            EpisodeRecord::PER_STEP
                .iter()
                .map(|f| format!("{f}_per_step")),
        );
        k
    }

    /// (key, value) pairs; None is a missing mean (JSON null).
    pub fn fields(&self) -> Vec<(String, Option<f64>)> {
        let mut v = vec![
            Some(self.instances as f64),
            Some(self.solved as f64),
            Some(self.sr),
            self.el,
            self.el_std,
            self.tm,
            self.tm_std,
            Some(self.collisions as f64),
            Some(self.steps as f64),
            Some(self.agent_steps as f64),
            self.off_goal_unsolved,
            self.throughput,
            self.goals_per_agent,
        ];
        v.extend(self.per_step.iter().map(|&x| Some(x)));
        Summary::keys().into_iter().zip(v).collect()
    }

    pub fn rounds_per_step(&self) -> f64 {
        self.per_step[2]
    }
    pub fn conflict_sets_per_step(&self) -> f64 {
        self.per_step[0]
    }
    pub fn fallbacks_per_step(&self) -> f64 {
        self.per_step[4]
    }
}

/// Mean and population standard deviation (None, None for no values).
fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    if values.is_empty() {
        return (None, None);
    }
    let n = values.len() as f64;
    let m = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / n;
    (Some(m), Some(var.sqrt()))
}

pub fn summarize(records: &[EpisodeRecord]) -> Summary {
    let mut s = Summary {
        instances: records.len() as u64,
        ..Default::default()
    };
    let (mut el, mut tm, mut off) = (vec![], vec![], vec![]);
    let (mut throughput, mut per_agent) = (vec![], vec![]);
    let mut counts = [0u64; 5];
    for r in records {
        if r.lifelong {
            throughput.push(r.goals_reached as f64 / r.steps.max(1) as f64);
            per_agent.push(r.goals_reached as f64 / r.agents.max(1) as f64);
        } else if r.solved {
            s.solved += 1;
            el.push(r.steps as f64);
            tm.push(r.moves as f64);
        } else {
            off.push(r.agents.saturating_sub(r.on_goal) as f64);
        }
        s.collisions += r.collisions;
        s.steps += r.steps as u64;
        s.agent_steps += r.steps as u64 * r.agents as u64;
        for (c, f) in counts.iter_mut().zip(EpisodeRecord::PER_STEP) {
            *c += r.per_step_count(f);
        }
    }
    s.sr = s.solved as f64 / records.len().max(1) as f64;
    (s.el, s.el_std) = mean_std(&el);
    (s.tm, s.tm_std) = mean_std(&tm);
    s.off_goal_unsolved = mean_std(&off).0;
    s.throughput = mean_std(&throughput).0;
    s.goals_per_agent = mean_std(&per_agent).0;
    let steps = s.steps.max(1) as f64;
    for (p, &c) in s.per_step.iter_mut().zip(&counts) {
        *p = c as f64 / steps;
    }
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
    // The last timestep at which each cell was taken, and by whom: the whole timestep,
    // so plans of any length are checked exactly (a timestep kept modulo some period
    // would see an agent that left a cell one period earlier as still there).
    let mut seen: Vec<(usize, u32)> = vec![(usize::MAX, 0); grid.cells()];
    // Who stood on each cell at t-1; reset cell by cell, so one timestep costs O(N),
    // not O(cells).
    let mut at_prev = vec![u32::MAX; grid.cells()];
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
            let (when, who) = seen[c as usize];
            if when == t && who as usize != i {
                return Err(Error::Infeasible(format!(
                    "vertex collision of agents {who} and {i} at timestep {t}"
                )));
            }
            seen[c as usize] = (t, i as u32);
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
        for &c in prev {
            at_prev[c as usize] = u32::MAX;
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
    // Many agents on a big map (10,000 on 2.2M cells): a whole BFS per agent would take
    // minutes; an A* from the goal to the start (the lazy field's search) stops there.
    if starts.len().saturating_mul(grid.cells()) > 1 << 28 {
        let (mut nb, mut lm) = (Vec::new(), Vec::new());
        crate::dist::neighbour_table_into(grid, &mut nb);
        crate::dist::landmark_table(grid, &mut lm);
        let geo = crate::lazy_field::Geometry::new(grid.width, &nb, &grid.blocked, &lm);
        // independent searches: across the cores (the same distances in any order)
        use rayon::prelude::*;
        return starts
            .par_iter()
            .zip(goals)
            .map(|(&s, &g)| crate::lazy_field::LazyField::new(&geo, g, s).dist(&geo, s))
            .collect();
    }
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
    fn summary_of_known_records_under_the_eval_names() {
        let rec = |solved, steps, moves, rounds| EpisodeRecord {
            agents: 2,
            solved,
            on_goal: if solved { 2 } else { 1 },
            steps,
            moves,
            rounds,
            ..Default::default()
        };
        let s = summarize(&[
            rec(true, 10, 30, 4),
            rec(false, 50, 7, 6),
            rec(true, 20, 10, 0),
            EpisodeRecord {
                agents: 5,
                steps: 0,
                ..Default::default()
            },
        ]);
        // unsolved: 1 of 2 agents off, then 5 of 5 (an episode that never moved)
        assert_eq!(s.off_goal_unsolved, Some(3.0));
        assert_eq!(summarize(&[rec(true, 1, 1, 1)]).off_goal_unsolved, None);
        let s = summarize(&[
            rec(true, 10, 30, 4),
            rec(false, 50, 7, 6),
            rec(true, 20, 10, 0),
        ]);
        assert_eq!(
            (s.instances, s.solved, s.steps, s.agent_steps),
            (3, 2, 80, 160)
        );
        assert!((s.sr - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!((s.el, s.el_std), (Some(15.0), Some(5.0)));
        assert_eq!((s.tm, s.tm_std), (Some(20.0), Some(10.0)));
        assert_eq!(s.rounds_per_step(), 10.0 / 80.0);
        let keys = Summary::keys();
        assert_eq!(keys.len(), s.fields().len());
        assert!(keys.iter().any(|k| k == "rounds_per_step"));
        let none = summarize(&[rec(false, 5, 1, 0)]);
        assert_eq!((none.el, none.tm, none.sr), (None, None, 0.0));
        for name in EpisodeRecord::FIELDS {
            assert!(
                EpisodeRecord::column(&[rec(true, 1, 1, 1)], name).is_some(),
                "{name}"
            );
        }
    }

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

    /// A 1x4 corridor: agent 0 leaves cell 1 for cell 0 at timestep 1 and stays; agent 1
    /// waits on cell 3 and enters cell 1 at timestep `enter`, `enter` steps after agent 0
    /// last stood there; with `collide`, one more timestep moves agent 1 onto agent 0.
    fn late_entry(g: &Grid, enter: usize, collide: bool) -> Vec<Vec<Cell>> {
        let mut plan = vec![vec![g.cell(0, 1), g.cell(0, 3)]];
        for t in 1..=enter {
            let b = if t == enter {
                1
            } else if t + 1 == enter {
                2
            } else {
                3
            };
            plan.push(vec![g.cell(0, 0), g.cell(0, b)]);
        }
        if collide {
            plan.push(vec![g.cell(0, 0), g.cell(0, 0)]);
        }
        plan
    }

    #[test]
    fn checker_is_exact_for_any_plan_length() {
        // A timestep kept modulo 4096 read agent 1 entering at 4096 as a vertex collision
        // with agent 0, which left that cell at timestep 0.
        let g = Grid::from_ascii("....\n").unwrap();
        let starts = [g.cell(0, 1), g.cell(0, 3)];
        let goals = [g.cell(0, 0), g.cell(0, 1)];
        for enter in [4095, 4096, 4097, 8192, 100_000] {
            let plan = late_entry(&g, enter, false);
            assert_eq!(plan.len(), enter + 1);
            validate_solution(&g, &starts, Some(&goals), &plan)
                .unwrap_or_else(|e| panic!("plan of {enter} timesteps: {e}"));
            // A real collision at the last timestep is still found, with its timestep.
            let bad = late_entry(&g, enter, true);
            let msg = validate_solution(&g, &starts, None, &bad)
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains("vertex collision of agents 0 and 1")
                    && msg.contains(&format!("timestep {}", enter + 1)),
                "{enter}: {msg}"
            );
        }
        // A swap after 100,000 timesteps too.
        let mut swap = late_entry(&g, 100_000, false);
        swap.push(vec![g.cell(0, 1), g.cell(0, 0)]);
        let msg = validate_solution(&g, &starts, None, &swap)
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("swap collision") && msg.contains("timestep 100001"),
            "{msg}"
        );
    }

    #[test]
    fn start_goal_distances_are_bfs_lengths() {
        let g = Grid::from_ascii("...\n.@.\n").unwrap();
        let s = [g.cell(1, 0), g.cell(0, 0)];
        let goals = [g.cell(1, 2), g.cell(0, 0)];
        assert_eq!(start_goal_distances(&g, &s, &goals), vec![4, 0]);
        // past 2^28 agent-cells the distances come from A*: the same
        let mut rng = crate::rng::Rng::from_keys(&[3]);
        let place = crate::mapgen::Placement::Exact;
        let big = crate::mapgen::random_grid(1024, 1024, 0.3, place, &mut rng).unwrap();
        let (n, cells) = (300u32, big.cells() as u32);
        let pick = |k: u32| {
            (0..cells)
                .cycle()
                .skip((k * 7919) as usize)
                .find(|&c| big.is_free(c))
                .unwrap()
        };
        let s: Vec<Cell> = (0..n).map(pick).collect();
        let goals: Vec<Cell> = (0..n).map(|k| pick(k * 31 + 5)).collect();
        let want: Vec<u32> = s
            .iter()
            .zip(&goals)
            .map(|(&a, &b)| crate::dist::bfs(&big, b)[a as usize])
            .collect();
        assert_eq!(start_goal_distances(&big, &s, &goals), want);
    }
}
