//! The UR controller's mode numbers, decoded: `robot_mode`, `safety_mode` and `runtime_state`
//! as RTDE reports them (numbering of UR's RTDE guide and client library, CB3 3.x and e-Series 5.x).

/// `robot_mode` (RTDE `INT32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RobotMode {
    /// -1: no controller.
    NoController,
    /// 0: the robot arm is disconnected.
    Disconnected,
    /// 1: safety configuration to confirm.
    ConfirmSafety,
    /// 2: booting.
    Booting,
    /// 3: power off.
    PowerOff,
    /// 4: power on.
    PowerOn,
    /// 5: powered, brakes engaged.
    Idle,
    /// 6: brakes released by hand (backdrive).
    Backdrive,
    /// 7: running: the only mode in which the arm follows commands.
    Running,
    /// 8: updating joint firmware.
    UpdatingFirmware,
    /// 9: waiting for the power button (newer e-Series).
    WaitingPowerButton,
    /// A number this table does not know.
    Unknown(i32),
}

impl RobotMode {
    /// Decodes the RTDE number.
    pub fn from_i32(code: i32) -> Self {
        match code {
            -1 => Self::NoController,
            0 => Self::Disconnected,
            1 => Self::ConfirmSafety,
            2 => Self::Booting,
            3 => Self::PowerOff,
            4 => Self::PowerOn,
            5 => Self::Idle,
            6 => Self::Backdrive,
            7 => Self::Running,
            8 => Self::UpdatingFirmware,
            9 => Self::WaitingPowerButton,
            other => Self::Unknown(other),
        }
    }

    /// The RTDE number.
    pub fn code(self) -> i32 {
        match self {
            Self::NoController => -1,
            Self::Disconnected => 0,
            Self::ConfirmSafety => 1,
            Self::Booting => 2,
            Self::PowerOff => 3,
            Self::PowerOn => 4,
            Self::Idle => 5,
            Self::Backdrive => 6,
            Self::Running => 7,
            Self::UpdatingFirmware => 8,
            Self::WaitingPowerButton => 9,
            Self::Unknown(code) => code,
        }
    }

    /// The Dashboard server's name (`robotmode` answers `Robotmode: POWER_OFF`).
    pub fn name(self) -> &'static str {
        match self {
            Self::NoController => "NO_CONTROLLER",
            Self::Disconnected => "DISCONNECTED",
            Self::ConfirmSafety => "CONFIRM_SAFETY",
            Self::Booting => "BOOTING",
            Self::PowerOff => "POWER_OFF",
            Self::PowerOn => "POWER_ON",
            Self::Idle => "IDLE",
            Self::Backdrive => "BACKDRIVE",
            Self::Running => "RUNNING",
            Self::UpdatingFirmware => "UPDATING_FIRMWARE",
            Self::WaitingPowerButton => "WAITING_POWER_BUTTON",
            Self::Unknown(_) => "UNKNOWN",
        }
    }

    /// The mode of a Dashboard name.
    pub fn from_name(name: &str) -> Option<Self> {
        (-1..=9).map(Self::from_i32).find(|m| m.name() == name)
    }
}

/// `safety_mode` (RTDE `INT32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SafetyMode {
    /// 1: normal.
    Normal,
    /// 2: reduced (slower limits, the arm still moves).
    Reduced,
    /// 3: protective stop (a collision, a limit): unlock on the pendant or dashboard.
    ProtectiveStop,
    /// 4: recovery (outside a limit; only moves back inside are allowed).
    Recovery,
    /// 5: safeguard stop (a safeguard input opened).
    SafeguardStop,
    /// 6: emergency stop from a system input.
    SystemEmergencyStop,
    /// 7: emergency stop from the robot's button (the pendant's).
    RobotEmergencyStop,
    /// 8: a safety violation.
    Violation,
    /// 9: a safety fault.
    Fault,
    /// 10: validating joint ids.
    ValidateJointId,
    /// 11: undefined.
    UndefinedSafetyMode,
    /// 12: safeguard stop in automatic mode.
    AutomaticModeSafeguardStop,
    /// 13: three-position enabling device released.
    SystemThreePositionEnablingStop,
    /// A number this table does not know.
    Unknown(i32),
}

