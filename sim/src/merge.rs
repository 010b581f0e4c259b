//! Merging links joined by fixed joints into their parents before the physics sees them.
//!
//! A Rapier multibody's mass-matrix update costs about (links × DOFs²) per step, and a link
//! welded on by a fixed joint adds a link but no freedom. Merging moves the child's collision and
//! visual shapes onto the parent (origins composed) and adds its inertia exactly (rotated into the
//! parent's frame and shifted by the parallel-axis theorem), so the dynamics are unchanged.

use hvs_control::kinematics::{Robot, isometry_from_pose};
use nalgebra::{Isometry3, Matrix3, Point3, Vector3};
use urdf_rs::{Inertia, Inertial, JointType, Mass, Pose, Vec3};

fn pose_from_isometry(i: &Isometry3<f64>) -> Pose {
    let (roll, pitch, yaw) = i.rotation.euler_angles();
    let t = i.translation.vector;
    Pose {
        xyz: Vec3([t.x, t.y, t.z]),
        rpy: Vec3([roll, pitch, yaw]),
    }
}

fn inertia_matrix(i: &Inertia) -> Matrix3<f64> {
    Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    )
}

/// Mass, centre of mass and inertia about it, all in the link frame.
fn mass_properties(inertial: &Inertial) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let frame = isometry_from_pose(&inertial.origin);
    let r = frame.rotation.to_rotation_matrix().into_inner();
    (
        inertial.mass.value,
        frame.translation.vector,
        r * inertia_matrix(&inertial.inertia) * r.transpose(),
    )
}

fn combine(
    a: (f64, Vector3<f64>, Matrix3<f64>),
    b: (f64, Vector3<f64>, Matrix3<f64>),
) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let m = a.0 + b.0;
    if m <= 0.0 {
        return (0.0, Vector3::zeros(), Matrix3::zeros());
    }
    let com = (a.1 * a.0 + b.1 * b.0) / m;
    let shifted = |(mk, ck, ik): (f64, Vector3<f64>, Matrix3<f64>)| {
        let d = ck - com;
        ik + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * mk
    };
    (m, com, shifted(a) + shifted(b))
}

