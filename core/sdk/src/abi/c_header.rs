//! The C header of the ABI, `core/sdk/include/seebelow_plugin.h`, generated from a table that
//! the compiler checks against the Rust definitions: every struct of the table is destructured
//! exhaustively (a field added, removed or renamed in Rust fails to compile here) and every
//! field's type is asserted equal to the table's. The header's comments are the Rust doc
//! comments, read from the sources.
//!
//! * `the_checked_in_header_is_generated_from_the_rust_definitions` fails when the file drifts;
//!   `SEEBELOW_UPDATE_HEADER=1 cargo test -p seebelow-sdk c_header` rewrites it.
//! * `c_layouts_equal_rust_layouts` compiles a C file with the system C compiler that asserts
//!   (`_Static_assert`) each struct's size and alignment and each field's offset and size equal
//!   to the numbers Rust computes (`size_of`, `align_of`, `offset_of!`).
//!
//! Names: a Rust type `T` is `SeebelowT` in C, `AbiSlice<T>` is `SeebelowAbiSliceT`
//! (`AbiSlice<[u32; 3]>`: `SeebelowAbiSliceTriangle`); constants are `SEEBELOW_…`.

use std::ffi::c_void;
use std::fmt::Write as _;
use std::mem::{align_of, offset_of, size_of};
use std::path::{Path, PathBuf};

use super::*;
use crate::error::ErrorKind;
use crate::roles::{MAX_NAME_LEN, Role};

/// Where the checked-in header lives, relative to the SDK crate.
const HEADER: &str = "include/seebelow_plugin.h";

const SOURCES: [(&str, &str); 4] = [
    ("abi.rs", include_str!("../abi.rs")),
    ("types.rs", include_str!("../types.rs")),
    ("roles.rs", include_str!("../roles.rs")),
    ("error.rs", include_str!("../error.rs")),
];

/// One field of a struct, as Rust lays it out.
struct Field {
    name: &'static str,
    rust: String,
    offset: usize,
    size: usize,
}

/// One item of the header, in declaration order.
enum Item {
    /// A `#[repr(C)]` struct.
    Struct {
        rust: String,
        c: String,
        size: usize,
        align: usize,
        fields: Vec<Field>,
        /// Where its docs are: the source line that declares it.
        decl: String,
    },
    /// A scalar typedef (`Status`, `ModeSet`, a triangle).
    Scalar {
        c: &'static str,
        base: &'static str,
        size: usize,
        doc: Vec<String>,
    },
    /// A function-pointer typedef (`CreateFn` …).
    FnAlias { rust: &'static str, ty: String },
}

fn field_size<T, F>(_: impl Fn(&T) -> &F) -> usize {
    size_of::<F>()
}

/// Structs: `Name { field: Type, … }`, every field of the Rust struct, in order.
macro_rules! structs {
    ($items:ident; $($t:ident { $($f:ident : $ty:ty),+ $(,)? })+) => {$({
        fn check(v: &$t) {
            let $t { $($f: _),+ } = v;
            $(let _: &$ty = &v.$f;)+
        }
        let _ = check as fn(&$t);
        $items.push(Item::Struct {
            rust: stringify!($t).to_string(),
            c: format!("Seebelow{}", stringify!($t)),
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(Field {
                name: stringify!($f),
                rust: stringify!($ty).to_string(),
                offset: offset_of!($t, $f),
                size: field_size(|s: &$t| &s.$f),
            }),+],
            decl: format!("pub struct {} ", stringify!($t)),
        });
    })+};
}

/// Slices: `AbiSlice<T> => suffix` (C name `SeebelowAbiSlice<suffix>`).
macro_rules! slices {
    ($items:ident; $($t:ty => $suffix:literal),+ $(,)?) => {$({
        fn check(v: &AbiSlice<$t>) {
            let AbiSlice { ptr: _, len: _, _marker: _ } = v;
            let _: &*const $t = &v.ptr;
            let _: &usize = &v.len;
        }
        let _ = check as fn(&AbiSlice<$t>);
        $items.push(Item::Struct {
            rust: format!("AbiSlice<{}>", stringify!($t)),
            c: format!("SeebelowAbiSlice{}", $suffix),
            size: size_of::<AbiSlice<$t>>(),
            align: align_of::<AbiSlice<$t>>(),
            fields: vec![
                Field {
                    name: "ptr",
                    rust: format!("*const {}", stringify!($t)),
                    offset: offset_of!(AbiSlice<$t>, ptr),
                    size: size_of::<*const $t>(),
                },
                Field {
                    name: "len",
                    rust: "usize".to_string(),
                    offset: offset_of!(AbiSlice<$t>, len),
                    size: size_of::<usize>(),
                },
            ],
            decl: "pub struct AbiSlice<".to_string(),
        });
    })+};
}

