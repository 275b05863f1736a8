//! The batched world (DESIGN §1, §5): E environments side by side, each with its own
//! map and agent count, driven in lockstep from Python or episode by episode from
//! Rust. Per-agent data lives in flat caller-owned buffers indexed by a global agent
//! id (`offsets[e] + i`); per-env state lives in `Env`. Rayon runs over envs.
//!
//! Episodes: env e runs the global episode indices e, e+E, e+2E, ...; the instance
//! and every random draw of episode g are a function of (seed, g) and the env's
//! instance source alone, so results do not depend on thread count or env order.

use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;

use crate::dist::DistTable;
use crate::error::{ensure_len, Error, Result};
use crate::expert::{one_hot, Pibt};
use crate::grid::{Cell, Grid, NONE, NUM_ACTIONS};
use crate::instance::{Instance, InstanceSource};
use crate::lacam::Budget;
use crate::metrics::EpisodeRecord;
use crate::negotiate::{Mode, Negotiation, Phase, Scene, WinnerRule, DEFAULT_MAX_ROUNDS, MAX_SET};
use crate::obs::{obs_len, write_observations, ObsInput, VEC_LEN};
use crate::policy::{choose_intentions, greedy_probs, DEFAULT_GREEDY_EPS};
use crate::reward::{compute_rewards, BlockScratch, RewardInput};
use crate::rng::{Rng, Stream};
use crate::shield::ProbOrder;
use crate::teacher::{LacamTeacher, PlanLog, TeacherKind};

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
        }
    }
}

