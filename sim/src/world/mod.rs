//! The simulated world: ground, marker board, table, bottle, and the mobile manipulator as one
//! Rapier multibody whose dynamic root is the chassis.
//!
//! Modelling choices (measured on Rapier 0.36, see `shared/notes/toolchain.md`):
//! - the chassis is the multibody's free root, the arm and wheels are its joints (an impulse
//!   joint to a separate base body does not track its motors);
//! - the wheels are balls (a clean single contact each), velocity-motored; the casters are raised
//!   2 mm and frictionless (`Min` combine) so the wheels carry the load and do not slip;
//! - wheel commands are rate-limited (step commands cause slip bursts);
//! - self-contacts are off (the URDF's primitive links overlap at the joints);
//! - the URDF loader ignores effort and velocity limits: they are applied here.

use std::collections::HashMap;

use hvs_control::kinematics::{
    ARM_DOF, ArmJoints, Command, LinkNames, MobileManipulator, Robot as UrdfRobotModel,
    fixed_transform, parse_urdf,
};
use hvs_control::robot::BaseOdometry;
use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use crate::convert::pose_from_isometry;
use crate::error::{Error, Result};
use crate::noise::Noise;
use crate::scenario::Scenario;

/// Velocity-motor stiffness ("factor"): large, so that the motor tracks within one step and its
/// force limit is what binds.
const MOTOR_FACTOR: f32 = 1.0e6;
/// Finger closing speed (m/s) and squeeze force (N) of each finger.
const FINGER_SPEED: f32 = 0.05;
const FINGER_FORCE: f32 = 15.0;
const ARM_JOINTS: [&str; ARM_DOF] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];

/// One movable joint of the robot inside the multibody.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointRef {
    pub(crate) handle: MultibodyJointHandle,
    /// The joint's free axis in Rapier's joint frame.
    pub(crate) axis: JointAxis,
    /// Largest speed (URDF `velocity`).
    pub(crate) max_speed: f64,
}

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
    pub(crate) odometry: BaseOdometry,
    pub(crate) noise: Noise,
    pub(crate) time_secs: f64,
    pub(crate) steps: u64,
}

fn urdf_error(e: impl std::fmt::Display) -> Error {
    Error::Model(e.to_string())
}

impl SimWorld {
    /// Builds the scenario's world with the embedded robot.
    pub fn new(scenario: &Scenario) -> Result<Self> {
        let robot = parse_urdf(
            hvs_assets::MOBILE_MANIPULATOR_URDF,
            hvs_assets::MOBILE_MANIPULATOR_URDF_NAME,
        )?;
        Self::with_robot(scenario, &robot)
    }

    /// Builds the scenario's world with a robot description that has the default link and joint
    /// names (base, arm, wheels, fingers).
    pub fn with_robot(scenario: &Scenario, robot: &UrdfRobotModel) -> Result<Self> {
        let names = LinkNames::default();
        let model = MobileManipulator::from_urdf(robot, &names)?;
        let wrist_from_gripper = fixed_transform(robot, "wrist_3_link", &names.gripper)?;
        let wrist_from_camera = fixed_transform(robot, "wrist_3_link", &names.camera)?;

        // The loader removes an empty root joined by a fixed joint and makes its child *fixed*:
        // drop `base_footprint` so the chassis is the dynamic root (their joint is the identity).
        let mut phys_robot = robot.clone();
        let root_joint = phys_robot
            .joints
            .iter()
            .position(|j| j.parent.link == names.base)
            .ok_or_else(|| Error::Model(format!("no joint below `{}`", names.base)))?;
        let j = phys_robot.joints.remove(root_joint);
        if j.origin
            .xyz
            .iter()
            .chain(j.origin.rpy.iter())
            .any(|x| *x != 0.0)
        {
            return Err(Error::Model(format!(
                "joint `{}` must be the identity",
                j.name
            )));
        }
        phys_robot.links.retain(|l| l.name != names.base);
        // Fewer multibody links, same dynamics (see `merge`).
        let (phys_robot, merged) = crate::merge::merge_fixed_links(&phys_robot, &["ur5_base_link"]);

        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -(scenario.physics.gravity as f32));
        physics.integration_parameters.dt = (1.0 / scenario.physics.rate_hz) as f32;
        physics.integration_parameters.num_internal_pgs_iterations =
            scenario.physics.pgs_iterations;

