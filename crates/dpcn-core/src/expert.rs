//! The expert planner behind imitation learning (issue 5, DESIGN §4): PIBT, priority
//! inheritance with backtracking (Okumura et al., "Priority Inheritance with
//! Backtracking for Iterative Multi-agent Path Finding", IJCAI 2019). One call plans one
//! collision-free joint move for the current positions; run every timestep it moves all
//! agents toward their goals. Priorities grow while an agent is off its goal, so agents
//! that waited long get their way; a tie-break from the env's policy stream keeps runs
//! seeded. Fast (linear in agents per step) and good on the random maps of the training
//! distribution, which is what behaviour cloning needs; it is not complete (LaCAM is).
//!
//! One PIBT serves every planner: [`PibtCore`] is the configuration generator (agents
//! fixed beforehand are LaCAM's constraints) and [`CandidateOrder`] is the hook that
//! ranks each agent's cells (nearest to the goal here; a policy's p_i in a shield).

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::rng::Rng;

/// Ranks one agent's candidate cells; PIBT tries them in this order.
pub trait CandidateOrder {
    /// Write the cells agent `i` may take from `from` (stay and the free neighbours, or
    /// any subset) into `out`, best first; return how many.
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize;
}

/// PIBT's own order: nearest to the goal first, ties broken by `rng`. Draws one number
/// per candidate in action order, so a run is a function of the stream.
pub struct DistOrder<'a> {
    pub grid: &'a Grid,
    pub dist: &'a DistTable,
    pub rng: &'a mut Rng,
}

impl CandidateOrder for DistOrder<'_> {
    fn order(&mut self, i: usize, from: Cell, out: &mut [Cell; NUM_ACTIONS]) -> usize {
        let mut key = [0u64; NUM_ACTIONS];
        let mut len = 0;
        for a in 0..NUM_ACTIONS {
            if let Some(v) = self.grid.step(from, a) {
                out[len] = v;
                key[len] =
                    ((self.dist.dist(i, v) as u64) << 32) | (self.rng.next_u64() & 0xFFFF_FFFF);
                len += 1;
            }
        }
        sort_by_key(out, &mut key, len);
        len
    }
}

/// Insertion sort of `cells[..len]` by `key` (at most five entries).
pub fn sort_by_key(cells: &mut [Cell; NUM_ACTIONS], key: &mut [u64; NUM_ACTIONS], len: usize) {
    for x in 1..len {
        let mut y = x;
        while y > 0 && key[y - 1] > key[y] {
            key.swap(y - 1, y);
            cells.swap(y - 1, y);
            y -= 1;
        }
    }
}

/// PIBT as a configuration generator: from positions `pos`, choose every agent's next
/// cell with no vertex or swap conflict. Scratch is reused; `begin`/`end` bracket one
/// generation so nothing is allocated per call once sizes are reached.
#[derive(Debug, Clone, Default)]
pub struct PibtCore {
    next: Vec<Cell>,
    /// Cell -> agent that will stand there next (NONE when free); cleared by `end`.
    reserved: Vec<u32>,
    /// Each frame: (agent, parent or NONE, index of the next candidate to try).
    stack: Vec<(u32, u32, u8)>,
    cands: Vec<([Cell; NUM_ACTIONS], usize)>,
}

impl PibtCore {
    /// Start a generation for `n` agents on a map of `cells` cells: nobody placed yet.
    pub fn begin(&mut self, cells: usize, n: usize) {
        if self.reserved.len() != cells {
            self.reserved.clear();
            self.reserved.resize(cells, NONE);
        }
        self.next.clear();
        self.next.resize(n, NONE);
    }

    /// Fix agent `i`'s next cell to `v` (a LaCAM constraint; `v` must be `pos[i]` or a
    /// free neighbour). False on a vertex or swap conflict with an agent fixed before.
    pub fn fix(&mut self, i: usize, v: Cell, pos: &[Cell], occ: &[u32]) -> bool {
        if self.reserved[v as usize] != NONE {
            return false;
        }
        let j = occ[v as usize];
        if j != NONE && j as usize != i && self.next[j as usize] == pos[i] {
            return false;
        }
        self.next[i] = v;
        self.reserved[v as usize] = i as u32;
        true
    }

