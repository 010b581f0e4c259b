//! The differential base behind [`crate::ros2::BaseEmulator`]: a trait the emulator commands
//! and reads, and a kinematic unicycle, so tests need no simulator. A physics simulator plugs
//! in through the same trait.
//!
//! # Who owns the clock
//!
//! The base has its own clock ([`BaseReading::stamp_secs`]), moved only by
//! [`EmulatedBase::advance`]. Whoever calls `advance` owns time:
//!
//! - [`BaseEmulator::start`](crate::ros2::BaseEmulator::start) and
//!   [`start_with_base`](crate::ros2::BaseEmulator::start_with_base): the emulator's own
//!   thread calls `advance(step_secs)` every `step_secs` of wall time (a real-time base);
//! - [`BaseEmulator::start_external`](crate::ros2::BaseEmulator::start_external): nothing in
//!   the emulator advances anything. The owner (a simulator loop that also steps the arm)
//!   calls [`BaseEmulator::drive`](crate::ros2::BaseEmulator::drive) with its base and its
//!   own `dt` whenever it steps: the latest command goes in, `advance(dt)` runs, and `odom`
//!   goes out when a publish period of the *base's* time has passed. A simulator faster or
//!   slower than real time then publishes odometry at its own pace, stamped with its time.

use hvs_control::kinematics::BasePose;

/// What the base reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseReading {
    /// The base's clock (s); the emulator stamps `odom` with it.
    pub stamp_secs: f64,
    /// Pose in the odometry frame.
    pub pose: BasePose,
    /// Forward speed v (m/s).
    pub v: f64,
    /// Turn rate ω (rad/s).
    pub omega: f64,
}

/// A differential base the emulator drives. `Send`: the emulator's thread may own it.
pub trait EmulatedBase: Send {
    /// Tracks forward speed `v` (m/s) and turn rate `omega` (rad/s) until the next command.
    /// The emulator calls it before every `advance` with the command in force: the newest
    /// Twist, or zeros once it is older than the command time-out.
    fn command(&mut self, v: f64, omega: f64);
    /// Moves the base on by `dt_secs` of its own time.
    fn advance(&mut self, dt_secs: f64);
    /// The base's state now.
    fn read(&self) -> BaseReading;
}

/// A kinematic unicycle: speeds ramp towards the command under optional acceleration limits,
/// the pose follows Eqs. (10)-(12) of the paper integrated exactly over each step (a circular
/// arc at the step's mean speeds). Non-finite commands stop it.
#[derive(Debug, Clone, PartialEq)]
pub struct UnicycleBase {
    time_secs: f64,
    pose: BasePose,
    v: f64,
    omega: f64,
    target: (f64, f64),
    max_linear_acceleration: f64,
    max_angular_acceleration: f64,
}

impl UnicycleBase {
    /// A base at rest at `pose`, its clock at 0, speeds following commands at once.
    pub fn new(pose: BasePose) -> Self {
        Self {
            time_secs: 0.0,
            pose,
            v: 0.0,
            omega: 0.0,
            target: (0.0, 0.0),
            max_linear_acceleration: f64::INFINITY,
            max_angular_acceleration: f64::INFINITY,
        }
    }

    /// The same, its clock starting at `time_secs` (the emulator starts it at the Unix time,
    /// so its stamps look like a real robot's).
    #[must_use]
    pub fn with_start_time(mut self, time_secs: f64) -> Self {
        self.time_secs = time_secs;
        self
    }

    /// Limits how fast v (m/s²) and ω (rad/s²) change (default: unlimited). Non-positive or
    /// non-finite limits mean unlimited.
    #[must_use]
    pub fn with_acceleration_limits(mut self, linear: f64, angular: f64) -> Self {
        let limit = |a: f64| {
            if a.is_finite() && a > 0.0 {
                a
            } else {
                f64::INFINITY
            }
        };
        self.max_linear_acceleration = limit(linear);
        self.max_angular_acceleration = limit(angular);
        self
    }
}

