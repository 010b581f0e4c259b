//! hvs-runtime: the one loop of the servo-and-grasp task, for the simulator and the robot.
//!
//! A [`Rig`] is the robot as the loop sees it: hvs-control's device traits (an arm, a base, a
//! gripper or none, a camera) and, optionally, a [`Plant`], the simulation behind some of them
//! (the simulated world of an episode, or the robot's simulated twin). A [`Clock`] moves time
//! on between control periods: the [`SimulatedClock`] steps the plant, the [`WallClock`] paces
//! real-time slices and checks the devices in each. The [`Runner`] runs the task one period at
//! a time, stops the robot in the same slice as any fault, interruption or panic ([`Stop`]),
//! logs every period ([`EpisodeLog`], [`Sample`]) and hands them to [`Recorder`]s; it ends
//! with an [`EpisodeResult`] whose [`EpisodeOutcome`] and Table 1 figures read the same for a
//! simulated episode and a real run.
//!
//! Faults travel as data ([`hvs_control::Error::Device`]): the [`StopKind`] comes from the
//! fault's device and kind. The safety limits are decorators around any device
//! ([`JointLimitGuard`], [`DryRun`]).
//!
//! No physics, no GPU, no I/O beyond the devices': it runs on the robot's computer.

pub use clock::{Clock, SimulatedClock, WallClock};
pub use dry_run::DryRun;
pub use guard::JointLimitGuard;
pub use log::{EpisodeLog, Sample};
pub use period::{PeriodRecord, Tracking};
pub use recorder::{PeriodView, RecordError, Recorder, RunEnd, RunStart};
pub use result::{EpisodeOutcome, EpisodeResult, FilterStats, StageTimes, Table1};
pub use rig::{Measured, MirrorStats, Plant, Rig, SceneTruth, Truth, TruthSource};
pub use runner::{RunOutput, RunSettings, Runner, SafetyChecks};
pub use signal::{interrupt_flag, sleep_until};
pub use stop::{Stop, StopKind};
pub use task::{EpisodeOptions, TaskSpec};

mod clock;
mod dry_run;
mod guard;
mod log;
mod panic_stop;
mod period;
mod recorder;
mod result;
mod rig;
mod runner;
mod signal;
mod stop;
mod task;
