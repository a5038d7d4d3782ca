//! The scoring policy and its weights file.
//!
//! A policy maps a cell's features `f` (a chosen subset of [`Feature`], in a chosen order) to a
//! score; the sampler palpates the unvisited valid cell of largest score. With `hidden = H`:
//!
//! `score(f) = Σₖ linearₖ fₖ + Σₕ w2ₕ · tanh(b1ₕ + Σₖ w1ₕₖ fₖ)`
//!
//! (`H = 0`: a linear policy). Weights files are TOML:
//!
//! ```toml
//! format = "seebelow-rl-policy"
//! version = 1
//! [policy]
//! features = ["p_tumor", "d_hit"]
//! hidden = 0
//! linear = [1.0, 0.5]
//! [meta]          # optional, free-form (training provenance)
//! seed = 7
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::features::{Feature, FeatureMatrix};

/// The `format` string of a weights file.
pub const FORMAT: &str = "seebelow-rl-policy";
/// The weights-file version this code reads and writes.
pub const VERSION: u32 = 1;
/// Largest hidden layer accepted (keeps a policy "tiny").
pub const MAX_HIDDEN: usize = 64;

/// What can be wrong with a policy or its weights file.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// The weights file cannot be read (missing, unreadable).
    #[error("weights file `{path}`: cannot read it: {source}")]
    Read {
        /// The file, as resolved.
        path: PathBuf,
        /// Why (missing, not a regular file, too large, not UTF-8).
        source: seebelow_sdk::fs::ReadError,
    },
    /// The weights file is not valid TOML of the expected layout.
    #[error("weights file `{path}`: malformed: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// The policy is well formed TOML but its contents are wrong.
    #[error("{source_name}: `{key}`: {message}")]
    Invalid {
        /// Where the policy came from (a file, or the inline `policy` table).
        source_name: String,
        /// The offending key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// The weights file cannot be written.
    #[error("weights file `{path}`: cannot write it: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// A policy as written in a weights file or an inline `policy` table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Feature names (see [`Feature::name`]), the order of the weights below.
    pub features: Vec<String>,
    /// Hidden tanh units (0: linear policy).
    #[serde(default)]
    pub hidden: usize,
    /// Linear weights, one per feature.
    pub linear: Vec<f64>,
    /// Hidden-layer weights, `hidden × features`, row-major (empty when `hidden = 0`).
    #[serde(default)]
    pub w1: Vec<f64>,
    /// Hidden-layer biases, one per hidden unit.
    #[serde(default)]
    pub b1: Vec<f64>,
    /// Output weights of the hidden units, one per hidden unit.
    #[serde(default)]
    pub w2: Vec<f64>,
}

impl PolicySpec {
    /// A linear policy (no hidden units) on the named features, one weight each.
    pub fn linear(features: &[&str], linear: Vec<f64>) -> PolicySpec {
        PolicySpec {
            features: features.iter().map(|s| s.to_string()).collect(),
            hidden: 0,
            linear,
            w1: Vec::new(),
            b1: Vec::new(),
            w2: Vec::new(),
        }
    }
}

/// A weights file: format tag, version, the policy and free-form metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsFile {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// The policy.
    pub policy: PolicySpec,
    /// Free-form provenance (training config, seed, rewards).
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub meta: toml::Table,
}

/// A validated policy, ready to score cells.
#[derive(Clone, Debug, PartialEq)]
pub struct Policy {
    features: Vec<Feature>,
    hidden: usize,
    linear: Vec<f64>,
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
}

impl Policy {
    /// Validates a spec; errors name `source_name` (a file or "inline policy") and the key.
    pub fn from_spec(spec: &PolicySpec, source_name: &str) -> Result<Policy, PolicyError> {
        let invalid = |key: &str, message: String| PolicyError::Invalid {
            source_name: source_name.to_string(),
            key: key.to_string(),
            message,
        };
        if spec.features.is_empty() {
            return Err(invalid("features", "lists no feature".into()));
        }
        let mut features = Vec::new();
        for name in &spec.features {
            let f = Feature::from_name(name).ok_or_else(|| {
                let known: Vec<&str> = Feature::ALL.iter().map(|f| f.name()).collect();
                invalid(
                    "features",
                    format!(
                        "unknown feature `{name}`; known features: {}",
                        known.join(", ")
                    ),
                )
            })?;
            if features.contains(&f) {
                return Err(invalid("features", format!("`{name}` is listed twice")));
            }
            features.push(f);
        }
        let k = features.len();
        let h = spec.hidden;
        if h > MAX_HIDDEN {
            return Err(invalid(
                "hidden",
                format!("{h} hidden units; at most {MAX_HIDDEN}"),
            ));
        }
        for (key, values, want) in [
            ("linear", &spec.linear, k),
            ("w1", &spec.w1, h * k),
            ("b1", &spec.b1, h),
            ("w2", &spec.w2, h),
        ] {
            if values.len() != want {
                return Err(invalid(
                    key,
                    format!(
                        "has {} values, expected {want} ({k} features, {h} hidden units)",
                        values.len()
                    ),
                ));
            }
            if let Some((i, v)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(invalid(
                    key,
                    format!("value {i} is {v}; weights must be finite"),
                ));
            }
        }
        Ok(Policy {
            features,
            hidden: h,
            linear: spec.linear.clone(),
            w1: spec.w1.clone(),
            b1: spec.b1.clone(),
            w2: spec.w2.clone(),
        })
    }

