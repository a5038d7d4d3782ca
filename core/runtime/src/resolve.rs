//! Finding an experiment's plugins, checking it without running it, and creating one trial's
//! plugin instances.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use seebelow_sdk::*;

use crate::config::{ClockMode, Experiment};
use crate::error::{CallError, Failure, RuntimeError};
use crate::loader::{self, Library, PluginInfo, Registry};
use crate::plugin::*;
use crate::seeds::derive_seed;

/// The plugins an experiment uses, resolved once.
pub struct Resolved {
    /// Per role: plugin and library.
    pub plugins: BTreeMap<Role, (PluginInfo, Arc<Library>)>,
    /// Libraries skipped while scanning, with the reason.
    pub skipped: Vec<String>,
}

/// The search directories for an experiment.
pub fn plugin_dirs(exp: &Experiment, extra: &[PathBuf]) -> Vec<PathBuf> {
    let mut dirs = extra.to_vec();
    dirs.extend(exp.plugin_dirs());
    dirs.extend(loader::default_dirs());
    dirs
}

/// Finds every plugin the experiment names; fails on the first one missing or ambiguous, and
/// when a directory of `extra_dirs` (`--plugin-path`) does not exist. Libraries skipped while
/// scanning are logged as warnings and kept in [`Resolved::skipped`].
pub fn resolve(exp: &Experiment, extra_dirs: &[PathBuf]) -> Result<Resolved, RuntimeError> {
    loader::check_dirs(extra_dirs)?;
    let needs_scan = exp.roles.values().any(|t| t.library.is_none());
    let registry = if needs_scan {
        Registry::scan(&plugin_dirs(exp, extra_dirs))
    } else {
        Registry::default()
    };
    for s in &registry.skipped {
        tracing::warn!("skipped: {s}");
    }
    let mut plugins = BTreeMap::new();
    for (role, table) in &exp.roles {
        let found = registry.resolve(*role, &table.plugin, table.library.as_deref())?;
        plugins.insert(*role, found);
    }
    Ok(Resolved {
        plugins,
        skipped: registry.skipped,
    })
}

/// Checks an experiment without running it: resolves and creates every plugin once.
pub fn check(exp: &Experiment, extra_dirs: &[PathBuf]) -> Result<Resolved, RuntimeError> {
    let resolved = resolve(exp, extra_dirs)?;
    let dir = std::env::temp_dir();
    let mut plugins = create_plugins(exp, &resolved, 0, exp.experiment.seed, &dir)?;
    // Everything up to the first motion: one scan, registered (no robot command is sent), so
    // that an ROI off the scanned surface or a grid the registration refuses fails here too.
    // In the base frame, as the trial's sensing stage maps it (`[calibration] camera_to_base`).
    let frame = plugins.scene.frame()?;
    let cloud =
        crate::calibration::Calibration::of(exp)?.cloud_to_base(plugins.scene.capture()?, frame);
    let registered = plugins
        .registration
        .register(&cloud)
        .map_err(|e| config_or_call(exp, e))?;
    check_grid(exp, &registered.grid)?;
    drop(plugins);
    Ok(resolved)
}

/// A registered grid must have cells to palpate: none means the ROI misses the scanned surface.
pub(crate) fn check_grid(exp: &Experiment, grid: &Grid) -> Result<usize, RuntimeError> {
    let valid = grid.cells.iter().filter(|c| c.valid != 0).count();
    if valid == 0 {
        return Err(RuntimeError::Config(exp.plugin_config_error(
            Role::Registration,
            Some("roi"),
            &format!(
                "the registered grid has no valid cell ({} cells, none on the scanned surface): the ROI does not lie on the scan",
                grid.cells.len()
            ),
        )));
    }
    Ok(valid)
}

/// One trial's plugin instances.
pub(crate) struct Plugins {
    pub(crate) world: Option<WorldHandle>,
    pub(crate) scene: SceneHandle,
    pub(crate) sensor: ForceSensorHandle,
    pub(crate) robot: RobotHandle,
    pub(crate) registration: RegistrationHandle,
    pub(crate) sampler: SamplerHandle,
    pub(crate) strategy: StrategyHandle,
    pub(crate) reconstructor: ReconstructorHandle,
}

