//! Config tables of the simulator's plugins, with their documented SI defaults.
//!
//! See `docs/simulator.md` for what every key means and where the defaults come from.

use serde::{Deserialize, Serialize};

/// `[world]`: the phantom (tissue layers, surface shape, tumors) and the probe tip.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Radius of the spherical palpation tip (m); the paper's tip is 5 mm across.
    pub tip_radius: f64,
    /// Pose of the phantom frame in the robot base frame.
    pub pose: PhantomPose,
    /// Footprint of the phantom along its frame's x and y (m).
    pub size: [f64; 2],
    /// Spacing of the precomputed rigid-depth grid (m).
    pub grid_resolution: f64,
    /// Shape of the top (skin) surface.
    pub surface: SurfaceConfig,
    /// Layer thicknesses (m).
    pub layers: LayerConfig,
    /// Tissue mechanics.
    pub tissue: TissueConfig,
    /// Rigid tumors sitting on the muscle layer.
    pub tumors: Vec<TumorConfig>,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            tip_radius: 0.0025,
            pose: PhantomPose::default(),
            size: [0.20, 0.15],
            grid_resolution: 0.25e-3,
            surface: SurfaceConfig::default(),
            layers: LayerConfig::default(),
            tissue: TissueConfig::default(),
            tumors: vec![TumorConfig::default()],
        }
    }
}

/// Where the phantom sits: its frame's origin (the top surface's centre) and yaw about base z.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhantomPose {
    /// Origin of the phantom frame in the base frame (m).
    pub position: [f64; 3],
    /// Rotation of the phantom frame about base z (rad).
    pub yaw: f64,
}

impl Default for PhantomPose {
    fn default() -> Self {
        Self {
            position: [0.5, 0.0, 0.0],
            yaw: 0.0,
        }
    }
}

/// The top surface's shape family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SurfaceKind {
    /// A plane at z = 0 of the phantom frame.
    Flat,
    /// A cylinder section with its axis along the phantom's x, apex at the origin.
    Cylinder,
    /// The plane plus a sum of Gaussian bumps.
    Bumps,
}

/// `[world.surface]`: the top surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SurfaceConfig {
    /// Shape family.
    pub kind: SurfaceKind,
    /// Cylinder radius (m), for `kind = "cylinder"`.
    pub radius: f64,
    /// Bumps, for `kind = "bumps"`.
    pub bumps: Vec<BumpConfig>,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        Self {
            kind: SurfaceKind::Cylinder,
            radius: 0.3,
            bumps: vec![
                BumpConfig {
                    center: [-0.05, 0.03],
                    amplitude: 0.004,
                    width: 0.03,
                },
                BumpConfig {
                    center: [0.04, -0.04],
                    amplitude: -0.003,
                    width: 0.025,
                },
            ],
        }
    }
}

/// One Gaussian bump `A·exp(−|p − c|²/(2w²))` of the top surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BumpConfig {
    /// Centre in the phantom frame (m).
    pub center: [f64; 2],
    /// Height, negative for a dip (m).
    pub amplitude: f64,
    /// Standard width (m).
    pub width: f64,
}

impl Default for BumpConfig {
    fn default() -> Self {
        Self {
            center: [0.0, 0.0],
            amplitude: 0.003,
            width: 0.03,
        }
    }
}

/// `[world.layers]`: thicknesses, top down (m).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LayerConfig {
    /// Skin (dermal layer) thickness (m).
    pub skin: f64,
    /// Fat (adipose layer) thickness (m).
    pub fat: f64,
    /// Muscle (myofascial layer) thickness (m).
    pub muscle: f64,
    /// Rigid base plate under the muscle (m); only the camera sees it.
    pub base: f64,
}

impl Default for LayerConfig {
    fn default() -> Self {
        Self {
            skin: 0.004,
            fat: 0.015,
            muscle: 0.010,
            base: 0.010,
        }
    }
}

