//! The continuum and fem-table tissue models: their elastic law against closed forms, the
//! stress-bulb thickness against planes and an undercut, relaxation, friction, the lateral
//! force's energy consistency, and the fem table through the whole sim.

use crate::common;

use common::*;
use nalgebra::Vector3;
use seebelow_plugin_sim::config::{SurfaceKind, TissueModel, TumorConfig, TumorShape};
use seebelow_plugin_sim::continuum::{self, HertzLaw, Law, Relaxation};
use seebelow_plugin_sim::{RobotConfig, SimRobot, WorldConfig};
use seebelow_sdk::{Context, Plugin, Robot, RobotCommand, Vec3};

const R: f64 = 0.0025;

fn continuum_cfg() -> WorldConfig {
    let mut c = WorldConfig::default();
    c.tissue.model = TissueModel::Continuum;
    c
}

fn flat(mut c: WorldConfig) -> WorldConfig {
    c.surface.kind = SurfaceKind::Flat;
    c
}

fn law(e: [f64; 3], beta: f64) -> HertzLaw {
    HertzLaw {
        tip_radius: R,
        layers: [0.004, 0.015],
        moduli: e,
        stiffening: beta,
        force_cap: 500.0,
    }
}

/// Hertz for a rigid sphere on an incompressible half-space: (16/9)·E·√R·δ^{3/2}.
fn hertz(e: f64, d: f64) -> f64 {
    16.0 / 9.0 * e * R.sqrt() * d.powf(1.5)
}

#[test]
fn thick_homogeneous_layer_at_small_indentation_is_hertz() {
    let l = Law::Hertz(law([30e3; 3], 0.4));
    for d in [1e-6, 1e-5, 5e-5, 1e-4] {
        let f = l.force(d, 1.0).0;
        let f_h = hertz(30e3, d);
        assert!((f / f_h - 1.0).abs() < 0.01, "δ = {d}: {f} vs Hertz {f_h}");
    }
    // And in the phantom: a flat skin over 1 m of tissue of one modulus.
    let mut c = flat(continuum_cfg());
    c.tumors.clear();
    c.layers.muscle = 1.0;
    (
        c.tissue.skin_modulus,
        c.tissue.fat_modulus,
        c.tissue.muscle_modulus,
    ) = (30e3, 30e3, 30e3);
    let w = world(c, 1);
    let d = 5e-5;
    let f = fz_at(&w, Vector3::new(0.5, 0.0, R - d));
    assert!((f / hertz(30e3, d) - 1.0).abs() < 0.01, "{f}");
}

#[test]
fn bonded_correction_follows_dimitriadis_at_a_thin_layer() {
    let e = 20e3;
    let l = Law::Hertz(law([e; 3], 0.0));
    let h = 0.002;
    for d in [1e-4, 3e-4, 6e-4] {
        let chi: f64 = (R * d).sqrt() / h;
        let poly =
            1.0 + 1.133 * chi + 1.283 * chi.powi(2) + 0.769 * chi.powi(3) + 0.0975 * chi.powi(4);
        let f = l.force(d, h).0;
        assert!(
            (f / (hertz(e, d) * poly) - 1.0).abs() < 1e-9,
            "δ = {d}, χ = {chi}: {f} vs {}",
            hertz(e, d) * poly
        );
    }
    // Past δ = R the contact radius stays R: a flat punch, linear in δ.
    let (f1, k1) = l.force(0.004, 0.029);
    let (f2, k2) = l.force(0.006, 0.029);
    assert!((k1 - k2).abs() < 1e-6 * k1 && (f2 - f1 - k1 * 0.002).abs() < 1e-6 * f2);
    let chi: f64 = R / 0.029;
    let (c, dc) = continuum::bonded_correction(chi);
    let punch = 8.0 / 3.0 * e * R * (c + chi * dc / 3.0);
    assert!((k1 / punch - 1.0).abs() < 1e-3, "{k1} vs {punch}");
}

#[test]
fn layered_modulus_reduces_to_e_and_weights_by_the_axial_stress() {
    let same = law([25e3; 3], 0.0);
    for (a, h) in [(1e-5, 0.029), (0.001, 0.009), (R, 0.029), (R, 0.005)] {
        let e = same.effective_modulus(a, h);
        assert!((e / 25e3 - 1.0).abs() < 1e-12, "{a} {h}: {e}");
    }
    // Against a direct quadrature of 1/E = ∫ w/E / ∫ w, w = 1 − z³/(a² + z²)^{3/2}.
    let l = law([40e3, 15e3, 80e3], 0.0);
    for (a, h) in [(0.001, 0.029), (R, 0.029), (R, 0.012), (0.002, 0.006)] {
        let n = 200_000;
        let dz = h / n as f64;
        let (mut num, mut den) = (0.0, 0.0);
        for i in 0..n {
            let z = (i as f64 + 0.5) * dz;
            let w = 1.0 - z.powi(3) / (a * a + z * z).powf(1.5);
            let e = if z < 0.004 {
                40e3
            } else if z < 0.019 {
                15e3
            } else {
                80e3
            };
            num += w * dz;
            den += w / e * dz;
        }
        let expect = num / den;
        let e = l.effective_modulus(a, h);
        assert!((e / expect - 1.0).abs() < 1e-5, "{a} {h}: {e} vs {expect}");
    }
}

