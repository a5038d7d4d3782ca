//! Plugin crates are named after their plugins: `plugins/<dir>` is the package
//! `seebelow-plugin-<dir>`, whose library `libseebelow_plugin_<dir>.so` exports the plugin
//! `<dir>` or, for a library of several, plugins named `<dir>-…` (`sim`, `mock`).

use seebelow_integration::{library, root};
use seebelow_runtime::loader::load_library;

/// The one plugin whose name cannot be its directory: a package name cannot hold the `.`.
const EXCEPTIONS: [(&str, &str); 1] = [("reconstruct-surface", "surface-2.5d")];

#[test]
fn every_plugin_crate_is_named_after_its_plugins() {
    let mut checked = 0;
    for entry in std::fs::read_dir(root().join("plugins")).unwrap() {
        let dir = entry.unwrap().path();
        let manifest = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        let package = manifest
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .and_then(|l| l.strip_suffix('"'))
            .unwrap()
            .to_string();
        let Some(name) = package.strip_prefix("seebelow-plugin-") else {
            continue; // a fixture, not a plugin library (seebelow-fixture-wrong-abi)
        };
        let dir_name = dir.file_name().unwrap().to_str().unwrap();
        assert_eq!(name, dir_name, "{}: package {package}", dir.display());
        let lib = load_library(&library(&package.replace('-', "_"))).unwrap();
        for p in &lib.plugins {
            let ok = p.name == name
                || p.name.starts_with(&format!("{name}-"))
                || EXCEPTIONS.contains(&(name, p.name.as_str()));
            assert!(ok, "plugins/{dir_name} exports `{}`", p.name);
        }
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} plugin crates");
}