impl WorldConfig {
    pub fn validate(&self) -> Result<()> {
        if self.fov == 0 || self.fov.is_multiple_of(2) {
            return Err(Error::config(
                "fov",
                self.fov,
                "the field of view must be odd (1, 3, 5, ...) so the agent sits at its centre",
            ));
        }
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

/// Policies that run inside the core (headless rollouts, baselines, imitation).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinPolicy {
    /// Uniform over the moves that get closer to the goal, plus `greedy_eps` of noise.
    Greedy,
    /// The PIBT expert planner (`expert.rs`).
    Expert,
    /// LaCAM plans, followed through the negotiation (`teacher.rs`).
    Lacam,
}

impl BuiltinPolicy {
    pub fn parse(s: &str) -> Result<BuiltinPolicy> {
        match s {
            "greedy" => Ok(BuiltinPolicy::Greedy),
            "expert" => Ok(BuiltinPolicy::Expert),
            "lacam" => Ok(BuiltinPolicy::Lacam),
            _ => Err(Error::config(
                "policy",
                s,
                "expected greedy, expert or lacam",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            BuiltinPolicy::Greedy => "greedy",
            BuiltinPolicy::Expert => "expert",
            BuiltinPolicy::Lacam => "lacam",
        }
    }
}

/// One environment: an instance being solved and the state of its current episode.
#[derive(Debug, Clone)]
pub struct Env {
    pub index: usize,
    pub source: InstanceSource,
    pub agents: usize,
    pub grid: Arc<Grid>,
    pub starts: Vec<Cell>,
    pub goals: Vec<Cell>,
    /// (row, col) of every goal, for observations.
    pub goal_rc: Vec<(i32, i32)>,
    pub pos: Vec<Cell>,
    /// Cell -> agent standing there, NONE when empty.
    pub occ: Vec<u32>,
    pub dist: DistTable,
    pub last_reward: Vec<f32>,
    pub last_action: Vec<u8>,
    /// Global episode index of the current episode.
    pub episode: u64,
    /// Timestep within the episode.
    pub t: u32,
    /// False once this env has run its share of a fixed episode budget.
    pub active: bool,
    pub policy_rng: Rng,
    pub nego_rng: Rng,
    pub expert_rng: Rng,
    pub expert: Pibt,
    // --- LaCAM teacher (issue 11) ---
    pub teacher: LacamTeacher,
    pub neg: Negotiation,
    /// Running record of the current episode.
    pub record: EpisodeRecord,
    /// Episodes finished since the last `take_episodes`.
    pub finished: Vec<EpisodeRecord>,
    /// Seconds the last reset took.
    pub reset_seconds: f64,
    /// Seconds this env spent stepping and resetting in a headless rollout, and its resets.
    pub rollout_seconds: (f64, f64, u64),
    intentions: Vec<u8>,
    block: BlockScratch,
    // Env-owned buffers for the headless rollout (the Python path brings its own).
    own_obs: Vec<f32>,
    own_vec: Vec<f32>,
    own_probs: Vec<f32>,
}

impl Env {
    fn new(index: usize, source: InstanceSource) -> Env {
        let agents = source.agents();
        Env {
            index,
            source,
            agents,
            grid: Arc::new(Grid {
                height: 1,
                width: 1,
                blocked: vec![false],
            }),
            starts: vec![],
            goals: vec![],
            goal_rc: vec![],
            pos: vec![],
            occ: vec![],
            dist: DistTable::default(),
            last_reward: vec![0.0; agents],
            last_action: vec![0; agents],
            episode: 0,
            t: 0,
            active: false,
            policy_rng: Rng::from_keys(&[0]),
            nego_rng: Rng::from_keys(&[0]),
            expert_rng: Rng::from_keys(&[0]),
            expert: Pibt::default(),
            teacher: LacamTeacher::default(),
            neg: Negotiation::default(),
            record: EpisodeRecord::default(),
            finished: vec![],
            reset_seconds: 0.0,
            rollout_seconds: (0.0, 0.0, 0),
            intentions: vec![0; agents],
            block: BlockScratch::default(),
            own_obs: vec![],
            own_vec: vec![],
            own_probs: vec![0.0; agents * NUM_ACTIONS],
        }
    }

    /// Start global episode `episode`: build its instance, distance fields, streams.
    pub fn load(&mut self, cfg: &WorldConfig, seed: u64, episode: u64) -> Result<()> {
        let t0 = Instant::now();
        let inst = self.source.instance(seed, episode)?;
        if inst.agents() != self.agents {
            return Err(Error::config(
                "agents",
                inst.agents(),
                format!(
                    "env {} was built for {} agents; every instance of one env must have the same agent count",
                    self.index, self.agents
                ),
            ));
        }
        self.load_instance(cfg, inst, seed, episode);
        self.reset_seconds = t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn load_instance(&mut self, cfg: &WorldConfig, inst: Instance, seed: u64, episode: u64) {
        self.grid = inst.grid;
        self.starts = inst.starts;
        self.goals = inst.goals;
        let grid = &self.grid;
        self.goal_rc.clear();
        self.goal_rc.extend(self.goals.iter().map(|&c| {
            let (r, c) = grid.row_col(c);
            (r as i32, c as i32)
        }));
        self.pos.clear();
        self.pos.extend_from_slice(&self.starts);
        self.occ.clear();
        self.occ.resize(self.grid.cells(), NONE);
        for (i, &p) in self.pos.iter().enumerate() {
            self.occ[p as usize] = i as u32;
        }
        self.dist.rebuild(&self.grid, &self.goals);
        self.last_reward.fill(0.0);
        self.last_action.fill(0);
        self.episode = episode;
        self.t = 0;
        self.active = true;
        self.policy_rng = Rng::stream(seed, episode, Stream::Policy);
        self.nego_rng = Rng::stream(seed, episode, Stream::Negotiation);
        self.expert_rng = Rng::stream(seed, episode, Stream::Expert);
        self.expert.reset(&self.dist, &self.pos);
        self.teacher
            .reset(Rng::stream(seed, episode, Stream::Teacher).next_u64());
        self.neg.mode = cfg.mode;
        self.neg.max_rounds = cfg.max_rounds;
        self.neg.phase = Phase::Idle;
        self.record = EpisodeRecord {
            env: self.index as u32,
            episode,
            agents: self.agents as u32,
            ..Default::default()
        };
    }

    pub fn scene(&self, cfg: &WorldConfig) -> Scene<'_> {
        Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        }
    }

    pub fn observe(&self, cfg: &WorldConfig, obs: &mut [f32], vec: &mut [f32]) {
        let inp = ObsInput {
            grid: &self.grid,
            pos: &self.pos,
            goals: &self.goals,
            goal_rc: &self.goal_rc,
            occ: &self.occ,
            dist: &self.dist,
            last_reward: &self.last_reward,
            last_action: &self.last_action,
            fov: cfg.fov,
        };
        write_observations(&inp, obs, vec);
    }

    pub fn greedy_probs(&self, eps: f32, out: &mut [f32]) {
        greedy_probs(&self.pos, &self.goals, &self.dist, eps, out);
    }

    /// The PIBT expert's joint move as one-hot p_i (5 floats per agent). Call once per
    /// timestep: it advances the expert's priorities.
    pub fn expert_probs(&mut self, out: &mut [f32]) {
        let mut act = std::mem::take(&mut self.intentions);
        self.expert.plan(
            &self.grid,
            &self.pos,
            &self.goals,
            &self.occ,
            &self.dist,
            &mut self.expert_rng,
            &mut act,
        );
        one_hot(&act, out);
        self.intentions = act;
    }

    /// The LaCAM teacher's next joint move as one-hot p_i (`teacher.rs`).
    pub fn lacam_probs(&mut self, out: &mut [f32]) {
        let mut act = std::mem::take(&mut self.intentions);
        let ids = (self.index as u32, self.episode, self.t);
        self.teacher.actions(
            &self.grid,
            &self.dist,
            &self.pos,
            &self.goals,
            &self.occ,
            ids,
            &mut act,
        );
        one_hot(&act, out);
        self.intentions = act;
    }

    /// The PIBT shield (issue 15): `probs` holds the policy's p_i on entry and the
    /// shield's collision-free joint move as one-hot p_i on return (`shield.rs`).
    pub fn shield_pibt_probs(&mut self, probs: &mut [f32], sample: bool) {
        let mut act = std::mem::take(&mut self.intentions);
        let mut order = ProbOrder {
            grid: &self.grid,
            dist: &self.dist,
            probs,
            rng: sample.then_some(&mut self.expert_rng),
        };
        self.expert.plan_with(
            &self.grid,
            &self.pos,
            &self.goals,
            &self.occ,
            &self.dist,
            &mut order,
            &mut act,
        );
        one_hot(&act, probs);
        self.intentions = act;
    }

    /// Choose intentions from p_i and start negotiation. `first_agent` is this env's
    /// offset on the global agent axis (for error messages).
    pub fn intend(
        &mut self,
        cfg: &WorldConfig,
        probs: &[f32],
        sample: bool,
        first_agent: usize,
    ) -> Result<()> {
        choose_intentions(
            probs,
            sample,
            &mut self.policy_rng,
            first_agent,
            &mut self.intentions,
        )?;
        let scene = Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        };
        self.neg
            .begin(&scene, &self.intentions, probs, &mut self.nego_rng);
        Ok(())
    }

