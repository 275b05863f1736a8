//! The one place core errors become Python exceptions, and the one helper that runs
//! core work: GIL released, panics caught (a Rust panic must never abort Python).
//!
//! | core `Error`  | Python                                             |
//! |---------------|----------------------------------------------------|
//! | `Parse`       | `MapFormatError(DpcnError, ValueError)`            |
//! | `Config`      | `ConfigError(DpcnError, ValueError)`               |
//! | `Shape`       | `ShapeError(DpcnError, ValueError)`                |
//! | `Value`       | `ShapeError(DpcnError, ValueError)`                |
//! | `Infeasible`  | `InfeasibleError(DpcnError, ValueError)`           |
//! | `CallOrder`   | `CallOrderError(DpcnError, RuntimeError)`          |
//! | `Io`          | `FileNotFoundError` (not found) or `OSError`       |
//! | a panic       | `DpcnError("internal error (Rust panic): ...")`    |
//!
//! Messages are the core's `Display` strings: they already name file:line, the
//! field, or the buffer.

use std::panic::{catch_unwind, AssertUnwindSafe};

use dpcn_core::{interrupt, Error};
use pyo3::exceptions::{PyException, PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyTuple, PyType};

/// The exception classes, created once per interpreter by `register`.
struct Exceptions {
    dpcn: Py<PyType>,
    map_format: Py<PyType>,
    config: Py<PyType>,
    shape: Py<PyType>,
    infeasible: Py<PyType>,
    call_order: Py<PyType>,
}

static EXCEPTIONS: PyOnceLock<Exceptions> = PyOnceLock::new();

/// `type(name, bases, {"__module__": "dpcn._core", "__doc__": doc})`: the exception
/// macros of pyo3 take one base only, and these need two (DpcnError and ValueError).
fn new_class<'py>(
    py: Python<'py>,
    name: &str,
    bases: Bound<'py, PyTuple>,
    doc: &str,
) -> PyResult<Py<PyType>> {
    let ns = PyDict::new(py);
    ns.set_item("__module__", "dpcn._core")?;
    ns.set_item("__doc__", doc)?;
    let ty = py.get_type::<PyType>().call1((name, bases, ns))?;
    Ok(ty.cast_into::<PyType>()?.unbind())
}

fn exceptions(py: Python<'_>) -> PyResult<&Exceptions> {
    EXCEPTIONS.get_or_try_init(py, || {
        let dpcn = new_class(
            py,
            "DpcnError",
            PyTuple::new(py, [py.get_type::<PyException>()])?,
            "Base class of every error raised by dpcn's engine.",
        )?;
        let sub = |name: &str, doc: &str| {
            let bases = PyTuple::new(
                py,
                [dpcn.bind(py).clone(), py.get_type::<PyValueError>()],
            )?;
            new_class(py, name, bases, doc)
        };
        Ok::<_, PyErr>(Exceptions {
            map_format: sub(
                "MapFormatError",
                "A malformed .map/.scen file or ASCII map; the message names file:line.",
            )?,
            config: sub(
                "ConfigError",
                "An impossible configuration (even fov, more agents than free cells, ...).",
            )?,
            shape: sub(
                "ShapeError",
                "A buffer of the wrong shape, or a bad value inside one (NaN, winner out of range).",
            )?,
            infeasible: sub(
                "InfeasibleError",
                "A joint plan that breaks a MAPF rule.",
            )?,
            call_order: new_class(
                py,
                "CallOrderError",
                PyTuple::new(
                    py,
                    [dpcn.bind(py).clone(), py.get_type::<PyRuntimeError>()],
                )?,
                "A call made out of order (step() before intend(), ...); the message says what to call first.",
            )?,
            dpcn,
        })
    })
}

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    let e = exceptions(py)?;
    for ty in [
        &e.dpcn,
        &e.map_format,
        &e.config,
        &e.shape,
        &e.infeasible,
        &e.call_order,
    ] {
        let ty = ty.bind(py);
        m.add(ty.name()?, ty)?;
    }
    Ok(())
}

fn raise(py: Python<'_>, pick: fn(&Exceptions) -> &Py<PyType>, msg: String) -> PyErr {
    match exceptions(py) {
        Ok(e) => PyErr::from_type(pick(e).bind(py).clone(), msg),
        Err(err) => err,
    }
}

/// A `ShapeError` raised by the binding itself (numpy shape checks).
pub fn shape_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, |e| &e.shape, msg)
}

