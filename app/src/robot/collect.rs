//! `hvs calibrate collect --config robot.toml`: the hand-eye poses on the robot. The UR moves,
//! slowly and inside the joint-limit guard, through poses around its current one from which
//! the camera is predicted to see the whole marker (from where it sees it now and the current
//! hand-eye transform); at each, once the arm is at rest, a fresh frame is taken and the
//! marker's corners and pose recorded with the gripper's pose (forward kinematics of the
//! measured joints). The arm then goes back to where it started. A dry run connects
//! read-only, looks at the marker, plans the poses and prints them: nothing moves, nothing is
//! written.
//!
//! The camera is robot.toml's: `"sim"` (the local world, its arm mirroring the UR's measured
//! joints), `{ ros2 = ... }` or `{ v4l2 = ... }`. Any fault (the arm's state, the guard, the
//! camera, Ctrl-C) stops the arm and ends the collection with nothing written.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use hvs_control::kinematics::{ARM_DOF, ArmJoints, MobileManipulator};
use hvs_hardware::ur::UrArm;
use hvs_sim::{SimCamera, SimWorld};
use nalgebra::{Isometry3, Point3};

use super::sources::{RosCameraLink, V4l2Link, connect_camera};
use super::stack::{check_start, connect_arm, joint_guard};
use super::{JointGuard, LoadedConfig, StopKind, config, mirror_arm, sleep_until};
use crate::calibrate::{self, Observation, POSES_FILE};

/// The fastest a joint may move while collecting (rad/s).
pub const MAX_COLLECT_SPEED: f64 = 0.5;
/// The control slice of the moves (s).
const SLICE_SECS: f64 = 0.01;
/// A move has arrived when every joint is this close to its target (rad).
const ARRIVED_RAD: f64 = 1e-3;
/// The time the arm rests before a frame is taken (s): motion blur and the arm's ringing gone.
const SETTLE_SECS: f64 = 0.5;
/// The longest a frame may take to come after the arm came to rest (s).
const FRAME_TIMEOUT_SECS: f64 = 2.0;
/// The gain of the moves (1/s) before the speed limit.
const MOVE_GAIN: f64 = 4.0;

/// How to collect.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectOptions {
    /// Poses to record (3 to 200).
    pub poses: usize,
    /// The fastest a joint moves (rad/s, at most [`MAX_COLLECT_SPEED`]; also at most the
    /// arm's limits times `[safety] max_speed_scale`).
    pub max_joint_speed: f64,
    /// Connect read-only, plan, print; move nothing, write nothing.
    pub dry_run: bool,
    /// The output directory.
    pub out: PathBuf,
    /// Overwrite `DIR/hand_eye_poses.json`.
    pub force: bool,
    /// The seed of the pose plan.
    pub seed: u64,
}

/// Where the frames come from.
enum Eye {
    /// The local world's renderer.
    Sim,
    /// A ROS 2 topic (with `publish_sim`, the local renderer's frames through it).
    Ros2(Box<RosCameraLink>),
    /// A V4L2 camera.
    V4l2(Box<V4l2Link>),
}

/// The arm, the local world mirroring it and the camera, for one collection.
struct Rig {
    arm: UrArm,
    world: SimWorld,
    local: SimCamera,
    eye: Eye,
    guard: JointGuard,
    stale_after: Duration,
    max_speed: f64,
    steps_per_slice: usize,
    interrupt: Arc<AtomicBool>,
    clock: Instant,
    intrinsics: Intrinsics,
    distortion: Option<Distortion>,
}

