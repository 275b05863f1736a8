//! The batched world (docs/architecture.md): E environments side by side, each with its own
//! map and agent count, driven in lockstep from Python or episode by episode from
//! Rust. Per-agent data lives in flat caller-owned buffers indexed by a global agent
//! id (`offsets[e] + i`); per-env state lives in `Env` (`env.rs`, one env's episode).
//! Every batch call runs one `Env` method per env through the scheduler in `par.rs`,
//! which holds all of the world's unsafe code.
//!
//! Episodes: env e runs the global episode indices e, e+E, e+2E, ...; the instance
//! and every random draw of episode g are a function of (seed, g) and the env's
//! instance source alone, so results do not depend on thread count or env order.

mod env;
mod negotiate;
mod par;

pub use env::Env;

use std::sync::atomic::Ordering;

use rayon::prelude::*;

use crate::error::{ensure_len, Error, Result};
use crate::grid::{Cell, NUM_ACTIONS};
use crate::instance::InstanceSource;
use crate::lacam::{Budget, Options};
use crate::metrics::EpisodeRecord;
use crate::negotiate::{Mode, Phase, WinnerRule, DEFAULT_MAX_ROUNDS, MAX_SET};
use crate::obs::{obs_len, Guidance, VEC_LEN};
use crate::policy::DEFAULT_GREEDY_EPS;
use crate::state::State;
use crate::teacher::{PlanLog, TeacherKind};
use par::{for_each as for_each_env, SharedMut};

/// Settings shared by all envs of a world; checked once in `World::new`.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldConfig {
    /// Field of view F (odd).
    pub fov: usize,
    /// Step limit T.
    pub max_steps: u32,
    pub mode: Mode,
    /// Negotiation rounds per timestep before the fallback.
    pub max_rounds: u32,
    /// Share of random actions in the built-in greedy policy.
    pub greedy_eps: f32,
    /// Compute the block term of the reward (costly; training only).
    pub blocking: bool,
    /// Lifelong MAPF (`lifelong.rs`): an agent on its goal at the end of a timestep
    /// takes the next goal of its sequence, and episodes run to `max_steps`, never
    /// solved. False: one-shot MAPF, the paper's setting.
    pub lifelong: bool,
    /// What the observations' heuristic channels are computed on (the intention
    /// network's option, `obs::Guidance`; the paper's distance by default).
    pub guidance: Guidance,
    /// Bytes one instance's dense distance fields may take (`--dist-memory`): past it
    /// the fields are lazy (`dist::DistTable::load`).
    pub dist_memory: usize,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            fov: 3,
            max_steps: 256,
            mode: Mode::Test,
            max_rounds: DEFAULT_MAX_ROUNDS,
            greedy_eps: DEFAULT_GREEDY_EPS,
            blocking: false,
            lifelong: false,
            guidance: Guidance::Distance,
            dist_memory: crate::limits::DEFAULT_DIST_MEMORY,
        }
    }
}

