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
    /// A robot driver reported a fault: connection lost, stale data, a protective or emergency
    /// stop, a refused command. The driver's own error type says which (for the UR arm,
    /// `hvs_hardware::Error`, also kept by the driver as its last fault).
    #[error("{device}: {message}")]
    Device {
        /// The driver (`"ur arm"`, ...).
        device: String,
        /// What happened, in the driver's words.
        message: String,
    },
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

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
