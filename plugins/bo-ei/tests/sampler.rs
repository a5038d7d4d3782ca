//! `bo-ei` through the sampler conformance kit, and its own config checks (the shared GP keys
//! are tested where they are defined, in `seebelow-gp`).

use seebelow_plugin_bo_ei::{BoEiConfig, BoEiSampler};
use seebelow_sdk::testing::{check_sampler, config_error};

#[test]
fn bo_ei_conforms_and_palpates_every_valid_cell() {
    let report = check_sampler::<BoEiSampler>(&BoEiConfig::default(), 2);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

#[test]
fn bo_ei_config_errors_name_their_key() {
    for (text, key) in [
        ("xi = -1.0\n", "xi"),
        ("xi = nan\n", "xi"),
        ("[gp]\nlength_scale = -0.002\n", "gp.length_scale"),
        (
            "[gp]\nlength_scale_bounds = [0.01, 0.001]\n",
            "gp.length_scale_bounds",
        ),
    ] {
        let e = config_error::<BoEiSampler>(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {}", e.message);
    }
    let d = BoEiConfig::default();
    assert_eq!(
        (
            d.n_initial,
            d.xi,
            d.stiffness_threshold,
            d.stiffness_contrast
        ),
        (10, 0.01, 0.0, 1.1)
    );
    assert!(d.search_phase);
}
