//! Instances and where they come from (mirrors `dpcn_core::instance` and the
//! `.map`/`.scen` I/O of `dpcn_core::movingai`). Coordinates are (row, col).

use std::ffi::CString;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use dpcn_core::grid::NONE;
use dpcn_core::grid::{Cell, Grid};
use dpcn_core::instance::{
    build_source, parse_source, random_agents_list, Instance, InstanceSource,
};
use dpcn_core::lifelong::{replay_goals, GoalSequences};
use dpcn_core::lorr::read_problem;
use dpcn_core::mapgen::Placement;
use dpcn_core::metrics::{start_goal_distances, validate_solution};
use dpcn_core::movingai::{
    read_map as core_read_map, read_scen, scen_map_mismatch, write_map, write_scen,
};
use dpcn_core::Error;
use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike2, PyArrayLike3};
use pyo3::exceptions::PyUserWarning;
use pyo3::prelude::*;

use crate::buffers::shape_str;
use crate::error::{config_error, run, shape_error, to_py};

fn placement(py: Python<'_>, name: &str) -> PyResult<Placement> {
    match name {
        "exact" => Ok(Placement::Exact),
        "independent" => Ok(Placement::Independent),
        _ => Err(config_error(
            py,
            format!("invalid config: placement = {name}: expected exact or independent"),
        )),
    }
}

fn blocked_array<'py>(py: Python<'py>, grid: &Grid) -> Bound<'py, PyArray2<bool>> {
    Array2::from_shape_vec((grid.height, grid.width), grid.blocked.clone())
        .expect("grid holds height x width cells")
        .into_pyarray(py)
}

fn cells_array<'py>(py: Python<'py>, grid: &Grid, cells: &[Cell]) -> Bound<'py, PyArray2<i32>> {
    let mut out = Array2::<i32>::zeros((cells.len(), 2));
    for (i, &c) in cells.iter().enumerate() {
        let (r, col) = grid.row_col(c);
        out[[i, 0]] = r as i32;
        out[[i, 1]] = col as i32;
    }
    out.into_pyarray(py)
}

/// (row, col) rows -> cells; rows outside the map are a `ShapeError` naming the row.
fn rows_to_cells(
    py: Python<'_>,
    grid: &Grid,
    name: &str,
    rows: &PyArrayLike2<'_, i64, AllowTypeChange>,
) -> PyResult<Vec<Cell>> {
    let a = rows.as_array();
    if a.ncols() != 2 {
        return Err(shape_error(
            py,
            format!(
                "`{name}` must have shape (N, 2) of (row, col), got {}",
                shape_str(a.shape())
            ),
        ));
    }
    let (h, w) = (grid.height as i64, grid.width as i64);
    a.outer_iter()
        .enumerate()
        .map(|(i, rc)| {
            let (r, c) = (rc[0], rc[1]);
            if !(0..h).contains(&r) || !(0..w).contains(&c) {
                return Err(shape_error(
                    py,
                    format!("`{name}`[{i}]: (row {r}, col {c}) is outside the {h}x{w} map"),
                ));
            }
            Ok(grid.cell(r as usize, c as usize))
        })
        .collect()
}

fn write_file(path: &Path, text: &str) -> dpcn_core::Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(&path.display().to_string(), e))
}

/// One MAPF problem: a map, one start and one goal per agent.
#[pyclass(name = "Instance", module = "dpcn._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct PyInstance {
    pub inner: Instance,
}