#[test]
fn effective_thickness_of_a_flat_plane_is_its_depth() {
    for power in [1.0, 3.0, 4.5] {
        let rays = continuum::bulb_rays(power);
        for h in [0.005, 0.013, 0.029] {
            let got = continuum::effective_thickness(&rays, |d| h / d[2]);
            assert!((got / h - 1.0).abs() < 1e-12, "p = {power}: {got} vs {h}");
        }
    }
    // In the phantom: without tumors, and far from one, the base plate at D₀.
    let w = world(flat(continuum_cfg()), 1);
    let d0 = 0.029;
    for (x, y) in [(0.06, 0.0), (-0.05, 0.05)] {
        let [h, gx, gy] = w.phantom().effective_thickness(x, y).unwrap();
        assert!((h - d0).abs() < 1e-12 && gx == 0.0 && gy == 0.0, "{h}");
    }
}

/// `∫ cos²θ·g(dir) dΩ` over the inner hemisphere by a dense midpoint rule in (θ, φ).
fn dense_bulb_integral(g: impl Fn([f64; 3]) -> f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, TAU};
    let (nt, np) = (2000, 1000);
    let (dt, dp) = (FRAC_PI_2 / nt as f64, TAU / np as f64);
    let mut sum = 0.0;
    for it in 0..nt {
        let th = (it as f64 + 0.5) * dt;
        let (s, c) = th.sin_cos();
        for ip in 0..np {
            let ph = (ip as f64 + 0.5) * dp;
            sum += c * c * g([s * ph.cos(), s * ph.sin(), c]) * s * dt * dp;
        }
    }
    sum
}

#[test]
fn effective_thickness_of_a_tilted_plane() {
    // A wide plane at distance d from the point, its normal m tilted by α from the inward
    // normal: ℓ = d/(dir·m) where dir·m > 0, no hit elsewhere, so
    // h = d·(∫ μ²·μᵖ dΩ / ∫ μ²·max(0, dir·m)ᵖ dΩ)^(1/p), ∫ μ^(2+p) dΩ = 2π/(3 + p).
    let d = 0.02;
    for power in [1.0, 3.0] {
        let rays = continuum::bulb_rays(power);
        for alpha in [0.1f64, 0.3, 0.5] {
            let m = [alpha.sin(), 0.0, alpha.cos()];
            let dot = |r: [f64; 3]| r[0] * m[0] + r[1] * m[1] + r[2] * m[2];
            let got = continuum::effective_thickness(&rays, |r| {
                let c = dot(*r);
                if c > 0.0 { d / c } else { 1e9 }
            });
            let k = dense_bulb_integral(|r| dot(r).max(0.0).powf(power));
            let expect = d * (std::f64::consts::TAU / (3.0 + power) / k).powf(1.0 / power);
            assert!(
                (got / expect - 1.0).abs() < 5e-3,
                "p = {power}, α = {alpha}: {got} vs {expect} (vertical depth {})",
                d / alpha.cos()
            );
        }
    }
}

/// Felt depth (m) of the apex of a rigid bonded sphere (radius, centre depth; m) in the layered
/// column over its base at 29 mm, by the axisymmetric finite-element model of
/// `tests/python/fem/inclusion.py` at 1 mm indentation (docs/fem-inclusion.md, coarse mesh).
const FEM_FELT_APEX: [(f64, f64, f64); 4] = [
    (0.010, 0.019, 0.011_45),
    (0.006, 0.015, 0.012_73),
    (0.004, 0.011, 0.010_57),
    (0.007, 0.022, 0.021_98),
];

#[test]
fn effective_thickness_over_a_sphere_matches_the_finite_element_felt_depth() {
    // Rays from the skin point above the sphere's centre: to the sphere where they meet it,
    // else to the base plate at 29 mm.
    let base = 0.029;
    let over = |radius: f64, centre: f64, power: f64| {
        continuum::effective_thickness(&continuum::bulb_rays(power), |d| {
            let (mu, s2) = (d[2], d[0] * d[0] + d[1] * d[1]);
            let disc = radius * radius - centre * centre * s2;
            if disc > 0.0 {
                centre * mu - disc.sqrt()
            } else {
                base / mu
            }
        })
    };
    let mut report = String::new();
    for &(radius, centre, fem) in &FEM_FELT_APEX {
        let h3 = over(radius, centre, continuum::DEFAULT_BULB_POWER);
        let h1 = over(radius, centre, 1.0);
        report += &format!(
            "R {:.0} mm, apex {:.0} mm: FEM {:.2} mm, p = 3 {:.2} mm, p = 1 {:.2} mm\n",
            radius * 1e3,
            (centre - radius) * 1e3,
            fem * 1e3,
            h3 * 1e3,
            h1 * 1e3
        );
        assert!((h3 - fem).abs() < 0.3e-3, "{report}");
        // The harmonic mean (p = 1) puts every apex 3.2–6.6 mm too deep.
        assert!(h1 - fem > 3e-3, "{report}");
    }
    println!("{report}");
    // The default hemisphere on the muscle (R 10 mm, apex 9 mm) in the phantom itself.
    let w = world(flat(continuum_cfg()), 1);
    let apex = w.phantom().tumor_top(0).unwrap();
    let [h, ..] = w
        .phantom()
        .effective_thickness(apex.x - 0.5, apex.y)
        .unwrap();
    assert!(
        (h - FEM_FELT_APEX[0].2).abs() < 0.4e-3,
        "phantom apex h_eff {h}"
    );
}

