//! The embedded interpreter: started once per process, its glue module (`bridge.py`), and
//! Python exceptions turned into located messages.
//!
//! The host opens plugin libraries with `RTLD_LOCAL`, so the libpython this library links is
//! not in the global symbol scope, and NumPy's C extensions (which, like every extension
//! module on Linux, do not link libpython but expect its symbols from the process) would fail
//! to import with "undefined symbol: PyExc_…". [`start`] therefore re-opens the already-loaded
//! libpython with `RTLD_GLOBAL | RTLD_NOLOAD` before initialising it.

use std::ffi::{CStr, CString, c_void};
use std::sync::OnceLock;

use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyList, PyModule, PyTuple};

/// Why the embedded Python could not be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum BridgeError {
    /// The interpreter could not be started.
    #[error("cannot start the embedded Python: {0}")]
    Startup(String),
    /// Python code raised an exception.
    #[error("{0}")]
    Raised(PythonException),
}

/// A Python exception, described for a plugin error.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PythonException {
    /// The exception's type (`ValueError`, `numpy.linalg.LinAlgError` …).
    pub kind: String,
    /// `str(exception)`.
    pub message: String,
    /// `file:line` of the innermost frame in the user's code (else the innermost frame).
    pub location: Option<(String, u32)>,
    /// The traceback's last frames, as Python formats them.
    pub traceback: String,
}

impl std::fmt::Display for PythonException {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if let Some((file, line)) = &self.location {
            write!(f, "{file}:{line}: ")?;
        }
        write!(f, "{}", self.kind)?;
        if !self.message.is_empty() {
            write!(f, ": {}", self.message)?;
        }
        if !self.traceback.is_empty() {
            write!(
                f,
                "\ntraceback (most recent call last):\n{}",
                self.traceback
            )?;
        }
        Ok(())
    }
}

/// How many traceback frames an error message shows.
const TRACEBACK_FRAMES: usize = 4;

/// Makes the libpython that holds `Py_InitializeEx` global, so that extension modules
/// resolve their Python symbols.
fn promote_libpython() -> Result<(), String> {
    let symbol = pyo3::ffi::Py_InitializeEx as *const c_void;
    // SAFETY: `Dl_info` is plain data (pointers and integers); all-zero is a valid value.
    let mut info: libc::Dl_info = unsafe { std::mem::zeroed() };
    // SAFETY: `dladdr` only reads the address and writes `info`, a valid out-pointer.
    let found = unsafe { libc::dladdr(symbol, &mut info) };
    if found == 0 || info.dli_fname.is_null() {
        return Err("cannot find the libpython this plugin is linked with (dladdr)".into());
    }
    // SAFETY: `dli_fname` is a NUL-terminated path owned by the dynamic linker, valid while
    // the library stays loaded (for the life of the process: it is never closed).
    let handle = unsafe {
        libc::dlopen(
            info.dli_fname,
            libc::RTLD_NOW | libc::RTLD_GLOBAL | libc::RTLD_NOLOAD,
        )
    };
    if handle.is_null() {
        // SAFETY: both pointers are NUL-terminated C strings (or null, checked) owned by libc.
        let (file, why) = unsafe {
            let why = libc::dlerror();
            (
                CStr::from_ptr(info.dli_fname)
                    .to_string_lossy()
                    .into_owned(),
                if why.is_null() {
                    String::from("unknown error")
                } else {
                    CStr::from_ptr(why).to_string_lossy().into_owned()
                },
            )
        };
        return Err(format!("cannot make {file} global: {why}"));
    }
    // The handle is kept open on purpose: libpython is never unloaded.
    Ok(())
}

/// Starts the interpreter once per process (later calls return the first outcome).
pub fn start() -> Result<(), BridgeError> {
    static STARTED: OnceLock<Result<(), String>> = OnceLock::new();
    STARTED
        .get_or_init(|| {
            // SAFETY: `Py_IsInitialized` may be called at any time, before initialisation too.
            if unsafe { pyo3::ffi::Py_IsInitialized() } == 0 {
                promote_libpython()?;
            }
            // Signal handlers are not installed (`Py_InitializeEx(0)`): the host keeps its own.
            Python::initialize();
            Ok(())
        })
        .clone()
        .map_err(BridgeError::Startup)
}

