//! The located reconstruction on the simulator: the hits' contacts moved from the tip centre
//! down to the rigid surface, scored against the hemisphere's analytic geometry, and the
//! tissue calibration on the flat reference phantoms against the simulator's strain limit and
//! skin.

use std::collections::HashSet;

use seebelow_geometry::io::{read_mesh_ply, read_point_cloud_ply};
use seebelow_integration::*;
use seebelow_runtime::experiment::RunOptions;
use seebelow_runtime::locate::LocationRecord;
use seebelow_runtime::records::{self, TrialRecord};

/// The default hemisphere: radius 10 mm on the muscle, whose top lies 4 + 15 mm below the
/// skin's top at base (0.5, 0, 0).
const CENTRE: [f64; 3] = [0.5, 0.0, -0.019];
const RADIUS: f64 = 0.010;

fn radial(p: &seebelow_sdk::Vec3) -> f64 {
    ((p.x - CENTRE[0]).powi(2) + (p.y - CENTRE[1]).powi(2)).sqrt()
}

fn from_centre(p: &seebelow_sdk::Vec3) -> f64 {
    (radial(p).powi(2) + (p.z - CENTRE[2]).powi(2)).sqrt()
}

#[test]
fn located_hemisphere_sits_on_the_tumor_not_above_it() {
    let dir = tempfile::tempdir().unwrap();
    let set = ["experiment.palpations=20", "recorder.plots=false"];
    run_into("configs/sim-hemisphere.toml", &set, dir.path()).unwrap();
    let trial = dir.path().join("trial-000");
    let trial = if trial.is_dir() {
        trial
    } else {
        dir.path().to_path_buf()
    };
    assert_parseable(&trial);
    let summary: TrialRecord = records::read_trial(&trial).unwrap();
    // bo-ei reports the GP behind its final estimate: ℓ inside the default bounds [1, 30] mm,
    // every palpation in the model, every value finite.
    let model = &summary.sampler_model;
    assert!(model.values().all(|v| v.is_finite()), "{model:?}");
    let l = model.get("gp.length_scale_m").copied();
    assert!(l.is_some_and(|l| (0.001..=0.03).contains(&l)), "{model:?}");
    assert_eq!(model.get("gp.observations"), Some(&20.0), "{model:?}");
    let located = summary.evaluation.expect("located scores");
    let tip = summary.evaluation_tip.expect("tip-centre scores");
    eprintln!("located {:?}\ntip {:?}", located.world, tip.world);
    // The tip centres ride ≈ 5 mm above the tumor: almost nothing within 3 mm of it.
    assert!(tip.world.fscore < 0.3, "{:?}", tip.world);
    assert!(located.world.fscore > 0.6, "{:?}", located.world);
    assert!(located.world.fscore > tip.world.fscore + 0.4);
    // Rim-following traces go round the tumor and the rim cut drops what lies past it: both
    // precision and recall of the located surface reach 0.95 (without following the rim,
    // 0.83 recall here; without the cut, 0.92 precision at 30 palpations).
    assert!(located.world.precision > 0.95, "{:?}", located.world);
    assert!(located.world.recall > 0.95, "{:?}", located.world);
    assert!(located.world.centroid_error_m < tip.world.centroid_error_m);
    // The skin over the fat (the calibrated cover) puts the lap's lightly pressed contacts on
    // the tumor, not below it: the located surface's centroid within 0.6 mm of the analytic
    // cap's (measured 0.19 mm here; 1.26 mm with one layer, `cover_thickness_m = 0`).
    assert!(
        located.world.centroid_error_m < 6e-4,
        "centroid {:?}",
        located.world
    );

    let location: LocationRecord = records::read_json(&trial.join("location.json")).unwrap();
    let b = location.half_force_n.expect("a half force");
    assert!(b > 0.1 && b < 10.0, "{b}");
    assert_eq!(
        location.located,
        location.contacts
            - location.low_force
            - location.off_skin
            - location.past_rim
            - location.healthy_contacts
            - location.unfitted
    );
    // Under 15 mm of fat healthy tissue never passes the tumor test: no hit is told apart. The
    // misses' columns (29 mm of skin, fat and muscle, inverted as skin over fat: 25 mm) lie
    // deeper than the tumor's base (19 mm).
    assert_eq!(location.healthy, 0);
    assert!(
        location.healthy_depth_m.is_some_and(|d| d > 0.02),
        "{location:?}"
    );
    assert_eq!(
        location.past_rim,
        location.hits.iter().map(|h| h.past_rim).sum::<usize>()
    );

    // Every located point lies on the rigid surface under its contact: near the apex (tip
    // within 3 mm of the axis) within 1 mm of the analytic sphere, and every one below the
    // skin and above the rigid base plate.
    let points = read_point_cloud_ply(trial.join("reconstruction_points.ply"))
        .unwrap()
        .points;
    assert_eq!(points.len(), location.located);
    let apex: Vec<f64> = points
        .iter()
        .filter(|p| radial(p) < 0.003)
        .map(|p| from_centre(p) - RADIUS)
        .collect();
    assert!(apex.len() > 10, "{} apex points", apex.len());
    for e in &apex {
        assert!(
            e.abs() < 0.001,
            "apex point {:.2} mm off the sphere",
            e * 1e3
        );
    }
    for p in &points {
        assert!(p.z < -0.004 && p.z > -0.029, "{p:?}");
    }
    // Past the rim (the wall's felt slope collapsing over deep tissue) is left out: almost
    // every point lies within the 3 mm radius of the analytic cap (its rim circle for points
    // below the muscle's top). Without the cut, 7-14 % of the points lie farther.
    let off_cap = |p: &seebelow_sdk::Vec3| match p.z < CENTRE[2] {
        true => (radial(p) - RADIUS).hypot(p.z - CENTRE[2]),
        false => (from_centre(p) - RADIUS).abs(),
    };
    let far = points.iter().filter(|p| off_cap(p) > 0.003).count();
    assert!(location.past_rim > 0, "nothing cut");
    assert!(
        far * 20 < points.len(),
        "{far} of {} points farther than 3 mm from the cap",
        points.len()
    );

    // The located mesh is one height field over the grid plane: every face up (+z), no
    // directed edge twice (consistently wound), no edge in more than two faces.
    let mesh = read_mesh_ply(trial.join("reconstruction.ply")).unwrap();
    assert!(
        mesh.triangles.len() > 50,
        "{} triangles",
        mesh.triangles.len()
    );
    let v = |i: u32| mesh.vertices[i as usize].na();
    let mut directed = HashSet::new();
    let mut undirected = std::collections::HashMap::new();
    let mut inverted = 0;
    for t in &mesh.triangles {
        let n = (v(t[1]) - v(t[0])).cross(&(v(t[2]) - v(t[0])));
        inverted += usize::from(n.z <= 0.0);
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            assert!(
                directed.insert((a, b)),
                "edge {a}->{b} used twice the same way"
            );
            *undirected.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    assert_eq!(inverted, 0, "inverted faces");
    assert!(undirected.values().all(|&c| c <= 2));
}

#[test]
fn under_thin_fat_the_healthy_hits_are_told_apart() {
    // Under 10 mm of fat healthy tissue (24 mm to the base plate) reaches f_thres before the
    // paper's fixed d_thres: every cell is a hit. The locator tells the healthy ones apart
    // (never met a wall, as deep as the trial's deepest column) and leaves them out.
    let dir = tempfile::tempdir().unwrap();
    let mut set = vec![
        "experiment.palpations=20",
        "recorder.plots=false",
        "world.layers.fat=0.010",
    ];
    run_into("configs/sim-crescent.toml", &set, &dir.path().join("cut")).unwrap();
    set.push("location.healthy_margin_m=0");
    run_into("configs/sim-crescent.toml", &set, &dir.path().join("kept")).unwrap();
    let trial = |name: &str| -> (TrialRecord, LocationRecord) {
        let d = dir.path().join(name);
        let d = match d.join("trial-000").is_dir() {
            true => d.join("trial-000"),
            false => d,
        };
        let summary = records::read_trial(&d).unwrap();
        (
            summary,
            records::read_json(&d.join("location.json")).unwrap(),
        )
    };
    let (cut, location) = trial("cut");
    let (kept, _) = trial("kept");
    assert!(
        location.healthy >= 5,
        "{} healthy of {}",
        location.healthy,
        location.hits.len()
    );
    // Each one lies outside the crescent (outer circle r 10 mm at the bench's centre, minus
    // the cut circle r 8 mm 8 mm along +x; docs/simulator.md), read from the grid.
    let grid = std::fs::read_to_string(dir.path().join("cut").join("trial-000").join("grid.csv"))
        .or_else(|_| std::fs::read_to_string(dir.path().join("cut").join("grid.csv")))
        .unwrap();
    let cells: std::collections::HashMap<(u32, u32), (f64, f64)> = grid
        .lines()
        .skip(1)
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let (x, y): (f64, f64) = (v[4].parse().ok()?, v[5].parse().ok()?);
            Some(((v[1].parse().ok()?, v[2].parse().ok()?), (x - 0.5, y)))
        })
        .collect();
    for h in location.hits.iter().filter(|h| h.healthy) {
        let (x, y) = cells[&(h.u, h.v)];
        let outside = x.hypot(y) > 0.010 || (x - 0.008).hypot(y) < 0.008;
        assert!(outside, "healthy hit at ({x}, {y}) m lies on the crescent");
    }
    let (c, k) = (
        cut.evaluation.unwrap().world,
        kept.evaluation.unwrap().world,
    );
    eprintln!("cut {c:?}\nkept {k:?}");
    // Measured: precision 0.84 with the cut, 0.13 without.
    assert!(
        c.precision > 0.7 && c.precision > k.precision + 0.4,
        "{c:?} vs {k:?}"
    );
}