/// Function-pointer aliases: `Alias = Type;`, asserted to be the same type both ways.
macro_rules! fn_aliases {
    ($items:ident; $($alias:ident = $ty:ty;)+) => {$({
        let _ = |f: $alias| -> $ty { f };
        let _ = |f: $ty| -> $alias { f };
        $items.push(Item::FnAlias { rust: stringify!($alias), ty: stringify!($ty).to_string() });
    })+};
}

/// Every item of the header, in declaration order.
fn items() -> Vec<Item> {
    let mut items = Vec::new();
    let _ = |s: Status| -> i32 { s };
    items.push(Item::Scalar {
        c: "SeebelowStatus",
        base: "int32_t",
        size: size_of::<Status>(),
        doc: doc(None, "pub type Status "),
    });
    let _ = |m: ModeSet| -> u32 { m.0 };
    items.push(Item::Scalar {
        c: "SeebelowModeSet",
        base: "uint32_t",
        size: size_of::<ModeSet>(),
        doc: doc(None, "pub struct ModeSet("),
    });
    items.push(Item::Scalar {
        c: "SeebelowTriangle[3]",
        base: "uint32_t",
        size: size_of::<[u32; 3]>(),
        doc: vec!["A triangle: three vertex indices (`[u32; 3]` in Rust).".into()],
    });
    structs! { items;
        Vec3 { x: f64, y: f64, z: f64 }
        Quat { w: f64, x: f64, y: f64, z: f64 }
        Pose { position: Vec3, orientation: Quat }
        Twist { linear: Vec3, angular: Vec3 }
        Wrench { force: Vec3, torque: Vec3 }
        RobotState { t: f64, pose: Pose, twist: Twist, wrench_ext: Wrench, fault: u32 }
        RobotInfo { rate_hz: f64, modes: ModeSet, simulated: u8, blocking_step: u8 }
        Impedance {
            stiffness_n_per_m: Vec3,
            rotational_stiffness_nm_per_rad: Vec3,
            damping_n_s_per_m: Vec3,
            rotational_damping_nm_s_per_rad: Vec3,
            damping_ratio: f64,
        }
        ForceSample {
            t: f64,
            force: Vec3,
            torque: Vec3,
            rpy: Vec3,
            sequence: u64,
            lost: u32,
            status: u32,
            valid: u8,
            has_orientation: u8,
        }
        GridInfo { nu: u32, nv: u32, dx: f64, dy: f64, frame: Pose }
        GridCell { u: u32, v: u32, point: Vec3, normal: Vec3, valid: u8 }
        Observation {
            cell: u32,
            stiffness: f64,
            hit: u8,
            contact: Vec3,
            deepest: Vec3,
            max_force: f64,
            displacement: f64,
            duration: f64,
        }
        CellEstimate { mean: f64, std: f64, p_tumor: f64 }
        ControlInput { t: f64, dt: f64, robot: RobotState, force: ForceSample }
        SafetyLimits { hard_force_limit_n: f64, max_command_force_n: f64, max_speed_m_s: f64 }
        AbiStr { ptr: *const u8, len: usize }
    }
    slices! { items;
        Vec3 => "Vec3",
        [u32; 3] => "Triangle",
        GridCell => "GridCell",
        Observation => "Observation",
        CellEstimate => "CellEstimate",
    }
    structs! { items; AbiModelValue { name: AbiStr, value: f64 } }
    slices! { items; AbiModelValue => "AbiModelValue" }
    structs! { items;
        AbiMesh { vertices: AbiSlice<Vec3>, triangles: AbiSlice<[u32; 3]> }
        AbiGrid { info: GridInfo, cells: AbiSlice<GridCell> }
        AbiProposal { exhausted: u32, cell: u32 }
        AbiRegistration { grid: AbiGrid, surface_mesh: AbiMesh, roi_mesh: AbiMesh }
        AbiRobotCommand { mode: u32, wrench: Wrench, target: Pose, impedance: Impedance }
        AbiStrategyStep { command: AbiRobotCommand, status: u32, emit_waypoint: u8, waypoint: Vec3 }
        ErrorInfo { kind: u32, message: AbiStr, key: AbiStr }
        HostApi {
            abi_version: u32,
            log: unsafe extern "C" fn(level: u32, target: AbiStr, message: AbiStr),
        }
        ConfigEntry {
            key: AbiStr,
            kind: u32,
            int_value: i64,
            float_value: f64,
            string_value: AbiStr,
        }
    }
    slices! { items; ConfigEntry => "ConfigEntry" }
    structs! { items;
        CreateContext {
            seed: u64,
            trial: u32,
            run_dir: AbiStr,
            world: *mut c_void,
            safety: SafetyLimits,
            config: AbiSlice<ConfigEntry>,
        }
    }
    fn_aliases! { items;
        CreateFn = unsafe extern "C" fn(
            config: AbiStr,
            ctx: *const CreateContext,
            out: *mut *mut c_void,
        ) -> Status;
        DestroyFn = unsafe extern "C" fn(instance: *mut c_void);
    }
    structs! { items;
        PluginDescriptor {
            name: AbiStr,
            role: u32,
            version: AbiStr,
            description: AbiStr,
            default_config: AbiStr,
            default_config_error: AbiStr,
            create: CreateFn,
            destroy: DestroyFn,
            vtable: *const c_void,
        }
    }
    slices! { items; PluginDescriptor => "PluginDescriptor" }
    structs! { items;
        LibraryDescriptor {
            abi_version: u32,
            sdk_version: AbiStr,
            library_name: AbiStr,
            plugins: AbiSlice<PluginDescriptor>,
            set_host: unsafe extern "C" fn(host: *const HostApi),
            last_error: unsafe extern "C" fn() -> ErrorInfo,
        }
    }
    fn_aliases! { items;
        AbiVersionFn = unsafe extern "C" fn() -> u32;
        LibraryFn = unsafe extern "C" fn() -> *const LibraryDescriptor;
    }
    structs! { items;
        WorldVtable {
            ground_truth: unsafe extern "C" fn(
                instance: *mut c_void,
                out: *mut AbiMesh,
                has: *mut u8,
            ) -> Status,
        }
        SceneSourceVtable {
            capture: unsafe extern "C" fn(instance: *mut c_void, out: *mut AbiSlice<Vec3>) -> Status,
            frame: unsafe extern "C" fn(instance: *mut c_void, out: *mut u32) -> Status,
        }
        ForceSensorVtable {
            read: unsafe extern "C" fn(instance: *mut c_void, t: f64, out: *mut ForceSample) -> Status,
        }
        RobotVtable {
            info: unsafe extern "C" fn(instance: *mut c_void, out: *mut RobotInfo) -> Status,
            state: unsafe extern "C" fn(instance: *mut c_void, out: *mut RobotState) -> Status,
            command: unsafe extern "C" fn(
                instance: *mut c_void,
                command: *const AbiRobotCommand,
            ) -> Status,
            step: unsafe extern "C" fn(instance: *mut c_void, dt: f64, out: *mut RobotState) -> Status,
        }
        RegistrationVtable {
            register: unsafe extern "C" fn(
                instance: *mut c_void,
                cloud: AbiSlice<Vec3>,
                out: *mut AbiRegistration,
            ) -> Status,
        }
        SamplerVtable {
            propose: unsafe extern "C" fn(
                instance: *mut c_void,
                grid: *const AbiGrid,
                history: AbiSlice<Observation>,
                out: *mut AbiProposal,
            ) -> Status,
            observe: unsafe extern "C" fn(
                instance: *mut c_void,
                observation: *const Observation,
            ) -> Status,
            estimate: unsafe extern "C" fn(
                instance: *mut c_void,
                grid: *const AbiGrid,
                out: *mut AbiSlice<CellEstimate>,
            ) -> Status,
            model: unsafe extern "C" fn(
                instance: *mut c_void,
                out: *mut AbiSlice<AbiModelValue>,
            ) -> Status,
        }
        StrategyVtable {
            modes: unsafe extern "C" fn(instance: *mut c_void, out: *mut ModeSet) -> Status,
            begin: unsafe extern "C" fn(
                instance: *mut c_void,
                target: *const GridCell,
                input: *const ControlInput,
            ) -> Status,
            step: unsafe extern "C" fn(
                instance: *mut c_void,
                input: *const ControlInput,
                out: *mut AbiStrategyStep,
            ) -> Status,
            outcome: unsafe extern "C" fn(instance: *mut c_void, out: *mut Observation) -> Status,
        }
        ReconstructorVtable {
            reconstruct: unsafe extern "C" fn(
                instance: *mut c_void,
                points: AbiSlice<Vec3>,
                grid: *const GridInfo,
                out: *mut AbiMesh,
            ) -> Status,
        }
    }
    items
}

