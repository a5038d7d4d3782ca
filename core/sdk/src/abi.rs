//! The versioned C ABI between the host and a plugin library.
//!
//! # Shape
//! A library exports two symbols:
//! * `seebelow_abi_version() -> u32`: read first; the host refuses any other version, naming
//!   both. This function's signature never changes between versions.
//! * `seebelow_library() -> *const LibraryDescriptor`: the library's metadata and one
//!   [`PluginDescriptor`] per plugin, each with `create`/`destroy` and a role-specific table of
//!   `extern "C"` functions (`*Vtable`).
//!
//! # Rules (both sides)
//! * Only `#[repr(C)]` plain data crosses; slices travel as pointer + length ([`AbiSlice`]),
//!   strings as UTF-8 pointer + length ([`AbiStr`]), never NUL-terminated. Reading a view
//!   ([`AbiSlice::as_slice`], [`AbiStr::as_str`]) borrows from the view, so what is read cannot
//!   outlive it in safe code.
//! * No Rust enum is read from memory the other side wrote: enums cross as `u32` codes
//!   ([`AbiRobotCommand::mode`], [`AbiStrategyStep::status`], [`PluginDescriptor::role`],
//!   [`ErrorInfo::kind`]) and are decoded with `TryFrom<u32>`; an unknown code is an error.
//! * Inputs are borrowed for the duration of the call. Outputs larger than a struct are written
//!   as views into buffers the plugin owns; they stay valid until the next call on the same
//!   instance, and the host copies them before that. Whoever allocates, frees: the host never
//!   frees plugin memory and the plugin never frees host memory.
//! * Every fallible call returns a [`Status`]; on failure the host reads
//!   [`LibraryDescriptor::last_error`] (thread-local in the plugin) on the same thread, right away.
//! * Panics never unwind across the boundary: the shims catch them, report [`STATUS_PANIC`] and
//!   poison the instance, which refuses further calls.
//! * The host keeps a library loaded for as long as any instance or descriptor from it lives
//!   (in practice, for the life of the process).
//! * [`ABI_VERSION`] covers every type that crosses, here and in [`crate::types`]: the size and
//!   alignment of each is asserted at compile time (x86_64 Linux numbers, at the end of this
//!   module), and any change that moves one of these assertions, or any field or table, must
//!   bump [`ABI_VERSION`].

use std::ffi::c_void;
use std::marker::PhantomData;

use crate::types::*;

/// The ABI version this SDK speaks. Bump on any change to a type or table that crosses the
/// boundary (this module and the `#[repr(C)]` types of [`crate::types`]).
///
/// Version 2: enums as `u32` codes ([`AbiRobotCommand`], [`AbiStrategyStep`]), the trial's
/// [`SafetyLimits`] in [`CreateContext`], [`PluginDescriptor::default_config_error`].
///
/// Version 3 (real devices): [`ForceSample`] with torque, orientation flag, sequence, lost
/// samples and status; [`CommandMode::Impedance`] with [`Impedance`] in [`AbiRobotCommand`];
/// [`RobotVtable::info`] ([`RobotInfo`]: rate, modes, simulated, blocking step);
/// [`StrategyVtable::modes`]; [`SceneSourceVtable::frame`] ([`CloudFrame`]).
///
/// Version 4 (C plugins): [`CreateContext::config`], the config table as flat typed
/// [`ConfigEntry`]s; [`SamplerVtable::model`] ([`AbiModelValue`]s: the sampler's model); the C
/// header `core/sdk/include/seebelow_plugin.h` mirrors this module.
pub const ABI_VERSION: u32 = 4;
/// Symbol of the version function.
pub const ABI_VERSION_SYMBOL: &str = "seebelow_abi_version";
/// Symbol of the library descriptor function.
pub const LIBRARY_SYMBOL: &str = "seebelow_library";
/// The SDK's crate version, stamped into every library.
pub const SDK_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Signature of `seebelow_abi_version`.
pub type AbiVersionFn = unsafe extern "C" fn() -> u32;
/// Signature of `seebelow_library`.
pub type LibraryFn = unsafe extern "C" fn() -> *const LibraryDescriptor;

