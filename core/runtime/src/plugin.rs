//! Host-side handles on plugin instances: safe calls through the C ABI, with every output
//! checked (finite numbers, consistent indices, known enum codes) before the runtime uses it.
//!
//! A handle is made for one role and checks it: `SamplerHandle::new` refuses an instance of a
//! robot plugin ([`LoadError::WrongRole`]), so no safe code can call a function table as
//! another role's.

use std::ffi::c_void;
use std::sync::Arc;

use seebelow_sdk::abi::*;
use seebelow_sdk::*;

use crate::error::{CallError, Failure, LoadError};
use crate::loader::{Library, PluginInfo};

/// One live plugin instance. Destroyed (by its own library) when dropped; holds its library.
pub struct Instance {
    name: String,
    role: Role,
    descriptor: PluginDescriptor,
    ptr: *mut c_void,
    lib: Arc<Library>,
}

// SAFETY: every role trait requires `Send`, so instances may move between threads; a handle is
// used by one thread at a time (`&mut self` on every call).
unsafe impl Send for Instance {}

/// Per-instance creation parameters.
pub struct CreateSpec<'a> {
    /// Seed for the instance.
    pub seed: u64,
    /// Trial number.
    pub trial: u32,
    /// The trial's run directory.
    pub run_dir: &'a str,
    /// The trial's world, passed on only if it comes from the same library.
    pub world: Option<&'a WorldHandle>,
    /// The trial's safety limits, for plugins to validate their config against.
    pub safety: SafetyLimits,
}

impl Instance {
    /// Creates an instance of `info` (from `lib`) with TOML config text.
    pub fn create(
        info: &PluginInfo,
        lib: Arc<Library>,
        config: &str,
        spec: &CreateSpec<'_>,
    ) -> Result<Self, CallError> {
        let descriptor = *info.descriptor(&lib).ok_or_else(|| {
            invalid(
                &info.name,
                info.role,
                "create",
                format!(
                    "the plugin was found in {}, not in {}",
                    info.library_path.display(),
                    lib.path.display()
                ),
            )
        })?;
        let world = spec
            .world
            .filter(|w| Arc::ptr_eq(&w.0.lib, &lib))
            .map_or(std::ptr::null_mut(), |w| w.0.ptr);
        let table = toml::from_str::<toml::Table>(config).map_err(|e| CallError {
            plugin: info.name.clone(),
            role: info.role,
            call: "create",
            failure: Failure::Plugin(ErrorKind::Config),
            message: format!("the config is not a TOML table: {}", e.message().trim()),
            key: None,
        })?;
        // The host owns the flat entries (and the text they view) until `create` returns.
        let flat = flatten_config(&table);
        let entries = config_entries(&flat);
        let ctx = CreateContext {
            seed: spec.seed,
            trial: spec.trial,
            run_dir: AbiStr::new(spec.run_dir),
            world,
            safety: spec.safety,
            config: AbiSlice::new(&entries),
        };
        let mut ptr: *mut c_void = std::ptr::null_mut();
        // SAFETY: config and ctx outlive the call; `ptr` is a valid out pointer.
        let status = unsafe { (descriptor.create)(AbiStr::new(config), &ctx, &mut ptr) };
        let mut inst = Self {
            name: info.name.clone(),
            role: info.role,
            descriptor,
            ptr,
            lib,
        };
        inst.check("create", status)?;
        if inst.ptr.is_null() {
            return Err(inst.invalid("create", "null instance".into()));
        }
        Ok(inst)
    }

    /// The plugin's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The plugin's role.
    pub fn role(&self) -> Role {
        self.role
    }

    /// The library this instance comes from.
    pub fn library(&self) -> &Arc<Library> {
        &self.lib
    }

