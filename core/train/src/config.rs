//! The training config file (`configs/train/*.toml`): what to train, how long, and the
//! phantom randomisation ranges (SI units: m, Pa, rad).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::TrainError;

/// The whole training file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// The optimiser and episodes.
    pub train: TrainSection,
    /// Phantom randomisation (training and held-out phantoms alike).
    #[serde(default)]
    pub randomise: RandomiseSection,
    /// The held-out evaluation.
    #[serde(default)]
    pub heldout: HeldoutSection,
}

/// What the reward is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reward {
    /// World-frame F-score of the reconstruction, the located tumor surface (`summary.json`
    /// `evaluation.world.fscore`).
    World,
    /// World-frame F-score of the tip-centre surface (`evaluation_tip`).
    Tip,
    /// The mean of the two.
    Mean,
}

/// `[train]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    /// Base experiment file (relative to the training file): bench, strategy, reconstructor,
    /// evaluation. Its `[world]` tumors and layers are replaced per episode.
    pub base: String,
    /// Seed of everything (episode phantoms and trial seeds, the optimiser's draws).
    pub seed: u64,
    /// CEM generations.
    pub generations: u32,
    /// Candidates per generation (the first is the current mean).
    pub population: u32,
    /// Candidates kept to refit the distribution.
    pub elite: u32,
    /// Episodes per generation, shared by every candidate (common random numbers).
    pub episodes: u32,
    /// Palpation budgets; each episode draws one.
    pub budgets: Vec<u32>,
    /// The reward.
    pub reward: Reward,
    /// Initial standard deviation of every weight.
    pub init_std: f64,
    /// Floor of the per-weight standard deviation.
    pub min_std: f64,
    /// Weight of the new elite statistics in the update (1 = plain CEM).
    pub smoothing: f64,
    /// Policy features (names as in weights files).
    pub features: Vec<String>,
    /// Hidden tanh units (0: linear policy).
    pub hidden: u32,
    /// Episodes of the final selection between the initial policy, the mean at half time and
    /// the final mean (fresh episodes of the training stream, shared by the three); 0 ships
    /// the final mean without it.
    pub validation_episodes: u32,
    /// `--set`-style overrides of the base experiment for training episodes only (e.g.
    /// `"scene.stride=3"`, a coarser camera scan that halves the registration's cost); the
    /// held-out comparison always runs the base experiment as it is.
    pub overrides: Vec<String>,
}

impl Default for TrainSection {
    fn default() -> Self {
        TrainSection {
            base: "../sim-hemisphere.toml".into(),
            seed: 1,
            generations: 12,
            population: 10,
            elite: 3,
            episodes: 6,
            budgets: vec![20, 30, 50],
            reward: Reward::World,
            init_std: 0.3,
            min_std: 0.03,
            smoothing: 0.7,
            features: [
                "p_tumor",
                "p_neighbourhood",
                "std",
                "d_palpated",
                "d_hit",
                "d_border",
                "hit_cover",
                "p_novelty",
                "ln_coverage",
                "p_hit_novelty",
                "edge",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            hidden: 0,
            validation_episodes: 16,
            overrides: Vec::new(),
        }
    }
}

/// A closed range `[lo, hi]` to draw uniformly from.
pub type Range = [f64; 2];

/// `[randomise]`: phantom ranges. Tumors sit on the muscle; the phantom frame is the base
/// experiment's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomiseSection {
    /// Shapes to draw from (uniformly): `hemisphere`, `ellipsoid`, `crescent`, `blob`.
    pub shapes: Vec<String>,
    /// Tumor centre: each coordinate uniform in `[−r, r]` around the ROI centre (m).
    pub position_m: f64,
    /// Yaw of the tumor (rad).
    pub yaw_rad: Range,
    /// Hemisphere radius (m).
    pub hemisphere_radius_m: Range,
    /// Ellipsoid semi-axis along its x (m).
    pub ellipsoid_a_m: Range,
    /// Ellipsoid semi-axis along its y (m).
    pub ellipsoid_b_m: Range,
    /// Ellipsoid height (m).
    pub ellipsoid_c_m: Range,
    /// Crescent outer radius (m).
    pub crescent_radius_m: Range,
    /// Crescent cut radius as a fraction of its radius.
    pub crescent_cut_fraction: Range,
    /// Crescent cut offset as a fraction of its radius.
    pub crescent_offset_fraction: Range,
    /// Crescent height (m).
    pub crescent_height_m: Range,
    /// Blob mean plan radius r₀ (m).
    pub blob_radius_m: Range,
    /// Blob height (m).
    pub blob_height_m: Range,
    /// Blob lobe amplitudes a₂, a₃, a₄: each uniform in `[0, max]` (their sum capped at 0.5).
    pub blob_lobe_max: f64,
    /// Skin thickness (m).
    pub skin_m: Range,
    /// Fat thickness (m).
    pub fat_m: Range,
    /// Muscle thickness (m).
    pub muscle_m: Range,
    /// Skin Young's modulus (Pa).
    pub skin_modulus_pa: Range,
    /// Fat Young's modulus (Pa).
    pub fat_modulus_pa: Range,
    /// Muscle Young's modulus (Pa).
    pub muscle_modulus_pa: Range,
    /// Tissue left above the tumor's top, at least (m): heights are capped at fat − this.
    pub min_cover_m: f64,
}

