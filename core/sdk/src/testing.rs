//! Conformance checks every plugin of a role must pass, for plugin crates' own tests.
//!
//! Each check creates fresh instances from a config (passed through its TOML text, as the host
//! passes it), drives them through the role trait with ordinary and hostile inputs, and panics
//! with a message naming the plugin and the check when the plugin misbehaves (a wrong answer,
//! a missing error, or a panic of its own):
//!
//! * [`check_config`]: the default config serialises to TOML and parses back; an unknown key
//!   and a value of the wrong type are config errors naming the key.
//! * [`check_sampler`]: non-finite observations and out-of-grid or non-finite history are
//!   [`ErrorKind::Input`] errors, not panics; empty, fully masked and inconsistent grids are
//!   bad input; masked cells are never proposed, no cell twice, and the sampler reports
//!   [`Proposal::Exhausted`] once no cell is left; every estimate is finite and one per cell,
//!   and every `model` has finite values with valid, distinct names; the same seed gives the same proposals (also from the history alone, without `observe`),
//!   another seed may give others.
//! * [`check_strategy`]: a non-finite target cell, a zero normal, a non-finite robot pose
//!   and a non-positive control period are bad input for `begin`; a palpation of a cell with
//!   nothing under it, against a free-space plant that follows the commands, ends within two
//!   minutes with finite commands of the declared modes only and a finite no-contact outcome,
//!   the same commands every time.
//! * [`check_reconstructor`]: no points give an empty mesh or a bad-input error; non-finite
//!   points and a degenerate grid frame are bad input; points on a dome give a mesh with
//!   finite vertices and triangles that index them.
//!
//! [`config_error`] returns the error a config text gets, for a plugin's own config tests.
//! `docs/plugins.md` ("Test it") shows a test that calls them.

use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::roles::{Context, PalpationStrategy, Plugin, Reconstructor, Sampler};
use crate::types::{
    CellEstimate, CommandMode, ControlInput, ForceSample, Grid, GridCell, GridInfo, GridView, Mesh,
    ModelValue, Observation, Pose, Proposal, Quat, RobotCommand, RobotState, StrategyStatus, Vec3,
    is_valid_model_name,
};
use crate::{ErrorKind, PluginError, PluginResult, parse_config};

/// Stiffness threshold of the kit's synthetic field (N/m): readings above it are hits.
pub const FIELD_THRESHOLD: f64 = 325.0;

/// The kit's synthetic stiffness field (N/m): 600 in the lower-left quarter of the lattice,
/// 150 elsewhere.
pub fn quarter_field(grid: &GridView<'_>, cell: u32) -> f64 {
    let (u, v) = grid.info.uv(cell);
    if u < grid.info.nu / 2 && v < grid.info.nv / 2 {
        600.0
    } else {
        150.0
    }
}

/// An observation of `stiffness` (N/m) at `cell`, a hit above [`FIELD_THRESHOLD`].
pub fn observation(cell: u32, stiffness: f64) -> Observation {
    Observation {
        cell,
        stiffness,
        hit: u8::from(stiffness > FIELD_THRESHOLD),
        ..Default::default()
    }
}

/// The 6 × 5 lattice (1 mm spacing) of the exhaustion checks, two cells masked out.
pub fn masked_grid() -> Grid {
    Grid::flat(6, 5, 0.001, |u, v| {
        !((u == 0 && v == 4) || (u == 3 && v == 2))
    })
}

/// What [`check_sampler`] saw: the proposals of one run over [`masked_grid`].
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SamplerReport {
    /// The cells proposed, in order, until the sampler said `Exhausted`.
    pub proposals: Vec<u32>,
    /// The grid's number of valid cells.
    pub valid_cells: usize,
}

/// Fails a check: panics naming the plugin, its role and the check.
fn fail(role: &str, name: &str, check: &str, detail: impl std::fmt::Display) -> ! {
    panic!("conformance: {role} `{name}` fails `{check}`: {detail}")
}

/// Runs plugin code, turning its panic into a failure of `check`.
fn guarded<T>(role: &str, name: &str, check: &str, call: &str, f: impl FnOnce() -> T) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(v) => v,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-string panic payload".into());
            fail(role, name, check, format!("panicked in `{call}`: {msg}"))
        }
    }
}

/// Requires `result` to be an error of `kind`.
fn expect_error<T: std::fmt::Debug>(
    role: &str,
    name: &str,
    check: &str,
    what: &str,
    kind: ErrorKind,
    result: PluginResult<T>,
) -> PluginError {
    match result {
        Err(e) if e.kind == kind => e,
        Err(e) => fail(
            role,
            name,
            check,
            format!(
                "{what}: expected a {} error, got a {}: {e}",
                kind.name(),
                e.kind.name()
            ),
        ),
        Ok(v) => fail(
            role,
            name,
            check,
            format!("{what}: expected a {} error, got Ok({v:?})", kind.name()),
        ),
    }
}

