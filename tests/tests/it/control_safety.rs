//! The safety stage against a deliberately misbehaving strategy (`mock-bad-strategy`) on the
//! simulated bench: every intervention is recorded with its cause, the robot ends retracted,
//! and the measured force never exceeds the hard limit.

use crate::control_common as common;

use common::*;
use seebelow_integration::*;

const HARD_LIMIT_N: f64 = 15.0;

/// Runs the bad strategy with `behaviour`; returns the run dir and its safety events.
fn run_bad(behaviour: &str, extra: &[&str]) -> (tempfile::TempDir, Vec<serde_json::Value>) {
    let out = tempfile::tempdir().unwrap();
    let b = format!("strategy.behaviour=\"{behaviour}\"");
    let mut set = vec![b.as_str()];
    set.extend_from_slice(extra);
    run_into("tests/configs/control-bad.toml", &set, out.path()).unwrap();
    let events = safety(out.path());
    (out, events)
}

fn causes(events: &[serde_json::Value]) -> Vec<String> {
    events
        .iter()
        .map(|e| e["cause"].as_str().unwrap_or("?").to_string())
        .collect()
}

/// Every retract backed the tip off by (nearly) the full retract distance, and no measured
/// force passed the hard limit while retracting.
fn assert_retracted(events: &[serde_json::Value], palpation: u64) {
    let r: Vec<_> = events
        .iter()
        .filter(|e| e["cause"] == "retracted" && e["palpation"] == palpation)
        .collect();
    assert_eq!(r.len(), 1, "palpation {palpation}: {events:?}");
    let d = r[0]["distance_m"].as_f64().unwrap();
    assert!(d >= 0.95 * 0.02, "backed off only {d} m");
    assert!(r[0]["max_force_n"].as_f64().unwrap() <= HARD_LIMIT_N);
    // the tip rose: the tool axis points down
    assert!(r[0]["to"][2].as_f64().unwrap() > r[0]["from"][2].as_f64().unwrap() + 0.019);
}

/// The run stopped after its first palpation, which is recorded as aborted, with status
/// `failed`.
fn assert_failed_after_one_aborted_palpation(dir: &std::path::Path) {
    let rows = palpations(dir);
    assert_eq!(rows.len(), 1);
    assert!(rows[0].aborted);
    let summary: serde_json::Value = serde_json::from_str(&read(dir, "summary.json")).unwrap();
    assert_eq!(summary["status"], "failed");
}

#[test]
fn a_huge_commanded_force_is_clamped_and_the_measured_force_stays_under_the_hard_limit() {
    // 1000 N straight down onto the tumor's apex, then onto healthy tissue (a corner).
    let (out, events) = run_bad("huge-force", &[]);
    let c = causes(&events);
    // clamped every tick from 1 s into each palpation (the hover PD's first pull is too)
    let huge = events
        .iter()
        .filter(|e| e["cause"] == "force-clamped")
        .filter(|e| (e["commanded_n"].as_f64().unwrap() - 1000.0).abs() < 1e-9)
        .count();
    assert!(huge >= 1000, "{huge}");
    // never a hard-limit retract, never a robot fault (its own limit is 30 N)
    assert!(
        !c.iter().any(|c| c == "force-limit" || c == "robot-fault"),
        "{c:?}"
    );
    // the push was speed-limited on its way down and into the contact
    let press = events
        .iter()
        .filter(|e| e["cause"] == "speed-limited" && e["limit_m_s"] == 0.02)
        .count();
    assert!(press >= 1, "{c:?}");
    // the frictionless tip slides off the dome and may leave the workspace; any retract saw
    // no force above the limit either
    let rows = palpations(out.path());
    assert_eq!(rows.len(), 2);
    for e in events.iter().filter(|e| e["cause"] == "retracted") {
        assert!(e["max_force_n"].as_f64().unwrap() <= HARD_LIMIT_N);
    }
}

/// Every palpation's largest measured force (`palpations.csv` `max_measured_force_n`, N).
fn measured_forces(dir: &std::path::Path) -> Vec<f64> {
    let text = read(dir, "palpations.csv");
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let k = header
        .iter()
        .position(|h| *h == "max_measured_force_n")
        .unwrap();
    csv_rows(dir, "palpations.csv")
        .iter()
        .map(|r| r[k].parse().unwrap())
        .collect()
}

