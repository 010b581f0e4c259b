//! The error type of hvs-control.

/// Everything that can go wrong in hvs-control: bad robot descriptions, bad arguments and
/// numbers that cannot be used. Panics are kept for bugs; user input always ends up here.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A URDF document could not be parsed.
    #[error("cannot parse URDF {source_name}: {message}")]
    UrdfParse {
        /// Where the text came from (a path, or `<embedded>/...`).
        source_name: String,
        /// What the parser said.
        message: String,
    },
    /// A link name was not found in the robot description.
    #[error("link `{link}` is not in robot `{robot}` (its links: {})", available.join(", "))]
    LinkNotFound {
        /// The missing link.
        link: String,
        /// The robot's name.
        robot: String,
        /// The links it has.
        available: Vec<String>,
    },
    /// The tip link does not hang below the root link.
    #[error("link `{tip}` is not below link `{root}` in robot `{robot}`")]
    NotAChain {
        /// Root link asked for.
        root: String,
        /// Tip link asked for.
        tip: String,
        /// The robot's name.
        robot: String,
    },
    /// A joint on the chain is of a kind the kinematics cannot handle.
    #[error(
        "joint `{joint}` is {kind}: only revolute, continuous, prismatic and fixed joints are supported on a chain"
    )]
    UnsupportedJoint {
        /// The joint's name.
        joint: String,
        /// Its URDF type.
        kind: String,
    },
    /// A path that must be rigid (the arm mount, the hand-eye transform) has a movable joint.
    #[error("joint `{joint}` between `{from}` and `{to}` is movable, but that path must be rigid")]
    MovableJointOnRigidPath {
        /// The movable joint.
        joint: String,
        /// Start of the path.
        from: String,
        /// End of the path.
        to: String,
    },
    /// A joint axis is zero or not finite.
    #[error("joint `{joint}` has an invalid axis {axis:?}")]
    InvalidAxis {
        /// The joint's name.
        joint: String,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A vector had the wrong number of entries.
    #[error("{what}: expected {expected} values, got {actual}")]
    LengthMismatch {
        /// What the vector is.
        what: &'static str,
        /// Entries expected.
        expected: usize,
        /// Entries given.
        actual: usize,
    },
    /// A parameter is out of its valid range.
    #[error("invalid {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A device reported a fault: which device, what kind (connection lost, stale data, a
    /// protective or emergency stop, a refused command, ...) and the driver's words. The stop
    /// a run makes is decided from the kind, never from the text.
    #[error("{0}")]
    Device(DeviceFault),
    /// A marker description file is invalid.
    #[error("marker file {source_name}: {message}")]
    MarkerFile {
        /// The file (or `<embedded>/...`).
        source_name: String,
        /// What is wrong, with line and key where known.
        message: String,
    },
    /// The planar pose could not be solved.
    #[error("planar pose failed: {reason}")]
    PoseFailed {
        /// Why.
        reason: String,
    },
    /// The servo loop lost the marker for longer than it may.
    #[error("marker not seen for {secs:.1} s (last reason: {reason})")]
    MarkerLost {
        /// Why the detector found nothing, the last time.
        reason: String,
        /// How long it has been unseen.
        secs: f64,
    },
    /// A computation met a value that is not finite.
    #[error("{what} is not finite")]
    NonFinite {
        /// What was not finite.
        what: &'static str,
    },
}

/// Which of the robot's devices a fault came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceKind {
    /// The arm (joint encoders, joint-velocity commands).
    Arm,
    /// The mobile base (odometry, (v, ω) commands).
    Base,
    /// The gripper.
    Gripper,
    /// The camera.
    Camera,
}

impl DeviceKind {
    /// The lower-case name (`arm`, `base`, `gripper`, `camera`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Arm => "arm",
            Self::Base => "base",
            Self::Gripper => "gripper",
            Self::Camera => "camera",
        }
    }
}

/// What kind of fault a device reported (arci's structured device errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum FaultKind {
    /// The connection to the device is gone (closed, reset, or silent beyond its time-out).
    ConnectionLost,
    /// The device's data is too old, or none came: a stalled or dead publisher.
    Stale,
    /// The controller reports a protective stop.
    ProtectiveStop,
    /// The controller reports an emergency stop.
    EmergencyStop,
    /// The device will not move: another safety mode, the robot not running, its program
    /// stopped.
    NotReady,
    /// A number that is not finite, in the device's data or in a command to it.
    NonFinite,
    /// A command would bring a joint to its position limit.
    JointLimit,
    /// Data from the device that does not decode (malformed messages, bad images).
    Protocol,
    /// The device refused a command.
    Refused,
    /// The robot has no such device (a gripper that is not configured).
    Missing,
    /// A recorded stream came to its end (recorded frames played back).
    Ended,
    /// Anything else.
    Other,
}

/// A structured device fault: see [`Error::Device`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{driver}: {message}")]
pub struct DeviceFault {
    /// Which device.
    pub device: DeviceKind,
    /// What kind of fault.
    pub kind: FaultKind,
    /// The driver, for people (`"UR arm"`, `"ROS 2 base"`).
    pub driver: String,
    /// What happened, in the driver's words.
    pub message: String,
}

impl DeviceFault {
    /// A fault of `device`'s `driver`.
    pub fn new(
        device: DeviceKind,
        kind: FaultKind,
        driver: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        Self {
            device,
            kind,
            driver: driver.into(),
            message: message.into(),
        }
    }
}

impl From<DeviceFault> for Error {
    fn from(fault: DeviceFault) -> Self {
        Self::Device(fault)
    }
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
