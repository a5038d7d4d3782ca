//! Cloud cleaning, neighbours, normals, ROI boxes, cropping, sampling and grid lookups.

use std::f64::consts::PI;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seebelow_geometry::GeometryError;
use seebelow_geometry::cloud::*;
use seebelow_geometry::mesh::{MeshParams, SurfaceMesh, taubin_smooth, triangulate_height_field};
use seebelow_geometry::roi::{CropMode, OrientedBox, crop_mesh};
use seebelow_geometry::sample::sample_surface;
use seebelow_geometry::{GridExt, grid};
use seebelow_sdk::{Mesh, Quat, Vec3};

fn random_sheet(n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let x = rng.random::<f64>() * 0.1 - 0.05;
            let y = rng.random::<f64>() * 0.08 - 0.04;
            Vec3::new(x, y, 0.01 * (30.0 * x).sin() + 0.3 * y)
        })
        .collect()
}

#[test]
fn plane_grid_knn_equals_kdtree_knn() {
    let pts = random_sheet(3000, 1);
    let a = KnnGraph::build(&pts, 20).unwrap();
    let b = KnnGraph::build_kdtree(&pts, 20).unwrap();
    assert_eq!(a.len(), 3000);
    for i in 0..pts.len() {
        for (x, y) in a.distances2(i).iter().zip(b.distances2(i)) {
            assert!((x - y).abs() <= 1e-15, "point {i}: {x} vs {y}");
        }
        assert_eq!(a.neighbours(i)[0], i as u32);
    }
    // Also with a far outlier (exercises the window growth).
    let mut pts = pts;
    pts.push(Vec3::new(3.0, -2.0, 1.0));
    let a = KnnGraph::build(&pts, 8).unwrap();
    let b = KnnGraph::build_kdtree(&pts, 8).unwrap();
    assert_eq!(a.distances2(3000), b.distances2(3000));
}

#[test]
fn column_downsample_averages_each_column() {
    // A 20 x 20 mm sheet of 1 mm columns, each with four points whose heights average to 1 mm.
    let mut pts = Vec::new();
    for j in 0..20 {
        for i in 0..20 {
            let (cx, cy) = (i as f64 * 0.001 + 0.0005, j as f64 * 0.001 + 0.0005);
            for (k, dz) in [-0.0004, 0.0004, -0.0001, 0.0001].into_iter().enumerate() {
                let off = if k % 2 == 0 { -0.0002 } else { 0.0002 };
                pts.push(Vec3::new(cx + off, cy + off * (k as f64 - 1.5), 0.001 + dz));
            }
        }
    }
    // Flying pixels in three columns are gated away by the median.
    for (x, y) in [(0.0055, 0.0055), (0.0105, 0.0155), (0.0155, 0.0025)] {
        pts.push(Vec3::new(x, y, 0.03));
    }
    let out = column_downsample(&pts, 0.001, 0.003).unwrap();
    // Column boundaries follow the PCA plane frame, so the count may differ a little from 400.
    assert!((360..=440).contains(&out.len()), "{} columns", out.len());
    let mean_z: f64 = out.iter().map(|p| p.z).sum::<f64>() / out.len() as f64;
    assert!((mean_z - 0.001).abs() < 2e-5, "mean height {mean_z}");
    for p in &out {
        assert!((p.z - 0.001).abs() < 5e-4, "flying pixel leaked: {p:?}");
    }
}

#[test]
fn voxel_downsample_gives_voxel_centroids() {
    let pts = vec![
        Vec3::new(0.1, 0.1, 0.1),
        Vec3::new(0.3, 0.3, 0.3),
        Vec3::new(1.5, 0.5, 0.5),
    ];
    let out = voxel_downsample(&pts, 1.0).unwrap();
    assert_eq!(out.len(), 2);
    assert!((out[0].x - 0.2).abs() < 1e-12 && (out[1].x - 1.5).abs() < 1e-12);
    assert!(matches!(
        voxel_downsample(&pts, 0.0),
        Err(GeometryError::InvalidParameter {
            name: "voxel_size",
            ..
        })
    ));
}