#[test]
fn tissue_calibration_recovers_the_strain_limit_and_the_skin() {
    // The simulator's layers densify at strain 0.9 (`strain_limit`) and its skin is 4 mm
    // thick with k = E·π·r² = 40 kPa·π·(5 mm)² = 3.14 N over fat of 1.18 N (15 kPa), so
    // B = 0.9·k: a half-force ratio of 40/15 (docs/simulator.md). The reference phantoms'
    // inclusions lie 12 mm and 16 mm below the skin.
    let dir = tempfile::tempdir().unwrap();
    let reference = |config: &str, depth: f64| seebelow_runtime::calibrate::Reference {
        experiment: load(config, &["experiment.palpations=5", "recorder.plots=false"]).unwrap(),
        inclusion_depth_m: depth,
    };
    let opts = RunOptions {
        out_dir: dir.path().to_path_buf(),
        plugin_dirs: vec![artifacts()],
        ..Default::default()
    };
    let shallow = reference("configs/calibrate-tissue-sim.toml", 0.012);
    let deep = reference("configs/calibrate-tissue-sim-deep.toml", 0.016);
    let calibrate = seebelow_runtime::calibrate::calibrate_tissue;
    // One depth: ε_m alone, under one layer.
    let one = calibrate(std::slice::from_ref(&shallow), &opts).unwrap();
    eprintln!("{one:?}");
    assert_eq!(one.probes, 5);
    assert!(one.layers.is_none());
    assert!((one.compressible_fraction - 0.9).abs() < 0.02, "{one:?}");
    assert!(one.toml_snippet("x").contains("compressible_fraction = 0."));
    // Two depths: the skin over the fat as well.
    let two = calibrate(&[shallow.clone(), deep], &opts).unwrap();
    eprintln!("{two:?}");
    let layers = two.layers.unwrap();
    assert!((two.compressible_fraction - 0.9).abs() < 0.02, "{two:?}");
    assert!(
        (layers.cover_thickness_m - 0.004).abs() < 4e-4,
        "{layers:?}"
    );
    let ratio = layers.cover_half_force_n / layers.bulk_half_force_n;
    assert!((ratio - 40.0 / 15.0).abs() < 0.3, "{layers:?}");
    assert!(
        (layers.bulk_half_force_n - 0.9 * 1.178).abs() < 0.1,
        "{layers:?}"
    );
    assert!(dir.path().join("1-calibrate-tissue-sim-deep").is_dir());
    let snippet = two.toml_snippet("x");
    assert!(
        snippet.contains("cover_thickness_m = 0.00") && snippet.contains("cover_half_force_ratio")
    );
    // A wrong depth is refused, not turned into a fraction above 1; so are two depths that
    // are one.
    let wrong = seebelow_runtime::calibrate::Reference {
        inclusion_depth_m: 0.005,
        ..shallow.clone()
    };
    assert!(calibrate(&[wrong], &opts).is_err());
    let same = seebelow_runtime::calibrate::Reference {
        inclusion_depth_m: 0.0125,
        ..shallow.clone()
    };
    assert!(calibrate(&[shallow, same], &opts).is_err());
}

