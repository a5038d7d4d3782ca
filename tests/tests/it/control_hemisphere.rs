//! Measured behaviour of the `discrete` and `contour-following` strategies on the simulated
//! bench, run through the real runtime and plugin libraries (tests/configs/control-*.toml).
//!
//! True geometry: the default hemisphere (radius 10 mm) centred on the base origin, its base on
//! the muscle top at z = −19 mm (see `control_common.rs`).

use crate::control_common as common;

use common::*;
use seebelow_integration::*;

/// Probes every cell whose centre lies on the tumor (r < 10 mm) and every cell 5–7.5 mm
/// outside its rim (15 ≤ r < 17.5 mm, the hardest misses), over `seeds` seeds; returns
/// (correct, total) and the misclassified cells.
fn classify(seeds: u32, extra: &[&str]) -> (usize, usize, Vec<String>) {
    let on = cells_between(0.0, R);
    let off = cells_between(R + 0.005, R + 0.0075);
    let mut cells = on.clone();
    cells.extend(&off);
    let out = tempfile::tempdir().unwrap();
    let list = cell_list(&cells);
    let trials = format!("experiment.trials={seeds}");
    let n = format!("experiment.palpations={}", cells.len());
    let mut set = vec![
        "sampler.plugin=mock-sampler",
        list.as_str(),
        trials.as_str(),
        n.as_str(),
    ];
    set.extend_from_slice(extra);
    run_into("tests/configs/control-discrete.toml", &set, out.path()).unwrap();
    let (mut correct, mut total, mut wrong) = (0, 0, Vec::new());
    let dirs = trial_dirs(out.path());
    assert_eq!(dirs.len(), seeds as usize);
    for dir in dirs {
        let grid = grid_points(&dir);
        let rows = palpations(&dir);
        assert_eq!(rows.len(), cells.len());
        for row in rows {
            let r = radial(&grid[&row.cell]);
            let expect = r < R;
            assert!(!(R..R + 0.005 - 1e-9).contains(&r));
            assert!(!row.aborted, "palpation {} was aborted", row.palpation);
            total += 1;
            if row.hit == expect {
                correct += 1;
            } else {
                wrong.push(format!(
                    "r = {:.1} mm: hit {} d_z {:.2} mm f {:.2} N",
                    r * 1e3,
                    row.hit,
                    row.displacement * 1e3,
                    row.max_force
                ));
            }
        }
    }
    (correct, total, wrong)
}

#[test]
fn discrete_probing_flags_cells_on_the_tumor_and_clears_cells_beyond_its_rim() {
    let (correct, total, wrong) = classify(10, &[]);
    let rate = correct as f64 / total as f64;
    eprintln!("classification: {correct}/{total} = {rate:.4}; wrong: {wrong:?}");
    assert!(total >= 10 * 80, "{total}");
    assert!(rate >= 0.95, "{correct}/{total} correct: {wrong:?}");
}

#[test]
fn discrete_probing_reports_stiffness_contact_and_depth_consistently() {
    let cells = [220u32, 0, 226];
    let out = tempfile::tempdir().unwrap();
    let list = cell_list(&cells);
    run_into(
        "tests/configs/control-discrete.toml",
        &[
            "sampler.plugin=mock-sampler",
            &list,
            "experiment.palpations=3",
        ],
        out.path(),
    )
    .unwrap();
    let rows = palpations(out.path());
    assert_eq!(rows.len(), 3);
    // no waypoints from discrete probing
    assert!(waypoints(out.path()).is_empty());
    for row in &rows {
        // k = f_z / d_z at the stop, where f_z just reached f_thres = 5 N
        let f_stop = row.stiffness * row.displacement;
        assert!((5.0..5.3).contains(&f_stop), "{row:?}");
        assert!(row.max_force >= f_stop - 1e-9);
        // d_z is the travel from contact to the deepest point along the (vertical) tool axis
        let travel = row.contact[2] - row.deepest[2];
        assert!((travel - row.displacement).abs() < 2e-4, "{row:?}");
        // contact is found by force, below the tip's first touch of the skin (z = a = 2.5 mm)
        assert!(row.contact[2] < 0.0025 && row.contact[2] > 0.0, "{row:?}");
    }
    // apex: 5 N after ≈ 6.5 mm from the skin (docs/simulator.md) minus the contact threshold's
    // ≈ 0.5 mm; healthy tissue (corner, r = 35 mm): 17.7 mm minus ≈ 1 mm
    assert!(
        rows[0].hit && (0.0055..0.0068).contains(&rows[0].displacement),
        "{:?}",
        rows[0]
    );
    assert!(
        !rows[1].hit && (0.0160..0.0177).contains(&rows[1].displacement),
        "{:?}",
        rows[1]
    );
    // 15 mm off-centre along x: healthy
    assert!(!rows[2].hit, "{:?}", rows[2]);
    assert!(rows[0].stiffness > 2.0 * rows[1].stiffness);
}

#[test]
fn contour_following_ends_at_the_tumor_muscle_boundary_and_traces_the_surface() {
    // Every cell whose centre lies within 8 mm of the tumor's axis, over 3 seeds.
    let cells = cells_between(0.0, 0.008);
    let out = tempfile::tempdir().unwrap();
    let list = cell_list(&cells);
    let n = format!("experiment.palpations={}", cells.len());
    run_into(
        "tests/configs/control-hemisphere.toml",
        &[
            "sampler.plugin=mock-sampler",
            &list,
            &n,
            "experiment.trials=3",
            // The paper's end of the trace, d_z > d_thres and f_z < f_thres: not the rim test,
            // and no following of the rim after it.
            "strategy.contour.rim_aware=false",
            "strategy.contour.follow_rim_s=0",
        ],
        out.path(),
    )
    .unwrap();
    let (mut traces, mut at_boundary, mut points, mut on_surface) = (0, 0, 0, 0);
    let mut worst_end: f64 = 0.0;
    let mut devs = Vec::new();
    for dir in trial_dirs(out.path()) {
        let rows = palpations(&dir);
        let wps = waypoints(&dir);
        for row in rows {
            assert!(row.hit, "a cell over the tumor was missed: {row:?}");
            let trace = &wps[&row.palpation];
            assert!(trace.len() >= 3, "{row:?}");
            traces += 1;
            // The trace ends at the tumor–muscle boundary when the tip, one offset away from
            // the tumor, is within 3 mm of the rim: |dist(end, rim) − offset| ≤ 3 mm.
            let end = trace[trace.len() - 1];
            let e = (rim_distance(&end) - OFFSET).abs();
            worst_end = worst_end.max(e);
            if e <= 0.003 {
                at_boundary += 1;
            }
            for p in trace {
                let dev = dome_distance(p) - OFFSET;
                devs.push(dev);
                points += 1;
                if dev.abs() <= 0.003 {
                    on_surface += 1;
                }
            }
        }
    }
    let mean = devs.iter().sum::<f64>() / devs.len() as f64;
    eprintln!(
        "traces {traces}, at boundary {at_boundary}, worst end {:.2} mm; waypoints {points}, within 3 mm {on_surface}, mean deviation {:.2} mm",
        worst_end * 1e3,
        mean * 1e3
    );
    assert!(traces >= 3 * 30);
    assert!(
        at_boundary as f64 >= 0.9 * traces as f64,
        "{at_boundary}/{traces}"
    );
    assert!(
        on_surface as f64 >= 0.95 * points as f64,
        "{on_surface}/{points}"
    );
}