/// One group of `#define`s: a heading and (C name, value, where the docs are).
struct Group {
    heading: &'static str,
    defines: Vec<(String, String, Vec<String>)>,
}

/// `CamelCase` → `CAMEL_CASE`.
fn screaming(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

fn constants() -> Vec<Group> {
    let u = |v: u32| format!("{v}u");
    let mut groups = Vec::new();
    groups.push(Group {
        heading: "The ABI version, the two symbols a library exports, the SDK version, name lengths.",
        defines: vec![
            (
                "SEEBELOW_ABI_VERSION".into(),
                u(ABI_VERSION),
                doc(None, "pub const ABI_VERSION:"),
            ),
            (
                "SEEBELOW_ABI_VERSION_SYMBOL".into(),
                format!("{ABI_VERSION_SYMBOL:?}"),
                doc(None, "pub const ABI_VERSION_SYMBOL:"),
            ),
            (
                "SEEBELOW_LIBRARY_SYMBOL".into(),
                format!("{LIBRARY_SYMBOL:?}"),
                doc(None, "pub const LIBRARY_SYMBOL:"),
            ),
            (
                "SEEBELOW_SDK_VERSION".into(),
                format!("{SDK_VERSION:?}"),
                doc(None, "pub const SDK_VERSION:"),
            ),
            (
                "SEEBELOW_MAX_NAME_LEN".into(),
                format!("{MAX_NAME_LEN}u"),
                doc(None, "pub const MAX_NAME_LEN:"),
            ),
        ],
    });
    groups.push(Group {
        heading: "`SeebelowStatus` codes.",
        defines: [
            ("OK", STATUS_OK),
            ("ERROR", STATUS_ERROR),
            ("PANIC", STATUS_PANIC),
        ]
        .into_iter()
        .map(|(n, v)| {
            let decl = format!("pub const STATUS_{n}:");
            (
                format!("SEEBELOW_STATUS_{n}"),
                v.to_string(),
                doc(None, &decl),
            )
        })
        .collect(),
    });
    // The matches fail to compile when a variant is added: add it to the list too.
    let _ = |r: Role| match r {
        Role::World
        | Role::SceneSource
        | Role::ForceSensor
        | Role::Robot
        | Role::Registration
        | Role::Sampler
        | Role::PalpationStrategy
        | Role::Reconstructor => (),
    };
    groups.push(enum_group(
        "Role codes (`SeebelowPluginDescriptor.role`).",
        "ROLE",
        "pub enum Role ",
        Role::ALL.iter().map(|r| (format!("{r:?}"), *r as u32)),
    ));
    let _ = |m: CommandMode| match m {
        CommandMode::Hold | CommandMode::Wrench | CommandMode::Pose | CommandMode::Impedance => (),
    };
    groups.push(enum_group(
        "Command mode codes (`SeebelowAbiRobotCommand.mode`); a `SeebelowModeSet` holds `1u << mode`.",
        "COMMAND_MODE",
        "pub enum CommandMode ",
        CommandMode::ALL.iter().map(|m| (format!("{m:?}"), *m as u32)),
    ));
    let _ = |s: StrategyStatus| match s {
        StrategyStatus::Running | StrategyStatus::Done => (),
    };
    groups.push(enum_group(
        "Strategy status codes (`SeebelowAbiStrategyStep.status`).",
        "STRATEGY_STATUS",
        "pub enum StrategyStatus ",
        [StrategyStatus::Running, StrategyStatus::Done]
            .iter()
            .map(|s| (format!("{s:?}"), *s as u32)),
    ));
    let _ = |f: CloudFrame| match f {
        CloudFrame::Base | CloudFrame::Camera => (),
    };
    groups.push(enum_group(
        "Cloud frame codes (`SeebelowSceneSourceVtable.frame`).",
        "CLOUD_FRAME",
        "pub enum CloudFrame ",
        [CloudFrame::Base, CloudFrame::Camera]
            .iter()
            .map(|f| (format!("{f:?}"), *f as u32)),
    ));
    let _ = |k: ErrorKind| match k {
        ErrorKind::Config
        | ErrorKind::Input
        | ErrorKind::Internal
        | ErrorKind::Panic
        | ErrorKind::Unsupported => (),
    };
    groups.push(enum_group(
        "Error kind codes (`SeebelowErrorInfo.kind`).",
        "ERROR_KIND",
        "pub enum ErrorKind ",
        [
            ErrorKind::Config,
            ErrorKind::Input,
            ErrorKind::Internal,
            ErrorKind::Panic,
            ErrorKind::Unsupported,
        ]
        .iter()
        .map(|k| (format!("{k:?}"), *k as u32)),
    ));
    let mod_group = |heading, prefix: &str, module: &str, values: &[(&str, u32)]| Group {
        heading,
        defines: values
            .iter()
            .map(|(n, v)| {
                let container = format!("pub mod {module} ");
                (
                    format!("SEEBELOW_{prefix}_{n}"),
                    u(*v),
                    doc(Some(&container), &format!("pub const {n}:")),
                )
            })
            .collect(),
    };
    groups.push(mod_group(
        "Log levels (`SeebelowHostApi.log`).",
        "LOG",
        "level",
        &[
            ("ERROR", level::ERROR),
            ("WARN", level::WARN),
            ("INFO", level::INFO),
            ("DEBUG", level::DEBUG),
            ("TRACE", level::TRACE),
        ],
    ));
    groups.push(mod_group(
        "Robot fault bits (`SeebelowRobotState.fault`).",
        "FAULT",
        "fault",
        &[
            ("NONE", crate::types::fault::NONE),
            ("FORCE_LIMIT", crate::types::fault::FORCE_LIMIT),
            ("WORKSPACE", crate::types::fault::WORKSPACE),
            ("BAD_COMMAND", crate::types::fault::BAD_COMMAND),
        ],
    ));
    groups.push(mod_group(
        "Config entry type codes (`SeebelowConfigEntry.kind`).",
        "CONFIG",
        "config_type",
        &[
            ("BOOL", config_type::BOOL),
            ("INT", config_type::INT),
            ("FLOAT", config_type::FLOAT),
            ("STRING", config_type::STRING),
        ],
    ));
    groups
}

fn enum_group(
    heading: &'static str,
    prefix: &str,
    decl: &str,
    variants: impl Iterator<Item = (String, u32)>,
) -> Group {
    Group {
        heading,
        defines: variants
            .map(|(name, code)| {
                let d = doc(Some(decl), &format!("{name} ="));
                (
                    format!("SEEBELOW_{prefix}_{}", screaming(&name)),
                    format!("{code}u"),
                    d,
                )
            })
            .collect(),
    }
}

/// The doc comment above `item` (a line prefix), inside the block that starts with
/// `container` (a top-level line prefix) or at the top level; intra-doc links become code.
fn doc(container: Option<&str>, item: &str) -> Vec<String> {
    for (_, src) in SOURCES {
        let lines: Vec<&str> = src.lines().collect();
        let (start, end) = match container {
            None => (0, lines.len()),
            Some(c) => {
                let Some(s) = lines.iter().position(|l| l.starts_with(c)) else {
                    continue;
                };
                let e = lines[s..]
                    .iter()
                    .position(|l| *l == "}")
                    .map_or(lines.len(), |e| s + e);
                (s + 1, e)
            }
        };
        let found = (start..end).find(|&i| match container {
            None => lines[i].starts_with(item),
            Some(_) => lines[i].trim_start().starts_with(item),
        });
        if let Some(i) = found {
            let mut out = Vec::new();
            for line in lines[..i].iter().rev() {
                let l = line.trim();
                if l.starts_with("#[") {
                    continue;
                }
                match l.strip_prefix("///") {
                    Some(d) => out.push(
                        d.strip_prefix(' ')
                            .unwrap_or(d)
                            .replace("[`", "`")
                            .replace("`]", "`")
                            .replace("`super::", "`")
                            .replace("`crate::types::", "`")
                            .replace("`crate::", "`"),
                    ),
                    None => break,
                }
            }
            out.reverse();
            assert!(
                !out.is_empty(),
                "{item} in {container:?} has no doc comment"
            );
            return out;
        }
    }
    panic!("no `{item}` in {container:?} in the SDK's sources")
}

/// Splits `a, b<c, d>, e` at the top-level commas.
fn split_top(s: &str) -> Vec<String> {
    let (mut out, mut cur, mut depth) = (Vec::new(), String::new(), 0i32);
    for c in s.chars() {
        match c {
            '<' | '(' | '[' => depth += 1,
            '>' | ')' | ']' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut cur));
                continue;
            }
            _ => {}
        }
        cur.push(c);
    }
    out.push(cur);
    out.into_iter()
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect()
}

