//! The hostile-input suite: bad configs, files, flags and directories run through the real
//! `seebelow` binary. Every case asserts the exit code, that the message names what is wrong
//! (the key, file or value), that nothing panicked or died of a signal, and that the case ended
//! within its time bound (a hang is killed and fails the case).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use seebelow_integration::*;

/// How a case must end.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Expect {
    /// Exit status 0.
    Ok,
    /// A clean error: a non-zero exit status with a message.
    Error,
}

/// One hostile case: the arguments after `seebelow`, and what stderr must contain.
struct Case {
    name: &'static str,
    args: Vec<String>,
    expect: Expect,
    needles: Vec<&'static str>,
}

/// Time bound of one case (s): every case here is refused before anything runs, or runs the
/// mock experiment (well under a second).
const BOUND_S: u64 = 60;

/// The outcome of running one case.
struct Ran {
    code: Option<i32>,
    stdout: String,
    stderr: String,
    hung: bool,
}

fn run_bounded(args: &[String], cwd: &Path) -> Ran {
    let bin = artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX));
    let mut child = Command::new(&bin)
        .args(args)
        .current_dir(cwd)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", bin.display()));
    let start = Instant::now();
    let mut hung = false;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => break,
            Ok(None) if start.elapsed() > Duration::from_secs(BOUND_S) => {
                hung = true;
                let _ = child.kill();
                break;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => panic!("wait: {e}"),
        }
    }
    let out = child.wait_with_output().expect("output");
    Ran {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        hung,
    }
}

fn s(v: &str) -> String {
    v.to_string()
}

fn mock() -> String {
    path("configs/mock.toml").display().to_string()
}

/// `check` and `run` of the mock experiment with one `--set` each: both must refuse it.
fn refused_set(name: &'static str, set: &str, needles: Vec<&'static str>) -> Vec<Case> {
    ["check", "run"]
        .into_iter()
        .map(|cmd| Case {
            name,
            args: vec![s(cmd), mock(), s("--set"), s(set)],
            expect: Expect::Error,
            needles: needles.clone(),
        })
        .collect()
}

/// A file `name` in `dir` with `text`, extending the mock experiment.
fn extending(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, format!("extends = {:?}\n{text}", mock())).expect("write");
    p
}