/// A closed solid of revolution about z of the profile (r, z) (m, from the bottom centre
/// outward, up, inward to the top centre), as an ASCII PLY.
fn revolve_ply(path: &std::path::Path, profile: &[(f64, f64)]) {
    let n = 96;
    let inner = &profile[1..profile.len() - 1];
    let mut v = vec![(0.0, 0.0, profile[0].1)];
    for &(r, z) in inner {
        for j in 0..n {
            let t = std::f64::consts::TAU * j as f64 / n as f64;
            v.push((r * t.cos(), r * t.sin(), z));
        }
    }
    v.push((0.0, 0.0, profile[profile.len() - 1].1));
    let top = v.len() - 1;
    let id = |k: usize, j: usize| 1 + k * n + j % n;
    let mut f = Vec::new();
    for j in 0..n {
        f.push([0, id(0, j + 1), id(0, j)]);
    }
    for k in 0..inner.len() - 1 {
        for j in 0..n {
            let (a, b, c, d) = (id(k, j), id(k, j + 1), id(k + 1, j), id(k + 1, j + 1));
            f.push([a, b, d]);
            f.push([a, d, c]);
        }
    }
    for j in 0..n {
        f.push([top, id(inner.len() - 1, j), id(inner.len() - 1, j + 1)]);
    }
    let mut s = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
        v.len(),
        f.len()
    );
    for (x, y, z) in v {
        s += &format!("{x} {y} {z}\n");
    }
    for t in f {
        s += &format!("3 {} {} {}\n", t[0], t[1], t[2]);
    }
    std::fs::write(path, s).unwrap();
}

fn mesh_world(path: String, scale: f64) -> std::sync::Arc<seebelow_plugin_sim::SimWorld> {
    let mut c = flat(continuum_cfg());
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Mesh,
        path,
        scale,
        ..TumorConfig::default()
    }];
    world(c, 1)
}

#[test]
fn an_undercut_is_deeper_than_its_upper_envelope() {
    let mushroom = format!(
        "{}/../../configs/meshes/mushroom.ply",
        env!("CARGO_MANIFEST_DIR")
    );
    let dir = tempfile::tempdir().unwrap();
    // What the upper envelope keeps of the mushroom: its cap's disk, filled down to the stem's
    // bottom.
    let filled = dir.path().join("filled.ply");
    revolve_ply(
        &filled,
        &[(0.0, -0.001), (0.009, -0.001), (0.009, 0.011), (0.0, 0.011)],
    );
    let wm = mesh_world(mushroom, 0.001);
    let wf = mesh_world(filled.to_string_lossy().into_owned(), 1.0);
    let h = |w: &seebelow_plugin_sim::SimWorld, r: f64| {
        w.phantom().effective_thickness(r, 0.0).unwrap()[0]
    };
    // Over the cap the rays meet its top first: the same body.
    for r in [0.0, 0.004, 0.007] {
        let (a, b) = (h(&wm, r), h(&wf, r));
        assert!((a - b).abs() < 1e-3 * b, "r = {r}: {a} vs {b}");
        assert!(b < 0.02, "r = {r}: {b}");
    }
    // Beside the cap the oblique rays pass under the overhang to the stem and the base.
    for r in [0.0095, 0.011, 0.013, 0.016] {
        let (a, b) = (h(&wm, r), h(&wf, r));
        println!(
            "h_eff at r = {:.1} mm: undercut {:.2} mm, upper envelope {:.2} mm",
            r * 1e3,
            a * 1e3,
            b * 1e3
        );
        assert!(a > b, "r = {r}: undercut {a} vs upper envelope {b}");
    }
}

