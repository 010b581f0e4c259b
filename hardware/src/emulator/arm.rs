//! The arm behind the emulated controller: a trait the emulator drives once per controller
//! cycle, and a kinematic implementation that integrates joint speeds under an acceleration
//! limit, so tests need no simulator. A physics simulator plugs in through the same trait.

/// What the arm reports each cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmReading {
    /// The arm's clock (s); the emulator reports it as RTDE `timestamp`.
    pub time_secs: f64,
    /// Joint positions (rad).
    pub q: [f64; 6],
    /// Joint velocities (rad/s).
    pub qd: [f64; 6],
}

/// An arm the emulated controller moves. Called from the controller's cycle thread, hence
/// `Send`.
pub trait EmulatedArm: Send {
    /// Advances the arm by one controller cycle of `dt_secs`.
    fn advance(&mut self, dt_secs: f64);
    /// The arm's state now.
    fn read(&self) -> ArmReading;
    /// Tracks joint speeds `qd` (rad/s), reached with at most `acceleration` (rad/s², the
    /// leading axis), as `speedj` does. Called every cycle while the program runs `speedj`.
    fn command_speeds(&mut self, qd: [f64; 6], acceleration: f64);
    /// Decelerates to rest with `deceleration` (rad/s², leading axis), as `stopj` does.
    fn stop(&mut self, deceleration: f64);
}

/// A kinematic arm: joint speeds ramp towards their target with the commanded acceleration
/// of the leading axis (the others scaled so all arrive together, as `speedj`), positions
/// integrate the speeds (trapezoidal rule).
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicArm {
    time_secs: f64,
    q: [f64; 6],
    qd: [f64; 6],
    target: [f64; 6],
    acceleration: f64,
}

impl KinematicArm {
    /// An arm at rest at `q`.
    pub fn new(q: [f64; 6]) -> Self {
        Self {
            time_secs: 0.0,
            q,
            qd: [0.0; 6],
            target: [0.0; 6],
            acceleration: 1.0,
        }
    }
}

impl EmulatedArm for KinematicArm {
    fn advance(&mut self, dt_secs: f64) {
        let old = self.qd;
        let delta: [f64; 6] = std::array::from_fn(|j| self.target[j] - self.qd[j]);
        let lead = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        let step = self.acceleration * dt_secs;
        let fraction = if lead <= step || lead == 0.0 {
            1.0
        } else {
            step / lead
        };
        for j in 0..6 {
            self.qd[j] += delta[j] * fraction;
            self.q[j] += 0.5 * (old[j] + self.qd[j]) * dt_secs;
        }
        self.time_secs += dt_secs;
    }

    fn read(&self) -> ArmReading {
        ArmReading {
            time_secs: self.time_secs,
            q: self.q,
            qd: self.qd,
        }
    }

    fn command_speeds(&mut self, qd: [f64; 6], acceleration: f64) {
        if qd.iter().all(|x| x.is_finite()) && acceleration.is_finite() && acceleration > 0.0 {
            self.target = qd;
            self.acceleration = acceleration;
        } else {
            self.stop(acceleration);
        }
    }

    fn stop(&mut self, deceleration: f64) {
        self.target = [0.0; 6];
        if deceleration.is_finite() && deceleration > 0.0 {
            self.acceleration = deceleration;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn speeds_ramp_with_the_leading_axis_and_positions_integrate() {
        let mut arm = KinematicArm::new([0.0; 6]);
        arm.command_speeds([1.0, 0.5, 0.0, 0.0, 0.0, -1.0], 2.0);
        let dt = 0.002;
        for _ in 0..250 {
            arm.advance(dt); // 0.5 s: the leading axes reach 1 rad/s at 2 rad/s²
        }
        let r = arm.read();
        assert!((r.time_secs - 0.5).abs() < 1e-9);
        assert!(
            (r.qd[0] - 1.0).abs() < 1e-9 && (r.qd[1] - 0.5).abs() < 1e-9,
            "{:?}",
            r.qd
        );
        // Ramp area: 0.5 s * 1 rad/s / 2 = 0.25 rad.
        assert!((r.q[0] - 0.25).abs() < 1e-6, "{:?}", r.q);
        assert!((r.q[5] + 0.25).abs() < 1e-6);
        arm.stop(4.0);
        for _ in 0..125 {
            arm.advance(dt); // 0.25 s at 4 rad/s²
        }
        assert_eq!(arm.read().qd, [0.0; 6]);
        assert!((arm.read().q[0] - 0.375).abs() < 1e-6);
    }

    #[test]
    fn invalid_commands_stop_the_arm() {
        let mut arm = KinematicArm::new([0.0; 6]);
        arm.command_speeds([1.0; 6], 10.0);
        arm.advance(0.5);
        arm.command_speeds([f64::NAN; 6], 10.0);
        arm.advance(0.5);
        assert_eq!(arm.read().qd, [0.0; 6]);
    }
}
