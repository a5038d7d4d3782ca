//! `farthest-point` through the conformance kit, and its own rule: docs/plugins.md, "4. Test it".

use seebelow_plugin_farthest_point::{FarthestPoint, FarthestPointConfig};
use seebelow_sdk::testing::{check_sampler, config_error, masked_grid};

#[test]
fn farthest_point_passes_the_sampler_conformance_kit() {
    let report = check_sampler::<FarthestPoint>(&FarthestPointConfig::default(), 1);
    // Every valid cell once; first the one closest to the lattice's centre (3, 2.5): (3, 2) is
    // masked in the kit's 6 × 5 grid, so (3, 3), cell 21.
    assert_eq!(report.proposals.len(), report.valid_cells);
    assert_eq!(report.proposals[0], 21);
    assert_eq!(masked_grid().cells[21].valid, 1);
}

#[test]
fn a_negative_spacing_is_a_config_error_on_its_key() {
    let e = config_error::<FarthestPoint>("min_spacing_m = -0.001");
    assert_eq!(e.key.as_deref(), Some("min_spacing_m"));
}