/// Runs `hvs calibrate collect --config`.
pub fn collect(
    loaded: &LoadedConfig,
    options: &CollectOptions,
    interrupt: Arc<AtomicBool>,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let c = &loaded.config;
    if !(3..=200).contains(&options.poses) {
        bail!("--poses {}: must be 3 to 200", options.poses);
    }
    let v = options.max_joint_speed;
    if !(v.is_finite() && v > 0.0 && v <= MAX_COLLECT_SPEED) {
        bail!("--max-joint-speed {v}: must be in (0, {MAX_COLLECT_SPEED}] rad/s");
    }
    let file = options.out.join(POSES_FILE);
    if !options.dry_run {
        crate::frames::check_new_file(&file, options.force)?;
    }
    let model = crate::batch::model()?;
    let (arm, state, addr) = connect_arm(c, &model, options.dry_run, c.safety.max_speed_scale)?;
    let guard = joint_guard(c, &model);
    check_start(&guard, &state.actual_q, &addr)?;
    let q0 = ArmJoints::from(state.actual_q);
    let mut scenario = loaded.scenario.clone();
    scenario.robot.joints = state.actual_q;
    let world = SimWorld::new(&scenario)?;
    let local = SimCamera::new(&world)?;
    let (intrinsics, distortion) = {
        use hvs_control::robot::Camera;
        (local.intrinsics(), local.distortion())
    };
    let stale_frame_s = c.safety.stale_frame_periods * scenario.servo.period;
    let clock = Instant::now();
    let (eye, source) = match &c.camera.source {
        config::CameraSource::Sim => (Eye::Sim, "the simulator's renderer".to_string()),
        config::CameraSource::Ros2(topic) => (
            Eye::Ros2(Box::new(connect_camera(
                &c.camera,
                topic,
                &local,
                stale_frame_s,
            )?)),
            format!("ROS 2 topic {topic}"),
        ),
        config::CameraSource::V4l2(v) => {
            let link = V4l2Link::open(
                &v.driver_config(intrinsics.width, intrinsics.height)?,
                intrinsics,
                distortion,
                clock,
            )?;
            (
                Eye::V4l2(Box::new(link)),
                format!("V4L2 {}", v.device.display()),
            )
        }
        config::CameraSource::Frames(dir) => bail!(
            "robot config: [camera] source = {{ frames = \"{}\" }}: recorded frames do not see \
             the arm move; collecting needs a live camera (sim, ros2 or v4l2)",
            dir.display()
        ),
    };
    // The simulator's own mount is the truth only when its renderer made the frames.
    let simulated = match &eye {
        Eye::Sim => true,
        Eye::Ros2(_) => c.camera.publish_sim,
        Eye::V4l2(_) => false,
    };
    let urdf_gripper_from_camera =
        model.flange_from_gripper().inverse() * model.flange_from_camera();
    let gripper_from_camera = c
        .camera
        .hand_eye
        .as_ref()
        .map_or(urdf_gripper_from_camera, |h| {
            h.camera_from_gripper().inverse()
        });
    let speed_limit = arm
        .config()
        .joint_speed_limits
        .iter()
        .fold(f64::INFINITY, |a, &b| a.min(b));
    let mut rig = Rig {
        arm,
        world,
        local,
        eye,
        guard,
        stale_after: Duration::from_secs_f64(c.safety.stale_state_s),
        max_speed: options.max_joint_speed.min(speed_limit),
        steps_per_slice: ((SLICE_SECS * scenario.physics.rate_hz).round() as usize).max(1),
        interrupt,
        clock,
        intrinsics,
        distortion,
    };
    writeln!(
        out,
        "hvs calibrate collect: {} poses, the UR at {addr}{}, frames from {source}, joints at \
         most {:.2} rad/s",
        options.poses,
        if options.dry_run { " (dry run)" } else { "" },
        rig.max_speed
    )?;
    let result = rig.collect(
        &model,
        q0,
        &gripper_from_camera,
        options,
        simulated.then_some(&urdf_gripper_from_camera),
        &file,
        out,
    );
    if !options.dry_run {
        let _ = rig.arm.stop();
    }
    rig.arm.close();
    result
}

