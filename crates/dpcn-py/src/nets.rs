//! Native inference (mirrors `dpcn_core::nets`): the intention network, PNSE, and the
//! whole planner stepping a World. Checks and conversions only.
//!
//! Shapes: n = agents of one env, l = the network's LSTM width, m = message width,
//! S = conflict sets, E = envs of the world.

use dpcn_core::grid::NUM_ACTIONS;
use dpcn_core::negotiate::{SetKind, MAX_SET};
use dpcn_core::nets::intention::WorldIo;
use dpcn_core::nets::pnse::{Member, PnseScratch};
use dpcn_core::nets::{IntentionNet, IntentionScratch, NativePlanner, Pnse, Weights};
use dpcn_core::obs::{OBS_CHANNELS, VEC_LEN};
use numpy::IntoPyArray;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::buffers::Buffers;
use crate::error::{config_error, run};
use crate::planner::PyPlannerSpec;
use crate::world::PyWorld;

/// The intention network read from a `.safetensors` file (`dpcn export-weights`).
#[pyclass(name = "NativeIntention", module = "dpcn._core")]
pub struct PyNativeIntention {
    inner: IntentionNet,
    /// the file's metadata, for `set_weights`
    file: Weights,
    /// one per env of the last `forward_world` call
    scratch: Vec<IntentionScratch>,
}

#[pymethods]
impl PyNativeIntention {
    #[new]
    fn new(py: Python<'_>, path: &str) -> PyResult<Self> {
        let (inner, file) = run(py, || {
            let w = Weights::read(path)?;
            let net = IntentionNet::from_weights(&w)?;
            Ok((
                net,
                Weights::from_tensors(&w.file, &w.kind, w.config.clone(), Default::default()),
            ))
        })?;
        Ok(PyNativeIntention {
            inner,
            file,
            scratch: Vec::new(),
        })
    }

    /// Replace every weight by torch's tensors of the same names and shapes (a state
    /// dict as float32 arrays: `{k: v.detach().numpy() for k, v in net.state_dict().items()}`),
    /// the architecture staying that of the file: for a student whose weights change
    /// after every update.
    fn set_weights(
        &mut self,
        py: Python<'_>,
        tensors: &Bound<'_, pyo3::types::PyDict>,
    ) -> PyResult<()> {
        let mut map = std::collections::HashMap::new();
        for (k, v) in tensors.iter() {
            let name: String = k.extract()?;
            let shape: Vec<usize> = v.getattr("shape")?.extract()?;
            let data = Buffers::new()
                .input::<f32>(&v, "tensors[...]", &shape)
                .map_err(|e| {
                    pyo3::exceptions::PyValueError::new_err(format!("tensor {name}: {e}"))
                })?
                .to_vec();
            map.insert(name, (shape, data));
        }
        let f = &self.file;
        let w = Weights::from_tensors(&f.file, &f.kind, f.config.clone(), map);
        self.inner = run(py, || IntentionNet::from_weights(&w))?;
        Ok(())
    }

    /// One timestep for every env of `world` at once, envs in parallel on the world's
    /// threads (attention within each env), on the global agent axis A: obs [A, 8, F, F],
    /// vec [A, V] in; h, c [A, l] and msg [A, m] updated in place; logits [A, 5],
    /// value [A] and hidden [A, l] written.
    #[allow(clippy::too_many_arguments)]
    fn forward_world(
        &mut self,
        py: Python<'_>,
        world: &Bound<'_, PyWorld>,
        obs: &Bound<'_, PyAny>,
        vec: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        c: &Bound<'_, PyAny>,
        msg: &Bound<'_, PyAny>,
        logits: &Bound<'_, PyAny>,
        value: &Bound<'_, PyAny>,
        hidden: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let mut w = world.borrow_mut();
        let a = *w.inner.offsets.last().unwrap_or(&0);
        let cfg = &self.inner.cfg;
        let (f, l) = (cfg.fov, cfg.lstm);
        let mut b = Buffers::new();
        let io = WorldIo {
            obs: b.input::<f32>(obs, "obs", &[a, OBS_CHANNELS, f, f])?,
            vec: b.input::<f32>(vec, "vec", &[a, VEC_LEN])?,
            h: b.output::<f32>(h, "h", &[a, l])?,
            c: b.output::<f32>(c, "c", &[a, l])?,
            msg: b.output::<f32>(msg, "msg", &[a, cfg.msg_dim])?,
            logits: b.output::<f32>(logits, "logits", &[a, NUM_ACTIONS])?,
            value: b.output::<f32>(value, "value", &[a])?,
            hidden: b.output::<f32>(hidden, "hidden", &[a, l])?,
        };
        let (net, scratch, world) = (&self.inner, &mut self.scratch, &mut w.inner);
        run(py, || net.forward_world(world, scratch, io))
    }