    fn check(&mut self, call: &'static str, status: Status) -> Result<(), CallError> {
        if status == STATUS_OK {
            return Ok(());
        }
        // SAFETY: read on the same thread right after the failing call.
        let info = unsafe { (self.lib.descriptor().last_error)() };
        // SAFETY: the view is valid until the next failing call on this thread.
        let (message, key) = unsafe { (info.message.as_str().into_owned(), info.key.as_str()) };
        let kind = if status == STATUS_PANIC {
            ErrorKind::Panic
        } else {
            ErrorKind::from_code(info.kind)
        };
        Err(CallError {
            plugin: self.name.clone(),
            role: self.role,
            call,
            failure: Failure::Plugin(kind),
            message,
            key: (!key.is_empty()).then(|| key.into_owned()),
        })
    }

    fn invalid(&self, call: &'static str, message: String) -> CallError {
        invalid(&self.name, self.role, call, message)
    }

    fn non_finite(&self, call: &'static str, what: &str) -> CallError {
        CallError {
            plugin: self.name.clone(),
            role: self.role,
            call,
            failure: Failure::NonFinite,
            message: what.to_string(),
            key: None,
        }
    }

    /// The function table of role `V::ROLE`, refused when the instance plays another role.
    fn vtable<V: RoleTable>(&self) -> Result<V, LoadError> {
        if self.role != V::ROLE {
            return Err(LoadError::WrongRole {
                name: self.name.clone(),
                expected: V::ROLE,
                actual: self.role,
            });
        }
        // SAFETY: the role matches `V`'s, the loader checked the table is non-null, and a
        // descriptor of that role points to that role's table (the SDK's export builds both).
        Ok(unsafe { *(self.descriptor.vtable as *const V) })
    }
}

/// One value of a plugin's config table, flattened (what [`CreateContext::config`] views).
#[derive(Clone, Debug, PartialEq)]
pub struct FlatEntry {
    /// The dotted key: nested tables as `a.b`, array elements as `key.0`, `key.1` …
    pub key: String,
    /// The value.
    pub value: FlatValue,
}

/// A flattened config value.
#[derive(Clone, Debug, PartialEq)]
pub enum FlatValue {
    /// A boolean.
    Bool(bool),
    /// An integer.
    Int(i64),
    /// A floating-point number.
    Float(f64),
    /// A string, or a TOML date-time as its TOML text.
    String(String),
}

/// Flattens a config table into typed values with dotted keys, in the table's order; empty
/// arrays and tables give no entry.
pub fn flatten_config(table: &toml::Table) -> Vec<FlatEntry> {
    fn walk(key: String, value: &toml::Value, out: &mut Vec<FlatEntry>) {
        let value = match value {
            toml::Value::Boolean(b) => FlatValue::Bool(*b),
            toml::Value::Integer(i) => FlatValue::Int(*i),
            toml::Value::Float(f) => FlatValue::Float(*f),
            toml::Value::String(s) => FlatValue::String(s.clone()),
            toml::Value::Datetime(d) => FlatValue::String(d.to_string()),
            toml::Value::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    walk(format!("{key}.{i}"), item, out);
                }
                return;
            }
            toml::Value::Table(table) => {
                for (k, v) in table {
                    walk(format!("{key}.{k}"), v, out);
                }
                return;
            }
        };
        out.push(FlatEntry { key, value });
    }
    let mut out = Vec::new();
    for (k, v) in table {
        walk(k.clone(), v, &mut out);
    }
    out
}

/// The ABI views of flattened entries; they borrow from `flat`.
pub fn config_entries(flat: &[FlatEntry]) -> Vec<ConfigEntry> {
    flat.iter()
        .map(|e| {
            let (kind, int_value, float_value, string_value) = match &e.value {
                FlatValue::Bool(b) => (config_type::BOOL, i64::from(*b), 0.0, AbiStr::EMPTY),
                FlatValue::Int(i) => (config_type::INT, *i, *i as f64, AbiStr::EMPTY),
                FlatValue::Float(f) => (config_type::FLOAT, 0, *f, AbiStr::EMPTY),
                FlatValue::String(s) => (config_type::STRING, 0, 0.0, AbiStr::new(s)),
            };
            ConfigEntry {
                key: AbiStr::new(&e.key),
                kind,
                int_value,
                float_value,
                string_value,
            }
        })
        .collect()
}

