//! `contour-following` through the palpation-strategy conformance kit; its traces on the
//! simulated bench are tested through the runtime (`tests/tests/it/control_*.rs`).

use seebelow_plugin_contour_following::{ContourFollowing, ContourFollowingConfig};
use seebelow_sdk::testing::check_strategy;

#[test]
fn contour_following_passes_the_strategy_conformance_kit() {
    let outcome = check_strategy::<ContourFollowing>(&ContourFollowingConfig::default(), 1);
    // Nothing under the cell: no contact, after an approach and a full-depth descent (≈ 10 s).
    assert_eq!((outcome.hit, outcome.max_force), (0, 0.0));
    assert!(outcome.duration > 1.0, "{outcome:?}");
}
