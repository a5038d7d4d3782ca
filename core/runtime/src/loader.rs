//! Finding, loading and checking plugin libraries.
//!
//! Libraries are found by file name (`libseebelow_plugin_*.so` on Linux, the platform's
//! equivalent elsewhere) in the search directories, or named explicitly with `library = "…"`.
//! Before a file is handed to the dynamic loader its ELF headers are checked against its length
//! ([`check_elf`]): a truncated or corrupt copy would otherwise be mapped past its end and kill
//! the process with SIGBUS on first touch. The ABI version is read first, through a symbol whose
//! signature never changes. A loaded library is kept for the life of the process: it is never
//! unloaded while anything from it could still be in use.
//!
//! Plugin names are unique: when two library files export a plugin of the same role and name,
//! resolving that name is an error naming both files (name the file with `library = "…"` to
//! choose), and [`Registry::duplicates`] lists every such clash for `seebelow plugins`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use seebelow_sdk::Role;
use seebelow_sdk::abi::{self, AbiStr, HostApi, LibraryDescriptor, PluginDescriptor};
use seebelow_sdk::roles::{MAX_NAME_LEN, is_valid_name};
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
    /// sha256 of the file (hex), computed when first asked ([`Library::sha256`]).
    sha256: OnceLock<String>,
    /// Length and modification time of the file when it was loaded.
    loaded_as: Option<(u64, std::time::SystemTime)>,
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
    /// sha256 of the library file, hex; computed on first use (a scan loads every library of
    /// the search path, a run records only the ones it uses). When the file was replaced since
    /// it was loaded, says so instead of hashing the new file.
    pub fn sha256(&self) -> &str {
        self.sha256.get_or_init(|| {
            let now = std::fs::metadata(&self.path)
                .ok()
                .and_then(|m| Some((m.len(), m.modified().ok()?)));
            if now.is_none() || now != self.loaded_as {
                return "unknown: the file changed after it was loaded".into();
            }
            match std::fs::read(&self.path) {
                Ok(bytes) => hex(&Sha256::digest(&bytes)),
                Err(e) => format!("unknown: {e}"),
            }
        })
    }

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
    /// Default config, TOML (empty when `default_config_error` is set).
    pub default_config: String,
    /// Why the plugin could not build its default config, if it could not.
    pub default_config_error: Option<String>,
    /// Index in the library's plugin table.
    pub(crate) index: usize,
    /// Path of the library that exports it.
    pub library_path: PathBuf,
}

