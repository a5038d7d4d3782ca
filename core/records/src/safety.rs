//! What the safety stage records when it steps in (`safety.jsonl`).

use serde::Serialize;

/// Why the safety stage stepped in.
#[derive(Clone, Debug, PartialEq, Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(tag = "cause", rename_all = "kebab-case")]
pub enum Cause {
    /// The robot reported a fault.
    RobotFault {
        /// Fault bits.
        code: u32,
    },
    /// Measured force above the hard limit.
    ForceLimit {
        /// Measured force (N).
        force_n: f64,
    },
    /// The tip left the workspace.
    Workspace {
        /// Tip position (m).
        position: [f64; 3],
    },
    /// The force sensor gave no valid sample for too long.
    SensorDropout {
        /// Length of the dropout (s).
        seconds: f64,
    },
    /// The force sensor reported a fault (non-zero status bits).
    SensorFault {
        /// The sensor's status bits.
        status: u32,
    },
    /// Hover mode: the tip came within `hover_height_m` of the registered surface; the
    /// palpation ends here, where it would have gone on to touch.
    Hover {
        /// Tip position (m).
        position: [f64; 3],
        /// Height of the tip above the registered surface (m).
        height_m: f64,
        /// Speed of the tip toward the surface (m/s).
        approach_speed_m_s: f64,
    },
    /// The robot's own estimate of the external force on the tool (a joint-torque estimate,
    /// independent of the force sensor) passed the hard limit.
    ArmForceLimit {
        /// Its norm (N).
        force_n: f64,
    },
    /// The dry run touched something: a measured force over the dry run's contact threshold
    /// in hover mode, above the registered surface (the registration or the calibration is
    /// off); the run stops.
    DryRunContact {
        /// Tip position (m).
        position: [f64; 3],
        /// The measured force (N).
        force_n: f64,
        /// Height of the tip above the registered surface then (m; `null` without a surface).
        height_m: Option<f64>,
    },
    /// The strategy produced a non-finite command.
    NonFiniteCommand,
    /// The strategy commanded an orientation that is not a rotation (a quaternion whose norm
    /// is not 1, e.g. all zeros).
    NonUnitOrientation {
        /// The quaternion's norm.
        norm: f64,
    },
    /// The strategy took longer than its tick budget to answer.
    Watchdog {
        /// Wall time the strategy's tick took (s).
        elapsed_s: f64,
    },
    /// The run was interrupted a second time (SIGINT/SIGTERM): the palpation is aborted.
    Interrupted,
    /// The strategy failed (returned an error or panicked) during a tick.
    StrategyFailed {
        /// The error.
        message: String,
    },
    /// The commanded force was clamped to f_adm.
    ForceClamped {
        /// Commanded force before clamping (N).
        commanded_n: f64,
    },
    /// A wrench command was limited because the tip was over the speed limit.
    SpeedLimited {
        /// Measured tip speed (m/s).
        speed_m_s: f64,
        /// The limit that applied (m/s).
        limit_m_s: f64,
    },
    /// A pose target was pulled into the workspace or within the speed limit.
    TargetLimited,
    /// A retract finished (recorded after every retract the runtime commands).
    Retracted {
        /// Tip position when the retract started (m).
        from: [f64; 3],
        /// Tip position when it ended (m).
        to: [f64; 3],
        /// Distance backed off along the tool axis (m).
        distance_m: f64,
        /// Largest measured force during the retract (N).
        max_force_n: f64,
    },
}

impl Cause {
    /// True when the cause forces a retract.
    pub fn retracts(&self) -> bool {
        matches!(
            self,
            Cause::RobotFault { .. }
                | Cause::ForceLimit { .. }
                | Cause::ArmForceLimit { .. }
                | Cause::Workspace { .. }
                | Cause::SensorDropout { .. }
                | Cause::SensorFault { .. }
                | Cause::Hover { .. }
                | Cause::DryRunContact { .. }
                | Cause::NonFiniteCommand
                | Cause::NonUnitOrientation { .. }
                | Cause::Interrupted
                | Cause::Watchdog { .. }
                | Cause::StrategyFailed { .. }
        )
    }
}
