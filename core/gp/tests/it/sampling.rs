//! The sampler skeleton shared by the GP sampler crates: the surrogate's refits and estimates,
//! and the config keys every GP sampler shares (`gp_sampler_config!`), tested once here for
//! all of them. Each sampler's own behaviour is tested in its crate (`plugins/<name>/tests`).

use seebelow_gp::fixtures::DiscField;
use seebelow_gp::sampling::{
    GpConfig, GpSamplerCore, StiffnessThreshold, Surrogate, healthy_readings,
};
use seebelow_gp::{Candidates, Gp, PriorMean, TargetScale};
use seebelow_sdk::testing::{check_sampler, config_error, observation, quarter_field};
use seebelow_sdk::{
    CellEstimate, Context, ErrorKind, Grid, GridView, Observation, Plugin, PluginResult, Proposal,
    Sampler,
};

seebelow_gp::gp_sampler_config! {
    /// The shared keys alone, with the skeleton's own choice (the lowest candidate) as the rule.
    pub struct SkeletonConfig {
        /// Random palpations first. Default 2.
        n_initial: u32 = 2,
    }
}

/// A GP sampler of the shared keys only.
struct Skeleton(GpSamplerCore);

impl Plugin for Skeleton {
    type Config = SkeletonConfig;
    const NAME: &'static str = "skeleton";
    const DESCRIPTION: &'static str = "the GP sampler skeleton";
    fn new(config: SkeletonConfig, ctx: &Context) -> PluginResult<Self> {
        Ok(Skeleton(config.core(ctx.seed)?))
    }
}

impl Sampler for Skeleton {
    fn propose(&mut self, grid: &GridView<'_>, history: &[Observation]) -> PluginResult<Proposal> {
        self.0.propose(grid, history, |s| {
            (0..grid.cells.len())
                .find(|&i| s.tracker().is_candidate(i))
                .map(|i| i as u32)
        })
    }
    fn observe(&mut self, observation: &Observation) -> PluginResult<()> {
        self.0.observe(observation)
    }
    fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
        self.0.estimate(grid)
    }
}

#[test]
fn the_skeleton_conforms_and_the_shared_keys_name_themselves() {
    let report = check_sampler::<Skeleton>(&SkeletonConfig::default(), 6);
    assert_eq!(report.proposals.len(), report.valid_cells);
    for (text, key) in [
        ("[gp]\nlength_scale = 0.0\n", "gp.length_scale"),
        ("[gp]\nlength_scale = -0.002\n", "gp.length_scale"),
        ("[gp]\nsignal_var = nan\n", "gp.signal_var"),
        ("[gp]\nnoise_var = 0.0\n", "gp.noise_var"),
        ("[gp]\nmin_scale = -1.0\n", "gp.min_scale"),
        (
            "[gp]\nlength_scale_bounds = [0.01, 0.001]\n",
            "gp.length_scale_bounds",
        ),
        (
            "[gp]\nsignal_var_bounds = [0.0, 1.0]\n",
            "gp.signal_var_bounds",
        ),
        (
            "[gp]\nnoise_var_bounds = [1.0, inf]\n",
            "gp.noise_var_bounds",
        ),
        ("[gp]\nrestarts = 0\n", "gp.restarts"),
        ("[gp]\nprior_mean = inf\n", "gp.prior_mean"),
        ("[gp]\nwhat = 1\n", "gp.what"),
        ("stiffness_threshold = nan\n", "stiffness_threshold"),
        ("stiffness_threshold = -1.0\n", "stiffness_threshold"),
        ("stiffness_contrast = 1.0\n", "stiffness_contrast"),
        ("stiffness_contrast = 0.5\n", "stiffness_contrast"),
        ("stiffness_contrast = inf\n", "stiffness_contrast"),
        ("stiffness_contrast = 0.0\n", "stiffness_contrast"),
        ("stiffness_threshold = \"x\"\n", "stiffness_threshold"),
        ("search_phase = 1\n", "search_phase"),
    ] {
        let e = config_error::<Skeleton>(text);
        assert_eq!(e.kind, ErrorKind::Config, "{text}");
        assert_eq!(e.key.as_deref(), Some(key), "{text}: {}", e.message);
    }
    // The shared defaults, and the sampler's own `n_initial`.
    let d = SkeletonConfig::default();
    assert_eq!(
        (
            d.n_initial,
            d.stiffness_threshold,
            d.stiffness_contrast,
            d.search_phase
        ),
        (2, 0.0, 1.1, true)
    );
    assert_eq!(d.gp, GpConfig::default());
    let text = seebelow_sdk::toml::to_string(&d).unwrap();
    assert!(
        text.starts_with(
            "n_initial = 2\nstiffness_threshold = 0.0\nstiffness_contrast = 1.1\nsearch_phase = true\n"
        ),
        "{text}"
    );
}