/// A function-pointer type's parameters (name, Rust type) and return type (`()` for none).
fn fn_parts(rust: &str) -> Option<(Vec<(String, String)>, String)> {
    let rust = rust.split_whitespace().collect::<Vec<_>>().join(" ");
    let rest = rust.strip_prefix("unsafe extern \"C\" fn")?.trim_start();
    let rest = rest.strip_prefix('(')?;
    let mut depth = 1;
    let close = rest.char_indices().find_map(|(i, c)| {
        match c {
            '(' | '<' | '[' => depth += 1,
            ')' | '>' | ']' => depth -= 1,
            _ => {}
        }
        (depth == 0).then_some(i)
    })?;
    let params = split_top(&rest[..close])
        .into_iter()
        .map(|p| {
            let (name, ty) = p
                .split_once(':')
                .expect("every parameter is named in the table");
            (name.trim().to_string(), ty.trim().to_string())
        })
        .collect();
    let ret = rest[close + 1..]
        .trim()
        .strip_prefix("->")
        .map_or("()", str::trim);
    Some((params, ret.to_string()))
}

/// C and C++ keywords that a Rust field name may be.
const KEYWORDS: [&str; 16] = [
    "auto", "char", "class", "default", "delete", "double", "float", "int", "long", "new",
    "register", "short", "signed", "template", "this", "unsigned",
];

