//! Experiment files: loading with `extends`, `--set` overrides, validation with file/line/column
//! errors, and the typed core sections.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use seebelow_sdk::Role;
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

pub use crate::calibration::CalibrationSection;
pub use crate::control::ControlSection;
use crate::error::{ConfigError, Location};
pub use crate::locate::LocationSection;
pub use crate::recorder::RecorderSection;
pub use crate::safety::SafetySection;
pub use crate::sensing::SensingSection;
pub use crate::trial::EvaluationSection;
use crate::validate::Validate;

/// How the experiment clock runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Simulated time, advanced as fast as the CPU allows; deterministic.
    #[default]
    Virtual,
    /// Paced to the wall clock by sleeping; tick overruns and lateness are recorded.
    Realtime,
    /// Paced by the robot: its blocking `step` returns with each new state (a real arm's state
    /// stream); the runtime measures how late each tick is.
    Device,
}

/// `[experiment]`: what to run.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Name of the experiment (used for the default run directory).
    pub name: String,
    /// Free-text description.
    #[serde(default)]
    pub description: String,
    /// Experiment seed; trial and plugin seeds derive from it.
    #[serde(default)]
    pub seed: u64,
    /// Number of seeded trials.
    #[serde(default = "one")]
    pub trials: u32,
    /// Palpation budget per trial.
    pub palpations: u32,
    /// Clock mode.
    #[serde(default)]
    pub clock: ClockMode,
    /// Published results this variant is compared with (quoted in sweep summaries).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Reference>,
}

/// Published results for comparison, quoted as published.
#[derive(Clone, Debug, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Reference {
    /// Where the numbers come from (e.g. "SeeBelow Table 1, hardware").
    pub source: String,
    /// Published mean F-score.
    #[serde(default)]
    pub mean_f: Option<f64>,
    /// Published maximum F-score.
    #[serde(default)]
    pub max_f: Option<f64>,
    /// Published number of palpations.
    #[serde(default)]
    pub palpations: Option<u32>,
}

fn one() -> u32 {
    1
}

/// `[plugins]`: where to look for plugin libraries.
#[derive(Clone, Debug, Default, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PluginsSection {
    /// Directories searched for plugin libraries, relative to the config file.
    #[serde(default)]
    pub paths: Vec<String>,
}

/// True when this build has the `rerun` feature (Rerun recordings).
pub const RERUN_SUPPORTED: bool = cfg!(feature = "rerun");

/// Why `[recorder] rerun = true` is refused by a build without the `rerun` feature.
pub const NO_RERUN: &str = "this seebelow was built without Rerun support; rebuild with `cargo build --release -p seebelow-cli --features rerun`";

/// The discrete probe's tumor test as the strategy runs it: `[strategy.probe]`
/// `force_threshold_n` and `depth_threshold_m`, the palpation strategy's defaults where unset
/// (or where the table is not the palpation strategy's, which its plugin then refuses).
fn tumor_test(strategy: Option<&RoleTable>) -> crate::locate::TumorTest {
    let probe: seebelow_control::palpation::ProbeConfig = strategy
        .and_then(|t| t.config.get("probe"))
        .and_then(|p| p.clone().try_into().ok())
        .unwrap_or_default();
    crate::locate::TumorTest {
        force_threshold_n: probe.force_threshold_n,
        depth_threshold_m: probe.depth_threshold_m,
    }
}

/// A role table: the plugin's name, optionally its library, and the plugin's own config.
#[derive(Clone, Debug, PartialEq)]
pub struct RoleTable {
    /// Plugin name (`plugin = "…"`).
    pub plugin: String,
    /// Explicit library file (`library = "…"`), resolved against the config file.
    pub library: Option<PathBuf>,
    /// Everything else in the table, handed to the plugin as TOML text.
    pub config: Table,
}

/// Schema-only mirror of a role table (for `seebelow schema`).
#[derive(JsonSchema)]
#[allow(dead_code)]
struct RoleTableSchema {
    /// Plugin name, as listed by `seebelow plugins`.
    plugin: String,
    /// Explicit library file, instead of searching the plugin paths.
    library: Option<String>,
    /// The plugin's own config keys (see the plugin's default config).
    #[serde(flatten)]
    config: BTreeMap<String, serde_json::Value>,
}