impl WorldConfig {
    pub fn validate(&self) -> Result<()> {
        crate::limits::check_fov(self.fov)?;
        if self.max_steps == 0 {
            return Err(Error::config("max_steps", 0, "must be at least 1"));
        }
        if self.max_rounds == 0 {
            return Err(Error::config("max_rounds", 0, "must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.greedy_eps) {
            return Err(Error::config(
                "greedy_eps",
                self.greedy_eps,
                "must be in [0, 1]",
            ));
        }
        Ok(())
    }
}

/// The paper's step limit T for a map: 256 below 100x100, 512 from 100 cells a side,
/// 1024 above 150 (the large benchmark maps).
pub fn default_max_steps(height: usize, width: usize) -> u32 {
    let side = height.max(width);
    if side > 150 {
        1024
    } else if side >= 100 {
        512
    } else {
        256
    }
}

/// Policies that run inside the core (headless rollouts, baselines, imitation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinPolicy {
    /// Uniform over the moves that get closer to the goal, plus `greedy_eps` of noise.
    Greedy,
    /// The PIBT expert planner (`pibt.rs`).
    Expert,
    /// Uniform over the five actions: the engine's own speed under random actions (as
    /// `dpcn bench env` drives it from Python), with many conflicts and invalid moves.
    Random,
    /// LaCAM plans, followed through the negotiation (`teacher.rs`).
    Lacam,
}

impl BuiltinPolicy {
    pub fn parse(s: &str) -> Result<BuiltinPolicy> {
        match s {
            "greedy" => Ok(BuiltinPolicy::Greedy),
            "expert" => Ok(BuiltinPolicy::Expert),
            "random" => Ok(BuiltinPolicy::Random),
            "lacam" => Ok(BuiltinPolicy::Lacam),
            _ => Err(Error::config(
                "policy",
                s,
                "expected greedy, expert, random or lacam",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            BuiltinPolicy::Greedy => "greedy",
            BuiltinPolicy::Expert => "expert",
            BuiltinPolicy::Random => "random",
            BuiltinPolicy::Lacam => "lacam",
        }
    }
}

// Rough per-agent costs of the per-step calls (ns, one core), used only to decide
// whether a call is worth handing to the pool (`for_each_env`).
const WORK_RESET_NS: usize = 50_000;
const WORK_OBSERVE_NS: usize = 30;
const WORK_GREEDY_NS: usize = 3;
const WORK_EXPERT_NS: usize = 100;
const WORK_INTEND_NS: usize = 10;
const WORK_NEGOTIATE_NS: usize = 15;
const WORK_EXECUTE_NS: usize = 10;
/// Per decision set, for builtin_winners / resolve.
const WORK_WINNER_NS: usize = 20;

/// Many envs in one batch, with their own thread pool.
pub struct World {
    pub cfg: WorldConfig,
    pub envs: Vec<Env>,
    /// Global agent offsets: env e owns agents offsets[e]..offsets[e+1].
    pub offsets: Vec<usize>,
    pub seed: u64,
    /// Episode budget over all envs (None: endless, as in training).
    pub total_episodes: Option<u64>,
    /// Decision-set offsets per env for the pending round (len E+1).
    pub set_offsets: Vec<usize>,
    pool: rayon::ThreadPool,
    threads: usize,
}

impl World {
    /// `threads == 0` takes rayon's default (one per core).
    pub fn new(cfg: WorldConfig, sources: Vec<InstanceSource>, threads: usize) -> Result<World> {
        cfg.validate()?;
        crate::limits::check_envs(sources.len())?;
        let mut agents = 0usize;
        for s in &sources {
            s.validate()?;
            agents = agents.saturating_add(s.agents());
        }
        crate::limits::check_agents(agents, 1, crate::obs::obs_len(cfg.fov))?;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| Error::config("threads", threads, e.to_string()))?;
        let threads = pool.current_num_threads();
        let envs: Vec<Env> = sources
            .into_iter()
            .enumerate()
            .map(|(e, s)| Env::new(e, s))
            .collect();
        let mut offsets = Vec::with_capacity(envs.len() + 1);
        offsets.push(0);
        for e in &envs {
            offsets.push(offsets.last().unwrap() + e.agents);
        }
        let n_envs = envs.len();
        Ok(World {
            cfg,
            envs,
            offsets,
            seed: 0,
            total_episodes: None,
            set_offsets: vec![0; n_envs + 1],
            pool,
            threads,
        })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }

    pub fn num_agents(&self) -> usize {
        *self.offsets.last().unwrap()
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    pub fn obs_len(&self) -> usize {
        obs_len(self.cfg.fov)
    }

    /// Estimated nanoseconds of `per_agent_ns` work for every agent (see `for_each_env`).
    fn work(&self, per_agent_ns: usize) -> usize {
        self.num_agents() * per_agent_ns
    }

    /// Start episode e of every env e (global indices 0..E). With a budget smaller than
    /// E, the envs past it stay inactive.
    pub fn reset(&mut self, seed: u64, total_episodes: Option<u64>) -> Result<()> {
        self.reset_from(seed, 0, total_episodes)
    }

    /// `reset` starting at global episode `first`: env e plays episodes first + e,
    /// first + e + E, ... below `total_episodes`, each exactly as it is played from a
    /// reset at 0 (its instance and streams are a function of the seed and the episode
    /// index), so one instance of a suite can be played alone.
    pub fn reset_from(&mut self, seed: u64, first: u64, total_episodes: Option<u64>) -> Result<()> {
        self.seed = seed;
        self.total_episodes = total_episodes;
        let cfg = &self.cfg;
        let work = self.num_agents() * WORK_RESET_NS;
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            env.finished.clear();
            env.reset_seconds_total = 0.0;
            let g = first + env.index as u64;
            if total_episodes.is_some_and(|t| g >= t) {
                env.active = false;
                return Ok(());
            }
            env.load(cfg, seed, g)
        })
    }

