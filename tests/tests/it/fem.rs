//! The finite-element reference for the simulator's "fem-table" tissue model: its Hertz check
//! (`tests/python/fem/hertz_check.py`, scikit-fem) must pass — the axisymmetric neo-Hookean
//! block under the 2.5 mm sphere within 5 % of Hertz up to a 10 % representative strain.

use seebelow_integration::*;

#[test]
fn the_fem_reference_matches_hertz() {
    let Some(python) = python_with("numpy, skfem", "scikit-fem (the FEM reference)") else {
        return;
    };
    let out = std::process::Command::new(&python)
        .arg(path("tests/python/fem/hertz_check.py"))
        .current_dir(root())
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "hertz_check.py failed ({}):\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}