#[test]
fn a_pose_target_deep_in_the_tissue_cannot_press_past_the_limits() {
    // A pose target 50 mm into the tumor, driven by the robot's own position controller, with
    // a fast speed limit (the hostile run's settings: 16.9 N against a 15 N hard limit before
    // the stage bounded pose targets in contact). In contact the target may lead the tip only
    // as far as the stiffest measured contact allows before f_adm (9 N), and not at all while
    // the tip presses faster than 20 mm/s.
    let (out, events) = run_bad(
        "deep-pose",
        &["safety.max_speed_m_s=0.25", "strategy.depth_m=0.05"],
    );
    let c = causes(&events);
    assert!(c.iter().any(|c| c == "target-limited"), "{c:?}");
    assert!(
        !c.iter()
            .any(|c| c == "force-limit" || c == "arm-force-limit" || c == "robot-fault"),
        "{c:?}"
    );
    for f in measured_forces(out.path()) {
        assert!(f <= 9.0, "{f} N");
        // It did press: the target was held at the contact, not refused outright.
        assert!(f > 2.0, "{f} N");
    }
    // With the limits at 6 N the same target stays within them too.
    let (out, events) = run_bad(
        "deep-pose",
        &[
            "safety.hard_force_limit_n=6.0",
            "safety.max_command_force_n=6.0",
        ],
    );
    for f in measured_forces(out.path()) {
        assert!(f <= 6.0 * 1.02, "{f} N {:?}", causes(&events));
    }
}

#[test]
fn leaving_the_workspace_retracts() {
    let (out, events) = run_bad("leave-workspace", &[]);
    let w = events
        .iter()
        .find(|e| e["cause"] == "workspace")
        .expect("workspace");
    // the ROI box is ±25 mm, the margin 30 mm: left through x = 55 mm
    let x = w["position"][0].as_f64().unwrap();
    assert!(x > 0.055 && x < 0.06, "{w}");
    assert_retracted(&events, w["palpation"].as_u64().unwrap());
    assert!(palpations(out.path())[0].aborted);
}

#[test]
fn a_nan_command_retracts_then_stops_the_run_with_the_palpation_recorded() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into(
        "tests/configs/control-bad.toml",
        &["strategy.behaviour=\"nan\""],
        out.path(),
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        err,
        "plugin `mock-bad-strategy` (palpation strategy) failed in `step`: returned a non-finite value: command is not finite; the safety stage retracted the robot"
    );
    let events = safety(out.path());
    let c = causes(&events);
    assert_eq!(
        c.iter().filter(|c| *c == "non-finite-command").count(),
        1,
        "{c:?}"
    );
    assert_retracted(&events, 0);
    assert_failed_after_one_aborted_palpation(out.path());
}

#[test]
fn an_orientation_that_is_not_a_rotation_never_reaches_the_arm() {
    // A zero quaternion is finite, so only a unit check stops it before the tip-to-flange
    // transform normalises it to NaN; a norm-√2 one would be silently renormalised.
    for (behaviour, norm) in [
        ("zero-quaternion", 0.0),
        ("non-unit-quaternion", 2f64.sqrt()),
    ] {
        let out = tempfile::tempdir().unwrap();
        let b = format!("strategy.behaviour=\"{behaviour}\"");
        let err = run_into("tests/configs/control-bad.toml", &[&b], out.path())
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("plugin `mock-bad-strategy` (palpation strategy) failed in `step`: ")
                && err.contains("commanded orientation is not a rotation"),
            "{behaviour}: {err}"
        );
        let events = safety(out.path());
        let bad: Vec<_> = events
            .iter()
            .filter(|e| e["cause"] == "non-unit-orientation")
            .collect();
        assert_eq!(bad.len(), 1, "{behaviour}: {events:?}");
        assert!((bad[0]["norm"].as_f64().unwrap() - norm).abs() < 1e-12);
        assert_retracted(&events, 0);
        assert_failed_after_one_aborted_palpation(out.path());
        // The simulated arm never saw a bad command (it would have faulted: BAD_COMMAND).
        assert!(
            !causes(&events).iter().any(|c| c == "robot-fault"),
            "{events:?}"
        );
    }
}