/// Requires `result` to be `Ok`.
fn expect_ok<T>(role: &str, name: &str, check: &str, what: &str, result: PluginResult<T>) -> T {
    result.unwrap_or_else(|e| fail(role, name, check, format!("{what}: {e}")))
}

/// The plugin's config checks: the default config serialises to TOML and parses back, an
/// unknown key is a config error naming it, and so is a string where the default has a number
/// or a boolean (the first such top-level key). Panics naming the plugin and the check.
pub fn check_config<P: Plugin>(role: &str) {
    let name = P::NAME;
    let check = "config";
    let text = toml::to_string(&P::Config::default()).unwrap_or_else(|e| {
        fail(
            role,
            name,
            check,
            format!("default config is not TOML: {e}"),
        )
    });
    expect_ok(
        role,
        name,
        check,
        "the default config's TOML parses back",
        parse_config::<P::Config>(&text),
    );
    let e = expect_error(
        role,
        name,
        check,
        "an unknown key",
        ErrorKind::Config,
        parse_config::<P::Config>("conformance_bogus_key = 1\n").map(|_| "a config"),
    );
    if e.key.as_deref() != Some("conformance_bogus_key") {
        fail(
            role,
            name,
            check,
            format!("an unknown key's error names {:?}", e.key),
        );
    }
    let table: toml::Table = text
        .parse()
        .unwrap_or_else(|e| fail(role, name, check, format!("default config TOML: {e}")));
    let scalar = table.iter().find(|(_, v)| {
        matches!(
            v,
            toml::Value::Integer(_) | toml::Value::Float(_) | toml::Value::Boolean(_)
        )
    });
    if let Some((key, _)) = scalar {
        let e = expect_error(
            role,
            name,
            check,
            &format!("a string for `{key}`"),
            ErrorKind::Config,
            parse_config::<P::Config>(&format!("{key} = \"conformance\"\n")).map(|_| "a config"),
        );
        if e.key.as_deref() != Some(key.as_str()) {
            fail(
                role,
                name,
                check,
                format!("a bad `{key}`'s error names {:?}", e.key),
            );
        }
    }
}

/// The error a config, given as the TOML text of the plugin's table, gets from the host's
/// parse or from `P::new` (seed 0); panics when the config is accepted. For tests of a
/// plugin's config checks: `config_error::<MySampler>("xi = -1.0").key` is `Some("xi")`.
pub fn config_error<P: Plugin>(text: &str) -> PluginError {
    let config = match parse_config::<P::Config>(text) {
        Ok(config) => config,
        Err(e) => return e,
    };
    match P::new(config, &Context::new(0, 0)) {
        Ok(_) => panic!("{} accepted the config {text:?}", P::NAME),
        Err(e) => e,
    }
}

/// Creates a plugin from the TOML text of its config.
fn create<P: Plugin>(role: &str, text: &str, seed: u64, check: &str) -> P {
    let name = P::NAME;
    let config = expect_ok(role, name, check, "parsing the config", parse_config(text));
    let ctx = Context::new(seed, 0);
    guarded(role, name, check, "new", || {
        expect_ok(role, name, check, "creating it", P::new(config, &ctx))
    })
}

/// The conformance checks every sampler must pass (see the [module docs](self)), for `config`
/// and `seed` (a second run uses another seed). Returns the proposals of the run over
/// [`masked_grid`] against [`quarter_field`], for sampler-specific assertions. Panics naming
/// the sampler and the check that failed.
pub fn check_sampler<S: Sampler>(config: &S::Config, seed: u64) -> SamplerReport {
    const ROLE: &str = "sampler";
    let name = S::NAME;
    check_config::<S>(ROLE);
    let text = toml::to_string(config)
        .unwrap_or_else(|e| fail(ROLE, name, "config", format!("config is not TOML: {e}")));
    let grid = masked_grid();
    let view = grid.view();
    refuses_bad_observations::<S>(&text, seed, &view);
    refuses_bad_grids::<S>(&text, seed);

    // Exhaustion, masks and estimates; the same seed twice, then another seed.
    let check = "exhaustion";
    let report = run_sampler::<S>(&text, seed, check, &view);
    let check = "determinism";
    let again = run_sampler::<S>(&text, seed, check, &view);
    if again != report {
        fail(
            ROLE,
            name,
            check,
            format!(
                "seed {seed} gave {:?}, then {:?}",
                report.proposals, again.proposals
            ),
        );
    }
    proposes_from_the_history_alone::<S>(&text, seed, &view, &report);
    // Another seed is allowed to propose other cells, but must pass the same checks.
    run_sampler::<S>(&text, seed ^ 0x5eed_5eed, "another seed", &view);
    report
}