    /// Place every agent not fixed yet, roots taken in `order` (highest priority first).
    /// False when some root agent finds no cell (only possible around fixed agents);
    /// the partial result must then be discarded.
    pub fn run(
        &mut self,
        grid: &Grid,
        pos: &[Cell],
        occ: &[u32],
        order: &[u32],
        cand: &mut impl CandidateOrder,
    ) -> bool {
        debug_assert_eq!(occ.len(), grid.cells());
        for &i in order {
            let i = i as usize;
            if self.next[i] == NONE && !self.solve(i, pos, occ, cand) {
                return false;
            }
        }
        true
    }

    /// The cells chosen by the last generation (NONE for agents not placed).
    pub fn next(&self) -> &[Cell] {
        &self.next
    }

    /// Release the reservations of this generation (every reserved cell is the `next`
    /// of the agent holding it, so clearing by `next` clears all).
    pub fn end(&mut self) {
        for &v in &self.next {
            if v != NONE {
                self.reserved[v as usize] = NONE;
            }
        }
    }

    /// PIBT's recursive call, written with an explicit stack so hundreds of agents in a
    /// chain cannot overflow the thread's stack. Returns whether `root` found a cell.
    fn solve(
        &mut self,
        root: usize,
        pos: &[Cell],
        occ: &[u32],
        cand: &mut impl CandidateOrder,
    ) -> bool {
        self.stack.clear();
        self.cands.clear();
        self.stack.push((root as u32, NONE, 0));
        let mut c = [NONE; NUM_ACTIONS];
        let len = cand.order(root, pos[root], &mut c);
        self.cands.push((c, len));
        let mut child_result: Option<bool> = None;
        while let Some(&(i, parent, k)) = self.stack.last() {
            let i = i as usize;
            let depth = self.stack.len() - 1;
            if let Some(ok) = child_result.take() {
                if ok {
                    self.stack.pop();
                    self.cands.pop();
                    child_result = Some(true);
                    continue;
                }
                // The child failed and now stays on the cell we wanted; try our next one.
            }
            let (cs, len) = self.cands[depth];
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
                    let mut c = [NONE; NUM_ACTIONS];
                    let len = cand.order(j as usize, pos[j as usize], &mut c);
                    self.cands.push((c, len));
                    pushed = true;
                    break;
                }
                self.stack.pop();
                self.cands.pop();
                child_result = Some(true);
                pushed = true;
                break;
            }
            if pushed {
                continue;
            }
            // Nothing worked: stay. A root whose own cell is taken (by a fixed agent)
            // has failed for good.
            let stay_ok = self.reserved[pos[i] as usize] == NONE;
            self.next[i] = pos[i];
            self.reserved[pos[i] as usize] = i as u32;
            self.stack.pop();
            self.cands.pop();
            if self.stack.is_empty() {
                return stay_ok;
            }
            child_result = Some(false);
        }
        child_result.unwrap_or(false)
    }
}

/// Per-env PIBT state, reused across timesteps.
#[derive(Debug, Clone, Default)]
pub struct Pibt {
    pub priority: Vec<f32>,
    order: Vec<u32>,
    core: PibtCore,
}

/// Initial priorities: farther from the goal first, scaled below 1 so that waiting
/// time soon dominates. Shared with LaCAM's root node.
pub fn initial_priorities(dist: &DistTable, pos: &[Cell], out: &mut Vec<f32>) {
    out.clear();
    let max = (0..pos.len())
        .map(|i| dist.dist(i, pos[i]))
        .filter(|&d| d != NONE)
        .max()
        .unwrap_or(1)
        .max(1) as f32;
    for (i, &p) in pos.iter().enumerate() {
        let d = dist.dist(i, p);
        out.push(if d == NONE { 0.0 } else { d as f32 / max * 0.5 });
    }
}

