//! Plugin-side shims from the safe role traits to the C ABI, used by [`crate::export_plugins!`].
//!
//! Every shim catches panics, records errors in a thread-local for `last_error`, and keeps its
//! output buffers inside the instance so that views handed to the host stay valid until the next
//! call on that instance.

use std::any::Any;
use std::cell::RefCell;
use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::Arc;

use crate::abi::*;
use crate::error::{ErrorKind, PluginError, PluginResult};
use crate::roles::*;
use crate::types::*;

thread_local! {
    static LAST_ERROR: RefCell<(u32, String, String)> = const { RefCell::new((0, String::new(), String::new())) };
}

fn set_error(err: &PluginError) {
    LAST_ERROR.with(|e| {
        let mut e = e.borrow_mut();
        e.0 = err.kind as u32;
        e.1.clear();
        e.1.push_str(&err.message);
        e.2.clear();
        if let Some(k) = &err.key {
            e.2.push_str(k);
        }
    });
}

/// `last_error` of every library: a view of this thread's last error.
///
/// # Safety
/// The view is valid until the next failing call on this thread.
pub unsafe extern "C" fn last_error() -> ErrorInfo {
    LAST_ERROR.with(|e| {
        let e = e.borrow();
        ErrorInfo {
            kind: e.0,
            message: AbiStr::new(&e.1),
            key: AbiStr::new(&e.2),
        }
    })
}

fn panic_message(payload: &(dyn Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_string()
    }
}

/// Output buffers that back the views a plugin hands to the host.
#[derive(Default)]
struct Scratch {
    points: Vec<Vec3>,
    registration: RegistrationResult,
    estimate: Vec<CellEstimate>,
    model: Vec<ModelValue>,
    model_abi: Vec<AbiModelValue>,
    mesh: Mesh,
}

/// The opaque state behind every instance pointer.
struct Instance<T> {
    plugin: T,
    poisoned: bool,
    scratch: Scratch,
}

/// A world as other plugins of its library see it.
struct WorldSlot {
    shared: Arc<dyn Any + Send + Sync>,
    ground_truth: fn(&(dyn Any + Send + Sync)) -> PluginResult<Option<Mesh>>,
}

/// Runs `f` on the instance behind `inst`, catching panics and recording errors.
///
/// # Safety
/// `inst` must be null or a pointer returned by `create` for an `Instance<T>`, not yet destroyed
/// and not used concurrently.
unsafe fn guard<T>(
    inst: *mut c_void,
    call: &str,
    f: impl FnOnce(&mut T, &mut Scratch) -> PluginResult<()>,
) -> Status {
    if inst.is_null() {
        set_error(&PluginError::input(format!("{call}: null instance")));
        return STATUS_ERROR;
    }
    // SAFETY: guaranteed by the caller.
    let inst = unsafe { &mut *(inst as *mut Instance<T>) };
    if inst.poisoned {
        set_error(&PluginError::new(format!(
            "{call}: instance is poisoned by an earlier panic"
        )));
        return STATUS_ERROR;
    }
    match catch_unwind(AssertUnwindSafe(|| f(&mut inst.plugin, &mut inst.scratch))) {
        Ok(Ok(())) => STATUS_OK,
        Ok(Err(e)) => {
            set_error(&e);
            STATUS_ERROR
        }
        Err(payload) => {
            inst.poisoned = true;
            set_error(&PluginError {
                kind: ErrorKind::Panic,
                message: format!("panicked in {call}: {}", panic_message(payload.as_ref())),
                key: None,
            });
            STATUS_PANIC
        }
    }
}

/// Writes `value` through `out`, failing on a null pointer.
///
/// # Safety
/// `out` must be null or valid for writes.
unsafe fn write_out<V>(out: *mut V, value: V) -> PluginResult<()> {
    if out.is_null() {
        return Err(PluginError::input("null output pointer"));
    }
    // SAFETY: guaranteed by the caller.
    unsafe { out.write(value) };
    Ok(())
}