#[pymethods]
impl PyInstance {
    #[staticmethod]
    #[pyo3(signature = (map_path, scen_path, agents=None))]
    fn from_files(
        py: Python<'_>,
        map_path: PathBuf,
        scen_path: PathBuf,
        agents: Option<usize>,
    ) -> PyResult<Self> {
        let (inner, mismatch) = run(py, || {
            let grid = Arc::new(core_read_map(&map_path)?);
            let entries = read_scen(&scen_path, &grid, agents)?;
            let mismatch = scen_map_mismatch(&entries, &map_path);
            Ok((Instance::from_scen(grid, &entries), mismatch))
        })?;
        if let Some(msg) = mismatch {
            let msg = CString::new(format!("{}: {msg}", scen_path.display()))
                .unwrap_or_else(|_| c"the scenario names another map".to_owned());
            PyErr::warn(py, &py.get_type::<PyUserWarning>(), &msg, 1)?;
        }
        Ok(PyInstance { inner })
    }

    /// A League of Robot Runners problem (its JSON, map, agents and tasks files): the
    /// first `agents` starts (None: its team), each agent's first goal from its tasks by
    /// round-robin assignment (`dpcn_core::lorr`).
    #[staticmethod]
    #[pyo3(signature = (path, agents=None))]
    fn from_lorr(py: Python<'_>, path: PathBuf, agents: Option<usize>) -> PyResult<Self> {
        run(py, || {
            let (inner, _) = read_problem(&path)?.instance(agents)?;
            Ok(PyInstance { inner })
        })
    }

    #[staticmethod]
    #[pyo3(signature = (height, width, density, agents, seed, index, placement="exact"))]
    #[allow(clippy::too_many_arguments)]
    fn random(
        py: Python<'_>,
        height: usize,
        width: usize,
        density: f64,
        agents: usize,
        seed: u64,
        index: u64,
        placement: &str,
    ) -> PyResult<Self> {
        let src = InstanceSource::Random {
            height,
            width,
            density,
            placement: self::placement(py, placement)?,
            agents,
        };
        run(py, || {
            src.validate()?;
            Ok(PyInstance {
                inner: src.instance(seed, index)?,
            })
        })
    }

    #[staticmethod]
    fn from_arrays(
        py: Python<'_>,
        blocked: PyArrayLike2<'_, bool, AllowTypeChange>,
        starts: PyArrayLike2<'_, i64, AllowTypeChange>,
        goals: PyArrayLike2<'_, i64, AllowTypeChange>,
    ) -> PyResult<Self> {
        let b = blocked.as_array();
        let mut grid = Grid::new(b.nrows(), b.ncols()).map_err(|e| crate::error::to_py(py, e))?;
        grid.blocked = b.iter().copied().collect();
        let starts = rows_to_cells(py, &grid, "starts", &starts)?;
        let goals = rows_to_cells(py, &grid, "goals", &goals)?;
        let inner = Instance {
            grid: Arc::new(grid),
            starts,
            goals,
        };
        run(py, || inner.validate().map(|()| PyInstance { inner }))
    }

    #[getter]
    fn height(&self) -> usize {
        self.inner.grid.height
    }

    #[getter]
    fn width(&self) -> usize {
        self.inner.grid.width
    }

    #[getter]
    fn agents(&self) -> usize {
        self.inner.agents()
    }

    #[getter]
    fn density(&self) -> f64 {
        self.inner.grid.density()
    }

