//! Every sampler against bad input, exhaustion, determinism and its config table.

use seebelow_gp::samplers::bo_ei::BoEiSampler;
use seebelow_gp::samplers::bo_ucb::BoUcbSampler;
use seebelow_gp::samplers::coverage::CoverageSampler;
use seebelow_gp::samplers::lse::LseSampler;
use seebelow_gp::samplers::random::RandomSampler;
use seebelow_sdk::{
    Context, ErrorKind, Grid, Observation, Plugin, Proposal, Sampler, Vec3, parse_config,
};

fn grid(nu: u32, nv: u32, valid: impl Fn(u32, u32) -> bool) -> Grid {
    Grid::flat(nu, nv, 0.001, valid)
}

fn obs(cell: u32, stiffness: f64) -> Observation {
    Observation {
        cell,
        stiffness,
        hit: (stiffness > 325.0) as u8,
        ..Default::default()
    }
}

/// The field used by the checks: stiff in the lower-left quarter.
fn k_at(g: &Grid, c: u32) -> f64 {
    let cell = g.cells[c as usize];
    if cell.u < g.info.nu / 2 && cell.v < g.info.nv / 2 {
        600.0
    } else {
        150.0
    }
}

fn check_sampler<S: Sampler>(name: &str, seed: u64) {
    let ctx = Context::new(seed, 0);
    let mk = || S::new(S::Config::default(), &ctx).unwrap();

    // Non-finite observations are bad input, not a panic.
    let mut s = mk();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        let e = s.observe(&obs(0, bad)).unwrap_err();
        assert_eq!(e.kind, ErrorKind::Input, "{name}");
    }
    let mut o = obs(0, 200.0);
    o.contact = Vec3::new(f64::NAN, 0.0, 0.0);
    assert_eq!(s.observe(&o).unwrap_err().kind, ErrorKind::Input, "{name}");
    let g = grid(6, 5, |_, _| true);
    let mut h = vec![obs(0, f64::NAN)];
    assert_eq!(
        s.propose(&g.view(), &h).unwrap_err().kind,
        ErrorKind::Input,
        "{name}"
    );
    // An observation outside the grid.
    h[0] = obs(999, 200.0);
    assert_eq!(s.propose(&g.view(), &h).unwrap_err().kind, ErrorKind::Input);

    // An empty grid and a fully masked grid are bad input.
    let mut s = mk();
    let empty = grid(0, 0, |_, _| true);
    assert_eq!(
        s.propose(&empty.view(), &[]).unwrap_err().kind,
        ErrorKind::Input
    );
    let masked = grid(4, 4, |_, _| false);
    assert_eq!(
        s.propose(&masked.view(), &[]).unwrap_err().kind,
        ErrorKind::Input
    );
    assert!(s.estimate(&empty.view()).unwrap().is_empty());
    // A grid whose cells disagree with its info.
    let mut broken = grid(4, 4, |_, _| true);
    broken.cells.pop();
    assert_eq!(
        s.propose(&broken.view(), &[]).unwrap_err().kind,
        ErrorKind::Input
    );

    // Every valid cell once, then exhausted; masked cells never proposed; deterministic.
    let g = grid(6, 5, |u, v| !((u == 0 && v == 4) || (u == 3 && v == 2)));
    let run = || {
        let mut s = mk();
        let mut history = Vec::new();
        let mut seen = Vec::new();
        while let Proposal::Cell(c) = s.propose(&g.view(), &history).unwrap() {
            assert_eq!(g.cells[c as usize].valid, 1, "{name}: masked cell {c}");
            assert!(!seen.contains(&c), "{name}: revisited {c}");
            seen.push(c);
            let o = obs(c, k_at(&g, c));
            history.push(o);
            s.observe(&o).unwrap();
            let est = s.estimate(&g.view()).unwrap();
            assert_eq!(est.len(), g.cells.len());
            for e in &est {
                assert!(e.mean.is_finite() && e.std.is_finite() && e.std >= 0.0);
                assert!((0.0..=1.0).contains(&e.p_tumor), "{name}");
            }
        }
        seen
    };
    let a = run();
    assert_eq!(a.len(), 28, "{name}");
    assert_eq!(a, run(), "{name}: not deterministic");
    // Also when the runtime only passes the history (no observe calls).
    let mut s = mk();
    let mut history = Vec::new();
    for _ in 0..5 {
        let Proposal::Cell(c) = s.propose(&g.view(), &history).unwrap() else {
            panic!()
        };
        history.push(obs(c, k_at(&g, c)));
    }
    assert_eq!(
        history.iter().map(|o| o.cell).collect::<Vec<_>>(),
        a[..5].to_vec(),
        "{name}: history-only differs"
    );

    // The default config round-trips through TOML; unknown keys are config errors.
    let text = toml::to_string(&S::Config::default()).unwrap();
    parse_config::<S::Config>(&text).unwrap();
    let Err(e) = parse_config::<S::Config>("bogus_key = 1\n") else {
        panic!("{name}: unknown key accepted")
    };
    assert_eq!(e.kind, ErrorKind::Config);
    assert_eq!(e.key.as_deref(), Some("bogus_key"));
    let Err(e) = parse_config::<S::Config>("stiffness_threshold = \"x\"\n") else {
        panic!("{name}: bad type accepted")
    };
    assert_eq!(e.key.as_deref(), Some("stiffness_threshold"));
}

