/*
 * seebelow_plugin.h: the seebelow plugin ABI, version 4, for plugins written in C or C++.
 *
 * GENERATED from core/sdk/src/{abi,types,roles,error}.rs by the seebelow-sdk test
 * `c_header` (core/sdk/src/abi/c_header.rs); do not edit. Regenerate with
 *   SEEBELOW_UPDATE_HEADER=1 cargo test -p seebelow-sdk c_header
 * A test fails when this file differs from what the Rust definitions give, and another
 * compiles it asserting every size, alignment and field offset equal to Rust's.
 *
 * Rust type `T` is `SeebelowT` here, `AbiSlice<T>` is `SeebelowAbiSliceT`. The rules (docs/plugins.md,
 * "Writing a plugin in C"): export `seebelow_abi_version` and `seebelow_library`; strings are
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
extern "C" {
#endif

/* The ABI version, the two symbols a library exports, the SDK version, name lengths. */
/**
 * The ABI version this SDK speaks. Bump on any change to a type or table that crosses the
 * boundary (this module and the `#[repr(C)]` types of `types`).
 *
 * Version 2: enums as `u32` codes (`AbiRobotCommand`, `AbiStrategyStep`), the trial's
 * `SafetyLimits` in `CreateContext`, `PluginDescriptor::default_config_error`.
 *
 * Version 3 (real devices): `ForceSample` with torque, orientation flag, sequence, lost
 * samples and status; `CommandMode::Impedance` with `Impedance` in `AbiRobotCommand`;
 * `RobotVtable::info` (`RobotInfo`: rate, modes, simulated, blocking step);
 * `StrategyVtable::modes`; `SceneSourceVtable::frame` (`CloudFrame`).
 *
 * Version 4 (C plugins): `CreateContext::config`, the config table as flat typed
 * `ConfigEntry`s; `SamplerVtable::model` (`AbiModelValue`s: the sampler's model); the C
 * header `core/sdk/include/seebelow_plugin.h` mirrors this module.
 */
#define SEEBELOW_ABI_VERSION 4u
/** Symbol of the version function. */
#define SEEBELOW_ABI_VERSION_SYMBOL "seebelow_abi_version"
/** Symbol of the library descriptor function. */
#define SEEBELOW_LIBRARY_SYMBOL "seebelow_library"
/** The SDK's crate version, stamped into every library. */
#define SEEBELOW_SDK_VERSION "0.1.0"
/** Longest plugin or library name, bytes. */
#define SEEBELOW_MAX_NAME_LEN 64u

/* `SeebelowStatus` codes. */
/** The call succeeded. */
#define SEEBELOW_STATUS_OK 0
/** The call failed; see `last_error`. */
#define SEEBELOW_STATUS_ERROR 1
/** The plugin panicked; see `last_error`. The instance is poisoned. */
#define SEEBELOW_STATUS_PANIC 2

/* Role codes (`SeebelowPluginDescriptor.role`). */
/** Shared state for the other plugins of one library (a simulated world, a device link). */
#define SEEBELOW_ROLE_WORLD 1u
/** Surface point clouds (a depth camera). */
#define SEEBELOW_ROLE_SCENE_SOURCE 2u
/** Timestamped 3-axis force plus tool orientation (load cell + IMU). */
#define SEEBELOW_ROLE_FORCE_SENSOR 3u
/** The arm: state out, Cartesian command in, fixed-step `step`. */
#define SEEBELOW_ROLE_ROBOT 4u
/** Cloud → mesh → ROI → surface grid. */
#define SEEBELOW_ROLE_REGISTRATION 5u
/** Picks the next cell to palpate (ask/tell). */
#define SEEBELOW_ROLE_SAMPLER 6u
/** Turns a target cell into robot commands, tick by tick. */
#define SEEBELOW_ROLE_PALPATION_STRATEGY 7u
/** Points → tumor surface mesh. */
#define SEEBELOW_ROLE_RECONSTRUCTOR 8u

/* Command mode codes (`SeebelowAbiRobotCommand.mode`); a `SeebelowModeSet` holds `1u << mode`. */
/** Hold the current pose (the robot's own controller). */
#define SEEBELOW_COMMAND_MODE_HOLD 0u
/**
 * Apply `wrench` at the tool (force/impedance control computed by the strategy),
 * while the robot's own controller keeps `target.orientation`.
 */
