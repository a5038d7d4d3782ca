//! Indentation bookkeeping: contact detection by a force threshold, the probe displacement
//! `d_z` since first contact, the stiffness estimate `k = f_z / d_z` and the tumor test.
//!
//! `f_z` is the compressive force along the tool axis (N): the gravity-compensated load-cell
//! reading's `−force.z` in the tool frame. `d_z` is the tip's travel along the pressing
//! direction (the tool axis, `−n` for a surface of outward normal `n`) since the first sample
//! whose `f_z` reached the contact threshold (m). Detecting contact by force rather than taking
//! it from the grid point keeps scan errors out of `d_z`.

use nalgebra::Vector3;

/// The stiffness estimate `k = f_z / d_z` (N/m); 0 when there is no displacement.
pub fn stiffness(f_z: f64, d_z: f64) -> f64 {
    if d_z > 0.0 && f_z.is_finite() {
        f_z / d_z
    } else {
        0.0
    }
}

/// The paper's tumor test: `f_z > f_thres` and `d_z < d_thres`.
pub fn is_tumor(f_z: f64, d_z: f64, f_thres: f64, d_thres: f64) -> bool {
    f_z > f_thres && d_z < d_thres
}

/// Tracks one indentation along a fixed pressing direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Indentation {
    /// Unit pressing direction (base frame): the tool axis, `−n`.
    pub axis: Vector3<f64>,
    /// Force along the tool axis that marks first contact (N).
    pub contact_force: f64,
    /// Tip position at first contact (m), once detected.
    pub contact: Option<Vector3<f64>>,
    /// Tip position at the largest displacement so far (m).
    pub deepest: Vector3<f64>,
    /// Largest displacement so far (m).
    pub max_depth: f64,
    /// Largest `f_z` since contact (N).
    pub max_force: f64,
}

impl Indentation {
    /// A tracker pressing along `axis` (normalised here) from `start` (m).
    pub fn new(axis: Vector3<f64>, contact_force: f64, start: Vector3<f64>) -> Self {
        let axis = axis.try_normalize(1e-12).unwrap_or_else(|| -Vector3::z());
        Self {
            axis,
            contact_force,
            contact: None,
            deepest: start,
            max_depth: 0.0,
            max_force: 0.0,
        }
    }

    /// Displacement `d_z` of `p` along the axis since contact (m); 0 before contact.
    pub fn depth(&self, p: &Vector3<f64>) -> f64 {
        self.contact.map_or(0.0, |c| (p - c).dot(&self.axis))
    }

    /// Feeds one sample: tip position (m) and `f_z` (N). Returns `d_z` (m).
    pub fn update(&mut self, p: &Vector3<f64>, f_z: f64) -> f64 {
        if self.contact.is_none() {
            if f_z >= self.contact_force {
                self.contact = Some(*p);
                self.deepest = *p;
            } else {
                return 0.0;
            }
        }
        let d = self.depth(p);
        if d > self.max_depth {
            self.max_depth = d;
            self.deepest = *p;
        }
        if f_z > self.max_force {
            self.max_force = f_z;
        }
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stiffness_is_force_over_displacement() {
        assert_eq!(stiffness(5.0, 0.0065), 5.0 / 0.0065);
        assert_eq!(stiffness(5.0, 0.0), 0.0);
        assert_eq!(stiffness(5.0, -0.001), 0.0);
    }

    #[test]
    fn tumor_test_needs_both_conditions() {
        assert!(is_tumor(5.2, 0.006, 5.0, 0.012));
        assert!(!is_tumor(5.2, 0.015, 5.0, 0.012));
        assert!(!is_tumor(4.0, 0.006, 5.0, 0.012));
        assert!(!is_tumor(5.0, 0.006, 5.0, 0.012));
    }

    #[test]
    fn contact_is_where_the_force_first_reaches_the_threshold() {
        // A linear spring of 800 N/m whose surface is 3 mm below the start, pressed along an
        // oblique axis; the grid point (the start) would overestimate the depth by 3 mm.
        let axis = Vector3::new(0.0, 0.6, -0.8);
        let start = Vector3::new(0.1, 0.0, 0.02);
        let mut ind = Indentation::new(axis * 2.0, 0.1, start);
        let k = 800.0;
        let mut last = (0.0, 0.0);
        for i in 0..=200 {
            let s = i as f64 * 1e-4; // travel along the axis
            let p = start + ind.axis * s;
            let f = (k * (s - 0.003)).max(0.0);
            let d = ind.update(&p, f);
            last = (d, f);
        }
        // contact at f ≥ 0.1 N: s_c = 0.003 + 0.1/800 rounded up to the 0.1 mm step
        let c = ind.contact.unwrap();
        let s_c = (c - start).dot(&ind.axis);
        assert!((s_c - 0.0032).abs() < 1e-9, "{s_c}");
        // final: s = 20 mm → d_z = 20 − 3.2 mm, f = 800 · 17 mm
        assert!((last.0 - 0.0168).abs() < 1e-9);
        assert!((ind.max_depth - 0.0168).abs() < 1e-9);
        assert!((ind.max_force - 13.6).abs() < 1e-9);
        assert!((ind.deepest - (start + ind.axis * 0.02)).norm() < 1e-12);
        // k = f / d recovers the spring up to the contact offset: 13.6 / 0.0168
        assert!((stiffness(last.1, last.0) - 13.6 / 0.0168).abs() < 1e-6);
    }
}