/// Reads `*ptr`, failing on a null pointer.
///
/// # Safety
/// `ptr` must be null or valid for reads.
unsafe fn read_in<'a, V>(ptr: *const V) -> PluginResult<&'a V> {
    // SAFETY: guaranteed by the caller.
    unsafe { ptr.as_ref() }.ok_or_else(|| PluginError::input("null input pointer"))
}

/// Builds the safe [`Context`] from the ABI one.
///
/// # Safety
/// `ctx` must be null or valid; its `world` must be null or a world instance of this library.
unsafe fn context(ctx: *const CreateContext) -> Context {
    // SAFETY: guaranteed by the caller.
    let Some(ctx) = (unsafe { ctx.as_ref() }) else {
        return Context::new(0, 0);
    };
    let world = if ctx.world.is_null() {
        None
    } else {
        // SAFETY: the host only passes worlds created by this library's world `create`.
        let slot = unsafe { &*(ctx.world as *const Instance<WorldSlot>) };
        Some(slot.plugin.shared.clone())
    };
    Context {
        seed: ctx.seed,
        trial: ctx.trial,
        // SAFETY: the host keeps the string alive for the call.
        run_dir: unsafe { ctx.run_dir.as_str() }.into_owned(),
        safety: ctx.safety,
        world,
    }
}

/// Parses the config and constructs `T` behind a panic guard; boxes the state with `wrap`.
///
/// # Safety
/// Pointers as in [`CreateFn`].
unsafe fn create_with<T: Plugin, S>(
    config: AbiStr,
    ctx: *const CreateContext,
    out: *mut *mut c_void,
    wrap: impl FnOnce(T) -> S,
) -> Status {
    let result = catch_unwind(AssertUnwindSafe(|| -> PluginResult<*mut c_void> {
        // SAFETY: the host keeps the config text alive for the call.
        let text = unsafe { config.as_str() };
        let cfg: T::Config = crate::parse_config(&text)?;
        // SAFETY: forwarded from the caller.
        let context = unsafe { context(ctx) };
        let plugin = T::new(cfg, &context)?;
        let inst = Instance {
            plugin: wrap(plugin),
            poisoned: false,
            scratch: Scratch::default(),
        };
        Ok(Box::into_raw(Box::new(inst)) as *mut c_void)
    }));
    match result {
        Ok(Ok(ptr)) => {
            // SAFETY: forwarded from the caller.
            match unsafe { write_out(out, ptr) } {
                Ok(()) => STATUS_OK,
                Err(e) => {
                    // SAFETY: `ptr` came from Box::into_raw just above.
                    drop(unsafe { Box::from_raw(ptr as *mut Instance<S>) });
                    set_error(&e);
                    STATUS_ERROR
                }
            }
        }
        Ok(Err(e)) => {
            set_error(&e);
            STATUS_ERROR
        }
        Err(payload) => {
            set_error(&PluginError {
                kind: ErrorKind::Panic,
                message: format!("panicked in create: {}", panic_message(payload.as_ref())),
                key: None,
            });
            STATUS_PANIC
        }
    }
}

unsafe extern "C" fn create<T: Plugin>(
    config: AbiStr,
    ctx: *const CreateContext,
    out: *mut *mut c_void,
) -> Status {
    // SAFETY: forwarded from the host.
    unsafe { create_with::<T, T>(config, ctx, out, |p| p) }
}

unsafe extern "C" fn destroy<S>(inst: *mut c_void) {
    if inst.is_null() {
        return;
    }
    // A panicking Drop must not unwind into the host.
    let _ = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: the host calls destroy once, with a pointer from this descriptor's create.
        drop(unsafe { Box::from_raw(inst as *mut Instance<S>) });
    }));
}