#[test]
fn statistical_outliers_are_removed() {
    let mut pts = random_sheet(2000, 2);
    pts.push(Vec3::new(0.0, 0.0, 0.05));
    pts.push(Vec3::new(0.02, -0.01, -0.04));
    let kept = remove_statistical_outliers(&pts, 16, 2.0).unwrap();
    assert!(!kept.contains(&pts[2000]) && !kept.contains(&pts[2001]));
    assert!(kept.len() > 1900, "{} kept", kept.len());
}

#[test]
fn pca_normals_of_a_sphere_are_radial_and_oriented() {
    // Points on the upper cap of a sphere of radius 0.1 m.
    let mut pts = Vec::new();
    for i in 0..60 {
        for j in 0..60 {
            let th = 0.6 * i as f64 / 59.0;
            let ph = 2.0 * PI * j as f64 / 60.0;
            pts.push(Vec3::new(
                0.1 * th.sin() * ph.cos(),
                0.1 * th.sin() * ph.sin(),
                0.1 * th.cos(),
            ));
        }
    }
    pts.dedup();
    let up = estimate_normals(&pts, 12, Orientation::Along(Vec3::Z)).unwrap();
    let inward = estimate_normals(&pts, 12, Orientation::TowardPoint(Vec3::ZERO)).unwrap();
    for ((p, n), m) in pts.iter().zip(&up).zip(&inward) {
        let radial = p.na() / p.norm();
        assert!(n.na().dot(&radial) > 0.99, "{p:?} {n:?}");
        assert!(m.na().dot(&radial) < -0.99);
    }
}

#[test]
fn degenerate_clouds_are_named() {
    let line: Vec<Vec3> = (0..100)
        .map(|i| Vec3::new(i as f64 * 1e-3, 2.0 * i as f64 * 1e-3, 0.0))
        .collect();
    let err = fit_plane(&line, "test").unwrap_err();
    assert!(err.to_string().contains("collinear"), "{err}");
    let same = vec![Vec3::new(1.0, 1.0, 1.0); 10];
    assert!(
        fit_plane(&same, "test")
            .unwrap_err()
            .to_string()
            .contains("coincide")
    );
    let nan = vec![Vec3::ZERO, Vec3::new(0.0, f64::NAN, 0.0)];
    assert!(matches!(
        validate_cloud(&nan),
        Err(GeometryError::NonFinite { index: 1, .. })
    ));
    assert!(matches!(
        validate_cloud(&[]),
        Err(GeometryError::EmptyCloud)
    ));
}

#[test]
fn oriented_box_from_rpy_and_from_shuffled_corners_agree() {
    let b = OrientedBox::from_rpy(
        Vec3::new(0.01, -0.02, 0.05),
        Vec3::new(0.03, 0.02, 0.08),
        Vec3::new(0.1, -0.2, 0.7),
    )
    .unwrap();
    let mut corners = b.corners().to_vec();
    corners.reverse();
    corners.swap(1, 5);
    let c = OrientedBox::from_corners(&corners).unwrap();
    assert!((c.center - b.center).norm() < 1e-12);
    // Same set of corners, whatever axis labels the corner form chose.
    for p in b.corners() {
        assert!(c.corners().iter().any(|q| (q.na() - p.na()).norm() < 1e-12));
    }
    let mut he: Vec<f64> = c.half_extents.iter().copied().collect();
    he.sort_by(f64::total_cmp);
    assert!(
        (he[0] - 0.02).abs() < 1e-12
            && (he[1] - 0.03).abs() < 1e-12
            && (he[2] - 0.08).abs() < 1e-12
    );
    // contains: centre yes, a point just past a face no.
    assert!(b.contains(Vec3::from(b.center)));
    let out = b.center + b.axes()[0] * 0.0301;
    assert!(!b.contains(Vec3::from(out)));
    // Not a box.
    let mut bad = b.corners().to_vec();
    bad[3].x += 0.01;
    assert!(matches!(
        OrientedBox::from_corners(&bad),
        Err(GeometryError::InvalidCorners(_))
    ));
    assert!(matches!(
        OrientedBox::from_corners(&bad[..7]),
        Err(GeometryError::InvalidCorners(_))
    ));
    assert!(OrientedBox::new(Vec3::ZERO, Vec3::new(0.1, 0.0, 0.1), Quat::IDENTITY).is_err());
}

