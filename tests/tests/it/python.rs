//! The `python` sampler through the real loader: the scikit-learn example runs an experiment
//! end to end (the `seebelow` binary), and a Python exception, an invalid cell and a
//! wrong-shaped estimate each stop the run with one located error (in-process runs, which
//! load the plugin the same way).

use std::path::{Path, PathBuf};

use seebelow_integration::*;
use seebelow_runtime::records;

/// The virtual environment with NumPy and scikit-learn (`.ci/run` makes `.venv`), as its
/// `sys.prefix`; `None` (skipped) outside CI when there is none.
fn venv() -> Option<PathBuf> {
    let python = python_with(
        "numpy, sklearn",
        "NumPy and scikit-learn (the python sampler)",
    )?;
    let out = std::process::Command::new(&python)
        .args(["-c", "import sys; print(sys.prefix)"])
        .output()
        .unwrap();
    Some(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

/// Runs `code` with the venv's Python and returns what it printed.
fn python(venv: &Path, code: &str) -> String {
    let out = std::process::Command::new(venv.join("bin/python"))
        .args(["-c", code])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

#[test]
fn the_sklearn_example_runs_an_experiment_end_to_end() {
    let Some(venv) = venv() else { return };
    let dir = tempfile::tempdir().unwrap();
    let venv_set = format!("sampler.venv={}", venv.display());
    let out = cli(&[
        "run",
        "configs/sim-hemisphere.toml",
        "--set",
        "sampler.plugin=python",
        "--set",
        "sampler.module=examples/python/sklearn_sampler.py",
        "--set",
        "sampler.class=SklearnEI",
        "--set",
        &venv_set,
        "--set",
        "sampler.kwargs.n_initial=3",
        "--set",
        "experiment.palpations=6",
        "--set",
        "recorder.plots=false",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_ok(&out);
    let d = dir.path();
    let summary = records::read_trial(d).unwrap();
    assert_eq!(summary.status, records::Status::Ok, "{summary:?}");
    assert_eq!(summary.counts.clone().unwrap().palpations, 6);
    let prov: records::Provenance = records::read_json(&d.join("provenance.json")).unwrap();
    let sampler = prov.plugins.iter().find(|p| p.role == "sampler").unwrap();
    assert_eq!(sampler.plugin, "python");
    assert_eq!(
        sampler.library_file.as_deref(),
        Some("libseebelow_plugin_python.so")
    );

    // What was palpated is what was proposed.
    let cells: Vec<u32> = csv_rows(d, "palpations.csv")
        .iter()
        .map(|r| r[1].parse().unwrap())
        .collect();
    let proposed: Vec<u32> = read(d, "events.jsonl")
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["event"] == "propose")
        .map(|v| v["cell"].as_u64().unwrap() as u32)
        .collect();
    assert_eq!(cells, proposed);
    // Every proposal is a valid cell, none twice.
    let grid = csv_rows(d, "grid.csv");
    let valid: Vec<u32> = grid
        .iter()
        .filter(|r| r[3] == "1")
        .map(|r| r[0].parse().unwrap())
        .collect();
    for c in &cells {
        assert!(valid.contains(c), "cell {c} is not valid");
    }
    let mut distinct = cells.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), cells.len(), "{cells:?}");

    // The first three are the random design: NumPy's Generator, seeded with the sampler's
    // seed, choosing among the valid cells not yet palpated (computed here independently).
    let seed = seebelow_runtime::seeds::derive_seed(
        prov.trial_seeds[0],
        seebelow_sdk::Role::Sampler as u64,
    );
    let expected = python(
        &venv,
        &format!(
            "import numpy as np\n\
             valid = np.array({valid:?}, dtype=np.int64)\n\
             rng = np.random.default_rng({seed})\n\
             seen = []\n\
             for _ in range(3):\n    \
                 free = np.array([c for c in valid if c not in seen], dtype=np.int64)\n    \
                 seen.append(int(rng.choice(free)))\n\
             print(seen)"
        ),
    );
    assert_eq!(format!("{:?}", &cells[..3]), expected);

    // The final estimate is the GP's: one row per cell, spread and probabilities in range.
    let est = csv_rows(d, "estimate.csv");
    assert_eq!(est.len(), grid.len());
    let num = |r: &Vec<String>, i: usize| -> f64 { r[i].parse().unwrap() };
    assert!(est.iter().all(|r| num(r, 4) >= 0.0));
    assert!(est.iter().all(|r| (0.0..=1.0).contains(&num(r, 5))));
    assert!(est.iter().any(|r| num(r, 4) > 0.0), "no posterior spread");
    let means: Vec<f64> = est.iter().map(|r| num(r, 3)).collect();
    let (lo, hi) = means
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), m| {
            (a.min(*m), b.max(*m))
        });
    assert!(hi > lo, "a constant mean: not a fitted GP");
}

/// Writes `source` as `name` in a scratch directory and returns (directory, file).
fn module(name: &str, source: &str) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join(name);
    std::fs::write(&file, source).unwrap();
    (dir, file)
}

/// Runs the mock graph with the `python` sampler `class` from `file`.
fn run_python(file: &Path, class: &str, venv: &Path, out: &Path) -> String {
    let set = [
        "sampler.plugin=python".to_string(),
        format!("sampler.module={}", file.display()),
        format!("sampler.class={class}"),
        format!("sampler.venv={}", venv.display()),
    ];
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    run_into("configs/mock.toml", &set, out)
        .unwrap_err()
        .to_string()
}

