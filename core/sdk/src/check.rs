//! Config value checks for plugin authors: each returns a [`PluginError::config`] naming the
//! key, so the host can point at the file and line.

use crate::error::{PluginError, PluginResult};

/// Fails unless `value` is finite and > 0; `unit` (e.g. "m", "N/m") goes into the message.
pub fn positive(key: &str, value: f64, unit: &str) -> PluginResult<()> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PluginError::config(
            key,
            format!("must be a finite number > 0 ({unit}), got {value}"),
        ))
    }
}

/// Fails unless `b = [lo, hi]` has `0 < lo <= hi`, both finite.
pub fn positive_bounds(key: &str, b: [f64; 2], unit: &str) -> PluginResult<()> {
    if b.iter().all(|v| v.is_finite() && *v > 0.0) && b[0] <= b[1] {
        Ok(())
    } else {
        Err(PluginError::config(
            key,
            format!(
                "must be [lo, hi] with 0 < lo <= hi ({unit}), got [{}, {}]",
                b[0], b[1]
            ),
        ))
    }
}

/// Fails unless `value` is a probability in `(0, 1]`.
pub fn probability(key: &str, value: f64) -> PluginResult<()> {
    if value > 0.0 && value <= 1.0 {
        Ok(())
    } else {
        Err(PluginError::config(
            key,
            format!("must be a probability in (0, 1], got {value}"),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checks_name_the_key_and_reject_the_edges() {
        assert!(positive("a", 1e-9, "m").is_ok());
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = positive("gp.length_scale", bad, "m").unwrap_err();
            assert_eq!(e.key.as_deref(), Some("gp.length_scale"));
            assert!(e.message.contains("(m)"), "{}", e.message);
        }
        assert!(positive_bounds("b", [1.0, 1.0], "m").is_ok());
        for bad in [[2.0, 1.0], [0.0, 1.0], [1.0, f64::NAN]] {
            assert!(positive_bounds("b", bad, "m").is_err());
        }
        assert!(probability("p", 1.0).is_ok());
        for bad in [0.0, 1.0 + 1e-12, f64::NAN, -0.5] {
            assert!(probability("p", bad).is_err());
        }
    }
}
