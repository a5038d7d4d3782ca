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
            default_config_error: Some(s(&p.default_config_error)).filter(|e| !e.is_empty()),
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

/// Checks that every directory named explicitly (`--plugin-path`, `plugins --path`) exists.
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
    let phoff = u64_at(bytes, 32, "program header offset")?;
    let shoff = u64_at(bytes, 40, "section header offset")?;
    let phentsize = u16_at(bytes, 54, "program header entry size")?;
    let phnum = u16_at(bytes, 56, "program header count")?;
    let shentsize = u16_at(bytes, 58, "section header entry size")?;
    let shnum = u16_at(bytes, 60, "section header count")?;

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
