//! Checks for plugin authors. Config values: each returns a [`PluginError::config`] naming the
//! key, so the host can point at the file and line. A sampler's inputs ([`sampler_inputs`],
//! [`observation`]): [`PluginError::input`]s, as the conformance kit (`crate::testing`) expects.

use crate::error::{PluginError, PluginResult};
use crate::types::{GridView, Observation};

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

/// Fails unless `value` is finite and >= 0; `unit` (e.g. "N/m") goes into the message.
pub fn non_negative(key: &str, value: f64, unit: &str) -> PluginResult<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PluginError::config(
            key,
            format!("must be a finite number >= 0 ({unit}), got {value}"),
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

/// Fails unless the grid is consistent (as many cells as `nu × nv`, finite positive spacing)
/// and has at least one valid cell, and every observation of `history` is finite and of a cell
/// of the grid: what a sampler's `propose` must refuse.
pub fn sampler_inputs(grid: &GridView<'_>, history: &[Observation]) -> PluginResult<()> {
    grid_shape(grid)?;
    if grid.cells.iter().all(|c| c.valid == 0) {
        return Err(PluginError::input(
            "grid has no valid cells to sample (empty grid or everything masked out)",
        ));
    }
    for o in history {
        observation(o)?;
        if grid.cell(o.cell).is_none() {
            return Err(PluginError::input(format!(
                "observation at cell {} but the grid has {} cells",
                o.cell,
                grid.cells.len()
            )));
        }
    }
    Ok(())
}

/// Fails unless the grid has `nu × nv` cells and, when it has any, a finite positive spacing.
pub fn grid_shape(grid: &GridView<'_>) -> PluginResult<()> {
    if grid.cells.len() != grid.info.len() {
        return Err(PluginError::input(format!(
            "grid has {} cells but its info says {} x {}",
            grid.cells.len(),
            grid.info.nu,
            grid.info.nv
        )));
    }
    let (dx, dy) = (grid.info.dx, grid.info.dy);
    let spacing_ok = dx.is_finite() && dx > 0.0 && dy.is_finite() && dy > 0.0;
    if !grid.cells.is_empty() && !spacing_ok {
        return Err(PluginError::input(format!(
            "grid spacing must be finite and positive, got {dx} x {dy} m"
        )));
    }
    Ok(())
}

/// Fails unless every number of the observation is finite (what `observe` must refuse).
pub fn observation(o: &Observation) -> PluginResult<()> {
    if o.is_finite() {
        Ok(())
    } else {
        Err(PluginError::input(format!(
            "observation at cell {} has non-finite values (stiffness {} N/m)",
            o.cell, o.stiffness
        )))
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
        assert!(non_negative("xi", 0.0, "normalised units").is_ok());
        for bad in [-1e-9, f64::NAN, f64::INFINITY] {
            let e = non_negative("xi", bad, "normalised units").unwrap_err();
            assert_eq!(e.key.as_deref(), Some("xi"));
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

    #[test]
    fn sampler_inputs_refuse_what_a_sampler_cannot_use() {
        use crate::types::Grid;
        let g = Grid::flat(3, 2, 0.001, |u, _| u > 0);
        let ok = Observation {
            cell: 5,
            stiffness: 300.0,
            ..Default::default()
        };
        assert!(sampler_inputs(&g.view(), &[ok]).is_ok());
        let past = Observation { cell: 6, ..ok };
        let nan = Observation {
            stiffness: f64::NAN,
            ..ok
        };
        let masked = Grid::flat(3, 2, 0.001, |_, _| false);
        let mut short = Grid::flat(3, 2, 0.001, |_, _| true);
        short.cells.pop();
        for (what, r) in [
            ("a cell past the grid", sampler_inputs(&g.view(), &[past])),
            ("a NaN stiffness", sampler_inputs(&g.view(), &[nan])),
            ("a fully masked grid", sampler_inputs(&masked.view(), &[])),
            (
                "5 cells in a 3 × 2 grid",
                sampler_inputs(&short.view(), &[]),
            ),
        ] {
            let e = r.expect_err(what);
            assert_eq!(e.kind, crate::ErrorKind::Input, "{what}");
        }
    }
}
