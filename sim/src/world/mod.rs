//! The simulated world: ground, marker board, table, bottle, and the mobile manipulator as one
//! Rapier multibody whose dynamic root is the chassis.
//!
//! Modelling choices (measured on Rapier 0.36; `docs/performance.md` has the figures):
//! - the chassis is the multibody's free root, the arm and fingers are its joints (an impulse
//!   joint to a separate base body does not track its motors);
//! - the wheels are balls (a clean single contact each), velocity-motored, on impulse joints to
//!   the chassis by default (`[physics] wheel_joints`): each is its own body, outside the
//!   multibody, whose mass-matrix update grows with links x DOF²;
//! - the casters are raised 2 mm and frictionless (`Min` combine) so the wheels carry the load
//!   and do not slip;
//! - wheel commands are rate-limited (step commands cause slip bursts);
//! - the robot's colliders never meet each other (collision groups: the URDF's primitive links
//!   overlap at the joints);
//! - the URDF loader ignores effort and velocity limits: they are applied here; the arm's
//!   position limits are not physics constraints by default (`[physics] arm_joint_limits`): the
//!   UR5's are ±2π, never near, and each would add a constraint row to every solver iteration.

use std::collections::HashMap;

use hvs_control::kinematics::{ARM_DOF, Command, MobileManipulator};
use hvs_control::robot::BaseOdometry;
use nalgebra::Isometry3;
use rapier3d::prelude::*;

use crate::noise::Noise;
use crate::scenario::Scenario;

pub(crate) use joints::JointRef;

mod build;
mod joints;

/// Handles of the fixed scene bodies.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SceneBodies {
    pub(crate) ground: RigidBodyHandle,
    pub(crate) board: RigidBodyHandle,
    pub(crate) table: RigidBodyHandle,
}

/// The simulated world and robot.
pub struct SimWorld {
    pub(crate) scene_bodies: SceneBodies,
    pub(crate) physics: PhysicsWorld,
    pub(crate) scenario: Scenario,
    pub(crate) model: MobileManipulator,
    pub(crate) arm: [JointRef; ARM_DOF],
    pub(crate) wheels: [JointRef; 2],
    pub(crate) fingers: [JointRef; 2],
    pub(crate) bodies: HashMap<String, RigidBodyHandle>,
    pub(crate) chassis: RigidBodyHandle,
    pub(crate) bottle: RigidBodyHandle,
    /// `wrist_3_link_from_gripper` and `wrist_3_link_from_camera` (the flange frames are merged
    /// into wrist 3 by the loader).
    pub(crate) wrist_from_gripper: Isometry3<f64>,
    pub(crate) wrist_from_camera: Isometry3<f64>,
    pub(crate) wheel_radius: f64,
    pub(crate) track: f64,
    /// Desired whole-body command, and the rate-limited (v, ω) actually sent to the wheels.
    pub(crate) command: Command,
    pub(crate) base_sent: (f64, f64),
    pub(crate) gripper_closed: bool,
    /// Each finger's travel from open the fingers are held at (m), when a position was asked
    /// for ([`SimWorld::command_gripper_opening`]) rather than open or closed.
    pub(crate) finger_target: Option<f64>,
    pub(crate) odometry: BaseOdometry,
    pub(crate) noise: Noise,
    /// The step (s), and the number of steps taken: the clock is `steps · dt`, exact.
    pub(crate) dt_secs: f64,
    pub(crate) steps: u64,
}

impl SimWorld {
    /// One physics step: rate-limited wheel commands, joint motors, the solver, then odometry.
    pub fn step(&mut self) {
        let dt = self.dt_secs;
        // Rate-limit (v, ω) towards the command.
        let (v_cmd, w_cmd) = (self.command[ARM_DOF + 1], self.command[ARM_DOF]);
        let (v, w) = self.base_sent;
        let dv = self.scenario.physics.base_acceleration * dt;
        let dw = self.scenario.physics.base_angular_acceleration * dt;
        self.base_sent = (
            v + (v_cmd - v).clamp(-dv, dv),
            w + (w_cmd - w).clamp(-dw, dw),
        );
        let (v, w) = self.base_sent;
        let half = self.track / 2.0;
        let wheel_rates = [
            (v - w * half) / self.wheel_radius,
            (v + w * half) / self.wheel_radius,
        ];
        for (wheel, rate) in self.wheels.into_iter().zip(wheel_rates) {
            let rate = rate.clamp(-wheel.max_speed, wheel.max_speed);
            self.set_motor_velocity(wheel, rate);
        }
        for i in 0..ARM_DOF {
            let j = self.arm[i];
            let rate = self.command[i].clamp(-j.max_speed, j.max_speed);
            self.set_motor_velocity(j, rate);
        }
        if let Some(target) = self.finger_target {
            self.track_finger_target(target);
        }
        self.physics.step();
        self.steps += 1;
        self.integrate_odometry(dt);
    }

    /// Dead reckoning from the measured wheel speeds (Eqs. 10-12).
    fn integrate_odometry(&mut self, dt: f64) {
        let std = self.scenario.noise.wheel_speed_std;
        let [(_, wl), (_, wr)] = self.wheels.map(|w| self.joint_reading(w));
        let (wl, wr) = (
            wl * (1.0 + self.noise.gaussian(std)),
            wr * (1.0 + self.noise.gaussian(std)),
        );
        let v = self.wheel_radius * (wl + wr) / 2.0;
        let omega = self.wheel_radius * (wr - wl) / self.track;
        self.odometry = BaseOdometry {
            stamp_secs: self.time_secs(),
            pose: self.odometry.pose.integrate(v, omega, dt),
            v,
            omega,
        };
    }

    /// Steps for `secs` (rounded to whole steps).
    pub fn step_for(&mut self, secs: f64) {
        let n = (secs * self.scenario.physics.rate_hz).round() as u64;
        for _ in 0..n {
            self.step();
        }
    }

    /// The physics step (s): `1 / [physics] rate_hz`.
    pub fn step_secs(&self) -> f64 {
        self.dt_secs
    }

    /// Simulated time (s): the number of steps times the step, so that a clock configured in
    /// decimals stays exact in them (no accumulated rounding).
    pub fn time_secs(&self) -> f64 {
        self.steps as f64 / self.scenario.physics.rate_hz
    }

    /// The scenario this world was built from.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The kinematic model (the same URDF).
    pub fn model(&self) -> &MobileManipulator {
        &self.model
    }
}
