//! Local observations (appendix A, docs/design.md, conventions): 8 binary F x F channels centred on the
//! agent, and the vector v_i. Written straight into caller-owned slices.
//!
//! Channels: 0 agents in view (self included), 1 own goal, 2 goals of the other agents
//! in view projected onto the window (each coordinate clamped to it), 3 obstacles (the
//! outside of the map counts as obstacle), 4..7 heuristic maps for actions 1..4
//! (up, down, left, right): 1 where that move reaches a free cell one step closer to
//! the agent's own goal. Outside the map every channel but 3 is 0.
//!
//! Guidance (`Guidance::Guide`, an option of the intention network): the paper fixes
//! what the heuristic maps mark but not the distance they are computed on. With guide
//! paths (`guide.rs`: congestion-aware, as Follower's planner and LaCAM*'s
//! space-utilization paths), every window cell the agent's guide passes through marks
//! only the guide's next move, and the other cells keep the plain distance bits. Where
//! two moves are equally short (a goal up and to the left), the 3x3 view then tells which
//! one the guide takes, which the shortest-path bits cannot.

use crate::error::{Error, Result};
use crate::grid::{Cell, NONE, NUM_ACTIONS};
use crate::guide::Guides;
use crate::state::View;
use channel::{AGENTS, HEURISTIC, OBSTACLES, OTHER_GOALS, OWN_GOAL};

pub const OBS_CHANNELS: usize = 8;

/// Observation channels by name (index into the `OBS_CHANNELS` axis).
pub mod channel {
    pub const AGENTS: usize = 0;
    pub const OWN_GOAL: usize = 1;
    pub const OTHER_GOALS: usize = 2;
    pub const OBSTACLES: usize = 3;
    /// The first of the four heuristic maps, for actions 1..4 (up, down, left, right):
    /// the map of action a is channel `HEURISTIC + a - 1`.
    pub const HEURISTIC: usize = 4;
}

/// Channel names in buffer order (exported to Python as `OBS_CHANNEL_NAMES`).
pub const OBS_CHANNEL_NAMES: [&str; OBS_CHANNELS] = [
    "agents",
    "own_goal",
    "other_goals",
    "obstacles",
    "heuristic_up",
    "heuristic_down",
    "heuristic_left",
    "heuristic_right",
];

/// Fields of v_i by name (index into the `VEC_LEN` axis).
pub mod field {
    /// Unit vector to the goal: row at `GOAL_DIR`, column at `GOAL_DIR + 1`.
    pub const GOAL_DIR: usize = 0;
    pub const GOAL_EUCLID: usize = 2;
    pub const GOAL_BFS: usize = 3;
    pub const LAST_REWARD: usize = 4;
    /// One-hot of the last executed action: action a at `LAST_ACTION + a`.
    pub const LAST_ACTION: usize = 5;
    pub const ON_GOAL: usize = 10;
}

/// Field names in buffer order (exported to Python as `VEC_FIELD_NAMES`).
pub const VEC_FIELD_NAMES: [&str; VEC_LEN] = [
    "goal_dir_row",
    "goal_dir_col",
    "goal_euclid",
    "goal_bfs",
    "last_reward",
    "last_action_stay",
    "last_action_up",
    "last_action_down",
    "last_action_left",
    "last_action_right",
    "on_goal",
];

/// Fields of v_i, in order:
/// 0-1 unit vector to the goal (row, col; 0 on the goal), 2 Euclidean distance to the
/// goal / map diagonal, 3 shortest-path distance / (height + width), 4 last reward,
/// 5-9 last executed action one-hot, 10 on-goal flag.
pub const VEC_LEN: usize = 11;

/// What the heuristic channels 4..7 are computed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Guidance {
    /// The paper's channels: one step closer by shortest-path distance.
    #[default]
    Distance,
    /// Along the agent's congestion-aware guide path where it passes through the window.
    Guide,
}

impl Guidance {
    pub const ALL: [Guidance; 2] = [Guidance::Distance, Guidance::Guide];

    pub fn name(self) -> &'static str {
        match self {
            Guidance::Distance => "distance",
            Guidance::Guide => "guide",
        }
    }

    pub fn help(self) -> &'static str {
        match self {
            Guidance::Distance => "the paper's heuristic channels: one step closer by shortest path",
            Guidance::Guide => {
                "heuristic channels along each agent's congestion-aware guide path (Follower's idea)"
            }
        }
    }

    pub fn parse(s: &str) -> Result<Guidance> {
        Guidance::ALL
            .into_iter()
            .find(|g| g.name() == s)
            .ok_or_else(|| Error::config("guidance", s, "expected distance or guide"))
    }
}

