//! Why and how a run stopped: the [`StopKind`] decided from the fault itself, and the [`Stop`]
//! as it was carried out.

use std::time::Instant;

use hvs_control::{DeviceKind, Error, FaultKind};
use serde::Serialize;

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopKind {
    /// The task finished (grasped and lifted, or gave up after the grasp).
    Finished,
    /// The scenario's `[servo] timeout` passed.
    Timeout,
    /// The run's duration passed (`--duration`, or the end of recorded frames).
    Duration,
    /// Ctrl-C, SIGTERM or SIGHUP.
    Interrupted,
    /// The controller reports a protective stop.
    ProtectiveStop,
    /// The controller reports an emergency stop.
    EmergencyStop,
    /// Another safety stop, the robot not running or the control program not running.
    ArmNotReady,
    /// The arm's state is stale (older than the driver's limit, or no echo of a command).
    StaleState,
    /// The connection to a device is gone.
    ConnectionLost,
    /// The newest camera frame is too old.
    StaleFrame,
    /// The base's odometry is stale, or none came (a stalled or dead base).
    StaleOdometry,
    /// A non-finite number in the state or the command.
    NonFinite,
    /// A command would bring a joint near its position limit.
    JointLimit,
    /// The loop panicked.
    Panic,
    /// The marker stayed unseen beyond the loop's timeout.
    MarkerLost,
    /// The grasp pose was reached, but the robot has no gripper to grasp with.
    NoGripper,
    /// Any other device error.
    DeviceError,
}

impl StopKind {
    /// Whether the run ended without a fault.
    pub fn is_clean(self) -> bool {
        matches!(self, Self::Finished | Self::Timeout | Self::Duration)
    }

    /// The kind of stop an error of the task's step calls for: from the device fault's device
    /// and kind, never from its text.
    pub fn of_error(e: &Error) -> Self {
        match e {
            Error::MarkerLost { .. } => Self::MarkerLost,
            Error::NonFinite { .. } => Self::NonFinite,
            Error::Device(f) => match (f.kind, f.device) {
                (FaultKind::Stale, DeviceKind::Arm) => Self::StaleState,
                (FaultKind::Stale, DeviceKind::Camera) => Self::StaleFrame,
                (FaultKind::Stale, DeviceKind::Base) => Self::StaleOdometry,
                (FaultKind::ConnectionLost, _) => Self::ConnectionLost,
                (FaultKind::ProtectiveStop, _) => Self::ProtectiveStop,
                (FaultKind::EmergencyStop, _) => Self::EmergencyStop,
                (FaultKind::NotReady, DeviceKind::Arm) => Self::ArmNotReady,
                (FaultKind::NonFinite, _) => Self::NonFinite,
                (FaultKind::JointLimit, _) => Self::JointLimit,
                (FaultKind::Missing, DeviceKind::Gripper) => Self::NoGripper,
                (FaultKind::Ended, _) => Self::Duration,
                _ => Self::DeviceError,
            },
            _ => Self::DeviceError,
        }
    }

    /// The snake-case name (as in `summary.json`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Finished => "finished",
            Self::Timeout => "timeout",
            Self::Duration => "duration",
            Self::Interrupted => "interrupted",
            Self::ProtectiveStop => "protective_stop",
            Self::EmergencyStop => "emergency_stop",
            Self::ArmNotReady => "arm_not_ready",
            Self::StaleState => "stale_state",
            Self::ConnectionLost => "connection_lost",
            Self::StaleFrame => "stale_frame",
            Self::StaleOdometry => "stale_odometry",
            Self::NonFinite => "non_finite",
            Self::JointLimit => "joint_limit",
            Self::Panic => "panic",
            Self::MarkerLost => "marker_lost",
            Self::NoGripper => "no_gripper",
            Self::DeviceError => "device_error",
        }
    }
}

/// Why a period ends the run: the kind and, for people, the reason.
#[derive(Debug, Clone, PartialEq)]
pub struct Halt {
    /// The kind.
    pub kind: StopKind,
    /// What happened.
    pub reason: String,
}

impl Halt {
    /// A halt of `kind` for `reason`.
    pub fn new(kind: StopKind, reason: impl Into<String>) -> Self {
        Self {
            kind,
            reason: reason.into(),
        }
    }
}

impl From<Error> for Halt {
    fn from(e: Error) -> Self {
        Self {
            kind: StopKind::of_error(&e),
            reason: e.to_string(),
        }
    }
}

/// How and when the run stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    /// The kind.
    pub kind: StopKind,
    /// What happened, for people.
    pub reason: String,
    /// When it was detected (s since the run began).
    #[serde(rename = "t_s")]
    pub t_secs: f64,
    /// From detection to the zero commands to arm and base being sent (ms).
    pub detect_to_zero_ms: f64,
    /// Whether the arm's stop went out (not when the connection is lost: the controller's
    /// watchdog then stops the arm; not in a dry run: nothing is sent).
    pub arm_stop_sent: bool,
    /// Whether the base's zero command was accepted.
    pub base_zeroed: bool,
    /// When the zero commands went out.
    #[serde(skip)]
    pub zeroed_at: Option<Instant>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use hvs_control::DeviceFault;

    #[test]
    fn the_stop_comes_from_the_faults_device_and_kind_not_its_text() {
        let fault = |device, kind| {
            Error::from(DeviceFault::new(
                device,
                kind,
                "driver",
                "marker not seen (a misleading text)",
            ))
        };
        for (device, kind, stop) in [
            (DeviceKind::Arm, FaultKind::Stale, StopKind::StaleState),
            (DeviceKind::Camera, FaultKind::Stale, StopKind::StaleFrame),
            (DeviceKind::Base, FaultKind::Stale, StopKind::StaleOdometry),
            (
                DeviceKind::Base,
                FaultKind::ConnectionLost,
                StopKind::ConnectionLost,
            ),
            (
                DeviceKind::Arm,
                FaultKind::ProtectiveStop,
                StopKind::ProtectiveStop,
            ),
            (DeviceKind::Arm, FaultKind::NotReady, StopKind::ArmNotReady),
            (
                DeviceKind::Gripper,
                FaultKind::NotReady,
                StopKind::DeviceError,
            ),
            (DeviceKind::Gripper, FaultKind::Missing, StopKind::NoGripper),
            (DeviceKind::Camera, FaultKind::Ended, StopKind::Duration),
            (
                DeviceKind::Camera,
                FaultKind::Protocol,
                StopKind::DeviceError,
            ),
        ] {
            assert_eq!(
                StopKind::of_error(&fault(device, kind)),
                stop,
                "{device:?} {kind:?}"
            );
        }
        let lost = Error::MarkerLost {
            reason: "too small".into(),
            secs: 2.1,
        };
        assert_eq!(Halt::from(lost).kind, StopKind::MarkerLost);
        assert!(StopKind::Duration.is_clean() && !StopKind::NoGripper.is_clean());
    }
}
