//! Rewards of Table A1 (docs/design.md, conventions): move -0.3, stay on goal 0, stay off goal -0.3,
//! collision -2 (the intention was not executed: it hit an obstacle or the map edge,
//! or lost a negotiation; replaces the move/stay cost), block -1 for each agent in
//! view whose shortest path grows by more than 10 steps, or is cut, because this
//! agent sits on its goal. Blocking costs a bounded BFS per neighbour, so it is only
//! computed when asked (training).

use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::state::View;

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

/// Table A1 reward of every agent for the step just executed: `view` holds the
/// positions after the joint move, `original` the policy's intentions and `executed`
/// the actions taken; `blocking` adds the block term.
pub fn compute_rewards(
    view: &View,
    original: &[u8],
    executed: &[u8],
    blocking: bool,
    scratch: &mut BlockScratch,
    out: &mut [f32],
) {
    let g = view.grid;
    for i in 0..view.pos.len() {
        let on_goal = view.pos[i] == view.goals[i];
        let mut r = if original[i] != executed[i] {
            COLLISION
        } else if executed[i] != 0 {
            MOVE
        } else if on_goal {
            STAY_ON_GOAL
        } else {
            STAY_OFF_GOAL
        };
        if blocking && on_goal {
            let h = (view.fov / 2) as i32;
            let (pr, pc) = g.row_col(view.pos[i]);
            for dr in -h..=h {
                for dc in -h..=h {
                    let (rr, cc) = (pr as i32 + dr, pc as i32 + dc);
                    if (dr == 0 && dc == 0) || !g.is_free_rc(rr, cc) {
                        continue;
                    }
                    let j = view.occ[rr as usize * g.width + cc as usize];
                    if j == NONE {
                        continue;
                    }
                    let j = j as usize;
                    let base = view.dist.dist(j, view.pos[j]);
                    if base == NONE || view.pos[j] == view.goals[j] {
                        continue;
                    }
                    let limit = base + BLOCK_SLACK;
                    let d = scratch.detour(g, view.pos[j], view.goals[j], view.pos[i], limit);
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
    use crate::instance::Instance;
    use crate::state::State;
    use std::sync::Arc;

    fn state(g: Grid, pos: &[Cell], goals: &[Cell]) -> State {
        State::new(Instance {
            grid: Arc::new(g),
            starts: pos.to_vec(),
            goals: goals.to_vec(),
        })
    }

    #[test]
    fn table_a1_costs() {
        let g = Grid::from_ascii(".....\n").unwrap();
        let pos = [g.cell(0, 0), g.cell(0, 2), g.cell(0, 4)];
        let goals = [g.cell(0, 0), g.cell(0, 3), g.cell(0, 1)];
        let s = state(g, &pos, &goals);
        let mut out = [9.0; 3];
        let (original, executed) = ([0, 4, 3], [0, 4, 0]);
        let mut scratch = BlockScratch::default();
        compute_rewards(
            &s.view(3),
            &original,
            &executed,
            false,
            &mut scratch,
            &mut out,
        );
        assert_eq!(out, [STAY_ON_GOAL, MOVE, COLLISION]);
    }

    #[test]
    fn sitting_on_goal_in_a_corridor_blocks() {
        // corridor: agent 0 sits on its goal at (0,1); agent 1 at (0,0) must pass to (0,3)
        let g = Grid::from_ascii("....\n@.@@\n").unwrap();
        let pos = [g.cell(0, 1), g.cell(0, 0)];
        let goals = [g.cell(0, 1), g.cell(0, 3)];
        let s = state(g, &pos, &goals);
        let mut out = [9.0; 2];
        let stay = [0, 0];
        let mut scratch = BlockScratch::default();
        compute_rewards(&s.view(3), &stay, &stay, true, &mut scratch, &mut out);
        assert_eq!(out, [STAY_ON_GOAL + BLOCK, STAY_OFF_GOAL]);
        compute_rewards(&s.view(3), &stay, &stay, false, &mut scratch, &mut out);
        assert_eq!(out, [STAY_ON_GOAL, STAY_OFF_GOAL]);
    }
}
