//! A run's provenance (`provenance.json`): seeds, plugins and their libraries, the code version.

use std::path::Path;

use crate::config::Experiment;
use crate::records::{PluginProvenance, Provenance, SCHEMA_VERSION};
use crate::resolve::Resolved;
use crate::seeds::trial_seed;

/// `git <args>` in `dir`, its trimmed output when it succeeds.
fn git(dir: &Path, args: &[&str]) -> Option<String> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    std::process::Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
}

/// Provenance of a run: seeds, plugins and their libraries, the code version.
pub fn provenance(exp: &Experiment, resolved: &Resolved) -> Provenance {
    let plugins = resolved
        .plugins
        .iter()
        .map(|(role, (info, lib))| PluginProvenance {
            role: role.table().to_string(),
            plugin: info.name.clone(),
            version: info.version.clone(),
            library: lib.name.clone(),
            library_file: lib
                .path
                .file_name()
                .map(|n| n.to_string_lossy().into_owned()),
            library_path: std::path::absolute(&lib.path)
                .ok()
                .map(|p| p.display().to_string()),
            library_sha256: lib.sha256().to_string(),
            library_sdk_version: lib.sdk_version.clone(),
        })
        .collect();
    let dir = exp.path.parent().unwrap_or(Path::new("."));
    let e = &exp.experiment;
    Provenance {
        schema_version: SCHEMA_VERSION,
        experiment: e.name.clone(),
        seed: e.seed,
        trials: e.trials,
        trial_seeds: (0..e.trials).map(|t| trial_seed(e.seed, t)).collect(),
        abi_version: seebelow_sdk::abi::ABI_VERSION,
        seebelow_version: env!("CARGO_PKG_VERSION").to_string(),
        config_files: exp
            .sources
            .files()
            .iter()
            .map(|f| f.display().to_string())
            .collect(),
        git_commit: git(dir, &["rev-parse", "HEAD"]),
        git_dirty: git(dir, &["status", "--porcelain"]).map(|s| !s.is_empty()),
        plugins,
        resumed: Vec::new(),
    }
}
