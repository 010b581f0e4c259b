//! A free-flying camera servoed on four points, for checking the laws in isolation (as ViSP's
//! `vpSimulatorCamera`): no robot, the camera moves exactly by the twist it is commanded.
//!
//! Each iteration measures the four points' normalized coordinates `s`, stops when
//! `|s − s*|² < stop_e2`, and otherwise moves the camera by the law's twist for `dt_secs`:
//! `world_from_camera ← world_from_camera · exp(V dt)`. The object frame is the world frame.

use nalgebra::{Isometry3, Point3, Vector2, Vector6};

use crate::camera::Intrinsics;
use crate::ibvs::{FeatureSpace, Ibvs, ImagePoints};
use crate::law::ServoLaw;
use crate::pbvs::pose_error;
use crate::velocity_twist::{exp_twist, world_gripper_twist_from_camera_twist};

/// A free-camera servo run's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FreeCameraServo {
    /// The law (PBVS on the camera pose in the object frame, with the world-frame convention
    /// of [`crate::pbvs`]; the hybrid law with the camera as the "gripper").
    pub law: ServoLaw,
    /// Side of the square whose corners are the four points (m) (default: 0.2).
    pub square_side: f64,
    /// Period (s) (default: 0.04).
    pub dt_secs: f64,
    /// Stop when the sum of squared normalized errors is below this (default: 1e-4).
    pub stop_e2: f64,
    /// Largest number of iterations (default: 2000).
    pub max_iterations: usize,
}

/// One iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeCameraStep {
    /// The commanded camera twist (camera frame); zero on the final, converged iteration.
    pub camera_twist: Vector6<f64>,
    /// The features (x1, y1, ..., x4, y4), normalized coordinates.
    pub features: [f64; 8],
    /// Sum of squared feature errors.
    pub e2: f64,
    /// Where the camera was.
    pub camera_from_object: Isometry3<f64>,
}

/// A whole run.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeCameraRun {
    /// Iterations until the stop (the index of the converged one).
    pub iterations: usize,
    /// Whether the error fell below the stop threshold.
    pub converged: bool,
    /// Every iteration.
    pub trajectory: Vec<FreeCameraStep>,
}

impl FreeCameraServo {
    /// The four points (marker order, object y up) seen from `camera_from_object`.
    fn view(&self, camera_from_object: &Isometry3<f64>) -> ImagePoints {
        let h = self.square_side / 2.0;
        let corners = [(-h, h), (h, h), (h, -h), (-h, -h)];
        let p = corners.map(|(x, y)| camera_from_object * Point3::new(x, y, 0.0));
        ImagePoints {
            pixels: p.map(|q| Vector2::new(q.x / q.z, q.y / q.z)),
            depths: p.map(|q| q.z),
        }
    }

    /// Runs from `start` to `goal` (both `camera_from_object`).
    pub fn run(&self, start: &Isometry3<f64>, goal: &Isometry3<f64>) -> FreeCameraRun {
        let unit = Intrinsics {
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            width: 1,
            height: 1,
        };
        let normalized = |mut i: Ibvs| {
            i.space = FeatureSpace::Normalized;
            i
        };
        let desired = self.view(goal);
        let world_from_goal = goal.inverse();
        let mut camera_from_object = *start;
        let mut trajectory = Vec::new();
        for iteration in 0..=self.max_iterations {
            let current = self.view(&camera_from_object);
            let e = Ibvs {
                space: FeatureSpace::Normalized,
                ..Ibvs::default()
            }
            .image_error(&current, &desired, &unit);
            let e2 = e.norm_squared();
            let features = std::array::from_fn(|r| current.pixels[r / 2][r % 2]);
            let behind = current.depths.iter().any(|&z| z.is_nan() || z <= 0.0);
            if e2 < self.stop_e2 || iteration == self.max_iterations || behind || !e2.is_finite() {
                trajectory.push(FreeCameraStep {
                    camera_twist: Vector6::zeros(),
                    features,
                    e2,
                    camera_from_object,
                });
                return FreeCameraRun {
                    iterations: iteration,
                    converged: e2 < self.stop_e2,
                    trajectory,
                };
            }
            let world_from_camera = camera_from_object.inverse();
            let r = world_from_camera.rotation;
            let to_camera = |w: Vector6<f64>| {
                let v = r.inverse() * w.fixed_rows::<3>(0).into_owned();
                let om = r.inverse() * w.fixed_rows::<3>(3).into_owned();
                Vector6::new(v.x, v.y, v.z, om.x, om.y, om.z)
            };
            let twist = match self.law {
                ServoLaw::Ibvs(i) => {
                    normalized(i)
                        .camera_twist(&current, &desired, &unit)
                        .camera_twist
                }
                ServoLaw::Pbvs(p) => to_camera(
                    p.gripper_twist(&pose_error(
                        &world_from_camera,
                        &world_from_goal,
                        p.rotation,
                    ))
                    .0,
                ),
                ServoLaw::Hybrid { pbvs, ibvs } => {
                    let vp = pbvs
                        .gripper_twist(&pose_error(
                            &world_from_camera,
                            &world_from_goal,
                            pbvs.rotation,
                        ))
                        .0;
                    let vi = normalized(ibvs)
                        .camera_twist(&current, &desired, &unit)
                        .camera_twist;
                    let h = world_gripper_twist_from_camera_twist(
                        &world_from_camera,
                        &Isometry3::identity(),
                    );
                    to_camera(vp + h * vi)
                }
            };
            trajectory.push(FreeCameraStep {
                camera_twist: twist,
                features,
                e2,
                camera_from_object,
            });
            camera_from_object = exp_twist(&twist, self.dt_secs).inverse() * camera_from_object;
        }
        unreachable!("the loop returns at max_iterations")
    }
}
