//! Interrupted and killed runs: SIGINT/SIGTERM stop a run cleanly (the palpation finishes or is
//! aborted with a retract, `status = "interrupted"`, exit 130), `kill -9` leaves every CSV and
//! JSONL parseable up to its last complete row, and `--resume` completes either run into a
//! directory identical to an uninterrupted run's (virtual clock: runs are deterministic).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use seebelow_integration::*;

/// The mock experiment, made long enough to interrupt: 24 palpations of 10 000 ticks each.
const SLOW: [&str; 4] = [
    "--set",
    "experiment.palpations=24",
    "--set",
    "strategy.ticks=10000",
];

fn bin() -> PathBuf {
    artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX))
}

fn start(out: &Path, extra: &[&str]) -> Child {
    Command::new(bin())
        .arg("run")
        .arg(path("configs/mock.toml"))
        .args(SLOW)
        .args(extra)
        .arg("--out")
        .arg(out)
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn seebelow")
}

/// Complete data rows of a CSV file (a last line without its newline is not complete).
fn complete_rows(file: &Path) -> usize {
    let text = std::fs::read_to_string(file).unwrap_or_default();
    text.matches('\n').count().saturating_sub(1)
}

/// Waits until `file` has at least `rows` complete rows (or the child ends).
fn wait_rows(child: &mut Child, file: &Path, rows: usize) {
    let start = Instant::now();
    while complete_rows(file) < rows {
        assert!(
            child.try_wait().expect("wait").is_none(),
            "the run ended before {rows} palpations"
        );
        assert!(start.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill {sig}");
}

/// Waits for the child to exit within a bound; its exit code (None: killed by a signal).
fn finish(mut child: Child) -> (Option<i32>, String) {
    let start = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("the run did not stop after the signal");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let out = child.wait_with_output().expect("output");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn status(dir: &Path) -> String {
    let v: serde_json::Value =
        serde_json::from_str(&read(dir, "summary.json")).expect("summary.json is JSON");
    v["status"].as_str().unwrap_or("?").to_string()
}

/// Every file of a run directory but those that legitimately differ between identical runs.
fn contents(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("dir").filter_map(|e| e.ok()) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
                continue;
            }
            let rel = p.strip_prefix(dir).unwrap_or(&p).display().to_string();
            let name = p.file_name().unwrap_or_default().to_string_lossy();
            if ["timing.json", "provenance.json", ".seebelow.lock"].contains(&name.as_ref()) {
                continue;
            }
            out.insert(rel, std::fs::read(&p).expect("read"));
        }
    }
    out
}

fn assert_same_run(a: &Path, b: &Path) {
    let (ca, cb) = (contents(a), contents(b));
    assert_eq!(
        ca.keys().collect::<Vec<_>>(),
        cb.keys().collect::<Vec<_>>(),
        "same files"
    );
    for (k, v) in &ca {
        assert!(
            cb[k] == *v,
            "{k} differs between the resumed and the uninterrupted run"
        );
    }
}

fn resume(dir: &Path) {
    let out = Command::new(bin())
        .arg("run")
        .arg("--resume")
        .arg(dir)
        .current_dir(root())
        .output()
        .expect("resume");
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let prov: serde_json::Value =
        serde_json::from_str(&read(dir, "provenance.json")).expect("provenance");
    assert!(
        prov["resumed"].as_array().is_some_and(|r| !r.is_empty()),
        "provenance records the resume: {prov}"
    );
}

/// A reference run of the same experiment, uninterrupted.
fn reference(dir: &Path, extra: &[&str]) -> PathBuf {
    let out = dir.join("reference");
    let (code, err) = finish(start(&out, extra));
    assert_eq!(code, Some(0), "{err}");
    out
}

/// A seeded palpation number in `lo..hi` at which to interrupt.
fn seeded(seed: u64, lo: usize, hi: usize) -> usize {
    let mut z = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    lo + (z ^ (z >> 31)) as usize % (hi - lo)
}

#[test]
fn sigint_finishes_the_palpation_then_resume_completes_the_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let reference = reference(tmp.path(), &[]);
    let out = tmp.path().join("interrupted");
    let at = seeded(1, 2, 10);
    let mut child = start(&out, &[]);
    wait_rows(&mut child, &out.join("palpations.csv"), at);
    signal(&child, "-INT");
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(status(&out), "interrupted");
    let rows = complete_rows(&out.join("palpations.csv"));
    assert!((at..24).contains(&rows), "{rows} palpations recorded");
    // The palpation under way when the signal came finished: no safety stop was needed.
    assert!(!read(&out, "safety.jsonl").contains("interrupted"));
    assert_parseable(&out);
    resume(&out);
    assert_eq!(status(&out), "ok");
    assert_same_run(&out, &reference);
}

