//! `python`: a sampler written in Python, run in an embedded CPython (PyO3).
//!
//! The config names a source file and a class; the plugin imports the file, builds the class
//! with the `[sampler.kwargs]` table as keyword arguments (and the instance's seed), and calls
//! its `propose(grid, history)`, `observe(observation)` and `estimate(grid)` with NumPy arrays
//! ([`convert`] packs them; `bridge.py` wraps them). What comes back is checked (a valid cell,
//! a finite `N × 3` estimate) and a Python exception becomes a plugin error that names the
//! exception, the `file:line` in the user's code and the traceback's last frames ([`interp`]).
//! docs/plugins.md, "Writing a sampler in Python", is the user's guide.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

pub mod convert;
pub mod interp;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use pyo3::prelude::*;
use pyo3::types::PyBytes;
use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

use convert::{HISTORY_COLUMNS, estimate_from, observation_row, pack_grid, pack_history};
use interp::{Bridge, BridgeError};

/// Config of [`PythonSampler`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct PythonConfig {
    /// The Python source file defining the class; relative paths from the working directory.
    pub module: String,
    /// The sampler class in `module`.
    pub class: String,
    /// Extra `sys.path` directories (relative paths from the working directory), first.
    pub python_path: Vec<String>,
    /// A virtual environment whose site-packages are importable; empty: `$VIRTUAL_ENV`, if set.
    pub venv: String,
    /// Keyword arguments of the class (`[sampler.kwargs]`): TOML numbers, strings, booleans,
    /// arrays and tables become Python's.
    pub kwargs: toml::Table,
}

/// A path from the config: absolute, or relative to the working directory.
fn resolve(path: &str) -> PathBuf {
    let p = Path::new(path);
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir().map_or_else(|_| p.to_path_buf(), |d| d.join(p))
    }
}

/// Whether `s` is a Python identifier (ASCII subset: letters, digits, `_`, not starting with
/// a digit).
fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    chars
        .next()
        .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// The user's module and the directories Python searches, from the config.
struct Paths {
    /// The module file.
    module: PathBuf,
    /// `sys.path` entries: the module's directory, then `python_path`.
    sys_path: Vec<String>,
    /// The directories whose frames count as the user's code in a traceback.
    roots: Vec<String>,
}

impl Paths {
    /// Checks `module`, `class` and `python_path` and resolves them.
    fn of(config: &PythonConfig) -> PluginResult<Self> {
        if config.module.is_empty() {
            return Err(PluginError::config(
                "module",
                "is required: the Python file defining the sampler class",
            ));
        }
        if !is_identifier(&config.class) {
            return Err(PluginError::config(
                "class",
                format!(
                    "must name the sampler class in `module`, got {:?}",
                    config.class
                ),
            ));
        }
        let module = resolve(&config.module);
        if !module.is_file() {
            return Err(PluginError::config(
                "module",
                format!("{} is not a file", module.display()),
            ));
        }
        let mut paths = Vec::new();
        for p in &config.python_path {
            let dir = resolve(p);
            if !dir.is_dir() {
                return Err(PluginError::config(
                    "python_path",
                    format!("{} is not a directory", dir.display()),
                ));
            }
            paths.push(dir.to_string_lossy().into_owned());
        }
        let module_dir = module
            .parent()
            .map(|d| d.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut roots = vec![module_dir.clone()];
        roots.extend(paths.iter().cloned());
        // The module's directory first, as for a script, so that it imports its siblings.
        paths.insert(0, module_dir);
        Ok(Paths {
            module,
            sys_path: paths,
            roots,
        })
    }
}

/// The site-packages of `venv` for the embedded Python `version`; with `named` (the config's
/// `venv`, not `$VIRTUAL_ENV`) a venv of another version is a config error, else a warning.
fn site_packages(
    venv: Option<&std::path::Path>,
    named: bool,
    version: &str,
) -> PluginResult<Vec<String>> {
    let mut site_dirs = Vec::new();
    if let Some(venv) = venv {
        let site = venv.join(format!("lib/python{version}/site-packages"));
        if site.is_dir() {
            site_dirs.push(site.to_string_lossy().into_owned());
        } else if named {
            return Err(PluginError::config(
                "venv",
                format!(
                    "{} has no lib/python{version}/site-packages: not a virtual environment of Python {version}, which this plugin embeds",
                    venv.display()
                ),
            ));
        } else {
            warn!(
                "python: VIRTUAL_ENV={} has no lib/python{version}/site-packages (the plugin embeds Python {version}); ignored",
                venv.display()
            );
        }
    }
    Ok(site_dirs)
}

/// The grid last handed to Python, so an unchanged grid is not rebuilt at every call.
struct GridCache {
    bytes: Vec<u8>,
    info: GridInfo,
    object: Py<PyAny>,
}

/// The sampler: a Python object and what the plugin needs to call and describe it.
pub struct PythonSampler {
    object: Py<PyAny>,
    bridge: &'static Bridge,
    /// `Class` as the config names it, for messages.
    class: String,
    /// Directories whose frames count as the user's code in a traceback.
    roots: Vec<String>,
    has_observe: bool,
    has_estimate: bool,
    grid: Option<GridCache>,
}

/// Distinguishes the modules of several instances (each trial imports the file afresh).
static MODULES: AtomicU64 = AtomicU64::new(0);

impl Plugin for PythonSampler {
    type Config = PythonConfig;
    const NAME: &'static str = "python";
    const DESCRIPTION: &'static str =
        "A sampler class written in Python (NumPy arrays), run in an embedded CPython";