/// The glue functions of `bridge.py`, imported once.
pub struct Bridge {
    /// `setup(paths, site_dirs) -> numpy version`.
    pub setup: Py<PyAny>,
    /// `python_version() -> "X.Y"`.
    pub python_version: Py<PyAny>,
    /// `import_file(path, name) -> module`.
    pub import_file: Py<PyAny>,
    /// `construct(cls, kwargs, seed) -> object`.
    pub construct: Py<PyAny>,
    /// `make_grid(cells, n, nu, nv, dx, dy, position, orientation) -> namespace`.
    pub make_grid: Py<PyAny>,
    /// `make_history(cells, block, n) -> dict`.
    pub make_history: Py<PyAny>,
    /// `make_observation(cell, row) -> dict`.
    pub make_observation: Py<PyAny>,
    /// `as_float_array(obj) -> (shape, bytes) | (None, why)`.
    pub as_float_array: Py<PyAny>,
    /// `describe(exc, tb, roots, limit) -> (type, message, file, line, text)`.
    describe: Py<PyAny>,
}

/// The bridge's source, compiled into the library.
const BRIDGE_SOURCE: &str = include_str!("bridge.py");

impl Bridge {
    /// The process's bridge (imported at the first call).
    pub fn get(py: Python<'_>) -> Result<&'static Bridge, BridgeError> {
        static BRIDGE: PyOnceLock<Bridge> = PyOnceLock::new();
        BRIDGE.get_or_try_init(py, || {
            let raised = |e: PyErr| BridgeError::Raised(plain(py, &e));
            let code = CString::new(BRIDGE_SOURCE)
                .map_err(|e| BridgeError::Startup(format!("bridge source: {e}")))?;
            let m = PyModule::from_code(py, &code, c"seebelow_bridge.py", c"_seebelow_bridge")
                .map_err(raised)?;
            let f = |name: &str| m.getattr(name).map(Bound::unbind).map_err(raised);
            Ok(Bridge {
                setup: f("setup")?,
                python_version: f("python_version")?,
                import_file: f("import_file")?,
                construct: f("construct")?,
                make_grid: f("make_grid")?,
                make_history: f("make_history")?,
                make_observation: f("make_observation")?,
                as_float_array: f("as_float_array")?,
                describe: f("describe")?,
            })
        })
    }

    /// Describes `err`, locating it in the innermost frame under one of `roots`.
    pub fn exception(&self, py: Python<'_>, err: &PyErr, roots: &[String]) -> PythonException {
        let described = (|| -> PyResult<PythonException> {
            let roots = PyList::new(py, roots)?;
            let t = self.describe.call1(
                py,
                (err.value(py), err.traceback(py), roots, TRACEBACK_FRAMES),
            )?;
            let t = t.bind(py).cast::<PyTuple>()?;
            let file: Option<String> = t.get_item(2)?.extract()?;
            let line: Option<u32> = t.get_item(3)?.extract()?;
            Ok(PythonException {
                kind: t.get_item(0)?.extract()?,
                message: t.get_item(1)?.extract()?,
                location: file.zip(line),
                traceback: t.get_item(4)?.extract()?,
            })
        })();
        described.unwrap_or_else(|_| plain(py, err))
    }
}

/// An exception described without the bridge: type and message only.
fn plain(py: Python<'_>, err: &PyErr) -> PythonException {
    let kind = err
        .get_type(py)
        .name()
        .map_or_else(|_| "exception".to_string(), |n| n.to_string());
    let message = err
        .value(py)
        .str()
        .map_or_else(|_| String::new(), |s| s.to_string());
    PythonException {
        kind,
        message,
        location: None,
        traceback: String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exception_is_located_in_the_users_file() {
        start().unwrap();
        let dir = std::env::temp_dir().join(format!("seebelow-py-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("boom.py");
        std::fs::write(
            &file,
            "def helper(x):\n    return 1 / x\n\ndef outer():\n    return helper(0)\n",
        )
        .unwrap();
        Python::attach(|py| {
            let b = Bridge::get(py).unwrap();
            let m = b
                .import_file
                .call1(py, (file.to_str().unwrap(), "seebelow_test_boom"))
                .unwrap();
            let err = m.call_method0(py, "outer").unwrap_err();
            let e = b.exception(py, &err, &[dir.to_string_lossy().into_owned()]);
            assert_eq!(e.kind, "ZeroDivisionError");
            assert_eq!(e.message, "division by zero");
            assert_eq!(e.location, Some((file.to_string_lossy().into_owned(), 2)));
            let text = e.to_string();
            assert!(
                text.starts_with(&format!(
                    "{}:2: ZeroDivisionError: division by zero\ntraceback",
                    file.display()
                )),
                "{text}"
            );
            assert!(text.contains("line 5, in outer"), "{text}");
            assert!(text.contains("return 1 / x"), "{text}");
        });
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
