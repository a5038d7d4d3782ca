//! `[recorder] rerun = true`: a clear located error in a build without the `rerun` feature, and
//! with it (`bash .ci/run-extended`: the `rerun` profile, with the default build's plugins) a
//! `recording.rrd` whose decoded contents match the trial's CSV files.

use std::path::Path;

use seebelow_integration::*;
use seebelow_runtime::config::RERUN_SUPPORTED;

/// A config extending the mock experiment that turns the Rerun recording on at line 3, column 1.
fn rerun_config(dir: &Path) -> std::path::PathBuf {
    let p = dir.join("x.toml");
    let base = path("configs/mock.toml");
    std::fs::write(
        &p,
        format!(
            "extends = {:?}\n[recorder]\nrerun = true\n",
            base.display().to_string()
        ),
    )
    .unwrap();
    p
}

#[test]
fn recorder_rerun_is_refused_with_a_located_error_unless_built_with_the_feature() {
    let dir = tempfile::tempdir().unwrap();
    let p = rerun_config(dir.path());
    let loaded = seebelow_runtime::Experiment::load(&p, &[]);
    if RERUN_SUPPORTED {
        assert!(loaded.unwrap().recorder.rerun);
        return;
    }
    let err = loaded.unwrap_err().to_string();
    assert!(err.contains("x.toml:3:1"), "{err}");
    assert!(err.contains("recorder.rerun"), "{err}");
    assert!(err.contains("built without Rerun support"), "{err}");
    assert!(
        err.contains("cargo build --release -p seebelow-cli --features rerun"),
        "{err}"
    );
    // The same through `--set`, which is located at the override; the default stays off.
    let err = load("configs/mock.toml", &["recorder.rerun=true"])
        .expect_err("refused")
        .to_string();
    assert!(err.contains("--set recorder.rerun=true"), "{err}");
    assert!(!load("configs/mock.toml", &[]).unwrap().recorder.rerun);
}

#[cfg(feature = "rerun")]
mod recording {
    use std::collections::{BTreeMap, BTreeSet};
    use std::path::Path;

    use re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    use seebelow_integration::*;

    /// Per entity path: rows logged, whether static, and the timelines seen.
    #[derive(Default, Debug)]
    struct Entity {
        rows: usize,
        is_static: bool,
        timelines: BTreeSet<String>,
        /// Raw values of the `sim_time` timeline (ns).
        sim_time_ns: Vec<i64>,
        /// Raw values of the `palpation` timeline.
        palpation: Vec<i64>,
    }