/// `T::Config::default()` as TOML text, built behind a panic guard: the text, or why it failed.
fn default_config<T: Plugin>() -> Result<String, String> {
    match catch_unwind(|| toml::to_string(&T::Config::default())) {
        Ok(Ok(text)) => Ok(text),
        Ok(Err(e)) => Err(format!("cannot serialise the default config: {e}")),
        Err(payload) => Err(format!(
            "the default config panicked: {}",
            panic_message(payload.as_ref())
        )),
    }
}

fn descriptor<T: Plugin>(
    role: Role,
    version: &'static str,
    create: CreateFn,
    destroy: DestroyFn,
    vtable: *const c_void,
) -> PluginDescriptor {
    let (text, error) = match default_config::<T>() {
        Ok(text) => (text, String::new()),
        Err(e) => (String::new(), e),
    };
    let default_config: &'static str = Box::leak(text.into_boxed_str());
    let default_config_error: &'static str = Box::leak(error.into_boxed_str());
    PluginDescriptor {
        name: AbiStr::new(T::NAME),
        role: role as u32,
        version: AbiStr::new(version),
        description: AbiStr::new(T::DESCRIPTION),
        default_config: AbiStr::new(default_config),
        default_config_error: AbiStr::new(default_config_error),
        create,
        destroy,
        vtable,
    }
}

fn leak<V>(v: V) -> *const c_void {
    Box::leak(Box::new(v)) as *const V as *const c_void
}

/// Shims for [`World`].
pub mod world {
    use super::*;

    fn ground_truth_of<W: World>(any: &(dyn Any + Send + Sync)) -> PluginResult<Option<Mesh>> {
        match any.downcast_ref::<W>() {
            Some(w) => w.ground_truth(),
            None => Err(PluginError::new("world type mismatch")),
        }
    }

    unsafe extern "C" fn create<W: World>(
        config: AbiStr,
        ctx: *const CreateContext,
        out: *mut *mut c_void,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            create_with::<W, WorldSlot>(config, ctx, out, |w| WorldSlot {
                shared: Arc::new(w),
                ground_truth: ground_truth_of::<W>,
            })
        }
    }

    unsafe extern "C" fn ground_truth(
        inst: *mut c_void,
        out: *mut AbiMesh,
        has: *mut u8,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<WorldSlot>(inst, "ground_truth", |slot, scratch| {
                let mesh = (slot.ground_truth)(slot.shared.as_ref())?;
                let found = mesh.is_some();
                scratch.mesh = mesh.unwrap_or_default();
                write_out(out, AbiMesh::new(&scratch.mesh))?;
                write_out(has, found as u8)
            })
        }
    }

    /// The descriptor of world type `W`.
    pub fn descriptor<W: World>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<W>(
            Role::World,
            version,
            create::<W>,
            destroy::<WorldSlot>,
            leak(WorldVtable { ground_truth }),
        )
    }
}

/// Shims for [`SceneSource`].
pub mod scene_source {
    use super::*;

    unsafe extern "C" fn capture<T: SceneSource>(
        inst: *mut c_void,
        out: *mut AbiSlice<Vec3>,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "capture", |p, s| {
                s.points = p.capture()?;
                write_out(out, AbiSlice::new(&s.points))
            })
        }
    }

    unsafe extern "C" fn frame<T: SceneSource>(inst: *mut c_void, out: *mut u32) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "frame", |p, _| write_out(out, p.frame() as u32)) }
    }

    /// The descriptor of scene source `T`.
    pub fn descriptor<T: SceneSource>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::SceneSource,
            version,
            create::<T>,
            destroy::<T>,
            leak(SceneSourceVtable {
                capture: capture::<T>,
                frame: frame::<T>,
            }),
        )
    }
}

/// Shims for [`ForceSensor`].
pub mod force_sensor {
    use super::*;