/// Result code of a fallible ABI call.
pub type Status = i32;
/// The call succeeded.
pub const STATUS_OK: Status = 0;
/// The call failed; see `last_error`.
pub const STATUS_ERROR: Status = 1;
/// The plugin panicked; see `last_error`. The instance is poisoned.
pub const STATUS_PANIC: Status = 2;

/// A borrowed UTF-8 string.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct AbiStr {
    /// First byte (may dangle when `len` is 0).
    pub ptr: *const u8,
    /// Length in bytes.
    pub len: usize,
}

impl AbiStr {
    /// The empty string.
    pub const EMPTY: AbiStr = AbiStr {
        ptr: std::ptr::null(),
        len: 0,
    };
    /// Borrows a Rust string.
    pub fn new(s: &str) -> Self {
        Self {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }
    /// Reads the string (invalid UTF-8 is replaced); the result borrows from the view.
    ///
    /// # Safety
    /// `ptr` must point to `len` readable bytes that stay valid and unchanged while the result
    /// lives (or `len` must be 0).
    pub unsafe fn as_str(&self) -> std::borrow::Cow<'_, str> {
        if self.len == 0 || self.ptr.is_null() {
            return std::borrow::Cow::Borrowed("");
        }
        // SAFETY: guaranteed by the caller.
        let bytes = unsafe { std::slice::from_raw_parts(self.ptr, self.len) };
        String::from_utf8_lossy(bytes)
    }
}

/// A borrowed slice of plain data.
#[repr(C)]
#[derive(Debug)]
pub struct AbiSlice<T> {
    /// First element (may dangle when `len` is 0).
    pub ptr: *const T,
    /// Number of elements.
    pub len: usize,
    _marker: PhantomData<T>,
}

impl<T> Clone for AbiSlice<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for AbiSlice<T> {}

impl<T> Default for AbiSlice<T> {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl<T> AbiSlice<T> {
    /// The empty slice.
    pub const EMPTY: AbiSlice<T> = AbiSlice {
        ptr: std::ptr::null(),
        len: 0,
        _marker: PhantomData,
    };
    /// Borrows a Rust slice.
    pub fn new(s: &[T]) -> Self {
        Self {
            ptr: s.as_ptr(),
            len: s.len(),
            _marker: PhantomData,
        }
    }
    /// Reads the slice; the result borrows from the view.
    ///
    /// # Safety
    /// `ptr` must be aligned and point to `len` initialised `T`s that stay valid and unchanged
    /// while the result lives (or `len` must be 0).
    pub unsafe fn as_slice(&self) -> &[T] {
        if self.len == 0 || self.ptr.is_null() {
            return &[];
        }
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts(self.ptr, self.len) }
    }
}

/// A borrowed triangle mesh.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct AbiMesh {
    /// Vertex positions (m).
    pub vertices: AbiSlice<Vec3>,
    /// Triangles as vertex indices.
    pub triangles: AbiSlice<[u32; 3]>,
}

/// A borrowed surface grid.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct AbiGrid {
    /// Lattice geometry.
    pub info: GridInfo,
    /// `info.nu · info.nv` cells.
    pub cells: AbiSlice<GridCell>,
}

/// A sampler's proposal: `exhausted = 1` means no cell is left.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct AbiProposal {
    /// 1 when no cell is left, else 0.
    pub exhausted: u32,
    /// The proposed cell when `exhausted` is 0.
    pub cell: u32,
}

/// A [`ModelValue`] as it crosses: the name as a view into the plugin's buffers.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct AbiModelValue {
    /// Dotted name with the unit as a suffix (`gp.length_scale_m`).
    pub name: AbiStr,
    /// The value (finite).
    pub value: f64,
}

/// A registration result: views into the plugin's buffers.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct AbiRegistration {
    /// The surface grid.
    pub grid: AbiGrid,
    /// The whole surface mesh.
    pub surface_mesh: AbiMesh,
    /// The mesh cropped to the ROI.
    pub roi_mesh: AbiMesh,
}

