//! Validation of the core config sections: every value finite and in its allowed range, and the
//! combinations that must agree, checked before anything moves (by `check` and `run` alike).
//! This module holds the trait, the range checks and the ceilings; each section's
//! [`Validate`] impl sits next to its type, with the stage that uses it (`[control]` in
//! `control`, `[safety]` in `safety`, `[sensing]` in `validate` over the control library's
//! type, `[recorder]` in `recorder`, `[evaluation]` in `trial`).
//!
//! The safety ranges are ceilings compiled into the runtime ([`ceiling`]): a config may tighten
//! a limit, never lift it past a ceiling or switch it off (NaN, ∞, 0 or a negative value are all
//! errors, not "no limit").

use seebelow_control::gravity::GravityError;

use crate::config::{ExperimentSection, SensingSection};

/// The ranges no config can leave: the runtime's own ceilings on the safety limits, the control
/// rate and the sizes of a run (SI units).
pub mod ceiling {
    /// Largest allowed hard force limit and command-force limit (N): well above palpation forces
    /// (5–15 N), well below what a collaborative arm can press with.
    pub const FORCE_N: f64 = 40.0;
    /// Largest allowed tip-speed limit (m/s): the ISO 10218-1 reduced speed, 250 mm/s.
    pub const SPEED_M_S: f64 = 0.25;
    /// Smallest and largest retract distance (m): enough to leave the tissue, small enough to
    /// stay near the ROI.
    pub const RETRACT_M: (f64, f64) = (0.002, 0.1);
    /// Largest margin around the ROI box that still bounds the workspace (m).
    pub const WORKSPACE_MARGIN_M: f64 = 0.1;
    /// Lowest `[safety] hover_height_m` (m): the dry run keeps at least this much air.
    pub const HOVER_MIN_M: f64 = 0.002;
    /// Longest allowed force-sensor dropout before a retract (s).
    pub const SENSOR_TIMEOUT_S: f64 = 0.2;
    /// Longest allowed strategy-tick budget (s).
    pub const WATCHDOG_S: f64 = 5.0;
    /// Control-loop rate range (Hz): a real arm's servo rates lie in it (Franka 1 kHz, UR 500 Hz).
    pub const RATE_HZ: (f64, f64) = (100.0, 10_000.0);
    /// Longest allowed palpation (s, experiment clock).
    pub const PALPATION_S: f64 = 600.0;
    /// Largest palpation budget per trial.
    pub const PALPATIONS: u32 = 100_000;
    /// Largest number of trials of one experiment.
    pub const TRIALS: u32 = 10_000;
    /// Largest number of aborted palpations in a row before a trial fails.
    pub const CONSECUTIVE_ABORTS: u32 = 1_000;
    /// Largest F-score radius (m).
    pub const RADIUS_M: f64 = 0.1;
    /// Largest number of evaluation samples per surface.
    pub const SAMPLES: usize = 10_000_000;
}

/// A value out of range: the key within its section and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Invalid {
    /// The key, relative to its section (e.g. `hard_force_limit_n`).
    pub key: &'static str,
    /// What is wrong and what is allowed.
    pub message: String,
}

/// A core section that checks its own values.
pub trait Validate {
    /// Checks every value and combination; the first one wrong.
    fn validate(&self) -> Result<(), Invalid>;
}

pub(crate) fn show(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else {
        format!("{v}")
    }
}

/// Requires `lo < v ≤ hi` (finite).
pub(crate) fn positive_up_to(
    key: &'static str,
    v: f64,
    hi: f64,
    unit: &str,
) -> Result<(), Invalid> {
    if v.is_finite() && v > 0.0 && v <= hi {
        return Ok(());
    }
    Err(Invalid {
        key,
        message: format!(
            "`{key}` = {} is out of range: must be finite, > 0 and ≤ {hi} {unit}",
            show(v)
        ),
    })
}

/// Requires `lo ≤ v ≤ hi` (finite).
pub(crate) fn within(
    key: &'static str,
    v: f64,
    (lo, hi): (f64, f64),
    unit: &str,
) -> Result<(), Invalid> {
    if v.is_finite() && v >= lo && v <= hi {
        return Ok(());
    }
    Err(Invalid {
        key,
        message: format!(
            "`{key}` = {} is out of range: must be finite, in [{lo}, {hi}] {unit}",
            show(v)
        ),
    })
}

