//! `mock-sampler`: visits cells in a scripted order, and can be told to fail.
#![cfg_attr(not(test), warn(clippy::unwrap_used))]

use seebelow_sdk::serde::{Deserialize, Serialize};
use seebelow_sdk::*;

/// Config of [`ScriptedSampler`].
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(crate = "seebelow_sdk::serde", deny_unknown_fields, default)]
pub struct ScriptedConfig {
    /// Cells to visit, in order (linear indices); empty: every valid cell with `stride`.
    pub cells: Vec<u32>,
    /// Visit every `stride`-th valid cell when `cells` is empty.
    pub stride: u32,
    /// Which call (1-based count of `propose` calls) to fail in; 0: never.
    pub fail_at_propose: u32,
    /// How to fail: `"panic"`, `"error"` or `"nan"` (a NaN estimate).
    pub fail_with: String,
    /// What `model` reports, as `[name, value]` pairs, passed on unchecked (to test the host's
    /// checks); empty: no model.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub model: Vec<(String, f64)>,
}

impl Default for ScriptedConfig {
    fn default() -> Self {
        Self {
            cells: Vec::new(),
            stride: 7,
            fail_at_propose: 0,
            fail_with: "panic".into(),
            model: Vec::new(),
        }
    }
}

/// A sampler that follows a script.
pub struct ScriptedSampler {
    cfg: ScriptedConfig,
    calls: u32,
    observed: Vec<Observation>,
}

impl Plugin for ScriptedSampler {
    type Config = ScriptedConfig;
    const NAME: &'static str = "mock-sampler";
    const DESCRIPTION: &'static str = "Scripted sampler (fixed order) with injectable faults";
    fn new(cfg: Self::Config, _: &Context) -> PluginResult<Self> {
        if cfg.stride == 0 {
            return Err(PluginError::config("stride", "stride must be at least 1"));
        }
        if !["panic", "error", "nan"].contains(&cfg.fail_with.as_str()) {
            return Err(PluginError::config(
                "fail_with",
                format!(
                    "unknown failure `{}`; use panic, error or nan",
                    cfg.fail_with
                ),
            ));
        }
        Ok(Self {
            cfg,
            calls: 0,
            observed: Vec::new(),
        })
    }
}

impl Sampler for ScriptedSampler {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        self.calls += 1;
        if self.calls == self.cfg.fail_at_propose {
            match self.cfg.fail_with.as_str() {
                "panic" => panic!("mock-sampler: injected panic at propose {}", self.calls),
                "error" => {
                    return Err(PluginError::new(format!(
                        "injected error at propose {}",
                        self.calls
                    )));
                }
                _ => {}
            }
        }
        let n = history.len();
        let next = if self.cfg.cells.is_empty() {
            grid.valid_indices()
                .step_by(self.cfg.stride as usize)
                .nth(n)
        } else {
            self.cfg.cells.get(n).copied()
        };
        Ok(next.map_or(Proposal::Exhausted, Proposal::Cell))
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.observed.push(*observation);
        Ok(())
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        let nan = self.cfg.fail_with == "nan" && self.cfg.fail_at_propose > 0;
        let mut est = vec![
            CellEstimate {
                mean: if nan { f64::NAN } else { 0.0 },
                std: 1.0,
                p_tumor: 0.0,
            };
            grid.cells.len()
        ];
        for o in &self.observed {
            if let Some(e) = est.get_mut(o.cell as usize) {
                e.mean = o.stiffness;
                e.std = 0.0;
                e.p_tumor = o.hit as f64;
            }
        }
        Ok(est)
    }
    fn model(&mut self) -> PluginResult<Vec<ModelValue>> {
        Ok(self
            .cfg
            .model
            .iter()
            .map(|(name, value)| ModelValue::new(name.clone(), *value))
            .collect())
    }
}

export_plugins!(sampler: ScriptedSampler);
