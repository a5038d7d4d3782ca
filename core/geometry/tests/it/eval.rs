//! `eval` against analytic cases: identical, shifted and half-covered surfaces, exact Chamfer
//! distances on lattices, the two protocols, point-set fallbacks and input errors.

use seebelow_geometry::GeometryError;
use seebelow_geometry::eval::{
    EvalParams, PointSource, SurfaceInput, centroid, evaluate, evaluate_surfaces,
    nearest_distances, score_points,
};
use seebelow_sdk::{Mesh, Vec3};

const L: f64 = 0.04;
const R: f64 = 0.003;

/// The axis-aligned rectangle [x0, x1] × [y0, y1] at height z, two triangles facing +z.
fn rect(x0: f64, x1: f64, y0: f64, y1: f64, z: f64) -> Mesh {
    Mesh {
        vertices: vec![
            Vec3::new(x0, y0, z),
            Vec3::new(x1, y0, z),
            Vec3::new(x1, y1, z),
            Vec3::new(x0, y1, z),
        ],
        triangles: vec![[0, 1, 2], [0, 2, 3]],
    }
}

fn lattice(n: usize, spacing: f64, z: f64) -> Vec<Vec3> {
    let mut p = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            p.push(Vec3::new(i as f64 * spacing, j as f64 * spacing, z));
        }
    }
    p
}

fn params() -> EvalParams {
    EvalParams::default()
}

#[test]
fn defaults_are_three_millimetres_and_ten_thousand_samples() {
    let p = EvalParams::default();
    assert_eq!(p.radius_m, 0.003);
    assert_eq!(p.samples, 10_000);
}

#[test]
fn identical_surfaces_score_one_in_both_protocols() {
    let m = rect(0.0, L, 0.0, L, 0.0);
    let e = evaluate(&m, &m, &params()).unwrap();
    // The two sides are sampled with different seeds, so this is not a self-comparison of
    // one point set; at 10 000 points on 16 cm² the chance of an empty 3 mm disk is ~e^-40.
    for s in [e.world, e.centred] {
        assert_eq!(s.precision, 1.0);
        assert_eq!(s.recall, 1.0);
        assert_eq!(s.fscore, 1.0);
        // Mean nearest-neighbour distance of two independent uniform samples of density
        // ρ = 10⁴ / 16 cm² is 1/(2√ρ) = 0.2 mm.
        assert!(s.chamfer_m > 0.0 && s.chamfer_m < 0.4e-3, "{}", s.chamfer_m);
    }
    assert!(
        e.world.centroid_error_m < 0.5e-3,
        "{}",
        e.world.centroid_error_m
    );
    assert_eq!(e.centred.centroid_error_m, 0.0);
    assert_eq!(e.reconstruction_points, 10_000);
    assert_eq!(e.ground_truth_points, 10_000);
    assert_eq!(e.reconstruction_source, PointSource::SampledMesh);
}

#[test]
fn surface_shifted_by_two_radii_scores_zero_in_world_and_one_centred() {
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let rec = rect(0.0, L, 0.0, L, 2.0 * R);
    let e = evaluate(&rec, &gt, &params()).unwrap();
    assert_eq!(e.world.precision, 0.0);
    assert_eq!(e.world.recall, 0.0);
    assert_eq!(e.world.fscore, 0.0);
    assert_eq!(e.centred.fscore, 1.0);
    // Every nearest neighbour is at least 2r away; in-plane gaps add little.
    assert!(e.world.chamfer_m >= 2.0 * R && e.world.chamfer_m < 2.0 * R + 0.05e-3);
    assert!((e.world.centroid_error_m - 2.0 * R).abs() < 0.5e-3);
}