        let options = UrdfLoaderOptions {
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            collider_blueprint: ColliderBuilder::default().density(0.0).friction(1.0),
            ..UrdfLoaderOptions::default()
        };
        let mut urdf = UrdfRobot::from_robot(&phys_robot, options, std::path::Path::new("."));
        urdf.append_transform(&pose_from_isometry(&scenario.base().world_from_base()));
        let link_names: Vec<String> = urdf
            .links
            .iter()
            .map(|l| phys_robot.links[l.urdf_link_index].name.clone())
            .collect();
        let joint_names: Vec<String> = urdf
            .joints
            .iter()
            .map(|j| phys_robot.joints[j.urdf_joint_index].name.clone())
            .collect();
        let handles = urdf.insert_using_multibody_joints(
            &mut physics.bodies,
            &mut physics.colliders,
            &mut physics.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );
        let bodies: HashMap<String, RigidBodyHandle> = link_names
            .iter()
            .zip(&handles.links)
            .map(|(n, l)| (n.clone(), l.body))
            .collect();
        let joint_ref = |name: &str, axis: JointAxis| -> Result<JointRef> {
            let i = joint_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| Error::Model(format!("no joint `{name}`")))?;
            let handle = handles.joints[i]
                .joint
                .ok_or_else(|| Error::Model(format!("joint `{name}` is not in the multibody")))?;
            let urdf_joint = robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .ok_or_else(|| urdf_error(name))?;
            Ok(JointRef {
                handle,
                axis,
                max_speed: urdf_joint.limit.velocity,
            })
        };
        let arm: [JointRef; ARM_DOF] = {
            let refs: Vec<JointRef> = ARM_JOINTS
                .iter()
                .map(|n| joint_ref(n, JointAxis::AngX))
                .collect::<Result<_>>()?;
            refs.try_into().map_err(|_| urdf_error("arm joints"))?
        };
        let wheels = [
            joint_ref("left_wheel_joint", JointAxis::AngX)?,
            joint_ref("right_wheel_joint", JointAxis::AngX)?,
        ];
        let fingers = [
            joint_ref("left_finger_joint", JointAxis::LinX)?,
            joint_ref("right_finger_joint", JointAxis::LinX)?,
        ];

        // Wheel geometry from the URDF: radius from the wheel joint height, track from their spacing.
        let wheel_origin = |name: &str| {
            robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .map(|j| *j.origin.xyz)
        };
        let (Some(l), Some(r)) = (
            wheel_origin("left_wheel_joint"),
            wheel_origin("right_wheel_joint"),
        ) else {
            return Err(urdf_error("wheel joints"));
        };
        let wheel_radius = l[2];
        let track = l[1] - r[1];

        let chassis = *bodies
            .get("chassis_link")
            .ok_or_else(|| urdf_error("no chassis_link"))?;
        // Frictionless casters (Min combine), so that they do not fight the wheels: their own
        // links, or the shapes they brought into the link they were merged into.
        let mut casters: Vec<ColliderHandle> = Vec::new();
        for caster in ["front_caster_link", "rear_caster_link"] {
            if let Some(&b) = bodies.get(caster) {
                casters.extend(physics.bodies[b].colliders().iter().copied());
            } else if let Some((into, _, first)) = merged.iter().find(|(_, name, _)| name == caster)
            {
                let count = robot
                    .links
                    .iter()
                    .find(|l| l.name == caster)
                    .map_or(0, |l| l.collision.len());
                if let Some(&b) = bodies.get(into) {
                    casters.extend(
                        physics.bodies[b]
                            .colliders()
                            .iter()
                            .skip(*first)
                            .take(count)
                            .copied(),
                    );
                }
            }
        }
        for c in casters {
            if let Some(col) = physics.colliders.get_mut(c) {
                col.set_friction(0.0);
                col.set_friction_combine_rule(CoefficientCombineRule::Min);
            }
        }

        // The scene: ground, marker board, table, bottle.
        let ground = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, -0.5)));
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(50.0, 50.0, 0.5).friction(1.0),
            ground,
            &mut physics.bodies,
        );
        let board_pose = scenario.world_from_marker() * Isometry3::translation(0.0, 0.0, -0.005);
        let board = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().pose(pose_from_isometry(&board_pose)));
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid(0.2, 0.2, 0.005),
            board,
            &mut physics.bodies,
        );
        let [tx, ty] = scenario.table.centre;
        let [sx, sy, sz] = scenario.table.size;
        let table = physics
            .bodies
            .insert(RigidBodyBuilder::fixed().translation(Vector::new(
                tx as f32,
                ty as f32,
                (sz / 2.0) as f32,
            )));
        physics.colliders.insert_with_parent(
            ColliderBuilder::cuboid((sx / 2.0) as f32, (sy / 2.0) as f32, (sz / 2.0) as f32)
                .friction(0.8),
            table,
            &mut physics.bodies,
        );
        let b = &scenario.bottle;
        let bottle_pose = Isometry3::from_parts(
            nalgebra::Translation3::new(b.position[0], b.position[1], sz + b.height / 2.0),
            nalgebra::UnitQuaternion::from_axis_angle(
                &Vector3::x_axis(),
                std::f64::consts::FRAC_PI_2,
            ),
        );
        let bottle = physics.bodies.insert(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .pose(pose_from_isometry(&bottle_pose)),
        );
        // Parry's cylinder axis is y; the body is turned so that it stands along world z.
        physics.colliders.insert_with_parent(
            ColliderBuilder::cylinder((b.height / 2.0) as f32, b.radius as f32)
                .mass(b.mass as f32)
                .friction(1.0),
            bottle,
            &mut physics.bodies,
        );

        let mut world = Self {
            scene_bodies: SceneBodies {
                ground,
                board,
                table,
            },
            physics,
            scenario: scenario.clone(),
            model,
            arm,
            wheels,
            fingers,
            bodies,
            chassis,
            bottle,
            wrist_from_gripper,
            wrist_from_camera,
            wheel_radius,
            track,
            command: Command::zeros(),
            base_sent: (0.0, 0.0),
            gripper_closed: false,
            odometry: BaseOdometry {
                stamp_secs: 0.0,
                pose: scenario.base(),
                v: 0.0,
                omega: 0.0,
            },
            noise: Noise::new(scenario.noise.seed),
            time_secs: 0.0,
            steps: 0,
        };
        world.set_arm_configuration(&scenario.joints());
        world.configure_motors(robot);
        Ok(world)
    }

    /// Puts the arm at `q` (the loader starts every joint at zero) and updates the link poses.
    fn set_arm_configuration(&mut self, q: &ArmJoints) {
        for (joint, &qi) in self.arm.into_iter().zip(q.iter()) {
            if let Some(l) = self.link_mut(joint) {
                let current = l.joint.coords()[3];
                l.joint.apply_displacement(&[(qi as f32) - current]);
            }
        }
        // All arm joints belong to the robot's one multibody.
        if let Some((mb, _)) = self.physics.multibody_joints.get_mut(self.arm[0].handle) {
            mb.forward_kinematics(&self.physics.bodies, true);
            mb.update_rigid_bodies(&mut self.physics.bodies, true);
        }
    }

    fn configure_motors(&mut self, robot: &UrdfRobotModel) {
        let effort = |name: &str| {
            robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .map_or(100.0, |j| j.limit.effort) as f32
        };
        let named: Vec<(JointRef, f32)> = ARM_JOINTS
            .iter()
            .zip(self.arm)
            .map(|(n, j)| (j, effort(n)))
            .chain([
                (self.wheels[0], effort("left_wheel_joint")),
                (self.wheels[1], effort("right_wheel_joint")),
            ])
            .chain([
                (self.fingers[0], FINGER_FORCE),
                (self.fingers[1], FINGER_FORCE),
            ])
            .collect();
        for (joint, max_force) in named {
            if let Some(l) = self.link_mut(joint) {
                l.joint
                    .data
                    .set_motor_velocity(joint.axis, 0.0, MOTOR_FACTOR);
                l.joint.data.set_motor_max_force(joint.axis, max_force);
            }
        }
        self.apply_gripper();
    }

    /// The multibody link that a joint moves.
    fn link_mut(&mut self, joint: JointRef) -> Option<&mut MultibodyLink> {
        let (mb, link) = self.physics.multibody_joints.get_mut(joint.handle)?;
        mb.link_mut(link)
    }

    pub(crate) fn set_motor_velocity(&mut self, joint: JointRef, velocity: f64) {
        if let Some(l) = self.link_mut(joint) {
            l.joint
                .data
                .set_motor_velocity(joint.axis, velocity as f32, MOTOR_FACTOR);
        }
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

    /// A joint's position and velocity.
    pub(crate) fn joint_reading(&self, joint: JointRef) -> (f64, f64) {
        let Some((mb, link)) = self.physics.multibody_joints.get(joint.handle) else {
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

    /// One physics step: rate-limited wheel commands, joint motors, the solver, then odometry.
    pub fn step(&mut self) {
        let dt = f64::from(self.physics.integration_parameters.dt);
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
        self.physics.step();
        self.time_secs += dt;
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
            stamp_secs: self.time_secs,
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

    /// Simulated time (s).
    pub fn time_secs(&self) -> f64 {
        self.time_secs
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
