//! dpcn._core: thin PyO3 bindings of dpcn-core. Owns no logic: checks buffers,
//! releases the GIL around core work, maps errors. The Python package wraps it.
//!
//! Table of contents (mirrors the core):
mod buffers; // numpy argument checks -> slices (dtype, contiguity, shape, aliasing)
mod error; // core Error -> Python exceptions; `run` (GIL released, panics caught)
mod instance; // Instance, Source, read_map
mod nets; // NativeIntention, NativePnse, NativePlanner: inference without torch
mod planner; // PlannerSpec: the planner's configuration, checked by the core
mod world; // World: the batched envs

use dpcn_core::negotiate::{Mode, WinnerRule};
use pyo3::prelude::*;
use pyo3::types::IntoPyDict;

/// Panics inside a core call, to prove a Rust panic surfaces as DpcnError.
#[pyfunction]
fn _debug_panic(py: Python<'_>) -> PyResult<()> {
    error::run(py, || -> dpcn_core::Result<()> {
        panic!("_debug_panic was called")
    })
}

/// The paper's step limit T for a height x width map (256, 512 from 100 a side, 1024
/// above 150).
#[pyfunction]
fn default_max_steps(height: usize, width: usize) -> u32 {
    dpcn_core::world::default_max_steps(height, width)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    error::register(m)?;
    m.add_class::<world::PyWorld>()?;
    m.add_class::<instance::PyInstance>()?;
    m.add_class::<instance::PySource>()?;
    m.add_class::<nets::PyNativeIntention>()?;
    m.add_class::<nets::PyNativePnse>()?;
    m.add_class::<nets::PyNativePlanner>()?;
    m.add_class::<planner::PyPlannerSpec>()?;
    m.add_function(wrap_pyfunction!(planner::py_default_winner, m)?)?;
    m.add("PLANNER_DEFAULTS", planner::defaults(m.py())?)?;
    m.add(
        "ENGINES",
        planner::engines().iter().map(|e| e.0).collect::<Vec<_>>(),
    )?;
    m.add("ENGINE_HELP", planner::engines().into_py_dict(m.py())?)?;
    m.add_function(wrap_pyfunction!(instance::read_map, m)?)?;
    m.add_function(wrap_pyfunction!(instance::read_pogema_maps, m)?)?;
    m.add_function(wrap_pyfunction!(instance::read_pogema_spec, m)?)?;
    m.add_function(wrap_pyfunction!(instance::check_sizes, m)?)?;
    m.add_function(wrap_pyfunction!(_debug_panic, m)?)?;
    m.add_function(wrap_pyfunction!(error::watch_interrupts, m)?)?;
    m.add("OBS_CHANNELS", dpcn_core::obs::OBS_CHANNELS)?;
    m.add(
        "DIST_MEMORY_DEFAULT",
        dpcn_core::limits::DEFAULT_DIST_MEMORY,
    )?;
    m.add("VEC_LEN", dpcn_core::obs::VEC_LEN)?;
    m.add("NUM_ACTIONS", dpcn_core::grid::NUM_ACTIONS)?;
    m.add("MAX_SET", dpcn_core::negotiate::MAX_SET)?;
    // Metric names (the eval names): episode-record columns and summary keys.
    m.add(
        "EPISODE_FIELDS",
        dpcn_core::metrics::EpisodeRecord::FIELDS.to_vec(),
    )?;
    m.add("SUMMARY_FIELDS", dpcn_core::metrics::Summary::keys())?;
    // Winner rules and modes: the one list CLIs, the schema and help texts read.
    let names = |rules: &[WinnerRule]| rules.iter().map(|r| r.name()).collect::<Vec<_>>();
    let fixed: Vec<WinnerRule> = WinnerRule::ALL
        .into_iter()
        .filter(|r| r.is_fixed())
        .collect();
    m.add("WINNER_RULES", names(&WinnerRule::ALL))?;
    m.add("FIXED_WINNER_RULES", names(&fixed))?;
    let help: Vec<(&str, &str)> = WinnerRule::ALL
        .iter()
        .map(|r| (r.name(), r.help()))
        .collect();
    m.add("WINNER_HELP", help.into_py_dict(m.py())?)?;
    let shields = dpcn_core::shield::Shield::ALL;
    m.add(
        "SHIELDS",
        shields.iter().map(|s| s.name()).collect::<Vec<_>>(),
    )?;
    let help: Vec<(&str, &str)> = shields.iter().map(|s| (s.name(), s.help())).collect();
    m.add("SHIELD_HELP", help.into_py_dict(m.py())?)?;
    let ties = dpcn_core::shield::ShieldTies::ALL;
    m.add(
        "SHIELD_TIES",
        ties.iter().map(|s| s.name()).collect::<Vec<_>>(),
    )?;
    let help: Vec<(&str, &str)> = ties.iter().map(|s| (s.name(), s.help())).collect();
    m.add("SHIELD_TIES_HELP", help.into_py_dict(m.py())?)?;
    m.add(
        "MODES",
        Mode::ALL.iter().map(|m| m.name()).collect::<Vec<_>>(),
    )?;
    let help: Vec<(&str, &str)> = Mode::ALL.iter().map(|m| (m.name(), m.help())).collect();
    m.add("MODE_HELP", help.into_py_dict(m.py())?)?;
    let guidance = dpcn_core::obs::Guidance::ALL;
    m.add(
        "GUIDANCE",
        guidance.iter().map(|g| g.name()).collect::<Vec<_>>(),
    )?;
    let help: Vec<(&str, &str)> = guidance.iter().map(|g| (g.name(), g.help())).collect();
    m.add("GUIDANCE_HELP", help.into_py_dict(m.py())?)?;
    // Layout of the buffers: named observation channels and vector fields, action deltas.
    m.add(
        "OBS_CHANNEL_NAMES",
        dpcn_core::obs::OBS_CHANNEL_NAMES.to_vec(),
    )?;
    m.add("VEC_FIELD_NAMES", dpcn_core::obs::VEC_FIELD_NAMES.to_vec())?;
    m.add("ACTION_DELTAS", dpcn_core::grid::ACTION_DELTA.to_vec())?;
    m.add_function(wrap_pyfunction!(default_max_steps, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