/// A call error for an inconsistent value returned by `plugin`.
fn invalid(plugin: &str, role: Role, call: &'static str, message: String) -> CallError {
    CallError {
        plugin: plugin.to_string(),
        role,
        call,
        failure: Failure::Invalid,
        message,
        key: None,
    }
}

/// A function table and the role whose descriptors point to it.
trait RoleTable: Copy {
    /// The role.
    const ROLE: Role;
}

macro_rules! role_tables {
    ($($t:ty => $role:ident),+ $(,)?) => {
        $(impl RoleTable for $t {
            const ROLE: Role = Role::$role;
        })+
    };
}

role_tables! {
    WorldVtable => World,
    SceneSourceVtable => SceneSource,
    ForceSensorVtable => ForceSensor,
    RobotVtable => Robot,
    RegistrationVtable => Registration,
    SamplerVtable => Sampler,
    StrategyVtable => PalpationStrategy,
    ReconstructorVtable => Reconstructor,
}

/// Decodes a strategy's step as the plugin `plugin` wrote it: unknown codes are refused.
pub(crate) fn decode_step(plugin: &str, raw: AbiStrategyStep) -> Result<StrategyStep, CallError> {
    StrategyStep::try_from(raw)
        .map_err(|e| invalid(plugin, Role::PalpationStrategy, "step", e.to_string()))
}

impl Drop for Instance {
    fn drop(&mut self) {
        if !self.ptr.is_null() {
            // SAFETY: created by this descriptor's `create`, destroyed once.
            unsafe { (self.descriptor.destroy)(self.ptr) };
            self.ptr = std::ptr::null_mut();
        }
    }
}

fn check_mesh(inst: &Instance, call: &'static str, mesh: &Mesh) -> Result<(), CallError> {
    if let Some(i) = mesh.vertices.iter().position(|v| !v.is_finite()) {
        return Err(inst.non_finite(call, &format!("mesh vertex {i} is {:?}", mesh.vertices[i])));
    }
    let n = mesh.vertices.len() as u32;
    if let Some(t) = mesh.triangles.iter().find(|t| t.iter().any(|&i| i >= n)) {
        return Err(inst.invalid(call, format!("triangle {t:?} indexes past {n} vertices")));
    }
    Ok(())
}

/// A world instance.
pub struct WorldHandle(Instance, WorldVtable);

impl WorldHandle {
    /// Wraps a world instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// The ground-truth tumor surface, if the world knows it.
    pub fn ground_truth(&mut self) -> Result<Option<Mesh>, CallError> {
        let mut out = AbiMesh::default();
        let mut has = 0u8;
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.ground_truth)(self.0.ptr, &mut out, &mut has) };
        self.0.check("ground_truth", st)?;
        if has == 0 {
            return Ok(None);
        }
        // SAFETY: the view is valid until the next call on this instance.
        let mesh = unsafe { out.to_mesh() };
        check_mesh(&self.0, "ground_truth", &mesh)?;
        Ok(Some(mesh))
    }
}

/// A scene-source instance.
pub struct SceneHandle(Instance, SceneSourceVtable);

impl SceneHandle {
    /// Wraps a scene-source instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// Captures a point cloud (non-finite points are errors).
    pub fn capture(&mut self) -> Result<Vec<Vec3>, CallError> {
        let mut out = AbiSlice::EMPTY;
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.capture)(self.0.ptr, &mut out) };
        self.0.check("capture", st)?;
        // SAFETY: the view is valid until the next call on this instance.
        let points = unsafe { out.as_slice() }.to_vec();
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(self
                .0
                .non_finite("capture", &format!("point {i} is {:?}", points[i])));
        }
        Ok(points)
    }
    /// The frame of the captured points.
    pub fn frame(&mut self) -> Result<CloudFrame, CallError> {
        let mut code = u32::MAX;
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.frame)(self.0.ptr, &mut code) };
        self.0.check("frame", st)?;
        CloudFrame::try_from(code).map_err(|e| self.0.invalid("frame", e.to_string()))
    }
}