/// A `ConfigError` raised by the binding itself (argument parsing).
pub fn config_error(py: Python<'_>, msg: String) -> PyErr {
    raise(py, |e| &e.config, msg)
}

/// Core error -> Python exception.
pub fn to_py(py: Python<'_>, err: Error) -> PyErr {
    let msg = err.to_string();
    match err {
        Error::Parse { .. } => raise(py, |e| &e.map_format, msg),
        Error::Config { .. } => raise(py, |e| &e.config, msg),
        Error::Shape { .. } | Error::Value { .. } => raise(py, |e| &e.shape, msg),
        Error::Infeasible(_) => raise(py, |e| &e.infeasible, msg),
        Error::CallOrder(_) => raise(py, |e| &e.call_order, msg),
        Error::Io { file, source } => {
            // OSError(errno, strerror, filename) fills .errno and .filename, and
            // Python picks the subclass (FileNotFoundError, PermissionError, ...).
            let not_found = source.kind() == std::io::ErrorKind::NotFound;
            match source.raw_os_error() {
                Some(code) => {
                    let text = std::io::Error::from_raw_os_error(code).to_string();
                    let strerror = match text.find(" (os error") {
                        Some(i) => text[..i].to_string(),
                        None => text,
                    };
                    PyOSError::new_err((code, strerror, file))
                }
                None if not_found => PyFileNotFoundError::new_err(msg),
                None => PyOSError::new_err(msg),
            }
        }
    }
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "unknown panic payload".to_string()
    }
}

/// Run core work with the GIL released and panics caught; map the result.
///
/// Every binding method calls the core through here. A panic (a bug in the core,
/// never an expected outcome) becomes `DpcnError`; the object it happened in may be
/// left mid-update, so the message says to rebuild it. A stop asked for by a signal
/// (`watch_interrupts`) ends the searches inside; Python's handler for that signal
/// then runs here (Ctrl-C: KeyboardInterrupt), so the cut-short result is never
/// returned as if it were whole.
pub fn run<T, F>(py: Python<'_>, f: F) -> PyResult<T>
where
    F: FnOnce() -> dpcn_core::Result<T> + Send,
    T: Send,
{
    // A request left from a signal Python already handled is stale; one whose handler
    // is still pending raises here.
    if interrupt::clear() {
        py.check_signals()?;
    }
    let result = py.detach(|| catch_unwind(AssertUnwindSafe(f)));
    if interrupt::clear() {
        py.check_signals()?;
    }
    match result {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(py, e)),
        Err(payload) => Err(raise(
            py,
            |e| &e.dpcn,
            format!(
                "internal error (Rust panic): {}; the object may be inconsistent, rebuild it",
                panic_message(payload.as_ref())
            ),
        )),
    }
}

/// Take the read end `fd` of the pipe that Python's `signal.set_wakeup_fd` writes to
/// (one byte, the signal's number, as soon as a signal arrives, even while the main
/// thread is inside the core with the GIL released) and watch it from a thread: SIGINT
/// or SIGTERM asks every running search to stop (`interrupt::request`). The thread ends
/// when the write end is closed. Python's own handlers cannot act before the core
/// returns; this is how a long LaCAM search sees Ctrl-C at once.
#[pyfunction]
pub fn watch_interrupts(fd: i32) -> PyResult<()> {
    if fd < 0 {
        return Err(PyValueError::new_err(format!(
            "watch_interrupts: fd = {fd}: expected an open file descriptor"
        )));
    }
    #[cfg(unix)]
    {
        use std::io::Read;
        use std::os::fd::FromRawFd;
        const SIGINT: u8 = 2;
        const SIGTERM: u8 = 15;
        // SAFETY: the caller hands `fd` over (the read end of a pipe it made and no
        // longer uses); this File is its one owner and closes it.
        let mut pipe = unsafe { std::fs::File::from_raw_fd(fd) };
        std::thread::Builder::new()
            .name("dpcn-interrupts".into())
            .spawn(move || {
                let mut buf = [0u8; 64];
                loop {
                    match pipe.read(&mut buf) {
                        Ok(0) => break,
                        Ok(k) => {
                            if buf[..k].iter().any(|&b| b == SIGINT || b == SIGTERM) {
                                interrupt::request();
                            }
                        }
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(_) => break,
                    }
                }
            })
            .map_err(|e| PyOSError::new_err(format!("watch_interrupts: {e}")))?;
    }
    Ok(())
}
