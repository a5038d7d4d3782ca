//! `seebelow new-plugin`: an out-of-tree plugin crate that builds, lists, runs and tests with no
//! edits (docs/plugins.md, "Out of tree").

use std::path::{Path, PathBuf};

use anyhow::{Context as _, Result, bail};

/// The roles `new-plugin` has a template for.
pub const ROLES: [&str; 1] = ["sampler"];

/// Where the generated crate takes the SDK and the test kit from.
pub enum Source {
    /// A seebelow checkout (its `core/sdk` and `core/testkit`).
    Path(PathBuf),
    /// A git repository of seebelow, at a revision when given.
    Git {
        /// The repository URL.
        url: String,
        /// A commit, tag or branch.
        rev: Option<String>,
    },
}

impl Source {
    /// The checkout this `seebelow` was built from, when it is still there.
    pub fn built_from() -> Option<Source> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let root = root.canonicalize().ok()?;
        root.join("core/sdk/Cargo.toml")
            .is_file()
            .then_some(Source::Path(root))
    }
    fn dependency(&self, crate_dir: &str) -> String {
        match self {
            Source::Path(root) => {
                let p = root.join("core").join(crate_dir);
                format!("{{ path = {:?} }}", p.display().to_string())
            }
            Source::Git { url, rev: None } => format!("{{ git = {url:?} }}"),
            Source::Git { url, rev: Some(r) } => format!("{{ git = {url:?}, rev = {r:?} }}"),
        }
    }
}

/// Checks a plugin name: lower-case ASCII letters, digits and `-`, starting with a letter.
fn check_name(name: &str) -> Result<()> {
    let ok = name.starts_with(|c: char| c.is_ascii_lowercase())
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-')
        && !name.ends_with('-');
    if !ok {
        bail!(
            "plugin name `{name}`: use lower-case letters, digits and `-`, starting with a letter (e.g. `thompson`, `my-sampler`)"
        );
    }
    Ok(())
}

/// `my-sampler` → `MySampler`.
fn type_name(name: &str) -> String {
    name.split('-')
        .map(|w| {
            let mut c = w.chars();
            c.next()
                .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                .unwrap_or_default()
        })
        .collect()
}

/// seebelow's dev profile, for the generated crate: out of a workspace, a crate does not inherit
/// it, and the simulator's tests run ~30× slower unoptimised. The integration test
/// `a_new_plugin_builds_lists_runs_and_tests_out_of_tree` checks it against the workspace's.
const PROFILES: &str = r#"# seebelow's profiles (its workspace Cargo.toml): light optimisation for this crate, full for
# its dependencies, compile-time-only crates unoptimised.
[profile.dev]
opt-level = 1
debug = "line-tables-only"
lto = "off"

[profile.dev.package."*"]
opt-level = 2
debug = false

[profile.dev.build-override]
opt-level = 0
[profile.dev.package.proc-macro2]
opt-level = 0
[profile.dev.package.quote]
opt-level = 0
[profile.dev.package.syn]
opt-level = 0
[profile.dev.package.serde_derive]
opt-level = 0
[profile.dev.package.thiserror-impl]
opt-level = 0
[profile.dev.package.schemars_derive]
opt-level = 0
[profile.dev.package.serde_derive_internals]
opt-level = 0
"#;

/// The experiment the generated crate's test runs: the simulated hemisphere bench with the new
/// sampler.
fn experiment(name: &str) -> Result<String> {
    let base = include_str!("../../../configs/sim-hemisphere.toml");
    let mut table: toml::Table = toml::from_str(base).context("configs/sim-hemisphere.toml")?;
    let mut sampler = toml::Table::new();
    sampler.insert("plugin".into(), toml::Value::String(name.into()));
    table.insert("sampler".into(), toml::Value::Table(sampler));
    if let Some(toml::Value::Table(e)) = table.get_mut("experiment") {
        e.insert(
            "name".into(),
            toml::Value::String(format!("sim-hemisphere-{name}")),
        );
        e.insert(
            "description".into(),
            toml::Value::String(format!(
                "Simulated hemisphere bench, {name} + contour following"
            )),
        );
    }
    let text = toml::to_string(&table).context("serialising the experiment")?;
    Ok(format!(
        "# seebelow's simulated hemisphere bench (configs/sim-hemisphere.toml) with `{name}` as the\n\
         # sampler; `seebelow plugins --defaults` lists every plugin's config keys.\n\n{text}"
    ))
}

fn render(template: &str, name: &str) -> String {
    template
        .replace("{{name}}", name)
        .replace("{{snake}}", &name.replace('-', "_"))
        .replace("{{Type}}", &type_name(name))
        .replace(
            "{{description}}",
            "Random unvisited cells (template: replace with yours)",
        )
}

/// Writes the crate for plugin `name` of `role` into `dir` (created; refused if it holds files).
pub fn create(name: &str, role: &str, dir: &Path, source: &Source) -> Result<Vec<PathBuf>> {
    check_name(name)?;
    if !ROLES.contains(&role) {
        bail!(
            "no template for role `{role}`; new-plugin has templates for: {}",
            ROLES.join(", ")
        );
    }
    if dir.exists()
        && std::fs::read_dir(dir)
            .with_context(|| dir.display().to_string())?
            .next()
            .is_some()
    {
        bail!(
            "{}: exists and is not empty; choose another --dir",
            dir.display()
        );
    }
    let manifest = format!(
        "# A seebelow {role} plugin, generated by `seebelow new-plugin {name} --role {role}`.\n\
         [package]\n\
         name = \"seebelow-plugin-{name}\"\n\
         version = \"0.1.0\"\n\
         edition = \"2024\"\n\
         publish = false\n\n\
         [lib]\n\
         # `cdylib`: the library seebelow loads; `rlib`: what this crate's tests link.\n\
         crate-type = [\"cdylib\", \"rlib\"]\n\
         # No doc examples to run: remove this line when you add one.\n\
         doctest = false\n\n\
         [dependencies]\n\
         seebelow-sdk = {sdk}\n\n\
         [dev-dependencies]\n\
         seebelow-testkit = {testkit}\n\n\
         # Its own workspace, even inside another one.\n\
         [workspace]\n\n\
         {PROFILES}",
        sdk = source.dependency("sdk"),
        testkit = source.dependency("testkit"),
    );
    let files = [
        ("Cargo.toml", manifest),
        (
            "src/lib.rs",
            render(include_str!("templates/sampler/lib.rs.tmpl"), name),
        ),
        (
            "tests/plugin.rs",
            render(include_str!("templates/sampler/test.rs.tmpl"), name),
        ),
        (
            "README.md",
            render(include_str!("templates/sampler/README.md.tmpl"), name),
        ),
        ("experiment.toml", experiment(name)?),
        (".gitignore", "/target\n".to_string()),
    ];
    let mut files = files.to_vec();
    // From a checkout, its Cargo.lock: the versions the SDK was built and tested with (cargo
    // drops the entries the plugin does not use).
    if let Source::Path(root) = source
        && let Ok(lock) = std::fs::read_to_string(root.join("Cargo.lock"))
    {
        files.push(("Cargo.lock", lock));
    }
    let mut written = Vec::new();
    for (file, text) in files {
        let path = dir.join(file);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).with_context(|| parent.display().to_string())?;
        }
        std::fs::write(&path, text).with_context(|| path.display().to_string())?;
        written.push(path);
    }
    Ok(written)
}