/// Requires `1 ≤ n ≤ hi`.
pub(crate) fn count_up_to<T: PartialOrd + From<u8> + std::fmt::Display>(
    key: &'static str,
    n: T,
    hi: T,
) -> Result<(), Invalid> {
    if n >= T::from(1) && n <= hi {
        return Ok(());
    }
    Err(Invalid {
        key,
        message: format!("`{key}` = {n} is out of range: must be in [1, {hi}]"),
    })
}

impl Validate for ExperimentSection {
    fn validate(&self) -> Result<(), Invalid> {
        count_up_to("trials", self.trials, ceiling::TRIALS)?;
        count_up_to("palpations", self.palpations, ceiling::PALPATIONS)?;
        if self.name.trim().is_empty() {
            return Err(Invalid {
                key: "name",
                message: "`name` must not be empty".into(),
            });
        }
        Ok(())
    }
}

impl Validate for SensingSection {
    fn validate(&self) -> Result<(), Invalid> {
        // Checked even when compensation is off, so turning it on later cannot surprise.
        for (i, v) in self.offset_n.iter().enumerate() {
            if !v.is_finite() || v.abs() > ceiling::FORCE_N {
                return Err(Invalid {
                    key: "offset_n",
                    message: format!(
                        "`offset_n[{i}]` = {} is out of range: must be finite, |offset| ≤ {} N",
                        show(*v),
                        ceiling::FORCE_N
                    ),
                });
            }
        }
        within("tip_mass_kg", self.tip_mass_kg, (0.0, 10.0), "kg")?;
        within("gravity_m_s2", self.gravity_m_s2, (9.7, 9.9), "m/s²")?;
        // The calibration's own checks, by the keys it declares.
        SensingSection::validate(self).map_err(|e| match e {
            GravityError::Config { key, message } => Invalid { key, message },
            e => Invalid {
                key: "gravity_compensation",
                message: e.to_string(),
            },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ControlSection, EvaluationSection, RecorderSection, SafetySection};

    #[test]
    fn defaults_are_valid() {
        assert_eq!(SafetySection::default().validate(), Ok(()));
        assert_eq!(ControlSection::default().validate(), Ok(()));
        assert_eq!(SensingSection::default().validate(), Ok(()));
        assert_eq!(EvaluationSection::default().validate(), Ok(()));
        assert_eq!(RecorderSection::default().validate(), Ok(()));
    }

    #[test]
    fn no_safety_value_switches_a_limit_off() {
        let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 0.0, -1.0, 1e9];
        type Set = fn(&mut SafetySection, f64);
        let fields: [(&str, Set); 7] = [
            ("hard_force_limit_n", |s, v| s.hard_force_limit_n = v),
            ("max_command_force_n", |s, v| s.max_command_force_n = v),
            ("max_speed_m_s", |s, v| s.max_speed_m_s = v),
            ("retract_distance_m", |s, v| s.retract_distance_m = v),
            ("workspace_margin_m", |s, v| s.workspace_margin_m = v),
            ("sensor_timeout_s", |s, v| s.sensor_timeout_s = v),
            ("watchdog_s", |s, v| s.watchdog_s = v),
        ];
        for (key, set) in fields {
            for v in bad {
                let mut s = SafetySection::default();
                set(&mut s, v);
                let err = s.validate().expect_err(key);
                assert_eq!(err.key, key, "{key} = {v}: {err:?}");
            }
        }
    }

    #[test]
    fn command_limit_above_hard_limit_is_refused() {
        let s = SafetySection {
            max_command_force_n: 12.0,
            hard_force_limit_n: 10.0,
            ..SafetySection::default()
        };
        let err = s.validate().unwrap_err();
        assert_eq!(err.key, "max_command_force_n");
        assert!(err.message.contains("hard_force_limit_n"), "{err:?}");
    }

    #[test]
    fn control_rate_must_be_sane() {
        for rate in [1.0, 99.0, 1e9, f64::NAN] {
            let c = ControlSection {
                rate_hz: rate,
                ..ControlSection::default()
            };
            assert_eq!(c.validate().unwrap_err().key, "rate_hz", "{rate}");
        }
        let c = ControlSection {
            rate_hz: 500.0,
            ..ControlSection::default()
        };
        assert_eq!(c.validate(), Ok(()));
    }
}