#[test]
fn half_covered_square_matches_the_band_formulas() {
    // Ground truth [0, L]², reconstruction its left half [0, L/2] × [0, L].
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let rec = rect(0.0, L / 2.0, 0.0, L, 0.0);
    let e = evaluate(&rec, &gt, &params()).unwrap();
    // World: every reconstructed point lies on the truth (P = 1); the truth is covered up to
    // r past the cut, R = (L/2 + r)/L.
    let r_world = (L / 2.0 + R) / L;
    assert_eq!(e.world.precision, 1.0);
    assert!(
        (e.world.recall - r_world).abs() < 0.02,
        "{} vs {r_world}",
        e.world.recall
    );
    let f_world = 2.0 * r_world / (1.0 + r_world);
    assert!((e.world.fscore - f_world).abs() < 0.015);
    // Chamfer: A→B is 0; B→A is 0 on the left half and x − L/2 on the right, mean L/8, so
    // CD = L/16. Finite samples add their mean nearest-neighbour gap 1/(2√ρ): ½(0.20 mm +
    // ½·0.14 mm) ≈ 0.14 mm at these densities, a little more at the borders.
    assert!(
        e.world.chamfer_m > L / 16.0 && e.world.chamfer_m < L / 16.0 + 0.25e-3,
        "{}",
        e.world.chamfer_m
    );
    // Centroids (L/4, L/2) and (L/2, L/2).
    assert!((e.world.centroid_error_m - L / 4.0).abs() < 0.5e-3);
    // Centred: the half moves to the middle band [L/4, 3L/4] and covers r on both sides.
    let r_centred = (L / 2.0 + 2.0 * R) / L;
    assert_eq!(e.centred.precision, 1.0);
    assert!(
        (e.centred.recall - r_centred).abs() < 0.02,
        "{}",
        e.centred.recall
    );
    assert_eq!(e.centred.centroid_error_m, 0.0);
}

#[test]
fn precision_and_recall_swap_when_the_roles_swap() {
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let rec = rect(0.0, L / 2.0, 0.0, L, 0.0);
    let e = evaluate(&gt, &rec, &params()).unwrap();
    assert_eq!(e.world.recall, 1.0);
    assert!((e.world.precision - (L / 2.0 + R) / L).abs() < 0.02);
}

#[test]
fn chamfer_of_a_lattice_shifted_along_its_normal_is_the_shift() {
    // Identical in-plane lattices (spacing 1 mm), the second lifted by d < spacing: every
    // nearest neighbour is the point straight above or below, at exactly d.
    for d in [0.0002, 0.0005, 0.0009] {
        let a = lattice(30, 0.001, 0.0);
        let b = lattice(30, 0.001, d);
        let s = score_points(&a, &b, R).unwrap();
        assert!((s.chamfer_m - d).abs() < 1e-12, "{} vs {d}", s.chamfer_m);
        assert_eq!(s.fscore, 1.0);
        let s = score_points(&a, &b, d * 0.99).unwrap();
        assert_eq!(s.fscore, 0.0, "radius just under the shift");
    }
}

#[test]
fn chamfer_of_a_sampled_plane_shifted_by_d_is_d() {
    let d = 0.01;
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let rec = rect(0.0, L, 0.0, L, d);
    let e = evaluate(&rec, &gt, &params()).unwrap();
    // sqrt(d² + s²) with in-plane gaps s ≲ 0.4 mm stays within 0.1 % of d.
    assert!(
        e.world.chamfer_m >= d && e.world.chamfer_m < d * 1.001,
        "{}",
        e.world.chamfer_m
    );
    assert!(e.centred.chamfer_m < 0.4e-3);
}

#[test]
fn nearest_distances_match_brute_force() {
    let a: Vec<Vec3> = (0..200)
        .map(|i| {
            let t = i as f64 * 0.37;
            Vec3::new(
                t.sin() * 0.02,
                (1.3 * t).cos() * 0.02,
                (0.7 * t).sin() * 0.01,
            )
        })
        .collect();
    let b: Vec<Vec3> = (0..150)
        .map(|i| {
            let t = i as f64 * 0.53 + 0.1;
            Vec3::new(
                (0.9 * t).cos() * 0.02,
                t.sin() * 0.02,
                (1.1 * t).cos() * 0.01,
            )
        })
        .collect();
    let d = nearest_distances(&a, &b).unwrap();
    for (p, di) in a.iter().zip(&d) {
        let brute = b
            .iter()
            .map(|q| (p.na() - q.na()).norm())
            .fold(f64::INFINITY, f64::min);
        assert!((brute - di).abs() < 1e-12);
    }
}