impl Rig {
    #[allow(clippy::too_many_arguments)]
    fn collect(
        &mut self,
        model: &MobileManipulator,
        q0: ArmJoints,
        gripper_from_camera: &Isometry3<f64>,
        options: &CollectOptions,
        truth: Option<&Isometry3<f64>>,
        file: &std::path::Path,
        out: &mut dyn Write,
    ) -> anyhow::Result<()> {
        let first = self.look().context(
            "at the arm's current joints: move the arm so that the camera sees the whole \
             marker, 0.4 to 2 m away",
        )?;
        let base_from_target =
            model.arm_base_from_gripper(&q0) * gripper_from_camera * first.camera_from_target;
        writeln!(
            out,
            "  the marker at {:.3} m, reprojection {:.3} px",
            first.camera_from_target.translation.vector.norm(),
            first.reprojection_rms_px
        )?;
        let plan = plan_poses(
            model,
            &q0,
            &self.guard,
            &base_from_target,
            gripper_from_camera,
            &self.intrinsics,
            options.poses,
            options.seed,
        )?;
        let seconds: f64 = std::iter::once(&q0)
            .chain(&plan)
            .zip(plan.iter().chain(std::iter::once(&q0)))
            // The cruise, the approach on the gain to within ARRIVED_RAD, the rest, a frame.
            .map(|(a, b)| {
                let far = (b - a).amax();
                let cruise = far / self.max_speed;
                let tail = (self.max_speed / MOVE_GAIN / ARRIVED_RAD).max(1.0).ln() / MOVE_GAIN;
                cruise + tail + SETTLE_SECS + 0.1
            })
            .sum();
        if options.dry_run {
            for (i, q) in plan.iter().enumerate() {
                writeln!(
                    out,
                    "  pose {:>2}: joints {:?} (at most {:.3} rad from the start)",
                    i + 1,
                    q.iter()
                        .map(|x| (x * 1e4).round() / 1e4)
                        .collect::<Vec<_>>(),
                    (q - q0).amax()
                )?;
            }
            writeln!(
                out,
                "dry run: nothing moved, nothing written; the collection would take about \
                 {seconds:.0} s"
            )?;
            return Ok(());
        }
        writeln!(out, "  about {seconds:.0} s; Ctrl-C stops the arm")?;
        let mut records = Vec::new();
        for (i, target) in plan.iter().enumerate() {
            self.move_to(target)?;
            let seen = match self.look() {
                Ok(seen) => seen,
                Err(e) => {
                    writeln!(out, "  pose {:>2}: skipped: {e:#}", i + 1)?;
                    continue;
                }
            };
            let q = ArmJoints::from(self.state_at_rest()?.actual_q);
            records.push(seen.record(&model.arm_base_from_gripper(&q), &q));
            writeln!(
                out,
                "  pose {:>2}: marker at {:.3} m, reprojection {:.3} px",
                i + 1,
                seen.camera_from_target.translation.vector.norm(),
                seen.reprojection_rms_px
            )?;
        }
        writeln!(out, "  back to the start")?;
        self.move_to(&q0)?;
        if records.len() < 3 {
            bail!(
                "the marker was seen at {} of {} poses: too few to calibrate (nothing written)",
                records.len(),
                plan.len()
            );
        }
        calibrate::write_poses(file, &self.intrinsics, records, truth, out)
    }

    /// The arm's state with the checks of `hvs robot` (a dry run's: no program runs).
    fn state(&self) -> anyhow::Result<hvs_hardware::ur::ArmState> {
        let dry_run = self.arm.config().read_only;
        super::stack::checked_state(&self.arm, dry_run, self.stale_after)
            .map_err(|(_, why)| anyhow::anyhow!("{why}"))
    }