    unsafe extern "C" fn read<T: ForceSensor>(
        inst: *mut c_void,
        t: f64,
        out: *mut ForceSample,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "read", |p, _| write_out(out, p.read(t)?)) }
    }

    /// The descriptor of force sensor `T`.
    pub fn descriptor<T: ForceSensor>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::ForceSensor,
            version,
            create::<T>,
            destroy::<T>,
            leak(ForceSensorVtable { read: read::<T> }),
        )
    }
}

/// Shims for [`Robot`].
pub mod robot {
    use super::*;

    unsafe extern "C" fn info<T: Robot>(inst: *mut c_void, out: *mut RobotInfo) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "info", |p, _| write_out(out, p.info())) }
    }
    unsafe extern "C" fn state<T: Robot>(inst: *mut c_void, out: *mut RobotState) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "state", |p, _| write_out(out, p.state()?)) }
    }
    unsafe extern "C" fn command<T: Robot>(
        inst: *mut c_void,
        cmd: *const AbiRobotCommand,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "command", |p, _| {
                let cmd = RobotCommand::try_from(*read_in(cmd)?)
                    .map_err(|e| PluginError::input(format!("command: {e}")))?;
                p.command(&cmd)
            })
        }
    }
    unsafe extern "C" fn step<T: Robot>(
        inst: *mut c_void,
        dt: f64,
        out: *mut RobotState,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "step", |p, _| write_out(out, p.step(dt)?)) }
    }

    /// The descriptor of robot `T`.
    pub fn descriptor<T: Robot>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::Robot,
            version,
            create::<T>,
            destroy::<T>,
            leak(RobotVtable {
                info: info::<T>,
                state: state::<T>,
                command: command::<T>,
                step: step::<T>,
            }),
        )
    }
}

/// Shims for [`Registration`].
pub mod registration {
    use super::*;

    unsafe extern "C" fn register<T: Registration>(
        inst: *mut c_void,
        cloud: AbiSlice<Vec3>,
        out: *mut AbiRegistration,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "register", |p, s| {
                s.registration = p.register(cloud.as_slice())?;
                let r = &s.registration;
                write_out(
                    out,
                    AbiRegistration {
                        grid: AbiGrid::new(&r.grid.view()),
                        surface_mesh: AbiMesh::new(&r.surface_mesh),
                        roi_mesh: AbiMesh::new(&r.roi_mesh),
                    },
                )
            })
        }
    }

    /// The descriptor of registration plugin `T`.
    pub fn descriptor<T: Registration>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::Registration,
            version,
            create::<T>,
            destroy::<T>,
            leak(RegistrationVtable {
                register: register::<T>,
            }),
        )
    }
}

/// Shims for [`Sampler`].
pub mod sampler {
    use super::*;

    /// # Safety
    /// `grid` must be null or valid, with a valid cell slice.
    unsafe fn grid_view<'a>(grid: *const AbiGrid) -> PluginResult<GridView<'a>> {
        // SAFETY: guaranteed by the caller.
        let g = unsafe { read_in(grid)? };
        Ok(GridView {
            info: g.info,
            // SAFETY: guaranteed by the caller.
            cells: unsafe { g.cells.as_slice() },
        })
    }

