//! Each plot writes a PNG that exists, decodes to the expected size and is not blank; bad
//! inputs are typed errors.

use std::path::Path;

use seebelow_plots::{
    EstimateField, PlotError, mean_std, plot_estimate, plot_sweep, plot_waypoints, viridis,
};
use seebelow_sdk::{CellEstimate, Grid, Mesh, Vec3};

/// Decodes a PNG; returns (width, height, RGB pixels).
fn decode(path: &Path) -> (u32, u32, Vec<[u8; 3]>) {
    let bytes = std::fs::read(path).expect("the plot file exists");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    let channels = info.color_type.samples();
    assert!(channels >= 3, "colour PNG");
    let px = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    (info.width, info.height, px)
}

/// Asserts the image is not blank: its grey levels vary and it has many colours.
fn assert_not_blank(px: &[[u8; 3]], min_colours: usize) {
    let grey: Vec<f64> = px
        .iter()
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = grey.iter().sum::<f64>() / grey.len() as f64;
    let var = grey.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / grey.len() as f64;
    assert!(var > 50.0, "pixel variance {var}");
    let colours: std::collections::HashSet<[u8; 3]> = px.iter().copied().collect();
    assert!(colours.len() >= min_colours, "{} colours", colours.len());
    // Not dominated by one non-white colour either: some white background remains.
    assert!(px.iter().filter(|p| **p == [255, 255, 255]).count() > px.len() / 20);
}

fn grid(nu: u32, nv: u32) -> Grid {
    // A masked corner.
    Grid::flat(nu, nv, 0.002, |u, v| u + v > 3)
}

fn estimates(g: &Grid) -> Vec<CellEstimate> {
    g.cells
        .iter()
        .map(|c| {
            let d = ((c.u as f64 - 12.0).powi(2) + (c.v as f64 - 8.0).powi(2)).sqrt();
            let p = (-d * d / 20.0).exp();
            CellEstimate {
                mean: 200.0 + 3000.0 * p,
                std: 50.0,
                p_tumor: p,
            }
        })
        .collect()
}

#[test]
fn estimate_plots_decode_and_show_data() {
    let dir = tempfile::tempdir().unwrap();
    let g = grid(25, 18);
    let est = estimates(&g);
    let palpated = [
        (12 + 8 * 25, true),
        (13 + 8 * 25, true),
        (2 + 15 * 25, false),
        (20, false),
    ];
    for (what, name) in [
        (EstimateField::Mean, "mean.png"),
        (EstimateField::PTumor, "p.png"),
    ] {
        let path = dir.path().join(name);
        plot_estimate(&path, &g, &est, &palpated, what).unwrap();
        let (w, h, px) = decode(&path);
        assert_eq!((w, h), (1000, 800));
        assert_not_blank(&px, 100);
        // The hit marker colour is present.
        assert!(px.contains(&[230, 30, 30]), "no hit marker");
        // The colour bar's two ends are present.
        for end in [viridis(0.005), viridis(0.995)] {
            assert!(
                px.contains(&[end.0, end.1, end.2]),
                "colour bar end {end:?}"
            );
        }
    }
}

#[test]
fn estimate_plot_rejects_mismatched_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.png");
    let g = grid(5, 4);
    let est = estimates(&g);
    let e = plot_estimate(&path, &g, &est[..5], &[], EstimateField::Mean).unwrap_err();
    assert!(matches!(e, PlotError::Input(_)), "{e}");
    let e = plot_estimate(&path, &g, &est, &[(20, true)], EstimateField::Mean).unwrap_err();
    assert!(e.to_string().contains("cell 20"), "{e}");
    let mut bad = g.clone();
    bad.info.dx = 0.0;
    assert!(plot_estimate(&path, &bad, &est, &[], EstimateField::PTumor).is_err());
    assert!(!path.exists());
}

/// A 10 mm hemisphere as a ring mesh.
fn cap(r: f64, lift: f64) -> Mesh {
    seebelow_geometry::synth::spherical_cap(r, std::f64::consts::FRAC_PI_2, 8, 32, |p| {
        Vec3::new(0.5 + p.x, p.y, p.z + lift)
    })
}