    /// The state of the arm at rest, before it is commanded: a stale one (this process kept
    /// from running, say by a long frame) is waited out for up to [`FRAME_TIMEOUT_SECS`]; any
    /// other fault is one.
    fn state_at_rest(&self) -> anyhow::Result<hvs_hardware::ur::ArmState> {
        let deadline = Instant::now() + Duration::from_secs_f64(FRAME_TIMEOUT_SECS);
        loop {
            let dry_run = self.arm.config().read_only;
            match super::stack::checked_state(&self.arm, dry_run, self.stale_after) {
                Err((StopKind::StaleState, _)) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(2));
                }
                r => return r.map_err(|(_, why)| anyhow::anyhow!("{why}")),
            }
        }
    }

    /// One control slice: mirrors the UR's measured joints in the local world and steps it.
    fn mirror(&mut self, state: &hvs_hardware::ur::ArmState) {
        mirror_arm(&mut self.world, state);
        for _ in 0..self.steps_per_slice {
            self.world.step();
        }
    }

    fn sleep_slice(&self, deadline: Instant) -> anyhow::Result<()> {
        sleep_until(&self.interrupt, deadline)
            .map_err(|(_, why)| anyhow::anyhow!("{why}: the arm stopped, nothing written"))
    }

    /// Moves the arm to `target` in a straight line in joint space at most `max_speed`, stops
    /// it, and lets it rest [`SETTLE_SECS`].
    fn move_to(&mut self, target: &ArmJoints) -> anyhow::Result<()> {
        let start = Instant::now();
        let far = (target - ArmJoints::from(self.state_at_rest()?.actual_q)).amax();
        let limit = Duration::from_secs_f64(10.0 + 3.0 * far / self.max_speed);
        let mut deadline = Instant::now();
        loop {
            let state = self.state()?;
            let err = target - ArmJoints::from(state.actual_q);
            if err.amax() < ARRIVED_RAD {
                break;
            }
            if start.elapsed() > limit {
                bail!(
                    "the arm did not reach its pose within {:.0} s ({:.4} rad off)",
                    limit.as_secs_f64(),
                    err.amax()
                );
            }
            let scale = MOVE_GAIN.min(self.max_speed / err.amax());
            let qd: [f64; ARM_DOF] = std::array::from_fn(|j| err[j] * scale);
            if let Some(why) = self.guard.check(&state.actual_q, &qd) {
                bail!("{why}");
            }
            self.arm
                .command_speeds(&qd)
                .map_err(|e| anyhow::anyhow!("UR arm: {e}"))?;
            self.mirror(&state);
            deadline += Duration::from_secs_f64(SLICE_SECS);
            self.sleep_slice(deadline)?;
        }
        self.arm
            .stop()
            .map_err(|e| anyhow::anyhow!("UR arm: {e}"))?;
        let rest = Instant::now() + Duration::from_secs_f64(SETTLE_SECS);
        while Instant::now() < rest {
            let state = self.state()?;
            self.mirror(&state);
            deadline += Duration::from_secs_f64(SLICE_SECS);
            self.sleep_slice(deadline.max(Instant::now()))?;
        }
        Ok(())
    }

    /// A frame taken now (the arm at rest), and the marker in it.
    fn look(&mut self) -> anyhow::Result<Observation> {
        let now = Instant::now();
        let camera_err = |(_, why): (StopKind, String)| anyhow::anyhow!("{why}");
        let image = match &mut self.eye {
            Eye::Sim => {
                use hvs_control::robot::Camera;
                self.local.capture(&self.world)?;
                self.local
                    .latest_frame()?
                    .context("the simulated camera gave no frame")?
                    .image
            }
            Eye::Ros2(link) => {
                let before = link.camera.frames_received();
                if link.publishes_sim() {
                    self.local.capture(&self.world)?;
                }
                link.pass_on(&mut self.local, f64::INFINITY)
                    .map_err(camera_err)?;
                let deadline = now + Duration::from_secs_f64(FRAME_TIMEOUT_SECS);
                while link.camera.frames_received() <= before {
                    if Instant::now() >= deadline {
                        bail!(
                            "ROS 2 camera {}: no frame within {FRAME_TIMEOUT_SECS} s",
                            link.camera.topic()
                        );
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
                link.camera
                    .latest_frame()
                    .map_err(|e| anyhow::anyhow!("ROS 2 camera: {e}"))?
                    .context("the ROS 2 camera's frame was already taken")?
                    .image
            }
            Eye::V4l2(link) => {
                let since = now.saturating_duration_since(self.clock).as_secs_f64();
                link.frame_after(since, Duration::from_secs_f64(FRAME_TIMEOUT_SECS))
                    .map_err(camera_err)?
                    .image
            }
        };
        calibrate::observe(&image, &self.intrinsics, self.distortion.as_ref())
    }
}

/// Poses around `q0` from which the camera is predicted to see the whole marker
/// (`base_from_target`: the marker's pose as seen from the start), 0.25 to 3 m away, facing
/// it within 60°, inside the guard's limits with twice its margin, each at least 0.04 rad (on
/// some joint) from the others; ordered by a nearest-neighbour tour from `q0`.
#[allow(clippy::too_many_arguments)]
fn plan_poses(
    model: &MobileManipulator,
    q0: &ArmJoints,
    guard: &JointGuard,
    base_from_target: &Isometry3<f64>,
    gripper_from_camera: &Isometry3<f64>,
    k: &Intrinsics,
    n: usize,
    seed: u64,
) -> anyhow::Result<Vec<ArmJoints>> {
    let mut uniform = calibrate::uniform_source(seed ^ 0x5eed_0fca_1b00);
    let corners = calibrate::target_corners();
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let margin = 0.05 * w.min(h);
    let sees = |q: &ArmJoints| {
        let camera_from_target =
            (model.arm_base_from_gripper(q) * gripper_from_camera).inverse() * base_from_target;
        let facing = (camera_from_target.rotation * nalgebra::Vector3::z())
            .z
            .abs();
        let range = camera_from_target.translation.vector.norm();
        facing > 0.5
            && (0.25..=3.0).contains(&range)
            && corners.iter().all(|c| {
                let p = camera_from_target * Point3::new(c.x, c.y, 0.0);
                let px = k.project(&p);
                p.z > 0.1
                    && px.x >= margin
                    && px.y >= margin
                    && px.x <= w - 1.0 - margin
                    && px.y <= h - 1.0 - margin
            })
    };
    let inside = |q: &ArmJoints| {
        guard.limits.iter().zip(q.iter()).all(|([lo, hi], q)| {
            *q > lo + 2.0 * guard.margin_rad && *q < hi - 2.0 * guard.margin_rad
        })
    };
    let mut chosen: Vec<ArmJoints> = Vec::new();
    let mut tries = 0;
    while chosen.len() < n {
        tries += 1;
        if tries > 500 * n {
            bail!(
                "only {} of {n} poses around the arm's current joints keep the marker in view: \
                 bring the camera closer to the marker or face it squarely",
                chosen.len()
            );
        }
        let q = q0 + ArmJoints::from_fn(|i, _| calibrate::POSE_SPREAD_RAD[i] * uniform());
        if inside(&q) && sees(&q) && chosen.iter().all(|c| (c - q).amax() > 0.04) {
            chosen.push(q);
        }
    }
    let mut tour = Vec::with_capacity(n);
    let mut at = *q0;
    while !chosen.is_empty() {
        let (i, _) = chosen
            .iter()
            .enumerate()
            .map(|(i, q)| (i, (q - at).amax()))
            .fold(
                (0, f64::INFINITY),
                |best, x| if x.1 < best.1 { x } else { best },
            );
        at = chosen.swap_remove(i);
        tour.push(at);
    }
    Ok(tour)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn planned_poses_see_the_marker_stay_inside_the_limits_and_differ() {
        let model = crate::batch::model().unwrap();
        let s = hvs_sim::Scenario::default();
        let q0 = ArmJoints::from(s.goal.joints);
        let gripper_from_camera =
            model.flange_from_gripper().inverse() * model.flange_from_camera();
        // The marker 0.8 m in front of the camera, facing it.
        let camera_from_target = Isometry3::translation(0.0, 0.0, 0.8)
            * nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Vector3::x_axis(),
                std::f64::consts::PI,
            );
        let base_from_target =
            model.arm_base_from_gripper(&q0) * gripper_from_camera * camera_from_target;
        let guard = JointGuard {
            limits: [[-6.0, 6.0]; ARM_DOF],
            margin_rad: 0.05,
            lookahead_s: 0.2,
        };
        let k = s.intrinsics();
        let plan = plan_poses(
            &model,
            &q0,
            &guard,
            &base_from_target,
            &gripper_from_camera,
            &k,
            15,
            1,
        )
        .unwrap();
        assert_eq!(plan.len(), 15);
        for (i, a) in plan.iter().enumerate() {
            for (j, s) in calibrate::POSE_SPREAD_RAD.iter().enumerate() {
                assert!((a[j] - q0[j]).abs() <= *s + 1e-12);
            }
            for b in &plan[i + 1..] {
                assert!((a - b).amax() > 0.04);
            }
        }
        // Too narrow a view: the marker is beside the image: no plan, and the reason.
        let beside = Isometry3::translation(3.0, 0.0, 0.8) * camera_from_target.rotation;
        let e = plan_poses(
            &model,
            &q0,
            &guard,
            &(model.arm_base_from_gripper(&q0) * gripper_from_camera * beside),
            &gripper_from_camera,
            &k,
            15,
            1,
        )
        .unwrap_err();
        assert!(e.to_string().contains("keep the marker in view"), "{e}");
    }
}