/// `[world.tissue]`: the contact model's parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TissueConfig {
    /// Young's modulus of the skin (Pa).
    pub skin_modulus: f64,
    /// Young's modulus of the fat (Pa).
    pub fat_modulus: f64,
    /// Young's modulus of the muscle (Pa).
    pub muscle_modulus: f64,
    /// Radius of the tissue column that carries the tip's load (m).
    pub column_radius: f64,
    /// Strain at which a layer is fully densified (force diverges), in (0, 1).
    pub strain_limit: f64,
    /// Viscous damping along the surface normal, once 1 mm deep (N·s/m).
    pub damping: f64,
    /// Standard deviation of the kernel that spreads a tumor's influence laterally (m).
    pub footprint_sigma: f64,
    /// Force beyond which the column (or the continuum law) continues linearly instead of
    /// diverging (N).
    pub force_cap: f64,
    /// Which tissue law: the densifying column (default), the layered Hertz continuum, or a
    /// finite-element force–indentation table.
    pub model: TissueModel,
    /// Continuum and fem-table: exponent β of the Demiray/Fung strain stiffening
    /// `exp(β·(λ² + 2/λ − 3))` (continuum only; ≥ 0).
    pub stiffening: f64,
    /// Continuum and fem-table: Prony fractions gᵢ of the quasi-linear viscoelastic relaxation
    /// (each ≥ 0, sum < 1; the long-term fraction is 1 − Σgᵢ).
    pub relax_fractions: Vec<f64>,
    /// Continuum and fem-table: Prony time constants τᵢ (s, > 0), one per fraction.
    pub relax_times_s: Vec<f64>,
    /// Continuum and fem-table: Coulomb friction coefficient μ between tip and skin (≥ 0).
    pub friction: f64,
    /// Continuum and fem-table: regularisation speed v₀ of the friction law (m/s, > 0).
    pub friction_speed_m_s: f64,
    /// Continuum and fem-table: spacing of the precomputed effective-thickness field (m).
    pub field_resolution: f64,
    /// Continuum and fem-table: power p of the stress-bulb mean `h_eff = ⟨ℓ⁻ᵖ⟩^(−1/p)` that
    /// sets how far laterally a rigid body is felt (1–6; 1 the harmonic mean; the default 3 is
    /// a thin bonded incompressible layer's h⁻³, checked against FEM, docs/fem-inclusion.md).
    pub bulb_power: f64,
    /// Fem-table: path of the force–indentation table (CSV); empty takes the table shipped
    /// with the simulator (`plugins/sim/data/fem_indentation.csv`, embedded at compile time).
    pub table: String,
}

/// `[world.tissue] model`: the tissue law under the tip.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TissueModel {
    /// Layers in series, each a densifying spring, over a vertical column (the original law).
    #[default]
    Column,
    /// Hertz contact on a bonded layer of effective thickness, layered modulus, strain
    /// stiffening, quasi-linear viscoelasticity and friction.
    Continuum,
    /// As `continuum`, with the elastic normal force interpolated from a finite-element table.
    FemTable,
}

impl Default for TissueConfig {
    fn default() -> Self {
        Self {
            skin_modulus: 40e3,
            fat_modulus: 15e3,
            muscle_modulus: 80e3,
            column_radius: 0.005,
            strain_limit: 0.9,
            damping: 5.0,
            footprint_sigma: 0.0025,
            force_cap: 500.0,
            model: TissueModel::Column,
            stiffening: 0.45,
            relax_fractions: vec![0.2, 0.1],
            relax_times_s: vec![0.5, 5.0],
            friction: 0.3,
            friction_speed_m_s: 1e-3,
            field_resolution: 0.75e-3,
            bulb_power: crate::continuum::DEFAULT_BULB_POWER,
            table: String::new(),
        }
    }
}

/// A tumor's shape family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TumorShape {
    /// A hemisphere of `radius`.
    Hemisphere,
    /// A half-ellipsoid with `semi_axes` (x, y, height).
    Ellipsoid,
    /// A crescent in plan view (disk of `radius` minus a disk of `cut_radius` at
    /// `cut_offset` along x), flat top at `height`, edges rounded with `fillet`.
    Crescent,
    /// A closed triangle mesh from a PLY or STL file (`path`, scaled by `scale`).
    Mesh,
    /// A smooth star-shaped blob: plan outline `r(θ) = radius·(1 + Σₖ lobesₖ cos(kθ +
    /// lobe_phasesₖ))`, k = 2, 3, 4, under a dome `h = height·√(1 − (ρ/r(θ))²)`.
    Blob,
}