    unsafe extern "C" fn propose<T: Sampler>(
        inst: *mut c_void,
        grid: *const AbiGrid,
        history: AbiSlice<Observation>,
        out: *mut AbiProposal,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "propose", |p, _| {
                let proposal = p.propose(&grid_view(grid)?, history.as_slice())?;
                let abi = match proposal {
                    Proposal::Cell(cell) => AbiProposal { exhausted: 0, cell },
                    Proposal::Exhausted => AbiProposal {
                        exhausted: 1,
                        cell: 0,
                    },
                };
                write_out(out, abi)
            })
        }
    }
    unsafe extern "C" fn observe<T: Sampler>(inst: *mut c_void, obs: *const Observation) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "observe", |p, _| p.observe(read_in(obs)?)) }
    }
    unsafe extern "C" fn estimate<T: Sampler>(
        inst: *mut c_void,
        grid: *const AbiGrid,
        out: *mut AbiSlice<CellEstimate>,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "estimate", |p, s| {
                s.estimate = p.estimate(&grid_view(grid)?)?;
                write_out(out, AbiSlice::new(&s.estimate))
            })
        }
    }
    unsafe extern "C" fn model<T: Sampler>(
        inst: *mut c_void,
        out: *mut AbiSlice<AbiModelValue>,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "model", |p, s| {
                s.model_abi.clear();
                s.model = p.model()?;
                // The views borrow `s.model`, which stays put until the next call.
                s.model_abi.extend(s.model.iter().map(|v| AbiModelValue {
                    name: AbiStr::new(&v.name),
                    value: v.value,
                }));
                write_out(out, AbiSlice::new(&s.model_abi))
            })
        }
    }

    /// The descriptor of sampler `T`.
    pub fn descriptor<T: Sampler>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::Sampler,
            version,
            create::<T>,
            destroy::<T>,
            leak(SamplerVtable {
                propose: propose::<T>,
                observe: observe::<T>,
                estimate: estimate::<T>,
                model: model::<T>,
            }),
        )
    }
}

/// Shims for [`PalpationStrategy`].
pub mod strategy {
    use super::*;

    unsafe extern "C" fn modes<T: PalpationStrategy>(
        inst: *mut c_void,
        out: *mut ModeSet,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "modes", |p, _| write_out(out, p.modes())) }
    }
    unsafe extern "C" fn begin<T: PalpationStrategy>(
        inst: *mut c_void,
        target: *const GridCell,
        input: *const ControlInput,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "begin", |p, _| {
                p.begin(read_in(target)?, read_in(input)?)
            })
        }
    }
    unsafe extern "C" fn step<T: PalpationStrategy>(
        inst: *mut c_void,
        input: *const ControlInput,
        out: *mut AbiStrategyStep,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "step", |p, _| {
                let step = p.step(read_in(input)?)?;
                write_out(out, AbiStrategyStep::from(&step))
            })
        }
    }
    unsafe extern "C" fn outcome<T: PalpationStrategy>(
        inst: *mut c_void,
        out: *mut Observation,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe { guard::<T>(inst, "outcome", |p, _| write_out(out, p.outcome()?)) }
    }

    /// The descriptor of palpation strategy `T`.
    pub fn descriptor<T: PalpationStrategy>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::PalpationStrategy,
            version,
            create::<T>,
            destroy::<T>,
            leak(StrategyVtable {
                modes: modes::<T>,
                begin: begin::<T>,
                step: step::<T>,
                outcome: outcome::<T>,
            }),
        )
    }
}

/// Shims for [`Reconstructor`].
pub mod reconstructor {
    use super::*;

    unsafe extern "C" fn reconstruct<T: Reconstructor>(
        inst: *mut c_void,
        points: AbiSlice<Vec3>,
        grid: *const GridInfo,
        out: *mut AbiMesh,
    ) -> Status {
        // SAFETY: forwarded from the host.
        unsafe {
            guard::<T>(inst, "reconstruct", |p, s| {
                s.mesh = p.reconstruct(points.as_slice(), read_in(grid)?)?;
                write_out(out, AbiMesh::new(&s.mesh))
            })
        }
    }

    /// The descriptor of reconstructor `T`.
    pub fn descriptor<T: Reconstructor>(version: &'static str) -> PluginDescriptor {
        super::descriptor::<T>(
            Role::Reconstructor,
            version,
            create::<T>,
            destroy::<T>,
            leak(ReconstructorVtable {
                reconstruct: reconstruct::<T>,
            }),
        )
    }
}

/// The library descriptor and the plugin descriptors it points to, built once per load.
pub struct LibraryBox {
    descriptor: LibraryDescriptor,
    _plugins: Vec<PluginDescriptor>,
}

