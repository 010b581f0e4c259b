//! Reading URDF documents and walking their kinematic tree.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::error::{Error, Result};

pub use urdf_rs::Robot;

/// Parses URDF text. `source_name` (a path, or `<embedded>/...`) is only used in messages.
pub fn parse_urdf(text: &str, source_name: &str) -> Result<Robot> {
    urdf_rs::read_from_string(text).map_err(|e| Error::UrdfParse {
        source_name: source_name.to_owned(),
        message: e.to_string(),
    })
}

/// The embedded default robot: the paper's mobile manipulator (Bulldog-like base, UR5,
/// Robotiq-85-like gripper, camera).
pub fn default_robot() -> Robot {
    parse_urdf(
        hvs_assets::MOBILE_MANIPULATOR_URDF,
        hvs_assets::MOBILE_MANIPULATOR_URDF_NAME,
    )
    .expect("the embedded URDF is valid (checked by tests)")
}

/// The embedded mobile manipulator with the Universal Robots arm `model` (one of
/// [`hvs_assets::UR_MODELS`]: `"ur5"` is [`default_robot`], the others the same base, gripper
/// and camera with that arm's published DH kinematics, joint speed limits and torques).
pub fn ur_robot(model: &str) -> Result<Robot> {
    let (text, name) = hvs_assets::ur_urdf(model).ok_or_else(|| Error::InvalidParameter {
        name: "arm model",
        reason: format!(
            "`{model}` is not one of {}",
            hvs_assets::UR_MODELS.join(", ")
        ),
    })?;
    parse_urdf(text, name)
}

/// A URDF pose (`xyz`, `rpy` with R = Rz(yaw) Ry(pitch) Rx(roll)) as `parent_from_child`.
pub fn isometry_from_pose(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *pose.xyz;
    let [roll, pitch, yaw] = *pose.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// The joints on the path from `root` down to `tip`, root first.
///
/// Errors name the missing link (with the robot's links) or say that `tip` is not below `root`.
pub fn joint_path<'r>(robot: &'r Robot, root: &str, tip: &str) -> Result<Vec<&'r urdf_rs::Joint>> {
    ensure_link(robot, root)?;
    ensure_link(robot, tip)?;
    let parent_joint: HashMap<&str, &urdf_rs::Joint> = robot
        .joints
        .iter()
        .map(|j| (j.child.link.as_str(), j))
        .collect();
    let mut path = Vec::new();
    let mut link = tip;
    while link != root {
        let Some(joint) = parent_joint.get(link) else {
            return Err(Error::NotAChain {
                root: root.to_owned(),
                tip: tip.to_owned(),
                robot: robot.name.clone(),
            });
        };
        path.push(*joint);
        link = joint.parent.link.as_str();
        if path.len() > robot.joints.len() {
            // A loop in the joint graph: not a tree, so not a chain either.
            return Err(Error::NotAChain {
                root: root.to_owned(),
                tip: tip.to_owned(),
                robot: robot.name.clone(),
            });
        }
    }
    path.reverse();
    Ok(path)
}

/// The rigid transform `from_from_to` along a path of fixed joints.
pub fn fixed_transform(robot: &Robot, from: &str, to: &str) -> Result<Isometry3<f64>> {
    let mut t = Isometry3::identity();
    for joint in joint_path(robot, from, to)? {
        if !matches!(joint.joint_type, urdf_rs::JointType::Fixed) {
            return Err(Error::MovableJointOnRigidPath {
                joint: joint.name.clone(),
                from: from.to_owned(),
                to: to.to_owned(),
            });
        }
        t *= isometry_from_pose(&joint.origin);
    }
    Ok(t)
}

/// A joint axis as a unit vector, or an error naming the joint.
pub fn joint_axis(joint: &urdf_rs::Joint) -> Result<nalgebra::Unit<Vector3<f64>>> {
    let [x, y, z] = *joint.axis.xyz;
    let axis = Vector3::new(x, y, z);
    let norm = axis.norm();
    if !norm.is_finite() || norm < 1e-12 {
        return Err(Error::InvalidAxis {
            joint: joint.name.clone(),
            axis: [x, y, z],
        });
    }
    Ok(nalgebra::Unit::new_unchecked(axis / norm))
}

fn ensure_link(robot: &Robot, link: &str) -> Result<()> {
    if robot.links.iter().any(|l| l.name == link) {
        Ok(())
    } else {
        Err(Error::LinkNotFound {
            link: link.to_owned(),
            robot: robot.name.clone(),
            available: robot.links.iter().map(|l| l.name.clone()).collect(),
        })
    }
}
