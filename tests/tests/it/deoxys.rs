//! The `deoxys` plugin against `tests/python/deoxys_emulator.py` over 127.0.0.1: the far end decodes
//! what the plugin sends with the reference protobuf runtime and answers through pyzmq's
//! libzmq, so these tests are the proof of wire compatibility. They need `.venv` (made by
//! `.ci/run`) or `SEEBELOW_PYTHON` naming an interpreter with pyzmq, protobuf and grpcio-tools;
//! without one they are skipped with a message, except under CI, where that fails.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nalgebra::{UnitQuaternion, Vector3};
use seebelow_integration::{free_tcp_port, python_with, root};
use seebelow_plugin_deoxys::{Deoxys, DeoxysConfig};
use seebelow_sdk::*;

fn python() -> Option<std::path::PathBuf> {
    python_with(
        "zmq, google.protobuf, grpc_tools",
        "pyzmq, protobuf and grpcio-tools",
    )
}

/// A running emulator, killed when dropped.
struct Emulator {
    child: Child,
    cfg: DeoxysConfig,
    log: tempfile::NamedTempFile,
}

impl Emulator {
    /// Starts the emulator (lag plant) with extra `args`; `None` when there is no Python.
    fn start(args: &[&str]) -> Option<Emulator> {
        let python = python()?;
        let (pub_port, sub_port) = (free_tcp_port(), free_tcp_port());
        let log = tempfile::NamedTempFile::new().unwrap();
        let mut child = Command::new(python)
            .arg(root().join("tests/python/deoxys_emulator.py"))
            .args(["--pub-port", &pub_port.to_string()])
            .args(["--sub-port", &sub_port.to_string()])
            .args(["--log", log.path().to_str().unwrap()])
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert!(line.starts_with("ready"), "emulator said {line:?}");
        let cfg = DeoxysConfig {
            pub_port,
            sub_port,
            bind_address: "127.0.0.1".into(),
            state_rate_hz: 500.0,
            ..DeoxysConfig::default()
        };
        Some(Emulator { child, cfg, log })
    }

    fn robot(&self, f: impl FnOnce(&mut DeoxysConfig)) -> PluginResult<Deoxys> {
        let mut cfg = self.cfg.clone();
        f(&mut cfg);
        Deoxys::new(cfg, &Context::new(1, 0))
    }