/// A field's name in C: a Rust name that is a C or C++ keyword gets a trailing `_`.
fn c_field(name: &str) -> String {
    if KEYWORDS.contains(&name) {
        format!("{name}_")
    } else {
        name.to_string()
    }
}

/// `type name`, without a space after a pointer's `*`.
fn decl(c: &str, name: &str) -> String {
    if c.ends_with('*') {
        format!("{c}{name}")
    } else {
        format!("{c} {name}")
    }
}

fn pointer(c: String) -> String {
    if c.ends_with('*') {
        format!("{c}*")
    } else {
        format!("{c} *")
    }
}

/// The C spelling of a Rust type of the table.
fn c_type(rust: &str) -> String {
    let r = rust.trim();
    if let Some(rest) = r.strip_prefix("*const") {
        return pointer(format!("const {}", c_type(rest)));
    }
    if let Some(rest) = r.strip_prefix("*mut") {
        return pointer(c_type(rest));
    }
    if let Some(inner) = r
        .strip_prefix("AbiSlice<")
        .and_then(|s| s.strip_suffix('>'))
    {
        return match c_type(inner).as_str() {
            "SeebelowTriangle" => "SeebelowAbiSliceTriangle".into(),
            other => format!("SeebelowAbiSlice{}", other.trim_start_matches("Seebelow")),
        };
    }
    let compact: String = r.chars().filter(|c| !c.is_whitespace()).collect();
    match compact.as_str() {
        "u8" => "uint8_t".into(),
        "u32" => "uint32_t".into(),
        "i32" => "int32_t".into(),
        "u64" => "uint64_t".into(),
        "i64" => "int64_t".into(),
        "f64" => "double".into(),
        "usize" => "size_t".into(),
        "c_void" | "()" => "void".into(),
        "[u32;3]" => "SeebelowTriangle".into(),
        other => {
            assert!(
                other.chars().all(|c| c.is_ascii_alphanumeric()),
                "no C spelling for `{rust}`"
            );
            format!("Seebelow{other}")
        }
    }
}

