//! The device model (ABI 3): command modes and clocks checked before anything moves, sensor
//! faults, the dry run (hover mode), impedance commands, scans from files, tick lateness and
//! the sensor calibration.

use std::path::Path;

use seebelow_integration::*;
use seebelow_runtime::experiment;

use crate::control_common::{palpations, safety};

/// A config file in `dir` that extends `base` (relative to the workspace) with `extra`.
fn variant(dir: &Path, base: &str, extra: &str) -> std::path::PathBuf {
    let file = dir.join("variant.toml");
    let text = format!("extends = {:?}\n{extra}", path(base).display().to_string());
    std::fs::write(&file, text).unwrap();
    file
}

fn check_file(file: &Path) -> String {
    let exp = seebelow_runtime::Experiment::load(file, &[]).unwrap();
    match experiment::check(&exp, &[artifacts()]) {
        Ok(_) => String::new(),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_mode_the_robot_lacks_is_a_located_error_at_check() {
    // The mock experiment with a robot that has no impedance mode and contour following asked
    // to send impedance commands.
    let dir = tempfile::tempdir().unwrap();
    let mock = std::fs::read_to_string(path("configs/mock.toml")).unwrap();
    let strategy = mock.find("[strategy]").unwrap();
    let text = format!(
        "{}[strategy]\nplugin = \"contour-following\"\ncommand_mode = \"impedance\"\n",
        mock[..strategy].replace(
            "plugin = \"mock-robot\"\n",
            "plugin = \"mock-robot\"\nmodes = [\"hold\", \"pose\", \"wrench\"]\n"
        )
    ) + &mock[strategy..]
        .split_once("[reconstructor]")
        .map(|(_, r)| format!("[reconstructor]{r}"))
        .unwrap();
    let file = dir.path().join("modes.toml");
    std::fs::write(&file, &text).unwrap();
    let line = text
        .lines()
        .position(|l| l.starts_with("command_mode"))
        .unwrap()
        + 1;
    let err = check_file(&file);
    assert!(
        err.starts_with(&format!(
            "{}:{line}:1: key `strategy.command_mode`: strategy `contour-following` commands {{impedance}}, which robot `mock-robot` does not accept (it accepts {{hold, wrench, pose}})",
            file.display()
        )),
        "{err}"
    );
    // The same strategy in wrench mode gets past the check of modes.
    std::fs::write(&file, text.replace("\"impedance\"", "\"wrench\"")).unwrap();
    let err = check_file(&file);
    assert!(!err.contains("command_mode"), "{err}");
}

#[test]
fn a_hardware_robot_on_the_virtual_clock_is_refused_at_check() {
    let dir = tempfile::tempdir().unwrap();
    let file = variant(
        dir.path(),
        "configs/mock.toml",
        "[robot]\nsimulated = false\n",
    );
    let err = check_file(&file);
    assert!(
        err.contains("key `experiment.clock`: robot `mock-robot` is hardware: it cannot run on the virtual clock; use clock = \"realtime\""),
        "{err}"
    );
    let file = variant(
        dir.path(),
        "configs/mock.toml",
        "[experiment]\nclock = \"device\"\n",
    );
    let err = check_file(&file);
    assert!(
        err.contains("clock = \"device\" needs a robot whose step blocks"),
        "{err}"
    );
}

#[test]
fn a_sensor_fault_retracts_the_robot() {
    let out = tempfile::tempdir().unwrap();
    run_into(
        "configs/mock.toml",
        &[
            "experiment.palpations=2",
            "force_sensor.fault_status=4",
            "force_sensor.fault_after_s=0.02",
        ],
        out.path(),
    )
    .unwrap();
    let events = safety(out.path());
    let fault = events
        .iter()
        .find(|e| e["cause"] == "sensor-fault")
        .expect("a sensor-fault event");
    assert_eq!(fault["status"], 4);
    assert!(events.iter().any(|e| e["cause"] == "retracted"));
    assert!(palpations(out.path()).iter().all(|r| r.aborted));
}

#[test]
fn hover_mode_stops_every_approach_above_the_surface() {
    let out = tempfile::tempdir().unwrap();
    let hover = 0.008;
    let h = format!("safety.hover_height_m={hover}");
    run_into(
        "tests/configs/control-hemisphere.toml",
        &["safety.mode=\"hover\"", &h, "experiment.palpations=3"],
        out.path(),
    )
    .unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "ok");
    assert_eq!(summary["counts"]["hovered"], 3, "{summary}");
    let events = safety(out.path());
    let hovers: Vec<_> = events.iter().filter(|e| e["cause"] == "hover").collect();
    assert_eq!(hovers.len(), 3, "{events:?}");
    for e in &hovers {
        // Stopped within one tick's travel of the hover height, approaching from above.
        let height = e["height_m"].as_f64().unwrap();
        assert!(height < hover && height > hover - 1e-3, "{e}");
        // The phantom's skin is at z = 0: the tip never came near it.
        assert!(e["position"][2].as_f64().unwrap() > hover - 1e-3, "{e}");
    }
    for row in palpations(out.path()) {
        assert!(!row.aborted && !row.hit);
        // Nothing touched: the largest f_z is the compensated sensor's noise.
        assert!(row.max_force < 0.2, "{row:?}");
    }
}

#[test]
fn a_dry_run_over_a_scan_20_mm_too_low_stops_at_the_first_touch() {
    // The registered surface 20 mm below the phantom's skin (a miscalibrated camera): hovering
    // 8 mm above it puts the tip 12 mm into the tissue, unless the touch stops it.
    let out = tempfile::tempdir().unwrap();
    let err = run_into(
        "tests/configs/control-hemisphere.toml",
        &[
            "safety.mode=\"hover\"",
            "safety.hover_height_m=0.008",
            "scene.z_m=-0.02",
            "experiment.palpations=3",
        ],
        out.path(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.starts_with("safety stop during palpation 0: the dry run touched something: ")
            && err.contains("above the registered surface"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "failed", "{summary}");
    let events = safety(out.path());
    let touch: Vec<_> = events
        .iter()
        .filter(|e| e["cause"] == "dry-run-contact")
        .collect();
    assert_eq!(touch.len(), 1, "{events:?}");
    // Touched with the tip ≈ 20 mm above the registered surface (the skin's offset, less the
    // indentation by the time 0.3 N is felt).
    let h = touch[0]["height_m"].as_f64().unwrap();
    assert!((0.015..0.0205).contains(&h), "{h}");
    assert!(
        events.iter().any(|e| e["cause"] == "retracted"),
        "{events:?}"
    );
    // The palpation is recorded, aborted, and never pressed: under 0.5 N at any time.
    let rows = palpations(out.path());
    assert_eq!(rows.len(), 1);
    assert!(rows[0].aborted && !rows[0].hit);
    assert!(rows[0].max_force < 0.5, "{:?}", rows[0]);
}

#[test]
fn impedance_commands_palpate_like_wrench_commands() {
    // The apex cell of the hemisphere (a hit) and a corner (a miss), once in each mode.
    let run = |mode: &str| {
        let out = tempfile::tempdir().unwrap();
        let m = format!("strategy.command_mode=\"{mode}\"");
        run_into(
            "tests/configs/control-hemisphere.toml",
            &[
                &m,
                "sampler.plugin=\"mock-sampler\"",
                "sampler.cells=[220, 0]",
                "experiment.palpations=2",
            ],
            out.path(),
        )
        .unwrap();
        (palpations(out.path()), safety(out.path()), out)
    };
    let (wrench, _, _w) = run("wrench");
    let (imp, events, _i) = run("impedance");
    assert_eq!(imp.len(), 2);
    assert!(wrench[0].hit && imp[0].hit, "{imp:?}");
    assert!(!wrench[1].hit && !imp[1].hit, "{imp:?}");
    let rel = (imp[0].stiffness - wrench[0].stiffness).abs() / wrench[0].stiffness;
    assert!(
        rel < 0.1,
        "stiffness {} vs {}",
        imp[0].stiffness,
        wrench[0].stiffness
    );
    assert!(
        events
            .iter()
            .all(|e| e["cause"] != "force-limit" && e["cause"] != "robot-fault"),
        "{events:?}"
    );
    assert!(imp.iter().all(|r| !r.aborted && r.max_force < 15.0));
}

#[test]
fn a_realtime_run_records_its_tick_lateness() {
    let out = tempfile::tempdir().unwrap();
    run_into(
        "configs/mock.toml",
        &[
            "experiment.clock=\"realtime\"",
            "experiment.palpations=3",
            "strategy.ticks=100",
        ],
        out.path(),
    )
    .unwrap();
    let timing: serde_json::Value = serde_json::from_str(&read(out.path(), "timing.json")).unwrap();
    let late = &timing["trials"][0]["tick_lateness"];
    let ticks = late["ticks"].as_u64().unwrap();
    // 3 palpations of 99 ticks each (the 100th reports done).
    assert_eq!(ticks, 297, "{late}");
    let (p50, p99, max) = (
        late["p50_s"].as_f64().unwrap(),
        late["p99_s"].as_f64().unwrap(),
        late["max_s"].as_f64().unwrap(),
    );
    assert!(0.0 <= p50 && p50 <= p99 && p99 <= max, "{late}");
    let binned: u64 = late["histogram"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["count"].as_u64().unwrap())
        .sum();
    assert_eq!(binned, ticks);
    // The virtual clock measures none.
    let out = tempfile::tempdir().unwrap();
    run_into(
        "configs/mock.toml",
        &["experiment.palpations=1"],
        out.path(),
    )
    .unwrap();
    let timing: serde_json::Value = serde_json::from_str(&read(out.path(), "timing.json")).unwrap();
    assert!(timing["trials"][0].get("tick_lateness").is_none());
}

/// `text` with its `[name]` table replaced by `table`.
fn replace_table(text: &str, name: &str, table: &str) -> String {
    let start = text.find(&format!("\n[{name}]\n")).unwrap() + 1;
    let end = text[start + 1..]
        .find("\n[")
        .map_or(text.len(), |i| start + 2 + i);
    format!("{}{table}\n{}", &text[..start], &text[end..])
}

/// The points of a binary little-endian PLY of doubles, as the recorder writes `scan.ply`.
pub(crate) fn read_ply_doubles(file: &Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(file).unwrap();
    let end = b"end_header\n";
    let at = bytes.windows(end.len()).position(|w| w == end).unwrap() + end.len();
    let header = String::from_utf8_lossy(&bytes[..at]);
    assert!(header.contains("binary_little_endian") && header.contains("property double z"));
    bytes[at..]
        .chunks_exact(24)
        .map(|c| {
            let f = |i: usize| f64::from_le_bytes(c[i * 8..i * 8 + 8].try_into().unwrap());
            [f(0), f(1), f(2)]
        })
        .collect()
}

/// `grid.csv` as (valid, point, normal) per cell.
fn grid(dir: &Path) -> Vec<(bool, [f64; 3], [f64; 3])> {
    csv_rows(dir, "grid.csv")
        .into_iter()
        .map(|r| {
            let f = |i: usize| r[i].parse::<f64>().unwrap();
            (r[3] == "1", [f(4), f(5), f(6)], [f(7), f(8), f(9)])
        })
        .collect()
}

/// The two grids have the same cells, points within 1 µm and normals within 0.1°.
fn assert_same_grid(live: &Path, from_file: &Path) {
    let (a, b) = (grid(live), grid(from_file));
    assert_eq!(a.len(), b.len());
    let mut worst_angle: f64 = 0.0;
    for (i, (ca, cb)) in a.iter().zip(&b).enumerate() {
        assert_eq!(ca.0, cb.0, "cell {i} validity");
        let d = (0..3)
            .map(|k| (ca.1[k] - cb.1[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(d < 1e-6, "cell {i}: points {:?} vs {:?}", ca.1, cb.1);
        let dot: f64 = (0..3).map(|k| ca.2[k] * cb.2[k]).sum();
        worst_angle = worst_angle.max(dot.clamp(-1.0, 1.0).acos().to_degrees());
    }
    assert!(worst_angle < 0.1, "normals differ by up to {worst_angle}°");
}

#[test]
fn a_recorded_scan_registers_to_the_live_grid() {
    let dir = tempfile::tempdir().unwrap();
    // One palpation, no plots, the lightest evaluation: only the grids are compared.
    let once = [
        "experiment.palpations=1",
        "recorder.plots=false",
        "evaluation.samples=1000",
    ];
    let live = dir.path().join("live");
    run_into("configs/sim-hemisphere.toml", &once, &live).unwrap();
    let scan = live.join("scan.ply");
    let sim = std::fs::read_to_string(path("configs/sim-hemisphere.toml")).unwrap();
    // The recorded scan, in the base frame, through the file scene source.
    let base = replace_table(
        &sim,
        "scene",
        &format!(
            "[scene]\nplugin = \"scene-file\"\npath = {:?}\nframe = \"base\"\n",
            scan.display().to_string()
        ),
    );
    let file = dir.path().join("from-file.toml");
    std::fs::write(&file, base).unwrap();
    let out = dir.path().join("file-base");
    run_into(file.to_str().unwrap(), &once, &out).unwrap();
    assert_same_grid(&live, &out);
    // The shipped "register a scan, palpate the sim" config checks with this scan.
    let p = format!("scene.path={:?}", scan.display().to_string());
    let exp = load("configs/scan-sim.toml", &[&p]).unwrap();
    experiment::check(&exp, &[artifacts()]).unwrap();
    // The same scan as the camera saw it (its optical frame: 0.5 m above the phantom, z down,
    // i.e. 180° about x), written as XYZ text, mapped back by `[calibration] camera_to_base`.
    let xyz = dir.path().join("camera.xyz");
    let mut text = String::from("# x y z, camera frame (m)\n");
    for [x, y, z] in read_ply_doubles(&scan) {
        // base → camera: translate by −(0.5, 0, 0.5), then rotate 180° about x.
        text.push_str(&format!("{:e} {:e} {:e}\n", x - 0.5, -y, -(z - 0.5)));
    }
    std::fs::write(&xyz, text).unwrap();
    let camera = replace_table(
        &sim,
        "scene",
        &format!(
            "[scene]\nplugin = \"scene-file\"\npath = {:?}\nframe = \"camera\"\n\n\
             [calibration]\ncamera_to_base = {{ position_m = [0.5, 0.0, 0.5], quaternion_xyzw = [1.0, 0.0, 0.0, 0.0] }}\n",
            xyz.display().to_string()
        ),
    );
    std::fs::write(&file, camera).unwrap();
    let out = dir.path().join("file-camera");
    run_into(file.to_str().unwrap(), &once, &out).unwrap();
    assert_same_grid(&live, &out);
}

#[test]
fn a_bad_scan_file_is_a_located_error_at_check() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.xyz");
    std::fs::write(&bad, "0 0 0\n0.1 nan 0\n").unwrap();
    let mock = std::fs::read_to_string(path("configs/mock.toml")).unwrap();
    let text = replace_table(
        &mock,
        "scene",
        &format!(
            "[scene]\nplugin = \"scene-file\"\npath = {:?}\nframe = \"base\"\n",
            bad.display().to_string()
        ),
    );
    let file = dir.path().join("bad-scan.toml");
    std::fs::write(&file, &text).unwrap();
    let err = check_file(&file);
    assert!(err.contains("key `scene.path`"), "{err}");
    assert!(err.contains(&format!("{}:2", bad.display())), "{err}");
    for contents in ["", "# only a comment\n"] {
        std::fs::write(&bad, contents).unwrap();
        let err = check_file(&file);
        assert!(
            err.contains("key `scene.path`") && err.contains("no points"),
            "{err}"
        );
    }
}

#[test]
fn calibrate_sensor_refuses_a_bad_lift_or_tilt_before_the_arm_moves() {
    use seebelow_runtime::calibrate::{CalibrationPlan, calibrate_sensor};
    let exp = load("configs/sim-hemisphere.toml", &[]).unwrap();
    for (lift, tilt, key) in [
        (-0.06, 0.6, "lift-m"),
        (f64::NAN, 0.6, "lift-m"),
        (100.0, 0.6, "lift-m"),
        (0.0, 0.6, "lift-m"),
        (0.03, f64::INFINITY, "tilt-rad"),
        (0.03, 2.0, "tilt-rad"),
        (0.03, -0.6, "tilt-rad"),
    ] {
        let plan = CalibrationPlan {
            lift_m: lift,
            tilt_rad: tilt,
            ..Default::default()
        };
        // No plugin directory at all: the plan is refused before any plugin is looked for,
        // let alone created or moved.
        let err = calibrate_sensor(&exp, &[], &plan).unwrap_err().to_string();
        assert!(
            err.starts_with(&format!("calibrate-sensor --{key}: ")),
            "{lift} {tilt}: {err}"
        );
    }
    assert!(CalibrationPlan::default().validate().is_ok());
}

#[test]
fn calibrate_sensor_recovers_the_sim_load_cell_with_and_without_an_imu() {
    use seebelow_runtime::calibrate::{CalibrationPlan, calibrate_sensor};
    for imu in ["true", "false"] {
        let set = format!("force_sensor.imu={imu}");
        let exp = load("configs/sim-hemisphere.toml", &[&set]).unwrap();
        let found = calibrate_sensor(&exp, &[artifacts()], &CalibrationPlan::default()).unwrap();
        // The sim load cell's defaults: bias (0.03, −0.02, 0) + z offset 0.8 N, tip 0.05 kg.
        let o = found.sensing.offset_n;
        let err = ((o[0] - 0.03).powi(2) + (o[1] + 0.02).powi(2) + (o[2] - 0.8).powi(2)).sqrt();
        assert!(err < 5e-3, "imu = {imu}: offset {o:?}");
        assert!(
            (found.sensing.tip_mass_kg - 0.05).abs() < 1e-3,
            "imu = {imu}: {found:?}"
        );
        assert_eq!(found.poses, 5);
        // The sim load cell's noise: 0.01 N per axis (its `noise` default).
        assert!(
            (found.noise_n - 0.01).abs() < 0.002,
            "imu = {imu}: {}",
            found.noise_n
        );
        let snippet = found.toml_snippet("sim-hemisphere.toml");
        assert!(
            snippet.contains(&format!("# Noise at rest {:.4} N", found.noise_n)),
            "{snippet}"
        );
        let table: seebelow_sdk::toml::Table = seebelow_sdk::toml::from_str(&snippet).unwrap();
        assert_eq!(
            table["sensing"]["gravity_compensation"].as_bool(),
            Some(true)
        );
    }
}

#[test]
fn a_robot_that_reports_its_flange_palpates_the_same_with_the_tip_offset() {
    // The sim arm reporting a flange 0.1 m behind the tip along the tool axis, and the core
    // told so by `[calibration] tip_offset_m`: the same palpations as an arm reporting the tip.
    let run = |set: &[&str]| {
        let out = tempfile::tempdir().unwrap();
        let mut all = vec![
            "sampler.plugin=\"mock-sampler\"",
            "sampler.cells=[220, 0]",
            "experiment.palpations=2",
        ];
        all.extend_from_slice(set);
        run_into("tests/configs/control-hemisphere.toml", &all, out.path()).unwrap();
        palpations(out.path())
    };
    let tip = run(&[]);
    let flange = run(&[
        "robot.flange_offset_m=[0.0, 0.0, 0.1]",
        "calibration.tip_offset_m=[0.0, 0.0, 0.1]",
    ]);
    assert_eq!(tip.len(), 2);
    for (a, b) in tip.iter().zip(&flange) {
        assert_eq!(a.hit, b.hit, "{a:?} vs {b:?}");
        for k in 0..3 {
            assert!((a.contact[k] - b.contact[k]).abs() < 1e-4, "{a:?} vs {b:?}");
        }
        assert!(
            (a.stiffness - b.stiffness).abs() <= 0.01 * a.stiffness.abs().max(1.0),
            "{a:?} vs {b:?}"
        );
    }
}

#[test]
fn a_streaming_robot_paces_the_loop_on_the_device_clock() {
    // A mock arm streaming its state at 500 Hz (its step blocks until the next state).
    let out = tempfile::tempdir().unwrap();
    let start = std::time::Instant::now();
    run_into(
        "configs/mock.toml",
        &[
            "experiment.clock=\"device\"",
            "control.rate_hz=500",
            "robot.stream_hz=500",
            "experiment.palpations=2",
            "strategy.ticks=100",
        ],
        out.path(),
    )
    .unwrap();
    // 2 × 99 ticks at 2 ms: paced by the robot, not run as fast as the CPU allows.
    assert!(start.elapsed() >= std::time::Duration::from_millis(390));
    let timing: serde_json::Value = serde_json::from_str(&read(out.path(), "timing.json")).unwrap();
    assert_eq!(timing["trials"][0]["tick_lateness"]["ticks"], 198);
    // A rate other than the robot's is refused.
    let exp = load(
        "configs/mock.toml",
        &["experiment.clock=\"device\"", "robot.stream_hz=500"],
    )
    .unwrap();
    let err = experiment::check(&exp, &[artifacts()])
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("key `control.rate_hz`") && err.contains("set `rate_hz` = 500"),
        "{err}"
    );
}
