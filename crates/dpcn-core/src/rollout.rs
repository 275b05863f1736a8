//! Headless rollouts with the built-in greedy policy and a fixed winner rule: the
//! engine alone, no Python. Env e plays the global episodes e, e+E, e+2E, ... back to
//! back in one rayon task: no per-step and no per-wave barrier is paid. Resets are timed
//! apart from the steps: each env sums the time it spent in each, and the wall time is
//! split between the two in that proportion.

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
    pub winner: WinnerRule,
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
    world.seed = opt.seed;
    world.total_episodes = Some(opt.episodes);
    let (seed, total) = (opt.seed, opt.episodes);
    let (policy, rule, sample, observe) = (opt.policy, opt.winner, opt.sample, opt.observe);
    let t0 = Instant::now();
    // Each env plays its episodes e, e+E, ... back to back in one task, so no thread
    // waits at a barrier for the longest episode of a wave.
    world.par_envs(|env, cfg| {
        env.finished.clear();
        env.rollout_seconds = (0.0, 0.0, 0);
        let mut g = env.index as u64;
        while g < total {
            let tr = Instant::now();
            env.load(cfg, seed, g)?;
            env.rollout_seconds.1 += tr.elapsed().as_secs_f64();
            env.rollout_seconds.2 += 1;
            let ts = Instant::now();
            while !env.step_builtin(cfg, policy, rule, sample, observe)? {}
            env.rollout_seconds.0 += ts.elapsed().as_secs_f64();
            g += n_envs;
        }
        env.active = false;
        Ok(())
    })?;
    let wall = t0.elapsed().as_secs_f64();
    let (mut busy_step, mut busy_reset, mut resets) = (0.0, 0.0, 0u64);
    for env in &world.envs {
        busy_step += env.rollout_seconds.0;
        busy_reset += env.rollout_seconds.1;
        resets += env.rollout_seconds.2;
    }
    // The wall time is split between stepping and resetting in proportion to the time the
    // threads spent on each (exact while every thread is busy, as with E >= threads).
    let step_share = busy_step / (busy_step + busy_reset).max(1e-12);
    let (step_seconds, reset_seconds) = (wall * step_share, wall * (1.0 - step_share));
    let reset_sum = busy_reset;
    let reset_ms_mean = if resets > 0 {
        reset_sum / resets as f64 * 1e3
    } else {
        0.0
    };
    Ok(result(world, step_seconds, reset_seconds, reset_ms_mean))
}

/// The finished episodes of `world`, summarized, with rates over `step_seconds`.
fn result(
    world: &mut World,
    step_seconds: f64,
    reset_seconds: f64,
    reset_ms_mean: f64,
) -> RolloutResult {
    let mut records = world.take_episodes();
    records.sort_by_key(|r| r.episode);
    let summary = summarize(&records);
    RolloutResult {
        agent_steps_per_s: summary.agent_steps as f64 / step_seconds.max(1e-12),
        env_steps_per_s: summary.steps as f64 / step_seconds.max(1e-12),
        summary,
        records,
        step_seconds,
        reset_seconds,
        reset_ms_mean,
    }
}

/// The whole DPCN planner in Rust (`nets::NativePlanner`: intention network, PNSE
/// between negotiation rounds, execution), envs in lockstep with one parallel pass per
/// timestep. Auto-resets happen inside the steps, so `step_seconds` includes them
/// (`reset_seconds` is 0): the rate is a slight underestimate beside `run`'s.
pub fn run_native(
    world: &mut World,
    planner: &mut crate::nets::NativePlanner,
    seed: u64,
    episodes: u64,
) -> Result<RolloutResult> {
    world.reset(seed, Some(episodes))?;
    let mut dones = vec![0u8; world.num_envs()];
    let t0 = Instant::now();
    while world.envs.iter().any(|e| e.active) {
        planner.step(world, &mut dones)?;
    }
    let step_seconds = t0.elapsed().as_secs_f64();
    Ok(result(world, step_seconds, 0.0, 0.0))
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