/// Schema-only mirror of a whole experiment file.
#[derive(JsonSchema)]
#[allow(dead_code)]
struct ExperimentSchema {
    /// Path of a base file whose keys this one overrides.
    extends: Option<String>,
    experiment: ExperimentSection,
    plugins: Option<PluginsSection>,
    control: Option<ControlSection>,
    safety: Option<SafetySection>,
    sensing: Option<SensingSection>,
    calibration: Option<CalibrationSection>,
    recorder: Option<RecorderSection>,
    evaluation: Option<EvaluationSection>,
    location: Option<LocationSection>,
    world: Option<RoleTableSchema>,
    scene: RoleTableSchema,
    force_sensor: RoleTableSchema,
    robot: RoleTableSchema,
    registration: RoleTableSchema,
    sampler: RoleTableSchema,
    strategy: RoleTableSchema,
    reconstructor: RoleTableSchema,
}

/// The JSON Schema of an experiment file, pretty-printed.
pub fn json_schema() -> String {
    let schema = schemars::schema_for!(ExperimentSchema);
    serde_json::to_string_pretty(&schema).unwrap_or_default()
}

/// Where each key of the merged config was written.
#[derive(Clone, Debug, Default)]
pub struct SourceMap {
    keys: BTreeMap<String, Location>,
    files: Vec<PathBuf>,
}

impl SourceMap {
    /// The location of a dotted key, or of its closest written parent.
    pub fn locate(&self, key: &str) -> Option<Location> {
        let mut k = key;
        loop {
            if let Some(loc) = self.keys.get(k) {
                return Some(loc.clone());
            }
            k = &k[..k.rfind('.')?];
        }
    }
    /// The files read, base first.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }
}

/// A loaded, merged and validated experiment.
#[derive(Clone, Debug)]
pub struct Experiment {
    /// The file the experiment was loaded from.
    pub path: PathBuf,
    /// The merged table (after `extends` and `--set`), as written to `config.resolved.toml`.
    pub table: Table,
    /// `[experiment]`.
    pub experiment: ExperimentSection,
    /// `[plugins]`.
    pub plugins: PluginsSection,
    /// `[control]`.
    pub control: ControlSection,
    /// `[safety]`.
    pub safety: SafetySection,
    /// `[sensing]`.
    pub sensing: SensingSection,
    /// `[calibration]`.
    pub calibration: CalibrationSection,
    /// `[recorder]`.
    pub recorder: RecorderSection,
    /// `[evaluation]`.
    pub evaluation: EvaluationSection,
    /// `[location]`.
    pub location: LocationSection,
    /// One table per role that the experiment names (world is optional).
    pub roles: BTreeMap<Role, RoleTable>,
    /// Where each key came from.
    pub sources: SourceMap,
}

const CORE_SECTIONS: [&str; 10] = [
    "experiment",
    "evaluation",
    "location",
    "plugins",
    "control",
    "safety",
    "sensing",
    "calibration",
    "recorder",
    "extends",
];

/// A role's table: its `plugin`, its `library` (resolved against the file that set it) and the
/// rest, the plugin's own config.
fn role_table(
    path: &Path,
    name: &str,
    value: &Value,
    sources: &SourceMap,
    err_at: &dyn Fn(&str, String) -> ConfigError,
) -> Result<RoleTable, ConfigError> {
    let Value::Table(t) = value else {
        return Err(err_at(name, format!("`{name}` must be a table")));
    };
    let mut config = t.clone();
    let plugin = match config.remove("plugin") {
        Some(Value::String(s)) => s,
        Some(_) => {
            let key = format!("{name}.plugin");
            return Err(err_at(&key, "`plugin` must be a string".into()));
        }
        None => {
            let message = format!("[{name}] needs `plugin = \"NAME\"` (see `seebelow plugins`)");
            return Err(err_at(name, message));
        }
    };
    let library = match config.remove("library") {
        Some(Value::String(s)) => {
            let file = sources
                .locate(&format!("{name}.library"))
                .map(|l| l.file)
                .unwrap_or_else(|| path.to_path_buf());
            let base_dir = path.parent().unwrap_or(Path::new("."));
            Some(file.parent().unwrap_or(base_dir).join(s))
        }
        Some(_) => {
            let key = format!("{name}.library");
            return Err(err_at(&key, "`library` must be a string".into()));
        }
        None => None,
    };
    Ok(RoleTable {
        plugin,
        library,
        config,
    })
}