    #[getter]
    fn blocked<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        blocked_array(py, &self.inner.grid)
    }

    #[getter]
    fn starts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i32>> {
        cells_array(py, &self.inner.grid, &self.inner.starts)
    }

    #[getter]
    fn goals<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<i32>> {
        cells_array(py, &self.inner.grid, &self.inner.goals)
    }

    /// BFS distance start -> goal of every agent (-1: unreachable).
    fn distances<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let i = &self.inner;
        let d = run(py, || {
            Ok(start_goal_distances(&i.grid, &i.starts, &i.goals))
        })?;
        Ok(distances_array(py, &d))
    }

    /// Check a joint plan of (row, col) cells, shape (T+1, N, 2), against this instance.
    #[pyo3(signature = (paths, check_goals=true))]
    fn validate_solution(
        &self,
        py: Python<'_>,
        paths: PyArrayLike3<'_, i64, AllowTypeChange>,
        check_goals: bool,
    ) -> PyResult<()> {
        let a = paths.as_array();
        if a.shape()[2] != 2 {
            return Err(shape_error(
                py,
                format!(
                    "`paths` must have shape (T+1, N, 2) of (row, col), got {}",
                    shape_str(a.shape())
                ),
            ));
        }
        let grid = &self.inner.grid;
        let (h, w) = (grid.height as i64, grid.width as i64);
        // Cells off the map become NONE, which the core reports as "off the map"
        // naming the agent and timestep.
        let plan: Vec<Vec<Cell>> = a
            .outer_iter()
            .map(|config| {
                config
                    .outer_iter()
                    .map(|rc| {
                        let (r, c) = (rc[0], rc[1]);
                        if (0..h).contains(&r) && (0..w).contains(&c) {
                            grid.cell(r as usize, c as usize)
                        } else {
                            NONE
                        }
                    })
                    .collect()
            })
            .collect();
        let i = &self.inner;
        let goals = check_goals.then_some(i.goals.as_slice());
        run(py, || validate_solution(&i.grid, &i.starts, goals, &plan))
    }

    fn to_map(&self) -> String {
        write_map(&self.inner.grid)
    }

    fn to_scen(&self, py: Python<'_>, map_file: String) -> PyResult<String> {
        let i = &self.inner;
        run(py, || {
            Ok(write_scen(&map_file, &i.grid, &i.starts, &i.goals))
        })
    }

    /// Write `map_path` and `scen_path`; the `.scen` names the map by its file name.
    fn write(&self, py: Python<'_>, map_path: PathBuf, scen_path: PathBuf) -> PyResult<()> {
        let i = &self.inner;
        run(py, || {
            let name = map_path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            write_file(&map_path, &write_map(&i.grid))?;
            write_file(&scen_path, &write_scen(&name, &i.grid, &i.starts, &i.goals))
        })
    }

    fn __repr__(&self) -> String {
        let g = &self.inner.grid;
        format!(
            "Instance({}x{}, density {:.3}, {} agents)",
            g.height,
            g.width,
            g.density(),
            self.inner.agents()
        )
    }
}

/// Where the instances of one env come from.
#[pyclass(name = "Source", module = "dpcn._core", frozen, from_py_object)]
#[derive(Clone)]
pub struct PySource {
    pub inner: InstanceSource,
}

fn checked(py: Python<'_>, inner: InstanceSource) -> PyResult<PySource> {
    run(py, || inner.validate().map(|()| PySource { inner }))
}

#[pymethods]
impl PySource {
    #[staticmethod]
    #[pyo3(signature = (height, width, density, agents, placement="exact"))]
    fn random(
        py: Python<'_>,
        height: usize,
        width: usize,
        density: f64,
        agents: usize,
        placement: &str,
    ) -> PyResult<Self> {
        let placement = self::placement(py, placement)?;
        checked(
            py,
            InstanceSource::Random {
                height,
                width,
                density,
                placement,
                agents,
            },
        )
    }

    /// A League of Robot Runners problem for lifelong MAPF: its instance (as
    /// `Instance.from_lorr`) with every agent's goal sequence, the errands of its
    /// round-robin tasks in order.
    #[staticmethod]
    #[pyo3(signature = (path, agents=None))]
    fn lorr(py: Python<'_>, path: PathBuf, agents: Option<usize>) -> PyResult<Self> {
        run(py, || {
            let (inst, seq) = read_problem(&path)?.instance(agents)?;
            Ok(PySource {
                inner: InstanceSource::Sequenced {
                    list: Arc::new(vec![inst]),
                    sequences: Arc::new(vec![Arc::new(seq)]),
                },
            })
        })
    }