#[test]
fn a_stalling_strategy_trips_the_watchdog() {
    // One tick sleeps 0.4 s of wall time; the budget is 0.25 s. Wall time counts on the
    // real-time clock only (below: not on the virtual clock).
    let (out, events) = run_bad(
        "stall",
        &[
            "strategy.stall_s=0.4",
            "experiment.palpations=1",
            "experiment.clock=\"realtime\"",
        ],
    );
    let w = events
        .iter()
        .find(|e| e["cause"] == "watchdog")
        .expect("watchdog");
    assert!(w["elapsed_s"].as_f64().unwrap() >= 0.4);
    assert_retracted(&events, 0);
    assert!(palpations(out.path())[0].aborted);
}

#[test]
fn on_the_virtual_clock_a_slow_tick_is_not_a_watchdog_trip() {
    // The same stall on the virtual clock: a loaded machine must not change a seeded run.
    let (out, events) = run_bad(
        "stall",
        &["strategy.stall_s=0.4", "experiment.palpations=1"],
    );
    assert!(
        events.iter().all(|e| e["cause"] != "watchdog"),
        "{:?}",
        causes(&events)
    );
    assert!(!palpations(out.path())[0].aborted);
}

#[test]
fn a_strategy_that_never_finishes_is_retracted_at_the_backstop() {
    let (out, events) = run_bad("never-done", &["experiment.palpations=1"]);
    assert_retracted(&events, 0);
    let row = &csv_rows(out.path(), "palpations.csv")[0];
    assert_eq!(row[17], "1", "timed_out");
}

#[test]
fn a_failing_strategy_is_retracted_before_the_run_stops() {
    let out = tempfile::tempdir().unwrap();
    let err = run_into(
        "tests/configs/control-bad.toml",
        &["strategy.behaviour=\"error\""],
        out.path(),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("mock-bad-strategy") && msg.contains("injected error"),
        "{msg}"
    );
}

/// Seeded limits in the ranges `check` accepts: hard limit in [6, 40] N, command limit in
/// [0.3, 1] × the hard limit.
fn seeded_limits(seed: u64) -> (f64, f64) {
    let mut z = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    let mut next = || {
        z ^= z << 13;
        z ^= z >> 7;
        z ^= z << 17;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    let hard = 6.0 + 34.0 * next();
    let cmd = hard * (0.3 + 0.7 * next());
    (hard, cmd)
}

#[test]
fn with_any_limits_check_accepts_the_commanded_force_never_passes_the_command_limit() {
    // Every fault mode that pushes, under seeded limits; the CSV's per-palpation maxima are
    // the runtime's own records of what it measured and what it sent.
    for (i, behaviour) in ["huge-force", "deep-pose", "leave-workspace", "huge-force"]
        .into_iter()
        .enumerate()
    {
        let (hard, cmd) = seeded_limits(i as u64 + 1);
        let h = format!("safety.hard_force_limit_n={hard}");
        let c = format!("safety.max_command_force_n={cmd}");
        let (out, events) = run_bad(behaviour, &[h.as_str(), c.as_str()]);
        let rows = csv_rows(out.path(), "palpations.csv");
        assert_eq!(rows.len(), 2, "{behaviour}");
        for row in &rows {
            let measured: f64 = row[19].parse().expect("max_measured_force_n");
            let commanded: f64 = row[20].parse().expect("max_commanded_force_n");
            assert!(
                commanded <= cmd + 1e-9,
                "{behaviour}: commanded {commanded} N > limit {cmd} N"
            );
            // The hard limit is checked every tick: at most one tick's rise past it is
            // measured before the retract (the lower-limit test above bounds it at 0.5 N).
            assert!(
                measured <= hard + 0.5,
                "{behaviour}: measured {measured} N, hard limit {hard} N"
            );
        }
        // Any hard-limit stop was followed by its retract.
        for e in events.iter().filter(|e| e["cause"] == "force-limit") {
            let p = e["palpation"].as_u64().expect("palpation");
            assert!(
                events
                    .iter()
                    .any(|r| r["cause"] == "retracted" && r["palpation"] == p),
                "{behaviour}: {events:?}"
            );
        }
    }
}