fn cases(dir: &Path) -> Vec<Case> {
    let mut c = Vec::new();
    // Safety limits: no value switches a limit off or lifts it past the runtime's ceilings.
    for (key, values) in [
        (
            "safety.hard_force_limit_n",
            &["nan", "inf", "-inf", "0", "-1", "1e9"][..],
        ),
        ("safety.max_command_force_n", &["nan", "0", "-5", "1e9"][..]),
        ("safety.max_speed_m_s", &["nan", "0", "-0.1", "10"][..]),
        ("safety.retract_distance_m", &["nan", "0", "-0.02", "5"][..]),
        ("safety.workspace_margin_m", &["nan", "-1", "0", "100"][..]),
        ("safety.sensor_timeout_s", &["nan", "0", "-1", "60"][..]),
        ("safety.watchdog_s", &["nan", "0", "1e6"][..]),
    ] {
        for v in values {
            c.extend(refused_set(
                "safety limit",
                &format!("{key}={v}"),
                vec![key, "--set"],
            ));
        }
    }
    c.extend(refused_set(
        "command limit above hard limit",
        "safety.max_command_force_n=16",
        vec!["safety.max_command_force_n", "hard_force_limit_n"],
    ));
    for v in ["1", "99", "1e9", "nan", "0", "-1000"] {
        c.extend(refused_set(
            "control rate",
            &format!("control.rate_hz={v}"),
            vec!["control.rate_hz", "Hz"],
        ));
    }
    for v in ["0", "nan", "-1", "1e9"] {
        c.extend(refused_set(
            "palpation time",
            &format!("control.max_palpation_s={v}"),
            vec!["control.max_palpation_s"],
        ));
    }
    for (set, key) in [
        ("experiment.palpations=0", "experiment.palpations"),
        ("experiment.palpations=1000000000", "experiment.palpations"),
        ("experiment.trials=0", "experiment.trials"),
        ("experiment.trials=1000000000", "experiment.trials"),
        ("experiment.trials=-1", "experiment.trials"),
        ("experiment.palpations=\"fifty\"", "experiment.palpations"),
        ("experiment.palpations=fifty", "experiment.palpations"),
        ("experiment.seed=-3", "experiment.seed"),
        ("experiment.clock=\"sundial\"", "experiment.clock"),
        ("evaluation.radius_m=nan", "evaluation.radius_m"),
        ("evaluation.radius_m=0", "evaluation.radius_m"),
        ("evaluation.samples=0", "evaluation.samples"),
        (
            "location.compressible_fraction=0",
            "location.compressible_fraction",
        ),
        (
            "location.compressible_fraction=1.5",
            "location.compressible_fraction",
        ),
        ("location.tip_radius_m=nan", "location.tip_radius_m"),
        ("location.min_force_n=-1", "location.min_force_n"),
        ("sensing.tip_mass_kg=nan", "sensing.tip_mass_kg"),
        ("sensing.gravity_m_s2=0", "sensing.gravity_m_s2"),
        ("sensing.offset_n=[1.0, nan, 0.0]", "sensing.offset_n"),
        ("recorder.plots=\"yes\"", "recorder.plots"),
        ("safety.bogus=1", "safety.bogus"),
        ("control.rate_hz=[1, 2]", "control.rate_hz"),
    ] {
        c.extend(refused_set("core value", set, vec![key]));
    }
    c.push(Case {
        name: "extends through --set",
        args: vec![s("check"), mock(), s("--set"), s("extends=other.toml")],
        expect: Expect::Error,
        needles: vec!["extends", "cannot be overridden"],
    });
    c.push(Case {
        name: "--set without a value",
        args: vec![s("check"), mock(), s("--set"), s("experiment.seed")],
        expect: Expect::Error,
        needles: vec!["KEY.PATH=VALUE"],
    });
    // Type errors in a file name the key and its line.
    let typed = extending(dir, "typed.toml", "[experiment]\npalpations = \"fifty\"\n");
    c.push(Case {
        name: "string where a count belongs",
        args: vec![s("check"), typed.display().to_string()],
        expect: Expect::Error,
        needles: vec!["typed.toml:3:1", "experiment.palpations", "invalid type"],
    });
    let nested = extending(dir, "nested.toml", "[safety]\nmax_speed_m_s = \"fast\"\n");
    c.push(Case {
        name: "string where a speed belongs",
        args: vec![s("run"), nested.display().to_string()],
        expect: Expect::Error,
        needles: vec!["nested.toml:3:1", "safety.max_speed_m_s"],
    });
    let nan_file = extending(dir, "nan.toml", "[safety]\nhard_force_limit_n = nan\n");
    c.push(Case {
        name: "NaN limit in a file",
        args: vec![s("run"), nan_file.display().to_string()],
        expect: Expect::Error,
        needles: vec!["nan.toml:3:1", "safety.hard_force_limit_n", "NaN"],
    });
    // Files that are not configs.
    for (name, p) in [
        ("device as config", PathBuf::from("/dev/zero")),
        ("directory as config", dir.to_path_buf()),
        ("missing config", dir.join("missing.toml")),
    ] {
        for cmd in ["check", "run"] {
            c.push(Case {
                name,
                args: vec![s(cmd), p.display().to_string()],
                expect: Expect::Error,
                needles: vec!["config"],
            });
        }
    }
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; (17 << 20) as usize]).expect("write");
    c.push(Case {
        name: "huge config",
        args: vec![s("check"), big.display().to_string()],
        expect: Expect::Error,
        needles: vec!["big.toml", "larger than"],
    });
    let ext_dev = dir.join("ext-dev.toml");
    std::fs::write(&ext_dev, "extends = \"/dev/zero\"\n").expect("write");
    c.push(Case {
        name: "extends a device",
        args: vec![s("check"), ext_dev.display().to_string()],
        expect: Expect::Error,
        needles: vec!["/dev/zero", "not a regular file"],
    });
    let binary = dir.join("binary.toml");
    std::fs::write(&binary, [0xff_u8, 0xfe, 0x00, 0x41]).expect("write");
    c.push(Case {
        name: "binary config",
        args: vec![s("check"), binary.display().to_string()],
        expect: Expect::Error,
        needles: vec!["binary.toml", "UTF-8"],
    });
    let cycle = dir.join("cycle.toml");
    std::fs::write(&cycle, "extends = \"cycle.toml\"\n").expect("write");
    c.push(Case {
        name: "extends itself",
        args: vec![s("check"), cycle.display().to_string()],
        expect: Expect::Error,
        needles: vec!["extends", "deeper than"],
    });
    let syntax = dir.join("syntax.toml");
    std::fs::write(&syntax, "[experiment\nname = 1\n").expect("write");
    c.push(Case {
        name: "TOML syntax error",
        args: vec![s("check"), syntax.display().to_string()],
        expect: Expect::Error,
        needles: vec!["syntax.toml:1", "invalid TOML"],
    });
    // Registration: a grid far too fine for the ROI is refused up front, at check.
    c.push(Case {
        name: "grid too fine",
        args: vec![
            s("check"),
            path("configs/sim-hemisphere.toml").display().to_string(),
            s("--set"),
            s("registration.dx=1e-5"),
            s("--set"),
            s("registration.dy=1e-5"),
        ],
        expect: Expect::Error,
        needles: vec!["registration.dx", "too fine"],
    });
    // Plugins.
    c.push(Case {
        name: "missing plugin",
        args: vec![s("check"), mock(), s("--set"), s("sampler.plugin=nope")],
        expect: Expect::Error,
        needles: vec!["nope", "mock-sampler"],
    });
    // Run directories.
    let used = dir.join("used");
    std::fs::create_dir_all(&used).expect("mkdir");
    std::fs::write(used.join("thesis.tex"), "x").expect("write");
    c.push(Case {
        name: "--out into a directory of other files",
        args: vec![s("run"), mock(), s("--out"), used.display().to_string()],
        expect: Expect::Error,
        needles: vec!["not empty"],
    });
    c.push(Case {
        name: "--force on a directory of other files",
        args: vec![
            s("run"),
            mock(),
            s("--out"),
            used.display().to_string(),
            s("--force"),
        ],
        expect: Expect::Error,
        needles: vec!["no seebelow run", "refusing"],
    });
    let file_out = used.join("thesis.tex");
    c.push(Case {
        name: "--out is a file",
        args: vec![s("run"), mock(), s("--out"), file_out.display().to_string()],
        expect: Expect::Error,
        needles: vec!["not a directory"],
    });
    c.push(Case {
        name: "--resume of a directory without a run",
        args: vec![s("run"), s("--resume"), used.display().to_string()],
        expect: Expect::Error,
        needles: vec!["not a run directory"],
    });
    c.push(Case {
        name: "merge of a missing directory",
        args: vec![
            s("merge"),
            dir.join("nothing").display().to_string(),
            s("--out"),
            dir.join("merged").display().to_string(),
        ],
        expect: Expect::Error,
        needles: vec!["not a directory"],
    });
    c.push(Case {
        name: "merge of a non-sweep directory",
        args: vec![
            s("merge"),
            used.display().to_string(),
            s("--out"),
            dir.join("merged").display().to_string(),
        ],
        expect: Expect::Error,
        needles: vec!["not a sweep output directory"],
    });
    // An ROI off the scanned surface (beyond the simulated phantom's edge): refused by check,
    // and by run before anything moves.
    for cmd in ["check", "run"] {
        let mut args = vec![
            s(cmd),
            path("configs/sim-hemisphere.toml").display().to_string(),
            s("--set"),
            s("registration.roi.center=[0.8,0.0,0.0]"),
        ];
        if cmd == "run" {
            args.extend([s("--out"), dir.join("roi-run").display().to_string()]);
        }
        c.push(Case {
            name: "ROI off the scanned surface",
            args,
            expect: Expect::Error,
            needles: vec!["registration.roi", "does not lie on the scanned surface"],
        });
    }
    // A run that measures nothing: every palpation times out (the mock strategy needs 50 ms).
    c.push(Case {
        name: "every palpation aborted",
        args: vec![
            s("run"),
            mock(),
            s("--set"),
            s("control.max_palpation_s=0.01"),
            s("--out"),
            dir.join("aborts").display().to_string(),
        ],
        expect: Expect::Error,
        needles: vec![
            "5 palpations in a row were aborted",
            "control.max_palpation_s = 0.01 s",
            "control.max_consecutive_aborts",
        ],
    });
    for v in ["0", "-1", "1001", "nan"] {
        c.extend(refused_set(
            "abort budget",
            &format!("control.max_consecutive_aborts={v}"),
            vec!["control.max_consecutive_aborts"],
        ));
    }
    // And the well-formed baseline, so the suite also fails if everything is refused.
    c.push(Case {
        name: "the mock experiment",
        args: vec![
            s("run"),
            mock(),
            s("--out"),
            dir.join("ok").display().to_string(),
        ],
        expect: Expect::Ok,
        needles: vec![],
    });
    c
}