#[test]
fn fixed_hyper_parameters_stay_fixed_and_refits_happen_when_informative() {
    let g = Grid::flat(20, 20, 0.001, |_, _| true);
    let mut cfg = GpConfig {
        refit_every: 0,
        ..GpConfig::default()
    };
    let mut fixed = Surrogate::new(cfg.clone(), StiffnessThreshold::absolute(325.0)).unwrap();
    cfg.refit_every = 5;
    let mut fitted = Surrogate::new(cfg.clone(), StiffnessThreshold::absolute(325.0)).unwrap();
    let h0 = fixed.hyper();
    let mut history = Vec::new();
    for c in (0..400).step_by(13) {
        history.push(observation(c, quarter_field(&g.view(), c)));
    }
    fixed.sync(&g.view(), &history).unwrap();
    fitted.sync(&g.view(), &history).unwrap();
    assert!(!fixed.maybe_refit().unwrap());
    assert_eq!(fixed.hyper(), h0);
    assert!(fitted.informative());
    assert!(fitted.maybe_refit().unwrap());
    assert_ne!(fitted.hyper(), h0);
    // Not again until `refit_every` more observations arrive.
    assert!(!fitted.maybe_refit().unwrap());
}

#[test]
fn the_estimate_is_refitted_on_every_observation_without_changing_the_search() {
    const N: u32 = 40;
    let g = Grid::flat(N, N, 0.001, |_, _| true);
    let view = g.view();
    let mut field = DiscField::new(3, (N - 1) as f64 * 0.001);
    // Refits every 1000 observations: the search never refits in this test.
    let cfg = GpConfig {
        refit_every: 1000,
        ..GpConfig::default()
    };
    let mut s = Surrogate::new(cfg, StiffnessThreshold::absolute(325.0)).unwrap();
    let mut history = Vec::new();
    for i in 0..40u32 {
        history.push(field.palpate(&view, (i * 37) % (N * N)));
    }
    s.sync(&view, &history).unwrap();
    assert!(s.informative(), "the history spans both classes");
    let stale = s.hyper();
    let generation = s.generation();
    let est = s.estimate(&view).unwrap();
    // The estimate's model is the optimum on all data: the same as an explicit refit …
    assert_eq!(
        (s.hyper(), s.generation()),
        (stale, generation),
        "search untouched"
    );
    let fitted = s.refitted().unwrap();
    let hyper = fitted.kernel().hyper;
    assert_ne!(hyper, stale);
    let post = fitted.posterior();
    for (i, e) in est.iter().enumerate() {
        assert_eq!((e.mean, e.std), (post.mean[i], post.std[i]));
    }
    // … whose likelihood is at least the stale hyper-parameters' (on the same data).
    let kind = fitted.kernel().kind;
    let (xs, y) = (fitted.inputs().to_vec(), fitted.normalised_targets());
    let ll = |h| {
        seebelow_gp::log_marginal_likelihood(kind, h, &xs, &y)
            .unwrap()
            .0
    };
    assert!(
        ll(hyper) >= ll(stale) - 1e-9,
        "{} < {}",
        ll(hyper),
        ll(stale)
    );
    let mut refit = s.clone();
    // After an explicit refit there is nothing new: the estimate uses the search's model.
    refit.refit().unwrap();
    assert!(refit.refitted().is_none());
}

