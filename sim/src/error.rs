//! The error type of hvs-sim.

/// What can go wrong building or running a simulation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A scenario file is unreadable or invalid.
    #[error("scenario {source_name}: {message}")]
    Scenario {
        /// The file (or `<embedded>/...`).
        source_name: String,
        /// What is wrong, with line and key.
        message: String,
    },
    /// The robot description does not have what the simulator needs.
    #[error("robot model: {0}")]
    Model(String),
    /// An error from hvs-control (URDF, kinematics, the servo loop giving up).
    #[error(transparent)]
    Control(#[from] hvs_control::Error),
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] crate::render::RenderError),
}

/// Result with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
