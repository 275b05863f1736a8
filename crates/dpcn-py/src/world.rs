//! The batched world (mirrors `dpcn_core::world`). Every method checks its buffers,
//! releases the GIL, calls the core and maps the error; no logic lives here.
//!
//! Shapes: A = num_agents (all envs together), E = num_envs, F = fov, V = VEC_LEN,
//! n = the set count returned by the last `conflict_sets`.

use dpcn_core::grid::NUM_ACTIONS;
use dpcn_core::metrics::{Column, EpisodeRecord};
use dpcn_core::negotiate::{Mode, WinnerRule, MAX_SET};
use dpcn_core::obs::{Guidance, OBS_CHANNELS, VEC_LEN};
use dpcn_core::world::{BuiltinPolicy, Env, World, WorldConfig};
use dpcn_core::Error;
use numpy::{IntoPyArray, PyArray1};
use pyo3::exceptions::PyIndexError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::buffers::Buffers;
use crate::error::{run, to_py};
use crate::instance::{distances_array, PyInstance, PySource};

fn rule(py: Python<'_>, name: &str) -> PyResult<WinnerRule> {
    WinnerRule::parse(name).map_err(|e| to_py(py, e))
}

/// Many envs stepped in lockstep; buffers are caller-owned numpy arrays.
#[pyclass(name = "World", module = "dpcn._core")]
pub struct PyWorld {
    pub(crate) inner: World,
}

impl PyWorld {
    fn a(&self) -> usize {
        self.inner.num_agents()
    }

    fn e(&self) -> usize {
        self.inner.num_envs()
    }

    /// Env `env`, or IndexError naming the world's env count.
    fn env_at(&self, env: usize) -> PyResult<&Env> {
        self.inner.envs.get(env).ok_or_else(|| {
            PyIndexError::new_err(format!(
                "env {env} out of range: the world has {} envs",
                self.e()
            ))
        })
    }

    fn obs_dims(&self) -> [usize; 4] {
        let f = self.inner.cfg.fov;
        [self.a(), OBS_CHANNELS, f, f]
    }

    /// Sets handed out by the last `conflict_sets` (0 once resolved).
    fn pending_sets(&self) -> usize {
        self.inner.set_offsets.last().copied().unwrap_or(0)
    }
}