    /// The spec of this policy (for writing it back).
    pub fn to_spec(&self) -> PolicySpec {
        PolicySpec {
            features: self.features.iter().map(|f| f.name().to_string()).collect(),
            hidden: self.hidden,
            linear: self.linear.clone(),
            w1: self.w1.clone(),
            b1: self.b1.clone(),
            w2: self.w2.clone(),
        }
    }

    /// The features it reads, in weight order.
    pub fn features(&self) -> &[Feature] {
        &self.features
    }

    /// Hidden units.
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// Number of parameters.
    pub fn n_params(&self) -> usize {
        self.linear.len() + self.w1.len() + self.b1.len() + self.w2.len()
    }

    /// Every parameter as one vector: linear, w1, b1, w2.
    pub fn params(&self) -> Vec<f64> {
        let mut p = self.linear.clone();
        p.extend(&self.w1);
        p.extend(&self.b1);
        p.extend(&self.w2);
        p
    }

    /// The same architecture with new parameters (the layout of [`Self::params`]); `None`
    /// when the length is wrong or a value is not finite.
    pub fn with_params(&self, params: &[f64]) -> Option<Policy> {
        if params.len() != self.n_params() || params.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let k = self.features.len();
        let h = self.hidden;
        let (linear, rest) = params.split_at(k);
        let (w1, rest) = rest.split_at(h * k);
        let (b1, w2) = rest.split_at(h);
        Some(Policy {
            features: self.features.clone(),
            hidden: h,
            linear: linear.to_vec(),
            w1: w1.to_vec(),
            b1: b1.to_vec(),
            w2: w2.to_vec(),
        })
    }

    /// The score of one cell from its full feature row (in [`Feature::ALL`] order).
    pub fn score_row(&self, row: &[f64]) -> f64 {
        let x = |j: usize| row.get(self.features[j].index()).copied().unwrap_or(0.0);
        let k = self.features.len();
        let mut s: f64 = (0..k).map(|j| self.linear[j] * x(j)).sum();
        for u in 0..self.hidden {
            let a: f64 = self.b1[u] + (0..k).map(|j| self.w1[u * k + j] * x(j)).sum::<f64>();
            s += self.w2[u] * a.tanh();
        }
        s
    }

    /// Scores of every cell of a feature matrix.
    pub fn score_all(&self, m: &FeatureMatrix) -> Vec<f64> {
        (0..m.cells).map(|i| self.score_row(m.row(i))).collect()
    }

    /// Reads and validates a weights file.
    pub fn load(path: &Path) -> Result<Policy, PolicyError> {
        let text = seebelow_sdk::fs::read_text(path).map_err(|source| PolicyError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates weights-file text (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Policy, PolicyError> {
        let file: WeightsFile = toml::from_str(text).map_err(|e| PolicyError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim().to_string(),
        })?;
        let name = format!("weights file `{}`", path.display());
        if file.format != FORMAT {
            return Err(PolicyError::Invalid {
                source_name: name,
                key: "format".into(),
                message: format!("is `{}`, expected `{FORMAT}`", file.format),
            });
        }
        if file.version != VERSION {
            return Err(PolicyError::Invalid {
                source_name: name,
                key: "version".into(),
                message: format!("is {}, this build reads version {VERSION}", file.version),
            });
        }
        Self::from_spec(&file.policy, &name)
    }

    /// The weights-file text of this policy with `meta`.
    pub fn to_file_text(&self, meta: toml::Table) -> String {
        let file = WeightsFile {
            format: FORMAT.into(),
            version: VERSION,
            policy: self.to_spec(),
            meta,
        };
        toml::to_string(&file).unwrap_or_default()
    }

    /// Writes a weights file.
    pub fn save(&self, path: &Path, meta: toml::Table) -> Result<(), PolicyError> {
        std::fs::write(path, self.to_file_text(meta)).map_err(|source| PolicyError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    /// A linear policy over `features` that ranks cells exactly like the `coverage` sampler
    /// (`ln_coverage` weight 1, every other weight 0), the trainer's starting point.
    pub fn coverage_like(features: &[Feature]) -> Policy {
        let mut fs: Vec<Feature> = features.to_vec();
        if !fs.contains(&Feature::LnCoverage) {
            fs.push(Feature::LnCoverage);
        }
        let linear = fs
            .iter()
            .map(|f| if *f == Feature::LnCoverage { 1.0 } else { 0.0 })
            .collect();
        Policy {
            features: fs,
            hidden: 0,
            linear,
            w1: Vec::new(),
            b1: Vec::new(),
            w2: Vec::new(),
        }
    }

    /// The same policy with `hidden` tanh units (weights from `init`, one per new
    /// parameter: w1 then b1 then w2).
    pub fn with_hidden(&self, hidden: usize, init: &mut dyn FnMut() -> f64) -> Policy {
        let k = self.features.len();
        let w1 = (0..hidden * k).map(|_| init()).collect();
        let b1 = (0..hidden).map(|_| init()).collect();
        let w2 = (0..hidden).map(|_| init()).collect();
        Policy {
            features: self.features.clone(),
            hidden,
            linear: self.linear.clone(),
            w1,
            b1,
            w2,
        }
    }
}
