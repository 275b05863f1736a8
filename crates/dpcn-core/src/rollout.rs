//! Headless rollouts with the built-in greedy policy and a fixed winner rule: the
//! engine alone, no Python. Episodes run in waves of E (one per env); within a wave
//! each env plays its whole episode in one rayon task, so no per-step barrier is paid.
//! Resets are timed apart from the steps.

use std::time::Instant;

use crate::error::Result;
use crate::metrics::{summarize, EpisodeRecord, Summary};
use crate::negotiate::WinnerRule;
use crate::world::{BuiltinPolicy, World};

#[derive(Debug, Clone)]
pub struct RolloutOptions {
    pub seed: u64,
    /// Episodes over all envs together.
    pub episodes: u64,
    pub policy: BuiltinPolicy,
    pub rule: WinnerRule,
    /// Sample intentions from p_i (true) or take the argmax.
    pub sample: bool,
    /// Build observations every step (as a learned policy would need).
    pub observe: bool,
}

#[derive(Debug, Clone)]
pub struct RolloutResult {
    pub summary: Summary,
    pub records: Vec<EpisodeRecord>,
    /// Wall seconds spent stepping (policy, negotiation, execution, observations).
    pub step_seconds: f64,
    /// Wall seconds spent in resets, and the mean per-env reset time.
    pub reset_seconds: f64,
    pub reset_ms_mean: f64,
    pub agent_steps_per_s: f64,
    pub env_steps_per_s: f64,
}

pub fn run(world: &mut World, opt: &RolloutOptions) -> Result<RolloutResult> {
    let n_envs = world.num_envs() as u64;
    let waves = opt.episodes.div_ceil(n_envs);
    let (mut step_seconds, mut reset_seconds) = (0.0, 0.0);
    let (mut reset_sum, mut resets) = (0.0, 0u64);
    let mut records = Vec::with_capacity(opt.episodes as usize);
    world.seed = opt.seed;
    world.total_episodes = Some(opt.episodes);
    for wave in 0..waves {
        let t0 = Instant::now();
        let (seed, total) = (opt.seed, opt.episodes);
        world.par_envs(|env, cfg| {
            env.finished.clear();
            let g = wave * n_envs + env.index as u64;
            if g >= total {
                env.active = false;
                return Ok(());
            }
            env.load(cfg, seed, g)
        })?;
        reset_seconds += t0.elapsed().as_secs_f64();
        for env in &world.envs {
            if env.active {
                reset_sum += env.reset_seconds;
                resets += 1;
            }
        }
        let t1 = Instant::now();
        let (policy, rule, sample, observe) = (opt.policy, opt.rule, opt.sample, opt.observe);
        world.par_envs(|env, cfg| {
            if !env.active {
                return Ok(());
            }
            while !env.step_builtin(cfg, policy, rule, sample, observe)? {}
            Ok(())
        })?;
        step_seconds += t1.elapsed().as_secs_f64();
        records.extend(world.take_episodes());
    }
    records.sort_by_key(|r| r.episode);
    let summary = summarize(&records);
    Ok(RolloutResult {
        agent_steps_per_s: summary.agent_steps as f64 / step_seconds.max(1e-12),
        env_steps_per_s: summary.env_steps as f64 / step_seconds.max(1e-12),
        summary,
        records,
        step_seconds,
        reset_seconds,
        reset_ms_mean: if resets > 0 {
            reset_sum / resets as f64 * 1e3
        } else {
            0.0
        },
    })
}

/// Peak resident memory of this process in MB (Linux; 0 elsewhere).
pub fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(0.0)
}