#[test]
fn four_reference_depths_give_a_law_free_map_and_healthy_tissue_gives_d_thres() {
    // Plates 8, 12 and 16 mm below the skin and healthy tissue (the base 29 mm below): the map
    // puts each plate's own curves at its depth, its held-out error is that of a depth between
    // two others, and d_thres is 0.9 × healthy tissue's displacement to 5 N (16.7–17.3 mm on
    // the column simulator, docs/control.md).
    let dir = tempfile::tempdir().unwrap();
    let reference = |config: &str, depth: f64| seebelow_runtime::calibrate::Reference {
        experiment: load(config, &["experiment.palpations=4", "recorder.plots=false"]).unwrap(),
        inclusion_depth_m: depth,
    };
    let opts = RunOptions {
        out_dir: dir.path().to_path_buf(),
        plugin_dirs: vec![artifacts()],
        ..Default::default()
    };
    let refs = [
        reference("configs/calibrate-tissue-sim-shallow.toml", 0.008),
        reference("configs/calibrate-tissue-sim.toml", 0.012),
        reference("configs/calibrate-tissue-sim-deep.toml", 0.016),
        reference("configs/calibrate-tissue-sim-healthy.toml", 0.029),
    ];
    let cal = seebelow_runtime::calibrate::calibrate_tissue(&refs, &opts).unwrap();
    let map = &cal.map.as_ref().expect("a map from four depths").map;
    eprintln!("{:?}", cal.map);
    assert_eq!(map.depths_m, vec![0.008, 0.012, 0.016, 0.029]);
    assert!(map.forces_n[0] == 1.0 && map.forces_n.last().is_some_and(|f| *f >= 4.75));
    assert!(
        map.held_out_rms_m > 0.0 && map.held_out_rms_m < 2e-3,
        "{map:?}"
    );
    for (j, &d) in map.depths_m.iter().enumerate() {
        let inv = map
            .invert(map.indentations_m[j][8], map.forces_n[8])
            .unwrap();
        assert!((inv.column_m - d).abs() < 1e-6, "{d}: {inv:?}");
    }
    let (healthy, n) = cal.healthy_displacement_m.unwrap();
    assert_eq!(n, 4);
    assert!((0.0165..0.0175).contains(&healthy), "{healthy}");
    let t = cal.depth_threshold_m().unwrap();
    assert!((t - 0.9 * healthy).abs() < 1e-12);
    let snippet = cal.toml_snippet("x");
    assert!(snippet.contains("method = \"map\"") && snippet.contains("[location.map]"));
    assert!(snippet.contains("[strategy.probe]\ndepth_threshold_m = 0.01"));
    // The snippet is a config: it parses back, and the map in it is the map.
    let table: toml::Table = toml::from_str(&snippet).unwrap();
    let back: seebelow_runtime::config::LocationSection =
        table["location"].clone().try_into().unwrap();
    assert_eq!(back.map.as_ref(), Some(map));
}