/// Agents by decreasing priority, ties by index (a deterministic order).
pub fn priority_order(priority: &[f32], order: &mut Vec<u32>) {
    order.clear();
    order.extend(0..priority.len() as u32);
    order.sort_by(|&a, &b| {
        priority[b as usize]
            .partial_cmp(&priority[a as usize])
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
}

/// PIBT's priority update after a move: reset (keeping the tie-break fraction) on the
/// goal, +1 per step off it.
#[inline]
pub fn update_priority(priority: &mut f32, at_goal: bool) {
    if at_goal {
        *priority = priority.fract();
    } else {
        *priority += 1.0;
    }
}

/// The action that moves from `from` to the neighbouring (or same) cell `to`.
pub fn action_between(grid: &Grid, from: Cell, to: Cell) -> u8 {
    let (r0, c0) = grid.row_col(from);
    let (r1, c1) = grid.row_col(to);
    match (r1 as i64 - r0 as i64, c1 as i64 - c0 as i64) {
        (-1, 0) => 1,
        (1, 0) => 2,
        (0, -1) => 3,
        (0, 1) => 4,
        _ => 0,
    }
}

impl Pibt {
    /// Start an episode (priorities from the distances to the goals).
    pub fn reset(&mut self, dist: &DistTable, pos: &[Cell]) {
        initial_priorities(dist, pos, &mut self.priority);
    }

    /// Plan one joint move; `actions[i]` receives agent i's action.
    #[allow(clippy::too_many_arguments)]
    pub fn plan(
        &mut self,
        grid: &Grid,
        pos: &[Cell],
        goals: &[Cell],
        occ: &[u32],
        dist: &DistTable,
        rng: &mut Rng,
        actions: &mut [u8],
    ) {
        let mut order = DistOrder { grid, dist, rng };
        self.plan_with(grid, pos, goals, occ, dist, &mut order, actions);
    }

    /// Plan one joint move with a custom candidate order (a shield's policy ranking).
    #[allow(clippy::too_many_arguments)]
    pub fn plan_with(
        &mut self,
        grid: &Grid,
        pos: &[Cell],
        goals: &[Cell],
        occ: &[u32],
        dist: &DistTable,
        cand: &mut impl CandidateOrder,
        actions: &mut [u8],
    ) {
        let n = pos.len();
        if self.priority.len() != n {
            self.reset(dist, pos);
        }
        priority_order(&self.priority, &mut self.order);
        self.core.begin(grid.cells(), n);
        // Without fixed agents every root finds a cell (its own at worst).
        let ok = self.core.run(grid, pos, occ, &self.order, cand);
        debug_assert!(ok);
        let next = self.core.next();
        for i in 0..n {
            actions[i] = action_between(grid, pos[i], next[i]);
            update_priority(&mut self.priority[i], next[i] == goals[i]);
        }
        self.core.end();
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
    use crate::metrics::validate_solution;

    fn occ_of(g: &Grid, pos: &[Cell]) -> Vec<u32> {
        let mut occ = vec![NONE; g.cells()];
        for (i, &p) in pos.iter().enumerate() {
            occ[p as usize] = i as u32;
        }
        occ
    }

    fn solve(g: &Grid, starts: &[Cell], goals: &[Cell], limit: usize) -> Vec<Vec<Cell>> {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut p = Pibt::default();
        let mut rng = Rng::from_keys(&[1]);
        let mut pos = starts.to_vec();
        let mut path = vec![pos.clone()];
        let mut act = vec![0u8; pos.len()];
        for _ in 0..limit {
            if pos == goals {
                break;
            }
            let occ = occ_of(g, &pos);
            p.plan(g, &pos, goals, &occ, &d, &mut rng, &mut act);
            for i in 0..pos.len() {
                pos[i] = g.step(pos[i], act[i] as usize).unwrap();
            }
            path.push(pos.clone());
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