/// Merges every link whose parent joint is fixed into its parent, except the links in `keep`.
/// Returns the merged robot and, for each kept link, the names of the links merged into it with
/// the index of their first collision shape in the kept link's list.
pub(crate) fn merge_fixed_links(
    robot: &Robot,
    keep: &[&str],
) -> (Robot, Vec<(String, String, usize)>) {
    let mut robot = robot.clone();
    let mut merged = Vec::new();
    while let Some(j) = robot.joints.iter().position(|j| {
        matches!(j.joint_type, JointType::Fixed) && !keep.contains(&j.child.link.as_str())
    }) {
        let joint = robot.joints.remove(j);
        let parent_from_child = isometry_from_pose(&joint.origin);
        let Some(ci) = robot.links.iter().position(|l| l.name == joint.child.link) else {
            continue;
        };
        let child = robot.links.remove(ci);
        let Some(parent) = robot.links.iter_mut().find(|l| l.name == joint.parent.link) else {
            continue;
        };
        let first_collision = parent.collision.len();
        for mut c in child.collision {
            c.origin = pose_from_isometry(&(parent_from_child * isometry_from_pose(&c.origin)));
            parent.collision.push(c);
        }
        for mut v in child.visual {
            v.origin = pose_from_isometry(&(parent_from_child * isometry_from_pose(&v.origin)));
            parent.visual.push(v);
        }
        let (pm, pc, pi) = mass_properties(&parent.inertial);
        let (cm, cc, ci_) = mass_properties(&child.inertial);
        let r = parent_from_child.rotation.to_rotation_matrix().into_inner();
        let child_in_parent = (
            cm,
            (parent_from_child * Point3::from(cc)).coords,
            r * ci_ * r.transpose(),
        );
        let (m, com, inertia) = combine((pm, pc, pi), child_in_parent);
        parent.inertial = Inertial {
            origin: Pose {
                xyz: Vec3([com.x, com.y, com.z]),
                rpy: Vec3([0.0, 0.0, 0.0]),
            },
            mass: Mass { value: m },
            inertia: Inertia {
                ixx: inertia[(0, 0)],
                ixy: inertia[(0, 1)],
                ixz: inertia[(0, 2)],
                iyy: inertia[(1, 1)],
                iyz: inertia[(1, 2)],
                izz: inertia[(2, 2)],
            },
        };
        let parent_name = parent.name.clone();
        // The child's own children now hang off the parent.
        for k in &mut robot.joints {
            if k.parent.link == child.name {
                k.parent.link = parent_name.clone();
                k.origin = pose_from_isometry(&(parent_from_child * isometry_from_pose(&k.origin)));
            }
        }
        // Links merged earlier into the child now live in the parent too.
        for entry in &mut merged {
            let (into, _, first): &mut (String, String, usize) = entry;
            if *into == child.name {
                *into = parent_name.clone();
                *first += first_collision;
            }
        }
        merged.push((parent_name, child.name, first_collision));
    }
    (robot, merged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use hvs_control::kinematics::{default_robot, fixed_transform};

    /// Total mass, centre of mass and inertia of the whole arm about the shoulder are the same
    /// before and after merging.
    #[test]
    fn merging_keeps_mass_properties_and_frames() {
        let robot = default_robot();
        let (merged, list) = merge_fixed_links(&robot, &["chassis_link"]);
        assert!(merged.links.len() < robot.links.len());
        assert!(
            list.iter()
                .any(|(into, name, _)| into == "chassis_link" && name == "front_caster_link")
        );
        let total = |r: &Robot| r.links.iter().map(|l| l.inertial.mass.value).sum::<f64>();
        assert!((total(&robot) - total(&merged)).abs() < 1e-12);
        // The gripper body now belongs to wrist 3, at the same place.
        let wrist = merged
            .links
            .iter()
            .find(|l| l.name == "wrist_3_link")
            .expect("kept");
        let before = fixed_transform(&robot, "wrist_3_link", "gripper_base_link").expect("rigid");
        let moved = wrist
            .collision
            .iter()
            .map(|c| isometry_from_pose(&c.origin).translation.vector)
            .collect::<Vec<_>>();
        let expected = (before
            * isometry_from_pose(
                &robot
                    .links
                    .iter()
                    .find(|l| l.name == "gripper_base_link")
                    .expect("link")
                    .collision[0]
                    .origin,
            ))
        .translation
        .vector;
        assert!(moved.iter().any(|m| (m - expected).norm() < 1e-12));
        // Composite inertia about a common point is additive: check the chassis group.
        let group = [
            "chassis_link",
            "front_caster_link",
            "rear_caster_link",
            "arm_base_link",
        ];
        let about_origin = |props: (f64, Vector3<f64>, Matrix3<f64>)| {
            let d = props.1;
            props.2 + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * props.0
        };
        let mut sum = Matrix3::zeros();
        for name in group {
            let link = robot.links.iter().find(|l| l.name == name).expect("link");
            let t = if name == "chassis_link" {
                Isometry3::identity()
            } else {
                fixed_transform(&robot, "chassis_link", name).expect("rigid")
            };
            let (m, c, i) = mass_properties(&link.inertial);
            let r = t.rotation.to_rotation_matrix().into_inner();
            sum += about_origin((m, (t * Point3::from(c)).coords, r * i * r.transpose()));
        }
        let chassis = merged
            .links
            .iter()
            .find(|l| l.name == "chassis_link")
            .expect("kept");
        let merged_about_origin = about_origin(mass_properties(&chassis.inertial));
        assert!(
            (sum - merged_about_origin).norm() < 1e-9,
            "{sum} vs {merged_about_origin}"
        );
    }
}