#[test]
fn a_python_exception_in_propose_is_a_located_error() {
    let Some(venv) = venv() else { return };
    let (_dir, file) = module(
        "raising.py",
        "class Raising:\n\
         \x20   def __init__(self, seed):\n\
         \x20       self.calls = 0\n\
         \n\
         \x20   def propose(self, grid, history):\n\
         \x20       self.calls += 1\n\
         \x20       return self.pick(len(history['cell']))\n\
         \n\
         \x20   def pick(self, n):\n\
         \x20       if n == 2:\n\
         \x20           raise KeyError(f'no cell after {n} palpations')\n\
         \x20       return n\n",
    );
    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "Raising", &venv, out.path());
    let f = file.display();
    assert!(
        msg.starts_with(&format!(
            "plugin `python` (sampler) failed in `propose`: `Raising.propose` raised {f}:11: KeyError: 'no cell after 2 palpations'\n\
             traceback (most recent call last):\n  File \"{f}\", line 7, in propose\n"
        )),
        "{msg}"
    );
    assert!(
        msg.ends_with(&format!(
            "  File \"{f}\", line 11, in pick\n    raise KeyError(f'no cell after {{n}} palpations')"
        )),
        "{msg}"
    );
    // Not a crash: the two palpations before are on disk and the run is marked failed.
    assert_eq!(
        csv_rows(out.path(), "palpations.csv")
            .iter()
            .map(|r| r[1].as_str())
            .collect::<Vec<_>>(),
        ["0", "1"]
    );
    let s: serde_json::Value = serde_json::from_str(&read(out.path(), "summary.json")).unwrap();
    assert_eq!(s["status"], "failed");
    assert_eq!(s["error"], msg);
}

#[test]
fn an_invalid_cell_or_a_wrong_shaped_estimate_is_refused() {
    let Some(venv) = venv() else { return };
    // The mock grid has 11 × 11 = 121 cells: index 121 is one past the end.
    let (_dir, file) = module(
        "bad.py",
        "import numpy as np\n\
         \n\
         class PastTheEnd:\n\
         \x20   def propose(self, grid, history):\n\
         \x20       return len(grid.cells) if len(history['cell']) == 1 else 0\n\
         \n\
         class TwoColumns:\n\
         \x20   def propose(self, grid, history):\n\
         \x20       return len(history['cell'])\n\
         \n\
         \x20   def estimate(self, grid):\n\
         \x20       return np.zeros((len(grid.cells), 2))\n\
         \n\
         class Fractional:\n\
         \x20   def propose(self, grid, history):\n\
         \x20       return 2.5\n",
    );
    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "PastTheEnd", &venv, out.path());
    assert_eq!(
        msg,
        "plugin `python` (sampler) failed in `propose`: `PastTheEnd.propose` returned cell 121, but the grid has 121 cells (indices 0 to 120)"
    );
    assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 1);

    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "TwoColumns", &venv, out.path());
    assert_eq!(
        msg,
        "plugin `python` (sampler) failed in `estimate`: `TwoColumns.estimate` returned an array of shape (121, 2), not (121, 3): one row (mean, std, p_tumor) per grid cell"
    );
    // The estimate comes after the whole budget (12 palpations in configs/mock.toml).
    assert_eq!(csv_rows(out.path(), "palpations.csv").len(), 12);

    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "Fractional", &venv, out.path());
    assert_eq!(
        msg,
        "plugin `python` (sampler) failed in `propose`: `Fractional.propose` returned 2.5 (float): return a cell index (an int) or None when no cell is left"
    );
}

#[test]
fn a_module_that_does_not_import_is_a_config_error_at_its_key() {
    let Some(venv) = venv() else { return };
    let (_dir, file) = module("broken.py", "import numpy\n\ndef propose(:\n    pass\n");
    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "Broken", &venv, out.path());
    let f = file.display();
    assert!(
        msg.starts_with(&format!(
            "--set sampler.module={f}: key `sampler.module`: plugin `python`: importing {f} raised {f}:3: SyntaxError: "
        )),
        "{msg}"
    );
    assert!(msg.contains("def propose(:"), "{msg}");
    // A class the file lacks is an error at `class`.
    let (_dir, file) = module("empty.py", "X = 1\n");
    let out = tempfile::tempdir().unwrap();
    let msg = run_python(&file, "Missing", &venv, out.path());
    assert!(
        msg.ends_with(&format!(
            "key `sampler.class`: plugin `python`: {} defines no `Missing`",
            file.display()
        )),
        "{msg}"
    );
}

#[test]
fn the_smallest_sampler_walks_the_valid_cells_and_the_docs_show_it_verbatim() {
    let src = read(&root(), "examples/python/first_valid.py");
    assert!(
        read(&root(), "docs/plugins.md").contains(&src),
        "docs/plugins.md is out of date with examples/python/first_valid.py"
    );
    let Some(venv) = venv() else { return };
    let out = tempfile::tempdir().unwrap();
    let set = [
        "sampler.plugin=python".to_string(),
        format!(
            "sampler.module={}",
            path("examples/python/first_valid.py").display()
        ),
        "sampler.class=FirstValid".to_string(),
        format!("sampler.venv={}", venv.display()),
    ];
    let set: Vec<&str> = set.iter().map(String::as_str).collect();
    run_into("configs/mock.toml", &set, out.path()).unwrap();
    // The first 12 valid cells of grid.csv, in index order (the budget is 12).
    let valid: Vec<String> = csv_rows(out.path(), "grid.csv")
        .into_iter()
        .filter(|r| r[3] == "1")
        .map(|r| r[0].clone())
        .take(12)
        .collect();
    let cells: Vec<String> = csv_rows(out.path(), "palpations.csv")
        .into_iter()
        .map(|r| r[1].clone())
        .collect();
    assert_eq!(cells, valid);
    // Its estimate is zero everywhere.
    assert!(
        csv_rows(out.path(), "estimate.csv")
            .iter()
            .all(|r| r[3..].iter().all(|v| v.parse::<f64>().unwrap() == 0.0))
    );
}
