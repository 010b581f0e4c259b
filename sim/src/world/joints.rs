//! The robot's movable joints inside the physics: velocity motors, readings, the start pose.

use hvs_control::kinematics::ArmJoints;
use rapier3d::prelude::*;

use super::SimWorld;

/// Velocity-motor stiffness ("factor"): large, so that the motor tracks within one step and its
/// force limit is what binds.
pub(crate) const MOTOR_FACTOR: f32 = 1.0e6;
/// Finger closing speed (m/s) and squeeze force (N) of each finger.
const FINGER_SPEED: f32 = 0.05;
/// Each finger's travel from open to closed (m): the stroke, 85 mm, is twice this.
const FINGER_TRAVEL: f64 = 0.0425;
/// The gain of the fingers' position hold (1/s).
const FINGER_GAIN: f64 = 20.0;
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

    /// Holds the fingers `travel` (m) in from open: each at a speed towards it (at most the
    /// fingers' closing speed), so that an object in the way stops them as it stops a closing.
    pub(crate) fn track_finger_target(&mut self, travel: f64) {
        for finger in self.fingers {
            let (at, _) = self.joint_reading(finger);
            let speed = f64::from(FINGER_SPEED);
            let v = (FINGER_GAIN * (travel - at)).clamp(-speed, speed);
            self.set_motor_velocity(finger, if v.is_finite() { v } else { 0.0 });
        }
    }

    /// The fingers' speeds (m/s, each along its own travel, positive closing).
    pub fn finger_speeds(&self) -> [f64; 2] {
        self.fingers.map(|f| self.joint_reading(f).1)
    }

    /// Moves the fingers to `opening_m` apart (clamped to the stroke, 0 to 85 mm) and holds
    /// them there, as a position-controlled gripper (a Robotiq) does; an object in the way
    /// stops them. Open or closed, without a position: [`hvs_control::robot::Gripper`].
    pub fn command_gripper_opening(&mut self, opening_m: f64) {
        let stroke = 2.0 * FINGER_TRAVEL;
        let opening = if opening_m.is_finite() {
            opening_m.clamp(0.0, stroke)
        } else {
            stroke
        };
        self.gripper_closed = opening < 0.5 * stroke;
        self.finger_target = Some(0.5 * (stroke - opening));
        self.track_finger_target(0.5 * (stroke - opening));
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