/// Values per agent in the observation buffer.
pub fn obs_len(fov: usize) -> usize {
    OBS_CHANNELS * fov * fov
}

/// Write every agent's observation (`n * obs_len(fov)` floats) and vector
/// (`n * VEC_LEN` floats). `guides`: the heuristic channels follow them where they pass
/// through the window (`Guidance::Guide`); None: the paper's channels.
pub fn write_observations(inp: &View, guides: Option<&Guides>, obs: &mut [f32], vec: &mut [f32]) {
    let per = obs_len(inp.fov);
    debug_assert_eq!(obs.len(), inp.pos.len() * per);
    debug_assert_eq!(vec.len(), inp.pos.len() * VEC_LEN);
    let (hh, ww) = (inp.grid.height as f32, inp.grid.width as f32);
    // Divisions hoisted out of the per-agent loop: 1/diagonal and 1/(height + width).
    let scale = (1.0 / (hh * hh + ww * ww).sqrt(), 1.0 / (hh + ww));
    let n = inp.pos.len();
    if inp.dist.is_lazy() {
        write_observations_lazy(inp, guides, obs, vec, scale);
        return;
    }
    for (i, (o, v)) in obs
        .chunks_exact_mut(per)
        .zip(vec.chunks_exact_mut(VEC_LEN))
        .enumerate()
    {
        // Each agent reads its own distance field: on big maps those lines are cache
        // misses, so ask for the next agents' ones early.
        if PREFETCH && i + PREFETCH_AHEAD < n {
            prefetch_agent(inp, i + PREFETCH_AHEAD);
        }
        let (pr, pc) = inp.grid.row_col(inp.pos[i]);
        let rc = (pr as i32, pc as i32);
        if inp.fov == 3 {
            write_window3(inp, i, rc, o.try_into().unwrap());
        } else {
            write_window(inp, i, inp.fov, o);
        }
        if let Some(g) = guides {
            overlay_guide(inp, g.ahead(i), rc, o);
        }
        write_vector(inp, i, rc, scale, v);
    }
}

/// `write_observations` over lazy distance fields (`DistTable::is_lazy`): the heuristic
/// bits of each window cell come from the table's accessors (a search step where a
/// cell was not asked for before) instead of the dense bit fields; same values.
fn write_observations_lazy(
    inp: &View,
    guides: Option<&Guides>,
    obs: &mut [f32],
    vec: &mut [f32],
    scale: (f32, f32),
) {
    let per = obs_len(inp.fov);
    for (i, (o, v)) in obs
        .chunks_exact_mut(per)
        .zip(vec.chunks_exact_mut(VEC_LEN))
        .enumerate()
    {
        let (pr, pc) = inp.grid.row_col(inp.pos[i]);
        let rc = (pr as i32, pc as i32);
        write_window_with(inp, i, inp.fov, o, |cell| inp.dist.bits(i, cell as Cell));
        if let Some(g) = guides {
            overlay_guide(inp, g.ahead(i), rc, o);
        }
        write_vector(inp, i, rc, scale, v);
    }
}

const PREFETCH_AHEAD: usize = 4;
const PREFETCH: bool = true;