/// Non-finite observations are bad input, not a panic, in `observe` and in the history; so is
/// an observation of a cell past the grid.
fn refuses_bad_observations<S: Sampler>(text: &str, seed: u64, view: &GridView<'_>) {
    const ROLE: &str = "sampler";
    let name = S::NAME;
    // Non-finite observations are bad input, not a panic, in `observe` and in the history.
    let check = "non-finite observation";
    let mut s = create::<S>(ROLE, text, seed, check);
    let mut bad = Vec::new();
    for k in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        bad.push(("stiffness", observation(0, k)));
    }
    let nan = Vec3::new(f64::NAN, 0.0, 0.0);
    bad.push((
        "contact",
        Observation {
            contact: nan,
            ..observation(0, 200.0)
        },
    ));
    bad.push((
        "deepest",
        Observation {
            deepest: nan,
            ..observation(0, 200.0)
        },
    ));
    bad.push((
        "max_force",
        Observation {
            max_force: f64::NAN,
            ..observation(0, 200.0)
        },
    ));
    for (field, o) in &bad {
        let what = format!("observe with {field} {o:?}");
        let r = guarded(ROLE, name, check, "observe", || s.observe(o));
        expect_error(ROLE, name, check, &what, ErrorKind::Input, r);
    }
    let check = "non-finite history";
    let mut s = create::<S>(ROLE, text, seed, check);
    let history = [observation(0, f64::NAN)];
    let r = guarded(ROLE, name, check, "propose", || s.propose(view, &history));
    expect_error(ROLE, name, check, "a NaN stiffness", ErrorKind::Input, r);
    let check = "out-of-grid history";
    let mut s = create::<S>(ROLE, text, seed, check);
    let history = [observation(view.cells.len() as u32 + 7, 200.0)];
    let r = guarded(ROLE, name, check, "propose", || s.propose(view, &history));
    expect_error(
        ROLE,
        name,
        check,
        "a cell past the grid",
        ErrorKind::Input,
        r,
    );
}

/// Grids with nothing to sample, or that contradict their own geometry, are bad input.
fn refuses_bad_grids<S: Sampler>(text: &str, seed: u64) {
    const ROLE: &str = "sampler";
    let name = S::NAME;
    // Grids with nothing to sample, or that contradict their own geometry, are bad input.
    let check = "empty grid";
    let mut s = create::<S>(ROLE, text, seed, check);
    let empty = Grid::flat(0, 0, 0.001, |_, _| true);
    let r = guarded(ROLE, name, check, "propose", || {
        s.propose(&empty.view(), &[])
    });
    expect_error(ROLE, name, check, "propose", ErrorKind::Input, r);
    let r = guarded(ROLE, name, check, "estimate", || s.estimate(&empty.view()));
    let est = expect_ok(ROLE, name, check, "estimate", r);
    if !est.is_empty() {
        fail(
            ROLE,
            name,
            check,
            format!("{} estimates for no cells", est.len()),
        );
    }
    let check = "fully masked grid";
    let mut s = create::<S>(ROLE, text, seed, check);
    let masked = Grid::flat(4, 4, 0.001, |_, _| false);
    let r = guarded(ROLE, name, check, "propose", || {
        s.propose(&masked.view(), &[])
    });
    expect_error(ROLE, name, check, "propose", ErrorKind::Input, r);
    let check = "inconsistent grid";
    let mut s = create::<S>(ROLE, text, seed, check);
    let mut broken = Grid::flat(4, 4, 0.001, |_, _| true);
    broken.cells.pop();
    let r = guarded(ROLE, name, check, "propose", || {
        s.propose(&broken.view(), &[])
    });
    expect_error(
        ROLE,
        name,
        check,
        "15 cells in a 4 × 4 grid",
        ErrorKind::Input,
        r,
    );
}

/// The runtime passes the whole history to `propose`: a sampler told nothing through
/// `observe` must propose the cells of `report`, the run with `observe`.
fn proposes_from_the_history_alone<S: Sampler>(
    text: &str,
    seed: u64,
    view: &GridView<'_>,
    report: &SamplerReport,
) {
    const ROLE: &str = "sampler";
    let name = S::NAME;
    let check = "determinism";
    // The runtime passes the whole history to `propose`; a sampler told nothing through
    // `observe` must propose the same cells.
    let mut s = create::<S>(ROLE, text, seed, check);
    let mut history = Vec::new();
    for &expected in report.proposals.iter().take(5) {
        let r = guarded(ROLE, name, check, "propose", || s.propose(view, &history));
        match expect_ok(ROLE, name, check, "propose from the history alone", r) {
            Proposal::Cell(c) if c == expected => {
                history.push(observation(c, quarter_field(view, c)));
            }
            other => fail(
                ROLE,
                name,
                check,
                format!(
                    "from the history alone it proposed {other:?} after {:?}, with observe {expected}",
                    history.iter().map(|o| o.cell).collect::<Vec<_>>()
                ),
            ),
        }
    }
}

