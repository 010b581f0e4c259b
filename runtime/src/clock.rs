//! What moves time on between control periods: the simulation's steps, or the wall clock's
//! real-time slices.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use crate::signal::sleep_until;
use crate::stop::{Halt, StopKind};

/// The clock of a run, a parameter of the one loop (as a fixed simulation step or real time
/// is in Bevy's and rapier's pipelines).
pub trait Clock: Send {
    /// Whether it paces real time: the devices are then checked in every slice and their
    /// stamps put on the run's origin.
    fn is_real_time(&self) -> bool;
    /// Starts the run's time (its origin, now).
    fn start(&mut self) -> Instant;
    /// The start of period `index` of `period_secs` (s since the run's start).
    fn period_start(&self, index: usize, period_secs: f64) -> f64;
    /// Passes the rest of the period that started at `t_secs` (lasting `period_secs`) in
    /// slices, calling `tick(dt_secs, last)` after each (`last` for the period's last).
    fn advance(
        &mut self,
        t_secs: f64,
        period_secs: f64,
        tick: &mut dyn FnMut(f64, bool) -> Result<(), Halt>,
    ) -> Result<(), Halt>;
    /// Periods whose work overran them by more than a slice (real time only).
    fn overruns(&self) -> usize {
        0
    }
}

/// Simulated time: each period is a whole number of physics steps, its time the number of
/// steps over the rate (exact in decimals, as the simulated world's clock), passed as fast as
/// the steps run.
#[derive(Debug, Clone)]
pub struct SimulatedClock {
    rate_hz: f64,
    steps_per_period: u64,
    steps: u64,
}

impl SimulatedClock {
    /// A clock of physics steps at `rate_hz`, `period_secs` to a control period (rounded to
    /// whole steps).
    pub fn new(rate_hz: f64, period_secs: f64) -> Self {
        Self {
            rate_hz,
            steps_per_period: (period_secs * rate_hz).round() as u64,
            steps: 0,
        }
    }
}

impl Clock for SimulatedClock {
    fn is_real_time(&self) -> bool {
        false
    }

    fn start(&mut self) -> Instant {
        self.steps = 0;
        Instant::now()
    }

    fn period_start(&self, index: usize, _period_secs: f64) -> f64 {
        (index as u64 * self.steps_per_period) as f64 / self.rate_hz
    }

    fn advance(
        &mut self,
        _t_secs: f64,
        _period_secs: f64,
        tick: &mut dyn FnMut(f64, bool) -> Result<(), Halt>,
    ) -> Result<(), Halt> {
        let dt = 1.0 / self.rate_hz;
        for i in 0..self.steps_per_period {
            self.steps += 1;
            tick(dt, i + 1 == self.steps_per_period)?;
        }
        Ok(())
    }
}

/// Real time: each period passes in slices (10 ms by default) paced by the wall clock, with a
/// sleep that wakes every 5 ms to see whether the process was interrupted.
#[derive(Debug, Clone)]
pub struct WallClock {
    slice_secs: f64,
    origin: Instant,
    interrupt: Option<Arc<AtomicBool>>,
    overruns: usize,
}

impl WallClock {
    /// The paper's loop on the robot: 10 ms slices.
    pub const SLICE_SECS: f64 = 0.01;

    /// A wall clock of `slice_secs` slices, stopped by `interrupt`.
    pub fn new(slice_secs: f64, interrupt: Option<Arc<AtomicBool>>) -> Self {
        Self {
            slice_secs,
            origin: Instant::now(),
            interrupt,
            overruns: 0,
        }
    }

    /// The run's origin.
    pub fn origin(&self) -> Instant {
        self.origin
    }
}

/// The halt of an interrupted run.
pub(crate) fn interrupted() -> Halt {
    Halt::new(
        StopKind::Interrupted,
        "interrupted (Ctrl-C, SIGTERM or SIGHUP)",
    )
}

impl Clock for WallClock {
    fn is_real_time(&self) -> bool {
        true
    }

    fn start(&mut self) -> Instant {
        self.origin = Instant::now();
        self.origin
    }

    fn period_start(&self, index: usize, period_secs: f64) -> f64 {
        // Not a sum of periods: no accumulated rounding.
        index as f64 * period_secs
    }

    fn advance(
        &mut self,
        t_secs: f64,
        period_secs: f64,
        tick: &mut dyn FnMut(f64, bool) -> Result<(), Halt>,
    ) -> Result<(), Halt> {
        let slices = (period_secs / self.slice_secs).round().max(1.0) as usize;
        let slice = period_secs / slices as f64;
        for i in 1..=slices {
            let deadline = self.origin + Duration::from_secs_f64(t_secs + i as f64 * slice);
            if !sleep_until(self.interrupt.as_deref(), deadline) {
                return Err(interrupted());
            }
            tick(slice, i == slices)?;
        }
        let late = Instant::now().saturating_duration_since(
            self.origin + Duration::from_secs_f64(t_secs + period_secs + slice),
        );
        if !late.is_zero() {
            self.overruns += 1;
        }
        Ok(())
    }

    fn overruns(&self) -> usize {
        self.overruns
    }
}