    /// The goals a lifelong plan of this source's episode `episode` reaches, handed out
    /// as the world hands them out (the episode's goal sequences, or drawn from
    /// (seed, episode, agent, k)): per agent int64 [K, 3] of (timestep, row, col).
    /// `paths`: (T+1, N, 2) of (row, col), starts first, checked beforehand.
    #[pyo3(signature = (paths, seed, episode=0))]
    fn lifelong_goals<'py>(
        &self,
        py: Python<'py>,
        paths: PyArrayLike3<'_, i64, AllowTypeChange>,
        seed: u64,
        episode: u64,
    ) -> PyResult<Vec<Bound<'py, PyArray2<i64>>>> {
        let inst = run(py, || self.inner.instance(seed, episode))?;
        let a = paths.as_array();
        let g = &inst.grid;
        if a.shape()[1] != inst.agents() || a.shape()[2] != 2 {
            return Err(shape_error(
                py,
                format!(
                    "`paths` must have shape (T+1, {}, 2), got {}",
                    inst.agents(),
                    shape_str(a.shape())
                ),
            ));
        }
        let (h, w) = (g.height as i64, g.width as i64);
        let flat: Vec<Cell> = a
            .outer_iter()
            .flat_map(|config| {
                config
                    .outer_iter()
                    .map(|rc| (rc[0], rc[1]))
                    .collect::<Vec<_>>()
            })
            .map(|(r, c)| {
                if (0..h).contains(&r) && (0..w).contains(&c) {
                    g.cell(r as usize, c as usize)
                } else {
                    NONE
                }
            })
            .collect();
        let seqs = self.inner.sequences(episode);
        let reached = run(py, || {
            Ok(replay_goals(
                &inst.grid,
                &inst.goals,
                seqs,
                (seed, episode),
                &flat,
            ))
        })?;
        Ok(reached
            .into_iter()
            .map(|r| {
                let mut arr = Array2::<i64>::zeros((r.len(), 3));
                for (k, (t, c)) in r.into_iter().enumerate() {
                    let (row, col) = g.row_col(c);
                    arr[[k, 0]] = t as i64;
                    arr[[k, 1]] = row as i64;
                    arr[[k, 2]] = col as i64;
                }
                arr.into_pyarray(py)
            })
            .collect())
    }

    #[staticmethod]
    fn training(py: Python<'_>, agents: usize) -> PyResult<Self> {
        checked(
            py,
            InstanceSource::Training {
                agents,
                structured: 0.0,
            },
        )
    }

    #[staticmethod]
    fn instances(py: Python<'_>, instances: Vec<PyInstance>) -> PyResult<Self> {
        let list = instances.into_iter().map(|i| i.inner).collect();
        checked(py, InstanceSource::List(Arc::new(list)))
    }

    /// A fixed list with every agent's goal sequence for lifelong MAPF:
    /// `sequences[k][i]` is agent i's goals of instance k, (row, col) each, starting
    /// with its goal.
    #[staticmethod]
    fn sequenced(
        py: Python<'_>,
        instances: Vec<PyInstance>,
        sequences: Vec<Vec<Vec<(usize, usize)>>>,
    ) -> PyResult<Self> {
        let list: Vec<_> = instances.into_iter().map(|i| i.inner).collect();
        let mut sets = Vec::with_capacity(sequences.len());
        for (k, per_agent) in sequences.iter().enumerate() {
            let Some(inst) = list.get(k) else { break };
            let g = &inst.grid;
            let mut lists = Vec::with_capacity(per_agent.len());
            for (i, seq) in per_agent.iter().enumerate() {
                let mut cells = Vec::with_capacity(seq.len());
                for (j, &(r, c)) in seq.iter().enumerate() {
                    if r >= g.height || c >= g.width {
                        return Err(to_py(
                            py,
                            dpcn_core::Error::config(
                                "sequences",
                                format!("[{k}][{i}][{j}]"),
                                format!("({r}, {c}) is outside the {}x{} map", g.height, g.width),
                            ),
                        ));
                    }
                    cells.push(g.cell(r, c));
                }
                lists.push(cells);
            }
            sets.push(Arc::new(GoalSequences::from_lists(&lists)));
        }
        checked(
            py,
            InstanceSource::Sequenced {
                list: Arc::new(list),
                sequences: Arc::new(sets),
            },
        )
    }

    /// The source of a run as the CLIs name it (`dpcn_core::instance::build_source`):
    /// a spec or a `.map` file, with an optional `.scen`; a `.map` without `.scen` gets
    /// `count` instances with random agents from `seed`.
    #[staticmethod]
    #[pyo3(signature = (map, scen, agents, count, seed))]
    fn build(
        py: Python<'_>,
        map: String,
        scen: Option<String>,
        agents: usize,
        count: u64,
        seed: u64,
    ) -> PyResult<Self> {
        run(py, || {
            build_source(&map, scen.as_deref(), agents, count, seed).map(|inner| PySource { inner })
        })
    }

    #[staticmethod]
    fn parse(py: Python<'_>, spec: String, agents: usize) -> PyResult<Self> {
        run(py, || {
            parse_source(&spec, agents).map(|inner| PySource { inner })
        })
    }

    /// Episode `g` (of `count`) gets random agents on the `.map` file, drawn exactly as
    /// `dpcn-rollout --map FILE.map` without `--scen` does; the list is cycled past
    /// `count`.
    #[staticmethod]
    fn from_map(
        py: Python<'_>,
        map_path: PathBuf,
        agents: usize,
        count: u64,
        seed: u64,
    ) -> PyResult<Self> {
        run(py, || {
            let grid = Arc::new(core_read_map(&map_path)?);
            Ok(PySource {
                inner: random_agents_list(grid, agents, count, seed)?,
            })
        })
    }

    /// Instance number `index`: a pure function of (source, seed, index).
    fn instance(&self, py: Python<'_>, seed: u64, index: u64) -> PyResult<PyInstance> {
        let src = &self.inner;
        run(py, || {
            src.instance(seed, index).map(|inner| PyInstance { inner })
        })
    }

    #[getter]
    fn agents(&self) -> usize {
        self.inner.agents()
    }

    /// (height, width) of the maps, None for the training sampler (sizes vary).
    #[getter]
    fn map_shape(&self) -> Option<(usize, usize)> {
        self.inner.map_shape()
    }

    fn __repr__(&self) -> String {
        match &self.inner {
            InstanceSource::Random {
                height,
                width,
                density,
                placement,
                agents,
            } => format!(
                "Source.random({height}, {width}, {density}, {agents}, placement={:?})",
                match placement {
                    Placement::Exact => "exact",
                    Placement::Independent => "independent",
                }
            ),
            InstanceSource::Training { agents, structured } => {
                format!("Source.training({agents}, structured={structured})")
            }
            InstanceSource::TrainingSmall { agents } => {
                format!("Source.parse('training-small', {agents})")
            }
            InstanceSource::List(list) => format!("Source.instances(<{} instances>)", list.len()),
            InstanceSource::Sequenced { list, .. } => {
                format!("Source.sequenced(<{} instances>, ...)", list.len())
            }
            InstanceSource::OnMap {
                grid,
                agents,
                count,
                seed,
            } => format!(
                "Source.from_map(<{}x{} map>, {agents}, {count}, {seed})",
                grid.height, grid.width
            ),
        }
    }
}