    pub fn next_decisions(&mut self, cfg: &WorldConfig) -> usize {
        let scene = Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        };
        self.neg.next_decisions(&scene, &mut self.nego_rng)
    }

    pub fn apply_winners(&mut self, cfg: &WorldConfig, winners: &[u8]) -> Result<()> {
        let scene = Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        };
        self.neg.apply_winners(winners, &scene, &mut self.nego_rng)
    }

    pub fn builtin_winners(&mut self, cfg: &WorldConfig, rule: WinnerRule, out: &mut [u8]) {
        let scene = Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        };
        self.neg
            .builtin_winners(rule, &scene, &mut self.nego_rng, out);
    }

    /// The whole negotiation with a fixed rule.
    pub fn negotiate(&mut self, cfg: &WorldConfig, rule: WinnerRule) {
        let scene = Scene {
            grid: &self.grid,
            pos: &self.pos,
            occ: &self.occ,
            goals: &self.goals,
            fov: cfg.fov,
        };
        self.neg.run(rule, &scene, &mut self.nego_rng);
    }

    /// Execute the negotiated joint move; write rewards when asked. Returns true when
    /// the episode ended (solved, or the step limit reached).
    pub fn execute(&mut self, cfg: &WorldConfig, rewards: Option<&mut [f32]>) -> Result<bool> {
        if self.neg.phase != Phase::Done && self.next_decisions(cfg) > 0 {
            return Err(Error::value(
                "env",
                self.index,
                "negotiation is unfinished: conflict sets still wait for winners",
            ));
        }
        let target = &self.neg.target;
        let executed = &self.neg.intention;
        // Count executed collisions rather than assume none: this is the invariant check.
        let mut collisions = 0u64;
        let mut moves = 0u64;
        for i in 0..self.agents {
            let c = target[i];
            if c == self.pos[i] {
                continue;
            }
            moves += 1;
            if !self.grid.is_free(c) {
                collisions += 1;
            }
            let j = self.occ[c as usize];
            if j != NONE && j as usize > i && target[j as usize] == self.pos[i] {
                collisions += 1;
            }
        }
        for i in 0..self.agents {
            if target[i] != self.pos[i] && self.occ[self.pos[i] as usize] == i as u32 {
                self.occ[self.pos[i] as usize] = NONE;
            }
        }
        for i in 0..self.agents {
            let c = target[i];
            if c != self.pos[i] {
                if self.occ[c as usize] != NONE {
                    collisions += 1;
                }
                self.occ[c as usize] = i as u32;
            }
        }
        debug_assert_eq!(collisions, 0, "executed collision in env {}", self.index);
        self.pos.copy_from_slice(target);
        self.last_action.copy_from_slice(executed);
        self.t += 1;
        let inp = RewardInput {
            grid: &self.grid,
            pos: &self.pos,
            goals: &self.goals,
            occ: &self.occ,
            dist: &self.dist,
            original: &self.neg.original,
            executed,
            fov: cfg.fov,
            blocking: false,
        };
        // v_i carries the Table A1 reward without the block term, so observations are
        // the same whether or not a trainer asked for (blocking) rewards.
        compute_rewards(&inp, &mut self.block, &mut self.last_reward);
        if let Some(out) = rewards {
            if cfg.blocking {
                let inp = RewardInput {
                    blocking: true,
                    ..inp
                };
                compute_rewards(&inp, &mut self.block, out);
            } else {
                out.copy_from_slice(&self.last_reward);
            }
            self.record.reward += out.iter().map(|&r| r as f64).sum::<f64>();
        }
        self.record.moves += moves;
        self.record.collisions += collisions;
        self.record.add_report(&self.neg.report);
        self.neg.phase = Phase::Idle;
        let solved = self.pos == self.goals;
        let done = solved || self.t >= cfg.max_steps;
        if done {
            self.record.solved = solved;
            self.record.steps = self.t;
            self.finished.push(self.record);
        }
        Ok(done)
    }

    /// One whole timestep inside Rust: observe (optionally), greedy policy, fixed-rule
    /// negotiation, execution.
    pub fn step_builtin(
        &mut self,
        cfg: &WorldConfig,
        policy: BuiltinPolicy,
        rule: WinnerRule,
        sample: bool,
        observe: bool,
    ) -> Result<bool> {
        if observe {
            let per = obs_len(cfg.fov);
            let mut o = std::mem::take(&mut self.own_obs);
            let mut v = std::mem::take(&mut self.own_vec);
            o.resize(self.agents * per, 0.0);
            v.resize(self.agents * VEC_LEN, 0.0);
            self.observe(cfg, &mut o, &mut v);
            self.own_obs = o;
            self.own_vec = v;
        }
        let mut p = std::mem::take(&mut self.own_probs);
        match policy {
            BuiltinPolicy::Greedy => self.greedy_probs(cfg.greedy_eps, &mut p),
            BuiltinPolicy::Expert => self.expert_probs(&mut p),
            BuiltinPolicy::Lacam => self.lacam_probs(&mut p),
        }
        let r = self.intend(cfg, &p, sample, 0);
        self.own_probs = p;
        r?;
        self.negotiate(cfg, rule);
        self.execute(cfg, None)
    }

    /// The current instance (for export to .map/.scen).
    pub fn instance(&self) -> Instance {
        Instance {
            grid: self.grid.clone(),
            starts: self.starts.clone(),
            goals: self.goals.clone(),
        }
    }

    /// The observation built last by `step_builtin` (headless rollouts and tests).
    pub fn own_observation(&self) -> (&[f32], &[f32]) {
        (&self.own_obs, &self.own_vec)
    }
}