    /// One timestep for the n agents of ONE env (attention spans exactly these agents).
    /// h, c [n, l] and msg [n, m] are updated in place; logits [n, 5] and hidden [n, l]
    /// are written.
    #[allow(clippy::too_many_arguments)]
    fn forward(
        &self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        vec: &Bound<'_, PyAny>,
        h: &Bound<'_, PyAny>,
        c: &Bound<'_, PyAny>,
        msg: &Bound<'_, PyAny>,
        logits: &Bound<'_, PyAny>,
        hidden: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let cfg = &self.inner.cfg;
        let n = obs
            .getattr("shape")?
            .extract::<Vec<usize>>()?
            .first()
            .copied()
            .unwrap_or(0);
        let (f, l) = (cfg.fov, cfg.lstm);
        let mut b = Buffers::new();
        let obs = b.input::<f32>(obs, "obs", &[n, OBS_CHANNELS, f, f])?;
        let vec = b.input::<f32>(vec, "vec", &[n, VEC_LEN])?;
        let h = b.output::<f32>(h, "h", &[n, l])?;
        let c = b.output::<f32>(c, "c", &[n, l])?;
        let msg = b.output::<f32>(msg, "msg", &[n, cfg.msg_dim])?;
        let logits = b.output::<f32>(logits, "logits", &[n, NUM_ACTIONS])?;
        let hidden = b.output::<f32>(hidden, "hidden", &[n, l])?;
        let net = &self.inner;
        run(py, || {
            let mut scratch = IntentionScratch::default();
            net.forward(&mut scratch, n, obs, vec, h, c, msg, logits, hidden, None);
            Ok(())
        })
    }

    #[getter]
    fn lstm(&self) -> usize {
        self.inner.cfg.lstm
    }

    #[getter]
    fn msg_dim(&self) -> usize {
        self.inner.cfg.msg_dim
    }

    #[getter]
    fn fov(&self) -> usize {
        self.inner.cfg.fov
    }
}

/// PNSE read from a `.safetensors` file.
#[pyclass(name = "NativePnse", module = "dpcn._core")]
pub struct PyNativePnse {
    inner: Pnse,
}

#[pymethods]
impl PyNativePnse {
    #[new]
    fn new(py: Python<'_>, path: &str) -> PyResult<Self> {
        let inner = run(py, || Pnse::read(path))?;
        Ok(PyNativePnse { inner })
    }

    /// Member scores of S sets: hidden f32 [S, 5, H], intention i32 [S, 5], dist f32
    /// [S, 5], size i32 [S] (2..5 real members, the rest padding), kind i32 [S] (0
    /// vertex, 1 edge); writes scores f32 [S, 5] (padding left at -inf).
    #[allow(clippy::too_many_arguments)]
    fn scores(
        &self,
        py: Python<'_>,
        hidden: &Bound<'_, PyAny>,
        intention: &Bound<'_, PyAny>,
        dist: &Bound<'_, PyAny>,
        size: &Bound<'_, PyAny>,
        kind: &Bound<'_, PyAny>,
        out: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let hd = self.inner.cfg.hidden_dim;
        let s = size
            .getattr("shape")?
            .extract::<Vec<usize>>()?
            .first()
            .copied()
            .unwrap_or(0);
        let mut b = Buffers::new();
        let hidden = b.input::<f32>(hidden, "hidden", &[s, MAX_SET, hd])?;
        let intention = b.input::<i32>(intention, "intention", &[s, MAX_SET])?;
        let dist = b.input::<f32>(dist, "dist", &[s, MAX_SET])?;
        let size = b.input::<i32>(size, "size", &[s])?;
        let kind = b.input::<i32>(kind, "kind", &[s])?;
        let out = b.output::<f32>(out, "out", &[s, MAX_SET])?;
        for k in 0..s {
            if !(2..=MAX_SET as i32).contains(&size[k]) {
                return Err(config_error(
                    py,
                    format!("size[{k}] = {}: a conflict set has 2..5 members", size[k]),
                ));
            }
            if !(0..=1).contains(&kind[k]) {
                return Err(config_error(
                    py,
                    format!("kind[{k}] = {}: expected 0 (vertex) or 1 (edge)", kind[k]),
                ));
            }
            for j in 0..size[k] as usize {
                let a = intention[k * MAX_SET + j];
                if !(0..NUM_ACTIONS as i32).contains(&a) {
                    return Err(config_error(
                        py,
                        format!("intention[{k}, {j}] = {a}: expected an action 0..4"),
                    ));
                }
            }
        }
        let net = &self.inner;
        run(py, || {
            let mut scratch = PnseScratch::default();
            for k in 0..s {
                let n = size[k] as usize;
                let members: Vec<Member> = (0..n)
                    .map(|j| Member {
                        hidden: &hidden[(k * MAX_SET + j) * hd..(k * MAX_SET + j + 1) * hd],
                        intention: intention[k * MAX_SET + j] as u8,
                        dist: dist[k * MAX_SET + j],
                    })
                    .collect();
                let kind = if kind[k] == 0 {
                    SetKind::Vertex
                } else {
                    SetKind::Edge
                };
                let row = &mut out[k * MAX_SET..(k + 1) * MAX_SET];
                row.fill(f32::NEG_INFINITY);
                net.scores_with(&mut scratch, &members, kind, row);
            }
            Ok(())
        })
    }
}