#[test]
fn a_mesh_without_triangles_is_scored_by_its_vertices() {
    let gt = Mesh {
        vertices: lattice(10, 0.001, 0.0),
        triangles: vec![],
    };
    let rec = Mesh {
        vertices: vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.05, 0.0, 0.0)],
        triangles: vec![],
    };
    let e = evaluate(&rec, &gt, &params()).unwrap();
    assert_eq!(e.reconstruction_source, PointSource::MeshVertices);
    assert_eq!(e.reconstruction_points, 2);
    assert_eq!(e.ground_truth_points, 100);
    // One of two reconstructed points is on the lattice.
    assert_eq!(e.world.precision, 0.5);
    // Lattice points within 3 mm of the origin: i² + j² ≤ 9 with i, j ≥ 0 → 11 of 100.
    assert!((e.world.recall - 0.11).abs() < 1e-12, "{}", e.world.recall);
    // A mixed call: points against a mesh.
    let pts = [Vec3::new(0.01, 0.01, 0.0)];
    let e = evaluate_surfaces(
        SurfaceInput::Points(&pts),
        SurfaceInput::Mesh(&rect(0.0, L, 0.0, L, 0.0)),
        &params(),
    )
    .unwrap();
    assert_eq!(e.reconstruction_source, PointSource::Points);
    assert_eq!(e.world.precision, 1.0);
    // Recall is the share of the square within 3 mm of one point: π r² / L².
    let expect = std::f64::consts::PI * R * R / (L * L);
    assert!(
        (e.world.recall - expect).abs() < 0.006,
        "{}",
        e.world.recall
    );
}

#[test]
fn results_are_reproducible_for_a_seed_and_serialise() {
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let rec = rect(0.0, L / 2.0, 0.0, L, 0.001);
    let a = evaluate(&rec, &gt, &params()).unwrap();
    let b = evaluate(&rec, &gt, &params()).unwrap();
    assert_eq!(a, b);
    let c = evaluate(
        &rec,
        &gt,
        &EvalParams {
            seed: 7,
            ..params()
        },
    )
    .unwrap();
    assert_ne!(a.world.chamfer_m, c.world.chamfer_m);
    let text = seebelow_sdk::toml::to_string(&a).unwrap();
    for key in [
        "[world]",
        "[centred]",
        "fscore",
        "chamfer_m",
        "radius_m",
        "samples",
    ] {
        assert!(text.contains(key), "{key} missing from {text}");
    }
}

#[test]
fn centroid_of_a_symmetric_set_is_its_centre() {
    let c = centroid(&lattice(11, 0.002, 0.5)).unwrap();
    assert!((c.x - 0.01).abs() < 1e-12 && (c.y - 0.01).abs() < 1e-12 && c.z == 0.5);
}

#[test]
fn bad_inputs_are_typed_errors() {
    let gt = rect(0.0, L, 0.0, L, 0.0);
    let empty = Mesh::default();
    assert!(matches!(
        evaluate(&empty, &gt, &params()),
        Err(GeometryError::EmptyCloud)
    ));
    let nan = Mesh {
        vertices: vec![Vec3::new(f64::NAN, 0.0, 0.0)],
        triangles: vec![],
    };
    assert!(matches!(
        evaluate(&nan, &gt, &params()),
        Err(GeometryError::InvalidMesh(_))
    ));
    let pts = [Vec3::new(0.0, f64::INFINITY, 0.0)];
    assert!(matches!(
        evaluate_surfaces(
            SurfaceInput::Points(&pts),
            SurfaceInput::Mesh(&gt),
            &params()
        ),
        Err(GeometryError::NonFinite { index: 0, .. })
    ));
    let bad_index = Mesh {
        vertices: vec![Vec3::ZERO; 3],
        triangles: vec![[0, 1, 5]],
    };
    assert!(matches!(
        evaluate(&bad_index, &gt, &params()),
        Err(GeometryError::InvalidMesh(_))
    ));
    for radius_m in [0.0, -1.0, f64::NAN] {
        let e = evaluate(
            &gt,
            &gt,
            &EvalParams {
                radius_m,
                ..params()
            },
        );
        assert!(
            matches!(
                e,
                Err(GeometryError::InvalidParameter {
                    name: "radius_m",
                    ..
                })
            ),
            "{e:?}"
        );
    }
    let e = evaluate(
        &gt,
        &gt,
        &EvalParams {
            samples: 0,
            ..params()
        },
    );
    assert!(matches!(
        e,
        Err(GeometryError::InvalidParameter {
            name: "samples",
            ..
        })
    ));
}

