//! What a real-time run measures besides the samples: each period's command and its latency
//! ([`PeriodRecord`]), and how the arm tracked its commands ([`Tracking`]).

use serde::Serialize;

/// One period's command and its timing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeriodRecord {
    /// The period's start (s since the run began).
    #[serde(rename = "t_s")]
    pub t_secs: f64,
    /// When the arm command went out (s since the run began).
    #[serde(rename = "sent_s")]
    pub sent_secs: Option<f64>,
    /// The arm's joint speeds sent, after the driver's limits (or, in a dry run, that would
    /// have been; rad/s).
    pub qd: Option<Vec<f64>>,
    /// The base command `(v, ω)` (m/s, rad/s).
    pub base: Option<(f64, f64)>,
    /// The command's sequence number on the wire, when the protocol numbers commands.
    pub sequence: Option<i64>,
    /// Age of the frame measured at the period's start (s).
    #[serde(rename = "frame_age_s")]
    pub frame_age_secs: Option<f64>,
    /// From the measured frame's exposure to the arm command going out (ms).
    pub frame_to_command_ms: Option<f64>,
    /// From the command going out to the controller reporting it taken (ms).
    pub command_to_controller_ms: Option<f64>,
    /// The arm controller's speed scaling in the period ([`hvs_control::robot::Arm::speed_scaling`]).
    pub speed_scaling: Option<f64>,
}

/// Running statistics of the arm's tracking, sampled every real-time slice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Tracking {
    /// Slices sampled.
    pub samples: usize,
    /// RMS over slices of |commanded − measured joint speeds| (rad/s, Euclidean over the
    /// joints).
    pub speed_error_rms: f64,
    /// Its largest value (rad/s).
    pub speed_error_max: f64,
    /// With a twin: RMS over slices of the largest |twin − measured| joint position (rad).
    pub mirror_error_rms: f64,
    /// Its largest value (rad).
    pub mirror_error_max: f64,
    /// Periods whose work overran the period by more than a slice.
    pub overruns: usize,
    /// With a twin mirroring a real base: the largest distance between the twin's base and
    /// the odometry's pose (m).
    pub base_mirror_error_max_m: f64,
    /// Odometry messages received, for a base whose driver counts them.
    pub odometry_received: u64,
}

impl Tracking {
    /// Adds a slice's speed error (rad/s).
    pub(crate) fn sample_speed(&mut self, error: f64) {
        // A running sum of squares, turned into the RMS by `finish`.
        self.samples += 1;
        self.speed_error_rms += error * error;
        self.speed_error_max = self.speed_error_max.max(error);
    }

    /// Turns the running sums into RMS values.
    pub(crate) fn finish(&mut self) {
        let n = self.samples.max(1) as f64;
        self.speed_error_rms = (self.speed_error_rms / n).sqrt();
    }
}