/// Read a `.map` file: (height, width, blocked bool [H, W]).
#[pyfunction]
pub fn read_map<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<(usize, usize, Bound<'py, PyArray2<bool>>)> {
    let grid = run(py, || core_read_map(&path))?;
    Ok((grid.height, grid.width, blocked_array(py, &grid)))
}

/// Refuse envs, agents per env or a field of view beyond `dpcn_core::limits` before
/// any buffer or source list is sized from them.
#[pyfunction]
pub fn check_sizes(py: Python<'_>, envs: usize, agents: usize, fov: usize) -> PyResult<()> {
    run(py, || {
        dpcn_core::limits::check_envs(envs)?;
        dpcn_core::limits::check_fov(fov)?;
        dpcn_core::limits::check_agents(agents, envs, dpcn_core::obs::obs_len(fov))
    })
}

/// Read a POGEMA `maps.yaml`: one `(name, blocked bool [H, W], start_cells int32 [K, 2],
/// goal_cells int32 [L, 2], has_markers)` per map, in file order. The cells are (row,
/// col), row-major: where the map's `.`/`@` (starts) and `.`/`$` (goals) allow them.
#[pyfunction]
#[allow(clippy::type_complexity)]
pub fn read_pogema_maps<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<
    Vec<(
        String,
        Bound<'py, PyArray2<bool>>,
        Bound<'py, PyArray2<i32>>,
        Bound<'py, PyArray2<i32>>,
        bool,
    )>,
