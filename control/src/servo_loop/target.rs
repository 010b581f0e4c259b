//! What the servo loop aims at: the grasp pose and the marker's view from it.

use nalgebra::{Isometry3, Point3, Translation3, Vector3};

use crate::camera::Intrinsics;
use crate::ibvs::ImagePoints;
use crate::kinematics::{ArmJoints, BasePose, MobileManipulator};
use crate::vision::MarkerModel;

/// What the loop is aiming at.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoTarget {
    /// Where the marker is (known, as in the paper: T_w2m).
    pub world_from_marker: Isometry3<f64>,
    /// The grasp pose of the gripper.
    pub world_from_goal: Isometry3<f64>,
    /// The four points and their depths as the camera sees them at the grasp pose.
    pub desired: ImagePoints,
}

impl ServoTarget {
    /// The target for reaching the arm configuration `q` with the base at `base`, as seen by a
    /// camera with intrinsics `k`.
    pub fn from_configuration(
        model: &MobileManipulator,
        marker: &MarkerModel,
        world_from_marker: &Isometry3<f64>,
        base: &BasePose,
        q: &ArmJoints,
        k: &Intrinsics,
    ) -> Self {
        let goal = model.kinematics(base, q);
        Self::from_gripper_pose(
            &goal.world_from_gripper,
            &model.camera_from_gripper(),
            marker,
            world_from_marker,
            k,
        )
    }

    /// The target for bringing the gripper to `world_from_goal`, with the camera mounted at
    /// `camera_from_gripper`.
    pub fn from_gripper_pose(
        world_from_goal: &Isometry3<f64>,
        camera_from_gripper: &Isometry3<f64>,
        marker: &MarkerModel,
        world_from_marker: &Isometry3<f64>,
        k: &Intrinsics,
    ) -> Self {
        let world_from_camera = world_from_goal * camera_from_gripper.inverse();
        let camera_from_marker = world_from_camera.inverse() * world_from_marker;
        Self {
            world_from_marker: *world_from_marker,
            world_from_goal: *world_from_goal,
            desired: view(&camera_from_marker, marker, k),
        }
    }

    /// The pre-grasp target: the same gripper orientation, `standoff` metres back along the
    /// horizontal direction of the gripper's approach axis (its z), so that the last part of the
    /// approach is a straight, level move that brings the open fingers around the object
    /// without the palm sweeping over the table. A vertical approach axis has no horizontal
    /// direction: the target is then `standoff` above the goal.
    pub fn pre_grasp(
        &self,
        standoff: f64,
        camera_from_gripper: &Isometry3<f64>,
        marker: &MarkerModel,
        k: &Intrinsics,
    ) -> Self {
        let approach = self.world_from_goal.rotation * Vector3::z();
        let horizontal = Vector3::new(approach.x, approach.y, 0.0);
        let back = if horizontal.norm() > 1e-6 {
            -horizontal.normalize() * standoff
        } else {
            Vector3::z() * standoff
        };
        let pre = Translation3::from(back) * self.world_from_goal;
        Self::from_gripper_pose(
            &pre,
            camera_from_gripper,
            marker,
            &self.world_from_marker,
            k,
        )
    }
}

pub(crate) fn view(
    camera_from_marker: &Isometry3<f64>,
    marker: &MarkerModel,
    k: &Intrinsics,
) -> ImagePoints {
    let p = marker
        .centres
        .map(|c| camera_from_marker * Point3::new(c.x, c.y, 0.0));
    ImagePoints {
        pixels: p.map(|q| k.project(&q)),
        depths: p.map(|q| q.z),
    }
}