    fn check_agent_buf(&self, name: &str, len: usize, per_agent: usize) -> Result<()> {
        ensure_len(name, len, self.num_agents() * per_agent)
    }

    /// Write every agent's observation and vector into caller-owned buffers.
    pub fn observe(&mut self, obs: &mut [f32], vec: &mut [f32]) -> Result<()> {
        let per = self.obs_len();
        self.check_agent_buf("obs", obs.len(), per)?;
        self.check_agent_buf("vec", vec.len(), VEC_LEN)?;
        let (o, v) = (SharedMut::new(obs), SharedMut::new(vec));
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(WORK_OBSERVE_NS));
        // Inactive envs keep their last observation, as in step_fused.
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                let (a, n) = (offsets[env.index], env.agents);
                // SAFETY: env e writes only agents offsets[e]..offsets[e+1].
                let (os, vs) =
                    unsafe { (o.range(a * per, n * per), v.range(a * VEC_LEN, n * VEC_LEN)) };
                env.observe(cfg, os, vs);
            }
            Ok(())
        })
    }

    /// Run `f` on every env (the active ones, or `all`) with its agents' rows of `probs`
    /// (5 floats per agent): the one dispatch of every p_i producer below.
    fn per_env_probs<F>(&mut self, probs: &mut [f32], work_ns: usize, all: bool, f: F) -> Result<()>
    where
        F: Fn(&mut Env, &WorldConfig, &mut [f32]) + Sync,
    {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let p = SharedMut::new(probs);
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(work_ns));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if all || env.active {
                let (a, n) = (offsets[env.index], env.agents);
                // SAFETY: env e writes only agents offsets[e]..offsets[e+1].
                let ps = unsafe { p.range(a * NUM_ACTIONS, n * NUM_ACTIONS) };
                f(env, cfg, ps);
            }
            Ok(())
        })
    }

    /// Greedy p_i of every agent (5 floats each).
    pub fn greedy_probs(&mut self, probs: &mut [f32]) -> Result<()> {
        self.per_env_probs(probs, WORK_GREEDY_NS, true, |env, cfg, ps| {
            env.greedy_probs(cfg.greedy_eps, ps)
        })
    }

    /// The PIBT expert's joint move for every agent, as one-hot p_i.
    pub fn expert_probs(&mut self, probs: &mut [f32]) -> Result<()> {
        self.per_env_probs(probs, WORK_EXPERT_NS, false, |env, cfg, ps| {
            env.expert_probs(cfg, ps)
        })
    }

    /// A teacher's joint move for every agent, as one-hot p_i: `pibt` (the expert, as
    /// `expert_probs`) or `lacam` (a cached LaCAM plan, `teacher.rs`; also the
    /// evaluation planner `--policy lacam`).
    pub fn teacher_probs(&mut self, kind: TeacherKind, probs: &mut [f32]) -> Result<()> {
        if kind == TeacherKind::Lacam {
            crate::lifelong::check_lacam(self.cfg.lifelong, "policy")?;
        }
        match kind {
            TeacherKind::Pibt => self.expert_probs(probs),
            TeacherKind::Lacam => {
                self.per_env_probs(probs, WORK_EXPERT_NS, false, |env, cfg, ps| {
                    env.lacam_probs(cfg.max_steps, ps)
                })
            }
        }
    }

    /// The PIBT shield over every env: p_i in, the shield's one-hot joint move out.
    /// Shares the expert's priorities (use one or the other in an episode).
    pub fn shield_pibt_probs(&mut self, probs: &mut [f32], sample: bool) -> Result<()> {
        self.per_env_probs(probs, WORK_EXPERT_NS, false, |env, cfg, ps| {
            env.shield_pibt_probs(cfg, ps, sample, None)
        })
    }

    /// The LaCAM teacher's budget of each search (the training teacher), for every env.
    pub fn set_teacher_budget(&mut self, budget: Budget) {
        self.set_teacher_budget_scope(budget, false);
    }

    /// The LaCAM teacher's budget of each search, or with `per_episode` of each
    /// episode's searches together (`--policy lacam`: the episode ends unsolved once it
    /// is spent or a search proved the instance unsolvable), for every env.
    pub fn set_teacher_budget_scope(&mut self, budget: Budget, per_episode: bool) {
        for env in &mut self.envs {
            env.teacher.budget = budget;
            env.teacher.per_episode = per_episode;
        }
    }

    /// How the LaCAM teacher searches (`lacam::Options`), for every env. Refiners 0
    /// are one per thread in a world of one env (`dpcn solve`) under a time budget
    /// (`lacam::parallel::refiners`), one otherwise: many envs already keep the threads
    /// busy.
    pub fn set_teacher_options(&mut self, options: Options) {
        let auto = if self.envs.len() == 1 {
            self.threads as u32
        } else {
            1
        };
        for env in &mut self.envs {
            env.teacher.set_options(options);
            env.teacher.auto_refiners = auto;
        }
    }

    /// Every LaCAM plan made since the last call, env by env.
    pub fn take_teacher_log(&mut self) -> Vec<PlanLog> {
        self.envs
            .iter_mut()
            .flat_map(|e| std::mem::take(&mut e.teacher.log))
            .collect()
    }

    /// Execute the joint move of every active env. `rewards` (one per agent) when
    /// given; `dones[e]` is 1 for envs whose episode ended at this step. With
    /// `autoreset`, such envs start their next episode (g + E) at once, or go inactive
    /// when the episode budget is spent.
    pub fn step(
        &mut self,
        rewards: Option<&mut [f32]>,
        dones: &mut [u8],
        autoreset: bool,
    ) -> Result<()> {
        if let Some(r) = rewards.as_deref() {
            self.check_agent_buf("rewards", r.len(), 1)?;
        }
        ensure_len("dones", dones.len(), self.num_envs())?;
        // Up front, so an out-of-order call leaves no env half-stepped.
        for env in &self.envs {
            env.check_intended("step")?;
        }
        let rw = rewards.map(SharedMut::new);
        let d = SharedMut::new(dones);
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(WORK_EXECUTE_NS));
        let (seed, total, stride) = (self.seed, self.total_episodes, self.envs.len() as u64);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            {
                // SAFETY: disjoint per-env ranges.
                let done_slot = unsafe { &mut d.range(env.index, 1)[0] };
                *done_slot = 0;
                if !env.active {
                    return Ok(());
                }
                let (a, n) = (offsets[env.index], env.agents);
                let r = match rw {
                    // SAFETY: disjoint per-env ranges.
                    Some(p) => Some(unsafe { p.range(a, n) }),
                    None => None,
                };
                let done = env.execute(cfg, r)?;
                if done {
                    *done_slot = 1;
                    if autoreset {
                        env.advance(cfg, seed, stride, total)?;
                    }
                }
                Ok(())
            }
        })
    }

    /// One whole timestep in a single parallel pass (the fast path for fixed winner
    /// rules): intentions from `probs`, negotiation with `rule`, execution, auto-reset,
    /// then the next observation. Same results as the separate calls in that order.
    #[allow(clippy::too_many_arguments)]
    pub fn step_fused(
        &mut self,
        probs: &[f32],
        sample: bool,
        rule: WinnerRule,
        rewards: Option<&mut [f32]>,
        dones: &mut [u8],
        obs: &mut [f32],
        vec: &mut [f32],
        autoreset: bool,
    ) -> Result<()> {
        self.step_fused_with(
            probs, sample, rule, rewards, dones, obs, vec, autoreset, true,
        )
    }

    /// `step_fused`, with `observe` false leaving `obs` and `vec` as they were: the
    /// core's own policies read no observations, and over lazy distance fields the
    /// heuristic channels would search around every agent at every timestep.
    #[allow(clippy::too_many_arguments)]
    pub fn step_fused_with(
        &mut self,
        probs: &[f32],
        sample: bool,
        rule: WinnerRule,
        rewards: Option<&mut [f32]>,
        dones: &mut [u8],
        obs: &mut [f32],
        vec: &mut [f32],
        autoreset: bool,
        observe: bool,
    ) -> Result<()> {
        fixed_rule_only(
            rule,
            "PNSE winners come from the network; drive negotiation round by round",
        )?;
        let per = self.obs_len();
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        self.check_agent_buf("obs", obs.len(), per)?;
        self.check_agent_buf("vec", vec.len(), VEC_LEN)?;
        if let Some(r) = rewards.as_deref() {
            self.check_agent_buf("rewards", r.len(), 1)?;
        }
        ensure_len("dones", dones.len(), self.num_envs())?;
        let rw = rewards.map(SharedMut::new);
        let (d, o, v) = (
            SharedMut::new(dones),
            SharedMut::new(obs),
            SharedMut::new(vec),
        );
        let (cfg, offsets) = (&self.cfg, &self.offsets);
        let work =
            self.work(WORK_INTEND_NS + WORK_NEGOTIATE_NS + WORK_EXECUTE_NS + WORK_OBSERVE_NS);
        let (seed, total, stride) = (self.seed, self.total_episodes, self.envs.len() as u64);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            {
                // SAFETY: every buffer range below belongs to this env alone.
                let done_slot = unsafe { &mut d.range(env.index, 1)[0] };
                *done_slot = 0;
                if !env.active {
                    return Ok(());
                }
                let (a, n) = (offsets[env.index], env.agents);
                env.intend(
                    cfg,
                    &probs[a * NUM_ACTIONS..(a + n) * NUM_ACTIONS],
                    sample,
                    a,
                )?;
                env.negotiate(cfg, rule);
                let r = match rw {
                    Some(p) => Some(unsafe { p.range(a, n) }),
                    None => None,
                };
                if env.execute(cfg, r)? {
                    *done_slot = 1;
                    if autoreset {
                        env.advance(cfg, seed, stride, total)?;
                    }
                }
                if env.active && observe {
                    let (os, vs) =
                        unsafe { (o.range(a * per, n * per), v.range(a * VEC_LEN, n * VEC_LEN)) };
                    env.observe(cfg, os, vs);
                }
                Ok(())
            }
        })
    }

    /// Up to `steps` whole timesteps of a built-in policy in every active env, in one
    /// parallel pass: per env and timestep the policy's p_i, intentions, negotiation with
    /// the fixed `rule`, execution, auto-reset, then (with `obs`) the next observation.
    /// Each env goes on by itself (the envs never wait for each other between
    /// timesteps), and the results equal `steps` rounds of the lockstep calls in that
    /// order, since an env's episodes are a function of (seed, episode) alone.
    /// `dones[e]` is the number of episodes env e finished in this call. Returns the
    /// timesteps executed, over all envs.
    pub fn step_builtin_many(
        &mut self,
        policy: BuiltinPolicy,
        rule: WinnerRule,
        sample: bool,
        steps: usize,
        obs: Option<(&mut [f32], &mut [f32])>,
        dones: &mut [u8],
    ) -> Result<u64> {
        fixed_rule_only(
            rule,
            "PNSE winners come from the network; drive negotiation round by round",
        )?;
        if policy == BuiltinPolicy::Lacam {
            crate::lifelong::check_lacam(self.cfg.lifelong, "policy")?;
        }
        let per = self.obs_len();
        if let Some((o, v)) = obs.as_ref() {
            self.check_agent_buf("obs", o.len(), per)?;
            self.check_agent_buf("vec", v.len(), VEC_LEN)?;
        }
        ensure_len("dones", dones.len(), self.num_envs())?;
        let ov = obs.map(|(o, v)| (SharedMut::new(o), SharedMut::new(v)));
        let d = SharedMut::new(dones);
        let (cfg, offsets) = (&self.cfg, &self.offsets);
        let per_step = WORK_GREEDY_NS + WORK_INTEND_NS + WORK_NEGOTIATE_NS + WORK_EXECUTE_NS;
        let work = self.work(per_step + WORK_OBSERVE_NS).saturating_mul(steps);
        let (seed, total, stride) = (self.seed, self.total_episodes, self.envs.len() as u64);
        let executed = std::sync::atomic::AtomicU64::new(0);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            // SAFETY: every buffer range below belongs to this env alone.
            let done_slot = unsafe { &mut d.range(env.index, 1)[0] };
            *done_slot = 0;
            let (a, n) = (offsets[env.index], env.agents);
            let mut t = 0;
            while t < steps && env.active {
                if env.step_builtin(cfg, policy, rule, sample, false)? {
                    *done_slot = done_slot.saturating_add(1);
                    env.advance(cfg, seed, stride, total)?;
                }
                t += 1;
                if let (Some((o, v)), true) = (ov, env.active) {
                    // SAFETY: as above.
                    let (os, vs) =
                        unsafe { (o.range(a * per, n * per), v.range(a * VEC_LEN, n * VEC_LEN)) };
                    env.observe(cfg, os, vs);
                }
            }
            executed.fetch_add(t as u64, Ordering::Relaxed);
            Ok(())
        })?;
        Ok(executed.into_inner())
    }

    /// Seconds all envs together spent loading episodes since `reset` (auto-resets
    /// included): lets a caller time stepping apart from resets, as `rollout` does.
    pub fn reset_seconds(&self) -> f64 {
        self.envs.iter().map(|e| e.reset_seconds_total).sum()
    }

    /// How many finished episodes `take_episodes` would return now (cheap: lets a
    /// caller skip building an empty result on the many steps where none ended).
    pub fn finished_count(&self) -> usize {
        self.envs.iter().map(|e| e.finished.len()).sum()
    }

    /// Finished episodes since the last call, ordered by global episode index.
    pub fn take_episodes(&mut self) -> Vec<EpisodeRecord> {
        let mut out: Vec<EpisodeRecord> = self
            .envs
            .iter_mut()
            .flat_map(|e| e.finished.drain(..))
            .collect();
        out.sort_by_key(|r| r.episode);
        out
    }

    /// Every agent's current proposal in the negotiation (its intention, or what it
    /// re-sampled or was stopped to; 0 before `intend`), as action indices. PNSE reads
    /// these between rounds.
    pub fn intentions(&self, out: &mut [i32]) -> Result<()> {
        self.check_agent_buf("intentions", out.len(), 1)?;
        for env in &self.envs {
            let a = self.offsets[env.index];
            let cur = &env.neg.intention;
            for i in 0..env.agents {
                out[a + i] = cur.get(i).copied().unwrap_or(0) as i32;
            }
        }
        Ok(())
    }

    /// Lifelong MAPF: the goals each env's agents reached at its last executed
    /// timestep (`out[e]`; 0 for one-shot episodes and envs that did not step).
    pub fn goals_reached(&self, out: &mut [u32]) -> Result<()> {
        ensure_len("goals_reached", out.len(), self.num_envs())?;
        for (o, env) in out.iter_mut().zip(&self.envs) {
            *o = env.goals_last_step;
        }
        Ok(())
    }

    /// Positions (row, col) of every agent, flattened.
    pub fn positions(&self, out: &mut [i32]) -> Result<()> {
        self.write_row_cols("positions", out, |st| &st.pos)
    }

    /// Goals (row, col) of every agent, flattened.
    pub fn goal_cells(&self, out: &mut [i32]) -> Result<()> {
        self.write_row_cols("goals", out, |st| &st.goals)
    }

    /// (row, col) of one cell per agent, `cells` picking which from each env's state.
    fn write_row_cols(
        &self,
        name: &str,
        out: &mut [i32],
        cells: impl Fn(&State) -> &[Cell],
    ) -> Result<()> {
        self.check_agent_buf(name, out.len(), 2)?;
        for env in &self.envs {
            let a = self.offsets[env.index];
            for (i, &p) in cells(&env.state).iter().enumerate() {
                let (r, c) = env.state.grid.row_col(p);
                out[(a + i) * 2] = r as i32;
                out[(a + i) * 2 + 1] = c as i32;
            }
        }
        Ok(())
    }

    /// Run `f` on every env in the pool (headless rollouts).
    pub fn par_envs<F>(&mut self, f: F) -> Result<()>
    where
        F: Fn(&mut Env, &WorldConfig) -> Result<()> + Sync,
    {
        let cfg = &self.cfg;
        let envs = &mut self.envs;
        self.pool
            .install(|| envs.par_iter_mut().try_for_each(|env| f(env, cfg)))
    }
}