/// A declarator for `name` of Rust type `rust`: a plain field, or a function pointer.
fn declarator(rust: &str, name: &str) -> String {
    match fn_parts(rust) {
        Some((params, ret)) => {
            let params = if params.is_empty() {
                "void".to_string()
            } else {
                params
                    .iter()
                    .map(|(n, t)| decl(&c_type(t), n))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            format!("{}(*{name})({params})", decl(&c_type(&ret), ""))
        }
        None => decl(&c_type(rust), name),
    }
}

/// Every `Seebelow…` name a piece of C uses.
fn names_used(c: &str) -> Vec<String> {
    c.split(|ch: char| !(ch.is_ascii_alphanumeric() || ch == '_'))
        .filter(|w| w.starts_with("Seebelow"))
        .map(str::to_string)
        .collect()
}

fn comment(out: &mut String, indent: &str, lines: &[String]) {
    match lines {
        [] => {}
        [one] => writeln!(out, "{indent}/** {one} */").unwrap_or_default(),
        _ => {
            writeln!(out, "{indent}/**").unwrap_or_default();
            for l in lines {
                let l = format!("{indent} * {l}");
                writeln!(out, "{}", l.trim_end()).unwrap_or_default();
            }
            writeln!(out, "{indent} */").unwrap_or_default();
        }
    }
}

/// The whole header.
fn header() -> String {
    let mut out = String::new();
    let w = &mut out;
    let intro = format!(
        "/*
 * seebelow_plugin.h: the seebelow plugin ABI, version {ABI_VERSION}, for plugins written in C or C++.
 *
 * GENERATED from core/sdk/src/{{abi,types,roles,error}}.rs by the seebelow-sdk test
 * `c_header` (core/sdk/src/abi/c_header.rs); do not edit. Regenerate with
 *   SEEBELOW_UPDATE_HEADER=1 cargo test -p seebelow-sdk c_header
 * A test fails when this file differs from what the Rust definitions give, and another
 * compiles it asserting every size, alignment and field offset equal to Rust's.
 *
 * Rust type `T` is `SeebelowT` here, `AbiSlice<T>` is `SeebelowAbiSliceT`. The rules (docs/plugins.md,
 * \"Writing a plugin in C\"): export `seebelow_abi_version` and `seebelow_library`; strings are
 * UTF-8 pointer + length, never NUL-terminated; inputs are borrowed for the call; outputs that
 * are views stay valid until the next call on the same instance; whoever allocates, frees;
 * a failing call returns SEEBELOW_STATUS_ERROR and `last_error` describes it, on the same thread.
 * Units are SI: m, N, s, rad, N/m.
 */
#ifndef SEEBELOW_PLUGIN_H
#define SEEBELOW_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern \"C\" {{
#endif
"
    );
    w.push_str(&intro);
    for g in constants() {
        writeln!(w, "\n/* {} */", g.heading).unwrap_or_default();
        for (name, value, d) in g.defines {
            comment(w, "", &d);
            writeln!(w, "#define {name} {value}").unwrap_or_default();
        }
    }
    let mut declared: Vec<String> = Vec::new();
    let check_declared = |declared: &[String], c: &str, what: &str| {
        for n in names_used(c) {
            assert!(
                declared.contains(&n),
                "{what} uses {n} before it is declared"
            );
        }
    };
    for item in items() {
        w.push('\n');
        match item {
            Item::Scalar { c, base, doc, .. } => {
                comment(w, "", &doc);
                writeln!(w, "typedef {base} {c};").unwrap_or_default();
                declared.push(c.trim_end_matches("[3]").to_string());
            }
            Item::FnAlias { rust, ty } => {
                let d = doc(None, &format!("pub type {rust} "));
                comment(w, "", &d);
                let text = declarator(&ty, &format!("Seebelow{rust}"));
                check_declared(
                    &declared,
                    &text.replace(&format!("Seebelow{rust}"), ""),
                    rust,
                );
                writeln!(w, "typedef {text};").unwrap_or_default();
                declared.push(format!("Seebelow{rust}"));
            }
            Item::Struct {
                rust,
                c,
                fields,
                decl: at,
                ..
            } => {
                let mut d = doc(None, &at);
                if rust.starts_with("AbiSlice<") {
                    d.push(format!("This one is `{rust}`."));
                }
                comment(w, "", &d);
                writeln!(w, "typedef struct {c} {{").unwrap_or_default();
                for f in &fields {
                    let mut d = doc(Some(&at), &format!("pub {}:", f.name));
                    if c_field(f.name) != f.name {
                        d.push(format!("(`{}` in Rust: a C keyword.)", f.name));
                    }
                    comment(w, "    ", &d);
                    let text = declarator(&f.rust, &c_field(f.name));
                    check_declared(&declared, &text, &c);
                    writeln!(w, "    {text};").unwrap_or_default();
                }
                writeln!(w, "}} {c};").unwrap_or_default();
                declared.push(c);
            }
        }
    }
    w.push_str("\n/* The two functions a plugin library defines and exports. */\n");
    for (alias, symbol) in [
        ("AbiVersionFn", ABI_VERSION_SYMBOL),
        ("LibraryFn", LIBRARY_SYMBOL),
    ] {
        let ty = items()
            .into_iter()
            .find_map(|i| match i {
                Item::FnAlias { rust, ty } if rust == alias => Some(ty),
                _ => None,
            })
            .expect("both aliases are in the table");
        let (params, ret) = fn_parts(&ty).expect("a function type");
        assert!(params.is_empty(), "{alias} takes no parameter");
        writeln!(w, "{}(void);", decl(&c_type(&ret), symbol)).unwrap_or_default();
    }
    w.push_str(
        "
#ifdef __cplusplus
}
#endif

#endif /* SEEBELOW_PLUGIN_H */
",
    );
    out
}

/// A C file asserting every size, alignment, field offset and field size Rust computes.
fn layout_asserts() -> String {
    let mut out = String::from("#include <stddef.h>\n#include \"seebelow_plugin.h\"\n\n");
    let w = &mut out;
    for item in items() {
        match item {
            Item::Scalar { c, size, .. } => {
                let c = c.trim_end_matches("[3]");
                writeln!(w, "_Static_assert(sizeof({c}) == {size}, \"sizeof {c}\");")
                    .unwrap_or_default();
            }
            Item::FnAlias { rust, .. } => {
                writeln!(
                    w,
                    "_Static_assert(sizeof(Seebelow{rust}) == {}, \"sizeof Seebelow{rust}\");",
                    size_of::<usize>()
                )
                .unwrap_or_default();
            }
            Item::Struct {
                c,
                size,
                align,
                fields,
                ..
            } => {
                writeln!(w, "_Static_assert(sizeof({c}) == {size}, \"sizeof {c}\");")
                    .unwrap_or_default();
                writeln!(
                    w,
                    "_Static_assert(_Alignof({c}) == {align}, \"_Alignof {c}\");"
                )
                .unwrap_or_default();
                for f in fields {
                    let n = c_field(f.name);
                    writeln!(
                        w,
                        "_Static_assert(offsetof({c}, {n}) == {}, \"offsetof({c}, {n})\");",
                        f.offset
                    )
                    .unwrap_or_default();
                    writeln!(
                        w,
                        "_Static_assert(sizeof((({c} *)0)->{n}) == {}, \"sizeof {c}.{n}\");",
                        f.size
                    )
                    .unwrap_or_default();
                }
            }
        }
    }
    out
}

fn sdk_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The system C compiler (`CC`, else `cc`), or `None` outside CI when there is none.
fn c_compiler() -> Option<String> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let found = std::process::Command::new(&cc)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if found {
        return Some(cc);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "CI: no C compiler `{cc}` (gcc is expected on the machine)"
    );
    eprintln!("skipped: no C compiler `{cc}`; set CC");
    None
}