#[test]
fn step_indentation_relaxes_with_the_prony_constants() {
    let mut c = flat(continuum_cfg());
    c.tumors.clear();
    c.tissue.friction = 0.0;
    let w = world(c, 1);
    let p = w.phantom();
    let pos = Vector3::new(0.5, 0.0, R - 0.008);
    let v = Vector3::zeros();
    let mut contact = p.contact(&pos, &v, 0.0);
    let fe = contact.elastic_force;
    assert!(
        fe > 0.5 && (contact.column_force - fe).abs() < 1e-12,
        "{contact:?}"
    );
    let dt = 1e-3;
    let (g, tau) = ([0.2, 0.1], [0.5, 5.0]);
    for k in 1..=20_000 {
        contact = p.contact_step(&pos, &v, &contact, dt);
        let t = k as f64 * dt;
        let expect =
            fe * (1.0 - g[0] - g[1] + g[0] * (-t / tau[0]).exp() + g[1] * (-t / tau[1]).exp());
        assert!(
            (contact.column_force - expect).abs() < 1e-9 * fe,
            "t = {t}: {} vs {expect}",
            contact.column_force
        );
    }
    // After 20 s: g∞ = 0.7 of the instantaneous force, to within the slow term's e^{−4}.
    assert!((contact.column_force / fe - 0.7).abs() < 0.1 * (-4.0f64).exp() + 1e-9);
}

#[test]
fn relaxation_of_a_ramp_is_the_hereditary_integral() {
    // F_e = r·t: qᵢ(t) = r·τᵢ·(1 − e^{−t/τᵢ}), whatever the step.
    let rel = Relaxation::new(&[0.3], &[0.2]).unwrap();
    let r = 10.0;
    for dt in [1e-3, 0.05] {
        let mut q = [0.0; continuum::MAX_PRONY];
        let mut f0 = 0.0;
        for k in 1..=(1.0 / dt) as usize {
            let f1 = r * k as f64 * dt;
            q = rel.advance(&q, f0, f1, dt);
            f0 = f1;
            let t = k as f64 * dt;
            let expect = r * 0.2 * (1.0 - (-t / 0.2f64).exp());
            assert!(
                (q[0] - expect).abs() < 1e-9,
                "{dt} {t}: {} vs {expect}",
                q[0]
            );
        }
    }
}

#[test]
fn friction_opposes_sliding_and_is_bounded_by_mu_n() {
    let mut c = flat(continuum_cfg());
    c.tumors.clear();
    let w = world(c, 1);
    let p = w.phantom();
    let pos = Vector3::new(0.5, 0.0, R - 0.01);
    for v in [
        Vector3::new(1e-4, 0.0, 0.0),
        Vector3::new(0.0, -1e-3, 0.0),
        Vector3::new(0.02, 0.03, 0.0),
        Vector3::new(-0.05, 0.0, -0.001),
    ] {
        let ct = p.contact(&pos, &v, 0.0);
        let f = ct.force;
        let lateral = Vector3::new(f.x, f.y, 0.0);
        let vt = Vector3::new(v.x, v.y, 0.0);
        assert!(lateral.dot(&vt) < 0.0, "{f:?} at {v:?}");
        assert!((lateral.normalize() + vt.normalize()).norm() < 1e-9);
        assert!(lateral.norm() <= 0.3 * f.z * (1.0 + 1e-12), "{f:?}");
        if vt.norm() > 0.01 {
            assert!(lateral.norm() > 0.99 * 0.3 * f.z, "{f:?}");
        }
        assert!((ct.friction_damping - 0.3 * f.z / 1e-3).abs() < 1e-9 * ct.friction_damping);
    }
}

fn conservative(mut c: WorldConfig) -> WorldConfig {
    c.tissue.relax_fractions.clear();
    c.tissue.relax_times_s.clear();
    c.tissue.friction = 0.0;
    c
}

#[test]
fn lateral_force_is_the_gradient_of_the_stored_energy() {
    let mut c = conservative(flat(continuum_cfg()));
    c.tissue.field_resolution = 0.5e-3;
    let w = world(c, 1);
    let p = w.phantom();
    let apex = p.tumor_top(0).unwrap();
    let (cx, cy) = (apex.x - 0.5, apex.y);
    let delta = 0.006;
    let z = R - delta;
    let energy = |x: f64, y: f64| {
        let h = p.effective_thickness(x, y).unwrap()[0];
        p.elastic_law(delta, h).unwrap().1
    };
    for (dx, dy) in [(0.004, 0.0), (0.0, -0.008), (0.007, 0.007), (-0.012, 0.0)] {
        let (x, y) = (cx + dx, cy + dy);
        let f = p
            .contact(&Vector3::new(0.5 + x, y, z), &Vector3::zeros(), 0.0)
            .force;
        // A lattice node (0.5 mm spacing from the tumor's centre): the stored gradient there is
        // the central difference over its neighbours.
        let e = 0.5e-3;
        let gx = -(energy(x + e, y) - energy(x - e, y)) / (2.0 * e);
        let gy = -(energy(x, y + e) - energy(x, y - e)) / (2.0 * e);
        let g = Vector3::new(gx, gy, 0.0);
        assert!(g.norm() > 0.005, "({dx}, {dy}): {g:?}");
        assert!(
            (Vector3::new(f.x, f.y, 0.0) - g).norm() < 0.1 * g.norm(),
            "({dx}, {dy}): {f:?} vs −∇U {g:?}"
        );
        // Outward, down the tumor.
        assert!(g.dot(&Vector3::new(dx, dy, 0.0)) > 0.0);
    }
    // ∮ F·dp ≈ 0 on a closed loop around and over the tumor at fixed δ.
    for radius in [0.005, 0.009] {
        let n = 2000;
        let (mut work, mut path) = (0.0, 0.0);
        for k in 0..n {
            let t0 = std::f64::consts::TAU * k as f64 / n as f64;
            let t1 = std::f64::consts::TAU * (k + 1) as f64 / n as f64;
            let tm = 0.5 * (t0 + t1);
            let (x, y) = (cx + radius * tm.cos() + 0.003, cy + radius * tm.sin());
            let dp = Vector3::new(
                radius * (t1.cos() - t0.cos()),
                radius * (t1.sin() - t0.sin()),
                0.0,
            );
            let f = p
                .contact(&Vector3::new(0.5 + x, y, z), &Vector3::zeros(), 0.0)
                .force;
            let fl = Vector3::new(f.x, f.y, 0.0);
            work += fl.dot(&dp);
            path += fl.norm() * dp.norm();
        }
        assert!(path > 1e-4, "{path}");
        assert!(
            work.abs() < 0.01 * path,
            "∮F·dp = {work} vs ∮|F||dp| = {path}"
        );
    }
}