/// One run over `grid` against [`quarter_field`] until `Exhausted`, checking every proposal
/// and estimate.
fn run_sampler<S: Sampler>(
    text: &str,
    seed: u64,
    check: &str,
    grid: &GridView<'_>,
) -> SamplerReport {
    const ROLE: &str = "sampler";
    let name = S::NAME;
    let mut s = create::<S>(ROLE, text, seed, check);
    let valid_cells = grid.valid_indices().count();
    let mut history: Vec<Observation> = Vec::new();
    let mut proposals = Vec::new();
    loop {
        let r = guarded(ROLE, name, check, "propose", || s.propose(grid, &history));
        let c = match expect_ok(ROLE, name, check, "propose", r) {
            Proposal::Exhausted => break,
            Proposal::Cell(c) => c,
        };
        match grid.cell(c) {
            None => fail(
                ROLE,
                name,
                check,
                format!("proposed cell {c} of {}", grid.cells.len()),
            ),
            Some(cell) if cell.valid == 0 => {
                fail(ROLE, name, check, format!("proposed masked cell {c}"))
            }
            Some(_) if proposals.contains(&c) => fail(
                ROLE,
                name,
                check,
                format!("proposed cell {c} twice (after {proposals:?})"),
            ),
            Some(_) => {}
        }
        proposals.push(c);
        if proposals.len() > valid_cells {
            fail(ROLE, name, check, "more proposals than valid cells");
        }
        let o = observation(c, quarter_field(grid, c));
        history.push(o);
        let r = guarded(ROLE, name, check, "observe", || s.observe(&o));
        expect_ok(ROLE, name, check, "observe", r);
        let r = guarded(ROLE, name, check, "estimate", || s.estimate(grid));
        let est = expect_ok(ROLE, name, check, "estimate", r);
        check_estimates(name, check, &est, grid.cells.len());
        let r = guarded(ROLE, name, check, "model", || s.model());
        let model = expect_ok(ROLE, name, check, "model", r);
        check_model(name, check, &model);
    }
    // Exhausted stays exhausted.
    let r = guarded(ROLE, name, check, "propose", || s.propose(grid, &history));
    if expect_ok(ROLE, name, check, "propose after Exhausted", r) != Proposal::Exhausted {
        fail(ROLE, name, check, "proposed a cell after saying Exhausted");
    }
    SamplerReport {
        proposals,
        valid_cells,
    }
}

/// Estimates: one per cell, finite, std ≥ 0, probabilities in [0, 1].
fn check_estimates(name: &str, check: &str, est: &[CellEstimate], n: usize) {
    if est.len() != n {
        fail(
            "sampler",
            name,
            check,
            format!("{} estimates for {n} cells", est.len()),
        );
    }
    for (i, e) in est.iter().enumerate() {
        let ok = e.mean.is_finite()
            && e.std.is_finite()
            && e.std >= 0.0
            && (0.0..=1.0).contains(&e.p_tumor);
        if !ok {
            fail(
                "sampler",
                name,
                check,
                format!("estimate of cell {i}: {e:?}"),
            );
        }
    }
}

/// A sampler's model: finite values, valid names ([`is_valid_model_name`]), each given once
/// (what the host refuses otherwise).
fn check_model(name: &str, check: &str, model: &[ModelValue]) {
    for (i, v) in model.iter().enumerate() {
        let problem = if !is_valid_model_name(&v.name) {
            "an invalid name"
        } else if !v.value.is_finite() {
            "a non-finite value"
        } else if model[..i].iter().any(|w| w.name == v.name) {
            "a repeated name"
        } else {
            continue;
        };
        fail(
            "sampler",
            name,
            check,
            format!("model value {v:?} has {problem}"),
        );
    }
}

/// Control period of [`check_strategy`]'s plant (s): the runtime's 1 kHz.
const STRATEGY_DT: f64 = 0.001;

/// A tool pointing straight down (its z axis along −z of the base frame).
fn tool_down() -> Quat {
    Quat {
        w: 0.0,
        x: 1.0,
        y: 0.0,
        z: 0.0,
    }
}

/// A free-space plant for [`check_strategy`]: a point tool that follows each command (pose and
/// impedance: towards the target at up to 0.1 m/s; wrench: admittance, 100 N·s/m, the same
/// speed limit; hold: stays) and never touches anything, so the force reads zero.
struct FreeSpace {
    pose: Pose,
    velocity: Vec3,
    t: f64,
}

impl FreeSpace {
    fn input(&self, dt: f64) -> ControlInput {
        let mut robot = RobotState {
            t: self.t,
            pose: self.pose,
            ..RobotState::default()
        };
        robot.twist.linear = self.velocity;
        ControlInput {
            t: self.t,
            dt,
            robot,
            force: ForceSample::without_imu(self.t, Vec3::ZERO, Vec3::ZERO),
        }
    }
    fn apply(&mut self, command: &RobotCommand) {
        const V_MAX: f64 = 0.1;
        let p = self.pose.position.na();
        let desired = match command.mode {
            CommandMode::Hold => nalgebra::Vector3::zeros(),
            CommandMode::Pose | CommandMode::Impedance => {
                (command.target.position.na() - p) / STRATEGY_DT
            }
            CommandMode::Wrench => command.wrench.force.na() / 100.0,
        };
        let v = desired.cap_magnitude(V_MAX);
        self.velocity = v.into();
        self.pose.position = (p + v * STRATEGY_DT).into();
        if command.mode != CommandMode::Hold {
            self.pose.orientation = command.target.orientation;
        }
        self.t += STRATEGY_DT;
    }
}

