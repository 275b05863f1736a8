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

/// Most bytes of one instance's distance fields: one field per agent's goal, a u32
/// distance and a byte of heuristic bits per cell (`dist::DistTable`). 8 GiB holds 1,000
/// agents on the largest MovingAI map (1.1M cells) five times over; past it a plan
/// would abort on a failed allocation or be killed for memory.
pub const MAX_DIST_BYTES: usize = 8 << 30;
/// Bytes of distance fields per (goal, cell).
pub const DIST_BYTES_PER_CELL: usize = 5;

/// The distance fields of `agents` agents on a map of `cells` cells, checked before
/// they are allocated: a clear error naming the memory and the agent count.
pub fn check_dist_memory(agents: usize, cells: usize) -> Result<()> {
    let bytes = agents
        .checked_mul(cells)
        .and_then(|e| e.checked_mul(DIST_BYTES_PER_CELL));
    match bytes {
        Some(b) if b <= MAX_DIST_BYTES => Ok(()),
        _ => {
            let gb = agents as f64 * cells as f64 * DIST_BYTES_PER_CELL as f64 / 1e9;
            Err(Error::config(
                "agents",
                agents,
                format!(
                    "{agents} agents on a map of {cells} cells need {gb:.1} GB of distance \
                     fields (one per agent's goal, {DIST_BYTES_PER_CELL} bytes a cell); at \
                     most {} GiB is supported: use fewer agents or a smaller map",
                    MAX_DIST_BYTES >> 30
                ),
            ))
        }
    }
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
        // 10,000 agents on a 1912 x 1800 map used to abort on a 137 GB allocation.
        let e = msg(check_dist_memory(10_000, 1912 * 1800));
        assert!(
            e.contains("agents = 10000") && e.contains("172.1 GB"),
            "{e}"
        );
        assert!(check_dist_memory(1_000, 1 << 20).is_ok());
        assert!(msg(check_dist_memory(usize::MAX, 3)).contains("GB"));
        assert_eq!(cells_within(4, 5, MAX_CELLS), Some(20));
    }
}
