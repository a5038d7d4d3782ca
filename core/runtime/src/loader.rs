//! Finding, loading and checking plugin libraries.
//!
//! Libraries are found by file name (`libseebelow_plugin_*.so` on Linux, the platform's
//! equivalent elsewhere) in the search directories, or named explicitly with `library = "…"`.
//! The ABI version is read first, through a symbol whose signature never changes. A loaded
//! library is kept for the life of the process: it is never unloaded while anything from it
//! could still be in use.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use seebelow_sdk::Role;
use seebelow_sdk::abi::{self, AbiStr, HostApi, LibraryDescriptor, PluginDescriptor};
use sha2::{Digest, Sha256};

use crate::error::LoadError;

/// File-name prefix of plugin libraries found by scanning.
pub const LIBRARY_PREFIX: &str = "seebelow_plugin_";
/// Environment variable with extra search directories (`:`-separated).
pub const PATH_ENV: &str = "SEEBELOW_PLUGIN_PATH";

/// A loaded plugin library.
pub struct Library {
    /// Where it was loaded from.
    pub path: PathBuf,
    /// Its crate name.
    pub name: String,
    /// The SDK version it was built with.
    pub sdk_version: String,
    /// sha256 of the file, hex.
    pub sha256: String,
    /// The plugins it exports.
    pub plugins: Vec<PluginInfo>,
    descriptor: *const LibraryDescriptor,
    _lib: libloading::Library,
}

// SAFETY: the descriptor points to immutable data inside the library, which stays loaded.
unsafe impl Send for Library {}
// SAFETY: as above; nothing behind the pointer is mutated.
unsafe impl Sync for Library {}

impl Library {
    /// The library's descriptor.
    pub(crate) fn descriptor(&self) -> &LibraryDescriptor {
        // SAFETY: valid for as long as the library is loaded, i.e. as long as `self`.
        unsafe { &*self.descriptor }
    }
}

/// One plugin a library exports.
#[derive(Clone)]
pub struct PluginInfo {
    /// Name used in experiment files.
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Its version.
    pub version: String,
    /// One-line description.
    pub description: String,
    /// Default config, TOML.
    pub default_config: String,
    /// Index in the library's plugin table.
    pub(crate) index: usize,
    /// Path of the library that exports it.
    pub library_path: PathBuf,
}

impl PluginInfo {
    /// The plugin's descriptor inside `lib`.
    pub(crate) fn descriptor<'a>(&self, lib: &'a Library) -> &'a PluginDescriptor {
        // SAFETY: index was checked against the plugin table at load.
        unsafe { &lib.descriptor().plugins.as_slice()[self.index] }
    }
}

unsafe extern "C" fn host_log(level: u32, target: AbiStr, message: AbiStr) {
    let run = || {
        // SAFETY: the plugin keeps both strings alive for the call.
        let (target, message) = unsafe { (target.as_str(), message.as_str()) };
        match level {
            abi::level::ERROR => tracing::error!(target: "plugin", module = %target, "{message}"),
            abi::level::WARN => tracing::warn!(target: "plugin", module = %target, "{message}"),
            abi::level::INFO => tracing::info!(target: "plugin", module = %target, "{message}"),
            abi::level::DEBUG => tracing::debug!(target: "plugin", module = %target, "{message}"),
            _ => tracing::trace!(target: "plugin", module = %target, "{message}"),
        }
    };
    // Never unwind into the plugin.
    let _ = std::panic::catch_unwind(run);
}

static HOST_API: HostApi = HostApi {
    abi_version: abi::ABI_VERSION,
    log: host_log,
};

fn cache() -> &'static Mutex<HashMap<PathBuf, Arc<Library>>> {
    static CACHE: OnceLock<Mutex<HashMap<PathBuf, Arc<Library>>>> = OnceLock::new();
    CACHE.get_or_init(Default::default)
}

/// True when a file name looks like a scanned plugin library.
pub fn is_plugin_file(name: &str) -> bool {
    let stem = name
        .strip_suffix(std::env::consts::DLL_SUFFIX)
        .unwrap_or("");
    let stem = stem
        .strip_prefix(std::env::consts::DLL_PREFIX)
        .unwrap_or(stem);
    stem.starts_with(LIBRARY_PREFIX)
}