/// One palpation of `cell` from 50 mm above it against [`FreeSpace`]: the commands until
/// `Done`, and the outcome.
fn run_strategy<P: PalpationStrategy>(
    text: &str,
    seed: u64,
    check: &str,
    cell: &GridCell,
) -> (Vec<RobotCommand>, Observation) {
    const ROLE: &str = "palpation strategy";
    let name = P::NAME;
    let mut s = create::<P>(ROLE, text, seed, check);
    let modes = s.modes();
    let start = Vec3::new(cell.point.x, cell.point.y, cell.point.z + 0.05);
    let mut plant = FreeSpace {
        pose: Pose {
            position: start,
            orientation: tool_down(),
        },
        velocity: Vec3::ZERO,
        t: 0.0,
    };
    let r = guarded(ROLE, name, check, "begin", || {
        s.begin(cell, &plant.input(STRATEGY_DT))
    });
    expect_ok(ROLE, name, check, "begin", r);
    let mut commands = Vec::new();
    loop {
        let r = guarded(ROLE, name, check, "step", || {
            s.step(&plant.input(STRATEGY_DT))
        });
        let step = expect_ok(ROLE, name, check, "step", r);
        let c = step.command;
        if !c.is_finite() {
            fail(
                ROLE,
                name,
                check,
                format!("tick {}: non-finite command {c:?}", commands.len()),
            );
        }
        if !modes.contains(c.mode) && c.mode != CommandMode::Hold {
            fail(
                ROLE,
                name,
                check,
                format!(
                    "tick {}: {:?} is not among its modes",
                    commands.len(),
                    c.mode
                ),
            );
        }
        if step.emit_waypoint != 0 && !step.waypoint.is_finite() {
            fail(
                ROLE,
                name,
                check,
                format!("tick {}: non-finite waypoint", commands.len()),
            );
        }
        commands.push(c);
        if step.status == StrategyStatus::Done {
            break;
        }
        if plant.t > 120.0 {
            fail(ROLE, name, check, "still running after 120 s of free space");
        }
        plant.apply(&c);
    }
    let r = guarded(ROLE, name, check, "outcome", || s.outcome());
    let outcome = expect_ok(ROLE, name, check, "outcome", r);
    if !outcome.is_finite() {
        fail(ROLE, name, check, format!("non-finite outcome {outcome:?}"));
    }
    (commands, outcome)
}

/// The conformance checks every palpation strategy must pass, for `config` and `seed`: bad
/// `begin` inputs are bad-input errors, not panics; a palpation in free space (nothing under
/// the cell, [`FreeSpace`]-like plant following the commands at 1 kHz) ends within 120 s,
/// every command finite and of a mode the strategy declares (or `Hold`), the outcome finite
/// and not a hit; two runs give the same commands. Returns the outcome. Panics naming the
/// strategy and the check that failed.
pub fn check_strategy<P: PalpationStrategy>(config: &P::Config, seed: u64) -> Observation {
    const ROLE: &str = "palpation strategy";
    let name = P::NAME;
    check_config::<P>(ROLE);
    let text = toml::to_string(config)
        .unwrap_or_else(|e| fail(ROLE, name, "config", format!("config is not TOML: {e}")));
    let cell = GridCell {
        u: 0,
        v: 0,
        point: Vec3::new(0.4, 0.0, 0.05),
        normal: Vec3::Z,
        valid: 1,
    };
    let check = "begin inputs";
    let mut s = create::<P>(ROLE, &text, seed, check);
    let good = FreeSpace {
        pose: Pose {
            position: Vec3::new(cell.point.x, cell.point.y, cell.point.z + 0.05),
            orientation: tool_down(),
        },
        velocity: Vec3::ZERO,
        t: 0.0,
    }
    .input(STRATEGY_DT);
    let nan = Vec3::new(f64::NAN, 0.0, 0.0);
    let mut bad_pose = good;
    bad_pose.robot.pose.position = nan;
    for (what, target, input) in [
        ("a NaN cell point", GridCell { point: nan, ..cell }, good),
        (
            "a zero cell normal",
            GridCell {
                normal: Vec3::ZERO,
                ..cell
            },
            good,
        ),
        ("a NaN robot position", cell, bad_pose),
        (
            "a zero control period",
            cell,
            ControlInput { dt: 0.0, ..good },
        ),
    ] {
        let r = guarded(ROLE, name, check, "begin", || s.begin(&target, &input));
        expect_error(ROLE, name, check, what, ErrorKind::Input, r);
    }
    let check = "free space";
    let (commands, outcome) = run_strategy::<P>(&text, seed, check, &cell);
    if outcome.hit != 0 {
        fail(
            ROLE,
            name,
            check,
            format!("a hit with nothing under the cell: {outcome:?}"),
        );
    }
    let check = "determinism";
    let (again, _) = run_strategy::<P>(&text, seed, check, &cell);
    if again != commands {
        let tick = commands
            .iter()
            .zip(&again)
            .position(|(a, b)| a != b)
            .unwrap_or(commands.len().min(again.len()));
        fail(
            ROLE,
            name,
            check,
            format!(
                "the commands differ from tick {tick} ({} and {} ticks)",
                commands.len(),
                again.len()
            ),
        );
    }
    outcome
}

