//! The robot's movable joints inside the physics: velocity motors, readings, the start pose.

use hvs_control::kinematics::ArmJoints;
use rapier3d::prelude::*;

use super::SimWorld;

/// Velocity-motor stiffness ("factor"): large, so that the motor tracks within one step and its
/// force limit is what binds.
pub(crate) const MOTOR_FACTOR: f32 = 1.0e6;
/// Finger closing speed (m/s) and squeeze force (N) of each finger.
const FINGER_SPEED: f32 = 0.05;
const FINGER_FORCE: f32 = 15.0;

/// Where a joint lives in Rapier.
#[derive(Debug, Clone, Copy)]
pub(crate) enum JointLink {
    /// A joint of the robot's multibody (reduced coordinates).
    Multibody(MultibodyJointHandle),
    /// An impulse joint between two bodies (`parent` and the moving `child`).
    Impulse {
        handle: ImpulseJointHandle,
        parent: RigidBodyHandle,
        child: RigidBodyHandle,
    },
}

/// One movable joint of the robot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointRef {
    pub(crate) link: JointLink,
    /// The joint's free axis in Rapier's joint frame.
    pub(crate) axis: JointAxis,
    /// Largest speed (URDF `velocity`).
    pub(crate) max_speed: f64,
    /// Largest motor force or torque (URDF `effort`, or the gripper's squeeze).
    pub(crate) max_force: f32,
}

impl JointRef {
    /// A finger's motor force (N): the gripper's squeeze, not the URDF's effort.
    pub(crate) fn finger(mut self) -> Self {
        self.max_force = FINGER_FORCE;
        self
    }
}

impl SimWorld {
    /// Puts the arm at `q` (the loader starts every joint at zero) and updates the link poses.
    pub(super) fn set_arm_configuration(&mut self, q: &ArmJoints) {
        let mut multibody = None;
        for (joint, &qi) in self.arm.into_iter().zip(q.iter()) {
            let JointLink::Multibody(handle) = joint.link else {
                continue;
            };
            multibody = Some(handle);
            if let Some((mb, link)) = self.physics.multibody_joints.get_mut(handle)
                && let Some(l) = mb.link_mut(link)
            {
                let current = l.joint.coords()[3];
                l.joint.apply_displacement(&[(qi as f32) - current]);
            }
        }
        // All arm joints belong to the robot's one multibody.
        if let Some((mb, _)) = multibody.and_then(|h| self.physics.multibody_joints.get_mut(h)) {
            mb.forward_kinematics(&self.physics.bodies, true);
            mb.update_rigid_bodies(&mut self.physics.bodies, true);
        }
    }

    /// Motors at rest with their force limits; the gripper open.
    pub(super) fn configure_motors(&mut self) {
        for joint in self.arm.into_iter().chain(self.wheels).chain(self.fingers) {
            self.with_joint_data(joint, |data| {
                data.set_motor_velocity(joint.axis, 0.0, MOTOR_FACTOR);
                data.set_motor_max_force(joint.axis, joint.max_force);
            });
        }
        self.apply_gripper();
    }

    fn with_joint_data(&mut self, joint: JointRef, f: impl FnOnce(&mut GenericJoint)) {
        match joint.link {
            JointLink::Multibody(handle) => {
                if let Some((mb, link)) = self.physics.multibody_joints.get_mut(handle)
                    && let Some(l) = mb.link_mut(link)
                {
                    f(&mut l.joint.data);
                }
            }
            JointLink::Impulse { handle, .. } => {
                if let Some(j) = self.physics.impulse_joints.get_mut(handle, false) {
                    f(&mut j.data);
                }
            }
        }
    }

    pub(crate) fn set_motor_velocity(&mut self, joint: JointRef, velocity: f64) {
        self.with_joint_data(joint, |data| {
            data.set_motor_velocity(joint.axis, velocity as f32, MOTOR_FACTOR);
        });
    }

    pub(crate) fn apply_gripper(&mut self) {
        let v = if self.gripper_closed {
            f64::from(FINGER_SPEED)
        } else {
            -f64::from(FINGER_SPEED)
        };
        for finger in self.fingers {
            self.set_motor_velocity(finger, v);
        }
    }

    /// A joint's position and velocity (an impulse joint's position is not tracked: NaN).
    pub(crate) fn joint_reading(&self, joint: JointRef) -> (f64, f64) {
        match joint.link {
            JointLink::Multibody(handle) => {
                let Some((mb, link)) = self.physics.multibody_joints.get(handle) else {
                    return (f64::NAN, f64::NAN);
                };
                let Some(l) = mb.link(link) else {
                    return (f64::NAN, f64::NAN);
                };
                let i = match joint.axis {
                    JointAxis::LinX => 0,
                    _ => 3,
                };
                let velocity = mb.joint_velocity(l).get(0).copied().unwrap_or(f32::NAN);
                (f64::from(l.joint.coords()[i]), f64::from(velocity))
            }
            JointLink::Impulse {
                handle,
                parent,
                child,
            } => {
                // The relative angular velocity about the joint axis (revolute joints only).
                let (Some(j), Some(p), Some(c)) = (
                    self.physics.impulse_joints.get(handle),
                    self.physics.bodies.get(parent),
                    self.physics.bodies.get(child),
                ) else {
                    return (f64::NAN, f64::NAN);
                };
                let axis = p.position().rotation * (j.data.local_frame1.rotation * Vector::X);
                let w = (c.angvel() - p.angvel()).dot(axis);
                (f64::NAN, f64::from(w))
            }
        }
    }
}