#[test]
fn default_continuum_bench_separates_tumor_from_healthy_tissue() {
    let w = world(continuum_cfg(), 1);
    let apex = w.phantom().tumor_top(0).unwrap();
    let mut report = String::new();
    let mut row = |name: &str, x: f64, y: f64| -> [f64; 3] {
        let d = [2.0, 5.0, 10.0].map(|f| depth_for_force(&w, x, y, f, 0.03).unwrap_or(f64::NAN));
        report += &format!(
            "{name}: 2 N at {:.1} mm, 5 N at {:.1} mm, 10 N at {:.1} mm\n",
            d[0] * 1e3,
            d[1] * 1e3,
            d[2] * 1e3
        );
        d
    };
    let a = row("apex", apex.x, apex.y);
    let o7 = row("7 mm off-centre", apex.x + 0.007, apex.y);
    let o9 = row("9 mm off-centre", apex.x + 0.009, apex.y);
    let healthy = row("healthy", apex.x + 0.045, apex.y);
    println!("{report}");
    // The paper's bench: a tumor's apex well inside d_thres = 12 mm, healthy tissue well past it
    // (with the shared moduli the two cannot both sit in 6–9 and 15–18 mm: the ratio is set by
    // the apex's effective thickness, ≈ 15.5 mm, against 29 mm).
    assert!((0.006..=0.0097).contains(&a[1]), "{report}");
    assert!((0.0148..=0.018).contains(&healthy[1]), "{report}");
    assert!(
        a[1] < o7[1] && o7[1] < o9[1] && o9[1] < healthy[1],
        "{report}"
    );
}

#[test]
fn the_robot_presses_a_tumor_flank_stably_with_friction_and_relaxation() {
    let w = world(continuum_cfg(), 1);
    let ctx = ctx(&w, 1);
    let cfg = RobotConfig {
        damping: 150.0,
        ..RobotConfig::default()
    };
    let mut robot = SimRobot::new(cfg, &ctx).unwrap();
    let apex = w.phantom().tumor_top(0).unwrap();
    w.set_tip(
        Vector3::new(apex.x + 0.004, apex.y, w.phantom().tip_radius()),
        down(),
    )
    .unwrap();
    robot
        .command(&RobotCommand::wrench(
            Vec3::new(0.3, 0.0, -6.0),
            down().into(),
        ))
        .unwrap();
    let mut speed_max: f64 = 0.0;
    for _ in 0..3000 {
        let s = robot.step(1e-3).unwrap();
        assert_eq!(s.fault, 0);
        let v = s.twist.linear.na();
        speed_max = speed_max.max(v.norm());
    }
    let s = w.snapshot().unwrap();
    assert!(
        s.contact.column_force > 4.0 && s.contact.column_force < 8.0,
        "{:?}",
        s.contact
    );
    assert!(speed_max < 0.5, "speed {speed_max}");
    assert!(s.velocity.norm() < 5e-3, "{:?}", s.velocity);
}