> {
    let maps = run(py, || dpcn_core::pogema::read_maps(&path))?;
    Ok(maps
        .into_iter()
        .map(|m| {
            let starts = cells_array(py, &m.grid, &m.start_cells);
            let goals = cells_array(py, &m.grid, &m.goal_cells);
            (
                m.name,
                blocked_array(py, &m.grid),
                starts,
                goals,
                m.has_markers,
            )
        })
        .collect())
}

fn pairs_array<'py>(py: Python<'py>, pairs: &[(usize, usize)]) -> Bound<'py, PyArray2<i64>> {
    let mut out = Array2::<i64>::zeros((pairs.len(), 2));
    for (i, &(r, c)) in pairs.iter().enumerate() {
        out[[i, 0]] = r as i64;
        out[[i, 1]] = c as i64;
    }
    out.into_pyarray(py)
}

/// Read a POGEMA `NN-*-mapf.yaml`: a dict with `map_names`, `agents`, `horizon`,
/// `seeds`, `on_target`, `collision_system` and `scenarios` (a list of dicts `name`,
/// `map_name`, `seed`, `line`, `starts` and `goals`: int64 [K, 2] (row, col) at the
/// largest agent count, and `sequences`: in a lifelong file (`on_target: restart`,
/// `NN-*-lmapf.yaml`) every agent's goal sequence as int64 [L, 2], else empty).
#[pyfunction]
pub fn read_pogema_spec<'py>(
    py: Python<'py>,
    path: PathBuf,
) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
    use pyo3::types::{PyDict, PyDictMethods};
    let spec = run(py, || dpcn_core::pogema::read_spec(&path))?;
    let d = PyDict::new(py);
    d.set_item("map_names", spec.map_names)?;
    d.set_item("agents", spec.agents)?;
    d.set_item("horizon", spec.horizon)?;
    d.set_item("seeds", spec.seeds)?;
    d.set_item("on_target", spec.on_target)?;
    d.set_item("collision_system", spec.collision_system)?;
    let mut scenarios = Vec::with_capacity(spec.scenarios.len());
    for s in &spec.scenarios {
        let e = PyDict::new(py);
        e.set_item("name", &s.name)?;
        e.set_item("map_name", &s.map_name)?;
        e.set_item("seed", s.seed)?;
        e.set_item("line", s.line)?;
        e.set_item("starts", pairs_array(py, &s.starts))?;
        e.set_item("goals", pairs_array(py, &s.goals))?;
        let seqs: Vec<_> = s.sequences.iter().map(|q| pairs_array(py, q)).collect();
        e.set_item("sequences", seqs)?;
        scenarios.push(e);
    }
    d.set_item("scenarios", scenarios)?;
    Ok(d)
}

/// Distances as int64, -1 where unreachable (`NONE`).
pub(crate) fn distances_array<'py>(py: Python<'py>, d: &[u32]) -> Bound<'py, PyArray1<i64>> {
    let d: Vec<i64> = d
        .iter()
        .map(|&x| if x == NONE { -1 } else { x as i64 })
        .collect();
    d.into_pyarray(py)
}