/// `[[world.tumors]]`: one rigid tumor on the muscle layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TumorConfig {
    /// Shape family.
    pub shape: TumorShape,
    /// Centre (x, y) in the phantom frame (m); the tumor's base sits on the muscle top there.
    pub position: [f64; 2],
    /// Rotation about the vertical (rad).
    pub yaw: f64,
    /// Radius of a hemisphere, outer radius of a crescent, or mean plan radius r₀ of a blob (m).
    pub radius: f64,
    /// Ellipsoid semi-axes along x, y and up (m).
    pub semi_axes: [f64; 3],
    /// Crescent or blob height (m).
    pub height: f64,
    /// Crescent edge fillet radius (m).
    pub fillet: f64,
    /// Radius of the disk cut out of a crescent (m).
    pub cut_radius: f64,
    /// Offset of the cut disk's centre along the tumor's x (m).
    pub cut_offset: f64,
    /// Mesh file (PLY or STL), relative to the working directory.
    pub path: String,
    /// Factor from mesh file units to metres (0.001 for a file in mm).
    pub scale: f64,
    /// Blob outline amplitudes a₂, a₃, a₄ (relative to `radius`; Σ|aₖ| ≤ 0.5).
    pub lobes: [f64; 3],
    /// Blob outline phases φ₂, φ₃, φ₄ (rad).
    pub lobe_phases: [f64; 3],
}

impl Default for TumorConfig {
    fn default() -> Self {
        Self {
            shape: TumorShape::Hemisphere,
            position: [0.0, 0.0],
            yaw: 0.0,
            radius: 0.010,
            semi_axes: [0.012, 0.008, 0.008],
            height: 0.007,
            fillet: 0.002,
            cut_radius: 0.008,
            cut_offset: 0.008,
            path: String::new(),
            scale: 1.0,
            lobes: [0.15, 0.1, 0.05],
            lobe_phases: [0.0, 0.0, 0.0],
        }
    }
}

/// `[robot]`: the simulated Cartesian arm.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// Effective Cartesian mass of the end effector (kg).
    pub mass: f64,
    /// Viscous damping of the arm, in every mode (N·s/m).
    pub damping: f64,
    /// Stiffness of the internal Cartesian PD used by `Pose` and `Hold` (N/m).
    pub kp: f64,
    /// Damping of the internal Cartesian PD (N·s/m).
    pub kd: f64,
    /// Orientation rate limit (rad/s).
    pub max_angular_speed: f64,
    /// Initial tip-centre position in the base frame (m).
    pub initial_position: [f64; 3],
    /// Initial tool orientation as roll, pitch, yaw (rad, ZYX); `[π, 0, 0]` points the probe down.
    pub initial_rpy: [f64; 3],
    /// Lower corner of the workspace box (m).
    pub workspace_min: [f64; 3],
    /// Upper corner of the workspace box (m).
    pub workspace_max: [f64; 3],
    /// Contact-force magnitude that trips the force-limit fault (N).
    pub force_limit: f64,
    /// Standard deviation of the external-force estimate's noise, per axis (N).
    pub wrench_noise: f64,
    /// Standard deviation of the external-torque estimate's noise, per axis (N·m).
    pub torque_noise: f64,
    /// Largest number of integration sub-steps per `step` call.
    pub max_substeps: u32,
    /// Rate of the arm's own impedance controller (Hz), which holds its force between updates,
    /// as a Franka's 1 kHz loop does.
    pub controller_hz: f64,
    /// The tip centre in the reported end-effector frame (m): 0 reports the tip itself; a real
    /// arm reports its flange, and `[calibration] tip_offset_m` must then say the same.
    pub flange_offset_m: [f64; 3],
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            mass: 2.0,
            damping: 10.0,
            kp: 2000.0,
            kd: 120.0,
            max_angular_speed: 1.0,
            initial_position: [0.5, 0.0, 0.05],
            initial_rpy: [std::f64::consts::PI, 0.0, 0.0],
            workspace_min: [0.2, -0.4, -0.1],
            workspace_max: [0.8, 0.4, 0.6],
            force_limit: 30.0,
            wrench_noise: 0.2,
            torque_noise: 0.01,
            max_substeps: 64,
            controller_hz: 1000.0,
            flange_offset_m: [0.0; 3],
        }
    }
}