/// A fem table from a continuum law, written as the finite-element reference writes its file.
fn write_table(
    path: &std::path::Path,
    covers: &[f64],
    cfg: &WorldConfig,
) -> Vec<(f64, Vec<(f64, f64)>)> {
    let l = Law::Hertz(law(
        [
            cfg.tissue.skin_modulus,
            cfg.tissue.fat_modulus,
            cfg.tissue.muscle_modulus,
        ],
        0.4,
    ));
    let mut s = format!(
        "# fem reference (test)\n# tip_radius_m = {}\n# skin_m = {}\n# fat_m = {}\n# muscle_m = {}\n# skin_modulus_pa = {}\n# fat_modulus_pa = {}\n# muscle_modulus_pa = {}\ncover_m,indentation_m,force_n\n",
        cfg.tip_radius,
        cfg.layers.skin,
        cfg.layers.fat,
        cfg.layers.muscle,
        cfg.tissue.skin_modulus,
        cfg.tissue.fat_modulus,
        cfg.tissue.muscle_modulus
    );
    let mut out = Vec::new();
    for &h in covers {
        let mut rows = Vec::new();
        let n = (0.8 * h / 0.5e-3) as usize;
        for k in 0..=n {
            let d = k as f64 * 0.5e-3;
            let f = l.force(d, h).0;
            s += &format!("{h},{d},{f}\n");
            rows.push((d, f));
        }
        out.push((h, rows));
    }
    std::fs::write(path, s).unwrap();
    out
}

fn table_cfg(path: &std::path::Path) -> WorldConfig {
    let mut c = WorldConfig::default();
    c.tissue.model = TissueModel::FemTable;
    c.tissue.table = path.to_string_lossy().into_owned();
    c
}

#[test]
fn fem_table_equals_the_table_at_its_nodes_and_is_monotone() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fem.csv");
    let covers = [0.008, 0.012, 0.018, 0.029];
    let rows = write_table(&path, &covers, &WorldConfig::default());
    let w = world(table_cfg(&path), 1);
    let p = w.phantom();
    for (h, curve) in &rows {
        for &(d, f) in curve {
            let got = p.elastic_law(d, *h).unwrap().0;
            assert!(
                (got - f).abs() < 1e-9 * (1.0 + f),
                "h {h} δ {d}: {got} vs {f}"
            );
        }
    }
    for h in [0.007, 0.01, 0.015, 0.025, 0.029, 0.04] {
        let mut prev = -1.0;
        for k in 0..=2500 {
            let d = k as f64 * 1e-5;
            let f = p.elastic_law(d, h).unwrap().0;
            assert!(f >= prev, "h {h} δ {d}: {f} after {prev}");
            prev = f;
        }
    }
    // Between covers, between the neighbouring curves.
    let (f_lo, f_mid, f_hi) = (
        p.elastic_law(0.005, 0.018).unwrap().0,
        p.elastic_law(0.005, 0.015).unwrap().0,
        p.elastic_law(0.005, 0.012).unwrap().0,
    );
    assert!(f_lo < f_mid && f_mid < f_hi, "{f_lo} {f_mid} {f_hi}");
}

#[test]
fn fem_table_config_errors_name_their_keys() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fem.csv");
    write_table(&path, &[0.01, 0.029], &WorldConfig::default());
    let err = |c: WorldConfig| {
        let e = seebelow_plugin_sim::SimWorld::new(c, &Context::new(1, 0)).unwrap_err();
        format!("{} {}", e.key.unwrap_or_default(), e.message)
    };
    let c = table_cfg(&dir.path().join("missing.csv"));
    assert!(err(c).starts_with("tissue.table "));
    let mut c = table_cfg(&path);
    c.tip_radius = 0.003;
    assert!(err(c).starts_with("tip_radius "));
    let mut c = table_cfg(&path);
    c.layers.fat = 0.014;
    assert!(err(c).starts_with("layers.fat "));
    // Moduli that are not one common multiple of the table's.
    let mut c = table_cfg(&path);
    c.tissue.fat_modulus = 16e3;
    assert!(err(c).starts_with("tissue.fat_modulus "));
    let mut c = table_cfg(&path);
    c.tissue.skin_modulus = 41e3;
    assert!(err(c).starts_with("tissue.fat_modulus "));
    let bad = dir.path().join("bad.csv");
    let text = std::fs::read_to_string(&path)
        .unwrap()
        .replace("0.01,0.0005,", "0.01,0.0,");
    std::fs::write(&bad, text).unwrap();
    let e = err(table_cfg(&bad));
    assert!(e.starts_with("tissue.table ") && e.contains("line"), "{e}");
    let mut c = continuum_cfg();
    c.tissue.relax_fractions = vec![0.5, 0.6];
    assert!(err(c).starts_with("tissue.relax_fractions "));
}

#[test]
fn fem_table_scales_with_a_common_multiple_of_its_moduli() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fem.csv");
    let mut c = flat(table_cfg(&path));
    c.tumors.clear();
    write_table(&path, &[0.012, 0.029], &c);
    let base = world(c.clone(), 1);
    for k in [0.7, 10.0] {
        let mut s = c.clone();
        s.tissue.skin_modulus *= k;
        s.tissue.fat_modulus *= k;
        s.tissue.muscle_modulus *= k;
        let w = world(s, 1);
        for (d, h) in [(0.002, 0.029), (0.004, 0.012), (0.006, 0.02)] {
            let (f0, u0) = base.phantom().elastic_law(d, h).unwrap();
            let (f1, u1) = w.phantom().elastic_law(d, h).unwrap();
            assert!(
                (f1 / f0 - k).abs() < 1e-9 * k,
                "k {k}, δ {d}, h {h}: {f1} vs {f0}"
            );
            assert!(
                (u1 / u0 - k).abs() < 1e-9 * k,
                "k {k}, δ {d}, h {h}: {u1} vs {u0}"
            );
        }
    }
}