#[test]
fn a_second_signal_aborts_the_palpation_with_a_retract() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("aborted");
    let mut child = start(&out, &[]);
    wait_rows(&mut child, &out.join("palpations.csv"), seeded(2, 1, 6));
    signal(&child, "-TERM");
    std::thread::sleep(Duration::from_millis(2));
    signal(&child, "-INT");
    let (code, stderr) = finish(child);
    assert_eq!(code, Some(130), "{stderr}");
    assert_eq!(status(&out), "interrupted");
    assert_parseable(&out);
    // Unless the palpation ended between the two signals, it was aborted and retracted.
    let safety = std::fs::read_to_string(out.join("safety.jsonl")).unwrap_or_default();
    if safety.contains("\"cause\":\"interrupted\"") {
        let after = &safety[safety.find("\"cause\":\"interrupted\"").unwrap_or(0)..];
        assert!(after.contains("\"cause\":\"retracted\""), "{safety}");
    }
}

#[test]
fn sighup_and_sigpipe_end_the_run_cleanly_instead_of_killing_it() {
    // A lost ssh session (SIGHUP) is an interrupt like SIGINT. A closed output pipe (SIGPIPE,
    // raised again by every later write) finishes the palpation and stops, however often it
    // comes: three of them do not escalate to an abort or an exit.
    for (sig, times) in [("-HUP", 1), ("-PIPE", 3)] {
        let tmp = tempfile::tempdir().expect("tempdir");
        let out = tmp.path().join("run");
        let mut child = start(&out, &[]);
        wait_rows(&mut child, &out.join("palpations.csv"), seeded(3, 1, 6));
        for _ in 0..times {
            signal(&child, sig);
            std::thread::sleep(Duration::from_millis(2));
        }
        let (code, stderr) = finish(child);
        assert_eq!(code, Some(130), "{sig}: {stderr}");
        assert!(stderr.contains("interrupted"), "{sig}: {stderr}");
        assert!(!stderr.contains("panicked"), "{sig}: {stderr}");
        assert_eq!(status(&out), "interrupted", "{sig}");
        let rows = complete_rows(&out.join("palpations.csv"));
        assert!(rows < 24, "{sig}: {rows} palpations");
        // The palpation under way finished: no abort was needed.
        assert!(
            !read(&out, "safety.jsonl").contains("\"cause\":\"interrupted\""),
            "{sig}"
        );
        assert_parseable(&out);
    }
}

#[test]
fn a_signal_stops_calibrate_sensor_with_the_robot_holding() {
    // On the real-time clock the five poses take several seconds; SIGINT during the first.
    let child = Command::new(bin())
        .arg("calibrate-sensor")
        .arg(path("configs/sim-hemisphere.toml"))
        .args(["--set", "experiment.clock=\"realtime\""])
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn seebelow");
    std::thread::sleep(Duration::from_millis(1500));
    assert!(
        Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("kill")
            .success()
    );
    let started = Instant::now();
    let (code, stderr) = finish(child);
    assert!(started.elapsed() < Duration::from_secs(2), "{stderr}");
    assert_eq!(code, Some(130), "{stderr}");
    assert!(
        stderr.contains("calibrate-sensor interrupted (signal) at pose ")
            && stderr.contains("the robot holds where it was"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn sigkill_keeps_rows_parseable_and_resume_completes_every_trial() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let trials = ["--set", "experiment.trials=3"];
    let reference = reference(tmp.path(), &trials);
    let out = tmp.path().join("killed");
    let mut child = start(&out, &trials);
    // Two workers run trials 0 and 1 first; kill during the second batch or the first.
    let at = seeded(3, 3, 20);
    wait_rows(&mut child, &out.join("trial-000/palpations.csv"), at);
    signal(&child, "-KILL");
    let (code, _) = finish(child);
    assert_eq!(code, None, "killed by the signal");
    for t in 0..3 {
        let d = out.join(format!("trial-{t:03}"));
        if d.exists() {
            assert_parseable(&d);
        }
    }
    assert_eq!(status(&out.join("trial-000")), "running");
    resume(&out);
    for t in 0..3 {
        assert_eq!(status(&out.join(format!("trial-{t:03}"))), "ok");
    }
    assert_same_run(&out, &reference);
}