/// Prefetch the heuristic bits around agent `i` and its distance at its cell.
#[inline(always)]
fn prefetch_agent(inp: &View, i: usize) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let cells = inp.grid.cells();
        let w = inp.grid.width;
        let field = inp.dist.field_of[i] as usize * cells;
        let p = inp.pos[i] as usize;
        let bits = inp.dist.bits.as_ptr();
        let dist = inp.dist.dist.as_ptr();
        // Indices stay inside the field (wrapping_add never dereferences; prefetch of
        // any address is harmless, but keep them in bounds anyway).
        let up = field + p.saturating_sub(w);
        let down = field + (p + w).min(cells - 1);
        let occ = inp.occ.as_ptr();
        // SAFETY: prefetch hints do not access memory architecturally.
        unsafe {
            _mm_prefetch::<_MM_HINT_T0>(bits.wrapping_add(up) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(bits.wrapping_add(field + p) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(bits.wrapping_add(down) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(dist.wrapping_add(field + p) as *const i8);
            // the occupancy rows (shared by all agents, but evicted by the fields)
            _mm_prefetch::<_MM_HINT_T0>(occ.wrapping_add(up - field) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(occ.wrapping_add(p) as *const i8);
            _mm_prefetch::<_MM_HINT_T0>(occ.wrapping_add(down - field) as *const i8);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (inp, i);
    }
}

/// The F = 3 window, the default. Windows inside the map (the common case) are written
/// cell by cell without branches or a clearing pass: a branch per obstacle / heuristic
/// bit mispredicts often on random maps. Same values as `write_window` with f = 3
/// (checked by a test).
#[inline(always)]
fn write_window3(inp: &View, i: usize, (pr, pc): (i32, i32), o: &mut [f32; 72]) {
    let g = inp.grid;
    let (height, width) = (g.height as i32, g.width as i32);
    if !(pr >= 1 && pc >= 1 && pr + 1 < height && pc + 1 < width) {
        write_window(inp, i, 3, o);
        return;
    }
    let cells = g.cells();
    let field = inp.dist.field_of[i] as usize * cells;
    let bits_of = &inp.dist.bits[field..field + cells];
    let goal = inp.goals[i] as usize;
    let w = g.width;
    let p = inp.pos[i] as usize;
    // 0.0 / 1.0 from an integer 0 / 1 without a branch (a float select would become
    // one): 1.0f32 is 0x3f80_0000.
    let f32_of = |b: bool| f32::from_bits((b as u32).wrapping_neg() & 0x3f80_0000);
    const N: usize = 9;
    o[OTHER_GOALS * N..(OTHER_GOALS + 1) * N].fill(0.0);
    for wr in 0..3 {
        // first cell of window row wr; interior, so the whole row is inside the map
        let rs = p + wr * w - w - 1;
        let blocked = &g.blocked[rs..rs + 3];
        let occ = &inp.occ[rs..rs + 3];
        let bits = &bits_of[rs..rs + 3];
        for wc in 0..3 {
            let k = wr * 3 + wc;
            let free = !blocked[wc];
            let j = occ[wc];
            let agent = free & (j != NONE);
            let b = bits[wc] & (free as u8).wrapping_neg();
            o[AGENTS * N + k] = f32_of(agent);
            o[OWN_GOAL * N + k] = f32_of(free & (rs + wc == goal));
            o[OBSTACLES * N + k] = f32_of(!free);
            o[HEURISTIC * N + k] = f32_of(b & 1 != 0);
            o[(HEURISTIC + 1) * N + k] = f32_of(b & 2 != 0);
            o[(HEURISTIC + 2) * N + k] = f32_of(b & 4 != 0);
            o[(HEURISTIC + 3) * N + k] = f32_of(b & 8 != 0);
            if agent && j as usize != i {
                let (gr, gc) = inp.goal_rc[j as usize];
                let vr = (gr - pr).clamp(-1, 1) + 1;
                let vc = (gc - pc).clamp(-1, 1) + 1;
                o[OTHER_GOALS * N + (vr * 3 + vc) as usize] = 1.0;
            }
        }
    }
}

/// The window for any odd F.
fn write_window(inp: &View, i: usize, f: usize, o: &mut [f32]) {
    let cells = inp.grid.cells();
    let field = inp.dist.field_of[i] as usize * cells;
    let bits_of = &inp.dist.bits[field..field + cells];
    write_window_with(inp, i, f, o, |cell| bits_of[cell]);
}

/// `write_window` with the heuristic bits of a free window cell from `bits_at`.
#[inline(always)]
fn write_window_with(inp: &View, i: usize, f: usize, o: &mut [f32], bits_at: impl Fn(usize) -> u8) {
    let ff = f * f;
    let h = (f / 2) as i32;
    let g = inp.grid;
    let (height, width) = (g.height as i32, g.width as i32);
    o.fill(0.0);
    let (pr, pc) = g.row_col(inp.pos[i]);
    let (pr, pc) = (pr as i32, pc as i32);
    let goal = inp.goals[i];
    // Whole window inside the map: no per-cell bounds checks (the common case).
    let interior = pr >= h && pc >= h && pr + h < height && pc + h < width;
    for wr in 0..f as i32 {
        let r = pr + wr - h;
        for wc in 0..f as i32 {
            let c = pc + wc - h;
            let k = (wr * f as i32 + wc) as usize;
            if !interior && (r < 0 || c < 0 || r >= height || c >= width) {
                o[OBSTACLES * ff + k] = 1.0;
                continue;
            }
            let cell = (r * width + c) as usize;
            if g.blocked[cell] {
                o[OBSTACLES * ff + k] = 1.0;
                continue;
            }
            let j = inp.occ[cell];
            if j != NONE {
                o[AGENTS * ff + k] = 1.0;
                if j as usize != i {
                    let (gr, gc) = inp.goal_rc[j as usize];
                    let vr = (gr - pr).clamp(-h, h) + h;
                    let vc = (gc - pc).clamp(-h, h) + h;
                    o[OTHER_GOALS * ff + (vr * f as i32 + vc) as usize] = 1.0;
                }
            }
            if cell as Cell == goal {
                o[OWN_GOAL * ff + k] = 1.0;
            }
            let bits = bits_at(cell);
            if bits != 0 {
                for a in 0..NUM_ACTIONS - 1 {
                    o[(HEURISTIC + a) * ff + k] = ((bits >> a) & 1) as f32;
                }
            }
        }
    }
}

/// Guided heuristic channels: each window cell on the guide ahead (from its first cell
/// while it stays inside the window) marks only the move to the guide's next cell. The
/// guide's steps are one cell each, so its window offsets are followed without a
/// division per cell.
#[inline(always)]
fn overlay_guide(inp: &View, path: &[Cell], (pr, pc): (i32, i32), o: &mut [f32]) {
    let Some(&first) = path.first() else { return };
    let f = inp.fov as i32;
    let (ff, h, w) = (inp.fov * inp.fov, f / 2, inp.grid.width as i64);
    let (r0, c0) = inp.grid.row_col(first);
    let (mut dr, mut dc) = (r0 as i32 - pr, c0 as i32 - pc);
    for step in path.windows(2) {
        if dr.abs() > h || dc.abs() > h {
            break;
        }
        let k = ((dr + h) * f + dc + h) as usize;
        let (a, ndr, ndc) = match step[1] as i64 - step[0] as i64 {
            d if d == -w => (0, dr - 1, dc),
            d if d == w => (1, dr + 1, dc),
            -1 => (2, dr, dc - 1),
            _ => (3, dr, dc + 1),
        };
        for b in 0..NUM_ACTIONS - 1 {
            o[(HEURISTIC + b) * ff + k] = if b == a { 1.0 } else { 0.0 };
        }
        (dr, dc) = (ndr, ndc);
    }
}

/// The vector v_i.
#[inline(always)]
fn write_vector(inp: &View, i: usize, (pr, pc): (i32, i32), scale: (f32, f32), v: &mut [f32]) {
    let (gr, gc) = inp.goal_rc[i];
    let (dr, dc) = ((gr - pr) as f32, (gc - pc) as f32);
    let euclid = (dr * dr + dc * dc).sqrt();
    use field::{GOAL_BFS, GOAL_DIR, GOAL_EUCLID, LAST_ACTION, LAST_REWARD, ON_GOAL};
    if euclid > 0.0 {
        let inv = 1.0 / euclid;
        v[GOAL_DIR] = dr * inv;
        v[GOAL_DIR + 1] = dc * inv;
    } else {
        v[GOAL_DIR] = 0.0;
        v[GOAL_DIR + 1] = 0.0;
    }
    v[GOAL_EUCLID] = euclid * scale.0;
    let d = inp.dist.dist(i, inp.pos[i]);
    v[GOAL_BFS] = if d == NONE { 1.0 } else { d as f32 * scale.1 };
    v[LAST_REWARD] = inp.last_reward[i];
    let last = inp.last_action[i] as usize;
    for a in 0..NUM_ACTIONS {
        v[LAST_ACTION + a] = if last == a { 1.0 } else { 0.0 };
    }
    v[ON_GOAL] = if inp.pos[i] == inp.goals[i] { 1.0 } else { 0.0 };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dist::DistTable;
    use crate::grid::Grid;
    use crate::rng::Rng;

    /// What a `View` borrows beside the agents: occupancy, distance fields, goal cells.
    fn scene(g: &Grid, pos: &[Cell], goals: &[Cell]) -> (Vec<u32>, DistTable, Vec<(i32, i32)>) {
        let mut occ = vec![NONE; g.cells()];
        for (i, &p) in pos.iter().enumerate() {
            occ[p as usize] = i as u32;
        }
        let mut dist = DistTable::default();
        dist.rebuild(g, goals);
        let goal_rc = goals
            .iter()
            .map(|&c| (g.row_col(c).0 as i32, g.row_col(c).1 as i32))
            .collect();
        (occ, dist, goal_rc)
    }

    #[test]
    fn fast_3x3_window_equals_the_general_one() {
        let mut rng = Rng::from_keys(&[11]);
        for case in 0..300 {
            let (h, w) = (1 + rng.below(9) as usize, 1 + rng.below(9) as usize);
            let mut g = Grid::new(h, w).unwrap();
            for b in g.blocked.iter_mut() {
                *b = rng.below(4) == 0;
            }
            let free: Vec<Cell> = (0..g.cells() as Cell).filter(|&c| g.is_free(c)).collect();
            if free.is_empty() {
                continue;
            }
            let n = 1 + rng.below(free.len() as u64) as usize;
            let mut cells = free.clone();
            rng.shuffle(&mut cells);
            let pos = cells[..n].to_vec();
            rng.shuffle(&mut cells);
            // goals may repeat (shared fields) in this test
            let goals: Vec<Cell> = (0..n)
                .map(|k| cells[k % cells.len().min(3 + case % 5)])
                .collect();
            let (occ, dist, goal_rc) = scene(&g, &pos, &goals);
            let inp = View {
                grid: &g,
                pos: &pos,
                goals: &goals,
                goal_rc: &goal_rc,
                occ: &occ,
                dist: &dist,
                last_reward: &vec![0.0; n],
                last_action: &vec![0; n],
                fov: 3,
            };
            for i in 0..n {
                let mut fast = [7.0f32; 72];
                let mut slow = [7.0f32; 72];
                let (r, c) = g.row_col(pos[i]);
                write_window3(&inp, i, (r as i32, c as i32), &mut fast);
                write_window(&inp, i, 3, &mut slow);
                assert_eq!(fast, slow, "case {case} agent {i}");
            }
        }
    }

    #[test]
    fn names_match_the_named_indices() {
        use channel::*;
        use field::*;
        let ch = |c: usize| OBS_CHANNEL_NAMES[c];
        assert_eq!((ch(AGENTS), ch(OWN_GOAL)), ("agents", "own_goal"));
        assert_eq!(
            (ch(OTHER_GOALS), ch(OBSTACLES)),
            ("other_goals", "obstacles")
        );
        assert_eq!(
            (ch(HEURISTIC), ch(HEURISTIC + 3)),
            ("heuristic_up", "heuristic_right")
        );
        let f = |i: usize| VEC_FIELD_NAMES[i];
        assert_eq!(
            (f(GOAL_DIR), f(GOAL_EUCLID)),
            ("goal_dir_row", "goal_euclid")
        );
        assert_eq!((f(GOAL_BFS), f(LAST_REWARD)), ("goal_bfs", "last_reward"));
        assert_eq!(
            (f(LAST_ACTION), f(ON_GOAL)),
            ("last_action_stay", "on_goal")
        );
    }

    #[test]
    fn channels_on_a_hand_built_scene() {
        // 3x4 map, obstacle at (1,2). Agent 0 at (1,1) with goal (0,1); agent 1 at
        // (0,0) with goal (2,3).
        let g = Grid::from_ascii("....\n..@.\n....\n").unwrap();
        let pos = [g.cell(1, 1), g.cell(0, 0)];
        let goals = [g.cell(0, 1), g.cell(2, 3)];
        let (occ, dist, goal_rc) = scene(&g, &pos, &goals);
        let inp = View {
            grid: &g,
            pos: &pos,
            goals: &goals,
            goal_rc: &goal_rc,
            occ: &occ,
            dist: &dist,
            last_reward: &[-0.3, 0.0],
            last_action: &[2, 0],
            fov: 3,
        };
        let mut obs = vec![9.0; 2 * obs_len(3)];
        let mut vec = vec![9.0; 2 * VEC_LEN];
        write_observations(&inp, None, &mut obs, &mut vec);
        let o = &obs[..72];
        let ch = |c: usize| &o[c * 9..(c + 1) * 9];
        assert_eq!(ch(0), &[1., 0., 0., 0., 1., 0., 0., 0., 0.]);
        assert_eq!(ch(1), &[0., 1., 0., 0., 0., 0., 0., 0., 0.]);
        // agent 1's goal (2,3) is down-right of (1,1): projected onto window (2,2)
        assert_eq!(ch(2), &[0., 0., 0., 0., 0., 0., 0., 0., 1.]);
        assert_eq!(ch(3), &[0., 0., 0., 0., 0., 1., 0., 0., 0.]);
        // Up from (1,1) reaches the goal: channel 4 at the centre is 1
        assert_eq!(ch(4)[4], 1.0);
        assert_eq!(ch(5)[4], 0.0);
        // at the window cell (0,0)->map (0,0): Right leads to the goal
        assert_eq!(ch(7)[0], 1.0);
        let v = &vec[..VEC_LEN];
        assert_eq!(v[0], -1.0);
        assert_eq!(v[1], 0.0);
        assert!((v[3] - 1.0 / 7.0).abs() < 1e-6);
        assert_eq!(v[4], -0.3);
        assert_eq!(&v[5..10], &[0., 0., 1., 0., 0.]);
        assert_eq!(v[10], 0.0);
        // agent 1 at the corner: outside cells are obstacles, nothing else there
        let o1 = &obs[72..];
        assert_eq!(&o1[27..36], &[1., 1., 1., 1., 0., 0., 1., 0., 0.]);
        assert_eq!(o1[0], 0.0);
    }
    /// Guided channels: on random scenes with guides kept up to date, every window cell
    /// the guide passes through (from the agent's cell on) marks exactly the guide's next
    /// move, every other cell and every other channel equals the paper's observation.
    #[test]
    fn guided_channels_follow_the_guide_and_keep_the_rest() {
        use crate::instance::random_agents;
        use crate::mapgen::{random_grid, Placement};
        let mut rng = Rng::from_keys(&[21]);
        let mut marked_centres = 0;
        for case in 0..40 {
            let fov = [3, 5][case % 2];
            let g = random_grid(12, 14, 0.25, Placement::Exact, &mut rng).unwrap();
            let (pos, goals) = random_agents(&g, 20, &mut rng).unwrap();
            let (occ, dist, goal_rc) = scene(&g, &pos, &goals);
            let mut guides = Guides::default();
            guides.update(&g, &dist, &pos, &goals);
            let n = pos.len();
            let inp = View {
                grid: &g,
                pos: &pos,
                goals: &goals,
                goal_rc: &goal_rc,
                occ: &occ,
                dist: &dist,
                last_reward: &vec![0.0; n],
                last_action: &vec![0; n],
                fov,
            };
            let per = obs_len(fov);
            let (mut plain, mut guided) = (vec![0.0; n * per], vec![0.0; n * per]);
            let (mut v0, mut v1) = (vec![0.0; n * VEC_LEN], vec![0.0; n * VEC_LEN]);
            write_observations(&inp, None, &mut plain, &mut v0);
            write_observations(&inp, Some(&guides), &mut guided, &mut v1);
            assert_eq!(v0, v1);
            let (ff, h) = (fov * fov, (fov / 2) as i32);
            for i in 0..n {
                let (p, q) = (&plain[i * per..][..per], &guided[i * per..][..per]);
                assert_eq!(p[..HEURISTIC * ff], q[..HEURISTIC * ff], "case {case}");
                // the window cells the guide passes through, with the move it makes there
                let (pr, pc) = g.row_col(pos[i]);
                let mut on_guide = vec![None; ff];
                for w in guides.ahead(i).windows(2) {
                    let (r, c) = g.row_col(w[0]);
                    let (dr, dc) = (r as i32 - pr as i32, c as i32 - pc as i32);
                    if dr.abs() > h || dc.abs() > h {
                        break;
                    }
                    let a = (1..NUM_ACTIONS)
                        .find(|&a| g.step(w[0], a) == Some(w[1]))
                        .unwrap();
                    let k = ((dr + h) * fov as i32 + dc + h) as usize;
                    on_guide[k] = Some(a); // a later pass through a cell wins, as in the writer
                }
                for k in 0..ff {
                    for a in 1..NUM_ACTIONS {
                        let at = (HEURISTIC + a - 1) * ff + k;
                        match on_guide[k] {
                            Some(b) => assert_eq!(
                                q[at],
                                (a == b) as u8 as f32,
                                "case {case} agent {i} cell {k}"
                            ),
                            None => assert_eq!(q[at], p[at], "case {case} agent {i} cell {k}"),
                        }
                    }
                }
                if let Some(next) = guides.next(i) {
                    let a = (1..NUM_ACTIONS)
                        .find(|&a| g.step(pos[i], a) == Some(next))
                        .unwrap();
                    let centre = ff / 2;
                    let marked: Vec<usize> = (1..NUM_ACTIONS)
                        .filter(|&b| q[(HEURISTIC + b - 1) * ff + centre] == 1.0)
                        .collect();
                    assert_eq!(marked, vec![a], "case {case} agent {i}");
                    marked_centres += 1;
                }
            }
        }
        assert!(marked_centres > 300, "{marked_centres}");
    }
}
