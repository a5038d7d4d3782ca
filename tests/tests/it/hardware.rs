//! The pipeline over real wire protocols: `deoxys` against `tests/python/deoxys_emulator.py`
//! (pyzmq + the reference protobuf runtime) and `netft` against `netft-emulator`, on
//! 127.0.0.1 and the real-time clock. The lab's config checks with the emulators up; the
//! emulated hemisphere palpates and reconstructs; killing either emulator mid-palpation stops
//! the run with a message naming the device, the robot commanded to retract, and the run
//! directory intact.
//!
//! Needs `.venv` (made by `.ci/run`) or `SEEBELOW_PYTHON` with pyzmq, protobuf and
//! grpcio-tools; without one the tests are skipped with a message, except under CI.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use seebelow_integration::*;
use seebelow_runtime::experiment;

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .unwrap()
}

/// A child process killed when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `cmd` and waits for its first line to start with `ready`.
fn start(mut cmd: Command, ready: &str) -> Proc {
    let mut child = cmd.stdout(Stdio::piped()).spawn().unwrap();
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with(ready), "{cmd:?} said {line:?}");
    Proc(child)
}

/// The emulated devices on free ports.
struct Rig {
    netft: Proc,
    deoxys: Proc,
    /// The deoxys emulator's log (one JSON object per message or event).
    log: tempfile::NamedTempFile,
    /// The `--set` overrides that point the experiment at these emulators.
    set: Vec<String>,
}

impl Rig {
    /// Starts the emulators: `sim` puts sim-rig behind the deoxys emulator and feeds the Net
    /// F/T the load cell's reading; otherwise the arm is a lag with no contact.
    fn start(sim: bool) -> Option<Rig> {
        let python = python_with(
            "zmq, google.protobuf, grpc_tools",
            "pyzmq, protobuf and grpcio-tools",
        )?;
        let (netft_port, feed_port) = (free_udp_port(), free_udp_port());
        let (pub_port, sub_port) = (free_tcp_port(), free_tcp_port());
        let mut netft = Command::new(artifacts().join("netft-emulator"));
        netft.args(["--port", &netft_port.to_string(), "--rate-hz", "1000"]);
        netft.args(["--feed-port", &feed_port.to_string()]);
        let netft = start(netft, "listening");
        let log = tempfile::NamedTempFile::new().unwrap();
        let mut deoxys = Command::new(python);
        deoxys
            .arg(root().join("tests/python/deoxys_emulator.py"))
            .args(["--pub-port", &pub_port.to_string()])
            .args(["--sub-port", &sub_port.to_string()])
            .args(["--log", log.path().to_str().unwrap()]);
        if sim {
            deoxys
                .args(["--plant", "sim", "--rig"])
                .arg(artifacts().join("sim-rig"))
                .arg("--rig-config")
                .arg(root().join("configs/sim-hemisphere.toml"))
                .args(["--feed", &format!("127.0.0.1:{feed_port}")]);
        }
        let deoxys = start(deoxys, "ready");
        let set = vec![
            "robot.interface_address=\"127.0.0.1\"".into(),
            format!("robot.pub_port={pub_port}"),
            format!("robot.sub_port={sub_port}"),
            "force_sensor.address=\"127.0.0.1\"".into(),
            format!("force_sensor.port={netft_port}"),
        ];
        Some(Rig {
            netft,
            deoxys,
            log,
            set,
        })
    }

    fn log(&self) -> Vec<serde_json::Value> {
        std::fs::read_to_string(self.log.path())
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }
}

/// The simulator camera's scan of the hemisphere phantom, recorded once (base frame).
fn scan() -> &'static Path {
    static SCAN: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
    let (_, path) = SCAN.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap();
        let once = [
            "experiment.palpations=1",
            "recorder.plots=false",
            "evaluation.samples=1000",
        ];
        run_into("configs/sim-hemisphere.toml", &once, dir.path()).unwrap();
        let scan = dir.path().join("scan.ply");
        (dir, scan)
    });
    path
}

/// The overrides of `configs/hw-emulated.toml` for a test: this rig, the recorded scan.
fn emulated(rig: &Rig, extra: &[&str]) -> Vec<String> {
    let mut set = rig.set.clone();
    set.push(format!("scene.path={:?}", scan().display().to_string()));
    set.push("scene.voxel_m=0.001".into());
    set.push("recorder.plots=false".into());
    set.extend(extra.iter().map(|s| s.to_string()));
    set
}

