//! Upper bounds on every value that sizes a buffer (field of view, envs, agents, map
//! cells), checked with overflow-safe arithmetic in one place so that every entry
//! point (`dpcn-rollout`, the binding, the CLI) refuses the same absurd request with
//! the same `Config` error instead of aborting on a failed allocation.
//!
//! The bounds are far above any setting of the paper or the MovingAI benchmark (the
//! largest benchmark map has 1.1M cells; the paper uses F = 3 and at most 8 × 1024
//! agents) and far below what would exhaust a workstation's memory.

use crate::error::{Error, Result};

/// Largest field of view F: one 8 × F × F observation is then 127 KiB of f32.
pub const MAX_FOV: usize = 63;
/// Most envs in one world.
pub const MAX_ENVS: usize = 1 << 16;
/// Most agents in one world, all envs together.
pub const MAX_AGENTS: usize = 1 << 20;
/// Most cells of one map (a 8192 × 8192 grid).
pub const MAX_CELLS: usize = 1 << 26;
/// Most cells of a generated random map (2048 × 2048): generation and its connectivity
/// pass take about a second there; larger maps belong in a `.map` file.
pub const MAX_RANDOM_CELLS: usize = 1 << 22;
/// Most f32 in the observation buffer of one world (1 GiB).
pub const MAX_OBS_FLOATS: usize = 1 << 28;

fn over(field: &str, value: impl std::fmt::Display, limit: impl std::fmt::Display) -> Error {
    Error::config(field, value, format!("at most {limit} is supported"))
}

/// The field of view: odd and at most `MAX_FOV`.
pub fn check_fov(fov: usize) -> Result<()> {
    if fov == 0 || fov.is_multiple_of(2) {
        return Err(Error::config(
            "fov",
            fov,
            "the field of view must be odd (1, 3, 5, ...) so the agent sits at its centre",
        ));
    }
    if fov > MAX_FOV {
        return Err(over("fov", fov, MAX_FOV));
    }
    Ok(())
}

/// The env count of a world: 1 to `MAX_ENVS`. Entry points call this before they build
/// one instance source per env.
pub fn check_envs(envs: usize) -> Result<()> {
    if envs == 0 {
        return Err(Error::config("envs", 0, "a world needs at least one env"));
    }
    if envs > MAX_ENVS {
        return Err(over("envs", envs, MAX_ENVS));
    }
    Ok(())
}

/// Agents of one env (`per_env`) and of the whole world, and the observation buffer
/// they need at `obs_floats` floats per agent (`obs::obs_len(fov)`: the caller knows
/// the layout, so this file stays a leaf).
pub fn check_agents(per_env: usize, envs: usize, obs_floats: usize) -> Result<()> {
    if per_env > MAX_AGENTS {
        return Err(over("agents", per_env, MAX_AGENTS));
    }
    let total = per_env
        .checked_mul(envs)
        .filter(|&t| t <= MAX_AGENTS)
        .ok_or_else(|| {
            over(
                "agents x envs",
                format!("{per_env} x {envs}"),
                format!("{MAX_AGENTS} agents in one world"),
            )
        })?;
    check_obs(total, obs_floats)
}

/// The observation buffer of `agents` agents at `obs_floats` floats each.
pub fn check_obs(agents: usize, obs_floats: usize) -> Result<()> {
    match obs_floats.checked_mul(agents) {
        Some(n) if n <= MAX_OBS_FLOATS => Ok(()),
        _ => Err(Error::config(
            "fov",
            format!("{obs_floats} observation floats per agent"),
            format!(
                "{agents} agents x {obs_floats} floats exceed the observation buffer limit of {MAX_OBS_FLOATS} floats"
            ),
        )),
    }
}

/// The default memory budget of one instance's dense distance fields
/// (`WorldConfig::dist_memory`, `--dist-memory`): 8 GiB holds 1,000 agents on the
/// largest MovingAI map (1.1M cells) five times over. Past its budget an instance gets
/// lazy fields (`lazy_field`) instead.
pub const DEFAULT_DIST_MEMORY: usize = 8 << 30;
/// Bytes of a lazy field before it has searched anything beyond its goal: what every
/// distinct goal costs at least (its search state, one block, a few open entries).
pub const LAZY_FIELD_MIN_BYTES: usize = 512;
/// Share of the distance fields' budget that lazy fields may fill up front with the
/// band of their starts' shortest paths (`LazyField::warm`), and what a closed cell of
/// a compacted field is counted at (its u16 in a block, the block's index, the open
/// list's share: on iron_harvest 8.6 bytes measured where the bands are cut short, 3.7
/// where they are whole).
pub const LAZY_BAND_SHARE: f64 = 0.25;
pub const LAZY_BYTES_PER_CLOSED: usize = 10;

/// Cells the lazy fields may close in all by the end of their set-up (their searches to
/// the starts and the bands, `dist::DistTable::grow_bands`): `LAZY_BAND_SHARE` of
/// `budget` past the per-cell tables. A function of the budget and the instance alone,
/// so the fields are the same at any thread count.
pub fn lazy_band_cells(budget: usize, goals: usize, cells: usize) -> u64 {
    let free = (budget as f64 * LAZY_BAND_SHARE) as usize;
    let free = free.saturating_sub(lazy_dist_min_bytes(goals, cells));
    (free / LAZY_BYTES_PER_CLOSED) as u64
}