impl SafetyMode {
    /// Decodes the RTDE number.
    pub fn from_i32(code: i32) -> Self {
        match code {
            1 => Self::Normal,
            2 => Self::Reduced,
            3 => Self::ProtectiveStop,
            4 => Self::Recovery,
            5 => Self::SafeguardStop,
            6 => Self::SystemEmergencyStop,
            7 => Self::RobotEmergencyStop,
            8 => Self::Violation,
            9 => Self::Fault,
            10 => Self::ValidateJointId,
            11 => Self::UndefinedSafetyMode,
            12 => Self::AutomaticModeSafeguardStop,
            13 => Self::SystemThreePositionEnablingStop,
            other => Self::Unknown(other),
        }
    }

    /// The RTDE number.
    pub fn code(self) -> i32 {
        match self {
            Self::Normal => 1,
            Self::Reduced => 2,
            Self::ProtectiveStop => 3,
            Self::Recovery => 4,
            Self::SafeguardStop => 5,
            Self::SystemEmergencyStop => 6,
            Self::RobotEmergencyStop => 7,
            Self::Violation => 8,
            Self::Fault => 9,
            Self::ValidateJointId => 10,
            Self::UndefinedSafetyMode => 11,
            Self::AutomaticModeSafeguardStop => 12,
            Self::SystemThreePositionEnablingStop => 13,
            Self::Unknown(code) => code,
        }
    }

    /// The Dashboard server's name (`safetystatus` answers `Safetystatus: PROTECTIVE_STOP`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Normal => "NORMAL",
            Self::Reduced => "REDUCED",
            Self::ProtectiveStop => "PROTECTIVE_STOP",
            Self::Recovery => "RECOVERY",
            Self::SafeguardStop => "SAFEGUARD_STOP",
            Self::SystemEmergencyStop => "SYSTEM_EMERGENCY_STOP",
            Self::RobotEmergencyStop => "ROBOT_EMERGENCY_STOP",
            Self::Violation => "VIOLATION",
            Self::Fault => "FAULT",
            Self::ValidateJointId => "VALIDATE_JOINT_ID",
            Self::UndefinedSafetyMode => "UNDEFINED_SAFETY_MODE",
            Self::AutomaticModeSafeguardStop => "AUTOMATIC_MODE_SAFEGUARD_STOP",
            Self::SystemThreePositionEnablingStop => "SYSTEM_THREE_POSITION_ENABLING_STOP",
            Self::Unknown(_) => "UNKNOWN",
        }
    }

    /// The mode of a Dashboard name.
    pub fn from_name(name: &str) -> Option<Self> {
        (1..=13).map(Self::from_i32).find(|m| m.name() == name)
    }

    /// Normal or reduced: the arm may move.
    pub fn allows_motion(self) -> bool {
        matches!(self, Self::Normal | Self::Reduced)
    }

    /// One of the two emergency stops.
    pub fn is_emergency_stop(self) -> bool {
        matches!(self, Self::SystemEmergencyStop | Self::RobotEmergencyStop)
    }
}

/// `runtime_state`: the program's state (RTDE `UINT32`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RuntimeState {
    /// 0: stopping.
    Stopping,
    /// 1: stopped (no program runs).
    Stopped,
    /// 2: playing (a program runs).
    Playing,
    /// 3: pausing.
    Pausing,
    /// 4: paused.
    Paused,
    /// 5: resuming.
    Resuming,
    /// A number this table does not know.
    Unknown(u32),
}

impl RuntimeState {
    /// Decodes the RTDE number.
    pub fn from_u32(code: u32) -> Self {
        match code {
            0 => Self::Stopping,
            1 => Self::Stopped,
            2 => Self::Playing,
            3 => Self::Pausing,
            4 => Self::Paused,
            5 => Self::Resuming,
            other => Self::Unknown(other),
        }
    }

    /// The RTDE number.
    pub fn code(self) -> u32 {
        match self {
            Self::Stopping => 0,
            Self::Stopped => 1,
            Self::Playing => 2,
            Self::Pausing => 3,
            Self::Paused => 4,
            Self::Resuming => 5,
            Self::Unknown(code) => code,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for code in -2..15 {
            assert_eq!(RobotMode::from_i32(code).code(), code);
            assert_eq!(SafetyMode::from_i32(code).code(), code);
        }
        for code in 0..8 {
            assert_eq!(RuntimeState::from_u32(code).code(), code);
        }
        assert_eq!(RobotMode::from_i32(7), RobotMode::Running);
        assert_eq!(SafetyMode::from_i32(3), SafetyMode::ProtectiveStop);
        assert!(SafetyMode::from_i32(7).is_emergency_stop());
        assert!(SafetyMode::from_i32(2).allows_motion());
        assert!(!SafetyMode::from_i32(5).allows_motion());
        assert_eq!(RuntimeState::from_u32(2), RuntimeState::Playing);
    }
}