#[test]
fn random_sampler_inputs() {
    check_sampler::<RandomSampler>("random", 1);
}
#[test]
fn bo_ei_sampler_inputs() {
    check_sampler::<BoEiSampler>("bo-ei", 2);
}
#[test]
fn bo_ucb_sampler_inputs() {
    check_sampler::<BoUcbSampler>("bo-ucb", 3);
}
#[test]
fn lse_sampler_inputs() {
    check_sampler::<LseSampler>("lse", 4);
}
#[test]
fn coverage_sampler_inputs() {
    check_sampler::<CoverageSampler>("coverage", 5);
}

fn config_error<S: Plugin>(text: &str) -> seebelow_sdk::PluginError {
    let cfg = parse_config::<S::Config>(text).unwrap();
    match S::new(cfg, &Context::new(0, 0)) {
        Ok(_) => panic!("accepted {text}"),
        Err(e) => e,
    }
}

#[test]
fn bad_config_values_name_their_key() {
    for text in [
        "[gp]\nlength_scale = 0.0\n",
        "[gp]\nlength_scale = -0.002\n",
    ] {
        for e in [
            config_error::<BoEiSampler>(text),
            config_error::<BoUcbSampler>(text),
            config_error::<LseSampler>(text),
            config_error::<CoverageSampler>(text),
        ] {
            assert_eq!(e.kind, ErrorKind::Config);
            assert_eq!(e.key.as_deref(), Some("gp.length_scale"), "{}", e.message);
        }
    }
    let e = config_error::<BoEiSampler>("[gp]\nlength_scale_bounds = [0.01, 0.001]\n");
    assert_eq!(e.key.as_deref(), Some("gp.length_scale_bounds"));
    let e = config_error::<BoEiSampler>("xi = -1.0\n");
    assert_eq!(e.key.as_deref(), Some("xi"));
    let e = config_error::<LseSampler>("epsilon = -1.0\n");
    assert_eq!(e.key.as_deref(), Some("epsilon"));
    let e = config_error::<CoverageSampler>("footprint_radius = 0.0\n");
    assert_eq!(e.key.as_deref(), Some("footprint_radius"));
    let e = config_error::<BoUcbSampler>("[gp]\nnoise_var = 0.0\n");
    assert_eq!(e.key.as_deref(), Some("gp.noise_var"));
    let e = parse_config::<<LseSampler as Plugin>::Config>("[gp]\nwhat = 1\n").unwrap_err();
    assert_eq!(e.key.as_deref(), Some("gp.what"));
}

#[test]
fn fixed_hyper_parameters_stay_fixed_and_refits_happen_when_informative() {
    use seebelow_gp::sampling::{GpConfig, Surrogate};
    let g = grid(20, 20, |_, _| true);
    let mut cfg = GpConfig {
        refit_every: 0,
        ..GpConfig::default()
    };
    let mut fixed = Surrogate::new(cfg.clone(), 325.0).unwrap();
    cfg.refit_every = 5;
    let mut fitted = Surrogate::new(cfg.clone(), 325.0).unwrap();
    let h0 = fixed.hyper();
    let mut history = Vec::new();
    for c in (0..400).step_by(13) {
        history.push(obs(c, k_at(&g, c)));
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