impl Experiment {
    /// Loads an experiment file, following `extends`, then applies `--set` overrides.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ConfigError> {
        let mut sources = SourceMap::default();
        let mut table = load_chain(path, &mut sources, 0)?;
        for o in overrides {
            apply_override(&mut table, o, &mut sources)?;
        }
        Self::from_table(path, table, sources)
    }

    /// Validates a merged table.
    pub fn from_table(path: &Path, table: Table, sources: SourceMap) -> Result<Self, ConfigError> {
        let err_at = |key: &str, message: String| ConfigError::Invalid {
            location: sources.locate(key).unwrap_or_else(|| Location::file(path)),
            key: key.to_string(),
            message,
        };
        let role_tables: Vec<&str> = Role::ALL.iter().map(|r| r.table()).collect();
        for key in table.keys() {
            if !CORE_SECTIONS.contains(&key.as_str()) && !role_tables.contains(&key.as_str()) {
                let mut known: Vec<&str> = CORE_SECTIONS.to_vec();
                known.extend(&role_tables);
                return Err(err_at(
                    key,
                    format!("unknown key `{key}`; expected one of: {}", known.join(", ")),
                ));
            }
        }
        let experiment_value = table
            .get("experiment")
            .ok_or_else(|| err_at("experiment", "missing the [experiment] table".into()))?;
        let experiment: ExperimentSection =
            typed(experiment_value, "experiment", &sources, &err_at)?;
        let plugins: PluginsSection = section(&table, "plugins", &sources, &err_at)?;
        let control: ControlSection = section(&table, "control", &sources, &err_at)?;
        let safety: SafetySection = section(&table, "safety", &sources, &err_at)?;
        let sensing: SensingSection = section(&table, "sensing", &sources, &err_at)?;
        let calibration: CalibrationSection = section(&table, "calibration", &sources, &err_at)?;
        let recorder: RecorderSection = section(&table, "recorder", &sources, &err_at)?;
        let evaluation: EvaluationSection = section(&table, "evaluation", &sources, &err_at)?;
        let location: LocationSection = section(&table, "location", &sources, &err_at)?;
        let checks: [(&str, &dyn Validate); 8] = [
            ("experiment", &experiment),
            ("control", &control),
            ("safety", &safety),
            ("sensing", &sensing),
            ("calibration", &calibration),
            ("recorder", &recorder),
            ("evaluation", &evaluation),
            ("location", &location),
        ];
        for (name, section) in checks {
            section
                .validate()
                .map_err(|e| err_at(&format!("{name}.{}", e.key), e.message))?;
        }

        let mut roles = BTreeMap::new();
        for role in Role::ALL {
            let name = role.table();
            let Some(value) = table.get(name) else {
                if role == Role::World {
                    continue;
                }
                return Err(err_at(
                    name,
                    format!("missing the [{name}] table naming the {role} plugin"),
                ));
            };
            roles.insert(role, role_table(path, name, value, &sources, &err_at)?);
        }
        let mut location = location;
        location.tumor_test = Some(tumor_test(roles.get(&Role::PalpationStrategy)));
        Ok(Self {
            path: path.to_path_buf(),
            table,
            experiment,
            plugins,
            control,
            safety,
            sensing,
            calibration,
            recorder,
            evaluation,
            location,
            roles,
            sources,
        })
    }

    /// Plugin search directories named by the config, resolved against the file that set them.
    pub fn plugin_dirs(&self) -> Vec<PathBuf> {
        let file = self
            .sources
            .locate("plugins.paths")
            .map(|l| l.file)
            .unwrap_or_else(|| self.path.clone());
        let base = file.parent().unwrap_or(Path::new(".")).to_path_buf();
        self.plugins.paths.iter().map(|p| base.join(p)).collect()
    }

    /// The merged config as TOML text, with every path it names (`library`, `plugins.paths`)
    /// made absolute: the text means the same from any directory (`run --resume` reads it
    /// back from the run directory).
    pub fn resolved_toml(&self) -> String {
        let mut table = self.table.clone();
        let absolute = |p: &Path| {
            Value::String(
                std::path::absolute(p)
                    .unwrap_or_else(|_| p.to_path_buf())
                    .display()
                    .to_string(),
            )
        };
        for (role, t) in &self.roles {
            if let (Some(lib), Some(Value::Table(rt))) = (&t.library, table.get_mut(role.table())) {
                rt.insert("library".into(), absolute(lib));
            }
        }
        if !self.plugins.paths.is_empty() {
            let dirs = self.plugin_dirs().iter().map(|d| absolute(d)).collect();
            if let Some(Value::Table(pt)) = table.get_mut("plugins") {
                pt.insert("paths".into(), Value::Array(dirs));
            }
        }
        toml::to_string(&table).unwrap_or_default()
    }

    /// Maps a plugin's config error on `key` (relative to its role table) to a located error.
    pub fn plugin_config_error(&self, role: Role, key: Option<&str>, message: &str) -> ConfigError {
        let full = match key {
            Some(k) => format!("{}.{}", role.table(), k),
            None => role.table().to_string(),
        };
        ConfigError::Invalid {
            location: self
                .sources
                .locate(&full)
                .unwrap_or_else(|| Location::file(&self.path)),
            key: full,
            message: message.to_string(),
        }
    }
}