impl Default for RandomiseSection {
    fn default() -> Self {
        RandomiseSection {
            shapes: ["hemisphere", "ellipsoid", "crescent", "blob"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            position_m: 0.007,
            yaw_rad: [0.0, std::f64::consts::TAU],
            hemisphere_radius_m: [0.007, 0.011],
            ellipsoid_a_m: [0.008, 0.013],
            ellipsoid_b_m: [0.006, 0.010],
            ellipsoid_c_m: [0.006, 0.009],
            crescent_radius_m: [0.008, 0.011],
            crescent_cut_fraction: [0.7, 0.9],
            crescent_offset_fraction: [0.7, 0.9],
            crescent_height_m: [0.006, 0.008],
            blob_radius_m: [0.007, 0.010],
            blob_height_m: [0.006, 0.009],
            blob_lobe_max: 0.2,
            skin_m: [0.0035, 0.0045],
            fat_m: [0.013, 0.017],
            muscle_m: [0.009, 0.011],
            skin_modulus_pa: [36e3, 44e3],
            fat_modulus_pa: [13.5e3, 16.5e3],
            muscle_modulus_pa: [72e3, 88e3],
            min_cover_m: 0.003,
        }
    }
}

/// `[heldout]`: the evaluation on phantoms never used in training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeldoutSection {
    /// Seed of the held-out phantom stream (must differ from `train.seed`).
    pub seed: u64,
    /// Random held-out phantoms.
    pub phantoms: u32,
    /// Experiment files (relative to the training file) whose `[world]` is also held out
    /// (the Table 1 phantoms).
    pub extra: Vec<String>,
    /// Budgets to evaluate.
    pub budgets: Vec<u32>,
    /// Samplers to compare (plugin names; `rl` uses the trained weights).
    pub samplers: Vec<String>,
}

impl Default for HeldoutSection {
    fn default() -> Self {
        HeldoutSection {
            seed: 1_000_003,
            phantoms: 28,
            extra: vec![
                "../sim-hemisphere.toml".into(),
                "../sim-crescent.toml".into(),
            ],
            budgets: vec![20, 30, 50],
            samplers: ["rl", "random", "bo-ei", "lse", "coverage"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
        }
    }
}

/// A loaded training file and where it is.
#[derive(Clone, Debug)]
pub struct LoadedConfig {
    /// The file.
    pub path: PathBuf,
    /// Its text after `--set` overrides (for the report).
    pub text: String,
    /// The parsed config.
    pub config: TrainConfig,
}

impl LoadedConfig {
    /// A path in the config, resolved against the training file's directory.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }
}

fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty()).ok_or("empty key")?;
    let mut t = table;
    for p in parts {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("`{p}` is not a table"))?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Parses `k=v` (a TOML value, or a bare string).