#[test]
fn every_hostile_input_is_refused_cleanly_and_located() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cases = cases(tmp.path());
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let mut failures = Vec::new();
    for case in &cases {
        let ran = run_bounded(&case.args, tmp.path());
        let verdict = if ran.hung {
            "hang"
        } else if ran.code.is_none() {
            "crash (signal)"
        } else if ran.stderr.contains("panicked") {
            "panic"
        } else {
            match (case.expect, ran.code) {
                (Expect::Ok, Some(0)) => "ok",
                (Expect::Error, Some(c)) if c != 0 => {
                    if case.needles.iter().all(|n| ran.stderr.contains(n)) {
                        "ok"
                    } else {
                        "unclear message"
                    }
                }
                (Expect::Error, Some(_)) => "silent accept",
                (Expect::Ok, Some(_)) => "wrongly refused",
                (_, None) => "crash (signal)",
            }
        };
        if verdict != "ok" {
            failures.push(format!(
                "{} ({}): {verdict}\n  expected {:?} with {:?}\n  exit {:?}\n  stderr: {}\n  stdout: {}",
                case.name,
                case.args.join(" "),
                case.expect,
                case.needles,
                ran.code,
                ran.stderr.trim(),
                ran.stdout.trim()
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} hostile cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

#[test]
fn two_runs_never_share_a_directory_and_force_replaces_an_earlier_run() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("run");
    let out_s = out.display().to_string();
    let first = run_bounded(&[s("run"), mock(), s("--out"), out_s.clone()], &root());
    assert_eq!(first.code, Some(0), "{}", first.stderr);
    // The same directory again: refused, and the first run's files are untouched.
    let before = read(&out, "palpations.csv");
    let again = run_bounded(&[s("run"), mock(), s("--out"), out_s.clone()], &root());
    assert_ne!(again.code, Some(0));
    assert!(again.stderr.contains("not empty"), "{}", again.stderr);
    assert_eq!(read(&out, "palpations.csv"), before);
    // --force replaces it with an identical run (virtual clock, same seed).
    let forced = run_bounded(
        &[s("run"), mock(), s("--out"), out_s.clone(), s("--force")],
        &root(),
    );
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert_eq!(read(&out, "palpations.csv"), before);
    // While a run holds the directory's lock, a second run is refused even with --force.
    let lock = std::fs::OpenOptions::new()
        .write(true)
        .open(out.join(seebelow_runtime::rundir::LOCK_FILE))
        .expect("lock file");
    lock.try_lock().expect("lock");
    let locked = run_bounded(
        &[s("run"), mock(), s("--out"), out_s, s("--force")],
        &root(),
    );
    assert_ne!(locked.code, Some(0));
    assert!(
        locked.stderr.contains("another seebelow run"),
        "{}",
        locked.stderr
    );
    drop(lock);
}

#[test]
fn a_hostile_experiment_name_stays_under_runs() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let cfg = extending(
        tmp.path(),
        "escape.toml",
        "[experiment]\nname = \"../../escape\"\n",
    );
    let ran = run_bounded(&[s("run"), cfg.display().to_string()], tmp.path());
    assert_eq!(ran.code, Some(0), "{}", ran.stderr);
    let runs: Vec<_> = std::fs::read_dir(tmp.path().join("runs"))
        .expect("runs/ exists")
        .filter_map(|e| e.ok())
        .collect();
    assert_eq!(runs.len(), 1);
    let name = runs[0].file_name().to_string_lossy().into_owned();
    assert!(name.starts_with("_.._escape-"), "{name}");
    assert!(!tmp.path().join("../escape").exists());
}

#[test]
fn output_into_a_closed_pipe_exits_quietly() {
    let bin = artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX));
    let mut child = Command::new(&bin)
        .arg("schema")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    // Close the read end before the schema is written.
    drop(child.stdout.take());
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.trim().is_empty(), "{stderr}");
}