/// A force-sensor instance.
pub struct ForceSensorHandle(Instance, ForceSensorVtable);

impl ForceSensorHandle {
    /// Wraps a force-sensor instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// The plugin's name.
    pub fn name(&self) -> &str {
        self.0.name()
    }
    /// Reads a sample at `t` (s); a valid sample must be finite.
    pub fn read(&mut self, t: f64) -> Result<ForceSample, CallError> {
        let mut out = ForceSample::default();
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.read)(self.0.ptr, t, &mut out) };
        self.0.check("read", st)?;
        let finite = out.force.is_finite() && out.torque.is_finite() && out.t.is_finite();
        if out.valid != 0 && !(finite && (out.has_orientation == 0 || out.rpy.is_finite())) {
            return Err(self.0.non_finite("read", &format!("sample {out:?}")));
        }
        Ok(out)
    }
}

/// A robot instance.
pub struct RobotHandle(Instance, RobotVtable);

impl RobotHandle {
    /// Wraps a robot instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    fn checked(&self, call: &'static str, s: RobotState) -> Result<RobotState, CallError> {
        if s.is_finite() {
            Ok(s)
        } else {
            Err(self.0.non_finite(call, &format!("robot state {s:?}")))
        }
    }
    /// What the robot is and does; a rate that is not finite and positive is refused.
    pub fn info(&mut self) -> Result<RobotInfo, CallError> {
        let mut out = RobotInfo::default();
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.info)(self.0.ptr, &mut out) };
        self.0.check("info", st)?;
        if !(out.rate_hz.is_finite() && out.rate_hz > 0.0) {
            return Err(self
                .0
                .non_finite("info", &format!("rate_hz {}", out.rate_hz)));
        }
        Ok(out)
    }
    /// The plugin's name.
    pub fn name(&self) -> &str {
        self.0.name()
    }
    /// The current state.
    pub fn state(&mut self) -> Result<RobotState, CallError> {
        let mut out = RobotState::default();
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.state)(self.0.ptr, &mut out) };
        self.0.check("state", st)?;
        self.checked("state", out)
    }
    /// Sends a command.
    pub fn command(&mut self, command: &RobotCommand) -> Result<(), CallError> {
        let raw = AbiRobotCommand::from(command);
        // SAFETY: valid instance and input pointers.
        let st = unsafe { (self.1.command)(self.0.ptr, &raw) };
        self.0.check("command", st)
    }
    /// Advances by `dt` (s).
    pub fn step(&mut self, dt: f64) -> Result<RobotState, CallError> {
        let mut out = RobotState::default();
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.step)(self.0.ptr, dt, &mut out) };
        self.0.check("step", st)?;
        self.checked("step", out)
    }
}

/// A registration instance.
pub struct RegistrationHandle(Instance, RegistrationVtable);

impl RegistrationHandle {
    /// Wraps a registration instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// Registers a cloud; the grid must be consistent and finite.
    pub fn register(&mut self, cloud: &[Vec3]) -> Result<RegistrationResult, CallError> {
        let mut r = AbiRegistration::default();
        // SAFETY: valid instance; the cloud outlives the call.
        let st = unsafe { (self.1.register)(self.0.ptr, AbiSlice::new(cloud), &mut r) };
        self.0.check("register", st)?;
        // SAFETY: views valid until the next call on this instance.
        let result = unsafe {
            RegistrationResult {
                grid: Grid {
                    info: r.grid.info,
                    cells: r.grid.cells.as_slice().to_vec(),
                },
                surface_mesh: r.surface_mesh.to_mesh(),
                roi_mesh: r.roi_mesh.to_mesh(),
            }
        };
        let g = &result.grid;
        if g.cells.len() != g.info.len() {
            return Err(self.0.invalid(
                "register",
                format!(
                    "grid has {} cells but its info says {}×{}",
                    g.cells.len(),
                    g.info.nu,
                    g.info.nv
                ),
            ));
        }
        if !(g.info.dx.is_finite() && g.info.dy.is_finite() && g.info.frame.is_finite()) {
            return Err(self.0.non_finite("register", "grid spacing or frame"));
        }
        for (i, c) in g.cells.iter().enumerate() {
            if g.info.index(c.u, c.v) != Some(i as u32) {
                return Err(self.0.invalid(
                    "register",
                    format!("cell {i} has address ({}, {})", c.u, c.v),
                ));
            }
            if c.valid != 0 && !(c.point.is_finite() && c.normal.is_finite()) {
                return Err(self.0.non_finite("register", &format!("cell {i}: {c:?}")));
            }
        }
        check_mesh(&self.0, "register", &result.surface_mesh)?;
        check_mesh(&self.0, "register", &result.roi_mesh)?;
        Ok(result)
    }
}

