//! Building the world: the robot from its URDF into Rapier, and the scene.

use std::collections::HashMap;

use hvs_control::kinematics::{
    ARM_DOF, Command, LinkNames, MobileManipulator, Robot as UrdfRobotModel, fixed_transform,
    parse_urdf,
};
use hvs_control::robot::BaseOdometry;
use nalgebra::{Isometry3, Vector3};
use rapier3d::prelude::*;
use rapier3d_urdf::{UrdfJoint, UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};

use super::joints::{JointLink, JointRef};
use super::{SceneBodies, SimWorld};
use crate::convert::pose_from_isometry;
use crate::error::{Error, Result};
use crate::noise::Noise;
use crate::scenario::{Scenario, WheelJoints};

const ARM_JOINTS: [&str; ARM_DOF] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
];
const WHEEL_JOINTS: [&str; 2] = ["left_wheel_joint", "right_wheel_joint"];
/// The collision group of every robot collider: they meet everything but each other.
const ROBOT_GROUP: Group = Group::GROUP_1;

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
        let (phys_robot, merged) = crate::merge::merge_fixed_links(&phys_robot, &["arm_base_link"]);

        let settings = &scenario.physics;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -(settings.gravity as f32));
        let p = &mut physics.integration_parameters;
        p.dt = (1.0 / settings.rate_hz) as f32;
        p.num_solver_iterations = settings.substeps;
        p.num_internal_pgs_iterations = settings.pgs_iterations;
        // Contacts against fixed bodies keep Rapier's ratio (twice as stiff).
        p.contact_softness.natural_frequency = settings.contact_frequency_hz as f32;
        p.static_contact_softness.natural_frequency = 2.0 * settings.contact_frequency_hz as f32;

        let options = UrdfLoaderOptions {
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            collider_blueprint: ColliderBuilder::default().density(0.0).friction(1.0),
            ..UrdfLoaderOptions::default()
        };
        let mut urdf = UrdfRobot::from_robot(&phys_robot, options, std::path::Path::new("."));
        urdf.append_transform(&pose_from_isometry(&scenario.base().world_from_base()));
        let joint_name = |j: &UrdfJoint| phys_robot.joints[j.urdf_joint_index].name.clone();
        for link in &mut urdf.links {
            for c in &mut link.colliders {
                c.collider.set_collision_groups(InteractionGroups::new(
                    ROBOT_GROUP,
                    !ROBOT_GROUP,
                    InteractionTestMode::And,
                ));
            }
        }
        if !settings.arm_joint_limits {
            for j in &mut urdf.joints {
                if ARM_JOINTS.contains(&joint_name(j).as_str()) {
                    j.joint.limit_axes.remove(JointAxesMask::ANG_X);
                }
            }
        }
        // Joints kept out of the multibody, inserted as impulse joints below.
        let outside: Vec<UrdfJoint> = match settings.wheel_joints {
            WheelJoints::Multibody => Vec::new(),
            WheelJoints::Impulse => {
                let (wheels, rest) = std::mem::take(&mut urdf.joints)
                    .into_iter()
                    .partition(|j| WHEEL_JOINTS.contains(&joint_name(j).as_str()));
                urdf.joints = rest;
                wheels
            }
        };
        let link_names: Vec<String> = urdf
            .links
            .iter()
            .map(|l| phys_robot.links[l.urdf_link_index].name.clone())
            .collect();
        let mut joint_names: Vec<String> = urdf.joints.iter().map(joint_name).collect();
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
        let mut links: Vec<JointLink> = handles
            .joints
            .iter()
            .map(|h| h.joint.map(JointLink::Multibody))
            .collect::<Option<_>>()
            .ok_or_else(|| urdf_error("a robot joint could not join the multibody"))?;
        for j in outside {
            let (parent, child) = (handles.links[j.link1].body, handles.links[j.link2].body);
            joint_names.push(joint_name(&j));
            let handle = physics.impulse_joints.insert(parent, child, j.joint, true);
            links.push(JointLink::Impulse {
                handle,
                parent,
                child,
            });
        }
        let joint_ref = |name: &str, axis: JointAxis| -> Result<JointRef> {
            let i = joint_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| Error::Model(format!("no joint `{name}`")))?;
            let urdf_joint = robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .ok_or_else(|| urdf_error(name))?;
            Ok(JointRef {
                link: links[i],
                axis,
                max_speed: urdf_joint.limit.velocity,
                max_force: urdf_joint.limit.effort as f32,
            })
        };
        let arm: [JointRef; ARM_DOF] = {
            let refs: Vec<JointRef> = ARM_JOINTS
                .iter()
                .map(|n| joint_ref(n, JointAxis::AngX))
                .collect::<Result<_>>()?;
            refs.try_into().map_err(|_| urdf_error("arm joints"))?
        };
        let [left, right] = WHEEL_JOINTS.map(|n| joint_ref(n, JointAxis::AngX));
        let wheels = [left?, right?];
        let fingers = [
            joint_ref("left_finger_joint", JointAxis::LinX)?.finger(),
            joint_ref("right_finger_joint", JointAxis::LinX)?.finger(),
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
        let board_pose =
            scenario.true_world_from_marker() * Isometry3::translation(0.0, 0.0, -0.005);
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
            finger_target: None,
            odometry: BaseOdometry {
                stamp_secs: 0.0,
                pose: scenario.base(),
                v: 0.0,
                omega: 0.0,
            },
            noise: Noise::new(scenario.noise.seed),
            dt_secs: 1.0 / settings.rate_hz,
            steps: 0,
        };
        world.set_arm_configuration(&scenario.joints());
        world.configure_motors();
        Ok(world)
    }
}