/// A disk that fills up (here: a file-size limit, `RLIMIT_FSIZE`, which makes writes past it
/// fail with EFBIG as a full disk makes them fail with ENOSPC) fails the run with a message
/// naming the file, and leaves every JSON file whole (and every complete JSONL line and CSV row parseable).
#[cfg(target_os = "linux")]
#[test]
fn a_full_disk_fails_the_run_cleanly_and_leaves_every_json_file_whole() {
    use std::os::unix::process::CommandExt;
    let tmp = tempfile::tempdir().expect("tempdir");
    let bin = artifacts().join(format!("seebelow{}", std::env::consts::EXE_SUFFIX));
    let mut refused = 0;
    for limit in [300u64, 2_000, 8_000, 30_000, 100_000] {
        let out = tmp.path().join(format!("limit-{limit}"));
        let mut cmd = Command::new(&bin);
        cmd.args(["run", &mock(), "--out"])
            .arg(&out)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                let lim = libc::rlimit {
                    rlim_cur: limit,
                    rlim_max: limit,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &lim) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let ran = cmd.output().expect("run");
        let stderr = String::from_utf8_lossy(&ran.stderr);
        assert!(!stderr.contains("panicked"), "limit {limit}: {stderr}");
        let code = ran.status.code();
        assert!(
            code.is_some(),
            "limit {limit}: killed by a signal: {stderr}"
        );
        if code != Some(0) {
            refused += 1;
            assert!(
                stderr.contains("File too large") && stderr.contains(&*out.to_string_lossy()),
                "limit {limit}: the message names neither the fault nor the file: {stderr}"
            );
        }
        if out.is_dir() {
            assert_parseable(&out);
            // summary.json exists from the trial's start and says how far it got; a run that
            // failed earlier (writing config.resolved.toml) never started its trial.
            if !out.join("summary.json").exists() {
                assert!(
                    code != Some(0) && !out.join("events.jsonl").exists(),
                    "limit {limit}"
                );
                continue;
            }
            let summary = read(&out, "summary.json");
            let status: serde_json::Value = serde_json::from_str(&summary).expect("summary");
            let expected = if code == Some(0) {
                &["ok"][..]
            } else {
                &["running", "failed"][..]
            };
            assert!(
                expected.contains(&status["status"].as_str().unwrap_or("")),
                "limit {limit}: exit {code:?} but {summary}"
            );
        }
    }
    assert!(refused >= 3, "only {refused} limits were reached");
}

#[test]
fn a_sweep_never_overwrites_an_earlier_sweep_unasked() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let out = tmp.path().join("sweep");
    let out_s = out.display().to_string();
    let sweep = |force: bool| {
        let mut args = vec![s("sweep"), mock(), s("--out"), out_s.clone()];
        if force {
            args.push(s("--force"));
        }
        run_bounded(&args, &root())
    };
    let first = sweep(false);
    assert_eq!(first.code, Some(0), "{}", first.stderr);
    let trial = out.join("mock").join("trial-000");
    let before = read(&trial, "palpations.csv");
    let again = sweep(false);
    assert_ne!(again.code, Some(0));
    assert!(
        again.stderr.contains("trial-000") && again.stderr.contains("not empty"),
        "{}",
        again.stderr
    );
    assert_eq!(read(&trial, "palpations.csv"), before);
    let forced = sweep(true);
    assert_eq!(forced.code, Some(0), "{}", forced.stderr);
    assert_eq!(read(&trial, "palpations.csv"), before);
}