/// A sampler instance.
pub struct SamplerHandle(Instance, SamplerVtable);

impl SamplerHandle {
    /// Wraps a sampler instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// The plugin's name.
    pub fn name(&self) -> &str {
        self.0.name()
    }
    /// The next cell; it must be a valid cell of the grid.
    pub fn propose(
        &mut self,
        grid: &GridView<'_>,
        history: &[Observation],
    ) -> Result<Proposal, CallError> {
        let abi_grid = AbiGrid::new(grid);
        let mut out = AbiProposal::default();
        // SAFETY: valid instance; inputs outlive the call.
        let st =
            unsafe { (self.1.propose)(self.0.ptr, &abi_grid, AbiSlice::new(history), &mut out) };
        self.0.check("propose", st)?;
        if out.exhausted != 0 {
            return Ok(Proposal::Exhausted);
        }
        match grid.cell(out.cell) {
            Some(c) if c.valid != 0 => Ok(Proposal::Cell(out.cell)),
            Some(_) => Err(self
                .0
                .invalid("propose", format!("cell {} is masked out", out.cell))),
            None => Err(self.0.invalid(
                "propose",
                format!(
                    "cell {} is outside the {}-cell grid",
                    out.cell,
                    grid.cells.len()
                ),
            )),
        }
    }
    /// Hands over an observation.
    pub fn observe(&mut self, observation: &Observation) -> Result<(), CallError> {
        // SAFETY: valid instance and input.
        let st = unsafe { (self.1.observe)(self.0.ptr, observation) };
        self.0.check("observe", st)
    }
    /// The per-cell estimate; one finite entry per cell.
    pub fn estimate(&mut self, grid: &GridView<'_>) -> Result<Vec<CellEstimate>, CallError> {
        let abi_grid = AbiGrid::new(grid);
        let mut out = AbiSlice::EMPTY;
        // SAFETY: valid instance; inputs outlive the call.
        let st = unsafe { (self.1.estimate)(self.0.ptr, &abi_grid, &mut out) };
        self.0.check("estimate", st)?;
        // SAFETY: the view is valid until the next call on this instance.
        let est = unsafe { out.as_slice() }.to_vec();
        if est.len() != grid.cells.len() {
            return Err(self.0.invalid(
                "estimate",
                format!("{} entries for {} cells", est.len(), grid.cells.len()),
            ));
        }
        if let Some(i) = est
            .iter()
            .position(|e| !(e.mean.is_finite() && e.std.is_finite() && e.p_tumor.is_finite()))
        {
            return Err(self
                .0
                .non_finite("estimate", &format!("cell {i}: {:?}", est[i])));
        }
        Ok(est)
    }
    /// The named numbers describing the model behind the last estimate, copied; a non-finite
    /// value, an invalid name ([`is_valid_model_name`]) or a repeated one is refused.
    pub fn model(&mut self) -> Result<Vec<ModelValue>, CallError> {
        let mut out = AbiSlice::EMPTY;
        // SAFETY: valid instance and out pointer.
        let st = unsafe { (self.1.model)(self.0.ptr, &mut out) };
        self.0.check("model", st)?;
        // SAFETY: the views (the slice and each name) are valid until the next call on this
        // instance; everything is copied here.
        let values: Vec<ModelValue> = unsafe { out.as_slice() }
            .iter()
            .map(|v| ModelValue {
                // SAFETY: as above.
                name: unsafe { v.name.as_str() }.into_owned(),
                value: v.value,
            })
            .collect();
        check_model(&self.0, &values)?;
        Ok(values)
    }
}

