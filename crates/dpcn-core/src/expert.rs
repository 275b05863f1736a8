//! The expert planner behind imitation learning (issue 5, DESIGN §4): PIBT, priority
//! inheritance with backtracking (Okumura et al., "Priority Inheritance with
//! Backtracking for Iterative Multi-agent Path Finding", IJCAI 2019). One call plans one
//! collision-free joint move for the current positions; run every timestep it moves all
//! agents toward their goals. Priorities grow while an agent is off its goal, so agents
//! that waited long get their way; a tie-break from the env's policy stream keeps runs
//! seeded. Fast (linear in agents per step) and good on the random maps of the training
//! distribution, which is what behaviour cloning needs; it is not complete (LaCAM is).

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::rng::Rng;
use crate::state::View;

/// Per-env PIBT state, reused across timesteps.
#[derive(Debug, Clone, Default)]
pub struct Pibt {
    pub priority: Vec<f32>,
    order: Vec<u32>,
    next: Vec<Cell>,
    /// Cell -> agent that will stand there next (NONE when free); reset after each plan.
    reserved: Vec<u32>,
    stack: Vec<(u32, u32, u8)>,
}

impl Pibt {
    /// Start an episode: initial priorities break ties by distance to goal (farther
    /// first), scaled below 1 so waiting time soon dominates.
    pub fn reset(&mut self, dist: &DistTable, pos: &[Cell]) {
        let n = pos.len();
        self.priority.clear();
        let max = (0..n)
            .map(|i| dist.dist(i, pos[i]))
            .filter(|&d| d != NONE)
            .max()
            .unwrap_or(1)
            .max(1) as f32;
        for (i, &p) in pos.iter().enumerate() {
            let d = dist.dist(i, p);
            self.priority
                .push(if d == NONE { 0.0 } else { d as f32 / max * 0.5 });
        }
    }

    /// Plan one joint move from the state in `view`; `actions[i]` receives agent i's
    /// action.
    pub fn plan(&mut self, view: &View, rng: &mut Rng, actions: &mut [u8]) {
        let (grid, pos, goals, occ, dist) = (view.grid, view.pos, view.goals, view.occ, view.dist);
        let n = pos.len();
        if self.priority.len() != n {
            self.reset(dist, pos);
        }
        if self.reserved.len() != grid.cells() {
            self.reserved = vec![NONE; grid.cells()];
        }
        self.next.clear();
        self.next.resize(n, NONE);
        self.order.clear();
        self.order.extend(0..n as u32);
        let pr = &self.priority;
        self.order.sort_by(|&a, &b| {
            pr[b as usize]
                .partial_cmp(&pr[a as usize])
                .unwrap_or(std::cmp::Ordering::Equal)
                .then(a.cmp(&b))
        });
        for k in 0..n {
            let i = self.order[k] as usize;
            if self.next[i] == NONE {
                self.solve(i, grid, pos, occ, dist, rng);
            }
        }
        for i in 0..n {
            let (r0, c0) = grid.row_col(pos[i]);
            let (r1, c1) = grid.row_col(self.next[i]);
            actions[i] = match (r1 as i64 - r0 as i64, c1 as i64 - c0 as i64) {
                (-1, 0) => 1,
                (1, 0) => 2,
                (0, -1) => 3,
                (0, 1) => 4,
                _ => 0,
            };
            self.reserved[self.next[i] as usize] = NONE;
            if self.next[i] == goals[i] {
                self.priority[i] = self.priority[i].fract();
            } else {
                self.priority[i] += 1.0;
            }
        }
    }

    /// Candidate cells of `i`: stay and the free neighbours, nearest to the goal first,
    /// ties broken at random.
    fn candidates(
        i: usize,
        grid: &Grid,
        pos: &[Cell],
        dist: &DistTable,
        rng: &mut Rng,
    ) -> ([Cell; NUM_ACTIONS], usize) {
        let mut c = [NONE; NUM_ACTIONS];
        let mut key = [0u64; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            if let Some(v) = grid.step(pos[i], a) {
                c[len] = v;
                key[len] = ((dist.dist(i, v) as u64) << 32) | (rng.next_u64() & 0xFFFF_FFFF);
                len += 1;
            }
        }
        // Insertion sort over at most five cells.
        for x in 1..len {
            let mut y = x;
            while y > 0 && key[y - 1] > key[y] {
                key.swap(y - 1, y);
                c.swap(y - 1, y);
                y -= 1;
            }
        }
        (c, len)
    }