#[test]
fn the_reported_model_is_the_refitted_one_the_estimate_used() {
    const N: u32 = 40;
    let g = Grid::flat(N, N, 0.001, |_, _| true);
    let view = g.view();
    let mut field = DiscField::new(3, (N - 1) as f64 * 0.001);
    // The search never refits here: its model keeps the configured, now stale, values.
    let cfg = GpConfig {
        refit_every: 1000,
        ..GpConfig::default()
    };
    let mut core =
        GpSamplerCore::new(cfg.clone(), StiffnessThreshold::absolute(325.0), 2, true, 1).unwrap();
    assert!(core.model().is_empty(), "nothing before the first estimate");
    let mut history = Vec::new();
    for i in 0..40u32 {
        let o = field.palpate(&view, (i * 37) % (N * N));
        core.observe(&o).unwrap();
        history.push(o);
    }
    core.surrogate.sync(&view, &history).unwrap();
    assert!(core.model().is_empty(), "observations alone report nothing");
    core.estimate(&view).unwrap();
    let model: std::collections::BTreeMap<String, f64> = core
        .model()
        .into_iter()
        .map(|v| (v.name, v.value))
        .collect();

    // Independently: a fresh GP on the same data, fitted with the same options.
    let mut fresh = Gp::new(
        cfg.kernel,
        cfg.hyper(),
        Candidates::Lattice {
            nu: N as usize,
            nv: N as usize,
            dx: 0.001,
            dy: 0.001,
        },
        PriorMean::SampleMean,
        TargetScale::SampleStd { min: cfg.min_scale },
    )
    .unwrap();
    for o in &history {
        fresh.push_candidate(o.cell as usize, o.stiffness).unwrap();
    }
    let report = fresh.fit(&cfg.fit_options()).unwrap();
    let stale = cfg.hyper();
    assert_ne!(report.hyper, stale, "the stale values are not the optimum");
    let close = |name: &str, want: f64| {
        let got = model[name];
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "{name}: {got} vs {want}"
        );
    };
    close("gp.signal_var_normalised", report.hyper.signal_var);
    close("gp.length_scale_m", report.hyper.length_scale);
    close("gp.noise_var_normalised", report.hyper.noise_var);
    close("gp.log_marginal_likelihood", report.log_likelihood);
    close("gp.observations", history.len() as f64);
    // The normalisation: sample mean, population std floored at `min_scale` (N/m).
    let k: Vec<f64> = history.iter().map(|o| o.stiffness).collect();
    let mean = k.iter().sum::<f64>() / k.len() as f64;
    let std = (k.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / k.len() as f64).sqrt();
    close("gp.target_mean_n_per_m", mean);
    close("gp.target_scale_n_per_m", std.max(cfg.min_scale));
    assert_eq!(model.len(), 7, "{model:?}");
    // The refit's likelihood is at least the stale hyper-parameters' on the same data.
    let (xs, y) = (fresh.inputs().to_vec(), fresh.normalised_targets());
    let stale_ll = seebelow_gp::log_marginal_likelihood(cfg.kernel, stale, &xs, &y)
        .unwrap()
        .0;
    assert!(
        model["gp.log_marginal_likelihood"] >= stale_ll - 1e-9,
        "{} < {stale_ll}",
        model["gp.log_marginal_likelihood"]
    );
    // After an explicit refit nothing is new: the estimate, and the report, use the search's
    // model as it stands.
    core.surrogate.refit().unwrap();
    core.estimate(&view).unwrap();
    let searched = core.surrogate.hyper();
    let after: std::collections::BTreeMap<String, f64> = core
        .model()
        .into_iter()
        .map(|v| (v.name, v.value))
        .collect();
    assert_eq!(after["gp.length_scale_m"], searched.length_scale);
    assert_eq!(after["gp.signal_var_normalised"], searched.signal_var);
}

