//! What one period of the servo loop did.

use nalgebra::{Isometry3, Vector2};

use crate::kinematics::{BasePose, Command};
use crate::law::LawOutput;

/// How a step ended.
#[derive(Debug, Clone, PartialEq)]
pub enum StepStatus {
    /// Servoing on a camera measurement of this period: a command was sent.
    Servoing,
    /// No camera measurement this period (no new frame, a stale one, or the marker not found in
    /// it): servoing went on, for at most the coast time, on the Kalman filter's prediction from
    /// the measured joint and wheel rates; a command was sent.
    Coasting {
        /// Why there was no measurement.
        reason: String,
        /// Time of the last measurement (s, robot clock).
        since_secs: f64,
    },
    /// No camera measurement and no coasting (beyond the coast time, no filter, or its
    /// prediction too uncertain): the robot was stopped.
    MarkerLost {
        /// Why there was no measurement.
        reason: String,
        /// Since when (s, robot clock): the first period without a measurement.
        since_secs: f64,
    },
    /// A non-finite number appeared: the robot was stopped.
    NonFinite,
    /// The grasp pose is reached: the robot was stopped.
    Converged,
}

impl StepStatus {
    /// Whether a command other than a stop was sent.
    pub fn is_moving(&self) -> bool {
        matches!(self, Self::Servoing | Self::Coasting { .. })
    }
}

/// What one period did (for logs and plots).
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// How the step ended.
    pub status: StepStatus,
    /// The command sent (zero when stopped).
    pub command: Command,
    /// Camera-only gripper pose (Eq. 51), when the marker was measured this period.
    pub raw_gripper: Option<Isometry3<f64>>,
    /// Filtered gripper pose.
    pub estimated_gripper: Option<Isometry3<f64>>,
    /// Base pose from the frame chain (Eqs. 50, 54).
    pub base: Option<BasePose>,
    /// Detected points (px), when the marker was measured this period.
    pub points: Option<[Vector2<f64>; 4]>,
    /// The law's errors and twist.
    pub law: Option<LawOutput>,
    /// Smallest singular value of the global Jacobian.
    pub jacobian_sigma_min: f64,
    /// Age of the frame measured this period (s): 0 when it was exposed at the period's start.
    pub frame_age_secs: Option<f64>,
    /// Where the tracker looked for the marker, when a frame was searched this period.
    pub search: Option<crate::vision::Search>,
    /// The target counts as reached because the servoing stalled near it
    /// ([`StallCriterion`](super::StallCriterion)), not by the criterion itself.
    pub stalled: bool,
    /// Wall-clock time spent in each stage of this period.
    pub timing: StepTiming,
}

/// Wall-clock seconds one period spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTiming {
    /// Marker detection.
    pub detect_secs: f64,
    /// Planar pose.
    pub pose_secs: f64,
    /// Frame chain, Kalman filter, law, J⁺, saturation and the command.
    pub control_secs: f64,
}

impl std::ops::AddAssign for StepTiming {
    fn add_assign(&mut self, rhs: Self) {
        self.detect_secs += rhs.detect_secs;
        self.pose_secs += rhs.pose_secs;
        self.control_secs += rhs.control_secs;
    }
}