/// A [`RobotCommand`] as it crosses: the mode as a [`CommandMode`] code.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AbiRobotCommand {
    /// [`CommandMode`] code.
    pub mode: u32,
    /// Commanded tool wrench in the base frame (N, N·m).
    pub wrench: Wrench,
    /// Target pose.
    pub target: Pose,
    /// Stiffness and damping (impedance mode).
    pub impedance: Impedance,
}

impl From<&RobotCommand> for AbiRobotCommand {
    fn from(c: &RobotCommand) -> Self {
        Self {
            mode: c.mode as u32,
            wrench: c.wrench,
            target: c.target,
            impedance: c.impedance,
        }
    }
}

impl TryFrom<AbiRobotCommand> for RobotCommand {
    type Error = UnknownCode;
    fn try_from(c: AbiRobotCommand) -> Result<Self, UnknownCode> {
        Ok(Self {
            mode: CommandMode::try_from(c.mode)?,
            wrench: c.wrench,
            target: c.target,
            impedance: c.impedance,
        })
    }
}

/// A [`StrategyStep`] as it crosses: the status (and the command's mode) as codes.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AbiStrategyStep {
    /// Command for the robot.
    pub command: AbiRobotCommand,
    /// [`StrategyStatus`] code.
    pub status: u32,
    /// 1 when `waypoint` is a new trajectory waypoint to record.
    pub emit_waypoint: u8,
    /// Waypoint (tip position, m) when `emit_waypoint` is 1.
    pub waypoint: Vec3,
}

impl From<&StrategyStep> for AbiStrategyStep {
    fn from(s: &StrategyStep) -> Self {
        Self {
            command: AbiRobotCommand::from(&s.command),
            status: s.status as u32,
            emit_waypoint: s.emit_waypoint,
            waypoint: s.waypoint,
        }
    }
}

impl TryFrom<AbiStrategyStep> for StrategyStep {
    type Error = UnknownCode;
    fn try_from(s: AbiStrategyStep) -> Result<Self, UnknownCode> {
        Ok(Self {
            command: RobotCommand::try_from(s.command)?,
            status: StrategyStatus::try_from(s.status)?,
            emit_waypoint: s.emit_waypoint,
            waypoint: s.waypoint,
        })
    }
}

/// The last error raised on this thread by the library.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ErrorInfo {
    /// [`crate::ErrorKind`] code.
    pub kind: u32,
    /// Message.
    pub message: AbiStr,
    /// Offending config key (dotted), or empty.
    pub key: AbiStr,
}

/// Log levels passed to [`HostApi::log`].
pub mod level {
    /// Errors.
    pub const ERROR: u32 = 1;
    /// Warnings.
    pub const WARN: u32 = 2;
    /// Information.
    pub const INFO: u32 = 3;
    /// Debugging detail.
    pub const DEBUG: u32 = 4;
    /// Tracing detail.
    pub const TRACE: u32 = 5;
}

/// Services the host offers a library; handed over once after loading.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct HostApi {
    /// The host's ABI version.
    pub abi_version: u32,
    /// Emits a log line through the host's `tracing` (level from [`level`]).
    pub log: unsafe extern "C" fn(level: u32, target: AbiStr, message: AbiStr),
}

/// Type codes of [`ConfigEntry::kind`].
pub mod config_type {
    /// A boolean: [`super::ConfigEntry::int_value`] is 0 or 1.
    pub const BOOL: u32 = 1;
    /// An integer: [`super::ConfigEntry::int_value`], and the same value as a double in
    /// [`super::ConfigEntry::float_value`].
    pub const INT: u32 = 2;
    /// A floating-point number: [`super::ConfigEntry::float_value`].
    pub const FLOAT: u32 = 3;
    /// A string (or a TOML date-time, as its TOML text): [`super::ConfigEntry::string_value`].
    pub const STRING: u32 = 4;
}

