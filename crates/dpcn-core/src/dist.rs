//! Shortest-path distance fields (BFS on the static 4-connected map) and the
//! heuristic bits behind observation channels 4..7 (appendix A, Fig. A1).

use crate::grid::{Cell, Grid, NONE};

/// Distance (in moves) from every cell to `goal`; `NONE` where unreachable or blocked.
pub fn bfs(grid: &Grid, goal: Cell) -> Vec<u32> {
    let mut dist = vec![NONE; grid.cells()];
    let mut queue = Vec::with_capacity(grid.cells());
    bfs_into(grid, goal, &mut dist, &mut queue);
    dist
}

/// The 4 neighbours of `cell` in action order (up, down, left, right); NONE where the
/// move leaves the map or enters an obstacle. Inlined into the BFS loops, which run
/// once per goal at every reset.
#[inline(always)]
fn neighbours(grid: &Grid, cell: Cell) -> [Cell; 4] {
    let w = grid.width as u32;
    let (r, c) = (cell / w, cell % w);
    let free = |n: Cell| if grid.blocked[n as usize] { NONE } else { n };
    [
        if r > 0 { free(cell - w) } else { NONE },
        if (r as usize) + 1 < grid.height {
            free(cell + w)
        } else {
            NONE
        },
        if c > 0 { free(cell - 1) } else { NONE },
        if c + 1 < w { free(cell + 1) } else { NONE },
    ]
}

/// BFS into caller-owned buffers (`dist.len() == grid.cells()`), so resets allocate nothing.
pub fn bfs_into(grid: &Grid, goal: Cell, dist: &mut [u32], queue: &mut Vec<Cell>) {
    dist.fill(NONE);
    queue.clear();
    if !grid.is_free(goal) {
        return;
    }
    dist[goal as usize] = 0;
    queue.push(goal);
    let mut head = 0;
    while head < queue.len() {
        let c = queue[head];
        head += 1;
        let d = dist[c as usize] + 1;
        for n in neighbours(grid, c) {
            if n != NONE && dist[n as usize] == NONE {
                dist[n as usize] = d;
                queue.push(n);
            }
        }
    }
}

/// The free neighbours of every cell in action order (NONE off the map or blocked):
/// made once per map, it spares the per-goal searches of a reset the row/column
/// arithmetic and the obstacle lookups.
pub fn neighbour_table_into(grid: &Grid, out: &mut Vec<[Cell; 4]>) {
    out.clear();
    out.extend((0..grid.cells() as Cell).map(|c| neighbours(grid, c)));
}

/// `bfs_into` and `heuristic_bits_into` in one pass (what every reset runs per goal):
/// when a cell at distance d is taken from the queue, each free neighbour at distance
/// d + 1 (found now or earlier in this layer) gets the bit of the move back towards it.
/// BFS takes a layer's cells out before the next layer's, so that neighbour's distance
/// is final then, and the bits equal `heuristic_bits_into`'s (a test checks it).
/// `nb` is the map's `neighbour_table`, built once for all of its goals.
pub fn bfs_bits_into(
    grid: &Grid,
    nb: &[[Cell; 4]],
    goal: Cell,
    dist: &mut [u32],
    bits: &mut [u8],
    queue: &mut Vec<Cell>,
) {
    dist.fill(NONE);
    bits.fill(0);
    queue.clear();
    if !grid.is_free(goal) {
        return;
    }
    dist[goal as usize] = 0;
    queue.push(goal);
    let mut head = 0;
    while head < queue.len() {
        let c = queue[head];
        head += 1;
        let d = dist[c as usize] + 1;
        for (a, &n) in nb[c as usize].iter().enumerate() {
            if n == NONE {
                continue;
            }
            let dn = &mut dist[n as usize];
            if *dn == NONE {
                *dn = d;
                queue.push(n);
            }
            if *dn == d {
                // the move from n back to c is the opposite of a: up<->down, left<->right
                bits[n as usize] |= 1 << (a ^ 1);
            }
        }
    }
}

/// For every cell, bit `a-1` is set when action `a` (1..=4) leads to a free cell one
/// step closer to the goal. Several bits may be set (several shortest paths).
pub fn heuristic_bits_into(grid: &Grid, dist: &[u32], bits: &mut [u8]) {
    for cell in 0..grid.cells() as Cell {
        let d = dist[cell as usize];
        let mut b = 0u8;
        if d != NONE && d > 0 {
            for (a, n) in neighbours(grid, cell).into_iter().enumerate() {
                if n != NONE && dist[n as usize] == d - 1 {
                    b |= 1 << a;
                }
            }
        }
        bits[cell as usize] = b;
    }
}

/// Distance fields for the distinct goals of one instance: agents with the same goal
/// share one field (benchmark scenarios never repeat goals, training might).
#[derive(Debug, Clone, Default)]
pub struct DistTable {
    pub cells: usize,
    /// `field_of[agent]` indexes the fields below.
    pub field_of: Vec<u32>,
    /// Concatenated fields, `cells` entries each.
    pub dist: Vec<u32>,
    /// Concatenated heuristic bits, `cells` entries each.
    pub bits: Vec<u8>,
    goals: Vec<Cell>,
    queue: Vec<Cell>,
    nb: Vec<[Cell; 4]>,
}