    fn decode(path: &Path) -> BTreeMap<String, Entity> {
        let file = std::fs::File::open(path).unwrap();
        let mut out: BTreeMap<String, Entity> = BTreeMap::new();
        for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
            let LogMsg::ArrowMsg(_, arrow) = msg.unwrap() else {
                continue;
            };
            let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
            let e = out.entry(chunk.entity_path().to_string()).or_default();
            e.rows += chunk.num_rows();
            e.is_static |= chunk.is_static();
            for (name, column) in chunk.timelines() {
                e.timelines.insert(name.to_string());
                match name.as_str() {
                    "sim_time" => e.sim_time_ns.extend_from_slice(column.times_raw()),
                    "palpation" => e.palpation.extend_from_slice(column.times_raw()),
                    _ => {}
                }
            }
        }
        out
    }

    #[test]
    fn the_recording_holds_the_scene_every_palpation_and_the_reconstruction() {
        let out = tempfile::tempdir().unwrap();
        let summary = run_into(
            "configs/mock.toml",
            &[
                "recorder.rerun=true",
                "recorder.estimate_every_palpation=true",
            ],
            out.path(),
        )
        .unwrap();
        let n = summary.trials[0].counts.palpations as usize;
        assert_eq!(n, 12);

        let rrd = out.path().join("recording.rrd");
        let bytes = std::fs::read(&rrd).unwrap();
        assert!(bytes.len() > 4096, "only {} bytes", bytes.len());
        assert_eq!(&bytes[..4], b"RRF2", "RRD magic");
        eprintln!(
            "recording.rrd of {n} mock palpations: {} bytes",
            bytes.len()
        );

        let entities = decode(&rrd);
        let names: Vec<&str> = entities.keys().map(String::as_str).collect();
        for e in [
            "/world",
            "/world/scan",
            "/world/grid",
            "/world/grid/normals",
            "/world/probe",
            "/world/estimate",
            "/world/reconstruction",
            "/world/reconstruction_points",
            "/plots/stiffness_n_per_m",
            "/summary",
        ] {
            assert!(entities.contains_key(e), "{e} missing from {names:?}");
        }
        assert!(entities["/world"].is_static, "view coordinates are static");

        // One palpation entity per row of palpations.csv, numbered as there.
        let rows = csv_rows(out.path(), "palpations.csv");
        assert_eq!(rows.len(), n);
        let expected: BTreeSet<String> = rows.iter().map(|r| r[0].clone()).collect();
        let palpations: BTreeSet<String> = names
            .iter()
            .filter_map(|e| e.strip_prefix("/world/palpations/"))
            .filter_map(|rest| rest.split('/').next())
            .map(str::to_string)
            .collect();
        assert_eq!(palpations, expected);
        for row in &rows {
            let e = &entities[&format!("/world/palpations/{}/trajectory", row[0])];
            assert_eq!(e.rows, 1);
            // Rerun adds its own wall-clock `log_time` to every row.
            let want: BTreeSet<String> = ["log_time", "palpation", "sim_time"]
                .map(String::from)
                .into();
            assert_eq!(e.timelines, want);
            assert_eq!(e.palpation, vec![row[0].parse::<i64>().unwrap()]);
        }

        // The probe entity has one row per waypoint, stamped with the waypoint's clock time.
        let waypoints = csv_rows(out.path(), "waypoints.csv");
        let probe = &entities["/world/probe"];
        assert_eq!(probe.rows, waypoints.len());
        let mut want_ns: Vec<i64> = waypoints
            .iter()
            .map(|w| (w[1].parse::<f64>().unwrap() * 1e9).round() as i64)
            .collect();
        let mut got_ns = probe.sim_time_ns.clone();
        want_ns.sort_unstable();
        got_ns.sort_unstable();
        assert_eq!(got_ns.len(), want_ns.len());
        for (g, w) in got_ns.iter().zip(&want_ns) {
            assert!((g - w).abs() <= 1, "sim_time {g} ns vs waypoint {w} ns");
        }

        // An estimate after every palpation (at 0..n-1) and the final one at n.
        let mut steps = entities["/world/estimate"].palpation.clone();
        steps.sort_unstable();
        assert_eq!(steps, (0..=n as i64).collect::<Vec<_>>());
        // The reconstruction is logged once, at the end of the palpation timeline.
        assert_eq!(entities["/world/reconstruction"].palpation, vec![n as i64]);
        // Mock has no world, so no ground truth.
        assert!(!entities.contains_key("/world/ground_truth"));

        // The summary still says the trial went well.
        let s: serde_json::Value = serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
        assert_eq!(s["status"], "ok");
    }

    #[test]
    fn a_world_with_a_tumor_records_its_ground_truth_mesh() {
        let out = tempfile::tempdir().unwrap();
        run_into(
            "configs/sim-hemisphere.toml",
            &[
                "recorder.rerun=true",
                "recorder.plots=false",
                "experiment.palpations=2",
            ],
            out.path(),
        )
        .unwrap();
        let rrd = out.path().join("recording.rrd");
        let size = std::fs::metadata(&rrd).unwrap().len();
        eprintln!("recording.rrd of 2 simulated palpations: {size} bytes");
        let entities = decode(&rrd);
        let gt = entities.get("/world/ground_truth").expect("ground truth");
        assert_eq!(gt.rows, 1);
        assert_eq!(gt.palpation, vec![0], "logged before the first palpation");
        for e in [
            "/world/palpations/0/trajectory",
            "/world/palpations/1/trajectory",
        ] {
            assert!(entities.contains_key(e), "{e}");
        }
        assert!(!entities.contains_key("/world/palpations/2/trajectory"));
    }

    #[test]
    fn a_recording_that_cannot_be_written_fails_the_trial_naming_it() {
        let out = tempfile::tempdir().unwrap();
        // `recording.rrd` is a directory: the recording cannot even be created. (`run` refuses
        // a directory that holds files, so the trial is run directly.)
        std::fs::create_dir(out.path().join("recording.rrd")).unwrap();
        let exp = load("configs/mock.toml", &["recorder.rerun=true"]).unwrap();
        let resolved = seebelow_runtime::experiment::resolve(&exp, &[artifacts()]).unwrap();
        let err = seebelow_runtime::experiment::run_trial(&exp, &resolved, 0, out.path(), None)
            .expect_err("the trial fails")
            .to_string();
        assert!(err.contains("recording.rrd"), "{err}");
    }
}
