//! Bad input to the whole pipeline: each a typed error naming its cause, never a panic.

use seebelow_geometry::GeometryError;
use seebelow_geometry::pipeline::{RegistrationParams, register};
use seebelow_geometry::synth::{DepthCamera, ScanParams, Surface, scan};
use seebelow_sdk::Vec3;

fn plane_scan() -> Vec<Vec3> {
    scan(
        &Surface::Plane { z0: 0.0 },
        &ScanParams {
            camera: DepthCamera::d415(0.5),
            noise: None,
            crop: (0.04, 0.04),
            seed: 0,
        },
    )
}

#[test]
fn empty_cloud() {
    let err = register(&[], &RegistrationParams::default()).unwrap_err();
    assert!(matches!(err, GeometryError::EmptyCloud), "{err}");
    assert!(err.to_string().contains("empty"));
}

#[test]
fn nan_coordinates() {
    let mut c = plane_scan();
    c[17].z = f64::NAN;
    let err = register(&c, &RegistrationParams::default()).unwrap_err();
    assert!(
        matches!(err, GeometryError::NonFinite { index: 17, .. }),
        "{err}"
    );
    c[17].z = f64::INFINITY;
    assert!(matches!(
        register(&c, &RegistrationParams::default()).unwrap_err(),
        GeometryError::NonFinite { index: 17, .. }
    ));
}

#[test]
fn roi_without_points() {
    let mut p = RegistrationParams::default();
    p.roi.center = [0.5, 0.0, 0.0];
    let err = register(&plane_scan(), &p).unwrap_err();
    assert!(
        matches!(err, GeometryError::EmptyRoi { what: "points" }),
        "{err}"
    );
    assert!(err.to_string().contains("region of interest"));
}

#[test]
fn collinear_and_coincident_clouds() {
    let line: Vec<Vec3> = (0..500)
        .map(|i| Vec3::new(-0.02 + i as f64 * 1e-4, 0.001 - i as f64 * 5e-6, 0.0))
        .collect();
    let err = register(&line, &RegistrationParams::default()).unwrap_err();
    assert!(matches!(err, GeometryError::Degenerate { .. }), "{err}");
    assert!(err.to_string().contains("collinear"), "{err}");
    let same = vec![Vec3::new(0.0, 0.0, 0.01); 100];
    let err = register(&same, &RegistrationParams::default()).unwrap_err();
    assert!(err.to_string().contains("coincide"), "{err}");
    let two = vec![Vec3::ZERO, Vec3::new(0.001, 0.0, 0.0)];
    assert!(matches!(
        register(&two, &RegistrationParams::default()).unwrap_err(),
        GeometryError::TooFewPoints { .. }
    ));
}

#[test]
fn grid_spacing_zero_negative_nan_or_too_large() {
    let c = plane_scan();
    for dx in [0.0, -0.001, f64::NAN] {
        let p = RegistrationParams {
            dx,
            ..Default::default()
        };
        let err = register(&c, &p).unwrap_err();
        assert!(
            matches!(err, GeometryError::InvalidParameter { name: "dx", .. }),
            "{err}"
        );
    }
    let p = RegistrationParams {
        dy: 0.07,
        ..Default::default()
    };
    let err = register(&c, &p).unwrap_err();
    assert!(
        matches!(err, GeometryError::GridSpacingTooLarge { axis: "dy", .. }),
        "{err}"
    );
}

#[test]
fn sparse_cloud_makes_no_mesh() {
    // Points 10 mm apart: every triangle is longer than the 5 mm edge limit.
    let mut c = Vec::new();
    for j in 0..8 {
        for i in 0..8 {
            c.push(Vec3::new(
                -0.035 + 0.01 * i as f64,
                -0.035 + 0.01 * j as f64,
                0.0,
            ));
        }
    }
    let p = RegistrationParams {
        voxel_size: 0.0,
        ..Default::default()
    };
    let err = register(&c, &p).unwrap_err();
    assert!(err.to_string().contains("no triangle"), "{err}");
}