impl DistTable {
    /// Rebuild for `goals`, reusing the allocations of the previous instance.
    pub fn rebuild(&mut self, grid: &Grid, goals: &[Cell]) {
        self.cells = grid.cells();
        self.field_of.clear();
        self.goals.clear();
        // Goals are distinct in almost every instance; a linear scan over the few
        // repeats is cheaper than a map and keeps field order deterministic.
        let mut order: Vec<(Cell, u32)> = goals
            .iter()
            .enumerate()
            .map(|(i, &g)| (g, i as u32))
            .collect();
        order.sort_unstable();
        self.field_of.resize(goals.len(), 0);
        for (k, &(g, i)) in order.iter().enumerate() {
            if k == 0 || order[k - 1].0 != g {
                self.goals.push(g);
            }
            self.field_of[i as usize] = (self.goals.len() - 1) as u32;
        }
        let n = self.goals.len() * self.cells;
        self.dist.resize(n, NONE);
        self.bits.resize(n, 0);
        neighbour_table_into(grid, &mut self.nb);
        for (f, &g) in self.goals.iter().enumerate() {
            let range = f * self.cells..(f + 1) * self.cells;
            let (dist, bits) = (&mut self.dist[range.clone()], &mut self.bits[range]);
            bfs_bits_into(grid, &self.nb, g, dist, bits, &mut self.queue);
        }
    }

    /// Shortest-path distance from `cell` to the goal of `agent`.
    #[inline]
    pub fn dist(&self, agent: usize, cell: Cell) -> u32 {
        self.dist[self.field_of[agent] as usize * self.cells + cell as usize]
    }

    /// Heuristic bits of `agent` at `cell`.
    #[inline]
    pub fn bits(&self, agent: usize, cell: Cell) -> u8 {
        self.bits[self.field_of[agent] as usize * self.cells + cell as usize]
    }

    /// The whole distance field of `agent`.
    pub fn field(&self, agent: usize) -> &[u32] {
        let f = self.field_of[agent] as usize;
        &self.dist[f * self.cells..(f + 1) * self.cells]
    }

    pub fn num_fields(&self) -> usize {
        self.goals.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pass_bits_equal_the_two_passes() {
        use crate::rng::Rng;
        for seed in 0..40u64 {
            let mut rng = Rng::from_keys(&[seed, 99]);
            let (h, w) = (1 + (seed % 7) as usize * 3, 1 + (seed % 5) as usize * 4);
            let mut g = Grid::new(h, w).unwrap();
            for b in g.blocked.iter_mut() {
                *b = rng.next_f32() < 0.3;
            }
            let n = g.cells();
            let (mut d1, mut b1, mut d2, mut b2) = (vec![0; n], vec![0; n], vec![0; n], vec![7; n]);
            let (mut q, mut nb) = (Vec::new(), Vec::new());
            neighbour_table_into(&g, &mut nb);
            for goal in 0..n as Cell {
                bfs_into(&g, goal, &mut d1, &mut q);
                heuristic_bits_into(&g, &d1, &mut b1);
                bfs_bits_into(&g, &nb, goal, &mut d2, &mut b2, &mut q);
                assert_eq!((&d1, &b1), (&d2, &b2), "seed {seed} goal {goal}");
            }
        }
    }

    #[test]
    fn bfs_and_bits_on_a_small_map() {
        // goal at (0,2); wall in the middle column except row 0
        let g = Grid::from_ascii("...\n.@.\n...\n").unwrap();
        let goal = g.cell(0, 2);
        let d = bfs(&g, goal);
        assert_eq!(d[g.cell(0, 0) as usize], 2);
        assert_eq!(d[g.cell(2, 0) as usize], 4);
        assert_eq!(d[g.cell(1, 1) as usize], NONE);
        let mut bits = vec![0u8; g.cells()];
        heuristic_bits_into(&g, &d, &mut bits);
        // from (0,0) only Right helps; from (2,1) both Left (to 2,0: d=4?) no: (2,1) d=3,
        // Right -> (2,2) d=2 helps, Left -> (2,0) d=4 does not.
        assert_eq!(bits[g.cell(0, 0) as usize], 1 << 3);
        assert_eq!(bits[g.cell(2, 1) as usize], 1 << 3);
        // from (2,2): Up helps only
        assert_eq!(bits[g.cell(2, 2) as usize], 1 << 0);
        assert_eq!(bits[goal as usize], 0);
    }

    #[test]
    fn shared_goals_share_a_field() {
        let g = Grid::from_ascii("....\n....\n").unwrap();
        let mut t = DistTable::default();
        t.rebuild(&g, &[g.cell(0, 0), g.cell(1, 3), g.cell(0, 0)]);
        assert_eq!(t.num_fields(), 2);
        assert_eq!(t.field_of[0], t.field_of[2]);
        assert_eq!(t.dist(1, g.cell(0, 0)), 4);
    }
}