/// One value of a plugin's config table, flattened: what a plugin written in C reads instead
/// of the TOML text. Nested tables give dotted keys (`probe.force_threshold_n`), arrays one
/// entry per element (`cells.0`, `cells.1` …); empty arrays and tables give no entry.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ConfigEntry {
    /// The dotted key, relative to the plugin's table.
    pub key: AbiStr,
    /// [`config_type`] code.
    pub kind: u32,
    /// The value of a bool (0 or 1) or an int; else 0.
    pub int_value: i64,
    /// The value of a float, or of an int as a double; else 0.
    pub float_value: f64,
    /// The value of a string; else empty.
    pub string_value: AbiStr,
}

/// What `create` receives besides the config text.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct CreateContext {
    /// Seed for this instance.
    pub seed: u64,
    /// Trial number.
    pub trial: u32,
    /// The trial's run directory.
    pub run_dir: AbiStr,
    /// The world instance of the same library for this trial, or null. The host passes a world
    /// only to plugins of the library that created it.
    pub world: *mut c_void,
    /// The trial's safety limits.
    pub safety: SafetyLimits,
    /// The config table as flat typed entries (ABI 4), owned by the host for the call.
    pub config: AbiSlice<ConfigEntry>,
}

/// Creates an instance from TOML config text; writes the opaque instance to `out`.
pub type CreateFn = unsafe extern "C" fn(
    config: AbiStr,
    ctx: *const CreateContext,
    out: *mut *mut c_void,
) -> Status;
/// Destroys an instance created by the same descriptor's `create`.
pub type DestroyFn = unsafe extern "C" fn(instance: *mut c_void);

/// One plugin in a library.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct PluginDescriptor {
    /// Name used in experiment files.
    pub name: AbiStr,
    /// [`crate::Role`] code.
    pub role: u32,
    /// The plugin's version.
    pub version: AbiStr,
    /// One-line description.
    pub description: AbiStr,
    /// The default config, as TOML text (empty when `default_config_error` is not).
    pub default_config: AbiStr,
    /// Why the default config could not be built (`Config::default()` or its serialisation
    /// failed or panicked), or empty.
    pub default_config_error: AbiStr,
    /// Constructor.
    pub create: CreateFn,
    /// Destructor.
    pub destroy: DestroyFn,
    /// The role's function table (`*const SamplerVtable` for a sampler, …).
    pub vtable: *const c_void,
}

/// A library's metadata and plugins.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct LibraryDescriptor {
    /// ABI version (equal to what `seebelow_abi_version` returned).
    pub abi_version: u32,
    /// Version of the SDK the library was built with.
    pub sdk_version: AbiStr,
    /// The library's crate name.
    pub library_name: AbiStr,
    /// The plugins it exports.
    pub plugins: AbiSlice<PluginDescriptor>,
    /// Receives the host's services; called once, before any `create`.
    pub set_host: unsafe extern "C" fn(host: *const HostApi),
    /// The last error raised on the calling thread.
    pub last_error: unsafe extern "C" fn() -> ErrorInfo,
}

/// Functions of a world.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct WorldVtable {
    /// Writes the ground-truth mesh view to `out` and 1 or 0 to `has`.
    pub ground_truth: unsafe extern "C" fn(*mut c_void, out: *mut AbiMesh, has: *mut u8) -> Status,
}

/// Functions of a scene source.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct SceneSourceVtable {
    /// Captures a cloud; writes a view of its points to `out`.
    pub capture: unsafe extern "C" fn(*mut c_void, out: *mut AbiSlice<Vec3>) -> Status,
    /// Writes the [`CloudFrame`] code of the captured points to `out`.
    pub frame: unsafe extern "C" fn(*mut c_void, out: *mut u32) -> Status,
}

/// Functions of a force sensor.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ForceSensorVtable {
    /// Reads a sample at time `t` (s).
    pub read: unsafe extern "C" fn(*mut c_void, t: f64, out: *mut ForceSample) -> Status,
}

