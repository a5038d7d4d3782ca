//! The learned sampler `rl` end to end through the `seebelow` binary: listed as a plugin,
//! swapped in by one config line, clear errors for bad weights files, reproducible training on
//! the smoke config, and the held-out comparison's output.

use seebelow_integration::*;
use seebelow_runtime::records;

fn text(out: &std::process::Output) -> (String, String) {
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn rl_is_listed_with_its_default_weights() {
    let out = cli(&[
        "plugins",
        "--plugin-path",
        artifacts().to_str().unwrap(),
        "--defaults",
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stderr}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with("rl "))
        .unwrap_or_else(|| panic!("rl not listed:\n{stdout}"));
    assert!(
        line.contains("sampler") && line.contains("libseebelow_plugin_rl"),
        "{line}"
    );
    assert!(
        stdout.contains("weights = \"plugins/rl/weights/default.toml\""),
        "{stdout}"
    );
}

#[test]
fn one_config_line_swaps_rl_in_and_it_runs_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let out = cli(&[
        "run",
        "configs/sim-hemisphere.toml",
        "--set",
        "sampler.plugin=rl",
        "--set",
        "experiment.palpations=4",
        "--set",
        "recorder.plots=false",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    let prov: records::Provenance =
        records::read_json(&dir.path().join("provenance.json")).unwrap();
    let sampler = prov.plugins.iter().find(|p| p.role == "sampler").unwrap();
    assert_eq!(sampler.plugin, "rl");
    let summary = records::read_trial(dir.path()).unwrap();
    assert_eq!(summary.status, records::Status::Ok, "{summary:?}");
    let counts = summary.counts.clone().unwrap();
    assert_eq!(counts.palpations, 4);
    // The first palpation (search phase, no initial random design) is the ROI's centre
    // cell, (10, 10) of the 20 × 20 grid or one of its equally central neighbours.
    let rows = csv_rows(dir.path(), "palpations.csv");
    let (u, v): (i64, i64) = (rows[0][2].parse().unwrap(), rows[0][3].parse().unwrap());
    assert!(
        (9..=10).contains(&u) && (9..=10).contains(&v),
        "first cell ({u}, {v})"
    );
    // The hemisphere is under the centre: it is found, so there is a reconstruction to score.
    assert!(counts.hits >= 1, "{summary:?}");
    assert!(
        summary
            .evaluation
            .is_some_and(|e| e.world.fscore.is_finite())
    );
}

#[test]
fn missing_or_malformed_weights_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.toml");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "format = \"seebelow-rl-policy\"\nversion = 1\n[policy]\nfeatures = [\"p_tumor\"]\nlinear = [1.0, 2.0]\n").unwrap();
    for (file, needle) in [
        (&missing, "cannot read"),
        (&bad, "`linear`: has 2 values, expected 1"),
    ] {
        let out = cli(&[
            "check",
            "configs/sim-hemisphere.toml",
            "--set",
            "sampler.plugin=rl",
            "--set",
            &format!("sampler.weights=\"{}\"", file.display()),
        ]);
        let (_, stderr) = text(&out);
        assert!(!out.status.success());
        assert!(stderr.contains("sampler.weights"), "{stderr}");
        assert!(stderr.contains(&file.display().to_string()), "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
    }
}

#[test]
fn smoke_training_is_reproducible_and_writes_its_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a");
    let b = dir.path().join("b");
    for out in [&a, &b] {
        let o = cli(&[
            "train-sampler",
            "configs/train/rl-smoke.toml",
            "--out",
            out.to_str().unwrap(),
        ]);
        let (stdout, stderr) = text(&o);
        assert!(o.status.success(), "{stdout}\n{stderr}");
        assert!(stdout.contains("generation   1:"), "{stdout}");
    }
    let wa = std::fs::read(a.join("weights.toml")).unwrap();
    let wb = std::fs::read(b.join("weights.toml")).unwrap();
    assert_eq!(
        wa, wb,
        "same config and seed, same weights file byte for byte"
    );
    let w = String::from_utf8(wa).unwrap();
    assert!(w.contains("format = \"seebelow-rl-policy\""), "{w}");
    assert!(
        w.contains("features = [\"p_tumor\", \"d_palpated\", \"ln_coverage\"]"),
        "{w}"
    );
    let png = std::fs::read(a.join("learning_curve.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let report: serde_json::Value =
        serde_json::from_str(&read(&a, "training_report.json")).unwrap();
    assert_eq!(report["seed"], 3);
    assert_eq!(report["generations"].as_array().unwrap().len(), 2);
    assert_eq!(report["selection"].as_array().unwrap().len(), 3);
    // 2 generations × 3 candidates × 1 episode + 3 selection episodes.
    assert_eq!(report["episodes"], 9);
    // A different seed gives different weights (the optimiser's draws depend on it).
    let c = dir.path().join("c");
    let o = cli(&[
        "train-sampler",
        "configs/train/rl-smoke.toml",
        "--set",
        "train.seed=4",
        "--set",
        "train.generations=1",
        "--set",
        "train.validation_episodes=0",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o).1);
    assert_ne!(std::fs::read(c.join("weights.toml")).unwrap(), wb);

    // The held-out comparison with these weights writes its table.
    let e = dir.path().join("heldout");
    let o = cli(&[
        "eval-sampler",
        "configs/train/rl-smoke.toml",
        "--weights",
        a.join("weights.toml").to_str().unwrap(),
        "--out",
        e.to_str().unwrap(),
    ]);
    let (stdout, stderr) = text(&o);
    assert!(o.status.success(), "{stdout}\n{stderr}");
    let md = read(&e, "heldout.md");
    assert!(
        md.contains("| `rl` |") && md.contains("| `random` |"),
        "{md}"
    );
    let json: serde_json::Value = serde_json::from_str(&read(&e, "heldout.json")).unwrap();
    assert_eq!(json["rows"].as_array().unwrap().len(), 2);
    assert_eq!(json["phantoms"].as_array().unwrap().len(), 1);
}

#[test]
fn bad_training_configs_name_their_key() {
    let dir = tempfile::tempdir().unwrap();
    for (set, needle) in [
        ("train.elite=9", "train.elite"),
        (
            "train.features=[\"p_tumour\"]",
            "unknown feature `p_tumour`",
        ),
        ("train.typo=1", "unknown field `typo`"),
        ("heldout.seed=3", "heldout.seed must differ"),
    ] {
        let o = cli(&[
            "train-sampler",
            "configs/train/rl-smoke.toml",
            "--set",
            set,
            "--out",
            dir.path().to_str().unwrap(),
        ]);
        let (_, stderr) = text(&o);
        assert!(!o.status.success(), "{set}");
        assert!(
            stderr.contains("rl-smoke.toml") && stderr.contains(needle),
            "{set}: {stderr}"
        );
    }
}