/// Deserializes a core section from its table, naming the exact key of a type error.
fn typed<T: serde::de::DeserializeOwned>(
    value: &Value,
    name: &str,
    sources: &SourceMap,
    err_at: &dyn Fn(&str, String) -> ConfigError,
) -> Result<T, ConfigError> {
    if !value.is_table() {
        return Err(err_at(name, format!("`{name}` must be a table")));
    }
    serde_path_to_error::deserialize(value.clone()).map_err(|e| {
        let path = e.path().to_string();
        let msg = e.inner().message().trim().to_string();
        // An unknown or missing field is named in the message, not in the path.
        let key = match (path.as_str(), quoted(&msg)) {
            ("." | "", Some(k)) => format!("{name}.{k}"),
            ("." | "", None) => name.to_string(),
            (p, _) => format!("{name}.{}", p.trim_start_matches('.')),
        };
        let from_set = sources
            .locate(&key)
            .is_some_and(|l| l.file.to_string_lossy().starts_with("--set "));
        let hint = if from_set && msg.starts_with("invalid type: string") {
            " (the --set value is not a TOML number, boolean or array, so it was read as a string)"
        } else {
            ""
        };
        err_at(&key, format!("{msg}{hint}"))
    })
}

/// A core section, or its defaults when the file has none.
fn section<T: serde::de::DeserializeOwned + Default>(
    table: &Table,
    name: &str,
    sources: &SourceMap,
    err_at: &dyn Fn(&str, String) -> ConfigError,
) -> Result<T, ConfigError> {
    match table.get(name) {
        None => Ok(T::default()),
        Some(v) => typed(v, name, sources, err_at),
    }
}

fn quoted(message: &str) -> Option<String> {
    let start = message.find('`')? + 1;
    let len = message[start..].find('`')?;
    Some(message[start..start + len].to_string())
}