#[pymethods]
impl PyWorld {
    #[new]
    #[pyo3(signature = (sources, fov=3, max_steps=256, mode="test", max_rounds=16,
                        greedy_eps=0.05, blocking=false, threads=0, lifelong=false,
                        guidance="distance", dist_memory=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        sources: Vec<PySource>,
        fov: usize,
        max_steps: u32,
        mode: &str,
        max_rounds: u32,
        greedy_eps: f32,
        blocking: bool,
        threads: usize,
        lifelong: bool,
        guidance: &str,
        dist_memory: Option<usize>,
    ) -> PyResult<Self> {
        let mode = Mode::parse(mode).map_err(|e| to_py(py, e))?;
        let guidance = Guidance::parse(guidance).map_err(|e| to_py(py, e))?;
        let cfg = WorldConfig {
            fov,
            max_steps,
            mode,
            max_rounds,
            greedy_eps,
            blocking,
            lifelong,
            guidance,
            dist_memory: dist_memory.unwrap_or(dpcn_core::limits::DEFAULT_DIST_MEMORY),
        };
        let sources = sources.into_iter().map(|s| s.inner).collect();
        let inner = run(py, || World::new(cfg, sources, threads))?;
        Ok(PyWorld { inner })
    }

    #[pyo3(signature = (seed, episodes=None, first=0))]
    fn reset(
        &mut self,
        py: Python<'_>,
        seed: u64,
        episodes: Option<u64>,
        first: u64,
    ) -> PyResult<()> {
        let w = &mut self.inner;
        run(py, || w.reset_from(seed, first, episodes))
    }

    fn observe(
        &mut self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        vec: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let mut b = Buffers::new();
        let obs = b.output::<f32>(obs, "obs", &self.obs_dims())?;
        let vec = b.output::<f32>(vec, "vec", &[self.a(), VEC_LEN])?;
        let w = &mut self.inner;
        run(py, || w.observe(obs, vec))
    }

    fn greedy_probs(&mut self, py: Python<'_>, probs: &Bound<'_, PyAny>) -> PyResult<()> {
        let probs = Buffers::new().output::<f32>(probs, "probs", &[self.a(), NUM_ACTIONS])?;
        let w = &mut self.inner;
        run(py, || w.greedy_probs(probs))
    }

    fn expert_probs(&mut self, py: Python<'_>, probs: &Bound<'_, PyAny>) -> PyResult<()> {
        let probs = Buffers::new().output::<f32>(probs, "probs", &[self.a(), NUM_ACTIONS])?;
        let w = &mut self.inner;
        run(py, || w.expert_probs(probs))
    }

    // --- teachers (PIBT, LaCAM) ---
    fn teacher_probs(
        &mut self,
        py: Python<'_>,
        kind: &str,
        probs: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let kind = dpcn_core::teacher::TeacherKind::parse(kind).map_err(|e| to_py(py, e))?;
        let probs = Buffers::new().output::<f32>(probs, "probs", &[self.a(), NUM_ACTIONS])?;
        let w = &mut self.inner;
        run(py, || w.teacher_probs(kind, probs))
    }

    #[pyo3(signature = (max_nodes, max_seconds, per_episode=false))]
    fn set_teacher_budget(
        &mut self,
        py: Python<'_>,
        max_nodes: usize,
        max_seconds: f64,
        per_episode: bool,
    ) -> PyResult<()> {
        let budget = dpcn_core::lacam::Budget {
            max_nodes,
            max_seconds,
        };
        budget.check().map_err(|e| to_py(py, e))?;
        self.inner.set_teacher_budget_scope(budget, per_episode);
        Ok(())
    }

    /// The LaCAM budget and options of `spec` for the evaluation planner `--policy
    /// lacam`: one budget for each episode, re-plans included.
    fn set_lacam(&mut self, spec: &crate::planner::PyPlannerSpec) {
        self.inner.set_teacher_budget_scope(spec.inner.lacam, true);
        self.inner.set_teacher_options(spec.inner.lacam_options);
    }

    /// `pibt_runs`, `refiners` None: the core's defaults (`lacam::Options::DEFAULT`).
    #[pyo3(signature = (swap=true, refine=false, scatter=true, pibt_runs=None, iterative_refinement=true, refiners=None))]
    #[allow(clippy::too_many_arguments)]
    fn set_teacher_options(
        &mut self,
        py: Python<'_>,
        swap: bool,
        refine: bool,
        scatter: bool,
        pibt_runs: Option<u32>,
        iterative_refinement: bool,
        refiners: Option<u32>,
    ) -> PyResult<()> {
        let options = dpcn_core::lacam::Options {
            swap,
            refine,
            scatter,
            pibt_runs: pibt_runs.unwrap_or(dpcn_core::lacam::Options::DEFAULT.pibt_runs),
            iterative_refinement,
            refiners: refiners.unwrap_or(dpcn_core::lacam::Options::DEFAULT.refiners),
        };
        options.check().map_err(|e| to_py(py, e))?;
        self.inner.set_teacher_options(options);
        Ok(())
    }

    fn take_teacher_log<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let log = self.inner.take_teacher_log();
        let d = PyDict::new(py);
        plan_columns(py, &d, &log.iter().collect::<Vec<_>>())?;
        Ok(d)
    }
    /// A PIBT shield's collision-free joint move from `probs` (the policy's p_i), as
    /// one-hot p_i written back: `shield` is `pibt` or `pibt-sample` (the LaCAM shield
    /// runs inside NativePlanner).
    fn shield_probs(
        &mut self,
        py: Python<'_>,
        shield: &str,
        probs: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        use dpcn_core::shield::Shield;
        let sample =
            match Shield::parse(shield).map_err(|e| to_py(py, e))? {
                Shield::Pibt => false,
                Shield::PibtSample => true,
                other => return Err(to_py(
                    py,
                    dpcn_core::Error::config(
                        "shield",
                        other.name(),
                        "expected pibt or pibt-sample (the lacam shield runs inside NativePlanner)",
                    ),
                )),
            };
        let probs = Buffers::new().output::<f32>(probs, "probs", &[self.a(), NUM_ACTIONS])?;
        let w = &mut self.inner;
        run(py, || w.shield_pibt_probs(probs, sample))
    }
    // --- end teachers ---

    fn intend(&mut self, py: Python<'_>, probs: &Bound<'_, PyAny>, sample: bool) -> PyResult<()> {
        let probs = Buffers::new().input::<f32>(probs, "probs", &[self.a(), NUM_ACTIONS])?;
        let w = &mut self.inner;
        run(py, || w.intend(probs, sample))
    }

    fn conflict_sets(
        &mut self,
        py: Python<'_>,
        env: &Bound<'_, PyAny>,
        members: &Bound<'_, PyAny>,
        kind: &Bound<'_, PyAny>,
        cell: &Bound<'_, PyAny>,
    ) -> PyResult<usize> {
        let a = self.a();
        let mut b = Buffers::new();
        let env = b.output::<i32>(env, "env", &[a])?;
        let members = b.output::<i32>(members, "members", &[a, MAX_SET])?;
        let kind = b.output::<i32>(kind, "kind", &[a])?;
        let cell = b.output::<i32>(cell, "cell", &[a])?;
        let w = &mut self.inner;
        run(py, || w.conflict_sets(env, members, kind, cell))
    }

    fn builtin_winners(
        &mut self,
        py: Python<'_>,
        rule: &str,
        out: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let rule = self::rule(py, rule)?;
        let out = Buffers::new().output::<i32>(out, "out", &[self.pending_sets()])?;
        let w = &mut self.inner;
        run(py, || w.builtin_winners(rule, out))
    }

    fn resolve(&mut self, py: Python<'_>, winners: &Bound<'_, PyAny>) -> PyResult<()> {
        let winners = Buffers::new().input::<i32>(winners, "winners", &[self.pending_sets()])?;
        let w = &mut self.inner;
        run(py, || w.resolve(winners))
    }

    fn negotiate(&mut self, py: Python<'_>, rule: &str) -> PyResult<usize> {
        let rule = self::rule(py, rule)?;
        let w = &mut self.inner;
        run(py, || w.negotiate(rule))
    }

    #[pyo3(signature = (rewards, dones, autoreset=true))]
    fn step(
        &mut self,
        py: Python<'_>,
        rewards: Option<&Bound<'_, PyAny>>,
        dones: &Bound<'_, PyAny>,
        autoreset: bool,
    ) -> PyResult<()> {
        let mut b = Buffers::new();
        let rewards = match rewards {
            Some(r) => Some(b.output::<f32>(r, "rewards", &[self.a()])?),
            None => None,
        };
        let dones = b.output::<u8>(dones, "dones", &[self.e()])?;
        let w = &mut self.inner;
        run(py, || w.step(rewards, dones, autoreset))
    }

    #[pyo3(signature = (probs, sample, rule, rewards, dones, obs, vec, autoreset=true,
                        observe=true))]
    #[allow(clippy::too_many_arguments)]
    fn step_fused(
        &mut self,
        py: Python<'_>,
        probs: &Bound<'_, PyAny>,
        sample: bool,
        rule: &str,
        rewards: Option<&Bound<'_, PyAny>>,
        dones: &Bound<'_, PyAny>,
        obs: &Bound<'_, PyAny>,
        vec: &Bound<'_, PyAny>,
        autoreset: bool,
        observe: bool,
    ) -> PyResult<()> {
        let rule = self::rule(py, rule)?;
        let (a, e) = (self.a(), self.e());
        let mut b = Buffers::new();
        let probs = b.input::<f32>(probs, "probs", &[a, NUM_ACTIONS])?;
        let rewards = match rewards {
            Some(r) => Some(b.output::<f32>(r, "rewards", &[a])?),
            None => None,
        };
        let dones = b.output::<u8>(dones, "dones", &[e])?;
        let obs = b.output::<f32>(obs, "obs", &self.obs_dims())?;
        let vec = b.output::<f32>(vec, "vec", &[a, VEC_LEN])?;
        let w = &mut self.inner;
        run(py, || {
            w.step_fused_with(
                probs, sample, rule, rewards, dones, obs, vec, autoreset, observe,
            )
        })
    }

    /// Up to `steps` timesteps of a built-in policy per env in one call (the core's
    /// `World::step_builtin_many`); returns the timesteps executed over all envs.
    #[pyo3(signature = (policy, rule, sample, steps, dones, obs=None, vec=None))]
    #[allow(clippy::too_many_arguments)]
    fn step_builtin(
        &mut self,
        py: Python<'_>,
        policy: &str,
        rule: &str,
        sample: bool,
        steps: usize,
        dones: &Bound<'_, PyAny>,
        obs: Option<&Bound<'_, PyAny>>,
        vec: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<u64> {
        let policy = BuiltinPolicy::parse(policy).map_err(|e| to_py(py, e))?;
        let rule = self::rule(py, rule)?;
        let (a, e) = (self.a(), self.e());
        let mut b = Buffers::new();
        let dones = b.output::<u8>(dones, "dones", &[e])?;
        let obs = match (obs, vec) {
            (Some(o), Some(v)) => Some((
                b.output::<f32>(o, "obs", &self.obs_dims())?,
                b.output::<f32>(v, "vec", &[a, VEC_LEN])?,
            )),
            (None, None) => None,
            _ => {
                let msg = "obs and vec: give both (observations written) or neither";
                return Err(to_py(py, Error::config("obs", "one of two", msg)));
            }
        };
        let w = &mut self.inner;
        run(py, || {
            w.step_builtin_many(policy, rule, sample, steps, obs, dones)
        })
    }

    /// Episodes `take_episodes` would return now.
    fn finished_count(&self) -> usize {
        self.inner.finished_count()
    }

    /// Finished episodes since the last call, as columns (ordered by episode).
    fn take_episodes<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let w = &mut self.inner;
        let recs = run(py, || Ok(w.take_episodes()))?;
        let d = PyDict::new(py);
        for name in EpisodeRecord::FIELDS {
            // The core's integer columns fit i64; numpy gets them as int64.
            match EpisodeRecord::column(&recs, name) {
                Some(Column::Int(v)) => d.set_item(name, v.into_pyarray(py))?,
                Some(Column::Bool(v)) => d.set_item(name, v.into_pyarray(py))?,
                Some(Column::Float(v)) => d.set_item(name, v.into_pyarray(py))?,
                None => unreachable!("EpisodeRecord::FIELDS names a column"),
            }
        }
        Ok(d)
    }

    fn intentions(&self, py: Python<'_>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let out = Buffers::new().output::<i32>(out, "out", &[self.a()])?;
        let w = &self.inner;
        run(py, || w.intentions(out))
    }

    fn positions(&self, py: Python<'_>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let out = Buffers::new().output::<i32>(out, "out", &[self.a(), 2])?;
        let w = &self.inner;
        run(py, || w.positions(out))
    }

    fn goals(&self, py: Python<'_>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let out = Buffers::new().output::<i32>(out, "out", &[self.a(), 2])?;
        let w = &self.inner;
        run(py, || w.goal_cells(out))
    }

    /// Seconds all envs spent loading episodes since `reset` (auto-resets included).
    fn reset_seconds(&self) -> f64 {
        self.inner.reset_seconds()
    }

    /// Lifelong MAPF: goals each env reached at its last executed timestep.
    fn goals_reached(&self, py: Python<'_>, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let out = Buffers::new().output::<u32>(out, "out", &[self.e()])?;
        let w = &self.inner;
        run(py, || w.goals_reached(out))
    }

    #[getter]
    fn lifelong(&self) -> bool {
        self.inner.cfg.lifelong
    }

    #[getter]
    fn guidance(&self) -> &'static str {
        self.inner.cfg.guidance.name()
    }

    fn active(&self, out: &Bound<'_, PyAny>) -> PyResult<()> {
        let out = Buffers::new().output::<u8>(out, "out", &[self.e()])?;
        for (o, env) in out.iter_mut().zip(&self.inner.envs) {
            *o = env.active as u8;
        }
        Ok(())
    }

    /// The distance fields of env `env`'s episode: `lazy` (the mode), `fields` (distinct
    /// goals), `expanded` (cells the lazy searches closed; 0 when dense) and `bytes`.
    fn dist_stats<'py>(&self, py: Python<'py>, env: usize) -> PyResult<Bound<'py, PyDict>> {
        let s = self.env_at(env)?.state.dist.stats();
        let d = PyDict::new(py);
        d.set_item("lazy", s.lazy)?;
        d.set_item("fields", s.fields)?;
        d.set_item("expanded", s.expanded)?;
        d.set_item("bytes", s.bytes)?;
        Ok(d)
    }

    /// Every agent's distance from its start to its first goal in env `env`'s episode,
    /// read from its distance fields when the episode started (-1: unreachable).
    fn start_distances<'py>(
        &self,
        py: Python<'py>,
        env: usize,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        Ok(distances_array(py, &self.env_at(env)?.start_dist))
    }

    /// Bytes one instance's dense distance fields may take; past it they are lazy.
    #[getter]
    fn dist_memory(&self) -> usize {
        self.inner.cfg.dist_memory
    }

    /// The instance env `env` is solving now.
    fn instance(&self, env: usize) -> PyResult<PyInstance> {
        Ok(PyInstance {
            inner: self.env_at(env)?.instance(),
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.e()
    }

    #[getter]
    fn num_agents(&self) -> usize {
        self.a()
    }

    #[getter]
    fn agent_offsets<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<i64>> {
        let v: Vec<i64> = self.inner.offsets.iter().map(|&o| o as i64).collect();
        v.into_pyarray(py)
    }

    #[getter]
    fn fov(&self) -> usize {
        self.inner.cfg.fov
    }

    #[getter]
    fn max_steps(&self) -> u32 {
        self.inner.cfg.max_steps
    }

    #[getter]
    fn mode(&self) -> &'static str {
        self.inner.cfg.mode.name()
    }

    #[getter]
    fn threads(&self) -> usize {
        self.inner.threads()
    }

    #[getter]
    fn obs_shape(&self) -> (usize, usize, usize, usize) {
        let [a, c, f, g] = self.obs_dims();
        (a, c, f, g)
    }

    fn __repr__(&self) -> String {
        format!(
            "World(envs={}, agents={}, fov={}, max_steps={}, mode={:?}, threads={})",
            self.e(),
            self.a(),
            self.inner.cfg.fov,
            self.inner.cfg.max_steps,
            self.inner.cfg.mode.name(),
            self.inner.threads()
        )
    }
}