#define SEEBELOW_COMMAND_MODE_WRENCH 1u
/** Track `target` with the robot's own Cartesian controller. */
#define SEEBELOW_COMMAND_MODE_POSE 2u
/**
 * Cartesian impedance closed by the robot's own controller: it applies
 * `K·(target − p) − D·ṗ + wrench` (`K`, `D` from `RobotCommand::impedance`, `wrench` the
 * feed-forward), as deoxys' OSC, libfranka and franka_ros2 do.
 */
#define SEEBELOW_COMMAND_MODE_IMPEDANCE 3u

/* Strategy status codes (`SeebelowAbiStrategyStep.status`). */
/** Keep ticking. */
#define SEEBELOW_STRATEGY_STATUS_RUNNING 0u
/** The palpation is over; its outcome is ready. */
#define SEEBELOW_STRATEGY_STATUS_DONE 1u

/* Cloud frame codes (`SeebelowSceneSourceVtable.frame`). */
/** The robot's base frame. */
#define SEEBELOW_CLOUD_FRAME_BASE 0u
/** The camera's optical frame (z along the viewing direction). */
#define SEEBELOW_CLOUD_FRAME_CAMERA 1u

/* Error kind codes (`SeebelowErrorInfo.kind`). */
/** The plugin's config was rejected (see `PluginError::key`). */
#define SEEBELOW_ERROR_KIND_CONFIG 1u
/** An input from the host was unusable (empty cloud, bad grid …). */
#define SEEBELOW_ERROR_KIND_INPUT 2u
/** The plugin failed on its own (device error, numerical failure …). */
#define SEEBELOW_ERROR_KIND_INTERNAL 3u
/** The plugin panicked; the panic was caught at the ABI boundary. */
#define SEEBELOW_ERROR_KIND_PANIC 4u
/** The call is not supported by this plugin. */
#define SEEBELOW_ERROR_KIND_UNSUPPORTED 5u

/* Log levels (`SeebelowHostApi.log`). */
/** Errors. */
#define SEEBELOW_LOG_ERROR 1u
/** Warnings. */
#define SEEBELOW_LOG_WARN 2u
/** Information. */
#define SEEBELOW_LOG_INFO 3u
/** Debugging detail. */
#define SEEBELOW_LOG_DEBUG 4u
/** Tracing detail. */
#define SEEBELOW_LOG_TRACE 5u

/* Robot fault bits (`SeebelowRobotState.fault`). */
/** No fault. */
#define SEEBELOW_FAULT_NONE 0u
/** The contact force passed the robot's hard limit. */
#define SEEBELOW_FAULT_FORCE_LIMIT 1u
/** The tool left the robot's workspace. */
#define SEEBELOW_FAULT_WORKSPACE 2u
/** A command was not finite. */
#define SEEBELOW_FAULT_BAD_COMMAND 4u

/* Config entry type codes (`SeebelowConfigEntry.kind`). */
/** A boolean: `ConfigEntry::int_value` is 0 or 1. */
#define SEEBELOW_CONFIG_BOOL 1u
/**
 * An integer: `ConfigEntry::int_value`, and the same value as a double in
 * `ConfigEntry::float_value`.
 */
#define SEEBELOW_CONFIG_INT 2u
/** A floating-point number: `ConfigEntry::float_value`. */
#define SEEBELOW_CONFIG_FLOAT 3u
/** A string (or a TOML date-time, as its TOML text): `ConfigEntry::string_value`. */
#define SEEBELOW_CONFIG_STRING 4u

/** Result code of a fallible ABI call. */
typedef int32_t SeebelowStatus;

/** A set of `CommandMode`s as bits (`1 << mode`): what a robot accepts or a strategy sends. */
typedef uint32_t SeebelowModeSet;

/** A triangle: three vertex indices (`[u32; 3]` in Rust). */
typedef uint32_t SeebelowTriangle[3];

/** A 3-vector (m, N, m/s, rad … as the field it sits in says). */
typedef struct SeebelowVec3 {
    /** x component. */
    double x;
    /** y component. */
    double y;
    /** z component. */
    double z;
} SeebelowVec3;