/// Reads one file and everything it extends, merged (base first).
fn load_chain(path: &Path, sources: &mut SourceMap, depth: usize) -> Result<Table, ConfigError> {
    if depth > 16 {
        return Err(ConfigError::Invalid {
            location: Location::file(path),
            key: "extends".into(),
            message: "`extends` chain is deeper than 16 files (a cycle?)".into(),
        });
    }
    let text = seebelow_sdk::fs::read_text(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let mut table: Table = toml::from_str(&text).map_err(|e| ConfigError::Syntax {
        location: Location::at(path, &text, e.span().map(|s| s.start).unwrap_or(0)),
        message: e.message().trim().to_string(),
    })?;
    let mut own = BTreeMap::new();
    if let Ok(spanned) = toml::de::DeTable::parse(&text) {
        collect_spans(path, &text, "", spanned.get_ref(), &mut own);
    }
    let location = own
        .get("extends")
        .cloned()
        .unwrap_or_else(|| Location::file(path));
    let invalid = |message: String| ConfigError::Invalid {
        location: location.clone(),
        key: "extends".into(),
        message,
    };
    // One base file, or several merged in order (each overriding the ones before it).
    let rels: Vec<String> = match table.remove("extends") {
        None => Vec::new(),
        Some(Value::String(rel)) => vec![rel],
        Some(Value::Array(items)) => items
            .into_iter()
            .map(|v| match v {
                Value::String(rel) => Ok(rel),
                _ => Err(invalid(
                    "`extends` must be a path string or an array of path strings".into(),
                )),
            })
            .collect::<Result<_, _>>()?,
        Some(_) => {
            return Err(invalid(
                "`extends` must be a path string or an array of path strings".into(),
            ));
        }
    };
    let mut base: Option<Table> = None;
    for rel in rels {
        let base_path = path.parent().unwrap_or(Path::new(".")).join(&rel);
        if !base_path.exists() {
            return Err(invalid(format!(
                "extended file `{}` does not exist",
                base_path.display()
            )));
        }
        let next = load_chain(&base_path, sources, depth + 1)?;
        base = Some(match base {
            Some(mut b) => {
                merge_experiment(&mut b, next);
                b
            }
            None => next,
        });
    }
    sources.files.push(path.to_path_buf());
    sources.keys.extend(own);
    Ok(match base {
        Some(mut base) => {
            merge_experiment(&mut base, table);
            base
        }
        None => table,
    })
}

fn collect_spans(
    path: &Path,
    text: &str,
    prefix: &str,
    table: &toml::de::DeTable<'_>,
    out: &mut BTreeMap<String, Location>,
) {
    for (key, value) in table.iter() {
        let name = if prefix.is_empty() {
            key.get_ref().to_string()
        } else {
            format!("{prefix}.{}", key.get_ref())
        };
        out.insert(name.clone(), Location::at(path, text, key.span().start));
        if let toml::de::DeValue::Table(t) = value.get_ref() {
            collect_spans(path, text, &name, t, out);
        }
    }
}

/// True when `over` names a different plugin than `base` for the same role table.
fn swaps_plugin(base: &Table, over: &Table) -> bool {
    matches!(
        (base.get("plugin"), over.get("plugin")),
        (Some(a), Some(b)) if a != b
    )
}

/// Merges an extending file into its base. A role table that names another plugin replaces
/// the base's table whole, since the base's keys belong to the other plugin.
pub fn merge_experiment(base: &mut Table, over: Table) {
    for (k, v) in over {
        let is_role = Role::ALL.iter().any(|r| r.table() == k);
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if is_role && swaps_plugin(b, &o) => {
                *b = o;
            }
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Deep-merges `over` into `base`: tables merge, everything else is replaced.
pub fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Applies one `key.path=value` override; the value is TOML, or a bare string.
fn apply_override(
    table: &mut Table,
    spec: &str,
    sources: &mut SourceMap,
) -> Result<(), ConfigError> {
    let bad = |message: String| ConfigError::Override {
        spec: spec.to_string(),
        message,
    };
    let (key, raw) = spec
        .split_once('=')
        .ok_or_else(|| bad("expected KEY.PATH=VALUE".into()))?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(|p| p.is_empty()) {
        return Err(bad("empty key".into()));
    }
    if key == "extends" || key.starts_with("extends.") {
        return Err(bad(
            "`extends` cannot be overridden: write a file with `extends = \"…\"` and the keys to change, and run that".into(),
        ));
    }
    let raw = raw.trim();
    let value = toml::from_str::<Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_string()));
    let parts: Vec<&str> = key.split('.').collect();
    // `--set sampler.plugin=other` swaps the plugin: the old plugin's keys go with it.
    if let [role, "plugin"] = parts[..]
        && Role::ALL.iter().any(|r| r.table() == role)
        && let Some(Value::Table(t)) = table.get_mut(role)
        && t.get("plugin") != Some(&value)
    {
        t.clear();
    }
    let mut cur = table;
    for (i, part) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        cur = match entry {
            Value::Table(t) => t,
            _ => {
                return Err(bad(format!("`{}` is not a table", parts[..=i].join("."))));
            }
        };
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    sources.keys.insert(
        key.to_string(),
        Location {
            file: PathBuf::from(format!("--set {spec}")),
            line: 0,
            column: 0,
        },
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    const ROLES: &str = r#"
[scene]
plugin = "s"
[force_sensor]
plugin = "f"
[robot]
plugin = "r"
[registration]
plugin = "g"
[sampler]
plugin = "a"
x = 1
[strategy]
plugin = "t"
[reconstructor]
plugin = "c"
"#;

    #[test]
    fn extends_several_files_merges_them_in_order() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "base.toml",
            &format!("[experiment]\nname = \"b\"\npalpations = 5\nseed = 3\n{ROLES}"),
        );
        write(
            dir.path(),
            "calibration.toml",
            "[experiment]\npalpations = 9\n[location]\nmin_force_n = 1.5\n",
        );
        let child = write(
            dir.path(),
            "child.toml",
            "extends = [\"base.toml\", \"calibration.toml\"]\n[experiment]\nname = \"c\"\n",
        );
        let e = Experiment::load(&child, &[]).unwrap();
        assert_eq!(e.experiment.name, "c");
        assert_eq!(
            e.experiment.palpations, 9,
            "the later base overrides the earlier"
        );
        assert_eq!(e.experiment.seed, 3, "the earlier base's own keys survive");
        assert_eq!(e.location.min_force_n, 1.5);
        let bad = write(dir.path(), "bad.toml", "extends = [\"base.toml\", 3]\n");
        let err = Experiment::load(&bad, &[]).unwrap_err().to_string();
        assert!(
            err.contains("array of path strings") && err.contains("bad.toml"),
            "{err}"
        );
        let missing = write(
            dir.path(),
            "missing.toml",
            "extends = [\"base.toml\", \"no.toml\"]\n",
        );
        let err = Experiment::load(&missing, &[]).unwrap_err().to_string();
        assert!(
            err.contains("no.toml") && err.contains("does not exist"),
            "{err}"
        );
    }

    #[test]
    fn the_locator_gets_the_strategys_tumor_test() {
        let dir = tempfile::tempdir().unwrap();
        let base = format!("[experiment]\nname = \"b\"\npalpations = 5\n{ROLES}");
        let plain = write(dir.path(), "plain.toml", &base);
        let d = seebelow_control::palpation::ProbeConfig::default();
        let t = Experiment::load(&plain, &[])
            .unwrap()
            .location
            .tumor_test
            .unwrap();
        assert_eq!(
            (t.force_threshold_n, t.depth_threshold_m),
            (d.force_threshold_n, d.depth_threshold_m)
        );
        let set = write(
            dir.path(),
            "set.toml",
            &format!("{base}[strategy.probe]\ndepth_threshold_m = 0.0125\nforce_threshold_n = 4\n"),
        );
        let t = Experiment::load(&set, &[])
            .unwrap()
            .location
            .tumor_test
            .unwrap();
        assert_eq!((t.force_threshold_n, t.depth_threshold_m), (4.0, 0.0125));
    }

    #[test]
    fn extends_and_set_override_in_order() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "base.toml",
            &format!("[experiment]\nname = \"b\"\npalpations = 5\n{ROLES}"),
        );
        let child = write(
            dir.path(),
            "child.toml",
            "extends = \"base.toml\"\n[experiment]\nname = \"c\"\n[sampler]\nplugin = \"z\"\n",
        );
        let e = Experiment::load(&child, &["experiment.palpations=7".into()]).unwrap();
        assert_eq!(e.experiment.name, "c");
        assert_eq!(e.experiment.palpations, 7);
        assert_eq!(e.experiment.seed, 0, "defaults fill what no file sets");
        let s = &e.roles[&Role::Sampler];
        assert_eq!(s.plugin, "z");
        assert!(
            s.config.is_empty(),
            "a swapped plugin drops the base's keys"
        );
        let same = write(
            dir.path(),
            "same.toml",
            "extends = \"base.toml\"\n[sampler]\nplugin = \"a\"\ny = 2\n",
        );
        let e = Experiment::load(&same, &[]).unwrap();
        let s = &e.roles[&Role::Sampler];
        assert_eq!(
            s.config.get("x"),
            Some(&Value::Integer(1)),
            "base keys survive"
        );
        assert_eq!(s.config.get("y"), Some(&Value::Integer(2)));
        let e = Experiment::load(&same, &["sampler.plugin=q".into()]).unwrap();
        assert!(e.roles[&Role::Sampler].config.is_empty());
        assert_eq!(e.sources.files().len(), 2);
    }

    #[test]
    fn unknown_core_key_names_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "x.toml",
            &format!("[experiment]\nname = \"b\"\npalpations = 5\n  bogus = 1\n{ROLES}"),
        );
        let err = Experiment::load(&p, &[]).unwrap_err();
        let ConfigError::Invalid { location, key, .. } = &err else {
            panic!("{err}")
        };
        assert_eq!(key, "experiment.bogus");
        assert_eq!((location.line, location.column), (4, 3));
        assert!(err.to_string().contains("x.toml:4:3"), "{err}");
    }

    #[test]
    fn unknown_top_level_table_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "x.toml",
            &format!(
                "[experiment]\nname = \"b\"\npalpations = 5\n{ROLES}\n[samplr]\nplugin = \"a\"\n"
            ),
        );
        let err = Experiment::load(&p, &[]).unwrap_err();
        assert!(err.to_string().contains("unknown key `samplr`"), "{err}");
        assert!(err.to_string().contains("x.toml:21:2"), "{err}");
    }

    #[test]
    fn bad_override_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = write(
            dir.path(),
            "x.toml",
            &format!("[experiment]\nname = \"b\"\npalpations = 5\n{ROLES}"),
        );
        assert!(Experiment::load(&p, &["nothing".into()]).is_err());
        assert!(Experiment::load(&p, &["experiment.name.x=1".into()]).is_err());
        let e = Experiment::load(&p, &["sampler.mode=fast".into()]).unwrap();
        assert_eq!(
            e.roles[&Role::Sampler].config.get("mode"),
            Some(&Value::String("fast".into()))
        );
    }

    mod fuzz {
        //! Experiment files from arbitrary and mutated text, and arbitrary `--set` values:
        //! a located error or an experiment, never a panic.

        use super::*;
        use proptest::prelude::*;

        fn mock() -> String {
            std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mock.toml"),
            )
            .expect("configs/mock.toml")
        }

        fn load_text(text: &str, set: &[String]) -> Result<Experiment, ConfigError> {
            let dir = tempfile::tempdir().expect("tempdir");
            let p = write(dir.path(), "x.toml", text);
            Experiment::load(&p, set)
        }

        #[test]
        fn the_mock_config_loads() {
            load_text(&mock(), &[]).expect("mock.toml");
        }

        proptest! {
            #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

            #[test]
            fn arbitrary_text_never_panics(text in "\\PC{0,300}") {
                let _ = load_text(&text, &[]);
            }

            #[test]
            fn mutated_configs_never_panic(
                edits in prop::collection::vec((any::<prop::sample::Index>(), any::<char>()), 1..6),
            ) {
                let mut chars: Vec<char> = mock().chars().collect();
                for (i, c) in edits {
                    let i = i.index(chars.len());
                    chars[i] = c;
                }
                let text: String = chars.into_iter().collect();
                let _ = load_text(&text, &[]);
            }

            #[test]
            fn arbitrary_overrides_never_panic(
                key in "(experiment|safety|control|sensing|sampler|extends)\\.?[a-z_.]{0,20}",
                value in "\\PC{0,30}",
            ) {
                let _ = load_text(&mock(), &[format!("{key}={value}")]);
            }

            #[test]
            fn any_accepted_safety_section_has_every_limit_on(
                hard in prop::num::f64::ANY,
                cmd in prop::num::f64::ANY,
                speed in prop::num::f64::ANY,
            ) {
                let set = [
                    format!("safety.hard_force_limit_n={hard:?}"),
                    format!("safety.max_command_force_n={cmd:?}"),
                    format!("safety.max_speed_m_s={speed:?}"),
                ];
                if let Ok(e) = load_text(&mock(), &set) {
                    let s = &e.safety;
                    prop_assert!(s.hard_force_limit_n > 0.0 && s.hard_force_limit_n <= crate::validate::ceiling::FORCE_N);
                    prop_assert!(s.max_command_force_n > 0.0 && s.max_command_force_n <= s.hard_force_limit_n);
                    prop_assert!(s.max_speed_m_s > 0.0 && s.max_speed_m_s <= crate::validate::ceiling::SPEED_M_S);
                }
            }
        }
    }

    #[test]
    fn schema_mentions_every_section() {
        let s = json_schema();
        for k in ["experiment", "sampler", "safety", "palpations"] {
            assert!(s.contains(k), "{k}");
        }
    }
}