/// The columns of LaCAM plan logs (the teacher's, the LaCAM shield's `plan`): env,
/// episode, t, solved, status, seconds, nodes, makespan, lb, first_solution_s,
/// first_solution_soc, final_solution_s, final_solution_soc. Spelled once here.
pub(crate) fn plan_columns(
    py: Python<'_>,
    d: &Bound<'_, PyDict>,
    log: &[&dpcn_core::teacher::PlanLog],
) -> PyResult<()> {
    macro_rules! col {
        ($name:literal, $t:ty, $f:expr) => {
            let v: Vec<$t> = log.iter().map($f).collect();
            d.set_item($name, v.into_pyarray(py))?;
        };
    }
    col!("env", i32, |p| p.env as i32);
    col!("episode", i64, |p| p.episode as i64);
    col!("t", i32, |p| p.t as i32);
    col!("solved", bool, |p| p.outcome.status
        == dpcn_core::lacam::Status::Solved);
    col!("seconds", f64, |p| p.outcome.seconds);
    col!("nodes", i64, |p| p.outcome.nodes as i64);
    col!("makespan", i32, |p| p.makespan as i32);
    col!("lb", i32, |p| p.lb as i32);
    col!("first_solution_s", f64, |p| p.outcome.first_solution_s);
    col!("first_solution_soc", i64, |p| p.outcome.first_solution_soc
        as i64);
    col!("final_solution_s", f64, |p| p.outcome.final_solution_s);
    col!("final_solution_soc", i64, |p| p.outcome.final_solution_soc
        as i64);
    let status: Vec<&str> = log.iter().map(|p| p.outcome.status.name()).collect();
    d.set_item("status", status)?;
    Ok(())
}