fn flat_mesh(n: usize, spacing: f64) -> SurfaceMesh {
    let mut pts = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let (x, y) = (i as f64 * spacing - 0.05, j as f64 * spacing - 0.05);
            // Tiny deterministic jitter keeps the Delaunay triangulation unambiguous.
            pts.push(Vec3::new(x + 1e-6 * ((i * 7 + j * 3) % 5) as f64, y, 0.02));
        }
    }
    triangulate_height_field(&pts, None, &MeshParams::default()).unwrap()
}

#[test]
fn triangulation_is_counter_clockwise_from_outside_and_crop_stays_inside() {
    let mesh = flat_mesh(101, 0.001);
    assert!((mesh.area() - 0.01).abs() < 1e-4, "area {}", mesh.area());
    for n in &mesh.normals {
        assert!((n.z - 1.0).abs() < 1e-9);
    }
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.vertices[i as usize].na());
        assert!((b - a).cross(&(c - a)).z > 0.0);
    }
    let roi =
        OrientedBox::axis_aligned(Vec3::new(0.0, 0.0, 0.0), Vec3::new(0.02, 0.01, 0.1)).unwrap();
    let crop = crop_mesh(&mesh, &roi, CropMode::AllVertices).unwrap();
    assert!(crop.vertices.iter().all(|v| roi.contains(*v)));
    assert!(
        (crop.area() - 0.04 * 0.02).abs() < 0.1 * 0.04 * 0.02,
        "{}",
        crop.area()
    );
    let far =
        OrientedBox::axis_aligned(Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.02, 0.01, 0.1)).unwrap();
    assert!(matches!(
        crop_mesh(&mesh, &far, CropMode::Centroid),
        Err(GeometryError::EmptyRoi { .. })
    ));
}

#[test]
fn taubin_smoothing_reduces_noise_without_shrinking() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut mesh = flat_mesh(61, 0.001);
    for v in &mut mesh.vertices {
        v.z += (rng.random::<f64>() - 0.5) * 0.001;
    }
    let rough = |m: &SurfaceMesh| {
        (m.vertices.iter().map(|v| (v.z - 0.02).powi(2)).sum::<f64>() / m.vertices.len() as f64)
            .sqrt()
    };
    let before = rough(&mesh);
    taubin_smooth(&mut mesh, 20, 0.5, -0.53).unwrap();
    assert!(
        rough(&mesh) < 0.5 * before,
        "{} -> {}",
        before,
        rough(&mesh)
    );
    assert!(taubin_smooth(&mut mesh, 1, 0.5, -0.4).is_err());

    // On a tight cylinder (R = 20 mm) Laplacian smoothing lowers the crest; Taubin hardly does.
    let cyl = |_: ()| {
        let mut pts = Vec::new();
        for j in 0..41 {
            for i in 0..41 {
                let x = (i as f64 - 20.0) * 0.0005;
                pts.push(Vec3::new(
                    x + 1e-7 * ((i + 2 * j) % 3) as f64,
                    (j as f64 - 20.0) * 0.0005,
                    (0.02f64.powi(2) - x * x).sqrt(),
                ));
            }
        }
        triangulate_height_field(&pts, None, &MeshParams::default()).unwrap()
    };
    let crest = |m: &SurfaceMesh| {
        m.vertices
            .iter()
            .min_by(|a, b| (a.x.hypot(a.y)).total_cmp(&b.x.hypot(b.y)))
            .map(|v| v.z)
            .unwrap()
    };
    let mut lap = cyl(());
    let mut tau = cyl(());
    let c0 = crest(&lap);
    seebelow_geometry::mesh::laplacian_smooth(&mut lap, 20, 0.5).unwrap();
    taubin_smooth(&mut tau, 20, 0.5, -0.53).unwrap();
    let (dl, dt) = (c0 - crest(&lap), c0 - crest(&tau));
    assert!(dl > 1e-6, "Laplacian crest drop {dl}");
    assert!(
        dt.abs() < 0.2 * dl,
        "Taubin crest drop {dt} vs Laplacian {dl}"
    );
}

