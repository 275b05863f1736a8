//! The expert planner behind imitation learning (docs/design.md, networks): PIBT, priority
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
        sort_by_key(&mut out[..len], &mut key[..len]);
        len
    }
}

/// Move `v` to the front of `cells` (a candidate order's preferred cell: a scatter's or a
/// guide's next cell), the others keeping their order; nothing when `v` is not there.
pub fn put_first(cells: &mut [Cell], v: Cell) {
    if let Some(k) = cells.iter().position(|&c| c == v) {
        cells[..=k].rotate_right(1);
    }
}

/// Stable insertion sort of `cells` by `key`, both of one length (at most five entries).
pub fn sort_by_key(cells: &mut [Cell], key: &mut [u64]) {
    debug_assert_eq!(cells.len(), key.len());
    for x in 1..cells.len() {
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
///
/// With the swap operation ([`PibtCore::run_with_swap`], lacam3's PIBT: Okumura,
/// "Engineering LaCAM*", AAMAS 2024) an agent whose best cell is held by an agent that
/// must come its way through a corridor (two agents head-on, or one parked on its goal
/// in a dead end that another must enter) does not push it back and forth: it steps
/// away and pulls the other into the cell it leaves, so the pair can reach a junction
/// and exchange there. Plain PIBT livelocks on such pairs.
#[derive(Debug, Clone, Default)]
pub struct PibtCore {
    next: Vec<Cell>,
    /// Cell -> agent that will stand there next (NONE when free); cleared by `end`.
    reserved: Vec<u32>,
    stack: Vec<Frame>,
    cands: Vec<([Cell; NUM_ACTIONS], usize)>,
}

/// One call of PIBT's recursion on the explicit stack.
#[derive(Debug, Clone, Copy)]
struct Frame {
    agent: u32,
    /// The agent that pushed this one (NONE for a root).
    parent: u32,
    /// Index of the next candidate to try.
    k: u8,
    /// The agent to pull into this one's cell if its first candidate succeeds (the swap
    /// operation; NONE when no swap is required).
    swap: u32,
}

/// The swap operation's view of the world: distances to the goals and who stands where.
#[derive(Clone, Copy)]
struct SwapView<'a> {
    grid: &'a Grid,
    dist: &'a DistTable,
    occ: &'a [u32],
}

impl SwapView<'_> {
    /// The exits of `v` when entered from `from`: neighbours other than `from`, not
    /// counting dead ends where an agent rests on its goal (nobody needs to go there).
    /// Returns how many and the last one.
    fn exits(&self, v: Cell, from: Cell) -> (usize, Cell) {
        let (mut n, mut last) = (0, NONE);
        for a in 1..NUM_ACTIONS {
            let Some(u) = self.grid.step(v, a) else {
                continue;
            };
            if u == from || self.parked(u) {
                continue;
            }
            n += 1;
            last = u;
        }
        (n, last)
    }

    /// A dead-end cell whose agent stands on its goal.
    fn parked(&self, u: Cell) -> bool {
        let a = self.occ[u as usize];
        a != NONE
            && self.dist.dist(a as usize, u) == 0
            && (1..NUM_ACTIONS)
                .filter(|&d| self.grid.step(u, d).is_some())
                .count()
                == 1
    }

    /// Must `pusher` (at `v_pusher`, wanting `v_puller`) and `puller` exchange? Walks
    /// the corridor ahead while the pusher keeps getting closer to its goal; a junction
    /// on the way means they can pass there by ordinary PIBT moves.
    fn required(&self, pusher: usize, puller: usize, v_pusher: Cell, v_puller: Cell) -> bool {
        let d = |a: usize, v: Cell| self.dist.dist(a, v);
        let (mut vp, mut vl) = (v_pusher, v_puller);
        // Distances strictly fall along the walk, so it ends; the cap is a safeguard.
        for _ in 0..self.grid.cells() {
            if d(pusher, vl) >= d(pusher, vp) {
                break;
            }
            let (n, exit) = self.exits(vl, vp);
            if n >= 2 {
                return false;
            }
            if n == 0 {
                break;
            }
            vp = vl;
            vl = exit;
        }
        d(puller, vp) < d(puller, vl) && (d(pusher, vp) == 0 || d(pusher, vl) < d(pusher, vp))
    }

    /// Can the pair reach a junction by the puller walking backwards from `v_puller`
    /// (away from `v_pusher`) along the corridor?
    fn possible(&self, v_pusher: Cell, v_puller: Cell) -> bool {
        let (mut vp, mut vl) = (v_pusher, v_puller);
        for _ in 0..self.grid.cells() {
            if vl == v_pusher {
                // Round a loop of corridor cells: no junction.
                return false;
            }
            let (n, exit) = self.exits(vl, vp);
            if n >= 2 {
                return true;
            }
            if n == 0 {
                return false;
            }
            vp = vl;
            vl = exit;
        }
        false
    }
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
        self.run_inner(grid, None, pos, occ, order, cand)
    }

    /// [`PibtCore::run`] with the swap operation (see the type's docs); `dist` holds the
    /// distances to the goals that decide whether a swap is required.
    pub fn run_with_swap(
        &mut self,
        grid: &Grid,
        dist: &DistTable,
        pos: &[Cell],
        occ: &[u32],
        order: &[u32],
        cand: &mut impl CandidateOrder,
    ) -> bool {
        self.run_inner(grid, Some(dist), pos, occ, order, cand)
    }

    fn run_inner(
        &mut self,
        grid: &Grid,
        dist: Option<&DistTable>,
        pos: &[Cell],
        occ: &[u32],
        order: &[u32],
        cand: &mut impl CandidateOrder,
    ) -> bool {
        debug_assert_eq!(occ.len(), grid.cells());
        let view = dist.map(|dist| SwapView { grid, dist, occ });
        for &i in order {
            let i = i as usize;
            if self.next[i] == NONE && !self.solve(i, pos, occ, view, cand) {
                return false;
            }
        }
        true
    }

    /// A new frame for agent `i` (pushed by `parent`): its candidates, and with the
    /// swap operation the agent to pull, in which case the candidates are tried in
    /// reverse (step away from the agent that must come through).
    fn push_frame(
        &mut self,
        i: usize,
        parent: u32,
        pos: &[Cell],
        view: Option<SwapView<'_>>,
        cand: &mut impl CandidateOrder,
    ) {
        let mut c = [NONE; NUM_ACTIONS];
        let len = cand.order(i, pos[i], &mut c);
        let mut swap = NONE;
        if let Some(view) = view {
            swap = self.swap_agent(i, pos, &c[..len], view);
            if swap != NONE {
                c[..len].reverse();
            }
        }
        self.stack.push(Frame {
            agent: i as u32,
            parent,
            k: 0,
            swap,
        });
        self.cands.push((c, len));
    }

    /// lacam3's test for the swap operation: the agent holding `i`'s best cell must
    /// come `i`'s way (pull it), or, to clear the corridor ahead, a neighbour of `i`
    /// must take `i`'s cell once `i` has moved on (c.f. push and swap).
    fn swap_agent(&self, i: usize, pos: &[Cell], cs: &[Cell], view: SwapView<'_>) -> u32 {
        let Some(&best) = cs.first() else {
            return NONE;
        };
        let j = view.occ[best as usize];
        if j != NONE
            && j as usize != i
            && self.next[j as usize] == NONE
            && view.required(i, j as usize, pos[i], pos[j as usize])
            && view.possible(pos[j as usize], pos[i])
        {
            return j;
        }
        if best != pos[i] {
            for a in 1..NUM_ACTIONS {
                let Some(u) = view.grid.step(pos[i], a) else {
                    continue;
                };
                let k = view.occ[u as usize];
                if k != NONE
                    && best != pos[k as usize]
                    && view.required(k as usize, i, pos[i], best)
                    && view.possible(best, pos[i])
                {
                    return k;
                }
            }
        }
        NONE
    }

    /// The swap operation's pull, once agent `i` has left its cell by its first
    /// candidate: the swap agent takes that cell if it is still undecided and free.
    fn pull(&mut self, i: usize, swap: u32, pos: &[Cell]) {
        let v = pos[i] as usize;
        if swap != NONE && self.next[swap as usize] == NONE && self.reserved[v] == NONE {
            self.next[swap as usize] = pos[i];
            self.reserved[v] = swap;
        }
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
        view: Option<SwapView<'_>>,
        cand: &mut impl CandidateOrder,
    ) -> bool {
        self.stack.clear();
        self.cands.clear();
        self.push_frame(root, NONE, pos, view, cand);
        let mut child_result: Option<bool> = None;
        while let Some(&frame) = self.stack.last() {
            let i = frame.agent as usize;
            let depth = self.stack.len() - 1;
            if let Some(ok) = child_result.take() {
                if ok {
                    // The child made room; we hold the candidate before `k`.
                    if frame.k == 1 {
                        self.pull(i, frame.swap, pos);
                    }
                    self.stack.pop();
                    self.cands.pop();
                    child_result = Some(true);
                    continue;
                }
                // The child failed and now stays on the cell we wanted; try our next one.
            }
            let (cs, len) = self.cands[depth];
            let mut k = frame.k as usize;
            let mut pushed = false;
            while k < len {
                let v = cs[k];
                k += 1;
                if self.reserved[v as usize] != NONE {
                    continue;
                }
                let j = occ[v as usize];
                // Never swap with the agent that pushed us.
                if frame.parent != NONE && j == frame.parent {
                    continue;
                }
                if j != NONE && j as usize != i && self.next[j as usize] == pos[i] {
                    continue;
                }
                self.next[i] = v;
                self.reserved[v as usize] = i as u32;
                if j != NONE && j as usize != i && self.next[j as usize] == NONE {
                    self.stack.last_mut().unwrap().k = k as u8;
                    self.push_frame(j as usize, i as u32, pos, view, cand);
                    pushed = true;
                    break;
                }
                if k == 1 {
                    self.pull(i, frame.swap, pos);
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
    /// PIBT with the swap operation ([`PibtCore::run_with_swap`]). Off for the expert,
    /// whose labels (and the golden digests built on them) are classic PIBT's.
    pub swap: bool,
    order: Vec<u32>,
    /// This timestep's priorities with another tie-break ([`Pibt::plan_with_ties`]).
    keyed: Vec<f32>,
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
        self.plan_with_ties(grid, pos, goals, occ, dist, cand, None, actions);
    }

    /// [`Pibt::plan_with`] with this timestep's tie-break: where `ties[i]` is in [0, 1),
    /// agent i is ordered by its priority's integer part (timesteps since the goal) plus
    /// `ties[i]` in place of its own fraction; elsewhere (negative) by its priority.
    /// The priorities kept across timesteps are not changed by it.
    #[allow(clippy::too_many_arguments)]
    pub fn plan_with_ties(
        &mut self,
        grid: &Grid,
        pos: &[Cell],
        goals: &[Cell],
        occ: &[u32],
        dist: &DistTable,
        cand: &mut impl CandidateOrder,
        ties: Option<&[f32]>,
        actions: &mut [u8],
    ) {
        let n = pos.len();
        if self.priority.len() != n {
            self.reset(dist, pos);
        }
        match ties {
            None => priority_order(&self.priority, &mut self.order),
            Some(ties) => {
                debug_assert_eq!(ties.len(), n);
                self.keyed.clear();
                self.keyed
                    .extend(self.priority.iter().zip(ties).map(|(&p, &t)| {
                        if (0.0..1.0).contains(&t) {
                            p.trunc() + t
                        } else {
                            p
                        }
                    }));
                priority_order(&self.keyed, &mut self.order);
            }
        }
        self.core.begin(grid.cells(), n);
        // Without fixed agents every root finds a cell (its own at worst).
        let ok = if self.swap {
            self.core
                .run_with_swap(grid, dist, pos, occ, &self.order, cand)
        } else {
            self.core.run(grid, pos, occ, &self.order, cand)
        };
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
        solve_opt(g, starts, goals, limit, false, 1)
    }

    fn solve_opt(
        g: &Grid,
        starts: &[Cell],
        goals: &[Cell],
        limit: usize,
        swap: bool,
        seed: u64,
    ) -> Vec<Vec<Cell>> {
        let mut d = DistTable::default();
        d.rebuild(g, goals);
        let mut p = Pibt {
            swap,
            ..Pibt::default()
        };
        let mut rng = Rng::from_keys(&[seed]);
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

    /// Whether the run reached the goals (and every step was a valid joint move).
    fn reaches(g: &Grid, starts: &[Cell], goals: &[Cell], swap: bool, seed: u64) -> bool {
        let path = solve_opt(g, starts, goals, 200, swap, seed);
        validate_solution(g, starts, None, &path).unwrap();
        path.last().unwrap() == goals
    }

    #[test]
    fn the_swap_operation_passes_a_pair_through_a_corridor_where_pibt_livelocks() {
        // Head-on in a corridor whose only passing place is a side pocket.
        let g = Grid::from_ascii("@@.@@\n.....\n").unwrap();
        let starts = [g.cell(1, 0), g.cell(1, 4)];
        let goals = [g.cell(1, 4), g.cell(1, 0)];
        for seed in 0..8 {
            assert!(!reaches(&g, &starts, &goals, false, seed), "seed {seed}");
            assert!(reaches(&g, &starts, &goals, true, seed), "seed {seed}");
        }
    }

    #[test]
    fn the_swap_operation_lets_an_agent_parked_on_its_goal_in_a_dead_end_make_way() {
        // Agent 1 rests on its goal at the mouth of a dead end whose tip is agent 0's
        // goal: it must step out and come back after agent 0 went in. Plain PIBT
        // pushes it deeper and the two push each other back and forth.
        let g = Grid::from_ascii("...\n@.@\n@.@\n").unwrap();
        let starts = [g.cell(0, 0), g.cell(1, 1)];
        let goals = [g.cell(2, 1), g.cell(1, 1)];
        for seed in 0..8 {
            assert!(!reaches(&g, &starts, &goals, false, seed), "seed {seed}");
            assert!(reaches(&g, &starts, &goals, true, seed), "seed {seed}");
        }
    }

    #[test]
    fn pibt_with_swap_keeps_every_step_valid_on_random_dense_maps() {
        use crate::instance::random_agents;
        use crate::mapgen::{random_grid, Placement};
        let mut rng = Rng::from_keys(&[7]);
        let mut reached = [0usize; 2];
        for k in 0..30u64 {
            let g = random_grid(10, 10, 0.25, Placement::Exact, &mut rng).unwrap();
            let (starts, goals) = random_agents(&g, 20, &mut rng).unwrap();
            for (s, swap) in [false, true].into_iter().enumerate() {
                reached[s] += reaches(&g, &starts, &goals, swap, k) as usize;
            }
        }
        eprintln!("reached without / with swap: {reached:?}");
        assert!(reached[1] >= reached[0], "{reached:?}");
    }
}