    /// PIBT's recursive call, written with an explicit stack so hundreds of agents in a
    /// chain cannot overflow the thread's stack. Returns whether `root` found a cell.
    fn solve(
        &mut self,
        root: usize,
        grid: &Grid,
        pos: &[Cell],
        occ: &[u32],
        dist: &DistTable,
        rng: &mut Rng,
    ) -> bool {
        // Each frame: (agent, parent or NONE, index of the next candidate to try).
        let mut cands: Vec<([Cell; NUM_ACTIONS], usize)> = Vec::new();
        self.stack.clear();
        self.stack.push((root as u32, NONE, 0));
        cands.push(Self::candidates(root, grid, pos, dist, rng));
        let mut child_result: Option<bool> = None;
        while let Some(&(i, parent, k)) = self.stack.last() {
            let i = i as usize;
            let depth = self.stack.len() - 1;
            if let Some(ok) = child_result.take() {
                if ok {
                    self.stack.pop();
                    cands.pop();
                    child_result = Some(true);
                    continue;
                }
                // The child failed and now stays on the cell we wanted; try our next one.
            }
            let (cs, len) = cands[depth];
            let mut k = k as usize;
            let mut pushed = false;
            while k < len {
                let v = cs[k];
                k += 1;
                if self.reserved[v as usize] != NONE {
                    continue;
                }
                let j = occ[v as usize];
                // Never swap with the agent that pushed us.
                if parent != NONE && j == parent {
                    continue;
                }
                if j != NONE && j as usize != i && self.next[j as usize] == pos[i] {
                    continue;
                }
                self.next[i] = v;
                self.reserved[v as usize] = i as u32;
                if j != NONE && j as usize != i && self.next[j as usize] == NONE {
                    self.stack.last_mut().unwrap().2 = k as u8;
                    self.stack.push((j, i as u32, 0));
                    cands.push(Self::candidates(j as usize, grid, pos, dist, rng));
                    pushed = true;
                    break;
                }
                self.stack.pop();
                cands.pop();
                child_result = Some(true);
                pushed = true;
                break;
            }
            if pushed {
                continue;
            }
            // Nothing worked: stay.
            self.next[i] = pos[i];
            self.reserved[pos[i] as usize] = i as u32;
            self.stack.pop();
            cands.pop();
            child_result = Some(false);
        }
        child_result.unwrap_or(false)
    }
}

/// One-hot p_i of the expert's actions (so the expert drives the world through the same
/// `intend` path as any policy).
pub fn one_hot(actions: &[u8], out: &mut [f32]) {
    out.fill(0.0);
    for (i, &a) in actions.iter().enumerate() {
        out[i * NUM_ACTIONS + a as usize] = 1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::Instance;
    use crate::metrics::validate_solution;
    use crate::state::State;
    use std::sync::Arc;

    fn solve(g: &Grid, starts: &[Cell], goals: &[Cell], limit: usize) -> Vec<Vec<Cell>> {
        let mut s = State::new(Instance {
            grid: Arc::new(g.clone()),
            starts: starts.to_vec(),
            goals: goals.to_vec(),
        });
        let mut p = Pibt::default();
        let mut rng = Rng::from_keys(&[1]);
        let mut path = vec![s.pos.clone()];
        let mut act = vec![0u8; starts.len()];
        for _ in 0..limit {
            if s.pos == goals {
                break;
            }
            p.plan(&s.view(3), &mut rng, &mut act);
            for i in 0..starts.len() {
                s.occ[s.pos[i] as usize] = NONE;
                s.pos[i] = g.step(s.pos[i], act[i] as usize).unwrap();
            }
            for i in 0..starts.len() {
                s.occ[s.pos[i] as usize] = i as u32;
            }
            path.push(s.pos.clone());
        }
        path
    }

    #[test]
    fn agents_pass_each_other_in_an_open_room() {
        let g = Grid::from_ascii(".....\n.....\n.....\n").unwrap();
        let starts = [g.cell(1, 0), g.cell(1, 4), g.cell(0, 2)];
        let goals = [g.cell(1, 4), g.cell(1, 0), g.cell(2, 2)];
        let path = solve(&g, &starts, &goals, 50);
        validate_solution(&g, &starts, Some(&goals), &path).unwrap();
    }

    #[test]
    fn priority_inheritance_pushes_a_blocker_out_of_a_corridor() {
        // Agent 1 sits in a dead-end corridor on the way of agent 0 and must be pushed.
        let g = Grid::from_ascii("....\n@.@@\n@.@@\n").unwrap();
        let starts = [g.cell(2, 1), g.cell(1, 1)];
        let goals = [g.cell(0, 3), g.cell(0, 0)];
        let path = solve(&g, &starts, &goals, 30);
        validate_solution(&g, &starts, Some(&goals), &path).unwrap();
    }
}