    /// The emulator's log: one JSON object per decoded message or event.
    fn log(&self) -> Vec<serde_json::Value> {
        std::fs::read_to_string(self.log.path())
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Commands `cmd` and steps at 1 kHz for `seconds`; the last state or the first error.
fn drive(robot: &mut Deoxys, cmd: &RobotCommand, seconds: f64) -> PluginResult<RobotState> {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    let mut state = robot.state()?;
    while Instant::now() < end {
        robot.command(cmd)?;
        state = robot.step(0.001)?;
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(state)
}

fn down() -> Quat {
    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0).into()
}

fn osc_goals(log: &[serde_json::Value]) -> Vec<&serde_json::Value> {
    log.iter().filter(|e| e["type"] == "OSC_POSE").collect()
}

#[test]
fn the_handshake_and_impedance_goals_reach_the_interface_and_the_arm_follows() {
    let Some(emu) = Emulator::start(&[]) else {
        return;
    };
    let mut robot = emu.robot(|_| {}).unwrap();
    let start = robot.state().unwrap();
    assert!((start.pose.position.na() - Vector3::new(0.5, 0.0, 0.05)).norm() < 1e-9);
    assert!((start.pose.z_axis().na() + Vector3::z()).norm() < 1e-9);
    // An impedance command: equilibrium 2 cm lower, K = (300, 300, 500) N/m, and 1 N of
    // feed-forward down: the goal is the equilibrium moved by f/K = 2 mm further down.
    let target = Pose {
        position: Vec3::new(0.5, 0.01, 0.03),
        orientation: down(),
    };
    let imp = Impedance {
        stiffness_n_per_m: Vec3::new(300.0, 300.0, 500.0),
        rotational_stiffness_nm_per_rad: Vec3::new(20.0, 20.0, 20.0),
        damping_ratio: 1.0,
        ..Impedance::default()
    };
    let cmd = RobotCommand::impedance(target, imp, Vec3::new(0.0, 0.0, -1.0));
    let t0 = Instant::now();
    let end = drive(&mut robot, &cmd, 1.0).unwrap();
    let elapsed = t0.elapsed().as_secs_f64();
    let goal = Vector3::new(0.5, 0.01, 0.028);
    // The lag plant (τ = 20 ms) has converged: the state decodes back to the goal.
    assert!(
        (end.pose.position.na() - goal).norm() < 1e-4,
        "{:?}",
        end.pose
    );
    assert!(end.twist.linear.norm() < 0.01, "{:?}", end.twist);
    let log = emu.log();
    let handshake: Vec<_> = log.iter().filter(|e| e["type"] == "NO_CONTROL").collect();
    // PUB/SUB drops what is sent before the subscriber has joined (the "slow joiner"): the
    // interface sees the tail of the handshake, which must still reach its minimum (10).
    assert!(
        (10..=20).contains(&handshake.len()),
        "{} NO_CONTROL",
        handshake.len()
    );
    assert!(handshake.iter().all(|e| {
        e["unpacked"] == true && e["type_url"] == "type.googleapis.com/FrankaDummyControllerMessage"
    }));
    let goals = osc_goals(&log);
    assert!(goals.iter().all(|g| g["accepted"] == true), "{goals:?}");
    let g = goals.last().unwrap();
    assert_eq!(
        g["type_url"],
        "type.googleapis.com/FrankaOSCPoseControllerMessage"
    );
    let xyz: Vec<f64> = (0..3).map(|i| g["goal"][i].as_f64().unwrap()).collect();
    assert!(
        (Vector3::from_column_slice(&xyz) - goal).norm() < 1e-12,
        "{g}"
    );
    // Axis-angle of the tool-down orientation: π about x.
    let aa: Vec<f64> = (3..6).map(|i| g["goal"][i].as_f64().unwrap()).collect();
    assert!((aa[0].abs() - std::f64::consts::PI).abs() < 1e-9 && aa[1].abs() + aa[2].abs() < 1e-9);
    assert_eq!(g["k"], serde_json::json!([300.0, 300.0, 500.0]));
    assert_eq!(g["kr"], serde_json::json!([20.0, 20.0, 20.0]));
    assert_eq!(g["is_delta"], false);
    assert_eq!(
        (g["interpolator"].as_str(), g["fraction"].as_f64()),
        (Some("LINEAR_POSE"), Some(0.3))
    );
    assert_eq!(g["timeout"], 0.2);
    assert_eq!(
        g["residual_mass"],
        serde_json::json!([0.0, 0.0, 0.0, 0.0, 0.1, 0.5, 0.5])
    );
    // 80 goals a second were sent, and all but the last few in flight had arrived.
    let rate = robot.goals_sent as f64 / elapsed;
    assert!((70.0..=82.0).contains(&rate), "{rate} goals/s");
    let received = goals.len() as u64;
    assert!(received <= robot.goals_sent && received + 3 >= robot.goals_sent);
}

#[test]
fn hold_and_pose_goals_use_the_configured_stiffness() {
    let Some(emu) = Emulator::start(&[]) else {
        return;
    };
    let mut robot = emu
        .robot(|c| c.stiffness_n_per_m = [400.0, 410.0, 420.0])
        .unwrap();
    let here = robot.state().unwrap().pose;
    drive(&mut robot, &RobotCommand::hold(), 0.1).unwrap();
    let target = Pose {
        position: Vec3::new(0.45, 0.0, 0.06),
        orientation: down(),
    };
    let end = drive(&mut robot, &RobotCommand::pose(target), 0.6).unwrap();
    assert!((end.pose.position.na() - target.position.na()).norm() < 1e-4);
    let log = emu.log();
    let goals = osc_goals(&log);
    let first = goals.first().unwrap();
    let held: Vec<f64> = (0..3).map(|i| first["goal"][i].as_f64().unwrap()).collect();
    assert!((Vector3::from_column_slice(&held) - here.position.na()).norm() < 1e-12);
    assert!(
        goals
            .iter()
            .all(|g| g["k"] == serde_json::json!([400.0, 410.0, 420.0]))
    );
    assert!(
        goals
            .iter()
            .all(|g| g["kr"] == serde_json::json!([250.0, 250.0, 250.0]))
    );
    // Wrench commands are refused: the OSC message carries no force.
    let err = robot
        .command(&RobotCommand::wrench(Vec3::new(0.0, 0.0, -1.0), down()))
        .unwrap_err();
    assert!(err.to_string().contains("impedance"), "{err}");
}

#[test]
fn a_goal_without_the_handshake_is_refused_by_the_interface() {
    let Some(emu) = Emulator::start(&[]) else {
        return;
    };
    let mut robot = emu.robot(|c| c.handshake_messages = 0).unwrap();
    let start = robot.state().unwrap();
    let target = Pose {
        position: Vec3::new(0.5, 0.0, 0.03),
        orientation: down(),
    };
    let end = drive(&mut robot, &RobotCommand::pose(target), 0.3).unwrap();
    assert!((end.pose.position.na() - start.pose.position.na()).norm() < 1e-9);
    let log = emu.log();
    let goals = osc_goals(&log);
    assert!(!goals.is_empty());
    assert!(goals.iter().all(|g| g["accepted"] == false), "{goals:?}");
    assert!(
        goals[0]["reason"]
            .as_str()
            .unwrap()
            .contains("controller switch")
    );
}

#[test]
fn the_interface_stops_the_controller_when_goals_stop_for_their_timeout() {
    let Some(emu) = Emulator::start(&[]) else {
        return;
    };
    let mut robot = emu.robot(|_| {}).unwrap();
    drive(&mut robot, &RobotCommand::hold(), 0.2).unwrap();
    // No commands for 0.4 s (> timeout 0.2 s): the state stream goes on, the controller stops.
    let end = Instant::now() + Duration::from_millis(400);
    while Instant::now() < end {
        robot.step(0.001).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }
    let log = emu.log();
    assert!(
        log.iter()
            .any(|e| e["event"] == "controller-stopped" && e["why"] == "timeout"),
        "{log:?}"
    );
    // The same controller type starts again without a new handshake.
    drive(&mut robot, &RobotCommand::hold(), 0.1).unwrap();
    assert_eq!(osc_goals(&emu.log()).last().unwrap()["accepted"], true);
}

#[test]
fn a_reflex_stops_the_robot_naming_libfrankas_error_and_the_retract_goes_out_at_once() {
    let Some(emu) = Emulator::start(&["--reflex-after-s", "0.2"]) else {
        return;
    };
    let mut robot = emu.robot(|_| {}).unwrap();
    let err = drive(&mut robot, &RobotCommand::hold(), 2.0).unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("Reflex") && text.contains("cartesian_reflex"),
        "{text}"
    );
    // The runtime's retract right after the error is sent at once, not at the next period.
    let sent = robot.goals_sent;
    let up = Pose {
        position: Vec3::new(0.5, 0.0, 0.06),
        orientation: down(),
    };
    robot.command(&RobotCommand::pose(up)).unwrap();
    assert_eq!(robot.goals_sent, sent + 1);
}

#[test]
fn a_user_stop_is_named() {
    let Some(emu) = Emulator::start(&["--user-stop-after-s", "0.1"]) else {
        return;
    };
    let mut robot = emu.robot(|_| {}).unwrap();
    let err = drive(&mut robot, &RobotCommand::hold(), 2.0).unwrap_err();
    assert!(err.to_string().contains("UserStopped"), "{err}");
}

#[test]
fn a_silent_interface_is_an_error_within_the_state_timeout() {
    let Some(emu) = Emulator::start(&["--silent-after-s", "1.5"]) else {
        return;
    };
    let mut robot = emu.robot(|c| c.state_timeout_s = 0.05).unwrap();
    let mut last_ok = Instant::now();
    let err = loop {
        match drive(&mut robot, &RobotCommand::hold(), 0.01) {
            Ok(_) => last_ok = Instant::now(),
            Err(e) => break e,
        }
        assert!(last_ok.elapsed() < Duration::from_secs(5));
    };
    let late = last_ok.elapsed().as_secs_f64();
    assert!(err.to_string().contains("no robot state"), "{err}");
    // Detected within the timeout plus a state period and a drive slice.
    assert!(late < 0.05 + 0.002 + 0.02, "{late} s");
}

#[test]
fn no_interface_is_a_config_error_at_its_address() {
    let cfg = DeoxysConfig {
        pub_port: free_tcp_port(),
        sub_port: free_tcp_port(),
        bind_address: "127.0.0.1".into(),
        connect_timeout_s: 0.2,
        ..DeoxysConfig::default()
    };
    let err = Deoxys::new(cfg, &Context::new(1, 0)).err().unwrap();
    assert_eq!(err.key.as_deref(), Some("interface_address"), "{err}");
    assert!(err.to_string().contains("no robot state"), "{err}");
}
