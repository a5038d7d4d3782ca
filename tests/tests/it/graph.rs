//! Whole actor graphs from TOML, with the mock plugins loaded through the real loader.

use seebelow_integration::*;
use sha2::Digest;

#[test]
fn a_palpation_cycle_sends_its_messages_in_order() {
    let out = tempfile::tempdir().unwrap();
    let summary = run_into("configs/mock.toml", &[], out.path()).unwrap();
    assert_eq!(summary.trials.len(), 1);
    assert_eq!(summary.trials[0].counts.palpations, 12);
    let mut expected = vec!["capture".to_string(), "register".to_string()];
    for _ in 0..12 {
        expected.extend(["propose", "palpate", "observe"].map(String::from));
    }
    expected.extend(["estimate", "locate", "reconstruct", "reconstruct"].map(String::from));
    assert_eq!(events(out.path()), expected);
    // seq numbers are consecutive from 0
    for (i, line) in read(out.path(), "events.jsonl").lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["seq"], i as u64);
    }
}

#[test]
fn the_reconstructor_receives_exactly_the_waypoints_of_the_hit_palpations() {
    let out = tempfile::tempdir().unwrap();
    run_into(
        "configs/mock.toml",
        &[
            "reconstructor.record_input=true",
            "sampler.stride=1",
            "experiment.palpations=40",
        ],
        out.path(),
    )
    .unwrap();
    let hits: Vec<String> = csv_rows(out.path(), "palpations.csv")
        .into_iter()
        .filter(|r| r[5] == "1")
        .map(|r| r[0].clone())
        .collect();
    assert!(!hits.is_empty(), "the scripted sweep crosses the disc");
    // Compared as numbers: the two files format floats differently.
    let xyz = |fields: &[&str]| -> Vec<f64> { fields.iter().map(|f| f.parse().unwrap()).collect() };
    let expected: Vec<Vec<f64>> = csv_rows(out.path(), "waypoints.csv")
        .into_iter()
        .filter(|r| hits.contains(&r[0]))
        .map(|r| xyz(&[&r[2], &r[3], &r[4]]))
        .collect();
    let got: Vec<Vec<f64>> = read(out.path(), "mock_reconstructor_input.csv")
        .lines()
        .map(|l| xyz(&l.split(',').collect::<Vec<_>>()))
        .collect();
    assert_eq!(got, expected);
    // 50 ticks per palpation, a waypoint every 10 ticks
    assert_eq!(got.len(), hits.len() * 5);
}

#[test]
fn identical_config_and_seed_give_byte_identical_outputs() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let set = ["experiment.trials=3"];
    run_into("configs/mock.toml", &set, a.path()).unwrap();
    run_into("configs/mock.toml", &set, b.path()).unwrap();
    let mut compared = 0;
    for trial in ["", "trial-000", "trial-001", "trial-002"] {
        let da = a.path().join(trial);
        for entry in std::fs::read_dir(&da).unwrap() {
            let entry = entry.unwrap();
            if entry.file_type().unwrap().is_dir() || entry.file_name() == "timing.json" {
                continue;
            }
            let name = entry.file_name();
            let x = std::fs::read(da.join(&name)).unwrap();
            let y = std::fs::read(b.path().join(trial).join(&name)).unwrap();
            assert!(x == y, "{trial}/{} differs", name.to_string_lossy());
            compared += 1;
        }
    }
    assert!(compared > 30, "compared only {compared} files");
}

#[test]
fn trials_get_distinct_seeds() {
    let out = tempfile::tempdir().unwrap();
    let s = run_into("configs/mock.toml", &["experiment.trials=2"], out.path()).unwrap();
    assert_ne!(s.trials[0].seed, s.trials[1].seed);
    assert!(out.path().join("trial-001/palpations.csv").exists());
}