/// The whole DPCN planner in Rust, stepping a World one timestep per call.
#[pyclass(name = "NativePlanner", module = "dpcn._core")]
pub struct PyNativePlanner {
    inner: NativePlanner,
}

#[pymethods]
impl PyNativePlanner {
    /// The planner `spec` names, with its intention network from `intention` and PNSE
    /// from `pnse` (`.safetensors` files; PNSE is read only where the spec needs it).
    #[new]
    #[pyo3(signature = (spec, intention, pnse=None))]
    fn new(
        py: Python<'_>,
        spec: &PyPlannerSpec,
        intention: &str,
        pnse: Option<&str>,
    ) -> PyResult<Self> {
        let spec = spec.inner.clone();
        let inner = run(py, || {
            let net = IntentionNet::read(intention)?;
            let p = match pnse {
                Some(path) if spec.needs_pnse() => {
                    let p = Pnse::read(path)?;
                    p.check_hidden(net.cfg.lstm, path)?;
                    Some(p)
                }
                _ => None,
            };
            NativePlanner::new(net, p, spec)
        })?;
        Ok(PyNativePlanner { inner })
    }

    /// The planner this engine runs.
    #[getter]
    fn spec(&self) -> PyPlannerSpec {
        PyPlannerSpec {
            inner: self.inner.spec.clone(),
        }
    }

    /// Every search of the LaCAM shield since the last call, as columns.
    fn take_shield_log<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let log = self.inner.take_shield_log();
        let d = PyDict::new(py);
        macro_rules! col {
            ($name:literal, $t:ty, $f:expr) => {
                let v: Vec<$t> = log.iter().map($f).collect();
                d.set_item($name, v.into_pyarray(py))?;
            };
        }
        crate::world::plan_columns(py, &d, &log.iter().map(|s| &s.plan).collect::<Vec<_>>())?;
        col!("net_solved", bool, |p| p.net_solved);
        col!("net_chosen", bool, |p| p.net_chosen);
        col!("net_nodes", i64, |p| p.net_nodes as i64);
        col!("reference_searches", i32, |p| p.reference_searches as i32);
        col!("reference_solved", bool, |p| p.reference_solved);
        col!("reference_steps", i32, |p| p.reference_cost.0 as i32);
        col!("reference_moves", i64, |p| p.reference_cost.1 as i64);
        Ok(d)
    }

    /// One timestep of every env of `world`; `dones` u8 [E] is written.
    fn step(
        &mut self,
        py: Python<'_>,
        world: &Bound<'_, PyWorld>,
        dones: &Bound<'_, PyAny>,
    ) -> PyResult<()> {
        let mut w = world.borrow_mut();
        let e = w.inner.num_envs();
        let dones = Buffers::new().output::<u8>(dones, "dones", &[e])?;
        let planner = &mut self.inner;
        let world = &mut w.inner;
        run(py, || planner.step(world, dones))
    }
}