#[test]
fn the_threshold_is_a_contrast_over_healthy_tissue_and_its_noise() {
    let obs = |ks: &[f64]| -> Vec<Observation> {
        ks.iter()
            .enumerate()
            .map(|(i, &k)| observation(i as u32, k))
            .collect()
    };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9 * b.abs().max(1.0);
    let rel = StiffnessThreshold::relative(1.1);
    // Nothing to scale yet: nothing is above.
    assert_eq!(rel.value(&[]), f64::MAX);
    // A noiseless healthy level: the contrast alone (1.1 × 300).
    assert!(close(
        rel.value(&obs(&[300.0, 300.0, 300.0, 1000.0])),
        330.0
    ));
    assert!(close(rel.value(&obs(&[300.0, 300.0, 300.0])), 330.0));
    // Too few readings to tell a healthy class from a tumor's: one class, nothing above.
    let two = obs(&[300.0, 1000.0]);
    assert!(two.iter().all(|o| o.stiffness <= rel.value(&two)));
    // Noisy healthy tissue (150 ± 10, 20 N/m; sample standard deviation √250 above the
    // robust 1.4826 · 10 in so small a class): 3 spreads over the level beat the contrast,
    // with or without tumor readings beside it.
    let noisy = [130.0, 140.0, 150.0, 160.0, 170.0];
    let want = 150.0 + 3.0 * 250f64.sqrt();
    assert!(close(rel.value(&obs(&noisy)), want));
    let with_tumor: Vec<f64> = noisy.iter().copied().chain([600.0, 610.0]).collect();
    assert!(close(rel.value(&obs(&with_tumor)), want));
    // From 8 healthy readings the robust spread alone: one low outlier among them (which
    // would put a threshold on the softest reading at 55 N/m) moves neither level nor spread
    // (median 297, MAD 1).
    let outlier = [
        50.0, 296.0, 296.0, 297.0, 297.0, 297.0, 298.0, 298.0, 640.0, 650.0,
    ];
    assert!(close(rel.value(&obs(&outlier)), 1.1 * 297.0));
    // Readings that are no stiffness (0, negative, not finite) are left out.
    assert!(close(
        rel.value(&obs(&[0.0, -5.0, f64::NAN, 377.0])),
        1.1 * 377.0
    ));
    // With a fixed floor, the larger of the two.
    let both = StiffnessThreshold {
        absolute: 325.0,
        contrast: 1.1,
    };
    assert_eq!(both.value(&obs(&[200.0])), 325.0);
    assert!(close(both.value(&obs(&[400.0])), 440.0));
    assert_eq!(StiffnessThreshold::absolute(325.0).value(&[]), 325.0);
    assert_eq!(
        StiffnessThreshold::absolute(325.0).value(&obs(&noisy)),
        325.0
    );
    assert_eq!(StiffnessThreshold::default(), rel);
    // The healthy class: the lower side of the best two-class split, when it stands out.
    assert_eq!(
        healthy_readings(&[296.0, 297.0, 298.0, 640.0, 650.0], 1.1),
        3
    );
    assert_eq!(healthy_readings(&noisy, 1.1), 5);
    assert_eq!(healthy_readings(&[640.0, 650.0], 1.1), 2);
    assert_eq!(healthy_readings(&[], 1.1), 0);
}

#[test]
fn the_search_phase_ends_at_the_first_reading_above_the_contrast_not_at_a_fixed_value() {
    // Healthy tissue reads 377 N/m (thin fat), above the fixed 325 N/m that separated a
    // thicker phantom's classes; the tumor reads 1000 N/m.
    let g = Grid::flat(15, 15, 0.001, |_, _| true);
    let view = g.view();
    let healthy: Vec<Observation> = [112u32, 16, 28, 196, 208]
        .iter()
        .map(|&c| observation(c, 377.0))
        .collect();
    let core = |threshold| GpSamplerCore::new(GpConfig::default(), threshold, 0, true, 3).unwrap();
    // The skeleton's rule (the lowest candidate, on the ROI's border) against the search
    // phase's choice (farthest from palpations and border: never on the border).
    let rule = |s: &Surrogate| {
        (0..225)
            .find(|&i| s.tracker().is_candidate(i))
            .map(|i| i as u32)
    };
    let on_border = |c: u32| matches!(c % 15, 0 | 14) || matches!(c / 15, 0 | 14);
    let propose = |threshold, history: &[Observation]| {
        let Proposal::Cell(c) = core(threshold).propose(&view, history, rule).unwrap() else {
            panic!("exhausted")
        };
        c
    };
    let fixed = StiffnessThreshold::absolute(325.0);
    let rel = StiffnessThreshold::relative(1.1);
    assert_eq!(
        propose(fixed, &healthy),
        0,
        "every healthy reading is above 325"
    );
    let searching = propose(rel, &healthy);
    assert!(
        !on_border(searching),
        "maximin while no reading stands out: {searching}"
    );
    // A reading 10 % above the softest does not end it yet (ties at the contrast are not
    // above); the first clearly stiffer one does.
    let mut h = healthy.clone();
    h.push(observation(40, 377.0 * 1.1));
    assert!(!on_border(propose(rel, &h)));
    h.push(observation(41, 1000.0));
    assert_eq!(propose(rel, &h), 0);
}
