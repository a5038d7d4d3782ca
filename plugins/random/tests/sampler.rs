//! `random` through the sampler conformance kit, and its empirical estimates.

use seebelow_plugin_random::{RandomConfig, RandomSampler};
use seebelow_sdk::testing::{check_sampler, config_error, observation};
use seebelow_sdk::{Context, Grid, Plugin, Sampler};

#[test]
fn random_conforms_and_palpates_every_valid_cell() {
    let report = check_sampler::<RandomSampler>(&RandomConfig::default(), 1);
    assert_eq!(report.proposals.len(), report.valid_cells);
}

#[test]
fn random_estimates_are_the_readings_and_a_smoothed_hit_fraction() {
    let g = Grid::flat(3, 1, 0.001, |_, _| true);
    let fixed = RandomConfig {
        stiffness_threshold: 325.0,
        stiffness_contrast: 0.0,
    };
    let mut s = RandomSampler::new(fixed, &Context::new(1, 0)).unwrap();
    for o in [
        observation(0, 100.0),
        observation(0, 300.0),
        observation(1, 500.0),
    ] {
        s.observe(&o).unwrap();
    }
    let est = s.estimate(&g.view()).unwrap();
    // Cell 0: mean 200 and population std 100 of its readings, none above 325 N/m.
    assert_eq!(
        (est[0].mean, est[0].std, est[0].p_tumor),
        (200.0, 100.0, 0.0)
    );
    assert_eq!((est[1].mean, est[1].std, est[1].p_tumor), (500.0, 0.0, 1.0));
    // Unpalpated: all readings (mean 300, std √(80000/3)), (1 hit + 1)/(3 + 2).
    assert_eq!(est[2].mean, 300.0);
    assert!((est[2].std - (80000.0f64 / 3.0).sqrt()).abs() < 1e-9);
    assert!((est[2].p_tumor - 0.4).abs() < 1e-12);
    // With the defaults the threshold comes from the healthy class (296–320 N/m: median 297.5,
    // standard deviation 11.5, so 332 N/m): 320 N/m is not above it, 640 N/m is.
    let mut s = RandomSampler::new(RandomConfig::default(), &Context::new(1, 0)).unwrap();
    for o in [
        observation(0, 296.0),
        observation(0, 297.0),
        observation(0, 298.0),
        observation(1, 320.0),
        observation(1, 640.0),
    ] {
        s.observe(&o).unwrap();
    }
    let est = s.estimate(&g.view()).unwrap();
    assert_eq!((est[0].p_tumor, est[1].p_tumor), (0.0, 0.5));
    assert!((est[2].p_tumor - 2.0 / 7.0).abs() < 1e-12);
    for (text, key) in [
        ("stiffness_threshold = nan\n", "stiffness_threshold"),
        ("stiffness_contrast = 0.9\n", "stiffness_contrast"),
    ] {
        let e = config_error::<RandomSampler>(text);
        assert_eq!(e.key.as_deref(), Some(key), "{text}");
    }
}