/// Hands disjoint per-env ranges of one buffer to rayon tasks.
struct SharedMut<T> {
    ptr: *mut T,
    len: usize,
}
// Manual impls: the derives would require `T: Copy`.
impl<T> Clone for SharedMut<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedMut<T> {}
unsafe impl<T: Send> Send for SharedMut<T> {}
unsafe impl<T: Send> Sync for SharedMut<T> {}

impl<T> SharedMut<T> {
    fn new(buf: &mut [T]) -> Self {
        SharedMut {
            ptr: buf.as_mut_ptr(),
            len: buf.len(),
        }
    }

    /// SAFETY: callers hand each task a range no other task touches.
    unsafe fn range<'a>(self, start: usize, len: usize) -> &'a mut [T] {
        assert!(start + len <= self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(start), len)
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
/// Below this much estimated work a call runs on the calling thread alone: waking pool
/// workers (a futex wake, then the worker must get scheduled) costs microseconds.
const PAR_MIN_WORK_NS: usize = 6_000;

/// One parallel call: chunks of envs claimed from a counter by the caller and helpers.
struct Claim {
    next: AtomicUsize,
    done: AtomicUsize,
    chunks: usize,
    /// The call's per-chunk body; its lifetime is erased, see `for_each_env`.
    body: *const (dyn Fn(usize) + Sync + 'static),
}

// SAFETY: `body` is only called for claimed chunks (index < chunks), all of which finish
// before `for_each_env` returns (it waits for `done == chunks`); the closure it points to
// is `Sync`. A helper that starts late claims an index >= chunks and touches only the
// counters, which the `Arc` keeps alive.
unsafe impl Send for Claim {}
unsafe impl Sync for Claim {}

impl Claim {
    fn work(&self) {
        loop {
            let k = self.next.fetch_add(1, Ordering::Relaxed);
            if k >= self.chunks {
                return;
            }
            // SAFETY: see the impl Send above; the body catches panics, so `done` is
            // always counted.
            unsafe { (*self.body)(k) };
            self.done.fetch_add(1, Ordering::Release);
        }
    }
}

/// Run `f` on every env. Small calls (estimated `work_ns` below `PAR_MIN_WORK_NS`, one
/// thread, one env) run on the calling thread alone. Otherwise the calling thread works
/// through the envs itself while up to `threads - 1` pool workers join in, each claiming
/// the next chunk of envs from a shared counter; the caller never waits for a worker that
/// has not started yet (it would find nothing left and leave), only for chunks already
/// claimed. Each env's work reads and writes that env (and its own buffer ranges) alone,
/// so results do not depend on who ran which env. Errors: the one of the lowest env
/// index; a panic in any env is re-raised on the caller once every claimed chunk is done.
fn for_each_env<F>(
    pool: &rayon::ThreadPool,
    threads: usize,
    envs: &mut [Env],
    work_ns: usize,
    f: F,
) -> Result<()>
where
    F: Fn(&mut Env) -> Result<()> + Sync,
{
    let n = envs.len();
    if threads <= 1 || n < 2 || work_ns < PAR_MIN_WORK_NS {
        return envs.iter_mut().try_for_each(f);
    }
    let chunk = (n / (threads * 8)).max(1);
    let chunks = n.div_ceil(chunk);
    let base = SharedMut::new(envs);
    let error: Mutex<Option<(usize, Error)>> = Mutex::new(None);
    let panic: Mutex<Option<Box<dyn Any + Send>>> = Mutex::new(None);
    let body = |k: usize| {
        let start = k * chunk;
        let len = chunk.min(n - start);
        // SAFETY: chunk k is claimed by exactly one thread.
        let part = unsafe { base.range(start, len) };
        for (j, env) in part.iter_mut().enumerate() {
            match catch_unwind(AssertUnwindSafe(|| f(env))) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    let mut slot = error.lock().unwrap_or_else(|p| p.into_inner());
                    if slot.as_ref().is_none_or(|(i, _)| start + j < *i) {
                        *slot = Some((start + j, e));
                    }
                }
                Err(p) => {
                    let mut slot = panic.lock().unwrap_or_else(|p| p.into_inner());
                    slot.get_or_insert(p);
                }
            }
        }
    };
    let body_ref: &(dyn Fn(usize) + Sync) = &body;
    // SAFETY: lifetime erasure only; `Claim::work` calls it for claimed chunks alone, and
    // this function returns only after all of them are done (the wait below).
    let body_ptr: *const (dyn Fn(usize) + Sync + 'static) =
        unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), _>(body_ref) };
    let claim = Arc::new(Claim {
        next: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        chunks,
        body: body_ptr,
    });
    for _ in 1..threads.min(chunks) {
        let c = Arc::clone(&claim);
        pool.spawn(move || c.work());
    }
    claim.work();
    let mut spins = 0u32;
    while claim.done.load(Ordering::Acquire) < chunks {
        if spins < 1 << 12 {
            std::hint::spin_loop();
            spins += 1;
        } else {
            std::thread::yield_now();
        }
    }
    if let Some(p) = panic.into_inner().unwrap_or_else(|p| p.into_inner()) {
        resume_unwind(p);
    }
    match error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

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
        if sources.is_empty() {
            return Err(Error::config("envs", 0, "a world needs at least one env"));
        }
        for s in &sources {
            s.validate()?;
        }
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
        self.seed = seed;
        self.total_episodes = total_episodes;
        let cfg = &self.cfg;
        let work = self.num_agents() * WORK_RESET_NS;
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            env.finished.clear();
            let g = env.index as u64;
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

