//! The run directory's contract: every file validates against its published JSON Schema
//! (`docs/schemas/`, checked by the reference `jsonschema` validator in Python), the published
//! schemas are the ones the code generates, the typed readers read back what was written, and
//! `recording.mcap` loads with the reference `mcap` reader with the CSVs' counts.
//!
//! The Python checks need `.venv` (made by `.ci/run` from `tests/python/requirements.txt`) or
//! `SEEBELOW_PYTHON` naming an interpreter with those packages; without either they are
//! skipped with a message, except under CI (`CI` set), where a missing reader fails.

use std::path::Path;
use std::process::Command;

use seebelow_integration::*;
use seebelow_runtime::records::{self, Event, EventLine, PalpationRow, Status, WaypointRow};

fn check(python: &Path, args: &[&str]) {
    let script = root().join("tests/python/check_run_dir.py");
    let out = Command::new(python)
        .arg(&script)
        .args(args)
        .output()
        .expect("python runs");
    let text = String::from_utf8_lossy(&out.stdout);
    eprintln!("{text}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?}: {text}");
}

/// A short simulator trial (contour following over the hemisphere: two cells on the tumor, one
/// off it) with every record file and the MCAP sink on.
fn sim_trial(out: &Path) {
    run_into(
        "tests/configs/control-hemisphere.toml",
        &[
            "sampler.plugin=mock-sampler",
            "sampler.cells=[220,0,222]",
            "experiment.palpations=3",
            "recorder.mcap=true",
            "recorder.plots=false",
            "recorder.estimate_every_palpation=true",
            // Low enough that the safety stage clamps some commands: safety.jsonl has records.
            "safety.max_command_force_n=6",
        ],
        out,
    )
    .unwrap();
}

#[test]
fn published_schemas_are_the_generated_ones() {
    let dir = root().join("docs/schemas");
    for (file, schema) in records::schemas() {
        let path = dir.join(records::schema_file(file));
        let published = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!(
                "{}: {e}; run `seebelow schema --records docs/schemas`",
                path.display()
            )
        });
        assert_eq!(
            published,
            records::json_file(&schema),
            "{} is stale: run `seebelow schema --records docs/schemas`",
            path.display()
        );
    }
}

#[test]
fn a_simulator_trial_reads_back_typed_and_its_mcap_matches_its_csvs() {
    let out = tempfile::tempdir().unwrap();
    sim_trial(out.path());
    let dir = out.path();
    // Typed readers: what the driver did, in order.
    let summary = records::read_trial(dir).unwrap();
    assert_eq!(summary.status, Status::Ok);
    let counts = summary.counts.expect("counts");
    assert_eq!(counts.palpations, 3);
    let rows: Vec<PalpationRow> = records::read_csv(&dir.join("palpations.csv")).unwrap();
    assert_eq!(rows.len(), 3);
    assert_eq!(counts.hits, 2, "the two cells over the tumor");
    assert_eq!(rows.iter().map(|r| r.ticks).sum::<u64>(), counts.ticks);
    let hits = rows.iter().filter(|r| r.hit == 1).count() as u32;
    assert_eq!(hits, counts.hits);
    let events: Vec<EventLine> = records::read_jsonl(&dir.join("events.jsonl")).unwrap();
    assert!(events.iter().enumerate().all(|(i, e)| e.seq == i as u64));
    let palpated: Vec<u32> = events
        .iter()
        .filter_map(|e| match e.event {
            Event::Palpate { cell, .. } => Some(cell),
            _ => None,
        })
        .collect();
    assert_eq!(palpated, rows.iter().map(|r| r.cell).collect::<Vec<_>>());
    let waypoints: Vec<WaypointRow> = records::read_csv(&dir.join("waypoints.csv")).unwrap();
    assert!(waypoints.windows(2).all(|w| w[0].t_s <= w[1].t_s));
    // A record of another version is refused by name.
    let original = read(dir, "summary.json");
    let other = original.replace("\"schema_version\": 2", "\"schema_version\": 7");
    std::fs::write(dir.join("summary.json"), other).unwrap();
    let e = records::read_trial(dir).unwrap_err().to_string();
    assert!(
        e.contains("schema version 7") && e.contains("reads version 2"),
        "{e}"
    );
    std::fs::write(dir.join("summary.json"), original).unwrap();

    let Some(python) = python_with("jsonschema, mcap", "jsonschema and mcap") else {
        return;
    };
    let schemas = root().join("docs/schemas");
    check(
        &python,
        &[
            "schemas",
            &dir.display().to_string(),
            &schemas.display().to_string(),
        ],
    );
    check(&python, &["mcap", &dir.display().to_string()]);
}

#[test]
fn merge_refuses_trials_of_mixed_record_versions() {
    let sweep = tempfile::tempdir().unwrap();
    let sweep_dir = path("tests/configs/sweep");
    let out = cli(&[
        "sweep",
        sweep_dir.to_str().unwrap(),
        "--out",
        sweep.path().to_str().unwrap(),
    ]);
    assert_ok(&out);
    let merged = tempfile::tempdir().unwrap();
    let merge = |dirs: &[&Path]| {
        let mut args = vec!["merge".to_string()];
        args.extend(dirs.iter().map(|d| d.display().to_string()));
        args.extend(["--out".into(), merged.path().display().to_string()]);
        cli(&args.iter().map(String::as_str).collect::<Vec<_>>())
    };
    assert_ok(&merge(&[sweep.path()]));
    let typed: records::TrialRecord =
        records::read_json(&sweep.path().join("b-farthest/trial-000/summary.json")).unwrap();
    assert_eq!(typed.status, Status::Ok);
    // One trial written by a future seebelow (version 3): merge names both versions.
    let trial = sweep.path().join("b-farthest/trial-001/summary.json");
    let text = std::fs::read_to_string(&trial).unwrap();
    std::fs::write(
        &trial,
        text.replace("\"schema_version\": 2", "\"schema_version\": 3"),
    )
    .unwrap();
    let out = merge(&[sweep.path()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("different record schema versions")
            && err.contains("version 2")
            && err.contains("version 3")
            && err.contains("trial-001"),
        "{err}"
    );
}