    fn new(config: Self::Config, ctx: &Context) -> PluginResult<Self> {
        let Paths {
            module,
            sys_path: paths,
            roots,
        } = Paths::of(&config)?;
        let (venv, venv_key) = match config.venv.as_str() {
            "" => (std::env::var_os("VIRTUAL_ENV").map(PathBuf::from), false),
            v => (Some(resolve(v)), true),
        };
        interp::start().map_err(|e| PluginError::new(e.to_string()))?;
        Python::attach(|py| {
            let bridge = Bridge::get(py).map_err(|e| PluginError::new(e.to_string()))?;
            let raised = |e: &PyErr| bridge.exception(py, e, &roots);
            let version: String = bridge
                .python_version
                .call0(py)
                .and_then(|v| v.extract(py))
                .map_err(|e| PluginError::new(raised(&e).to_string()))?;
            let site_dirs = site_packages(venv.as_deref(), venv_key, &version)?;
            let numpy: String = bridge
                .setup
                .call1(py, (paths, site_dirs))
                .and_then(|v| v.extract(py))
                .map_err(|e| {
                    PluginError::config(
                        "venv",
                        format!(
                            "NumPy is not importable ({}): install numpy into a virtual environment and name it with `venv` (or set VIRTUAL_ENV)",
                            raised(&e)
                        ),
                    )
                })?;
            let stem: String = module
                .file_stem()
                .map(|s| s.to_string_lossy())
                .unwrap_or_default()
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            let name = format!(
                "seebelow_user_{stem}_{}",
                MODULES.fetch_add(1, Ordering::Relaxed)
            );
            let path = module.to_string_lossy().into_owned();
            let m = bridge
                .import_file
                .call1(py, (path.as_str(), name))
                .map_err(|e| {
                    PluginError::config("module", format!("importing {path} raised {}", raised(&e)))
                })?;
            let class = config.class.as_str();
            let cls = m.bind(py).getattr(class).map_err(|_| {
                PluginError::config("class", format!("{path} defines no `{class}`"))
            })?;
            if !cls.is_callable() {
                return Err(PluginError::config(
                    "class",
                    format!("`{class}` in {path} is not a class"),
                ));
            }
            let method = |name: &str| cls.getattr(name).is_ok_and(|m| m.is_callable());
            if !method("propose") {
                return Err(PluginError::config(
                    "class",
                    format!("`{class}` in {path} has no method `propose(grid, history)`"),
                ));
            }
            let (has_observe, has_estimate) = (method("observe"), method("estimate"));
            let kwargs = convert::table_to_py(py, &config.kwargs)
                .map_err(|e| PluginError::new(raised(&e).to_string()))?;
            let object = bridge
                .construct
                .call1(py, (&cls, kwargs, ctx.seed))
                .map_err(|e| {
                    PluginError::config(
                        "kwargs",
                        format!(
                            "`{class}(**kwargs, seed={})` raised {}",
                            ctx.seed,
                            raised(&e)
                        ),
                    )
                })?;
            info!(
                "python: `{class}` from {path} (Python {version}, NumPy {numpy}, seed {})",
                ctx.seed
            );
            Ok(PythonSampler {
                object,
                bridge,
                class: config.class.clone(),
                roots,
                has_observe,
                has_estimate,
                grid: None,
            })
        })
    }
}

impl PythonSampler {
    /// A plugin error for an exception raised in `Class.method`.
    fn raised(&self, py: Python<'_>, method: &str, err: &PyErr) -> PluginError {
        let e = BridgeError::Raised(self.bridge.exception(py, err, &self.roots));
        PluginError::new(format!("`{}.{method}` raised {e}", self.class))
    }

    /// A plugin error for a value `Class.method` returned that cannot be used.
    fn invalid(&self, method: &str, why: &str) -> PluginError {
        PluginError::new(format!("`{}.{method}` {why}", self.class))
    }

