//! `PlannerSpec` (mirrors `dpcn_core::planner`): parsed and checked by the core once,
//! read back by every layer above. Conversions only: the fields are the core's.

use dpcn_core::planner::{default_winner, Engine, PlannerSpec, Value};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt};

use crate::error::{config_error, to_py};

/// The whole planner of a run: policy, winner, pnse, shield, shield_ties, lacam_seconds,
/// lacam_nodes, lacam_refine, lacam_swap, sample, engine (keywords; `None` or absent:
/// the core's default; `winner` absent: the policy's default). The core refuses any
/// combination that cannot run, naming the flag it concerns.
#[pyclass(name = "PlannerSpec", module = "dpcn._core", frozen)]
#[derive(Clone)]
pub struct PyPlannerSpec {
    pub inner: PlannerSpec,
}

/// A keyword's value as the text the core parses.
fn text(py: Python<'_>, key: &str, v: &Bound<'_, PyAny>) -> PyResult<String> {
    if v.is_instance_of::<PyBool>() {
        return Ok(v.extract::<bool>()?.to_string());
    }
    if v.is_instance_of::<PyInt>() || v.is_instance_of::<PyFloat>() || v.extract::<String>().is_ok()
    {
        return Ok(v.str()?.to_string());
    }
    Err(config_error(
        py,
        format!("{key} = {}: expected text, a number or a bool", v.repr()?),
    ))
}

#[pymethods]
impl PyPlannerSpec {
    #[new]
    #[pyo3(signature = (**fields))]
    fn new(py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let mut pairs: Vec<(String, String)> = Vec::new();
        if let Some(d) = fields {
            for (k, v) in d.iter() {
                let k: String = k.extract()?;
                if !v.is_none() {
                    pairs.push((text(py, &k, &v)?, k));
                }
            }
        }
        let inner = PlannerSpec::from_fields(pairs.iter().map(|(v, k)| (k.as_str(), v.as_str())))
            .map_err(|e| to_py(py, e))?;
        Ok(PyPlannerSpec { inner })
    }

    /// A short name for tables and plan headers, e.g. `learned+pnse+shield-lacam`.
    #[getter]
    fn name(&self) -> String {
        self.inner.name()
    }
    /// PNSE weights are read (the winner or the shield's tie-break).
    #[getter]
    fn needs_pnse(&self) -> bool {
        self.inner.needs_pnse()
    }
    /// Only the native engine runs it (the LaCAM shield, PNSE ties, --engine native).
    #[getter]
    fn needs_native(&self) -> bool {
        self.inner.needs_native()
    }

    /// Every field by name: the `planner` object of result files.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        spec_dict(py, &self.inner)
    }

    fn __repr__(&self) -> String {
        format!("PlannerSpec({})", self.inner.name())
    }
}

fn value<'py>(py: Python<'py>, v: Value) -> PyResult<Bound<'py, PyAny>> {
    Ok(match v {
        Value::Text(s) => s.into_pyobject(py)?.into_any(),
        Value::Bool(b) => PyBool::new(py, b).to_owned().into_any(),
        Value::Float(x) => x.into_pyobject(py)?.into_any(),
        Value::Int(n) => n.into_pyobject(py)?.into_any(),
        Value::Null => py.None().into_bound(py),
    })
}

fn spec_dict<'py>(py: Python<'py>, s: &PlannerSpec) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in s.fields() {
        d.set_item(k, value(py, v)?)?;
    }
    Ok(d)
}

/// The core's defaults of every planner field (`winner` is that of the default policy;
/// `default_winner` gives any policy's).
pub fn defaults<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
    spec_dict(py, &PlannerSpec::default())
}

/// The winner rule a policy gets when none is named (pnse for the intention network,
/// max-id otherwise).
#[pyfunction(name = "default_winner")]
pub fn py_default_winner(policy: &str) -> &'static str {
    default_winner(policy).name()
}

pub fn engines() -> Vec<(&'static str, &'static str)> {
    Engine::ALL.iter().map(|e| (e.name(), e.help())).collect()
}