#[test]
fn fem_table_curve_is_reproduced_by_a_slow_press_of_the_simulated_robot() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fem.csv");
    let mut c = conservative(flat(table_cfg(&path)));
    c.tumors.clear();
    let rows = write_table(&path, &[0.012, 0.029], &c);
    let curve = &rows[1].1;
    // The test's own linear interpolation of the tabulated curve (cover D₀ = 29 mm).
    let table = |d: f64| {
        let k = curve.iter().position(|&(x, _)| x > d).unwrap();
        let ((d0, f0), (d1, f1)) = (curve[k - 1], curve[k]);
        f0 + (f1 - f0) * (d - d0) / (d1 - d0)
    };
    let w = world(c, 1);
    let ctx = ctx(&w, 1);
    let cfg = RobotConfig {
        damping: 40.0,
        wrench_noise: 0.0,
        ..RobotConfig::default()
    };
    let mut robot = SimRobot::new(cfg, &ctx).unwrap();
    let (x, y) = (0.5, 0.0);
    w.set_tip(Vector3::new(x, y, R + 0.001), down()).unwrap();
    let mut worst: f64 = 0.0;
    for k in 1..=16 {
        let f = 0.5 * k as f64;
        robot
            .command(&RobotCommand::wrench(
                Vec3::new(0.0, 0.0, -f),
                down().into(),
            ))
            .unwrap();
        let mut s = robot.step(1e-3).unwrap();
        for _ in 0..2000 {
            s = robot.step(1e-3).unwrap();
        }
        let d = R - s.pose.position.z;
        let expect = table(d);
        let err = (f - expect).abs();
        worst = worst.max(err / f);
        assert!(
            err < 0.02 * f + 0.01,
            "{f} N at δ = {:.3} mm, table {expect}",
            d * 1e3
        );
    }
    println!("slow press vs table: worst relative error {worst:.4}");
}

/// Prints the default continuum bench's felt numbers: the elastic (instantaneous) curve at the
/// apex, off-centre, on a crescent's top and in healthy tissue, and constant-speed presses
/// through the viscoelastic state (`cargo test … felt_numbers -- --ignored --nocapture`).
#[test]
#[ignore]
fn felt_numbers() {
    let w = world(continuum_cfg(), 1);
    let p = w.phantom();
    let apex = p.tumor_top(0).unwrap();
    let press = |x: f64, y: f64, speed: f64| -> [f64; 3] {
        let (s, _) = p.surface_at(x, y).unwrap();
        let dt = 1e-3;
        let v = Vector3::new(0.0, 0.0, -speed);
        let mut c = p.contact(&Vector3::new(x, y, s.z + R), &v, 0.0);
        let mut out = [f64::NAN; 3];
        for k in 1..=(0.03 / speed / dt) as usize {
            let d = speed * k as f64 * dt;
            c = p.contact_step(&Vector3::new(x, y, s.z + R - d), &v, &c, dt);
            for (i, f) in [2.0, 5.0, 10.0].iter().enumerate() {
                if out[i].is_nan() && c.force.z >= *f {
                    out[i] = d;
                }
            }
        }
        out
    };
    let mut cres = continuum_cfg();
    cres.tumors = vec![TumorConfig {
        shape: TumorShape::Crescent,
        ..TumorConfig::default()
    }];
    let wc = world(cres, 1);
    let top = wc.phantom().tumor_top(0).unwrap();
    for (name, w, x, y) in [
        ("apex", &w, apex.x, apex.y),
        ("7 mm off", &w, apex.x + 0.007, apex.y),
        ("9 mm off", &w, apex.x + 0.009, apex.y),
        ("crescent top", &wc, top.x, top.y),
        ("healthy", &w, apex.x + 0.045, apex.y),
    ] {
        let el =
            [2.0, 5.0, 10.0].map(|f| depth_for_force(w, x, y, f, 0.03).unwrap_or(f64::NAN) * 1e3);
        let (s, _) = w.phantom().surface_at(x, y).unwrap();
        let f12 = fz_at(w, Vector3::new(x, y, s.z + R - 0.012));
        let f21 = fz_at(w, Vector3::new(x, y, s.z + R - 0.021));
        let h = w.phantom().effective_thickness(x - 0.5, y).unwrap()[0];
        println!(
            "{name}: h_eff {:.2} mm; elastic 2/5/10 N at {:.1}/{:.1}/{:.1} mm, {f12:.1} N at 12 mm, {f21:.1} N at 21 mm",
            h * 1e3,
            el[0],
            el[1],
            el[2]
        );
        if name != "crescent top" {
            for speed in [0.002, 0.01] {
                let pr = press(x, y, speed);
                println!(
                    "   press at {:.0} mm/s: 2/5/10 N at {:.1}/{:.1}/{:.1} mm",
                    speed * 1e3,
                    pr[0] * 1e3,
                    pr[1] * 1e3,
                    pr[2] * 1e3
                );
            }
        }
    }
}