/// Functions of a robot.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RobotVtable {
    /// Writes what the robot is and does.
    pub info: unsafe extern "C" fn(*mut c_void, out: *mut RobotInfo) -> Status,
    /// Writes the current state.
    pub state: unsafe extern "C" fn(*mut c_void, out: *mut RobotState) -> Status,
    /// Sets the command.
    pub command: unsafe extern "C" fn(*mut c_void, command: *const AbiRobotCommand) -> Status,
    /// Advances by `dt` (s) and writes the new state.
    pub step: unsafe extern "C" fn(*mut c_void, dt: f64, out: *mut RobotState) -> Status,
}

/// Functions of a registration plugin.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct RegistrationVtable {
    /// Registers a cloud; writes views of the result to `out`.
    pub register: unsafe extern "C" fn(
        *mut c_void,
        cloud: AbiSlice<Vec3>,
        out: *mut AbiRegistration,
    ) -> Status,
}

/// Functions of a sampler.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct SamplerVtable {
    /// Proposes the next cell.
    pub propose: unsafe extern "C" fn(
        *mut c_void,
        grid: *const AbiGrid,
        history: AbiSlice<Observation>,
        out: *mut AbiProposal,
    ) -> Status,
    /// Takes an observation.
    pub observe: unsafe extern "C" fn(*mut c_void, observation: *const Observation) -> Status,
    /// Writes a view of the per-cell estimate to `out`.
    pub estimate: unsafe extern "C" fn(
        *mut c_void,
        grid: *const AbiGrid,
        out: *mut AbiSlice<CellEstimate>,
    ) -> Status,
    /// Writes a view of the named numbers describing the model behind the last estimate to
    /// `out` (empty for a sampler without a model); the names are views too.
    pub model: unsafe extern "C" fn(*mut c_void, out: *mut AbiSlice<AbiModelValue>) -> Status,
}

/// Functions of a palpation strategy.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct StrategyVtable {
    /// Writes the [`ModeSet`] of the command modes its steps use.
    pub modes: unsafe extern "C" fn(*mut c_void, out: *mut ModeSet) -> Status,
    /// Starts a palpation.
    pub begin: unsafe extern "C" fn(
        *mut c_void,
        target: *const GridCell,
        input: *const ControlInput,
    ) -> Status,
    /// One tick.
    pub step: unsafe extern "C" fn(
        *mut c_void,
        input: *const ControlInput,
        out: *mut AbiStrategyStep,
    ) -> Status,
    /// The finished palpation's outcome.
    pub outcome: unsafe extern "C" fn(*mut c_void, out: *mut Observation) -> Status,
}

/// Functions of a reconstructor.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ReconstructorVtable {
    /// Reconstructs; writes a view of the mesh to `out`.
    pub reconstruct: unsafe extern "C" fn(
        *mut c_void,
        points: AbiSlice<Vec3>,
        grid: *const GridInfo,
        out: *mut AbiMesh,
    ) -> Status,
}

impl AbiMesh {
    /// Borrows a mesh.
    pub fn new(mesh: &Mesh) -> Self {
        Self {
            vertices: AbiSlice::new(&mesh.vertices),
            triangles: AbiSlice::new(&mesh.triangles),
        }
    }
    /// Copies the viewed mesh.
    ///
    /// # Safety
    /// Both slices must be valid (see [`AbiSlice::as_slice`]).
    pub unsafe fn to_mesh(&self) -> Mesh {
        // SAFETY: guaranteed by the caller.
        unsafe {
            Mesh {
                vertices: self.vertices.as_slice().to_vec(),
                triangles: self.triangles.as_slice().to_vec(),
            }
        }
    }
}

impl AbiGrid {
    /// Borrows a grid view.
    pub fn new(grid: &GridView<'_>) -> Self {
        Self {
            info: grid.info,
            cells: AbiSlice::new(grid.cells),
        }
    }
}

/// Asserts the size and alignment of a type that crosses the boundary.
macro_rules! layout {
    ($($t:ty => $size:expr, $align:expr;)+) => {
        $(const _: () = assert!(
            size_of::<$t>() == $size && align_of::<$t>() == $align,
            concat!("layout of ", stringify!($t), " changed: bump ABI_VERSION and this assertion")
        );)+
    };
}