#[test]
fn the_lab_config_checks_with_the_emulators_up_and_names_the_arm_when_it_is_down() {
    let Some(mut rig) = Rig::start(false) else {
        return;
    };
    // Only addresses, ports and the scan's path differ from the shipped file: the scan as the
    // camera saw it (0.5 m above the phantom, z down: the file's camera_to_base), as XYZ text.
    let dir = tempfile::tempdir().unwrap();
    let xyz = dir.path().join("phantom.xyz");
    let mut text = String::new();
    for [x, y, z] in crate::devices::read_ply_doubles(scan()) {
        text.push_str(&format!("{:e} {:e} {:e}\n", x - 0.5, -y, -(z - 0.5)));
    }
    std::fs::write(&xyz, text).unwrap();
    let mut set = rig.set.clone();
    set.push(format!("scene.path={:?}", xyz.display().to_string()));
    let s: Vec<&str> = set.iter().map(String::as_str).collect();
    let exp = load("configs/hw-franka-netft.toml", &s).unwrap();
    experiment::check(&exp, &[artifacts()]).unwrap();
    // With the interface gone, `check` fails at the robot's address.
    rig.deoxys.0.kill().unwrap();
    rig.deoxys.0.wait().unwrap();
    set.push("robot.connect_timeout_s=0.3".into());
    let s: Vec<&str> = set.iter().map(String::as_str).collect();
    let exp = load("configs/hw-franka-netft.toml", &s).unwrap();
    let err = match experiment::check(&exp, &[artifacts()]) {
        Ok(_) => panic!("check passed with the interface down"),
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains("interface_address") && err.contains("no robot state"),
        "{err}"
    );
}

#[test]
fn the_emulated_hemisphere_palpates_and_reconstructs_over_the_wire() {
    let Some(rig) = Rig::start(true) else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    // Timeouts for a loaded 2-core CI machine running four real-time processes (the kill tests
    // below keep the shipped ones).
    let tolerant = [
        "experiment.palpations=2",
        "robot.state_timeout_s=0.5",
        "force_sensor.receive_timeout_s=0.05",
        "safety.sensor_timeout_s=0.2",
    ];
    let set = emulated(&rig, &tolerant);
    let s: Vec<&str> = set.iter().map(String::as_str).collect();
    run_into("configs/hw-emulated.toml", &s, out.path()).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "ok", "{summary}");
    assert_eq!(summary["counts"]["palpations"], 2);
    assert!(
        summary["evaluation"]["world"]["fscore"].is_number(),
        "{summary}"
    );
    let safety = read(out.path(), "safety.jsonl");
    assert!(
        !safety.contains("force-limit") && !safety.contains("robot-fault"),
        "{safety}"
    );
    let timing: serde_json::Value = serde_json::from_str(&read(out.path(), "timing.json")).unwrap();
    assert!(
        timing["trials"][0]["tick_lateness"]["ticks"]
            .as_u64()
            .unwrap()
            > 1000
    );
    // Contact was made through the Net F/T: the palpations measured a stiffness.
    let rows = csv_rows(out.path(), "palpations.csv");
    assert_eq!(rows.len(), 2);
    assert!(
        rows.iter().all(|r| r[4].parse::<f64>().unwrap() > 50.0),
        "{rows:?}"
    );
    // The interface accepted every OSC goal, with the impedance commands' stiffness.
    let log = rig.log();
    let goals: Vec<_> = log.iter().filter(|e| e["type"] == "OSC_POSE").collect();
    assert!(goals.len() > 100);
    assert!(goals.iter().all(|g| g["accepted"] == true));
    let k = |g: &&serde_json::Value| g["k"][2].as_f64().unwrap();
    // The stiffness whose critical damping with apparent_mass_kg = 2 is the law's damping:
    // D²/(4m) for the probing PD (K 10⁴ N/m, its D 270 N·s/m capped by the safety stage at
    // f_adm / v_max = 10 N / 0.1 m/s) and the contour law (10⁵ N/m, 40 N·s/m).
    let matched = |d: f64| d * d / (4.0 * 2.0);
    assert!(
        goals.iter().any(|g| (k(g) - matched(100.0)).abs() < 1e-6),
        "probing"
    );
    assert!(
        goals.iter().any(|g| (k(g) - matched(40.0)).abs() < 1e-6),
        "contour"
    );
}