#[test]
fn a_config_line_swaps_the_sampler_without_rebuilding_core() {
    let scripted = tempfile::tempdir().unwrap();
    let farthest = tempfile::tempdir().unwrap();
    run_into("configs/mock.toml", &[], scripted.path()).unwrap();
    run_into(
        "configs/mock.toml",
        &["sampler.plugin=farthest-point"],
        farthest.path(),
    )
    .unwrap();
    let cells = |d: &std::path::Path| -> Vec<String> {
        csv_rows(d, "palpations.csv")
            .into_iter()
            .map(|r| r[1].clone())
            .collect()
    };
    // The scripted sampler walks every 5th cell; farthest-point starts at the centre of the
    // 11×11 lattice (u = v = 5, cell 60) and then jumps to a corner.
    assert_eq!(cells(scripted.path())[..3], ["0", "5", "10"]);
    let f = cells(farthest.path());
    assert_eq!(f[0], "60");
    assert!(["0", "10", "110", "120"].contains(&f[1].as_str()), "{f:?}");
    // Neither sampler has a model: their summaries have no `sampler_model`.
    for d in [scripted.path(), farthest.path()] {
        let summary: serde_json::Value = serde_json::from_str(&read(d, "summary.json")).unwrap();
        assert_eq!(summary["status"], "ok", "{summary}");
        assert!(summary.get("sampler_model").is_none(), "{summary}");
    }
    let prov = read(farthest.path(), "provenance.json");
    assert!(prov.contains("\"plugin\": \"farthest-point\""), "{prov}");
    // Each library's hash is the sha256 of the file that was loaded.
    let prov: serde_json::Value = serde_json::from_str(&prov).unwrap();
    let plugins = prov["plugins"].as_array().unwrap();
    assert_eq!(plugins.len(), 7, "{prov}");
    for p in plugins {
        let file = artifacts().join(p["library_file"].as_str().unwrap());
        // The path recorded is the absolute path of that same file.
        let path = std::path::PathBuf::from(p["library_path"].as_str().unwrap());
        assert!(path.is_absolute(), "{p}");
        assert_eq!(path.canonicalize().unwrap(), file.canonicalize().unwrap());
        let bytes = std::fs::read(&file).unwrap();
        let hex: String = sha2::Sha256::digest(&bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect();
        assert_eq!(p["library_sha256"].as_str(), Some(hex.as_str()), "{p}");
    }
}

#[test]
fn cli_lists_plugins_checks_and_runs_the_mock_graph() {
    let out = cli(&["plugins", "--plugin-path", artifacts().to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success());
    for (name, role) in [
        ("mock-scene", "scene source"),
        ("mock-force", "force sensor"),
        ("mock-robot", "robot"),
        ("mock-registration", "registration"),
        ("mock-sampler", "sampler"),
        ("mock-strategy", "palpation strategy"),
        ("mock-reconstructor", "reconstructor"),
        ("farthest-point", "sampler"),
    ] {
        let line = text
            .lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("{name} missing:\n{text}"));
        assert!(line.contains(role), "{line}");
    }
    let out = cli(&["check", "configs/mock.toml"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let dir = tempfile::tempdir().unwrap();
    let out = cli(&[
        "run",
        "configs/mock.toml",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stdout.contains(&format!("run directory: {}", dir.path().display())),
        "{stdout}"
    );
    // plugin log lines come through the host's tracing output
    assert!(stderr.contains("mock scene: 441 points"), "{stderr}");
}

#[test]
fn schema_is_json_and_describes_the_experiment_table() {
    let out = cli(&["schema"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["properties"]["experiment"].is_object(), "{v}");
    assert!(
        v["required"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r == "sampler")
    );
}

#[test]
fn docs_show_the_example_plugin_verbatim() {
    let doc = read(&root(), "docs/plugins.md");
    for file in [
        "plugins/farthest-point/src/lib.rs",
        "plugins/farthest-point/Cargo.toml",
        "plugins/farthest-point/tests/conformance.rs",
    ] {
        let src = read(&root(), file);
        assert!(
            doc.contains(&src),
            "docs/plugins.md is out of date with {file}"
        );
    }
}

#[test]
fn sharded_sweeps_merge_into_the_same_summary_as_one_sweep() {
    let whole = tempfile::tempdir().unwrap();
    let parts = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
    let sweep_dir = path("tests/configs/sweep");
    let out = cli(&[
        "sweep",
        sweep_dir.to_str().unwrap(),
        "--out",
        whole.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (k, p) in parts.iter().enumerate() {
        let shard = format!("{}/2", k + 1);
        let out = cli(&[
            "sweep",
            sweep_dir.to_str().unwrap(),
            "--shard",
            &shard,
            "--out",
            p.path().to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // 5 trials dealt round-robin: shard 1 gets items 0, 2, 4 and shard 2 gets 1, 3.
    let count = |d: &std::path::Path| {
        ["a-scripted", "b-farthest"]
            .iter()
            .map(|v| {
                std::fs::read_dir(d.join(v))
                    .map(|r| r.filter(|e| e.as_ref().unwrap().path().is_dir()).count())
                    .unwrap_or(0)
            })
            .sum::<usize>()
    };
    assert_eq!((count(parts[0].path()), count(parts[1].path())), (3, 2));
    let merged = tempfile::tempdir().unwrap();
    let out = cli(&[
        "merge",
        parts[0].path().to_str().unwrap(),
        parts[1].path().to_str().unwrap(),
        "--out",
        merged.path().to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        read(whole.path(), "summary.md"),
        read(merged.path(), "summary.md")
    );
    assert_eq!(
        read(whole.path(), "summary.json"),
        read(merged.path(), "summary.json")
    );
    let md = read(whole.path(), "summary.md");
    assert!(
        md.contains("| a-scripted | mock-sampler | mock-strategy | 12 | 3 |"),
        "{md}"
    );
    assert!(
        md.contains("| b-farthest | farthest-point | mock-strategy | 12 | 2 |"),
        "{md}"
    );
    assert!(
        md.contains("| 0.50 | 0.75 |"),
        "reference numbers are quoted: {md}"
    );
    assert!(!md.contains("never-run"));
}

#[test]
fn jobs_bounds_the_trial_workers_and_changes_no_result() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |jobs: Option<&str>, name: &str| {
        let out = tmp.path().join(name);
        let mut args = vec![
            "run",
            "configs/mock.toml",
            "--set",
            "experiment.trials=3",
            "--out",
            out.to_str().unwrap(),
        ];
        if let Some(j) = jobs {
            args.extend(["--jobs", j]);
        }
        let o = cli(&args);
        assert_ok(&o);
        let timing: serde_json::Value = serde_json::from_str(&read(&out, "timing.json")).unwrap();
        (out, timing["workers"].as_u64().unwrap())
    };
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let (one, w1) = run(Some("1"), "one");
    let (all, w) = run(None, "all");
    let (two, w2) = run(Some("2"), "two");
    assert_eq!((w1, w, w2), (1, cores.min(3), 2));
    // Trials are seeded per trial: how many run at once changes nothing they write.
    for t in 0..3 {
        let trial = format!("trial-{t:03}");
        let rows = |d: &std::path::Path| read(&d.join(&trial), "palpations.csv");
        assert_eq!(rows(&one), rows(&all));
        assert_eq!(rows(&one), rows(&two));
    }
    let zero = cli(&["run", "configs/mock.toml", "--jobs", "0"]);
    assert!(!zero.status.success());
    assert!(String::from_utf8_lossy(&zero.stderr).contains("--jobs"));
}

/// A stand-in for Slurm's `sbatch`: runs the script at once (an array's tasks one after
/// another, with Slurm's variables set), logs each submission and prints a job id.
const FAKE_SBATCH: &str = r#"#!/bin/bash
set -euo pipefail
dep=""; script=""
for a in "$@"; do
  case "$a" in
    --parsable) ;;
    --dependency=*) dep="${a#--dependency=}" ;;
    *) script="$a" ;;
  esac
done
echo "${dep:-none} $(basename "$script")" >> "$FAKE_SBATCH_LOG"
id=$((4240 + $(wc -l < "$FAKE_SBATCH_LOG")))
range=$(sed -n 's/^#SBATCH --array=//p' "$script")
cpus=$(sed -n 's/^#SBATCH --cpus-per-task=//p' "$script")
if [ -n "$range" ]; then
  for k in $(seq "${range%-*}" "${range#*-}"); do
    SLURM_ARRAY_TASK_ID=$k SLURM_ARRAY_TASK_COUNT=${range#*-} SLURM_CPUS_PER_TASK=$cpus \
      bash "$script" > /dev/null
  done
else
  SLURM_CPUS_PER_TASK=$cpus bash "$script" > /dev/null
fi
echo "$id"
"#;

#[cfg(unix)]
#[test]
fn emitted_slurm_jobs_run_the_shards_then_merge_into_the_unsharded_summary() {
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::tempdir().unwrap();
    let sweep_dir = path("tests/configs/sweep");
    let whole = tmp.path().join("whole");
    let o = cli(&[
        "sweep",
        sweep_dir.to_str().unwrap(),
        "--out",
        whole.to_str().unwrap(),
    ]);
    assert_ok(&o);

    // A directory with a space: every path in the scripts must be quoted.
    let jobs = tmp.path().join("slurm jobs");
    let out = tmp.path().join("merged sweep");
    let o = cli(&[
        "sweep",
        sweep_dir.to_str().unwrap(),
        "--emit-slurm",
        jobs.to_str().unwrap(),
        "--shards",
        "2",
        "--jobs",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_ok(&o);
    assert!(!out.exists(), "emitting runs nothing");
    let array = read(&jobs, "sweep.sbatch");
    assert!(array.contains("#SBATCH --array=1-2\n"), "{array}");
    assert!(array.contains("#SBATCH --cpus-per-task=1\n"), "{array}");

    let bin = tmp.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::fs::write(bin.join("sbatch"), FAKE_SBATCH).unwrap();
    std::fs::set_permissions(bin.join("sbatch"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let log = tmp.path().join("sbatch.log");
    let path_var = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let submitted = std::process::Command::new("bash")
        .arg(jobs.join("submit.sh"))
        .env("PATH", path_var)
        .env("FAKE_SBATCH_LOG", &log)
        .output()
        .unwrap();
    assert_ok(&submitted);
    // The array first, then the merge, held until the array succeeded.
    assert_eq!(
        read(tmp.path(), "sbatch.log"),
        "none sweep.sbatch\nafterok:4241 merge.sbatch\n"
    );
    for k in ["1", "2"] {
        assert!(out.join("shards").join(k).join("a-scripted").is_dir());
    }
    for f in ["summary.md", "summary.json"] {
        assert_eq!(read(&whole, f), read(&out, f), "{f}");
    }
    // A variant `sweep` would refuse is refused before any script is written.
    let bad = cli(&[
        "sweep",
        sweep_dir.to_str().unwrap(),
        "--emit-slurm",
        tmp.path().join("bad").to_str().unwrap(),
        "--shards",
        "2",
        "--set",
        "safety.hard_force_limit_n=nan",
    ]);
    assert!(!bad.status.success());
    assert!(!tmp.path().join("bad").exists());
}

#[test]
fn a_gp_sampler_records_the_model_behind_its_final_estimate_in_the_summary() {
    let out = tempfile::tempdir().unwrap();
    // bo-ei on the mock graph, with length-scale bounds of its own and a refit every 3
    // palpations, so the fitted ℓ must land inside [2, 20] mm.
    let set = [
        "sampler.plugin=bo-ei",
        "sampler.n_initial=4",
        "sampler.gp.refit_every=3",
        "sampler.gp.length_scale_bounds=[0.002, 0.02]",
        "experiment.palpations=16",
    ];
    let run = run_into("configs/mock.toml", &set, out.path()).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    eprintln!("sampler_model: {}", summary["sampler_model"]);
    assert_eq!(summary["status"], "ok", "{summary}");
    let model = summary["sampler_model"]
        .as_object()
        .expect("a sampler_model");
    let value = |name: &str| {
        model
            .get(name)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("no finite {name} in {model:?}"))
    };
    let mut names: Vec<&str> = model.keys().map(String::as_str).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        [
            "gp.length_scale_m",
            "gp.log_marginal_likelihood",
            "gp.noise_var_normalised",
            "gp.observations",
            "gp.signal_var_normalised",
            "gp.target_mean_n_per_m",
            "gp.target_scale_n_per_m",
        ]
    );
    for name in &names {
        assert!(value(name).is_finite(), "{name}");
    }
    let l = value("gp.length_scale_m");
    assert!((0.002..=0.02).contains(&l), "ℓ = {l} m");
    // The defaults' bounds of the other two, and every palpation in the model.
    assert!((0.1..=10.0).contains(&value("gp.signal_var_normalised")));
    assert!((1e-4..=0.5).contains(&value("gp.noise_var_normalised")));
    let palpations = run.trials[0].counts.palpations;
    assert_eq!(value("gp.observations"), f64::from(palpations));
    // The mean of the targets is the mean stiffness of palpations.csv (N/m).
    let rows = csv_rows(out.path(), "palpations.csv");
    let text = read(out.path(), "palpations.csv");
    let col = text
        .lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .position(|h| h == "stiffness_n_per_m")
        .expect("a stiffness column");
    let k: Vec<f64> = rows.iter().map(|r| r[col].parse().unwrap()).collect();
    assert_eq!(k.len() as u32, palpations);
    let mean = k.iter().sum::<f64>() / k.len() as f64;
    let m = value("gp.target_mean_n_per_m");
    assert!(
        (m - mean).abs() <= 1e-6 * mean.abs().max(1.0),
        "{m} vs {mean}"
    );
    // The run's summary carries the same values, and so does the record read back.
    let record = seebelow_runtime::records::read_trial(out.path()).unwrap();
    assert_eq!(record.sampler_model, run.trials[0].sampler_model);
    assert_eq!(record.sampler_model.get("gp.length_scale_m"), Some(&l));
}