#[test]
fn surface_samples_are_on_the_mesh_and_area_weighted() {
    // Two triangles of areas 1 and 3 (m²) in z = 0 and z = 1.
    let mesh = Mesh {
        vertices: vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(3.0, 0.0, 1.0),
            Vec3::new(0.0, 2.0, 1.0),
        ],
        triangles: vec![[0, 1, 2], [3, 4, 5]],
    };
    let s = sample_surface(&mesh, 40_000, 9).unwrap();
    assert_eq!(s, sample_surface(&mesh, 40_000, 9).unwrap());
    assert_ne!(s, sample_surface(&mesh, 40_000, 10).unwrap());
    let upper = s.iter().filter(|p| p.z > 0.5).count() as f64 / s.len() as f64;
    assert!((upper - 0.75).abs() < 0.01, "{upper}");
    for p in &s {
        if p.z < 0.5 {
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x / 2.0 + p.y <= 1.0 + 1e-12);
        } else {
            assert!(p.x >= 0.0 && p.y >= 0.0 && p.x / 3.0 + p.y / 2.0 <= 1.0 + 1e-12);
        }
    }
    // Uniform within a triangle: the mean is the centroid.
    let lower: Vec<_> = s.iter().filter(|p| p.z < 0.5).collect();
    let mx = lower.iter().map(|p| p.x).sum::<f64>() / lower.len() as f64;
    assert!((mx - 2.0 / 3.0).abs() < 0.02, "{mx}");
    let empty = Mesh {
        vertices: vec![Vec3::ZERO; 3],
        triangles: vec![[0, 1, 2]],
    };
    assert!(sample_surface(&empty, 10, 1).is_err());
}

#[test]
fn grid_lookups_invert_each_other() {
    let mesh = flat_mesh(101, 0.001);
    let roi = OrientedBox::from_rpy(
        Vec3::ZERO,
        Vec3::new(0.03, 0.03, 0.1),
        Vec3::new(0.0, 0.0, 0.3),
    )
    .unwrap();
    let crop = crop_mesh(&mesh, &roi, CropMode::AllVertices).unwrap();
    let g = grid::build_grid(
        &crop,
        &roi,
        &grid::GridParams {
            dx: 0.002,
            dy: 0.003,
            ..Default::default()
        },
    )
    .unwrap();
    // The frame's x axis is the ROI box's x axis (the box is yawed by 0.3 rad).
    let fx = g.info.frame.orientation.na() * nalgebra::Vector3::x();
    assert!((fx - roi.axes()[0]).norm() < 1e-9, "{fx:?}");
    let mut valid = 0;
    for c in g.cells.iter().filter(|c| c.valid != 0) {
        valid += 1;
        assert!((c.point.z - 0.02).abs() < 1e-9 && (c.normal.z - 1.0).abs() < 1e-9);
        let lp = g.lattice_point(c.u, c.v);
        assert!(
            (lp.na() - c.point.na()).norm() < 1e-9,
            "flat: the cell sits on its lattice point"
        );
        let idx = g.info.index(c.u, c.v).unwrap();
        assert_eq!(g.nearest_cell(c.point), Some(idx));
        let near = Vec3::new(c.point.x + 0.0004, c.point.y - 0.0004, c.point.z + 0.01);
        assert_eq!(g.nearest_cell(near), Some(idx));
        assert_eq!(g.point_normal(c.u, c.v), Some((c.point, c.normal)));
    }
    assert!(valid > 250, "{valid}");
    // A point far away maps to some valid cell on the boundary.
    let i = g.nearest_cell(Vec3::new(1.0, 0.0, 0.0)).unwrap();
    assert_eq!(g.cells[i as usize].valid, 1);
    assert!(matches!(
        grid::build_grid(
            &crop,
            &roi,
            &grid::GridParams {
                dx: 0.0,
                ..Default::default()
            }
        ),
        Err(GeometryError::InvalidParameter { name: "dx", .. })
    ));
    assert!(matches!(
        grid::build_grid(
            &crop,
            &roi,
            &grid::GridParams {
                dy: 0.5,
                ..Default::default()
            }
        ),
        Err(GeometryError::GridSpacingTooLarge { axis: "dy", .. })
    ));
}