/** A unit quaternion `w + xi + yj + zk` (Hamilton convention). */
typedef struct SeebelowQuat {
    /** Scalar part. */
    double w;
    /** i part. */
    double x;
    /** j part. */
    double y;
    /** k part. */
    double z;
} SeebelowQuat;

/** A rigid pose: position (m) and orientation of a frame in the base frame. */
typedef struct SeebelowPose {
    /** Origin of the frame (m). */
    SeebelowVec3 position;
    /** Orientation of the frame. */
    SeebelowQuat orientation;
} SeebelowPose;

/** Linear (m/s) and angular (rad/s) velocity. */
typedef struct SeebelowTwist {
    /** Linear velocity (m/s). */
    SeebelowVec3 linear;
    /** Angular velocity (rad/s). */
    SeebelowVec3 angular;
} SeebelowTwist;

/** Force (N) and torque (N·m). */
typedef struct SeebelowWrench {
    /** Force (N). */
    SeebelowVec3 force;
    /** Torque (N·m). */
    SeebelowVec3 torque;
} SeebelowWrench;

/** The robot's state as it reports it. */
typedef struct SeebelowRobotState {
    /** Time of the state (s, on the experiment clock). */
    double t;
    /** Tool-tip pose (the centre of the spherical tip) in the base frame. */
    SeebelowPose pose;
    /** Tool-tip twist in the base frame. */
    SeebelowTwist twist;
    /** The robot's own estimate of the external wrench on the tool, base frame (N, N·m). */
    SeebelowWrench wrench_ext;
    /** Non-zero when the robot has tripped a fault (force limit, workspace …); see `fault`. */
    uint32_t fault;
} SeebelowRobotState;

/** What a robot is and does, reported once after it is created. */
typedef struct SeebelowRobotInfo {
    /**
     * The robot's native control rate (Hz): the rate at which its own controller runs and
     * its state arrives (a simulator: the rate it is stepped at).
     */
    double rate_hz;
    /** The command modes it accepts. */
    SeebelowModeSet modes;
    /** 1 for a simulated robot, 0 for hardware. */
    uint8_t simulated;
    /**
     * 1 when `step` blocks until the robot's next state (the state stream paces the control
     * loop), 0 when it integrates at once (simulation).
     */
    uint8_t blocking_step;
} SeebelowRobotInfo;

/** Cartesian impedance of an `CommandMode::Impedance` command, along the base frame's axes. */
typedef struct SeebelowImpedance {
    /** Translational stiffness (N/m). */
    SeebelowVec3 stiffness_n_per_m;
    /** Rotational stiffness (N·m/rad). */
    SeebelowVec3 rotational_stiffness_nm_per_rad;
    /** Translational damping (N·s/m), used when `damping_ratio` is 0. */
    SeebelowVec3 damping_n_s_per_m;
    /** Rotational damping (N·m·s/rad), used when `damping_ratio` is 0. */
    SeebelowVec3 rotational_damping_nm_s_per_rad;
    /**
     * Damping ratio ζ: when > 0 the robot derives its damping as `2ζ·√(K·m)` with its own
     * apparent mass `m`, and the damping fields are ignored.
     */
    double damping_ratio;
} SeebelowImpedance;

/**
 * One reading of the force(/torque) sensor on the tool, with its orientation when the sensor
 * has an IMU.
 */
typedef struct SeebelowForceSample {
    /** Time of the reading (s). */
    double t;
    /**
     * Force (N): in the sensor frame from a sensor plugin; gravity compensated and in the
     * tool frame once it has passed the core sensing stage.
     */
    SeebelowVec3 force;
    /** Torque (N·m), in the same frame as `force` (0 for a tri-axial load cell). */
    SeebelowVec3 torque;
    /**
     * The sensor's orientation in the inertial (base) frame as roll, pitch, yaw (rad, ZYX
     * Euler), when `has_orientation` is 1 (an IMU on the sensor).
     */
    SeebelowVec3 rpy;
    /** The sensor's own sample counter (0 when it has none). */
    uint64_t sequence;
    /** Samples the sensor or its link lost since the previous reading (sequence gaps). */
    uint32_t lost;
    /** Sensor status bits: 0 healthy; anything else is a fault and the safety stage retracts. */
    uint32_t status;
    /** 1 when the reading is fresh and valid, 0 for a dropout. */
    uint8_t valid;
    /**
     * 1 when `rpy` holds an orientation (IMU present); 0 makes the core take the orientation
     * from the robot's pose and the `[calibration]` sensor-to-tool transform.
     */
    uint8_t has_orientation;
} SeebelowForceSample;