// SAFETY: the descriptor only holds pointers to leaked, immutable data and to functions.
unsafe impl Send for LibraryBox {}
// SAFETY: as above; nothing behind the pointers is ever mutated.
unsafe impl Sync for LibraryBox {}

impl LibraryBox {
    /// Builds the descriptor for a library named `name` exporting `plugins`.
    pub fn new(name: &'static str, plugins: Vec<PluginDescriptor>) -> Self {
        let descriptor = LibraryDescriptor {
            abi_version: ABI_VERSION,
            sdk_version: AbiStr::new(SDK_VERSION),
            library_name: AbiStr::new(name),
            plugins: AbiSlice::new(&plugins),
            set_host: crate::log::set_host,
            last_error,
        };
        Self {
            descriptor,
            _plugins: plugins,
        }
    }
    /// Pointer to the descriptor, valid for the life of the box.
    pub fn as_ptr(&self) -> *const LibraryDescriptor {
        &self.descriptor
    }
}

/// Exports plugin types as a seebelow library.
///
/// ```ignore
/// seebelow_sdk::export_plugins!(sampler: MySampler);
/// seebelow_sdk::export_plugins!(world: SimWorld, robot: SimRobot, force_sensor: SimLoadCell);
/// ```
/// Roles: `world`, `scene_source`, `force_sensor`, `robot`, `registration`, `sampler`,
/// `strategy`, `reconstructor`. Use it once per crate, in a `cdylib`.
#[macro_export]
macro_rules! export_plugins {
    ($($role:ident : $ty:ty),+ $(,)?) => {
        $(
            const _: () = assert!(
                $crate::roles::is_valid_name(<$ty as $crate::roles::Plugin>::NAME),
                "a plugin's NAME must be 1 to 64 ASCII letters, digits, `-`, `_` or `.`, starting with a letter or digit"
            );
        )+
        /// The ABI version this library speaks.
        #[unsafe(no_mangle)]
        pub extern "C" fn seebelow_abi_version() -> u32 {
            $crate::abi::ABI_VERSION
        }

        /// This library's descriptor.
        #[unsafe(no_mangle)]
        pub extern "C" fn seebelow_library() -> *const $crate::abi::LibraryDescriptor {
            static LIBRARY: ::std::sync::OnceLock<$crate::export::LibraryBox> =
                ::std::sync::OnceLock::new();
            LIBRARY
                .get_or_init(|| {
                    $crate::export::LibraryBox::new(
                        env!("CARGO_PKG_NAME"),
                        vec![$($crate::export::$role::descriptor::<$ty>(env!("CARGO_PKG_VERSION"))),+],
                    )
                })
                .as_ptr()
        }
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::{Deserialize, Serialize, Serializer};

    /// A config whose serialisation fails.
    #[derive(Default, Deserialize)]
    struct Unserialisable;
    impl Serialize for Unserialisable {
        fn serialize<S: Serializer>(&self, _: S) -> Result<S::Ok, S::Error> {
            Err(serde::ser::Error::custom("no text for this config"))
        }
    }

    /// A config whose `Default` panics.
    #[derive(Serialize, Deserialize)]
    struct Panicking;
    impl Default for Panicking {
        fn default() -> Self {
            panic!("default config exploded")
        }
    }

    /// A config that serialises.
    #[derive(Default, Serialize, Deserialize)]
    #[serde(default)]
    struct Fine {
        stride: u32,
    }

    struct Probe<C>(std::marker::PhantomData<C>);
    impl<C> Plugin for Probe<C>
    where
        C: serde::de::DeserializeOwned + Serialize + Default + Send + 'static,
    {
        type Config = C;
        const NAME: &'static str = "probe";
        const DESCRIPTION: &'static str = "test sampler";
        fn new(_: C, _: &Context) -> PluginResult<Self> {
            Ok(Self(std::marker::PhantomData))
        }
    }
    impl<C> Sampler for Probe<C>
    where
        C: serde::de::DeserializeOwned + Serialize + Default + Send + 'static,
    {
        fn propose(&mut self, _: &GridView<'_>, _: &[Observation]) -> PluginResult<Proposal> {
            Ok(Proposal::Exhausted)
        }
        fn observe(&mut self, _: &Observation) -> PluginResult<()> {
            Ok(())
        }
        fn estimate(&mut self, _: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
            Ok(Vec::new())
        }
    }

    /// The descriptor's (default config, default config error) strings.
    fn defaults<C>() -> (String, String)
    where
        C: serde::de::DeserializeOwned + Serialize + Default + Send + 'static,
    {
        let d = sampler::descriptor::<Probe<C>>("0.0.0");
        // SAFETY: descriptor strings are leaked, so they live for the whole test.
        unsafe {
            (
                d.default_config.as_str().into_owned(),
                d.default_config_error.as_str().into_owned(),
            )
        }
    }

    #[test]
    fn a_serialisable_default_config_is_exported_as_toml_without_error() {
        assert_eq!(
            defaults::<Fine>(),
            ("stride = 0\n".to_string(), String::new())
        );
    }

    #[test]
    fn a_default_config_that_cannot_serialise_is_marked_failed_with_the_reason() {
        let (text, error) = defaults::<Unserialisable>();
        assert_eq!(text, "");
        assert!(
            error.starts_with("cannot serialise the default config: "),
            "{error}"
        );
        assert!(error.contains("no text for this config"), "{error}");
    }

    #[test]
    fn a_panicking_default_config_is_caught_and_marked_failed() {
        let (text, error) = defaults::<Panicking>();
        assert_eq!(text, "");
        assert_eq!(
            error,
            "the default config panicked: default config exploded"
        );
    }

    /// A sampler whose model is the number of `model` calls so far.
    struct Modelled(u32);
    impl Plugin for Modelled {
        type Config = Fine;
        const NAME: &'static str = "modelled";
        const DESCRIPTION: &'static str = "test sampler with a model";
        fn new(_: Fine, _: &Context) -> PluginResult<Self> {
            Ok(Self(0))
        }
    }
    impl Sampler for Modelled {
        fn propose(&mut self, _: &GridView<'_>, _: &[Observation]) -> PluginResult<Proposal> {
            Ok(Proposal::Exhausted)
        }
        fn observe(&mut self, _: &Observation) -> PluginResult<()> {
            Ok(())
        }
        fn estimate(&mut self, _: &GridView<'_>) -> PluginResult<Vec<CellEstimate>> {
            Ok(Vec::new())
        }
        fn model(&mut self) -> PluginResult<Vec<ModelValue>> {
            self.0 += 1;
            Ok(vec![
                ModelValue::new("test.calls", f64::from(self.0)),
                ModelValue::new("test.length_scale_m", 0.004),
            ])
        }
    }

    /// The (name, value) pairs of `descriptor`'s `model`, called `calls` times on one instance.
    fn model_through_the_abi(descriptor: PluginDescriptor, calls: u32) -> Vec<(String, f64)> {
        // SAFETY: a sampler descriptor's table is a SamplerVtable.
        let vt = unsafe { *(descriptor.vtable as *const SamplerVtable) };
        let mut inst: *mut c_void = std::ptr::null_mut();
        // SAFETY: valid config, null context (allowed) and out pointer.
        let st = unsafe { (descriptor.create)(AbiStr::new(""), std::ptr::null(), &mut inst) };
        assert_eq!(st, STATUS_OK);
        let mut out = AbiSlice::EMPTY;
        for _ in 0..calls {
            // SAFETY: a live instance of this descriptor and a valid out pointer.
            assert_eq!(unsafe { (vt.model)(inst, &mut out) }, STATUS_OK);
        }
        // SAFETY: the views are valid until the next call on the instance; copied at once.
        let read = unsafe {
            out.as_slice()
                .iter()
                .map(|v| (v.name.as_str().into_owned(), v.value))
                .collect()
        };
        // SAFETY: destroyed once.
        unsafe { (descriptor.destroy)(inst) };
        read
    }

    #[test]
    fn a_sampler_model_crosses_as_views_of_the_last_call_and_defaults_to_empty() {
        assert_eq!(
            model_through_the_abi(sampler::descriptor::<Modelled>("0.0.0"), 2),
            [
                ("test.calls".to_string(), 2.0),
                ("test.length_scale_m".to_string(), 0.004)
            ]
        );
        assert_eq!(
            model_through_the_abi(sampler::descriptor::<Probe<Fine>>("0.0.0"), 1),
            []
        );
    }

    #[test]
    fn model_names_are_dotted_ascii_words() {
        for ok in ["gp.length_scale_m", "a", "x-y.z_2"] {
            assert!(is_valid_model_name(ok), "{ok}");
        }
        let long = "a".repeat(MAX_MODEL_NAME_LEN + 1);
        for bad in ["", ".gp", "1gp", "gp length", "gp\"", "ℓ", long.as_str()] {
            assert!(!is_valid_model_name(bad), "{bad}");
        }
    }

    /// A robot that records the last command it was given.
    #[derive(Default)]
    struct Recorder {
        last: Option<RobotCommand>,
    }
    impl Plugin for Recorder {
        type Config = Fine;
        const NAME: &'static str = "recorder";
        const DESCRIPTION: &'static str = "test robot";
        fn new(_: Fine, _: &Context) -> PluginResult<Self> {
            Ok(Self::default())
        }
    }
    impl Robot for Recorder {
        fn info(&self) -> RobotInfo {
            RobotInfo::default()
        }
        fn state(&mut self) -> PluginResult<RobotState> {
            Ok(RobotState::default())
        }
        fn command(&mut self, command: &RobotCommand) -> PluginResult<()> {
            self.last = Some(*command);
            Ok(())
        }
        fn step(&mut self, _: f64) -> PluginResult<RobotState> {
            Ok(RobotState::default())
        }
    }

    #[test]
    fn a_robot_command_with_an_unknown_mode_code_is_refused_before_the_plugin_sees_it() {
        let d = robot::descriptor::<Recorder>("0.0.0");
        // SAFETY: the robot descriptor's table is a RobotVtable.
        let vt = unsafe { *(d.vtable as *const RobotVtable) };
        let mut inst: *mut c_void = std::ptr::null_mut();
        // SAFETY: valid config, null context (allowed) and out pointer.
        let st = unsafe { (d.create)(AbiStr::new(""), std::ptr::null(), &mut inst) };
        assert_eq!(st, STATUS_OK);
        let good = AbiRobotCommand::from(&RobotCommand::pose(Pose::default()));
        let bad = AbiRobotCommand { mode: 99, ..good };
        // SAFETY: a live instance of this descriptor and a valid input.
        let st_bad = unsafe { (vt.command)(inst, &bad) };
        // SAFETY: read on this thread right after the failing call, copied at once.
        let message = unsafe { last_error().message.as_str().into_owned() };
        // SAFETY: as for the first call.
        let st_good = unsafe { (vt.command)(inst, &good) };
        // SAFETY: the instance was made by this descriptor's create.
        let last = unsafe { (*(inst as *mut Instance<Recorder>)).plugin.last };
        // SAFETY: destroyed once.
        unsafe { (d.destroy)(inst) };
        assert_eq!(st_bad, STATUS_ERROR);
        assert_eq!(message, "command: unknown command mode code 99");
        assert_eq!(st_good, STATUS_OK);
        assert_eq!(last.map(|c| c.mode), Some(CommandMode::Pose));
    }
}