#[test]
fn waypoint_plots_decode_with_and_without_surfaces() {
    let dir = tempfile::tempdir().unwrap();
    let waypoints: Vec<Vec3> = (0..120)
        .map(|i| {
            let t = i as f64 * 0.15;
            let rho = 0.002 + 0.0001 * i as f64;
            let z = (0.015f64.powi(2) - rho * rho).sqrt();
            Vec3::new(0.5 + rho * t.cos(), rho * t.sin(), z)
        })
        .collect();
    let truth = cap(0.01, 0.0);
    let rec = cap(0.0105, 0.0005);
    let path = dir.path().join("wp.png");
    plot_waypoints(&path, &waypoints, Some(&truth), Some(&rec)).unwrap();
    let (w, h, px) = decode(&path);
    assert_eq!((w, h), (1800, 680));
    assert_not_blank(&px, 50);
    assert!(px.contains(&[220, 40, 30]), "no waypoint colour");
    assert!(px.contains(&[150, 150, 150]), "no ground-truth colour");

    let path = dir.path().join("wp_only.png");
    plot_waypoints(&path, &waypoints, None, None).unwrap();
    let (_, _, px) = decode(&path);
    assert_not_blank(&px, 20);
    // A vertex-only reconstruction is drawn as its vertices.
    let path = dir.path().join("wp_vertices.png");
    let points = Mesh {
        vertices: waypoints.clone(),
        triangles: vec![],
    };
    plot_waypoints(&path, &[], None, Some(&points)).unwrap();
    assert_not_blank(&decode(&path).2, 20);
}

#[test]
fn waypoint_plot_rejects_bad_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.png");
    assert!(matches!(
        plot_waypoints(&path, &[], None, None),
        Err(PlotError::Input(_))
    ));
    let nan = [Vec3::new(f64::NAN, 0.0, 0.0)];
    assert!(plot_waypoints(&path, &nan, None, None).is_err());
    let broken = Mesh {
        vertices: vec![Vec3::ZERO],
        triangles: vec![[0, 1, 2]],
    };
    let e = plot_waypoints(&path, &[Vec3::ZERO], Some(&broken), None).unwrap_err();
    assert!(e.to_string().contains("ground truth"), "{e}");
}

#[test]
fn sweep_plot_decodes_and_validates() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sweep.png");
    let variants = vec![
        ("random".to_string(), vec![0.61, 0.55, 0.7, 0.64, 0.58]),
        ("bo-ei".to_string(), vec![0.81, 0.85, 0.78, 0.9, 0.83]),
        ("lse".to_string(), vec![0.88]),
        ("coverage".to_string(), vec![]),
    ];
    plot_sweep(&path, &variants).unwrap();
    let (w, h, px) = decode(&path);
    assert_eq!((w, h), (260 + 190 * 4, 650));
    assert_not_blank(&px, 30);
    assert!(px.contains(&[200, 40, 30]), "no mean marker");

    assert!(matches!(plot_sweep(&path, &[]), Err(PlotError::Input(_))));
    let e = plot_sweep(&path, &[("x".into(), vec![0.5, 1.2])]).unwrap_err();
    assert!(e.to_string().contains("1.2"), "{e}");
    assert!(plot_sweep(&path, &[("x".into(), vec![f64::NAN])]).is_err());
}

#[test]
fn mean_and_sample_std_match_closed_forms() {
    assert_eq!(mean_std(&[]), None);
    assert_eq!(mean_std(&[0.4]), Some((0.4, 0.0)));
    // Values 1..=5: mean 3, sample variance 2.5.
    let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    assert!((m - 3.0).abs() < 1e-15 && (s - 2.5f64.sqrt()).abs() < 1e-15);
}

#[test]
fn viridis_ends_and_clamps() {
    assert_eq!(viridis(0.0), viridis(-3.0));
    assert_eq!(viridis(1.0), viridis(7.0));
    let (a, b) = (viridis(0.0), viridis(1.0));
    assert_eq!((a.0, a.1, a.2), (68, 1, 84));
    assert_eq!((b.0, b.1, b.2), (253, 231, 37));
}