/** The surface grid's geometry: a uniform (u, v) lattice in the ROI's plane frame. */
typedef struct SeebelowGridInfo {
    /** Number of cells along the frame's x axis (u). */
    uint32_t nu;
    /** Number of cells along the frame's y axis (v). */
    uint32_t nv;
    /** Cell spacing along u (m). */
    double dx;
    /** Cell spacing along v (m). */
    double dy;
    /** The plane frame: cell (u, v) sits above `origin + (u·dx, v·dy, 0)` in this frame. */
    SeebelowPose frame;
} SeebelowGridInfo;

/** One grid cell: its surface point and unit outward normal. */
typedef struct SeebelowGridCell {
    /** Column (along the frame's x axis). */
    uint32_t u;
    /** Row (along the frame's y axis). */
    uint32_t v;
    /** Surface point in the base frame (m). */
    SeebelowVec3 point;
    /** Unit outward surface normal in the base frame. */
    SeebelowVec3 normal;
    /** 1 when the cell lies on the surface, 0 when masked out (outside the footprint). */
    uint8_t valid;
} SeebelowGridCell;

/** What one palpation found at a cell: the sampler's observation. */
typedef struct SeebelowObservation {
    /** Linear index of the palpated cell. */
    uint32_t cell;
    /** Stiffness estimate k = f_z / d_z (N/m). */
    double stiffness;
    /** 1 when the palpation classified the cell as tumor. */
    uint8_t hit;
    /** Tip position at first contact (m). */
    SeebelowVec3 contact;
    /** Tip position at maximum indentation (m). */
    SeebelowVec3 deepest;
    /** Largest force along the tool axis during indentation (N). */
    double max_force;
    /** Indentation depth since first contact, d_z (m). */
    double displacement;
    /** Duration of the palpation (s, on the experiment clock). */
    double duration;
} SeebelowObservation;

/** A sampler's current belief about one cell, for plots and the recorder. */
typedef struct SeebelowCellEstimate {
    /** Posterior mean of stiffness (N/m). */
    double mean;
    /** Posterior standard deviation of stiffness (N/m). */
    double std;
    /** Probability that the cell is tumor, in [0, 1]. */
    double p_tumor;
} SeebelowCellEstimate;

/** What the control loop hands the palpation strategy each tick. */
typedef struct SeebelowControlInput {
    /** Time (s). */
    double t;
    /** Control period (s). */
    double dt;
    /** Robot state. */
    SeebelowRobotState robot;
    /** Gravity-compensated load-cell reading (tool frame). */
    SeebelowForceSample force;
} SeebelowControlInput;

/**
 * The trial's safety limits (`[safety]`), handed to every plugin at creation so that it can
 * validate its own config against them. The runtime's safety stage enforces them regardless.
 */
typedef struct SeebelowSafetyLimits {
    /** Measured contact force above which the robot is retracted at once (N). */
    double hard_force_limit_n;
    /** Largest commanded force (N), the admissible force f_adm. */
    double max_command_force_n;
    /** Largest tip speed (m/s). */
    double max_speed_m_s;
} SeebelowSafetyLimits;

/** A borrowed UTF-8 string. */
typedef struct SeebelowAbiStr {
    /** First byte (may dangle when `len` is 0). */
    const uint8_t *ptr;
    /** Length in bytes. */
    size_t len;
} SeebelowAbiStr;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<Vec3>`.
 */
typedef struct SeebelowAbiSliceVec3 {
    /** First element (may dangle when `len` is 0). */
    const SeebelowVec3 *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceVec3;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<[u32; 3]>`.
 */