fn parse_override(s: &str) -> Result<(String, toml::Value), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}`: expected KEY=VALUE"))?;
    let v = v.trim();
    let value = toml::from_str::<toml::Table>(&format!("v = {v}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(v.to_string()));
    Ok((k.trim().to_string(), value))
}

impl TrainConfig {
    /// Loads a training file, applies `--set key=value` overrides and validates it.
    pub fn load(path: &Path, overrides: &[String]) -> Result<LoadedConfig, TrainError> {
        let text = seebelow_sdk::fs::read_text(path).map_err(|e| TrainError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let bad = |message: String| TrainError::Config {
            path: path.to_path_buf(),
            message,
        };
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        for o in overrides {
            let (k, v) = parse_override(o).map_err(&bad)?;
            set_dotted(&mut table, &k, v).map_err(|m| bad(format!("--set {o}: {m}")))?;
        }
        let text = toml::to_string(&table).unwrap_or_default();
        let config: TrainConfig = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        config.validate().map_err(bad)?;
        Ok(LoadedConfig {
            path: path.to_path_buf(),
            text,
            config,
        })
    }

    /// Checks ranges and counts; the message names the key.
    pub fn validate(&self) -> Result<(), String> {
        let t = &self.train;
        if t.generations == 0 {
            return Err("train.generations must be at least 1".into());
        }
        if t.population < 2 {
            return Err("train.population must be at least 2".into());
        }
        if t.elite == 0 || t.elite > t.population {
            return Err(format!(
                "train.elite must be in 1..={} (the population)",
                t.population
            ));
        }
        if t.episodes == 0 {
            return Err("train.episodes must be at least 1".into());
        }
        if t.budgets.is_empty() || t.budgets.contains(&0) {
            return Err("train.budgets must list positive palpation budgets".into());
        }
        for (k, v) in [("train.init_std", t.init_std), ("train.min_std", t.min_std)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{k} must be finite and ≥ 0, got {v}"));
            }
        }
        if !(t.smoothing.is_finite() && t.smoothing > 0.0 && t.smoothing <= 1.0) {
            return Err(format!(
                "train.smoothing must be in (0, 1], got {}",
                t.smoothing
            ));
        }
        if t.features.is_empty() {
            return Err("train.features must list at least one feature".into());
        }
        for f in &t.features {
            if seebelow_learn::Feature::from_name(f).is_none() {
                let known: Vec<&str> = seebelow_learn::Feature::ALL
                    .iter()
                    .map(|f| f.name())
                    .collect();
                return Err(format!(
                    "train.features: unknown feature `{f}`; known: {}",
                    known.join(", ")
                ));
            }
        }
        if t.hidden as usize > seebelow_learn::policy::MAX_HIDDEN {
            return Err(format!(
                "train.hidden must be at most {}",
                seebelow_learn::policy::MAX_HIDDEN
            ));
        }
        let r = &self.randomise;
        if r.shapes.is_empty() {
            return Err("randomise.shapes must list at least one shape".into());
        }
        for s in &r.shapes {
            if !["hemisphere", "ellipsoid", "crescent", "blob"].contains(&s.as_str()) {
                return Err(format!(
                    "randomise.shapes: unknown shape `{s}`; use hemisphere, ellipsoid, crescent or blob"
                ));
            }
        }
        let ranges: [(&str, Range); 18] = [
            ("yaw_rad", r.yaw_rad),
            ("hemisphere_radius_m", r.hemisphere_radius_m),
            ("ellipsoid_a_m", r.ellipsoid_a_m),
            ("ellipsoid_b_m", r.ellipsoid_b_m),
            ("ellipsoid_c_m", r.ellipsoid_c_m),
            ("crescent_radius_m", r.crescent_radius_m),
            ("crescent_cut_fraction", r.crescent_cut_fraction),
            ("crescent_offset_fraction", r.crescent_offset_fraction),
            ("crescent_height_m", r.crescent_height_m),
            ("blob_radius_m", r.blob_radius_m),
            ("blob_height_m", r.blob_height_m),
            ("skin_m", r.skin_m),
            ("fat_m", r.fat_m),
            ("muscle_m", r.muscle_m),
            ("skin_modulus_pa", r.skin_modulus_pa),
            ("fat_modulus_pa", r.fat_modulus_pa),
            ("muscle_modulus_pa", r.muscle_modulus_pa),
            ("position_m", [0.0, r.position_m]),
        ];
        for (k, [lo, hi]) in ranges {
            if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                return Err(format!(
                    "randomise.{k} must be [lo, hi] with lo ≤ hi, got [{lo}, {hi}]"
                ));
            }
            if k != "yaw_rad" && lo < 0.0 {
                return Err(format!("randomise.{k} must not be negative"));
            }
        }
        if !(r.blob_lobe_max.is_finite() && (0.0..=0.25).contains(&r.blob_lobe_max)) {
            return Err("randomise.blob_lobe_max must be in [0, 0.25]".into());
        }
        if !(r.min_cover_m.is_finite() && r.min_cover_m >= 0.0) {
            return Err("randomise.min_cover_m must be ≥ 0".into());
        }
        let h = &self.heldout;
        if h.seed == t.seed {
            return Err(
                "heldout.seed must differ from train.seed (held-out phantoms are never trained on)"
                    .into(),
            );
        }
        if h.budgets.is_empty() || h.budgets.contains(&0) {
            return Err("heldout.budgets must list positive palpation budgets".into());
        }
        if h.samplers.is_empty() {
            return Err("heldout.samplers must list at least one sampler".into());
        }
        Ok(())
    }
}