#[test]
fn the_checked_in_header_is_generated_from_the_rust_definitions() {
    let path = sdk_dir().join(HEADER);
    let generated = header();
    if std::env::var_os("SEEBELOW_UPDATE_HEADER").is_some() {
        std::fs::create_dir_all(path.parent().unwrap_or(Path::new("."))).unwrap();
        std::fs::write(&path, &generated).unwrap();
        return;
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    if checked_in != generated {
        let line = checked_in
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .unwrap_or_else(|| checked_in.lines().count().min(generated.lines().count()));
        panic!(
            "{} is stale (first difference at line {}: `{}` should be `{}`): the ABI changed; \
             regenerate it with `SEEBELOW_UPDATE_HEADER=1 cargo test -p seebelow-sdk c_header` \
             and commit it",
            path.display(),
            line + 1,
            checked_in.lines().nth(line).unwrap_or("<end of file>"),
            generated.lines().nth(line).unwrap_or("<end of file>"),
        );
    }
}

#[test]
fn c_layouts_equal_rust_layouts() {
    let Some(cc) = c_compiler() else { return };
    let dir = std::env::temp_dir().join(format!("seebelow-c-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("seebelow_plugin.h"), header()).unwrap();
    let asserts = layout_asserts();
    std::fs::write(dir.join("layout.c"), &asserts).unwrap();
    let out = std::process::Command::new(&cc)
        .args([
            "-std=c11",
            "-Wall",
            "-Wextra",
            "-Wpedantic",
            "-Werror",
            "-fsyntax-only",
        ])
        .arg("-I")
        .arg(&dir)
        .arg(dir.join("layout.c"))
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "the C layouts differ from Rust's:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The file asserts what the assertions at the end of abi.rs pin, for example:
    for line in [
        "_Static_assert(sizeof(SeebelowConfigEntry) == 56, \"sizeof SeebelowConfigEntry\");",
        "_Static_assert(offsetof(SeebelowCreateContext, config) == 64, \"offsetof(SeebelowCreateContext, config)\");",
        "_Static_assert(offsetof(SeebelowObservation, stiffness) == 8, \"offsetof(SeebelowObservation, stiffness)\");",
        "_Static_assert(sizeof(SeebelowSamplerVtable) == 32, \"sizeof SeebelowSamplerVtable\");",
    ] {
        assert!(asserts.contains(line), "{line}");
    }
}

#[test]
fn the_header_compiles_as_cpp_with_the_same_layouts() {
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    let found = std::process::Command::new(&cxx)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI: no C++ compiler `{cxx}` (.ci/run installs g++)"
        );
        eprintln!("skipped: no C++ compiler `{cxx}`; set CXX");
        return;
    }
    let dir = std::env::temp_dir().join(format!("seebelow-cpp-header-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("seebelow_plugin.h"), header()).unwrap();
    let asserts = layout_asserts()
        .replace("#include <stddef.h>", "#include <cstddef>")
        .replace("_Static_assert(", "static_assert(")
        .replace("_Alignof(", "alignof(");
    std::fs::write(dir.join("layout.cpp"), asserts).unwrap();
    let out = std::process::Command::new(&cxx)
        .args(["-std=c++17", "-Wall", "-Wextra", "-Werror", "-fsyntax-only"])
        .arg("-I")
        .arg(&dir)
        .arg(dir.join("layout.cpp"))
        .output()
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        out.status.success(),
        "the header does not compile as C++ with Rust's layouts:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn rust_types_have_their_c_spelling() {
    assert_eq!(c_type("*const u8"), "const uint8_t *");
    assert_eq!(c_type("*mut *mut c_void"), "void **");
    assert_eq!(c_type("AbiSlice<[u32; 3]>"), "SeebelowAbiSliceTriangle");
    assert_eq!(c_type("*mut AbiSlice<Vec3>"), "SeebelowAbiSliceVec3 *");
    assert_eq!(
        declarator(
            "unsafe extern \"C\" fn(instance: *mut c_void, t: f64, out: *mut ForceSample) -> Status",
            "read"
        ),
        "SeebelowStatus (*read)(void *instance, double t, SeebelowForceSample *out)"
    );
    assert_eq!(
        declarator("unsafe extern \"C\" fn() -> ErrorInfo", "last_error"),
        "SeebelowErrorInfo (*last_error)(void)"
    );
    assert_eq!(screaming("PalpationStrategy"), "PALPATION_STRATEGY");
}