/// Bytes of dense distance fields per (goal, cell): a u32 distance and a byte of bits.
pub const DIST_BYTES_PER_CELL: usize = 5;
/// Bytes per map cell that lazy fields need whatever they search: the neighbour table
/// (16), the landmark distances (32), the goal-to-field index (4) and the obstacle
/// copy (1).
pub const LAZY_BYTES_PER_CELL: usize = 53;

/// Bytes of the dense fields of `goals` goals on `cells` cells (None: overflow).
pub fn dense_dist_bytes(goals: usize, cells: usize) -> Option<usize> {
    goals
        .checked_mul(cells)
        .and_then(|e| e.checked_mul(DIST_BYTES_PER_CELL))
}

/// Whether dense fields fit `budget` bytes (else `DistTable::load` goes lazy).
pub fn dense_dist_fits(goals: usize, cells: usize, budget: usize) -> bool {
    dense_dist_bytes(goals, cells).is_some_and(|b| b <= budget)
}

/// The least memory of lazy fields: the per-cell tables and one small search per goal.
/// What they grow to depends on the searches (each field at most about 4.5 bytes per
/// reachable cell, with every cell asked for).
pub fn lazy_dist_min_bytes(goals: usize, cells: usize) -> usize {
    cells
        .saturating_mul(LAZY_BYTES_PER_CELL)
        .saturating_add(goals.saturating_mul(LAZY_FIELD_MIN_BYTES))
}

/// The distance fields of `agents` agents on a map of `cells` cells under a budget of
/// `budget` bytes, checked before anything is allocated: dense fields when they fit,
/// else lazy ones, and a clear error only when even lazy fields need more than the
/// budget (a budget below the per-cell tables of the map), naming the memory needed,
/// the limit and the flag.
pub fn check_dist_memory(agents: usize, cells: usize, budget: usize) -> Result<()> {
    let lazy = lazy_dist_min_bytes(agents, cells);
    if dense_dist_fits(agents, cells, budget) || lazy <= budget {
        return Ok(());
    }
    let gb = |b: f64| b / 1e9;
    let dense = agents as f64 * cells as f64 * DIST_BYTES_PER_CELL as f64;
    Err(Error::config(
        "dist_memory",
        format!("{:.3} GB", gb(budget as f64)),
        format!(
            "{agents} agents on a map of {cells} cells need {:.1} GB of dense distance \
             fields ({DIST_BYTES_PER_CELL} bytes a cell per goal) and at least {:.3} GB of \
             lazy ones, above the limit of {:.3} GB: raise --dist-memory (GB)",
            gb(dense),
            gb(lazy as f64),
            gb(budget as f64),
        ),
    ))
}

/// Cells of a `height × width` map, at most `limit`; `None` when it is larger or the
/// product overflows.
pub fn cells_within(height: usize, width: usize, limit: usize) -> Option<usize> {
    height.checked_mul(width).filter(|&c| c <= limit)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(r: Result<()>) -> String {
        r.unwrap_err().to_string()
    }

    #[test]
    fn fov_bounds_name_the_limit() {
        assert!(check_fov(3).is_ok() && check_fov(MAX_FOV).is_ok());
        assert!(msg(check_fov(4)).contains("odd"));
        assert!(msg(check_fov(MAX_FOV + 2)).contains("at most 63"));
        // 2^32 + 1 and 2^63 + 1 are odd: they must hit the bound, not wrap.
        assert!(msg(check_fov(4_294_967_297)).contains("at most"));
        assert!(msg(check_fov((1usize << 63) + 1)).contains("at most"));
    }

    #[test]
    fn envs_and_agents_use_checked_products() {
        assert!(msg(check_envs(1_000_000_000)).contains("at most 65536"));
        assert!(msg(check_envs(0)).contains("at least one"));
        assert!(check_agents(8, 16, 72).is_ok());
        assert!(msg(check_agents(usize::MAX / 2, 3, 72)).contains("agents"));
        assert!(msg(check_agents(1 << 19, 4, 72)).contains("agents x envs"));
        assert!(msg(check_obs(1 << 20, 8 * 63 * 63)).contains("observation buffer"));
        assert_eq!(cells_within(usize::MAX, 2, MAX_CELLS), None);
        // 10,000 agents on a 1912 x 1800 map: 172.1 GB dense, so lazy under the default
        // budget; refused only where even lazy fields do not fit, naming the flag.
        let cells = 1912 * 1800;
        assert!(!dense_dist_fits(10_000, cells, DEFAULT_DIST_MEMORY));
        assert!(check_dist_memory(10_000, cells, DEFAULT_DIST_MEMORY).is_ok());
        let e = msg(check_dist_memory(10_000, cells, 10 << 20));
        assert!(
            e.contains("172.1 GB") && e.contains("--dist-memory") && e.contains("0.010 GB"),
            "{e}"
        );
        assert!(check_dist_memory(1_000, 1 << 20, DEFAULT_DIST_MEMORY).is_ok());
        assert!(dense_dist_fits(1_000, 1 << 20, DEFAULT_DIST_MEMORY));
        assert!(!dense_dist_fits(usize::MAX, 3, usize::MAX));
        assert!(msg(check_dist_memory(usize::MAX, 3, 0)).contains("GB"));
        assert_eq!(cells_within(4, 5, MAX_CELLS), Some(20));
    }
}