/// Refuses a model with a non-finite value, an invalid name or a name given twice.
fn check_model(inst: &Instance, values: &[ModelValue]) -> Result<(), CallError> {
    for (i, v) in values.iter().enumerate() {
        if !is_valid_model_name(&v.name) {
            return Err(inst.invalid(
                "model",
                format!(
                    "value {i} has the invalid name {:?} (1 to {MAX_MODEL_NAME_LEN} ASCII letters, digits, `_`, `-` or `.`, starting with a letter)",
                    v.name
                ),
            ));
        }
        if !v.value.is_finite() {
            return Err(inst.non_finite("model", &format!("{} = {}", v.name, v.value)));
        }
        if values[..i].iter().any(|w| w.name == v.name) {
            return Err(inst.invalid("model", format!("{} is given twice", v.name)));
        }
    }
    Ok(())
}

/// A palpation-strategy instance.
pub struct StrategyHandle(Instance, StrategyVtable);

impl StrategyHandle {
    /// Wraps a strategy instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// The plugin's name.
    pub fn name(&self) -> &str {
        self.0.name()
    }
    /// The command modes its steps use.
    pub fn modes(&mut self) -> Result<ModeSet, CallError> {
        let mut out = ModeSet::default();
        // SAFETY: valid instance and out pointers.
        let st = unsafe { (self.1.modes)(self.0.ptr, &mut out) };
        self.0.check("modes", st)?;
        Ok(out)
    }
    /// Starts a palpation.
    pub fn begin(&mut self, target: &GridCell, input: &ControlInput) -> Result<(), CallError> {
        // SAFETY: valid instance and inputs.
        let st = unsafe { (self.1.begin)(self.0.ptr, target, input) };
        self.0.check("begin", st)
    }
    /// One tick. The command is not checked here: the safety stage does that.
    pub fn step(&mut self, input: &ControlInput) -> Result<StrategyStep, CallError> {
        let mut raw = AbiStrategyStep::default();
        // SAFETY: valid instance, input and out pointers.
        let st = unsafe { (self.1.step)(self.0.ptr, input, &mut raw) };
        self.0.check("step", st)?;
        let out = decode_step(&self.0.name, raw)?;
        if out.emit_waypoint != 0 && !out.waypoint.is_finite() {
            return Err(self
                .0
                .non_finite("step", &format!("waypoint {:?}", out.waypoint)));
        }
        Ok(out)
    }
    /// The finished palpation's outcome (all fields finite).
    pub fn outcome(&mut self) -> Result<Observation, CallError> {
        let mut out = Observation::default();
        // SAFETY: valid instance and out pointer.
        let st = unsafe { (self.1.outcome)(self.0.ptr, &mut out) };
        self.0.check("outcome", st)?;
        if !out.is_finite() {
            return Err(self.0.non_finite("outcome", &format!("{out:?}")));
        }
        Ok(out)
    }
}

/// A reconstructor instance.
pub struct ReconstructorHandle(Instance, ReconstructorVtable);