// Every type that crosses, with its size and alignment on x86_64 Linux. A change here is an ABI
// change: bump ABI_VERSION with it.
#[cfg(all(target_arch = "x86_64", target_os = "linux"))]
layout! {
    // crate::types
    Vec3 => 24, 8;
    Quat => 32, 8;
    Pose => 56, 8;
    Twist => 48, 8;
    Wrench => 48, 8;
    RobotState => 168, 8;
    RobotInfo => 16, 8;
    ModeSet => 4, 4;
    Impedance => 104, 8;
    CloudFrame => 4, 4;
    ForceSample => 104, 8;
    GridInfo => 80, 8;
    GridCell => 64, 8;
    Observation => 96, 8;
    CellEstimate => 24, 8;
    ControlInput => 288, 8;
    SafetyLimits => 24, 8;
    // this module
    AbiStr => 16, 8;
    AbiSlice<Vec3> => 16, 8;
    AbiSlice<[u32; 3]> => 16, 8;
    AbiSlice<GridCell> => 16, 8;
    AbiSlice<Observation> => 16, 8;
    AbiSlice<CellEstimate> => 16, 8;
    AbiSlice<PluginDescriptor> => 16, 8;
    AbiModelValue => 24, 8;
    AbiSlice<AbiModelValue> => 16, 8;
    AbiMesh => 32, 8;
    AbiGrid => 96, 8;
    AbiProposal => 8, 4;
    AbiRegistration => 160, 8;
    AbiRobotCommand => 216, 8;
    AbiStrategyStep => 248, 8;
    ErrorInfo => 40, 8;
    HostApi => 16, 8;
    ConfigEntry => 56, 8;
    AbiSlice<ConfigEntry> => 16, 8;
    CreateContext => 80, 8;
    PluginDescriptor => 112, 8;
    LibraryDescriptor => 72, 8;
    WorldVtable => 8, 8;
    SceneSourceVtable => 16, 8;
    ForceSensorVtable => 8, 8;
    RobotVtable => 32, 8;
    RegistrationVtable => 8, 8;
    SamplerVtable => 32, 8;
    StrategyVtable => 32, 8;
    ReconstructorVtable => 8, 8;
}

#[cfg(test)]
mod c_header;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enum_codes_round_trip_and_unknown_codes_are_refused() {
        let step = StrategyStep {
            command: RobotCommand::wrench(Vec3::new(0.0, 0.0, -2.0), Quat::IDENTITY),
            status: StrategyStatus::Done,
            emit_waypoint: 1,
            waypoint: Vec3::new(1.0, 2.0, 3.0),
        };
        let raw = AbiStrategyStep::from(&step);
        assert_eq!((raw.status, raw.command.mode), (1, 1));
        assert_eq!(StrategyStep::try_from(raw), Ok(step));
        let bad_status = AbiStrategyStep { status: 99, ..raw };
        assert_eq!(
            StrategyStep::try_from(bad_status).unwrap_err().to_string(),
            "unknown strategy status code 99"
        );
        let mut bad_mode = raw;
        bad_mode.command.mode = 4;
        assert_eq!(
            StrategyStep::try_from(bad_mode),
            Err(UnknownCode {
                what: "command mode",
                code: 4
            })
        );
    }

    #[test]
    fn a_view_reads_what_it_was_made_from() {
        let v = [Vec3::new(1.0, 0.0, 0.0), Vec3::Z];
        let view = AbiSlice::new(&v);
        // SAFETY: `v` outlives the read.
        assert_eq!(unsafe { view.as_slice() }, &v);
        let s = AbiStr::new("héllo");
        // SAFETY: the literal is static.
        assert_eq!(unsafe { s.as_str() }, "héllo");
        // SAFETY: the empty view reads nothing.
        assert!(unsafe { AbiSlice::<Vec3>::EMPTY.as_slice() }.is_empty());
    }
}