    /// The grid as a Python object, rebuilt only when the grid changed.
    fn grid_object(&mut self, py: Python<'_>, grid: &GridView<'_>) -> PyResult<Py<PyAny>> {
        let bytes = pack_grid(grid);
        if let Some(c) = &self.grid
            && c.info == grid.info
            && c.bytes == bytes
        {
            return Ok(c.object.clone_ref(py));
        }
        let i = grid.info;
        let (p, q) = (i.frame.position, i.frame.orientation);
        let object = self.bridge.make_grid.call1(
            py,
            (
                PyBytes::new(py, &bytes),
                grid.cells.len(),
                i.nu,
                i.nv,
                i.dx,
                i.dy,
                (p.x, p.y, p.z),
                (q.w, q.x, q.y, q.z),
            ),
        )?;
        self.grid = Some(GridCache {
            bytes,
            info: i,
            object: object.clone_ref(py),
        });
        Ok(object)
    }
}

impl Sampler for PythonSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        Python::attach(|py| {
            let bridge = self.bridge;
            let glue = |e: PyErr| PluginError::new(format!("python bridge: {e}"));
            let g = self.grid_object(py, grid).map_err(glue)?;
            let (cells, block) = pack_history(history);
            let h = bridge
                .make_history
                .call1(
                    py,
                    (
                        PyBytes::new(py, &cells),
                        PyBytes::new(py, &block),
                        history.len(),
                    ),
                )
                .map_err(glue)?;
            let value = self
                .object
                .call_method1(py, "propose", (g, h))
                .map_err(|e| self.raised(py, "propose", &e))?;
            convert::proposal_from(value.bind(py), grid)
                .map_err(|why| self.invalid("propose", &why))
        })
    }

    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        if !self.has_observe {
            return Ok(());
        }
        Python::attach(|py| {
            let row: [f64; HISTORY_COLUMNS] = observation_row(observation);
            let o = self
                .bridge
                .make_observation
                .call1(py, (observation.cell, row.to_vec()))
                .map_err(|e| PluginError::new(format!("python bridge: {e}")))?;
            self.object
                .call_method1(py, "observe", (o,))
                .map_err(|e| self.raised(py, "observe", &e))?;
            Ok(())
        })
    }

    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        if !self.has_estimate {
            return Ok(vec![CellEstimate::default(); grid.cells.len()]);
        }
        Python::attach(|py| {
            let glue = |e: PyErr| PluginError::new(format!("python bridge: {e}"));
            let g = self.grid_object(py, grid).map_err(glue)?;
            let value = self
                .object
                .call_method1(py, "estimate", (g,))
                .map_err(|e| self.raised(py, "estimate", &e))?;
            let (shape, data) = self
                .bridge
                .as_float_array
                .call1(py, (value,))
                .and_then(|t| t.extract::<(Option<Vec<usize>>, Py<PyAny>)>(py))
                .map_err(glue)?;
            let data = data.bind(py);
            let Some(shape) = shape else {
                let why: String = data.extract().unwrap_or_default();
                return Err(self.invalid("estimate", &format!("returned a {why}")));
            };
            let bytes = data.cast::<PyBytes>().map_err(|e| glue(e.into()))?;
            estimate_from(&shape, bytes.as_bytes(), grid.cells.len())
                .map_err(|why| self.invalid("estimate", &why))
        })
    }
}

impl Drop for PythonSampler {
    fn drop(&mut self) {
        // Released while attached, so the user's object is freed now (its `__del__` runs on
        // this thread) rather than queued in PyO3's pending pool.
        Python::attach(|py| {
            drop(std::mem::replace(&mut self.object, py.None()));
            drop(self.grid.take());
        });
    }
}

export_plugins!(sampler: PythonSampler);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_serialise_and_name_the_required_keys() {
        let text = toml::to_string(&PythonConfig::default()).unwrap();
        assert!(text.contains("module = \"\""), "{text}");
        assert!(text.contains("class = \"\""), "{text}");
        let e = PythonSampler::new(PythonConfig::default(), &Context::new(1, 0))
            .err()
            .unwrap();
        assert_eq!(e.key.as_deref(), Some("module"));
        let e = PythonSampler::new(
            PythonConfig {
                module: "x.py".into(),
                class: "1x".into(),
                ..PythonConfig::default()
            },
            &Context::new(1, 0),
        )
        .err()
        .unwrap();
        assert_eq!(e.key.as_deref(), Some("class"));
    }

    #[test]
    fn identifiers() {
        assert!(is_identifier("MySampler"));
        assert!(is_identifier("_S2"));
        assert!(!is_identifier(""));
        assert!(!is_identifier("2S"));
        assert!(!is_identifier("my.Sampler"));
    }
}