/// `[force_sensor]`: the tri-axial load cell and the IMU on the tool.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoadCellConfig {
    /// Sampling rate (Hz); readings between samples hold the last one.
    pub rate: f64,
    /// Standard deviation of the force noise, per axis (N).
    pub noise: f64,
    /// Constant bias in the tool frame (N).
    pub bias: [f64; 3],
    /// The z-axis "voltage offset", added to the tool-frame z reading (N).
    pub z_offset: f64,
    /// Mass of the palpation tip hanging on the cell (kg).
    pub tip_mass: f64,
    /// Gravitational acceleration (m/s²).
    pub gravity: f64,
    /// Standard deviation of the IMU's roll, pitch, yaw noise (rad).
    pub imu_noise: [f64; 3],
    /// Probability that a fresh sample is a dropout (`valid = 0`).
    pub dropout: f64,
    /// Report the IMU's orientation; `false` is a sensor without an IMU (an ATI Net F/T), whose
    /// orientation the core takes from the robot's pose.
    pub imu: bool,
    /// Random-walk drift of the bias, per axis (N/√s); 0 keeps the bias constant.
    pub drift_n_per_sqrt_s: f64,
}

impl Default for LoadCellConfig {
    fn default() -> Self {
        Self {
            rate: 1000.0,
            noise: 0.01,
            bias: [0.03, -0.02, 0.0],
            z_offset: 0.8,
            tip_mass: 0.05,
            gravity: 9.80665,
            imu_noise: [0.003, 0.003, 0.01],
            dropout: 0.001,
            imu: true,
            drift_n_per_sqrt_s: 0.0,
        }
    }
}

/// `[scene]`: the depth camera above the phantom.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Focal length along image x (pixels).
    pub fx: f64,
    /// Focal length along image y (pixels).
    pub fy: f64,
    /// Principal point x (pixels).
    pub cx: f64,
    /// Principal point y (pixels).
    pub cy: f64,
    /// Optical centre in the base frame (m).
    pub position: [f64; 3],
    /// Point the optical axis goes through, base frame (m).
    pub look_at: [f64; 3],
    /// Base-frame direction that appears as "up" (−y) in the image.
    pub up: [f64; 3],
    /// Use every `stride`-th pixel along both image axes.
    pub stride: u32,
    /// Depth noise coefficient c in σ_z = c·z² (1/m).
    pub depth_noise: f64,
    /// Nearest valid depth (m).
    pub min_depth: f64,
    /// Farthest valid depth (m).
    pub max_depth: f64,
    /// Probability that a pixel has no depth.
    pub dropout: f64,
    /// Probability that a pixel's depth is an outlier.
    pub outlier: f64,
    /// Half-range of an outlier's depth error (m).
    pub outlier_range: f64,
    /// Extent of the table around the phantom, along the phantom's x and y (m).
    pub table_size: [f64; 2],
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 848,
            height: 480,
            fx: 665.0,
            fy: 660.0,
            cx: 424.0,
            cy: 240.0,
            position: [0.5, 0.0, 0.5],
            look_at: [0.5, 0.0, 0.0],
            up: [1.0, 0.0, 0.0],
            stride: 2,
            depth_noise: 0.0022,
            min_depth: 0.3,
            max_depth: 3.0,
            dropout: 0.02,
            outlier: 0.001,
            outlier_range: 0.05,
            table_size: [1.0, 1.0],
        }
    }
}