impl ReconstructorHandle {
    /// Wraps a reconstructor instance; an instance of another role is refused.
    pub fn new(inst: Instance) -> Result<Self, LoadError> {
        let vt = inst.vtable()?;
        Ok(Self(inst, vt))
    }
    /// Reconstructs a mesh from points.
    pub fn reconstruct(&mut self, points: &[Vec3], grid: &GridInfo) -> Result<Mesh, CallError> {
        let mut out = AbiMesh::default();
        // SAFETY: valid instance; inputs outlive the call.
        let st = unsafe { (self.1.reconstruct)(self.0.ptr, AbiSlice::new(points), grid, &mut out) };
        self.0.check("reconstruct", st)?;
        // SAFETY: the view is valid until the next call on this instance.
        let mesh = unsafe { out.to_mesh() };
        check_mesh(&self.0, "reconstruct", &mesh)?;
        Ok(mesh)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_step_with_an_unknown_status_code_is_refused_naming_plugin_and_call() {
        let good = AbiStrategyStep::from(&StrategyStep {
            status: StrategyStatus::Done,
            ..StrategyStep::default()
        });
        assert_eq!(
            decode_step("s", good).map(|s| s.status),
            Ok(StrategyStatus::Done)
        );
        let err = decode_step("odd-strategy", AbiStrategyStep { status: 99, ..good }).unwrap_err();
        assert_eq!(err.failure, Failure::Invalid);
        assert_eq!(
            err.to_string(),
            "plugin `odd-strategy` (palpation strategy) failed in `step`: returned an invalid value: unknown strategy status code 99"
        );
    }

    #[test]
    fn a_config_table_flattens_to_dotted_typed_entries() {
        let table: toml::Table = toml::from_str(
            r#"
stride = 3
name = "sweep"
fast = true
spacing_m = 0.002
cells = [4, 9]
when = 1979-05-27T07:32:00Z
empty = []
[probe]
force_threshold_n = 1.5
[probe.limits]
depths_m = [0.01, 0.02]
[[layers]]
kind = "skin"
"#,
        )
        .unwrap();
        let mut flat = flatten_config(&table);
        flat.sort_by(|a, b| a.key.cmp(&b.key));
        let s = |v: &str| FlatValue::String(v.to_string());
        let expected = [
            ("cells.0", FlatValue::Int(4)),
            ("cells.1", FlatValue::Int(9)),
            ("fast", FlatValue::Bool(true)),
            ("layers.0.kind", s("skin")),
            ("name", s("sweep")),
            ("probe.force_threshold_n", FlatValue::Float(1.5)),
            ("probe.limits.depths_m.0", FlatValue::Float(0.01)),
            ("probe.limits.depths_m.1", FlatValue::Float(0.02)),
            ("spacing_m", FlatValue::Float(0.002)),
            ("stride", FlatValue::Int(3)),
            ("when", s("1979-05-27T07:32:00Z")),
        ];
        let got: Vec<(&str, FlatValue)> = flat
            .iter()
            .map(|e| (e.key.as_str(), e.value.clone()))
            .collect();
        assert_eq!(got, expected.map(|(k, v)| (k, v)).to_vec());
    }

    #[test]
    fn config_entries_carry_type_codes_and_values() {
        let flat = [
            FlatEntry {
                key: "on".into(),
                value: FlatValue::Bool(true),
            },
            FlatEntry {
                key: "n".into(),
                value: FlatValue::Int(-7),
            },
            FlatEntry {
                key: "x".into(),
                value: FlatValue::Float(0.25),
            },
            FlatEntry {
                key: "s".into(),
                value: FlatValue::String("hé".into()),
            },
        ];
        let entries = config_entries(&flat);
        // SAFETY: `flat`, which the views borrow, outlives the reads.
        let read = |e: &ConfigEntry| unsafe {
            (
                e.key.as_str().into_owned(),
                e.kind,
                e.int_value,
                e.float_value,
                e.string_value.as_str().into_owned(),
            )
        };
        let got: Vec<_> = entries.iter().map(read).collect();
        assert_eq!(
            got,
            [
                ("on".to_string(), 1, 1, 0.0, String::new()),
                ("n".to_string(), 2, -7, -7.0, String::new()),
                ("x".to_string(), 3, 0, 0.25, String::new()),
                ("s".to_string(), 4, 0, 0.0, "hé".to_string()),
            ]
        );
    }

    #[test]
    fn a_step_with_an_unknown_command_mode_is_refused() {
        let mut raw = AbiStrategyStep::default();
        raw.command.mode = 7;
        let err = decode_step("odd-strategy", raw).unwrap_err();
        assert_eq!(err.failure, Failure::Invalid);
        assert_eq!(err.call, "step");
        assert_eq!(err.message, "unknown command mode code 7");
    }
}
