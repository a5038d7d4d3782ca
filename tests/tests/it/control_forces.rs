//! Force bounds over many simulated palpations: with randomised cells (the `random` sampler)
//! and seeds (20 trials), contour following (which probes every cell first) never lets the
//! measured force pass the hard limit and never commands more than f_adm.
//!
//! What is asserted, from the run directory:
//! * `safety.jsonl` holds no `force-limit` event: the safety stage checks the norm of every valid
//!   compensated force sample against `hard_force_limit_n` (15 N) every tick and records it if
//!   it is exceeded; no `robot-fault` (the arm's own 30 N limit) and no retract either;
//! * no `force-clamped` event: every wrench the strategy commanded had a norm ≤
//!   `max_command_force_n`, set to the contour law's f_adm = 9 N;
//! * `palpations.csv`'s largest f_z per palpation is below the hard limit too.

use crate::control_common as common;

use common::*;
use seebelow_integration::*;

fn palpate_many(trials: u32, per_trial: u32) {
    let out = tempfile::tempdir().unwrap();
    let t = format!("experiment.trials={trials}");
    let n = format!("experiment.palpations={per_trial}");
    run_into(
        "tests/configs/control-hemisphere.toml",
        &[&t, &n, "experiment.seed=2024"],
        out.path(),
    )
    .unwrap();
    let (mut palps, mut hits, mut traces, mut governed) = (0, 0, 0, 0);
    let mut worst: f64 = 0.0;
    for dir in trial_dirs(out.path()) {
        let rows = palpations(&dir);
        assert_eq!(rows.len(), per_trial as usize);
        let wps = waypoints(&dir);
        for r in &rows {
            palps += 1;
            hits += r.hit as u32;
            traces += wps.contains_key(&r.palpation) as u32;
            assert!(!r.aborted, "{r:?}");
            assert!(r.max_force < 15.0, "{r:?}");
            worst = worst.max(r.max_force);
        }
        for e in safety(&dir) {
            let cause = e["cause"].as_str().unwrap();
            match cause {
                "speed-limited" => governed += 1,
                _ => panic!("unexpected intervention in {}: {e}", dir.display()),
            }
        }
    }
    eprintln!(
        "{palps} palpations, {hits} hits, {traces} traces, largest f_z {worst:.2} N, {governed} press-speed interventions"
    );
    assert_eq!(palps, trials * per_trial);
    // the random cells cover the tumor (≈ 12.5 % of the ROI) in some palpations
    assert!(hits > 0 && traces == hits);
}

#[test]
fn a_thousand_palpations_stay_within_the_force_limits() {
    palpate_many(20, 50);
}