#[test]
fn the_shape_benches_check_and_the_peanut_is_a_closed_non_convex_mesh() {
    for config in [
        "configs/sim-ellipsoid.toml",
        "configs/sim-blob.toml",
        "configs/sim-peanut.toml",
    ] {
        let out = cli(&["check", config]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{config}: {stderr}");
    }
    // The peanut's plan outline is not convex. It is symmetric under x → −x, so were it
    // convex, the chord between any rim point (x, y) and its mirror (−x, y) would lie inside
    // and its half-width at x = 0 would be at least every rim point's |y|. Read the rim (the
    // vertices at z = 0) from the file: its waist at x = 0 is narrower.
    let text = read(&root().join("configs/meshes"), "peanut.ply");
    let body = text.split("end_header\n").nth(1).unwrap();
    let rim: Vec<(f64, f64)> = body
        .lines()
        .filter_map(|l| {
            let v: Vec<f64> = l.split(' ').filter_map(|x| x.parse().ok()).collect();
            (v.len() == 3 && v[2] == 0.0).then(|| (v[0], v[1]))
        })
        .collect();
    assert!(rim.len() >= 64, "{} rim vertices", rim.len());
    let waist = rim
        .iter()
        .filter(|p| p.0.abs() < 0.5)
        .map(|p| p.1.abs())
        .fold(f64::INFINITY, f64::min);
    let hull_half_width = rim.iter().map(|p| p.1.abs()).fold(0.0, f64::max);
    assert!(
        waist < 0.95 * hull_half_width,
        "waist {waist} mm, hull {hull_half_width} mm"
    );
}
