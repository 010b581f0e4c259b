//! Ground truth of the simulated world, for metrics and tests only: the servo loop never sees it.

use nalgebra::{Isometry3, Vector3};

use hvs_control::kinematics::{ArmJoints, BasePose};

use crate::convert::isometry_from_pose;
use crate::world::SimWorld;

impl SimWorld {
    /// Ground truth: the pose of a URDF link's body in the world (links merged away by the
    /// loader, like `flange`, have none).
    pub fn link_pose(&self, link: &str) -> Option<Isometry3<f64>> {
        self.bodies
            .get(link)
            .map(|&b| isometry_from_pose(self.physics.bodies[b].position()))
    }

    /// The name of a body: its URDF link's, or `ground`, `board`, `table`, `bottle`.
    pub(crate) fn body_name(&self, body: rapier3d::prelude::RigidBodyHandle) -> Option<String> {
        let scene = [
            ("ground", self.scene_bodies.ground),
            ("board", self.scene_bodies.board),
            ("table", self.scene_bodies.table),
            ("bottle", self.bottle),
        ];
        if let Some((name, _)) = scene.iter().find(|(_, h)| *h == body) {
            return Some((*name).to_owned());
        }
        // Several names for one body (merged links) is not a case the loader makes; take the
        // smallest for determinism all the same.
        self.bodies
            .iter()
            .filter(|(_, h)| **h == body)
            .map(|(n, _)| n.clone())
            .min()
    }

    /// Ground truth: the pose of the body named `name` in the world: a URDF link (as
    /// [`SimWorld::link_pose`]) or `ground`, `board`, `table`, `bottle`.
    pub fn body_pose(&self, name: &str) -> Option<Isometry3<f64>> {
        let body = match name {
            "ground" => self.scene_bodies.ground,
            "board" => self.scene_bodies.board,
            "table" => self.scene_bodies.table,
            "bottle" => self.bottle,
            link => *self.bodies.get(link)?,
        };
        self.physics
            .bodies
            .get(body)
            .map(|b| isometry_from_pose(b.position()))
    }

    /// Ground truth: the chassis (robot base frame) pose, in 3-D.
    pub fn true_world_from_base(&self) -> Isometry3<f64> {
        isometry_from_pose(self.physics.bodies[self.chassis].position())
    }

    /// Ground truth: the base's planar pose.
    pub fn true_base_pose(&self) -> BasePose {
        BasePose::from_world_from_base(&self.true_world_from_base())
    }

    /// Ground truth: the base's velocity in its own frame, `(forward, lateral)` (m/s).
    pub fn true_base_velocity(&self) -> (f64, f64) {
        let body = &self.physics.bodies[self.chassis];
        let v = body.linvel();
        let v = Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z));
        let local = self.true_world_from_base().rotation.inverse() * v;
        (local.x, local.y)
    }

    /// Ground truth: the arm's joint positions.
    pub fn true_joint_positions(&self) -> ArmJoints {
        ArmJoints::from_fn(|i, _| self.joint_reading(self.arm[i]).0)
    }

    /// Ground truth: the gripper (tool centre point) pose in the world.
    pub fn true_world_from_gripper(&self) -> Option<Isometry3<f64>> {
        self.link_pose("wrist_3_link")
            .map(|w| w * self.wrist_from_gripper)
    }

    /// Ground truth: the camera pose in the world.
    pub fn true_world_from_camera(&self) -> Option<Isometry3<f64>> {
        self.link_pose("wrist_3_link")
            .map(|w| w * self.wrist_from_camera)
    }

    /// Ground truth: the bottle's pose.
    pub fn bottle_pose(&self) -> Isometry3<f64> {
        isometry_from_pose(self.physics.bodies[self.bottle].position())
    }

    /// Height of the bottle's bottom above the table top (m): positive once lifted clear.
    pub fn bottle_clearance(&self) -> f64 {
        self.bottle_pose().translation.z
            - self.scenario.bottle.height / 2.0
            - self.scenario.table.size[2]
    }

    /// A checksum of every body's pose and velocity bits, for determinism tests.
    pub fn state_checksum(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut mix = |x: f32| {
            h ^= u64::from(x.to_bits());
            h = h.wrapping_mul(0x0100_0000_01b3);
        };
        let mut handles: Vec<_> = self.physics.bodies.iter().map(|(h, _)| h).collect();
        handles.sort_by_key(|h| h.into_raw_parts());
        for handle in handles {
            let b = &self.physics.bodies[handle];
            let p = b.position();
            for x in [
                p.translation.x,
                p.translation.y,
                p.translation.z,
                p.rotation.x,
                p.rotation.y,
                p.rotation.z,
                p.rotation.w,
            ] {
                mix(x);
            }
            for x in [
                b.linvel().x,
                b.linvel().y,
                b.linvel().z,
                b.angvel().x,
                b.angvel().y,
                b.angvel().z,
            ] {
                mix(x);
            }
        }
        h
    }
}
