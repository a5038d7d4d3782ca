//! The `netft` plugin through the runtime, against `netft-emulator` (a separate process
//! speaking RDT over 127.0.0.1).

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};

use seebelow_integration::*;

use crate::control_common::{palpations, safety};

/// A running emulator process, killed when dropped.
struct Emulator {
    child: Child,
    port: u16,
}

impl Emulator {
    fn start(args: &[&str]) -> Emulator {
        let mut child = Command::new(artifacts().join("netft-emulator"))
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .expect("netft-emulator (built by `cargo build --workspace`)");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        let port = line
            .trim()
            .rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"));
        Emulator { child, port }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The mock experiment on the real-time clock with the Net F/T as its force sensor.
fn netft_set(port: u16) -> Vec<String> {
    vec![
        "force_sensor.plugin=\"netft\"".into(),
        "force_sensor.address=\"127.0.0.1\"".into(),
        format!("force_sensor.port={port}"),
        "experiment.clock=\"realtime\"".into(),
        "strategy.ticks=100".into(),
    ]
}

fn run(set: &[String], out: &std::path::Path) -> Result<(), String> {
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    run_into("configs/mock.toml", &set, out)
        .map(|_| ())
        .map_err(|e| e.to_string())
}

#[test]
fn a_run_reads_the_net_ft_over_udp_and_counts_lost_packets() {
    let emu = Emulator::start(&["--rate-hz", "2000", "--drop-every", "25"]);
    let out = tempfile::tempdir().unwrap();
    let mut set = netft_set(emu.port);
    set.push("experiment.palpations=3".into());
    run(&set, out.path()).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(summary["status"], "ok");
    // 3 palpations of ≈ 0.1 s at 2 kHz, one record in 25 dropped: some dozen lost.
    let lost = summary["counts"]["lost_force_samples"].as_u64().unwrap();
    assert!(lost >= 5, "{summary}");
    let events = safety(out.path());
    assert!(
        events.iter().all(|e| e["cause"] != "sensor-dropout"),
        "{events:?}"
    );
    assert!(palpations(out.path()).iter().all(|r| !r.aborted));
}

#[test]
fn a_sensor_fault_or_a_silent_sensor_retracts_and_the_error_names_the_sensor() {
    for (args, cause) in [
        (
            vec!["--status", "0x80000000", "--status-after-s", "1.0"],
            "sensor-fault",
        ),
        (vec!["--silent-after-s", "1.0"], "sensor-dropout"),
    ] {
        let emu = Emulator::start(&args);
        let out = tempfile::tempdir().unwrap();
        let mut set = netft_set(emu.port);
        set.push("experiment.palpations=60".into());
        let err = run(&set, out.path()).unwrap_err();
        // Every palpation after the fault is retracted, until the trial gives up.
        assert!(
            err.contains("5 palpations in a row were aborted")
                && err.contains("force sensor `netft`")
                && err.contains("a device stopped answering or reports a fault"),
            "{err}"
        );
        let events = safety(out.path());
        assert!(events.iter().any(|e| e["cause"] == cause), "{events:?}");
        assert!(
            events.iter().any(|e| e["cause"] == "retracted"),
            "{events:?}"
        );
        // What was measured before the fault is on disk, and after it only aborts.
        let rows = palpations(out.path());
        assert!(rows.iter().any(|r| !r.aborted), "{rows:?}");
        assert!(rows.iter().rev().take(5).all(|r| r.aborted), "{rows:?}");
    }
}

#[test]
fn an_unreachable_sensor_fails_check_naming_the_address() {
    // A port with nothing behind it.
    let silent = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = silent.local_addr().unwrap().port();
    let mut set = netft_set(port);
    set.push("force_sensor.connect_timeout_s=0.2".into());
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    let exp = load("configs/mock.toml", &set).unwrap();
    let err = seebelow_runtime::experiment::check(&exp, &[artifacts()])
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        err.contains("key `force_sensor.address`") && err.contains("no RDT record"),
        "{err}"
    );
}