impl PluginInfo {
    /// The plugin's descriptor inside `lib`.
    /// The plugin's descriptor inside `lib`, or `None` when `lib` is not the library this
    /// plugin was found in (or its entry there does not match the plugin's role).
    pub(crate) fn descriptor<'a>(&self, lib: &'a Library) -> Option<&'a PluginDescriptor> {
        if lib.path != self.library_path {
            return None;
        }
        // SAFETY: the plugin table is static data of the loaded library, which `lib` keeps.
        let table = unsafe { lib.descriptor().plugins.as_slice() };
        table.get(self.index).filter(|d| d.role == self.role as u32)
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
    let meta = std::fs::metadata(path).map_err(|e| LoadError::Open {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    // Checked before reading: reading a FIFO or a device could block or never end.
    if !meta.is_file() {
        return Err(LoadError::Corrupt {
            path: path.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    let bytes = std::fs::read(path).map_err(|e| LoadError::Open {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    check_elf(&bytes).map_err(|message| LoadError::Corrupt {
        path: path.to_path_buf(),
        message,
    })?;
    let loaded_as = meta.modified().ok().map(|t| (meta.len(), t));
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
    // SAFETY: the descriptor and everything it points to are static data of the library.
    let (name, sdk_version, plugins) = unsafe { read_descriptor(path, d) }?;
    // SAFETY: HOST_API is a static.
    unsafe { (d.set_host)(&HOST_API) };
    Ok(Library {
        path: path.to_path_buf(),
        name,
        sdk_version,
        sha256: OnceLock::new(),
        loaded_as,
        plugins,
        descriptor,
        _lib: lib,
    })
}

/// Most plugins one library may export.
pub const MAX_PLUGINS_PER_LIBRARY: usize = 256;
/// Longest version or description string, bytes.
const MAX_LABEL_LEN: usize = 4096;
/// Longest default config or default-config error, bytes.
const MAX_CONFIG_LEN: usize = 1 << 20;

/// Reads a descriptor string of at most `max` bytes; names (`strict`) must be valid UTF-8.
///
/// # Safety
/// `s` must point to `s.len` readable bytes when its length is within `max`.
unsafe fn read_str(s: &AbiStr, max: usize, strict: bool, what: &str) -> Result<String, String> {
    if s.len > max {
        return Err(format!("{what} is {} bytes long (at most {max})", s.len));
    }
    if s.len == 0 || s.ptr.is_null() {
        return Ok(String::new());
    }
    // SAFETY: guaranteed by the caller; the length is bounded above.
    let bytes = unsafe { std::slice::from_raw_parts(s.ptr, s.len) };
    if strict {
        std::str::from_utf8(bytes)
            .map(str::to_owned)
            .map_err(|_| format!("{what} is not valid UTF-8"))
    } else {
        Ok(String::from_utf8_lossy(bytes).into_owned())
    }
}

/// Checks a library descriptor and lists its plugins: library name, SDK version, plugins.
///
/// Refuses (as [`LoadError::Malformed`]) unknown role codes, missing function tables, names
/// that are not [`is_valid_name`], strings or tables beyond their bounds, and two plugins of
/// one role with one name.
///
/// # Safety
/// Every string and the plugin table of `d` must point to as many readable elements as their
/// lengths say, whenever those lengths are within the bounds checked here.
pub(crate) unsafe fn read_descriptor(
    path: &Path,
    d: &LibraryDescriptor,
) -> Result<(String, String, Vec<PluginInfo>), LoadError> {
    let malformed = |message: String| LoadError::Malformed {
        path: path.to_path_buf(),
        message,
    };
    let read = |s: &AbiStr, max: usize, strict: bool, what: &str| {
        // SAFETY: every string of `d` is readable for its length (the caller's guarantee).
        unsafe { read_str(s, max, strict, what) }.map_err(malformed)
    };
    let name = read(&d.library_name, MAX_NAME_LEN, true, "the library name")?;
    if !is_valid_name(&name) {
        return Err(malformed(format!(
            "library name {name:?} is not a name (ASCII letters, digits, `-`, `_`, `.`)"
        )));
    }
    let sdk_version = read(&d.sdk_version, MAX_LABEL_LEN, false, "the SDK version")?;
    if d.plugins.len > MAX_PLUGINS_PER_LIBRARY {
        return Err(malformed(format!(
            "the plugin table has {} entries (at most {MAX_PLUGINS_PER_LIBRARY})",
            d.plugins.len
        )));
    }
    // SAFETY: guaranteed by the caller; the length is bounded above.
    let table = unsafe { d.plugins.as_slice() };
    let mut plugins: Vec<PluginInfo> = Vec::with_capacity(table.len());
    for (index, p) in table.iter().enumerate() {
        let what = |field: &str| format!("plugin {index}'s {field}");
        let name = read(&p.name, MAX_NAME_LEN, true, &what("name"))?;
        if !is_valid_name(&name) {
            return Err(malformed(format!(
                "plugin {index}'s name {name:?} is not a name (1 to {MAX_NAME_LEN} ASCII letters, digits, `-`, `_`, `.`)"
            )));
        }
        let role = Role::from_code(p.role).ok_or_else(|| {
            malformed(format!(
                "plugin `{name}` has unknown role code {} (this host knows {})",
                p.role,
                Role::ALL
                    .map(|r| format!("{} = {}", r as u32, r.table()))
                    .join(", ")
            ))
        })?;
        if p.vtable.is_null() {
            return Err(malformed(format!("plugin `{name}` has no function table")));
        }
        if plugins.iter().any(|q| q.role == role && q.name == name) {
            return Err(malformed(format!(
                "two {} plugins are named `{name}`",
                role.table()
            )));
        }
        let version = read(&p.version, MAX_LABEL_LEN, false, &what("version"))?;
        let description = read(&p.description, MAX_LABEL_LEN, false, &what("description"))?;
        let default_config = read(
            &p.default_config,
            MAX_CONFIG_LEN,
            true,
            &what("default config"),
        )?;
        let default_config_error = read(
            &p.default_config_error,
            MAX_CONFIG_LEN,
            false,
            &what("default-config error"),
        )?;
        plugins.push(PluginInfo {
            name,
            role,
            version,
            description,
            default_config,
            default_config_error: Some(default_config_error).filter(|e| !e.is_empty()),
            index,
            library_path: path.to_path_buf(),
        });
    }
    Ok((name, sdk_version, plugins))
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

/// Checks that every directory named explicitly (`--plugin-path`) exists.
pub fn check_dirs(dirs: &[PathBuf]) -> Result<(), LoadError> {
    for dir in dirs {
        match std::fs::metadata(dir) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(LoadError::MissingDir {
                    path: dir.clone(),
                    message: "not a directory".into(),
                });
            }
            Err(e) => {
                return Err(LoadError::MissingDir {
                    path: dir.clone(),
                    message: e.to_string(),
                });
            }
        }
    }
    Ok(())
}

/// All plugins found in a set of directories.
#[derive(Default)]
pub struct Registry {
    /// Loaded libraries, in scan order.
    pub libraries: Vec<Arc<Library>>,
    /// Libraries that could not be used, with the reason.
    pub skipped: Vec<String>,
    /// The directories scanned, in order (missing ones included).
    pub searched: Vec<PathBuf>,
}

/// A plugin role and name exported by more than one library file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Duplicate {
    /// The role.
    pub role: Role,
    /// The plugin name.
    pub name: String,
    /// Every library file that exports it, in scan order.
    pub libraries: Vec<PathBuf>,
}

impl Registry {
    /// Scans `dirs` (missing directories are ignored: see [`check_dirs`]) for plugin libraries.
    /// Each file is one library, even when it is a copy of another: copies are reported as
    /// duplicates rather than merged.
    pub fn scan(dirs: &[PathBuf]) -> Self {
        let mut reg = Registry {
            searched: dirs.to_vec(),
            ..Registry::default()
        };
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

    /// Every role and name exported by two or more library files.
    pub fn duplicates(&self) -> Vec<Duplicate> {
        let mut by_key: Vec<Duplicate> = Vec::new();
        for (p, lib) in self.plugins() {
            match by_key
                .iter_mut()
                .find(|d| d.role == p.role && d.name == p.name)
            {
                Some(d) if !d.libraries.contains(&lib.path) => d.libraries.push(lib.path.clone()),
                Some(_) => {}
                None => by_key.push(Duplicate {
                    role: p.role,
                    name: p.name.clone(),
                    libraries: vec![lib.path.clone()],
                }),
            }
        }
        by_key.retain(|d| d.libraries.len() > 1);
        by_key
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
            return pick(role, name, lib.plugins.iter().map(|p| (p, &lib)), &[], &[]);
        }
        pick(role, name, self.plugins(), &self.skipped, &self.searched)
    }
}

fn pick<'a>(
    role: Role,
    name: &str,
    plugins: impl Iterator<Item = (&'a PluginInfo, &'a Arc<Library>)>,
    skipped: &[String],
    searched: &[PathBuf],
) -> Result<(PluginInfo, Arc<Library>), LoadError> {
    let mut found: Option<(PluginInfo, Arc<Library>)> = None;
    let mut other_role = None;
    let mut available = Vec::new();
    for (p, lib) in plugins {
        if p.role == role {
            available.push(p.name.clone());
        }
        if p.name != name {
            continue;
        }
        if p.role != role {
            other_role.get_or_insert(p.role);
            continue;
        }
        match &found {
            // One file exporting the name twice is the library's own business; two files
            // exporting it are ambiguous, wherever they are in the search order.
            Some((_, first)) if first.path != lib.path => {
                return Err(LoadError::Duplicate {
                    name: name.to_string(),
                    role,
                    first: first.path.clone(),
                    second: lib.path.clone(),
                });
            }
            Some(_) => {}
            None => found = Some((p.clone(), lib.clone())),
        }
    }
    match (found, other_role) {
        (Some(f), _) => Ok(f),
        (None, Some(actual)) => Err(LoadError::WrongRole {
            name: name.to_string(),
            expected: role,
            actual,
        }),
        (None, None) => {
            available.sort();
            available.dedup();
            Err(LoadError::NotFound {
                name: name.to_string(),
                role,
                available,
                skipped: skipped.to_vec(),
                searched: searched.to_vec(),
            })
        }
    }
}

/// ELF constants used by [`check_elf`].
mod elf {
    /// `EI_CLASS` of a 64-bit file.
    pub const CLASS_64: u8 = 2;
    /// `EI_DATA` of a little-endian file.
    pub const DATA_LE: u8 = 1;
    /// `e_type` of a shared object.
    pub const ET_DYN: u16 = 3;
    /// `p_type` of a loadable segment.
    pub const PT_LOAD: u32 = 1;
    /// Size of the ELF64 file header.
    pub const EHDR_SIZE: usize = 64;
    /// Size of an ELF64 program header.
    pub const PHDR_SIZE: usize = 56;
    /// Size of an ELF64 section header.
    pub const SHDR_SIZE: usize = 64;
    /// `e_phnum` value meaning "too many to count here" (extended numbering).
    pub const PN_XNUM: u16 = 0xffff;
    /// The host's `e_machine`, where known.
    pub const HOST_MACHINE: Option<u16> = if cfg!(target_arch = "x86_64") {
        Some(62)
    } else if cfg!(target_arch = "aarch64") {
        Some(183)
    } else if cfg!(target_arch = "riscv64") {
        Some(243)
    } else if cfg!(target_arch = "powerpc64") {
        Some(21)
    } else if cfg!(target_arch = "loongarch64") {
        Some(258)
    } else {
        None
    };
}

/// Reads `N` bytes at `at`, or fails naming `what`.
fn field<const N: usize>(bytes: &[u8], at: usize, what: &str) -> Result<[u8; N], String> {
    at.checked_add(N)
        .and_then(|end| bytes.get(at..end))
        .and_then(|b| <[u8; N]>::try_from(b).ok())
        .ok_or_else(|| format!("truncated: the file ends before its {what}"))
}

fn u16_at(bytes: &[u8], at: usize, what: &str) -> Result<u16, String> {
    field::<2>(bytes, at, what).map(u16::from_le_bytes)
}

fn u32_at(bytes: &[u8], at: usize, what: &str) -> Result<u32, String> {
    field::<4>(bytes, at, what).map(u32::from_le_bytes)
}

fn u64_at(bytes: &[u8], at: usize, what: &str) -> Result<u64, String> {
    field::<8>(bytes, at, what).map(u64::from_le_bytes)
}

/// Checks that a table of `count` entries of `size` bytes at file offset `offset` lies within
/// the file, returning the offset as an index.
fn table_within(
    len: usize,
    offset: u64,
    count: u64,
    size: usize,
    what: &str,
) -> Result<usize, String> {
    let end = count
        .checked_mul(size as u64)
        .and_then(|n| n.checked_add(offset));
    match end {
        Some(end) if end <= len as u64 => Ok(offset as usize),
        _ => Err(format!(
            "truncated or corrupt: the {what} ({count} × {size} bytes at offset {offset}) extends past the end of the {len}-byte file"
        )),
    }
}

/// Checks that `bytes` is a whole ELF shared library for this host, without trusting any of
/// it: the magic, 64-bit little-endian, a shared object for the host's machine, the program
/// header table within the file and every `PT_LOAD` segment's file image within the file, and
/// the section header table within the file when there is one. The dynamic loader maps the
/// segments; one that reaches past the end of a truncated file faults (SIGBUS) when touched.
/// Returns what is wrong. On platforms that do not use 64-bit little-endian ELF, accepts
/// everything (the platform loader's own checks apply).
pub fn check_elf(bytes: &[u8]) -> Result<(), String> {
    if !cfg!(all(
        target_os = "linux",
        target_pointer_width = "64",
        target_endian = "little"
    )) {
        return Ok(());
    }
    check_elf_header(bytes)?;
    let len = bytes.len();
    let phoff = u64_at(bytes, 32, "program header offset")?;
    let phentsize = u16_at(bytes, 54, "program header entry size")?;
    let phnum = u16_at(bytes, 56, "program header count")?;
    check_segments(bytes, phoff, phentsize, phnum)?;
    let shoff = u64_at(bytes, 40, "section header offset")?;
    let shentsize = u16_at(bytes, 58, "section header entry size")?;
    let shnum = u16_at(bytes, 60, "section header count")?;
    if shoff != 0 {
        if usize::from(shentsize) != elf::SHDR_SIZE {
            return Err(format!(
                "section header entries of {shentsize} bytes (expected {})",
                elf::SHDR_SIZE
            ));
        }
        // With more than 0xff00 sections, `e_shnum` is 0 and section 0's `sh_size` holds the count.
        let count = if shnum == 0 {
            table_within(len, shoff, 1, elf::SHDR_SIZE, "section header table")?;
            u64_at(bytes, shoff as usize + 32, "section count")?
        } else {
            u64::from(shnum)
        };
        table_within(len, shoff, count, elf::SHDR_SIZE, "section header table")?;
    }
    Ok(())
}

/// The ELF identification and header: magic, class, byte order, type, machine.
fn check_elf_header(bytes: &[u8]) -> Result<(), String> {
    let len = bytes.len();
    if bytes.get(..4) != Some(b"\x7fELF".as_slice()) {
        return Err(if len < 4 {
            format!("not an ELF file: only {len} bytes")
        } else {
            "not an ELF file (bad magic)".to_string()
        });
    }
    if len < elf::EHDR_SIZE {
        return Err(format!(
            "truncated: {len} bytes, shorter than the {}-byte ELF header",
            elf::EHDR_SIZE
        ));
    }
    let ident = field::<16>(bytes, 0, "identification")?;
    if ident[4] != elf::CLASS_64 {
        return Err(format!("not a 64-bit ELF file (class {})", ident[4]));
    }
    if ident[5] != elf::DATA_LE {
        return Err(format!(
            "not a little-endian ELF file (data encoding {})",
            ident[5]
        ));
    }
    let e_type = u16_at(bytes, 16, "file type")?;
    if e_type != elf::ET_DYN {
        return Err(format!("not a shared library (ELF type {e_type})"));
    }
    let machine = u16_at(bytes, 18, "machine")?;
    if let Some(host) = elf::HOST_MACHINE
        && machine != host
    {
        return Err(format!(
            "built for another machine (ELF machine {machine}, this host is {host})"
        ));
    }
    Ok(())
}

/// The program header table, and every loadable segment's file image, lie within the file.
fn check_segments(bytes: &[u8], phoff: u64, phentsize: u16, phnum: u16) -> Result<(), String> {
    let len = bytes.len();
    if phnum == 0 {
        return Err("no program headers: nothing to load".into());
    }
    if phnum == elf::PN_XNUM {
        return Err("extended program header numbering is not supported".into());
    }
    if usize::from(phentsize) != elf::PHDR_SIZE {
        return Err(format!(
            "program header entries of {phentsize} bytes (expected {})",
            elf::PHDR_SIZE
        ));
    }
    let ph = table_within(
        len,
        phoff,
        u64::from(phnum),
        elf::PHDR_SIZE,
        "program header table",
    )?;
    for i in 0..usize::from(phnum) {
        let at = ph + i * elf::PHDR_SIZE;
        let p_type = u32_at(bytes, at, "program header")?;
        if p_type != elf::PT_LOAD {
            continue;
        }
        let offset = u64_at(bytes, at + 8, "segment offset")?;
        let filesz = u64_at(bytes, at + 32, "segment size")?;
        match offset.checked_add(filesz) {
            Some(end) if end <= len as u64 => {}
            _ => {
                return Err(format!(
                    "truncated: loadable segment {i} ({filesz} bytes at offset {offset}) extends past the end of the {len}-byte file"
                ));
            }
        }
    }
    Ok(())
}

#[cfg(all(test, target_os = "linux", target_arch = "x86_64"))]
mod tests {
    use super::*;

    /// A real plugin library from the target directory (`cargo build --workspace` puts them
    /// there; as a dev-dependency, farthest-point's own cdylib lands in `deps/`).
    fn real_plugin() -> Vec<u8> {
        let exe = std::env::current_exe().unwrap_or_default();
        let deps = exe.parent().map(Path::to_path_buf).unwrap_or_default();
        let file = format!(
            "{}seebelow_plugin_farthest_point{}",
            std::env::consts::DLL_PREFIX,
            std::env::consts::DLL_SUFFIX
        );
        let candidates = [deps.join(&file), deps.join("..").join(&file)];
        let found = candidates.iter().find(|p| p.is_file()).unwrap_or_else(|| {
            panic!("no built plugin at {candidates:?}: run `cargo build --workspace` first")
        });
        std::fs::read(found).unwrap_or_default()
    }

    /// xorshift64*: reproducible test bytes without a dependency.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
        }
        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    #[test]
    fn a_whole_plugin_and_this_test_executable_pass() {
        assert_eq!(check_elf(&real_plugin()), Ok(()));
        let exe = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        assert_eq!(
            check_elf(&exe),
            Ok(()),
            "a PIE executable is a shared object too"
        );
    }

    #[test]
    fn every_truncated_prefix_of_a_real_plugin_is_refused() {
        let bytes = real_plugin();
        let len = bytes.len();
        assert!(len > 100_000, "a real plugin is larger than {len} bytes");
        let stride = len / 3000 + 1;
        let mut lengths: Vec<usize> = (0..=256).chain((0..len).step_by(stride)).collect();
        lengths.extend([len - 1, len - 63, len - 64, len - 65, len / 2, 4096]);
        for l in lengths {
            assert!(
                check_elf(&bytes[..l]).is_err(),
                "a {l}-byte prefix of the {len}-byte plugin passed"
            );
        }
        let msg = check_elf(&bytes[..4096]).unwrap_err();
        assert!(msg.starts_with("truncated"), "{msg}");
    }

    #[test]
    fn random_bytes_are_refused_without_panicking() {
        let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
        for _ in 0..2000 {
            let n = rng.below(4096);
            let mut buf: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
            assert!(check_elf(&buf).is_err(), "{n} random bytes passed");
            // The same behind a valid identification: still refused, still no panic.
            if buf.len() >= 20 {
                buf[..7].copy_from_slice(b"\x7fELF\x02\x01\x01");
                buf[16..20].copy_from_slice(&[3, 0, 62, 0]);
                assert!(
                    check_elf(&buf).is_err(),
                    "{n} random bytes after an ELF header passed"
                );
            }
        }
    }

    #[test]
    fn corrupt_headers_of_a_real_plugin_never_panic_and_named_faults_are_refused() {
        let mut bytes = real_plugin();
        let mut rng = Rng(42);
        // Random corruption of the headers: any answer but a panic.
        let phoff = u64_at(&bytes, 32, "").unwrap() as usize;
        let headers = phoff + 56 * usize::from(u16_at(&bytes, 56, "").unwrap());
        for _ in 0..5000 {
            let saved = bytes[..headers].to_vec();
            for _ in 0..1 + rng.below(4) {
                let at = rng.below(headers);
                bytes[at] = rng.next() as u8;
            }
            let _ = check_elf(&bytes);
            bytes[..headers].copy_from_slice(&saved);
        }
        let with = |at: usize, value: &[u8]| {
            let mut b = bytes.clone();
            b[at..at + value.len()].copy_from_slice(value);
            check_elf(&b).unwrap_err()
        };
        assert_eq!(with(4, &[1]), "not a 64-bit ELF file (class 1)");
        assert_eq!(
            with(5, &[2]),
            "not a little-endian ELF file (data encoding 2)"
        );
        assert_eq!(with(16, &[2, 0]), "not a shared library (ELF type 2)");
        assert_eq!(
            with(18, &183u16.to_le_bytes()),
            "built for another machine (ELF machine 183, this host is 62)"
        );
        assert!(
            with(32, &u64::MAX.to_le_bytes())
                .starts_with("truncated or corrupt: the program header table")
        );
        assert!(
            with(40, &(bytes.len() as u64).to_le_bytes())
                .starts_with("truncated or corrupt: the section header table")
        );
    }
}

#[cfg(test)]
mod descriptor_tests {
    use std::ffi::c_void;

    use proptest::prelude::*;
    use seebelow_sdk::abi::{AbiSlice, CreateContext, ErrorInfo, STATUS_ERROR, Status};

    use super::*;

    unsafe extern "C" fn create(_: AbiStr, _: *const CreateContext, _: *mut *mut c_void) -> Status {
        STATUS_ERROR
    }
    unsafe extern "C" fn destroy(_: *mut c_void) {}
    unsafe extern "C" fn set_host(_: *const HostApi) {}
    unsafe extern "C" fn last_error() -> ErrorInfo {
        ErrorInfo {
            kind: 0,
            message: AbiStr::EMPTY,
            key: AbiStr::EMPTY,
        }
    }

    /// Plain bytes standing in for one plugin entry's strings and codes.
    #[derive(Clone, Debug)]
    struct Entry {
        name: Vec<u8>,
        role: u32,
        version: Vec<u8>,
        description: Vec<u8>,
        default_config: Vec<u8>,
        default_config_error: Vec<u8>,
        has_vtable: bool,
    }

    fn bytes(s: &[u8]) -> AbiStr {
        AbiStr {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }

    static VTABLE: u64 = 0;

    /// Builds the descriptor over `entries` (which must outlive it) and reads it.
    fn read(
        library_name: &[u8],
        entries: &[Entry],
    ) -> Result<(String, String, Vec<PluginInfo>), LoadError> {
        let table: Vec<PluginDescriptor> = entries
            .iter()
            .map(|e| PluginDescriptor {
                name: bytes(&e.name),
                role: e.role,
                version: bytes(&e.version),
                description: bytes(&e.description),
                default_config: bytes(&e.default_config),
                default_config_error: bytes(&e.default_config_error),
                create,
                destroy,
                vtable: if e.has_vtable {
                    (&VTABLE as *const u64).cast()
                } else {
                    std::ptr::null()
                },
            })
            .collect();
        let d = LibraryDescriptor {
            abi_version: abi::ABI_VERSION,
            sdk_version: AbiStr::new("0.1.0"),
            library_name: bytes(library_name),
            plugins: AbiSlice::new(&table),
            set_host,
            last_error,
        };
        // SAFETY: every string and the table point into live vectors of the stated lengths.
        unsafe { read_descriptor(Path::new("/lib/x.so"), &d) }
    }

    fn good(name: &str, role: Role) -> Entry {
        Entry {
            name: name.into(),
            role: role as u32,
            version: b"1.0.0".to_vec(),
            description: b"a plugin".to_vec(),
            default_config: b"seed = 1\n".to_vec(),
            default_config_error: Vec::new(),
            has_vtable: true,
        }
    }

    fn message(r: Result<(String, String, Vec<PluginInfo>), LoadError>) -> String {
        match r {
            Err(LoadError::Malformed { message, .. }) => message,
            Err(e) => panic!("expected a malformed-descriptor error, got {e}"),
            Ok(_) => panic!("expected a malformed-descriptor error, got a library"),
        }
    }

    #[test]
    fn a_well_formed_descriptor_reads_back_exactly() {
        let entries = [
            good("bo-ei", Role::Sampler),
            good("bo-ei", Role::Reconstructor),
        ];
        let (name, sdk, plugins) = read(b"seebelow_plugin_x", &entries).unwrap();
        assert_eq!(
            (name.as_str(), sdk.as_str()),
            ("seebelow_plugin_x", "0.1.0")
        );
        assert_eq!(plugins.len(), 2);
        assert_eq!(plugins[1].role, Role::Reconstructor);
        assert_eq!(plugins[0].default_config, "seed = 1\n");
        assert_eq!(plugins[0].default_config_error, None);
        assert_eq!(plugins[1].index, 1);
    }

    #[test]
    fn each_named_fault_is_refused_with_its_reason() {
        let mut e = good("x", Role::Sampler);
        e.role = 99;
        assert!(message(read(b"lib", &[e])).contains("unknown role code 99"));
        let mut e = good("x", Role::Sampler);
        e.has_vtable = false;
        assert!(message(read(b"lib", &[e])).contains("no function table"));
        let dup = [good("x", Role::Sampler), good("x", Role::Sampler)];
        assert!(message(read(b"lib", &dup)).contains("two sampler plugins are named `x`"));
        for bad in [&b""[..], b"-x", b"a b", b"../x", b"x\n", b"caf\xc3\xa9"] {
            let m = message(read(
                b"lib",
                &[good(&String::from_utf8_lossy(bad), Role::Robot)],
            ));
            assert!(m.contains("is not a name"), "{bad:?}: {m}");
        }
        let long = good(&"a".repeat(MAX_NAME_LEN + 1), Role::Robot);
        assert!(message(read(b"lib", &[long])).contains("65 bytes long (at most 64)"));
        assert!(read(b"lib", &[good(&"a".repeat(MAX_NAME_LEN), Role::Robot)]).is_ok());
        let mut e = good("x", Role::Robot);
        e.name = b"x\xff".to_vec();
        assert!(message(read(b"lib", &[e])).contains("not valid UTF-8"));
        let mut e = good("x", Role::Robot);
        e.description = vec![b'd'; MAX_LABEL_LEN + 1];
        assert!(message(read(b"lib", &[e])).contains("bytes long"));
        assert!(message(read(b"", &[])).contains("library name"));
    }

    #[test]
    fn an_oversized_table_is_refused_before_it_is_read() {
        // A length far beyond the bound over a dangling pointer: reading it would be UB, so
        // the bound must be checked first.
        let mut plugins = AbiSlice::<PluginDescriptor>::EMPTY;
        plugins.ptr = std::ptr::NonNull::dangling().as_ptr();
        plugins.len = usize::MAX / 64;
        let d = LibraryDescriptor {
            abi_version: abi::ABI_VERSION,
            sdk_version: AbiStr::EMPTY,
            library_name: AbiStr::new("lib"),
            plugins,
            set_host,
            last_error,
        };
        // SAFETY: the length is beyond the bound, so the table is never read.
        let r = unsafe { read_descriptor(Path::new("/lib/x.so"), &d) };
        assert!(message(r).contains("entries (at most 256)"));
    }

    fn entry() -> impl Strategy<Value = Entry> {
        let text = prop_oneof![
            proptest::collection::vec(any::<u8>(), 0..80),
            "[a-z][a-z0-9_.-]{0,70}".prop_map(String::into_bytes),
        ];
        (
            text.clone(),
            prop_oneof![0u32..10, any::<u32>()],
            text.clone(),
            text.clone(),
            text.clone(),
            text,
            any::<bool>(),
        )
            .prop_map(
                |(name, role, version, description, default_config, error, has_vtable)| Entry {
                    name,
                    role,
                    version,
                    description,
                    default_config,
                    default_config_error: error,
                    has_vtable,
                },
            )
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 500, ..ProptestConfig::default() })]

        /// Arbitrary metadata never panics, and whatever is accepted satisfies every rule.
        #[test]
        fn arbitrary_metadata_never_panics_and_accepted_metadata_obeys_the_rules(
            library in proptest::collection::vec(any::<u8>(), 0..70),
            entries in proptest::collection::vec(entry(), 0..6),
        ) {
            if let Ok((name, _, plugins)) = read(&library, &entries) {
                prop_assert!(is_valid_name(&name));
                prop_assert_eq!(plugins.len(), entries.len());
                for (i, (p, e)) in plugins.iter().zip(&entries).enumerate() {
                    prop_assert!(is_valid_name(&p.name));
                    prop_assert_eq!(p.name.as_bytes(), &e.name[..]);
                    prop_assert_eq!(p.role as u32, e.role);
                    prop_assert!(e.has_vtable);
                    prop_assert_eq!(p.index, i);
                    prop_assert_eq!(p.default_config.as_bytes(), &e.default_config[..]);
                    prop_assert_eq!(
                        plugins.iter().filter(|q| q.role == p.role && q.name == p.name).count(),
                        1
                    );
                }
            }
        }
    }
}