/// Points on a dome of radius 10 mm over a 30 × 30 mm patch of `grid`'s plane (z up), the
/// kind of surface a contour-following run traces.
pub fn dome_points(grid: &GridInfo) -> Vec<Vec3> {
    let r: f64 = 0.010;
    let (cx, cy) = (
        grid.nu as f64 * grid.dx / 2.0,
        grid.nv as f64 * grid.dy / 2.0,
    );
    let mut points = Vec::new();
    for i in 0..15 {
        for j in 0..15 {
            let (x, y) = (-0.007 + i as f64 * 0.001, -0.007 + j as f64 * 0.001);
            let h2 = r * r - x * x - y * y;
            if h2 > 0.0 {
                points.push(Vec3::new(cx + x, cy + y, h2.sqrt() - 0.006));
            }
        }
    }
    points
}

/// The conformance checks every reconstructor must pass, for `config` and `seed`: no points
/// give an empty mesh or bad input, non-finite points and a degenerate frame are bad input,
/// never panics; [`dome_points`] on a 30 × 30 grid of 1 mm
/// give a mesh with finite vertices, at least one triangle, and triangles that index them.
/// Returns that mesh. Panics naming the reconstructor and the check that failed.
pub fn check_reconstructor<R: Reconstructor>(config: &R::Config, seed: u64) -> Mesh {
    const ROLE: &str = "reconstructor";
    let name = R::NAME;
    check_config::<R>(ROLE);
    let text = toml::to_string(config)
        .unwrap_or_else(|e| fail(ROLE, name, "config", format!("config is not TOML: {e}")));
    let info = Grid::flat(30, 30, 0.001, |_, _| true).info;
    let points = dome_points(&info);

    let check = "no points";
    let mut r = create::<R>(ROLE, &text, seed, check);
    let res = guarded(ROLE, name, check, "reconstruct", || {
        r.reconstruct(&[], &info)
    });
    match res {
        Ok(m) if m.triangles.is_empty() => {}
        Ok(m) => fail(
            ROLE,
            name,
            check,
            format!("{} triangles from no points", m.triangles.len()),
        ),
        Err(e) if e.kind == ErrorKind::Input => {}
        Err(e) => fail(
            ROLE,
            name,
            check,
            format!("expected an empty mesh or a bad input error: {e}"),
        ),
    }
    let check = "non-finite input";
    let mut r = create::<R>(ROLE, &text, seed, check);
    for bad in [f64::NAN, f64::INFINITY] {
        let mut pts = points.clone();
        pts[3].z = bad;
        let res = guarded(ROLE, name, check, "reconstruct", || {
            r.reconstruct(&pts, &info)
        });
        expect_error(
            ROLE,
            name,
            check,
            &format!("a point with z = {bad}"),
            ErrorKind::Input,
            res,
        );
    }
    let mut degenerate = info;
    degenerate.frame.orientation = Quat {
        w: 0.0,
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    let res = guarded(ROLE, name, check, "reconstruct", || {
        r.reconstruct(&points, &degenerate)
    });
    expect_error(
        ROLE,
        name,
        check,
        "a zero quaternion as the grid's frame",
        ErrorKind::Input,
        res,
    );
    let check = "dome";
    let mut r = create::<R>(ROLE, &text, seed, check);
    let res = guarded(ROLE, name, check, "reconstruct", || {
        r.reconstruct(&points, &info)
    });
    let mesh = expect_ok(ROLE, name, check, "reconstruct", res);
    if mesh.triangles.is_empty() {
        fail(ROLE, name, check, "no triangles");
    }
    if let Some(v) = mesh.vertices.iter().find(|v| !v.is_finite()) {
        fail(ROLE, name, check, format!("non-finite vertex {v:?}"));
    }
    let n = mesh.vertices.len();
    if let Some(t) = mesh
        .triangles
        .iter()
        .find(|t| t.iter().any(|&i| i as usize >= n))
    {
        fail(ROLE, name, check, format!("triangle {t:?} of {n} vertices"));
    }
    mesh
}

#[cfg(test)]
mod tests {
    //! The kit against deliberately broken plugins: every check can fail, and says which.

    use super::*;
    use serde::{Deserialize, Serialize};

    /// How [`Toy`] misbehaves.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    enum Flaw {
        /// None: a conforming sampler.
        #[default]
        None,
        /// Proposes the first cell, masked or not.
        ProposesMasked,
        /// Panics on a NaN stiffness.
        PanicsOnNan,
        /// Accepts a NaN contact point.
        AcceptsNanContact,
        /// Ignores out-of-grid history.
        IgnoresOutOfGrid,
        /// Proposes from the seed in a way that differs from one instance to the next.
        Nondeterministic,
        /// Returns one estimate too few.
        ShortEstimate,
        /// Says `Exhausted` on an empty grid instead of an input error.
        ExhaustedOnEmpty,
        /// Reports a NaN in its model.
        NanModel,
    }

    #[derive(Clone, Debug, Default, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct ToyConfig {
        flaw: Flaw,
        stride: u32,
    }

    /// A sampler that walks the valid cells in order, with one configurable flaw.
    struct Toy {
        flaw: Flaw,
        stride: u32,
        salt: u32,
    }

    static INSTANCES: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

    impl Plugin for Toy {
        type Config = ToyConfig;
        const NAME: &'static str = "toy";
        const DESCRIPTION: &'static str = "a sampler with one flaw";
        fn new(config: ToyConfig, _ctx: &Context) -> PluginResult<Self> {
            let salt = INSTANCES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            Ok(Toy {
                flaw: config.flaw,
                stride: config.stride,
                salt,
            })
        }
    }

    impl Sampler for Toy {
        fn propose(
            &mut self,
            grid: &GridView<'_>,
            history: &[Observation],
        ) -> PluginResult<Proposal> {
            let flaw = self.flaw;
            if grid.cells.len() != grid.info.len() {
                return Err(PluginError::input("inconsistent grid"));
            }
            if grid.valid_indices().next().is_none() && flaw != Flaw::ExhaustedOnEmpty {
                return Err(PluginError::input("nothing to sample"));
            }
            for o in history {
                if !o.is_finite() {
                    return Err(PluginError::input("non-finite"));
                }
                if o.cell as usize >= grid.cells.len() && flaw != Flaw::IgnoresOutOfGrid {
                    return Err(PluginError::input("out of grid"));
                }
            }
            if flaw == Flaw::ProposesMasked {
                // The first masked cell.
                let masked = grid.cells.iter().position(|c| c.valid == 0);
                if let Some(c) = masked {
                    return Ok(Proposal::Cell(c as u32));
                }
            }
            let visited: Vec<u32> = history.iter().map(|o| o.cell).collect();
            let mut free: Vec<u32> = grid
                .valid_indices()
                .filter(|c| !visited.contains(c))
                .collect();
            if flaw == Flaw::Nondeterministic && free.len() > 1 {
                let k = (self.salt * self.stride.max(1)) as usize % free.len();
                free.rotate_left(k);
            }
            Ok(free
                .first()
                .map_or(Proposal::Exhausted, |&c| Proposal::Cell(c)))
        }
        fn observe(&mut self, o: &Observation) -> PluginResult<()> {
            if self.flaw == Flaw::PanicsOnNan && o.stiffness.is_nan() {
                panic!("NaN stiffness");
            }
            let finite = match self.flaw {
                Flaw::AcceptsNanContact => o.stiffness.is_finite(),
                _ => o.is_finite(),
            };
            if !finite {
                return Err(PluginError::input("non-finite observation"));
            }
            Ok(())
        }
        fn estimate(&mut self, grid: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
            let mut n = grid.cells.len();
            if self.flaw == Flaw::ShortEstimate && n > 0 {
                n -= 1;
            }
            Ok(vec![CellEstimate::default(); n])
        }
        fn model(&mut self) -> PluginResult<Vec<ModelValue>> {
            let value = match self.flaw {
                Flaw::NanModel => f64::NAN,
                _ => f64::from(self.stride),
            };
            Ok(vec![ModelValue::new("toy.stride_cells", value)])
        }
    }

    fn failure(flaw: Flaw) -> String {
        let config = ToyConfig { flaw, stride: 1 };
        let err = catch_unwind(|| check_sampler::<Toy>(&config, 1))
            .err()
            .unwrap_or_else(|| panic!("{flaw:?} passed the kit"));
        err.downcast_ref::<String>().cloned().unwrap_or_default()
    }

    /// How [`ToyStrategy`] misbehaves.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
    #[serde(rename_all = "kebab-case")]
    enum StrategyFlaw {
        /// None: hold for 100 ticks, then done.
        #[default]
        None,
        /// Never done.
        NeverDone,
        /// A NaN command on tick 10.
        NanCommand,
        /// Panics on a NaN cell point.
        PanicsOnNanCell,
        /// Commands a mode it did not declare.
        UndeclaredMode,
    }

    #[derive(Clone, Debug, Default, Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct ToyStrategyConfig {
        flaw: StrategyFlaw,
        ticks: u32,
    }

    /// Moves 1 mm per tick down from where it began, with one configurable flaw.
    struct ToyStrategy {
        flaw: StrategyFlaw,
        ticks: u32,
        tick: u32,
        start: Vec3,
    }

    impl Plugin for ToyStrategy {
        type Config = ToyStrategyConfig;
        const NAME: &'static str = "toy-strategy";
        const DESCRIPTION: &'static str = "a strategy with one flaw";
        fn new(config: ToyStrategyConfig, _ctx: &Context) -> PluginResult<Self> {
            Ok(ToyStrategy {
                flaw: config.flaw,
                ticks: config.ticks.max(100),
                tick: 0,
                start: Vec3::ZERO,
            })
        }
    }

    impl PalpationStrategy for ToyStrategy {
        fn modes(&self) -> crate::types::ModeSet {
            crate::types::ModeSet::of(&[CommandMode::Pose])
        }
        fn begin(&mut self, target: &GridCell, input: &ControlInput) -> PluginResult<()> {
            if self.flaw == StrategyFlaw::PanicsOnNanCell {
                assert!(target.point.is_finite(), "NaN cell");
            }
            let n = target.normal.norm();
            let ok = target.point.is_finite()
                && n.is_finite()
                && n > 0.5
                && input.robot.pose.is_finite()
                && input.dt > 0.0;
            if !ok {
                return Err(PluginError::input("bad begin"));
            }
            self.start = input.robot.pose.position;
            self.tick = 0;
            Ok(())
        }
        fn step(&mut self, _input: &ControlInput) -> PluginResult<crate::types::StrategyStep> {
            self.tick += 1;
            let s = self.start;
            let mut target = Pose {
                position: Vec3::new(s.x, s.y, s.z - 0.001 * self.tick as f64),
                orientation: tool_down(),
            };
            if self.flaw == StrategyFlaw::NanCommand && self.tick == 10 {
                target.position.z = f64::NAN;
            }
            let mut command = RobotCommand::pose(target);
            if self.flaw == StrategyFlaw::UndeclaredMode {
                command = RobotCommand::wrench(Vec3::ZERO, tool_down());
            }
            let status = match self.flaw {
                StrategyFlaw::NeverDone => StrategyStatus::Running,
                _ if self.tick < self.ticks => StrategyStatus::Running,
                _ => StrategyStatus::Done,
            };
            let step = crate::types::StrategyStep {
                command,
                status,
                ..Default::default()
            };
            Ok(step)
        }
        fn outcome(&mut self) -> PluginResult<Observation> {
            Ok(Observation::default())
        }
    }

    #[test]
    fn each_strategy_flaw_fails_the_check_that_covers_it() {
        check_strategy::<ToyStrategy>(&ToyStrategyConfig::default(), 1);
        for (flaw, check) in [
            (
                StrategyFlaw::NeverDone,
                "`free space`: still running after 120 s",
            ),
            (
                StrategyFlaw::NanCommand,
                "`free space`: tick 9: non-finite command",
            ),
            (
                StrategyFlaw::PanicsOnNanCell,
                "`begin inputs`: panicked in `begin`: NaN cell",
            ),
            (
                StrategyFlaw::UndeclaredMode,
                "`free space`: tick 0: Wrench is not among its modes",
            ),
        ] {
            let config = ToyStrategyConfig { flaw, ticks: 100 };
            let err = catch_unwind(|| check_strategy::<ToyStrategy>(&config, 1))
                .err()
                .unwrap_or_else(|| panic!("{flaw:?} passed the kit"));
            let msg = err.downcast_ref::<String>().cloned().unwrap_or_default();
            assert!(
                msg.starts_with("conformance: palpation strategy `toy-strategy` fails "),
                "{flaw:?}: {msg}"
            );
            assert!(msg.contains(check), "{flaw:?}: {msg}");
        }
    }

    #[test]
    fn a_conforming_sampler_passes_and_reports_its_proposals() {
        let report = check_sampler::<Toy>(&ToyConfig::default(), 3);
        assert_eq!(report.valid_cells, 28);
        let expected: Vec<u32> = masked_grid().view().valid_indices().collect();
        assert_eq!(report.proposals, expected);
    }

    #[test]
    fn each_flaw_fails_the_check_that_covers_it_naming_the_sampler() {
        for (flaw, check) in [
            (
                Flaw::ProposesMasked,
                "`exhaustion`: proposed masked cell 15",
            ),
            (
                Flaw::PanicsOnNan,
                "`non-finite observation`: panicked in `observe`: NaN stiffness",
            ),
            (
                Flaw::AcceptsNanContact,
                "`non-finite observation`: observe with contact",
            ),
            (Flaw::IgnoresOutOfGrid, "`out-of-grid history`"),
            (Flaw::Nondeterministic, "`determinism`: seed 1 gave"),
            (
                Flaw::ShortEstimate,
                "`exhaustion`: 29 estimates for 30 cells",
            ),
            (
                Flaw::ExhaustedOnEmpty,
                "`empty grid`: propose: expected a bad input error, got Ok(Exhausted)",
            ),
            (
                Flaw::NanModel,
                "`exhaustion`: model value ModelValue { name: \"toy.stride_cells\", value: NaN } has a non-finite value",
            ),
        ] {
            let msg = failure(flaw);
            assert!(
                msg.starts_with("conformance: sampler `toy` fails "),
                "{flaw:?}: {msg}"
            );
            assert!(msg.contains(check), "{flaw:?}: {msg}");
        }
    }
}
