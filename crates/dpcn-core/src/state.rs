//! One env's state at a timestep, owned (`State`) and borrowed (`View`). The rules read
//! the state only through a `View`: observations (`obs`), rewards (`reward`),
//! negotiation (`negotiate`) and the expert (`expert`), so they see one consistent set
//! of arrays and none of them can change it; only `world` executes moves.

use std::sync::Arc;

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE};
use crate::instance::Instance;

/// The arrays of one env's current episode: its instance, where the agents stand, and
/// what v_i reports about the last step.
#[derive(Debug, Clone)]
pub struct State {
    pub grid: Arc<Grid>,
    pub starts: Vec<Cell>,
    pub goals: Vec<Cell>,
    /// (row, col) of every goal, for observations.
    pub goal_rc: Vec<(i32, i32)>,
    pub pos: Vec<Cell>,
    /// Cell -> agent standing there, NONE when empty.
    pub occ: Vec<u32>,
    pub dist: DistTable,
    pub last_reward: Vec<f32>,
    pub last_action: Vec<u8>,
}

impl Default for State {
    fn default() -> Self {
        State {
            grid: Arc::new(Grid {
                height: 1,
                width: 1,
                blocked: vec![false],
            }),
            starts: vec![],
            goals: vec![],
            goal_rc: vec![],
            pos: vec![],
            occ: vec![],
            dist: DistTable::default(),
            last_reward: vec![],
            last_action: vec![],
        }
    }
}

impl State {
    /// The state at timestep 0 of `inst` (agents on their starts).
    pub fn new(inst: Instance) -> State {
        let mut s = State::default();
        s.load(inst);
        s
    }

    /// Start `inst` at timestep 0, reusing this state's buffers.
    pub fn load(&mut self, inst: Instance) {
        self.load_arrays(inst);
        self.dist.load(&self.grid, &self.starts, &self.goals);
    }

    /// `load` for lifelong MAPF: with `keep_fields` (same map as the last episode) the
    /// distance fields of the goals seen before stay (`DistTable::rebuild_lifelong`).
    pub fn load_lifelong(&mut self, inst: Instance, keep_fields: bool) {
        self.load_arrays(inst);
        self.dist
            .rebuild_lifelong(&self.grid, &self.starts, &self.goals, keep_fields);
    }

    /// Hand agent `agent` a new goal (lifelong MAPF): the goal, its (row, col) and its
    /// distance field change together, so every rule sees the new goal at once.
    pub fn set_goal(&mut self, agent: usize, goal: Cell) {
        self.goals[agent] = goal;
        let (r, c) = self.grid.row_col(goal);
        self.goal_rc[agent] = (r as i32, c as i32);
        self.dist
            .set_goal_from(&self.grid, agent, goal, self.pos[agent]);
    }

    fn load_arrays(&mut self, inst: Instance) {
        self.grid = inst.grid;
        self.starts = inst.starts;
        self.goals = inst.goals;
        let grid = &self.grid;
        self.goal_rc.clear();
        self.goal_rc.extend(self.goals.iter().map(|&c| {
            let (r, c) = grid.row_col(c);
            (r as i32, c as i32)
        }));
        self.pos.clear();
        self.pos.extend_from_slice(&self.starts);
        self.occ.clear();
        self.occ.resize(self.grid.cells(), NONE);
        for (i, &p) in self.pos.iter().enumerate() {
            self.occ[p as usize] = i as u32;
        }
        let n = self.pos.len();
        self.last_reward.clear();
        self.last_reward.resize(n, 0.0);
        self.last_action.clear();
        self.last_action.resize(n, 0);
    }

    pub fn agents(&self) -> usize {
        self.pos.len()
    }

    /// The read-only view the rules take, with field of view `fov`.
    pub fn view(&self, fov: usize) -> View<'_> {
        View {
            grid: &self.grid,
            pos: &self.pos,
            goals: &self.goals,
            goal_rc: &self.goal_rc,
            occ: &self.occ,
            dist: &self.dist,
            last_reward: &self.last_reward,
            last_action: &self.last_action,
            fov,
        }
    }

    /// The instance being solved (for export to .map/.scen).
    pub fn instance(&self) -> Instance {
        Instance {
            grid: self.grid.clone(),
            starts: self.starts.clone(),
            goals: self.goals.clone(),
        }
    }
}

/// Borrowed view of a `State` (see the module comment). Plain references, `Copy`.
#[derive(Clone, Copy)]
pub struct View<'a> {
    pub grid: &'a Grid,
    pub pos: &'a [Cell],
    pub goals: &'a [Cell],
    /// (row, col) of every goal, computed once per episode.
    pub goal_rc: &'a [(i32, i32)],
    /// Cell -> agent standing there (NONE when empty).
    pub occ: &'a [u32],
    pub dist: &'a DistTable,
    pub last_reward: &'a [f32],
    pub last_action: &'a [u8],
    /// Field of view F (odd).
    pub fov: usize,
}

impl View<'_> {
    /// Agents inside the F x F window around `agent`, itself included.
    pub fn agents_in_view(&self, agent: usize) -> u32 {
        let h = (self.fov / 2) as i32;
        let (r, c) = self.grid.row_col(self.pos[agent]);
        let mut count = 0;
        for dr in -h..=h {
            for dc in -h..=h {
                let (rr, cc) = (r as i32 + dr, c as i32 + dc);
                if rr >= 0
                    && cc >= 0
                    && (rr as usize) < self.grid.height
                    && (cc as usize) < self.grid.width
                    && self.occ[rr as usize * self.grid.width + cc as usize] != NONE
                {
                    count += 1;
                }
            }
        }
        count
    }

    /// HR priority (appendix D.4).
    pub fn hr_score(&self, agent: usize) -> f64 {
        let (r, c) = self.grid.row_col(self.pos[agent]);
        let (gr, gc) = self.grid.row_col(self.goals[agent]);
        let d = ((r as f64 - gr as f64).powi(2) + (c as f64 - gc as f64).powi(2)).sqrt();
        if d == 0.0 {
            f64::INFINITY
        } else {
            self.agents_in_view(agent) as f64 / d
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_builds_occupancy_goal_cells_and_distances() {
        let grid = Arc::new(Grid::from_ascii("...\n.@.\n").unwrap());
        let (a, b) = (grid.cell(0, 0), grid.cell(1, 2));
        let s = State::new(Instance {
            grid: grid.clone(),
            starts: vec![a, b],
            goals: vec![b, a],
        });
        assert_eq!(s.pos, vec![a, b]);
        assert_eq!(s.occ[a as usize], 0);
        assert_eq!(s.occ[b as usize], 1);
        assert_eq!(s.occ.iter().filter(|&&o| o != NONE).count(), 2);
        assert_eq!(s.goal_rc, vec![(1, 2), (0, 0)]);
        assert_eq!(s.dist.dist(0, a), 3);
        assert_eq!((s.last_reward.len(), s.last_action.len()), (2, 2));
        let v = s.view(3);
        // agent 0 at the corner sees itself only; agent 1 at (1,2) too
        assert_eq!((v.agents_in_view(0), v.agents_in_view(1)), (1, 1));
        assert_eq!(s.view(5).agents_in_view(0), 2);
    }
}