typedef struct SeebelowAbiSliceTriangle {
    /** First element (may dangle when `len` is 0). */
    const SeebelowTriangle *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceTriangle;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<GridCell>`.
 */
typedef struct SeebelowAbiSliceGridCell {
    /** First element (may dangle when `len` is 0). */
    const SeebelowGridCell *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceGridCell;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<Observation>`.
 */
typedef struct SeebelowAbiSliceObservation {
    /** First element (may dangle when `len` is 0). */
    const SeebelowObservation *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceObservation;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<CellEstimate>`.
 */
typedef struct SeebelowAbiSliceCellEstimate {
    /** First element (may dangle when `len` is 0). */
    const SeebelowCellEstimate *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceCellEstimate;

/** A `ModelValue` as it crosses: the name as a view into the plugin's buffers. */
typedef struct SeebelowAbiModelValue {
    /** Dotted name with the unit as a suffix (`gp.length_scale_m`). */
    SeebelowAbiStr name;
    /** The value (finite). */
    double value;
} SeebelowAbiModelValue;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<AbiModelValue>`.
 */
typedef struct SeebelowAbiSliceAbiModelValue {
    /** First element (may dangle when `len` is 0). */
    const SeebelowAbiModelValue *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceAbiModelValue;

/** A borrowed triangle mesh. */
typedef struct SeebelowAbiMesh {
    /** Vertex positions (m). */
    SeebelowAbiSliceVec3 vertices;
    /** Triangles as vertex indices. */
    SeebelowAbiSliceTriangle triangles;
} SeebelowAbiMesh;

/** A borrowed surface grid. */
typedef struct SeebelowAbiGrid {
    /** Lattice geometry. */
    SeebelowGridInfo info;
    /** `info.nu · info.nv` cells. */
    SeebelowAbiSliceGridCell cells;
} SeebelowAbiGrid;

/** A sampler's proposal: `exhausted = 1` means no cell is left. */
typedef struct SeebelowAbiProposal {
    /** 1 when no cell is left, else 0. */
    uint32_t exhausted;
    /** The proposed cell when `exhausted` is 0. */
    uint32_t cell;
} SeebelowAbiProposal;

/** A registration result: views into the plugin's buffers. */
typedef struct SeebelowAbiRegistration {
    /** The surface grid. */
    SeebelowAbiGrid grid;
    /** The whole surface mesh. */
    SeebelowAbiMesh surface_mesh;
    /** The mesh cropped to the ROI. */
    SeebelowAbiMesh roi_mesh;
} SeebelowAbiRegistration;

/** A `RobotCommand` as it crosses: the mode as a `CommandMode` code. */
typedef struct SeebelowAbiRobotCommand {
    /** `CommandMode` code. */
    uint32_t mode;
    /** Commanded tool wrench in the base frame (N, N·m). */
    SeebelowWrench wrench;
    /** Target pose. */
    SeebelowPose target;
    /** Stiffness and damping (impedance mode). */
    SeebelowImpedance impedance;
} SeebelowAbiRobotCommand;

/** A `StrategyStep` as it crosses: the status (and the command's mode) as codes. */
typedef struct SeebelowAbiStrategyStep {
    /** Command for the robot. */
    SeebelowAbiRobotCommand command;
    /** `StrategyStatus` code. */
    uint32_t status;
    /** 1 when `waypoint` is a new trajectory waypoint to record. */
    uint8_t emit_waypoint;
    /** Waypoint (tip position, m) when `emit_waypoint` is 1. */
    SeebelowVec3 waypoint;
} SeebelowAbiStrategyStep;

/** The last error raised on this thread by the library. */
typedef struct SeebelowErrorInfo {
    /** `ErrorKind` code. */
    uint32_t kind;
    /** Message. */
    SeebelowAbiStr message;
    /** Offending config key (dotted), or empty. */
    SeebelowAbiStr key;
} SeebelowErrorInfo;

/** Services the host offers a library; handed over once after loading. */
typedef struct SeebelowHostApi {
    /** The host's ABI version. */
    uint32_t abi_version;
    /** Emits a log line through the host's `tracing` (level from `level`). */
    void (*log)(uint32_t level, SeebelowAbiStr target, SeebelowAbiStr message);
} SeebelowHostApi;

/**
 * One value of a plugin's config table, flattened: what a plugin written in C reads instead
 * of the TOML text. Nested tables give dotted keys (`probe.force_threshold_n`), arrays one
 * entry per element (`cells.0`, `cells.1` …); empty arrays and tables give no entry.
 */
typedef struct SeebelowConfigEntry {
    /** The dotted key, relative to the plugin's table. */
    SeebelowAbiStr key;
    /** `config_type` code. */
    uint32_t kind;
    /** The value of a bool (0 or 1) or an int; else 0. */
    int64_t int_value;
    /** The value of a float, or of an int as a double; else 0. */
    double float_value;
    /** The value of a string; else empty. */
    SeebelowAbiStr string_value;
} SeebelowConfigEntry;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<ConfigEntry>`.
 */
typedef struct SeebelowAbiSliceConfigEntry {
    /** First element (may dangle when `len` is 0). */
    const SeebelowConfigEntry *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSliceConfigEntry;

/** What `create` receives besides the config text. */
typedef struct SeebelowCreateContext {
    /** Seed for this instance. */
    uint64_t seed;
    /** Trial number. */
    uint32_t trial;
    /** The trial's run directory. */
    SeebelowAbiStr run_dir;
    /**
     * The world instance of the same library for this trial, or null. The host passes a world
     * only to plugins of the library that created it.
     */
    void *world;
    /** The trial's safety limits. */
    SeebelowSafetyLimits safety;
    /** The config table as flat typed entries (ABI 4), owned by the host for the call. */
    SeebelowAbiSliceConfigEntry config;
} SeebelowCreateContext;

/** Creates an instance from TOML config text; writes the opaque instance to `out`. */
typedef SeebelowStatus (*SeebelowCreateFn)(SeebelowAbiStr config, const SeebelowCreateContext *ctx, void **out);

/** Destroys an instance created by the same descriptor's `create`. */
typedef void (*SeebelowDestroyFn)(void *instance);

/** One plugin in a library. */
typedef struct SeebelowPluginDescriptor {
    /** Name used in experiment files. */
    SeebelowAbiStr name;
    /** `Role` code. */
    uint32_t role;
    /** The plugin's version. */
    SeebelowAbiStr version;
    /** One-line description. */
    SeebelowAbiStr description;
    /** The default config, as TOML text (empty when `default_config_error` is not). */
    SeebelowAbiStr default_config;
    /**
     * Why the default config could not be built (`Config::default()` or its serialisation
     * failed or panicked), or empty.
     */
    SeebelowAbiStr default_config_error;
    /** Constructor. */
    SeebelowCreateFn create;
    /** Destructor. */
    SeebelowDestroyFn destroy;
    /** The role's function table (`*const SamplerVtable` for a sampler, …). */
    const void *vtable;
} SeebelowPluginDescriptor;

/**
 * A borrowed slice of plain data.
 * This one is `AbiSlice<PluginDescriptor>`.
 */
typedef struct SeebelowAbiSlicePluginDescriptor {
    /** First element (may dangle when `len` is 0). */
    const SeebelowPluginDescriptor *ptr;
    /** Number of elements. */
    size_t len;
} SeebelowAbiSlicePluginDescriptor;

/** A library's metadata and plugins. */
typedef struct SeebelowLibraryDescriptor {
    /** ABI version (equal to what `seebelow_abi_version` returned). */
    uint32_t abi_version;
    /** Version of the SDK the library was built with. */
    SeebelowAbiStr sdk_version;
    /** The library's crate name. */
    SeebelowAbiStr library_name;
    /** The plugins it exports. */
    SeebelowAbiSlicePluginDescriptor plugins;
    /** Receives the host's services; called once, before any `create`. */
    void (*set_host)(const SeebelowHostApi *host);
    /** The last error raised on the calling thread. */
    SeebelowErrorInfo (*last_error)(void);
} SeebelowLibraryDescriptor;

/** Signature of `seebelow_abi_version`. */
typedef uint32_t (*SeebelowAbiVersionFn)(void);

/** Signature of `seebelow_library`. */
typedef const SeebelowLibraryDescriptor *(*SeebelowLibraryFn)(void);

/** Functions of a world. */
typedef struct SeebelowWorldVtable {
    /** Writes the ground-truth mesh view to `out` and 1 or 0 to `has`. */
    SeebelowStatus (*ground_truth)(void *instance, SeebelowAbiMesh *out, uint8_t *has);
} SeebelowWorldVtable;

/** Functions of a scene source. */
typedef struct SeebelowSceneSourceVtable {
    /** Captures a cloud; writes a view of its points to `out`. */
    SeebelowStatus (*capture)(void *instance, SeebelowAbiSliceVec3 *out);
    /** Writes the `CloudFrame` code of the captured points to `out`. */
    SeebelowStatus (*frame)(void *instance, uint32_t *out);
} SeebelowSceneSourceVtable;

/** Functions of a force sensor. */
typedef struct SeebelowForceSensorVtable {
    /** Reads a sample at time `t` (s). */
    SeebelowStatus (*read)(void *instance, double t, SeebelowForceSample *out);
} SeebelowForceSensorVtable;

/** Functions of a robot. */
typedef struct SeebelowRobotVtable {
    /** Writes what the robot is and does. */
    SeebelowStatus (*info)(void *instance, SeebelowRobotInfo *out);
    /** Writes the current state. */
    SeebelowStatus (*state)(void *instance, SeebelowRobotState *out);
    /** Sets the command. */
    SeebelowStatus (*command)(void *instance, const SeebelowAbiRobotCommand *command);
    /** Advances by `dt` (s) and writes the new state. */
    SeebelowStatus (*step)(void *instance, double dt, SeebelowRobotState *out);
} SeebelowRobotVtable;

/** Functions of a registration plugin. */
typedef struct SeebelowRegistrationVtable {
    /**
     * Registers a cloud; writes views of the result to `out`.
     * (`register` in Rust: a C keyword.)
     */
    SeebelowStatus (*register_)(void *instance, SeebelowAbiSliceVec3 cloud, SeebelowAbiRegistration *out);
} SeebelowRegistrationVtable;

/** Functions of a sampler. */
typedef struct SeebelowSamplerVtable {
    /** Proposes the next cell. */
    SeebelowStatus (*propose)(void *instance, const SeebelowAbiGrid *grid, SeebelowAbiSliceObservation history, SeebelowAbiProposal *out);
    /** Takes an observation. */
    SeebelowStatus (*observe)(void *instance, const SeebelowObservation *observation);
    /** Writes a view of the per-cell estimate to `out`. */
    SeebelowStatus (*estimate)(void *instance, const SeebelowAbiGrid *grid, SeebelowAbiSliceCellEstimate *out);
    /**
     * Writes a view of the named numbers describing the model behind the last estimate to
     * `out` (empty for a sampler without a model); the names are views too.
     */
    SeebelowStatus (*model)(void *instance, SeebelowAbiSliceAbiModelValue *out);
} SeebelowSamplerVtable;

/** Functions of a palpation strategy. */
typedef struct SeebelowStrategyVtable {
    /** Writes the `ModeSet` of the command modes its steps use. */
    SeebelowStatus (*modes)(void *instance, SeebelowModeSet *out);
    /** Starts a palpation. */
    SeebelowStatus (*begin)(void *instance, const SeebelowGridCell *target, const SeebelowControlInput *input);
    /** One tick. */
    SeebelowStatus (*step)(void *instance, const SeebelowControlInput *input, SeebelowAbiStrategyStep *out);
    /** The finished palpation's outcome. */
    SeebelowStatus (*outcome)(void *instance, SeebelowObservation *out);
} SeebelowStrategyVtable;

/** Functions of a reconstructor. */
typedef struct SeebelowReconstructorVtable {
    /** Reconstructs; writes a view of the mesh to `out`. */
    SeebelowStatus (*reconstruct)(void *instance, SeebelowAbiSliceVec3 points, const SeebelowGridInfo *grid, SeebelowAbiMesh *out);
} SeebelowReconstructorVtable;

/* The two functions a plugin library defines and exports. */
uint32_t seebelow_abi_version(void);
const SeebelowLibraryDescriptor *seebelow_library(void);

#ifdef __cplusplus
}
#endif

#endif /* SEEBELOW_PLUGIN_H */