/// The calls that pick winners themselves take only a fixed rule: PNSE's winners come
/// from the network, between negotiation rounds driven from outside.
fn fixed_rule_only(rule: WinnerRule, msg: &str) -> Result<()> {
    if rule.is_fixed() {
        Ok(())
    } else {
        Err(Error::config("winner", "pnse", msg))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::parse_source;

    fn world(envs: usize, agents: usize, threads: usize) -> World {
        let src = parse_source("random:24x24:0.2", agents).unwrap();
        let cfg = WorldConfig {
            max_steps: 40,
            ..Default::default()
        };
        World::new(cfg, vec![src; envs], threads).unwrap()
    }

    /// Enough agents that `step_fused` and `observe` take the parallel path with two
    /// threads; every buffer and record must equal the one-thread run.
    #[test]
    fn parallel_dispatch_equals_the_calling_thread() {
        let (envs, agents) = (13, 24);
        assert!(envs * agents * WORK_OBSERVE_NS >= par::PAR_MIN_WORK_NS);
        let mut ws = [world(envs, agents, 1), world(envs, agents, 2)];
        let n = envs * agents;
        let per = ws[0].obs_len();
        type Trace = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<u8>);
        let mut out: Vec<Trace> = vec![];
        let mut records = vec![];
        for w in ws.iter_mut() {
            w.reset(3, Some(40)).unwrap();
            let (mut obs, mut vec) = (vec![0.0; n * per], vec![0.0; n * VEC_LEN]);
            let (mut probs, mut rew, mut dones) = (vec![0.0; n * 5], vec![0.0; n], vec![0; envs]);
            let mut trace = (vec![], vec![], vec![], vec![]);
            for _ in 0..120 {
                w.greedy_probs(&mut probs).unwrap();
                w.step_fused(
                    &probs,
                    true,
                    WinnerRule::MaxId,
                    Some(&mut rew),
                    &mut dones,
                    &mut obs,
                    &mut vec,
                    true,
                )
                .unwrap();
                w.observe(&mut obs, &mut vec).unwrap();
                trace.0.extend_from_slice(&obs);
                trace.1.extend_from_slice(&vec);
                trace.2.extend_from_slice(&rew);
                trace.3.extend_from_slice(&dones);
            }
            out.push(trace);
            records.push(w.take_episodes());
        }
        assert!(out[0] == out[1], "buffers differ between 1 and 2 threads");
        assert!(!records[0].is_empty());
        assert_eq!(records[0], records[1]);
    }
}

#[cfg(test)]
mod lazy_tests;
