//! `lse` through the sampler conformance kit, and its own config checks (the shared GP keys
//! are tested where they are defined, in `seebelow-gp`).

use seebelow_plugin_lse::{LseConfig, LseSampler};
use seebelow_sdk::testing::{check_sampler, config_error};

#[test]
fn lse_conforms_and_palpates_every_valid_cell() {
    let report = check_sampler::<LseSampler>(&LseConfig::default(), 4);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

#[test]
fn lse_config_errors_name_their_key() {
    for (text, key) in [
        ("epsilon = -1.0\n", "epsilon"),
        ("beta = -1.0\n", "beta"),
        ("[gp]\nlength_scale = 0.0\n", "gp.length_scale"),
        ("[gp]\nwhat = 1\n", "gp.what"),
    ] {
        let e = config_error::<LseSampler>(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {}", e.message);
    }
    let d = LseConfig::default();
    assert_eq!((d.n_initial, d.beta, d.epsilon), (1, 9.0, 25.0));
}
