//! Control laws: the operational-space PD used to move and indent, and the contact-safe
//! impedance law used for contour following.
//!
//! Both return a Cartesian force (N, base frame) for the robot's wrench mode.

use nalgebra::Vector3;

/// Scales `v` down to norm `limit` if it is longer (direction kept).
pub fn clamp_norm(v: Vector3<f64>, limit: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > limit && n > 0.0 {
        v * (limit / n)
    } else {
        v
    }
}

/// Operational-space Cartesian PD with damping: `f = K_p·(p_d − p) + K_d·(ṗ_d − ṗ)`, limited to
/// `max_force`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CartesianPd {
    /// Stiffness K_p (N/m).
    pub kp_n_per_m: f64,
    /// Damping K_d (N·s/m).
    pub kd_n_s_per_m: f64,
    /// Largest force the law commands (N).
    pub max_force_n: f64,
}

impl CartesianPd {
    /// The commanded force (N).
    pub fn force(
        &self,
        p: &Vector3<f64>,
        v: &Vector3<f64>,
        p_d: &Vector3<f64>,
        v_d: &Vector3<f64>,
    ) -> Vector3<f64> {
        let f = (p_d - p) * self.kp_n_per_m + (v_d - v) * self.kd_n_s_per_m;
        clamp_norm(f, self.max_force_n)
    }
}

/// The contact-safe impedance law `f_cmd = K_d·(ṗ_d − ṗ) + K_p·(p_d − p)` with the pose error
/// clamped to `E_thres` (and the twist error to `2·E_thres/T`, the largest change of a clamped
/// error over one control period), so that `|f_cmd| ≤ f_adm = K_p·E_thres + 2·K_d·E_thres/T`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClampedImpedance {
    /// Stiffness K_p (N/m).
    pub kp: f64,
    /// Damping K_d (N·s/m).
    pub kd: f64,
    /// Pose-error bound E_thres (m).
    pub e_thres: f64,
    /// Control period T (s).
    pub period: f64,
}

impl ClampedImpedance {
    /// The admissible force `f_adm = K_p·E_thres + 2·K_d·E_thres/T` (N).
    pub fn f_adm(&self) -> f64 {
        self.kp * self.e_thres + 2.0 * self.kd * self.e_thres / self.period
    }

    /// The commanded force for pose error `e = p_d − p` (m) and twist error `ė = ṗ_d − ṗ` (m/s).
    pub fn force(&self, e: &Vector3<f64>, e_dot: &Vector3<f64>) -> Vector3<f64> {
        let e = clamp_norm(*e, self.e_thres);
        let e_dot = clamp_norm(*e_dot, 2.0 * self.e_thres / self.period);
        e * self.kp + e_dot * self.kd
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pd_is_the_closed_form_until_its_limit() {
        let pd = CartesianPd {
            kp_n_per_m: 1000.0,
            kd_n_s_per_m: 50.0,
            max_force_n: 8.0,
        };
        let f = pd.force(
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.0, 0.01),
            &Vector3::new(0.002, 0.0, 0.0),
            &Vector3::zeros(),
        );
        assert!((f - Vector3::new(2.0, 0.0, -0.5)).norm() < 1e-12);
        let big = pd.force(
            &Vector3::zeros(),
            &Vector3::zeros(),
            &Vector3::new(0.0, 0.03, -0.04),
            &Vector3::zeros(),
        );
        // 50 N along (0, 0.6, −0.8), limited to 8 N
        assert!((big - Vector3::new(0.0, 4.8, -6.4)).norm() < 1e-12);
    }

    #[test]
    fn the_clamped_law_never_exceeds_f_adm_and_is_linear_inside_the_clamp() {
        let law = ClampedImpedance {
            kp: 100_000.0,
            kd: 40.0,
            e_thres: 5e-5,
            period: 1e-3,
        };
        // 100 000 · 5e-5 + 2 · 40 · 5e-5 / 1e-3 = 5 + 4 N
        assert!((law.f_adm() - 9.0).abs() < 1e-12);
        // inside the clamp: the plain impedance law
        let f = law.force(&Vector3::new(2e-5, 0.0, 0.0), &Vector3::new(0.0, 0.01, 0.0));
        assert!((f - Vector3::new(2.0, 0.4, 0.0)).norm() < 1e-12);
        // worst case: both errors saturated and aligned reach f_adm exactly
        let f = law.force(
            &Vector3::new(0.0, 0.0, -1.0),
            &Vector3::new(0.0, 0.0, -50.0),
        );
        assert!((f.norm() - law.f_adm()).abs() < 1e-9);
        // a sweep of arbitrary errors stays under the bound
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let a = i as f64 * 0.7;
            let e = Vector3::new(a.sin(), (1.3 * a).cos(), (0.4 * a).sin())
                * 10f64.powf(-6.0 + (i % 7) as f64);
            let ed = Vector3::new((2.1 * a).cos(), a.sin(), (0.9 * a).cos())
                * 10f64.powf(-4.0 + (i % 5) as f64);
            worst = worst.max(law.force(&e, &ed).norm());
        }
        assert!(worst <= law.f_adm() * (1.0 + 1e-12), "{worst}");
    }
}
