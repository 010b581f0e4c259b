//! The recorder seam: whatever writes a run down (its CSV files, frames, a Rerun recording, a
//! progress line) is a [`Recorder`], called the same way for a simulated episode and a real run.

use std::any::Any;

use hvs_control::grasp::GraspTask;
use hvs_control::robot::Frame;

use crate::log::Sample;
use crate::period::{PeriodRecord, Tracking};
use crate::result::EpisodeResult;

/// A recorder's error (the run goes on without it; the caller gets the first error at the end).
pub type RecordError = Box<dyn std::error::Error + Send + Sync>;

/// What a recorder sees before the first period.
#[derive(Clone, Copy)]
pub struct RunStart<'a> {
    /// The task.
    pub task: &'a GraspTask,
    /// The simulated world (hvs-sim's `SimWorld`) at the start, when the rig has a plant.
    pub scene: Option<&'a dyn Any>,
}

/// What a recorder sees after each period's step.
#[derive(Clone, Copy)]
pub struct PeriodView<'a> {
    /// The period's index.
    pub index: usize,
    /// Its sample.
    pub sample: &'a Sample,
    /// Its command and timing (real time only).
    pub record: Option<&'a PeriodRecord>,
    /// The simulated world at the period's start, when the rig has a plant.
    pub scene: Option<&'a dyn Any>,
}

/// What a recorder sees at the end.
#[derive(Clone, Copy)]
pub struct RunEnd<'a> {
    /// The run summed up.
    pub result: &'a EpisodeResult,
    /// Every real-time period's command and timing.
    pub periods: &'a [PeriodRecord],
    /// The arm's tracking (real time).
    pub tracking: &'a Tracking,
    /// The simulated world at the end, when the rig has a plant.
    pub scene: Option<&'a dyn Any>,
}

/// Writes a run down as it goes. Every method but `period` does nothing by default.
pub trait Recorder {
    /// Whether it wants the frames the loop takes ([`Recorder::frame`]) (default: no).
    fn wants_frames(&self) -> bool {
        false
    }
    /// Whether it wants them in colour too, when the camera can (default: no).
    fn wants_colour(&self) -> bool {
        false
    }
    /// Before the first period.
    fn start(&mut self, start: &RunStart<'_>) -> Result<(), RecordError> {
        let _ = start;
        Ok(())
    }
    /// Each frame the loop takes from the camera (at period `index`'s start; called after the
    /// period's step, so that recording does not delay the command), as the loop reads it,
    /// when [`Recorder::wants_frames`].
    fn frame(&mut self, index: usize, frame: &Frame) -> Result<(), RecordError> {
        let _ = (index, frame);
        Ok(())
    }
    /// After each period's step.
    fn period(&mut self, view: &PeriodView<'_>) -> Result<(), RecordError>;
    /// At the end.
    fn finish(&mut self, end: &RunEnd<'_>) -> Result<(), RecordError> {
        let _ = end;
        Ok(())
    }
}