#[test]
fn continuum_force_is_continuous_across_a_crescent_wall() {
    let mut c = continuum_cfg();
    c.tumors = vec![TumorConfig {
        shape: TumorShape::Crescent,
        ..TumorConfig::default()
    }];
    let w = world(c, 1);
    let p = w.phantom();
    let top = p.tumor_top(0).unwrap();
    let sweep = |step: f64| {
        let n = (0.04 / step) as usize;
        let mut max_jump: f64 = 0.0;
        let mut prev: Option<Vector3<f64>> = None;
        for i in 0..=n {
            let x = top.x - 0.02 + i as f64 * step;
            let (s, _) = p.surface_at(x, top.y).unwrap();
            let f = p
                .contact(
                    &Vector3::new(x, top.y, s.z + R - 0.009),
                    &Vector3::zeros(),
                    0.0,
                )
                .force;
            assert!(f.iter().all(|v| v.is_finite()));
            if let Some(q) = prev {
                max_jump = max_jump.max((f - q).norm());
            }
            prev = Some(f);
        }
        max_jump
    };
    let (j1, j2) = (sweep(1e-4), sweep(5e-5));
    assert!(j1 < 0.2, "force jumps by {j1} N over 0.1 mm");
    assert!(j2 < 0.7 * j1, "jump {j2} N at 0.05 mm vs {j1} N at 0.1 mm");
}

#[test]
fn tissue_model_keys_parse_from_toml() {
    let c: WorldConfig = toml::from_str(
        "[tissue]\nmodel = \"fem-table\"\ntable = \"fem.csv\"\nrelax_fractions = [0.3]\nrelax_times_s = [1.0]\nfriction = 0.1\nfriction_speed_m_s = 0.002\nstiffening = 0.2\nfield_resolution = 0.001\n",
    )
    .unwrap();
    assert_eq!(c.tissue.model, TissueModel::FemTable);
    assert_eq!(c.tissue.table, "fem.csv");
    assert_eq!(c.tissue.relax_fractions, vec![0.3]);
    let c: WorldConfig = toml::from_str("[tissue]\nmodel = \"continuum\"\n").unwrap();
    assert_eq!(c.tissue.model, TissueModel::Continuum);
    assert_eq!(WorldConfig::default().tissue.model, TissueModel::Column);
    assert!(toml::from_str::<WorldConfig>("[tissue]\nmodel = \"fem\"\n").is_err());
}

#[test]
fn the_shipped_fem_table_is_the_default_and_agrees_with_the_default_world() {
    let mut c = WorldConfig::default();
    c.tissue.model = TissueModel::FemTable;
    assert!(c.tissue.table.is_empty());
    let w = world(c, 1);
    let p = w.phantom();
    // Its nodes, read independently from the file the build embedded.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/fem_indentation.csv");
    let text = std::fs::read_to_string(path).unwrap();
    let mut rows = 0;
    for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
        let got = p.elastic_law(v[1], v[0]).unwrap().0;
        assert!((got - v[2]).abs() < 1e-9 * (1.0 + v[2]), "{line}: {got}");
        rows += 1;
    }
    assert!(rows > 20, "{rows}");
    // The continuum law against the finite-element reference at its nodes (printed).
    let cont = Law::Hertz(law([40e3, 15e3, 80e3], 0.45));
    let mut last = (0.0, 0.0, 0.0);
    for line in text.lines().filter(|l| !l.starts_with('#')).skip(1) {
        let v: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
        if v[0] != last.0 && last.0 > 0.0 {
            println!(
                "cover {:.0} mm, deepest node δ = {:.2} mm: fem {:.3} N, continuum {:.3} N",
                last.0 * 1e3,
                last.1 * 1e3,
                last.2,
                cont.force(last.1, last.0).0
            );
        }
        last = (v[0], v[1], v[2]);
    }
    let apex = p.tumor_top(0).unwrap();
    for (name, x) in [
        ("apex", apex.x),
        ("7 mm off-centre", apex.x + 0.007),
        ("healthy", apex.x + 0.045),
    ] {
        let d =
            [0.5, 2.0, 5.0].map(|f| depth_for_force(&w, x, apex.y, f, 0.03).unwrap_or(f64::NAN));
        // (The first shipped table is coarse: its curves stop below 1 N, and past its deepest
        // node the last slope continues, so 5 N may not be reached within the stroke.)
        println!(
            "fem table, {name}: 0.5/2/5 N at {:.1}/{:.1}/{:.1} mm",
            d[0] * 1e3,
            d[1] * 1e3,
            d[2] * 1e3
        );
        assert!(d[0].is_finite(), "{name}: 0.5 N not reached within 30 mm");
    }
}