/// Starts `seebelow run` on the emulated config; returns it and its run directory.
fn cli_run(rig: &Rig, out: &Path, extra: &[&str]) -> Child {
    let mut all = vec!["experiment.palpations=20"];
    all.extend_from_slice(extra);
    let set = emulated(rig, &all);
    let mut cmd = Command::new(artifacts().join("seebelow"));
    cmd.current_dir(root())
        .args(["run", "configs/hw-emulated.toml", "--out"])
        .arg(out);
    for s in &set {
        cmd.args(["--set", s]);
    }
    cmd.stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until the run has started its first palpation, then a little more.
fn wait_for_palpation(out: &Path) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !std::fs::read_to_string(out.join("events.jsonl"))
        .is_ok_and(|e| e.contains("\"propose\""))
    {
        assert!(Instant::now() < deadline, "no palpation started");
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(500));
}

/// Waits for the run to end: its exit status, stderr and the time it took after `from`.
fn finish(mut child: Child, from: Instant) -> (std::process::ExitStatus, String, f64) {
    let status = child.wait().unwrap();
    let took = from.elapsed().as_secs_f64();
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    (status, err, took)
}

#[test]
fn killing_the_arms_interface_mid_palpation_stops_the_run_naming_deoxys() {
    let Some(mut rig) = Rig::start(false) else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let run = cli_run(&rig, out.path(), &[]);
    wait_for_palpation(out.path());
    rig.deoxys.0.kill().unwrap();
    let killed = Instant::now();
    let (status, err, took) = finish(run, killed);
    eprintln!("deoxys emulator killed: the run exited {status} {took:.2} s later");
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("deoxys") && err.contains("no robot state"),
        "{err}"
    );
    assert!(err.contains("retract of 20 mm"), "{err}");
    // Within state_timeout_s (0.1 s) and the shutdown of the trial.
    assert!(took < 5.0, "{took} s");
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "failed");
    assert!(summary["error"].as_str().unwrap().contains("deoxys"));
    assert!(out.path().join("provenance.json").exists() && out.path().join("grid.csv").exists());
}

#[test]
fn killing_the_net_ft_mid_palpation_retracts_through_the_arm_and_stops_naming_netft() {
    let Some(mut rig) = Rig::start(false) else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    // A stalled emulator must not end the run before the sensor does.
    let run = cli_run(&rig, out.path(), &["robot.state_timeout_s=1.0"]);
    wait_for_palpation(out.path());
    rig.netft.0.kill().unwrap();
    let killed = Instant::now();
    let (status, err, took) = finish(run, killed);
    eprintln!("netft emulator killed: the run exited {status} {took:.2} s later");
    assert!(!status.success(), "{err}");
    assert!(err.contains("netft"), "{err}");
    // Dropout (0.01 s + sensor_timeout_s), a 20 mm retract at half the speed limit, shutdown.
    assert!(took < 8.0, "{took} s");
    let safety: Vec<serde_json::Value> = read(out.path(), "safety.jsonl")
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let dropout = safety.iter().position(|e| e["cause"] == "sensor-dropout");
    let retract = safety.iter().rposition(|e| e["cause"] == "retracted");
    assert!(dropout.is_some() && retract > dropout, "{safety:?}");
    let backed = safety[retract.unwrap()]["distance_m"].as_f64().unwrap();
    assert!(backed > 0.95 * 0.02, "backed off {backed} m");
    // The retract went over the wire: the interface's goals rose after the kill.
    let log = rig.log();
    let z: Vec<f64> = log
        .iter()
        .filter(|e| e["type"] == "OSC_POSE" && e["t"].as_f64().is_some())
        .map(|e| e["goal"][2].as_f64().unwrap())
        .collect();
    let lowest = z.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        z.last().unwrap() - lowest > 0.015,
        "goals z {lowest} → {}",
        z.last().unwrap()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "failed");
    assert!(!csv_rows(out.path(), "palpations.csv").is_empty());
}