pub(crate) fn create_plugins(
    exp: &Experiment,
    resolved: &Resolved,
    trial: u32,
    seed: u64,
    dir: &Path,
) -> Result<Plugins, RuntimeError> {
    let run_dir = dir.to_string_lossy().into_owned();
    let safety = SafetyLimits {
        hard_force_limit_n: exp.safety.hard_force_limit_n,
        max_command_force_n: exp.safety.max_command_force_n,
        max_speed_m_s: exp.safety.max_speed_m_s,
    };
    let make = |role: Role, world: Option<&WorldHandle>| -> Result<Instance, RuntimeError> {
        let missing = || RuntimeError::Internal(format!("no plugin resolved for {role}"));
        let (info, lib) = resolved.plugins.get(&role).ok_or_else(missing)?;
        let table = exp.roles.get(&role).ok_or_else(missing)?;
        let text = toml::to_string(&table.config).unwrap_or_default();
        let spec = CreateSpec {
            seed: derive_seed(seed, role as u64),
            trial,
            run_dir: &run_dir,
            world,
            safety,
        };
        Instance::create(info, lib.clone(), &text, &spec).map_err(|e| config_or_call(exp, e))
    };
    let world = match resolved.plugins.contains_key(&Role::World) {
        true => Some(WorldHandle::new(make(Role::World, None)?)?),
        false => None,
    };
    let w = world.as_ref();
    let mut robot = RobotHandle::new(make(Role::Robot, w)?)?;
    let mut strategy = StrategyHandle::new(make(Role::PalpationStrategy, w)?)?;
    check_devices(exp, &mut robot, &mut strategy)?;
    Ok(Plugins {
        scene: SceneHandle::new(make(Role::SceneSource, w)?)?,
        sensor: ForceSensorHandle::new(make(Role::ForceSensor, w)?)?,
        robot,
        registration: RegistrationHandle::new(make(Role::Registration, w)?)?,
        sampler: SamplerHandle::new(make(Role::Sampler, w)?)?,
        strategy,
        reconstructor: ReconstructorHandle::new(make(Role::Reconstructor, w)?)?,
        world,
    })
}

/// A config error at the first of `keys` that the config sets (else at the file).
fn located(exp: &Experiment, keys: &[&str], message: String) -> RuntimeError {
    let found = keys
        .iter()
        .find_map(|k| exp.sources.locate(k).map(|l| (l, *k)));
    let (location, key) = found.unwrap_or_else(|| {
        let file = crate::error::Location::file(&exp.path);
        (file, keys.first().copied().unwrap_or_default())
    });
    RuntimeError::Config(crate::error::ConfigError::Invalid {
        location,
        key: key.to_string(),
        message,
    })
}

/// The robot must take the strategy's command modes and the runtime's (hold, pose), and run on
/// a clock that suits it: a located config error otherwise, at `check` as at `run`.
fn check_devices(
    exp: &Experiment,
    robot: &mut RobotHandle,
    strategy: &mut StrategyHandle,
) -> Result<RobotInfo, RuntimeError> {
    let info = robot.info()?;
    let (r, s) = (robot.name().to_string(), strategy.name().to_string());
    let runtime = ModeSet::of(&[CommandMode::Hold, CommandMode::Pose]);
    let lacking = runtime.missing_from(info.modes);
    if !lacking.is_empty() {
        let message = format!(
            "robot `{r}` accepts the command modes {{{}}} but not {{{lacking}}}, which the runtime's retract uses",
            info.modes
        );
        return Err(located(exp, &["robot.plugin", "robot"], message));
    }
    let lacking = strategy.modes()?.missing_from(info.modes);
    if !lacking.is_empty() {
        let message = format!(
            "strategy `{s}` commands {{{lacking}}}, which robot `{r}` does not accept (it accepts {{{}}}); choose a mode it has, e.g. `command_mode = \"{}\"`",
            info.modes,
            [CommandMode::Wrench, CommandMode::Impedance]
                .into_iter()
                .find(|m| info.modes.contains(*m))
                .map_or("wrench", CommandMode::name)
        );
        return Err(located(
            exp,
            &["strategy.command_mode", "strategy.plugin"],
            message,
        ));
    }
    let clock = exp.experiment.clock;
    let clock_error = match (clock, info.simulated != 0, info.blocking_step != 0) {
        (ClockMode::Virtual, false, _) => Some(format!(
            "robot `{r}` is hardware: it cannot run on the virtual clock; use clock = \"{}\"",
            if info.blocking_step != 0 {
                "device"
            } else {
                "realtime"
            }
        )),
        (ClockMode::Device, _, false) => Some(format!(
            "clock = \"device\" needs a robot whose step blocks until its next state; robot `{r}` integrates at once: use \"virtual\" or \"realtime\""
        )),
        (ClockMode::Realtime, _, true) => Some(format!(
            "robot `{r}` paces the loop itself (its step blocks until its next state): use clock = \"device\", not \"realtime\""
        )),
        _ => None,
    };
    if let Some(message) = clock_error {
        return Err(located(exp, &["experiment.clock", "experiment"], message));
    }
    let rate = exp.control.rate_hz;
    if info.blocking_step != 0 && (rate - info.rate_hz).abs() > 0.01 * info.rate_hz {
        let message = format!(
            "robot `{r}` streams its state at {} Hz and paces the loop: set `rate_hz` = {} (it is {rate} Hz)",
            info.rate_hz, info.rate_hz
        );
        return Err(located(exp, &["control.rate_hz", "control"], message));
    }
    Ok(info)
}

/// A plugin's config error becomes a located config error; anything else stays a call error.
pub(crate) fn config_or_call(exp: &Experiment, e: CallError) -> RuntimeError {
    match e.failure {
        Failure::Plugin(ErrorKind::Config) => RuntimeError::Config(exp.plugin_config_error(
            e.role,
            e.key.as_deref(),
            &format!("plugin `{}`: {}", e.plugin, e.message),
        )),
        _ => RuntimeError::Call(e),
    }
}
