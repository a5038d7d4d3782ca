//! `bo-ucb` through the sampler conformance kit, and its own config checks (the shared GP
//! keys are tested where they are defined, in `seebelow-gp`).

use seebelow_plugin_bo_ucb::{BoUcbConfig, BoUcbSampler};
use seebelow_sdk::testing::{check_sampler, config_error};

#[test]
fn bo_ucb_conforms_and_palpates_every_valid_cell() {
    let report = check_sampler::<BoUcbSampler>(&BoUcbConfig::default(), 3);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

#[test]
fn bo_ucb_config_errors_name_their_key() {
    for (text, key) in [
        ("beta = -0.5\n", "beta"),
        ("beta = inf\n", "beta"),
        ("[gp]\nnoise_var = 0.0\n", "gp.noise_var"),
        ("[gp]\nlength_scale = 0.0\n", "gp.length_scale"),
    ] {
        let e = config_error::<BoUcbSampler>(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {}", e.message);
    }
    let d = BoUcbConfig::default();
    assert_eq!(
        (
            d.n_initial,
            d.beta,
            d.stiffness_threshold,
            d.stiffness_contrast
        ),
        (1, 4.0, 0.0, 1.1)
    );
}
