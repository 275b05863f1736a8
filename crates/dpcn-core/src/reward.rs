//! Rewards of Table A1 (DESIGN §2): move -0.3, stay on goal 0, stay off goal -0.3,
//! collision -2 (the intention was not executed: it hit an obstacle or the map edge,
//! or lost a negotiation; replaces the move/stay cost), block -1 for each agent in
//! view whose shortest path grows by more than 10 steps, or is cut, because this
//! agent sits on its goal. Blocking costs a bounded BFS per neighbour, so it is only
//! computed when asked (training).

use crate::dist::DistTable;
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};

pub const MOVE: f32 = -0.3;
pub const STAY_ON_GOAL: f32 = 0.0;
pub const STAY_OFF_GOAL: f32 = -0.3;
pub const COLLISION: f32 = -2.0;
pub const BLOCK: f32 = -1.0;
/// A detour longer than this many steps counts as blocking.
pub const BLOCK_SLACK: u32 = 10;

/// Scratch buffers for the blocking BFS, reused across steps.
#[derive(Debug, Clone, Default)]
pub struct BlockScratch {
    stamp: Vec<u32>,
    depth: Vec<u32>,
    queue: Vec<Cell>,
    current: u32,
}

impl BlockScratch {
    /// Length of the shortest path from `from` to `to` avoiding `wall`, or NONE when it
    /// is longer than `limit` (the search stops there).
    fn detour(&mut self, grid: &Grid, from: Cell, to: Cell, wall: Cell, limit: u32) -> u32 {
        if self.stamp.len() != grid.cells() {
            self.stamp = vec![0; grid.cells()];
            self.depth = vec![0; grid.cells()];
            self.current = 0;
        }
        self.current = self.current.wrapping_add(1);
        if self.current == 0 {
            self.stamp.fill(0);
            self.current = 1;
        }
        let cur = self.current;
        self.queue.clear();
        self.stamp[from as usize] = cur;
        self.depth[from as usize] = 0;
        self.queue.push(from);
        let mut head = 0;
        while head < self.queue.len() {
            let c = self.queue[head];
            head += 1;
            let d = self.depth[c as usize];
            if c == to {
                return d;
            }
            if d >= limit {
                continue;
            }
            for a in 1..NUM_ACTIONS {
                if let Some(nb) = grid.step(c, a) {
                    if nb != wall && self.stamp[nb as usize] != cur {
                        self.stamp[nb as usize] = cur;
                        self.depth[nb as usize] = d + 1;
                        self.queue.push(nb);
                    }
                }
            }
        }
        NONE
    }
}

pub struct RewardInput<'a> {
    pub grid: &'a Grid,
    /// Positions after the joint move.
    pub pos: &'a [Cell],
    pub goals: &'a [Cell],
    /// Cell -> agent after the joint move.
    pub occ: &'a [u32],
    pub dist: &'a DistTable,
    /// The policy's intentions and the executed actions.
    pub original: &'a [u8],
    pub executed: &'a [u8],
    pub fov: usize,
    pub blocking: bool,
}

pub fn compute_rewards(inp: &RewardInput, scratch: &mut BlockScratch, out: &mut [f32]) {
    let g = inp.grid;
    for i in 0..inp.pos.len() {
        let on_goal = inp.pos[i] == inp.goals[i];
        let mut r = if inp.original[i] != inp.executed[i] {
            COLLISION
        } else if inp.executed[i] != 0 {
            MOVE
        } else if on_goal {
            STAY_ON_GOAL
        } else {
            STAY_OFF_GOAL
        };
        if inp.blocking && on_goal {
            let h = (inp.fov / 2) as i32;
            let (pr, pc) = g.row_col(inp.pos[i]);
            for dr in -h..=h {
                for dc in -h..=h {
                    let (rr, cc) = (pr as i32 + dr, pc as i32 + dc);
                    if (dr == 0 && dc == 0) || !g.is_free_rc(rr, cc) {
                        continue;
                    }
                    let j = inp.occ[rr as usize * g.width + cc as usize];
                    if j == NONE {
                        continue;
                    }
                    let j = j as usize;
                    let base = inp.dist.dist(j, inp.pos[j]);
                    if base == NONE || inp.pos[j] == inp.goals[j] {
                        continue;
                    }
                    let limit = base + BLOCK_SLACK;
                    let d = scratch.detour(g, inp.pos[j], inp.goals[j], inp.pos[i], limit);
                    if d == NONE || d > limit {
                        r += BLOCK;
                    }
                }
            }
        }
        out[i] = r;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn occ_of(g: &Grid, pos: &[Cell]) -> Vec<u32> {
        let mut occ = vec![NONE; g.cells()];
        for (i, &p) in pos.iter().enumerate() {
            occ[p as usize] = i as u32;
        }
        occ
    }

    #[test]
    fn table_a1_costs() {
        let g = Grid::from_ascii(".....\n").unwrap();
        let pos = [g.cell(0, 0), g.cell(0, 2), g.cell(0, 4)];
        let goals = [g.cell(0, 0), g.cell(0, 3), g.cell(0, 1)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let occ = occ_of(&g, &pos);
        let mut out = [9.0; 3];
        let inp = RewardInput {
            grid: &g,
            pos: &pos,
            goals: &goals,
            occ: &occ,
            dist: &d,
            original: &[0, 4, 3],
            executed: &[0, 4, 0],
            fov: 3,
            blocking: false,
        };
        compute_rewards(&inp, &mut BlockScratch::default(), &mut out);
        assert_eq!(out, [STAY_ON_GOAL, MOVE, COLLISION]);
    }

    #[test]
    fn sitting_on_goal_in_a_corridor_blocks() {
        // corridor: agent 0 sits on its goal at (0,1); agent 1 at (0,0) must pass to (0,3)
        let g = Grid::from_ascii("....\n@.@@\n").unwrap();
        let pos = [g.cell(0, 1), g.cell(0, 0)];
        let goals = [g.cell(0, 1), g.cell(0, 3)];
        let mut d = DistTable::default();
        d.rebuild(&g, &goals);
        let occ = occ_of(&g, &pos);
        let mut out = [9.0; 2];
        let mut inp = RewardInput {
            grid: &g,
            pos: &pos,
            goals: &goals,
            occ: &occ,
            dist: &d,
            original: &[0, 0],
            executed: &[0, 0],
            fov: 3,
            blocking: true,
        };
        compute_rewards(&inp, &mut BlockScratch::default(), &mut out);
        assert_eq!(out, [STAY_ON_GOAL + BLOCK, STAY_OFF_GOAL]);
        inp.blocking = false;
        compute_rewards(&inp, &mut BlockScratch::default(), &mut out);
        assert_eq!(out, [STAY_ON_GOAL, STAY_OFF_GOAL]);
    }
}