    /// Greedy p_i of every agent (5 floats each).
    pub fn greedy_probs(&mut self, probs: &mut [f32]) -> Result<()> {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let p = SharedMut::new(probs);
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(WORK_GREEDY_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            let (a, n) = (offsets[env.index], env.agents);
            // SAFETY: disjoint per-env ranges.
            let ps = unsafe { p.range(a * NUM_ACTIONS, n * NUM_ACTIONS) };
            env.greedy_probs(cfg.greedy_eps, ps);
            Ok(())
        })
    }

    /// The PIBT expert's joint move for every agent, as one-hot p_i.
    pub fn expert_probs(&mut self, probs: &mut [f32]) -> Result<()> {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let p = SharedMut::new(probs);
        let (offsets, work) = (&self.offsets, self.work(WORK_EXPERT_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                let (a, n) = (offsets[env.index], env.agents);
                // SAFETY: disjoint per-env ranges.
                let ps = unsafe { p.range(a * NUM_ACTIONS, n * NUM_ACTIONS) };
                env.expert_probs(ps);
            }
            Ok(())
        })
    }

    /// A teacher's joint move for every agent, as one-hot p_i: `pibt` (the expert, as
    /// `expert_probs`) or `lacam` (a cached LaCAM plan, `teacher.rs`).
    pub fn teacher_probs(&mut self, kind: TeacherKind, probs: &mut [f32]) -> Result<()> {
        if kind == TeacherKind::Pibt {
            return self.expert_probs(probs);
        }
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let p = SharedMut::new(probs);
        let (offsets, work) = (&self.offsets, self.work(WORK_EXPERT_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                let (a, n) = (offsets[env.index], env.agents);
                // SAFETY: disjoint per-env ranges.
                let ps = unsafe { p.range(a * NUM_ACTIONS, n * NUM_ACTIONS) };
                env.lacam_probs(ps);
            }
            Ok(())
        })
    }

    /// The PIBT shield over every env: p_i in, the shield's one-hot joint move out.
    /// Shares the expert's priorities (use one or the other in an episode).
    pub fn shield_pibt_probs(&mut self, probs: &mut [f32], sample: bool) -> Result<()> {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let p = SharedMut::new(probs);
        let (offsets, work) = (&self.offsets, self.work(WORK_EXPERT_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                let (a, n) = (offsets[env.index], env.agents);
                // SAFETY: disjoint per-env ranges.
                let ps = unsafe { p.range(a * NUM_ACTIONS, n * NUM_ACTIONS) };
                env.shield_pibt_probs(ps, sample);
            }
            Ok(())
        })
    }

    /// The LaCAM teacher's per-call budget, for every env.
    pub fn set_teacher_budget(&mut self, budget: Budget) {
        for env in &mut self.envs {
            env.teacher.budget = budget;
        }
    }

    /// Every LaCAM plan made since the last call, env by env.
    pub fn take_teacher_log(&mut self) -> Vec<PlanLog> {
        self.envs
            .iter_mut()
            .flat_map(|e| std::mem::take(&mut e.teacher.log))
            .collect()
    }

    /// Choose intentions from p_i (sampled or argmax) and begin negotiation.
    pub fn intend(&mut self, probs: &[f32], sample: bool) -> Result<()> {
        self.check_agent_buf("probs", probs.len(), NUM_ACTIONS)?;
        let (cfg, offsets, work) = (&self.cfg, &self.offsets, self.work(WORK_INTEND_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if !env.active {
                return Ok(());
            }
            let (a, n) = (offsets[env.index], env.agents);
            env.intend(
                cfg,
                &probs[a * NUM_ACTIONS..(a + n) * NUM_ACTIONS],
                sample,
                a,
            )
        })
    }

    /// Advance every env's negotiation to its next decision round and write the
    /// decision sets, flattened over envs: `env[k]`, `members[k*5..k*5+5]` (global agent
    /// ids ascending, -1 padding), `kind[k]` (0 vertex, 1 edge), `cell[k]` (flat cell).
    /// Buffers hold at least `num_agents()` sets. Returns the number of sets; 0 means
    /// negotiation is over in every env.
    pub fn conflict_sets(
        &mut self,
        env_out: &mut [i32],
        members_out: &mut [i32],
        kind_out: &mut [i32],
        cell_out: &mut [i32],
    ) -> Result<usize> {
        let cap = self.num_agents();
        ensure_len("set_env", env_out.len(), cap)?;
        ensure_len("set_members", members_out.len(), cap * MAX_SET)?;
        ensure_len("set_kind", kind_out.len(), cap)?;
        ensure_len("set_cell", cell_out.len(), cap)?;
        let (cfg, work) = (&self.cfg, self.work(WORK_NEGOTIATE_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active && env.neg.phase == Phase::Idle {
                env.next_decisions(cfg);
            }
            Ok(())
        })?;
        self.set_offsets[0] = 0;
        for (e, env) in self.envs.iter().enumerate() {
            let k = if env.active && env.neg.phase == Phase::Pending {
                env.neg.decisions.len()
            } else {
                0
            };
            self.set_offsets[e + 1] = self.set_offsets[e] + k;
        }
        let total = *self.set_offsets.last().unwrap();
        if total > cap {
            // Each agent sits in at most one vertex and one edge set, and every set has
            // two or more members, so this cannot happen; fail loudly if it does.
            return Err(Error::Shape {
                name: "set_env".into(),
                expected: total,
                actual: cap,
            });
        }
        for env in &self.envs {
            let base = self.set_offsets[env.index];
            if self.set_offsets[env.index + 1] == base {
                continue;
            }
            let off = self.offsets[env.index];
            for (k, &d) in env.neg.decisions.iter().enumerate() {
                let s = &env.neg.sets[d as usize];
                let row = base + k;
                env_out[row] = env.index as i32;
                kind_out[row] = s.kind as i32;
                cell_out[row] = s.cell as i32;
                for m in 0..MAX_SET {
                    members_out[row * MAX_SET + m] = if m < s.len as usize {
                        (off + s.members[m] as usize) as i32
                    } else {
                        -1
                    };
                }
            }
        }
        Ok(total)
    }

    /// Winners of the pending decision sets by a fixed rule, as member indices.
    pub fn builtin_winners(&mut self, rule: WinnerRule, out: &mut [i32]) -> Result<()> {
        if rule == WinnerRule::Pnse {
            return Err(Error::config(
                "winner",
                "pnse",
                "PNSE winners come from the network; use a fixed rule here",
            ));
        }
        let total = *self.set_offsets.last().unwrap();
        ensure_len("winners", out.len(), total)?;
        let w = SharedMut::new(out);
        let (cfg, so, work) = (&self.cfg, &self.set_offsets, total * WORK_WINNER_NS);
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            let (a, n) = (so[env.index], so[env.index + 1] - so[env.index]);
            if n == 0 {
                return Ok(());
            }
            let mut tmp = [0u8; 64];
            let mut big = Vec::new();
            let buf: &mut [u8] = if n <= tmp.len() {
                &mut tmp[..n]
            } else {
                big.resize(n, 0);
                &mut big
            };
            env.builtin_winners(cfg, rule, buf);
            // SAFETY: disjoint per-env ranges of the winners buffer.
            let ws = unsafe { w.range(a, n) };
            for (o, &b) in ws.iter_mut().zip(buf.iter()) {
                *o = b as i32;
            }
            Ok(())
        })
    }

    /// Apply winners (member indices, one per set handed out by `conflict_sets`).
    pub fn resolve(&mut self, winners: &[i32]) -> Result<()> {
        let total = *self.set_offsets.last().unwrap();
        ensure_len("winners", winners.len(), total)?;
        for (k, &w) in winners.iter().enumerate() {
            if !(0..MAX_SET as i32).contains(&w) {
                return Err(Error::value(
                    "winners",
                    k,
                    format!("winner index {w} is not a member index (0..5)"),
                ));
            }
        }
        // Check member counts up front so an error leaves no env half-resolved.
        for env in &self.envs {
            let (a, b) = (self.set_offsets[env.index], self.set_offsets[env.index + 1]);
            for (k, &d) in env.neg.decisions.iter().enumerate().take(b - a) {
                let len = env.neg.sets[d as usize].len as i32;
                if winners[a + k] >= len {
                    return Err(Error::value(
                        "winners",
                        a + k,
                        format!(
                            "winner index {} but conflict set {} has {len} members",
                            winners[a + k],
                            a + k
                        ),
                    ));
                }
            }
        }
        let (cfg, so, work) = (&self.cfg, &self.set_offsets, total * WORK_WINNER_NS);
        let r = for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            let (a, b) = (so[env.index], so[env.index + 1]);
            if a == b {
                return Ok(());
            }
            let mut tmp = [0u8; 64];
            let mut big = Vec::new();
            let buf: &mut [u8] = if b - a <= tmp.len() {
                &mut tmp[..b - a]
            } else {
                big.resize(b - a, 0);
                &mut big
            };
            for (o, &w) in buf.iter_mut().zip(&winners[a..b]) {
                *o = w as u8;
            }
            env.apply_winners(cfg, buf)
        });
        self.set_offsets.fill(0);
        r
    }

    /// Run the whole negotiation with a fixed rule in every env.
    pub fn negotiate(&mut self, rule: WinnerRule) -> Result<()> {
        if rule == WinnerRule::Pnse {
            return Err(Error::config(
                "winner",
                "pnse",
                "PNSE winners come from the network; drive negotiation round by round",
            ));
        }
        let (cfg, work) = (&self.cfg, self.work(WORK_NEGOTIATE_NS));
        for_each_env(&self.pool, self.threads, &mut self.envs, work, |env| {
            if env.active {
                env.negotiate(cfg, rule);
            }
            Ok(())
        })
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
                        advance(env, cfg, seed, stride, total)?;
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
        if rule == WinnerRule::Pnse {
            return Err(Error::config(
                "winner",
                "pnse",
                "PNSE winners come from the network; drive negotiation round by round",
            ));
        }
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
                        advance(env, cfg, seed, stride, total)?;
                    }
                }
                if env.active {
                    let (os, vs) =
                        unsafe { (o.range(a * per, n * per), v.range(a * VEC_LEN, n * VEC_LEN)) };
                    env.observe(cfg, os, vs);
                }
                Ok(())
            }
        })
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

    /// Positions (row, col) of every agent, flattened.
    pub fn positions(&self, out: &mut [i32]) -> Result<()> {
        self.check_agent_buf("positions", out.len(), 2)?;
        for env in &self.envs {
            let a = self.offsets[env.index];
            for (i, &p) in env.pos.iter().enumerate() {
                let (r, c) = env.grid.row_col(p);
                out[(a + i) * 2] = r as i32;
                out[(a + i) * 2 + 1] = c as i32;
            }
        }
        Ok(())
    }

    /// Goals (row, col) of every agent, flattened.
    pub fn goal_cells(&self, out: &mut [i32]) -> Result<()> {
        self.check_agent_buf("goals", out.len(), 2)?;
        for env in &self.envs {
            let a = self.offsets[env.index];
            for (i, &p) in env.goals.iter().enumerate() {
                let (r, c) = env.grid.row_col(p);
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

/// Move a finished env on to its next global episode, or deactivate it.
pub fn advance(
    env: &mut Env,
    cfg: &WorldConfig,
    seed: u64,
    stride: u64,
    total: Option<u64>,
) -> Result<()> {
    let next = env.episode + stride;
    if total.is_some_and(|t| next >= t) {
        env.active = false;
        Ok(())
    } else {
        env.load(cfg, seed, next)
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
        assert!(envs * agents * WORK_OBSERVE_NS >= PAR_MIN_WORK_NS);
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

    #[test]
    fn parallel_dispatch_reports_the_lowest_env_error_and_panics() {
        let mut w = world(16, 2, 2);
        w.reset(0, None).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let big = PAR_MIN_WORK_NS;
        for _ in 0..20 {
            let r = for_each_env(&pool, 2, &mut w.envs, big, |env| {
                if env.index % 5 == 3 {
                    Err(Error::value("env", env.index, "failing on purpose"))
                } else {
                    Ok(())
                }
            });
            assert!(r.unwrap_err().to_string().contains("[3]"));
            let seen = AtomicUsize::new(0);
            for_each_env(&pool, 2, &mut w.envs, big, |_| {
                seen.fetch_add(1, Ordering::Relaxed);
                Ok(())
            })
            .unwrap();
            assert_eq!(seen.into_inner(), 16);
            let p = catch_unwind(AssertUnwindSafe(|| {
                for_each_env(&pool, 2, &mut w.envs, big, |env| {
                    assert!(env.index != 9, "boom");
                    Ok(())
                })
            }));
            assert!(p.is_err());
        }
    }
}