/// Loads (or returns the already loaded) library at `path`, checking its ABI version.
pub fn load_library(path: &Path) -> Result<Arc<Library>, LoadError> {
    let canonical = path.canonicalize().map_err(|e| LoadError::Open {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mut cache = cache().lock().unwrap_or_else(|p| p.into_inner());
    if let Some(lib) = cache.get(&canonical) {
        return Ok(lib.clone());
    }
    let lib = Arc::new(open(&canonical)?);
    cache.insert(canonical, lib.clone());
    Ok(lib)
}

fn open(path: &Path) -> Result<Library, LoadError> {
    let bytes = std::fs::read(path).map_err(|e| LoadError::Open {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let sha256 = hex(&Sha256::digest(&bytes));
    // SAFETY: loading a library runs its initialisers; seebelow plugins have none beyond std's.
    let lib = unsafe { libloading::Library::new(path) }.map_err(|e| LoadError::Open {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    // SAFETY: the version symbol's signature is fixed for all ABI versions.
    let version_fn =
        unsafe { lib.get::<abi::AbiVersionFn>(abi::ABI_VERSION_SYMBOL) }.map_err(|_| {
            LoadError::NotAPlugin {
                path: path.to_path_buf(),
                symbol: abi::ABI_VERSION_SYMBOL,
            }
        })?;
    // SAFETY: as above.
    let found = unsafe { version_fn() };
    if found != abi::ABI_VERSION {
        return Err(LoadError::AbiMismatch {
            path: path.to_path_buf(),
            found,
            expected: abi::ABI_VERSION,
        });
    }
    // SAFETY: the ABI version matches, so the symbol has this signature.
    let library_fn = unsafe { lib.get::<abi::LibraryFn>(abi::LIBRARY_SYMBOL) }.map_err(|_| {
        LoadError::NotAPlugin {
            path: path.to_path_buf(),
            symbol: abi::LIBRARY_SYMBOL,
        }
    })?;
    // SAFETY: as above; the plugin side catches panics in descriptor construction? It cannot
    // unwind through extern "C" (that aborts), so a descriptor that panics aborts loudly.
    let descriptor = unsafe { library_fn() };
    // SAFETY: non-null descriptors point to static data of the library.
    let d = unsafe { descriptor.as_ref() }.ok_or_else(|| LoadError::Malformed {
        path: path.to_path_buf(),
        message: "null library descriptor".into(),
    })?;
    if d.abi_version != abi::ABI_VERSION {
        return Err(LoadError::AbiMismatch {
            path: path.to_path_buf(),
            found: d.abi_version,
            expected: abi::ABI_VERSION,
        });
    }
    // SAFETY: HOST_API is a static.
    unsafe { (d.set_host)(&HOST_API) };
    let mut plugins = Vec::new();
    // SAFETY: the plugin table is static data of the library.
    for (index, p) in unsafe { d.plugins.as_slice() }.iter().enumerate() {
        let role = Role::from_code(p.role).ok_or_else(|| LoadError::Malformed {
            path: path.to_path_buf(),
            message: format!("plugin {index} has unknown role code {}", p.role),
        })?;
        // SAFETY: descriptor strings are static data of the library.
        let s = |a: &AbiStr| unsafe { a.as_str() }.into_owned();
        if p.vtable.is_null() {
            return Err(LoadError::Malformed {
                path: path.to_path_buf(),
                message: format!("plugin `{}` has no function table", s(&p.name)),
            });
        }
        plugins.push(PluginInfo {
            name: s(&p.name),
            role,
            version: s(&p.version),
            description: s(&p.description),
            default_config: s(&p.default_config),
            index,
            library_path: path.to_path_buf(),
        });
    }
    // SAFETY: static strings of the library.
    let (name, sdk_version) = unsafe {
        (
            d.library_name.as_str().into_owned(),
            d.sdk_version.as_str().into_owned(),
        )
    };
    Ok(Library {
        path: path.to_path_buf(),
        name,
        sdk_version,
        sha256,
        plugins,
        descriptor,
        _lib: lib,
    })
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The default search directories: `$SEEBELOW_PLUGIN_PATH`, then the executable's directory
/// (its parent instead when the executable sits in cargo's `deps/`), then `<exe>/../lib/seebelow`.
pub fn default_dirs() -> Vec<PathBuf> {
    let mut dirs = Vec::new();
    if let Some(p) = std::env::var_os(PATH_ENV) {
        dirs.extend(std::env::split_paths(&p));
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        // cargo's deps/ holds copies of the libraries in its parent: search the parent only.
        match dir.parent() {
            Some(parent) if dir.file_name().is_some_and(|n| n == "deps") => {
                dirs.push(parent.to_path_buf());
            }
            _ => dirs.push(dir.to_path_buf()),
        }
        if let Some(prefix) = dir.parent() {
            dirs.push(prefix.join("lib").join("seebelow"));
        }
    }
    dirs
}

/// All plugins found in a set of directories.
#[derive(Default)]
pub struct Registry {
    /// Loaded libraries, in scan order.
    pub libraries: Vec<Arc<Library>>,
    /// Libraries that could not be used, with the reason.
    pub skipped: Vec<String>,
}

impl Registry {
    /// Scans `dirs` (missing directories are ignored) for plugin libraries.
    pub fn scan(dirs: &[PathBuf]) -> Self {
        let mut reg = Registry::default();
        let mut seen = std::collections::HashSet::new();
        for dir in dirs {
            let Ok(entries) = std::fs::read_dir(dir) else {
                continue;
            };
            let mut files: Vec<PathBuf> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(is_plugin_file)
                })
                .collect();
            files.sort();
            for f in files {
                let key = f.canonicalize().unwrap_or(f.clone());
                if !seen.insert(key) {
                    continue;
                }
                match load_library(&f) {
                    // The same file under another name (a hard link, a copy) is one library.
                    Ok(lib) if reg.libraries.iter().any(|l| l.sha256 == lib.sha256) => {}
                    Ok(lib) => reg.libraries.push(lib),
                    Err(e) => reg.skipped.push(e.to_string()),
                }
            }
        }
        reg
    }

    /// Every plugin, with its library.
    pub fn plugins(&self) -> impl Iterator<Item = (&PluginInfo, &Arc<Library>)> {
        self.libraries
            .iter()
            .flat_map(|l| l.plugins.iter().map(move |p| (p, l)))
    }

    /// Finds the plugin `name` for `role`, in an explicit library or among the scanned ones.
    pub fn resolve(
        &self,
        role: Role,
        name: &str,
        library: Option<&Path>,
    ) -> Result<(PluginInfo, Arc<Library>), LoadError> {
        if let Some(path) = library {
            let lib = load_library(path)?;
            return pick(role, name, lib.plugins.iter().map(|p| (p, &lib)), &[]);
        }
        pick(role, name, self.plugins(), &self.skipped)
    }
}

fn pick<'a>(
    role: Role,
    name: &str,
    plugins: impl Iterator<Item = (&'a PluginInfo, &'a Arc<Library>)>,
    skipped: &[String],
) -> Result<(PluginInfo, Arc<Library>), LoadError> {
    let mut found: Option<(PluginInfo, Arc<Library>)> = None;
    let mut available = Vec::new();
    for (p, lib) in plugins {
        if p.role == role {
            available.push(p.name.clone());
        }
        if p.name != name {
            continue;
        }
        if let Some((_, first)) = &found {
            // Directories are searched in priority order: a later one's plugin is shadowed,
            // but two libraries in one directory claiming a name is a conflict.
            if first.path.parent() == lib.path.parent() {
                return Err(LoadError::Duplicate {
                    name: name.to_string(),
                    first: first.path.clone(),
                    second: lib.path.clone(),
                });
            }
            tracing::debug!(
                "plugin `{name}` in {} is shadowed by {}",
                lib.path.display(),
                first.path.display()
            );
            continue;
        }
        found = Some((p.clone(), lib.clone()));
    }
    match found {
        Some((p, _)) if p.role != role => Err(LoadError::WrongRole {
            name: name.to_string(),
            expected: role,
            actual: p.role,
        }),
        Some(f) => Ok(f),
        None => {
            available.sort();
            available.dedup();
            Err(LoadError::NotFound {
                name: name.to_string(),
                role,
                available,
                skipped: skipped.to_vec(),
            })
        }
    }
}