/// A hemispherical cap of radius `r` about the origin (z ≥ 0), a latitude–longitude mesh
/// facing outward.
fn dome(r: f64) -> Mesh {
    let (n_lat, n_lon) = (48, 144);
    let mut m = Mesh::default();
    for i in 0..n_lat {
        let phi = std::f64::consts::FRAC_PI_2 * i as f64 / n_lat as f64;
        for j in 0..n_lon {
            let th = std::f64::consts::TAU * j as f64 / n_lon as f64;
            m.vertices.push(Vec3::new(
                r * phi.cos() * th.cos(),
                r * phi.cos() * th.sin(),
                r * phi.sin(),
            ));
        }
    }
    m.vertices.push(Vec3::new(0.0, 0.0, r));
    let apex = (m.vertices.len() - 1) as u32;
    let id = |i: usize, j: usize| (i * n_lon + j % n_lon) as u32;
    for i in 0..n_lat {
        for j in 0..n_lon {
            if i + 1 < n_lat {
                m.triangles.push([id(i, j), id(i, j + 1), id(i + 1, j + 1)]);
                m.triangles.push([id(i, j), id(i + 1, j + 1), id(i + 1, j)]);
            } else {
                m.triangles.push([id(i, j), id(i, j + 1), apex]);
            }
        }
    }
    m
}

#[test]
fn exact_scores_are_point_to_surface_distances() {
    // Two parallel squares d apart: every point of either lies exactly d from the other
    // surface, so the exact Chamfer distance is d and P = R = [d ≤ r].
    for (d, inside) in [
        (0.002, true),
        (0.0029, true),
        (0.0031, false),
        (0.0035, false),
    ] {
        let e = evaluate(
            &rect(0.0, L, 0.0, L, d),
            &rect(0.0, L, 0.0, L, 0.0),
            &params(),
        )
        .unwrap();
        let x = e.exact.expect("both sides are meshes");
        assert!((x.chamfer_m - d).abs() < 1e-12, "{d}: {}", x.chamfer_m);
        let want = if inside { 1.0 } else { 0.0 };
        assert_eq!((x.precision, x.recall, x.fscore), (want, want, want), "{d}");
        // The sampled scores agree within sampling error away from the radius, and their
        // Chamfer distance can only be longer (a nearest sample is never nearer than the
        // surface).
        assert!(
            e.world.chamfer_m >= d && e.world.chamfer_m < d + 3e-4,
            "{}",
            e.world.chamfer_m
        );
        if (d - R).abs() > 5e-4 {
            assert!(
                (e.world.fscore - x.fscore).abs() < 0.01,
                "{d}: {:?}",
                e.world
            );
        }
    }
}

#[test]
fn exact_scores_of_concentric_domes_are_their_radial_gap() {
    // Concentric caps 10 and 12 mm: the nearest point of one to a point of the other is
    // radial (same polar angles), 2 mm away, up to the facets' chord error.
    let (inner, outer) = (dome(0.010), dome(0.012));
    let e = evaluate(&outer, &inner, &params()).unwrap();
    let x = e.exact.unwrap();
    let chord = 0.012 * (1.0 - (std::f64::consts::PI / 144.0).cos());
    assert!(
        (x.chamfer_m - 0.002).abs() < chord + 1e-9,
        "{}",
        x.chamfer_m
    );
    assert_eq!((x.precision, x.recall), (1.0, 1.0));
    assert!(e.world.chamfer_m > x.chamfer_m, "sampled ≥ exact");
    // A point set on either side has no surface: no exact scores.
    let pts = lattice(10, 0.001, 0.0);
    let e = evaluate_surfaces(
        SurfaceInput::Points(&pts),
        SurfaceInput::Mesh(&inner),
        &params(),
    )
    .unwrap();
    assert!(e.exact.is_none());
}