/// The speed after `dt_secs` of a ramp from `from` towards `to` at most `max_rate` per second,
/// and its mean over the step (a small change ends within the step, the speed holding `to` for
/// the rest of it; an unlimited rate jumps at the step's start).
fn ramp(from: f64, to: f64, max_rate: f64, dt_secs: f64) -> (f64, f64) {
    let max_step = max_rate * dt_secs;
    let change = to - from;
    if change.abs() <= max_step {
        // The ramp takes |change| / max_step of the step.
        (to, to - 0.5 * change * (change.abs() / max_step))
    } else {
        let end = from + change.signum() * max_step;
        (end, 0.5 * (from + end))
    }
}

impl EmulatedBase for UnicycleBase {
    fn command(&mut self, v: f64, omega: f64) {
        self.target = if v.is_finite() && omega.is_finite() {
            (v, omega)
        } else {
            (0.0, 0.0)
        };
    }

    fn advance(&mut self, dt_secs: f64) {
        if !(dt_secs.is_finite() && dt_secs > 0.0) {
            return;
        }
        let (v, v_mean) = ramp(self.v, self.target.0, self.max_linear_acceleration, dt_secs);
        let (omega, omega_mean) = ramp(
            self.omega,
            self.target.1,
            self.max_angular_acceleration,
            dt_secs,
        );
        (self.v, self.omega) = (v, omega);
        self.pose = self.pose.integrate(v_mean, omega_mean, dt_secs);
        self.time_secs += dt_secs;
    }

    fn read(&self) -> BaseReading {
        BaseReading {
            stamp_secs: self.time_secs,
            pose: self.pose,
            v: self.v,
            omega: self.omega,
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_unicycle_drives_the_exact_arc() {
        let start = BasePose::new(1.0, -0.5, 0.3);
        let mut base = UnicycleBase::new(start).with_start_time(100.0);
        base.command(0.4, 0.5);
        for _ in 0..200 {
            base.advance(0.01);
        }
        let r = base.read();
        let exact = start.integrate(0.4, 0.5, 2.0);
        assert!((r.stamp_secs - 102.0).abs() < 1e-9, "{}", r.stamp_secs);
        assert!(
            (r.pose.x - exact.x).abs() < 1e-12
                && (r.pose.y - exact.y).abs() < 1e-12
                && (r.pose.alpha - exact.alpha).abs() < 1e-12,
            "{:?} vs {exact:?}",
            r.pose
        );
        assert_eq!((r.v, r.omega), (0.4, 0.5));
    }

    #[test]
    fn acceleration_limits_ramp_the_speeds() {
        let mut base = UnicycleBase::new(BasePose::default()).with_acceleration_limits(1.0, 2.0);
        base.command(0.5, -1.0);
        for _ in 0..25 {
            base.advance(0.01); // 0.25 s: v at 0.25 m/s, ω at -0.5 rad/s
        }
        let r = base.read();
        assert!(
            (r.v - 0.25).abs() < 1e-12 && (r.omega + 0.5).abs() < 1e-12,
            "{r:?}"
        );
        // Distance under a ramp from rest: a t² / 2 (the turn bends it slightly).
        assert!((r.pose.alpha + 0.0625).abs() < 1e-12, "{r:?}");
        assert!((r.pose.x - 0.03125).abs() < 1e-4, "{r:?}");
    }

    #[test]
    fn non_finite_commands_and_steps_are_ignored_or_stop() {
        let mut base = UnicycleBase::new(BasePose::default());
        base.command(1.0, 0.0);
        base.advance(0.1);
        base.command(f64::NAN, 0.0);
        base.advance(0.1);
        assert_eq!(base.read().v, 0.0);
        let before = base.read();
        base.advance(f64::NAN);
        base.advance(-1.0);
        assert_eq!(base.read(), before);
    }
}
