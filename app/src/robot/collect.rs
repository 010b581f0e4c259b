//! `hvs calibrate collect --config robot.toml`: the hand-eye poses on the robot. The arm moves,
//! slowly and inside the joint-limit guard, through poses around its current one from which
//! the camera is predicted to see the whole marker (from where it sees it now and the current
//! hand-eye transform); at each, once the arm is at rest, a fresh frame is taken and the
//! marker's corners and pose recorded with the gripper's pose (forward kinematics of the
//! measured joints). The arm then goes back to where it started. A dry run connects
//! read-only, looks at the marker, plans the poses and prints them: nothing moves, nothing is
//! written.
//!
//! The devices are `hvs robot`'s ([`super::devices`]): the camera is robot.toml's (`"sim"`, the
//! twin's renderer, its arm mirroring the measured joints; `{ ros2 = ... }` or
//! `{ v4l2 = ... }`). Any fault (the arm's state, the guard, the camera, Ctrl-C) stops the arm
//! and ends the collection with nothing written.

use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use hvs_control::kinematics::{ArmJoints, BasePose, MobileManipulator};
use hvs_control::robot::{BaseOdometry, JointState};
use hvs_control::{Error, FaultKind};
use hvs_runtime::{Measured, Rig, sleep_until};
use nalgebra::{Isometry3, Point3};

use super::config::{self, LoadedConfig};
use super::devices::{ConnectOptions, GuardSettings, connect};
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

/// The devices of one collection, moved slice by slice.
struct Mover {
    rig: Rig,
    guard: GuardSettings,
    max_speed: f64,
    interrupt: Arc<AtomicBool>,
    origin: Instant,
    /// Slices passed since `origin`.
    slices: u64,
    /// The odometry frame in the world: its first reading put at the scene's start.
    world_from_odom: BasePose,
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
    if let config::CameraSource::Frames(dir) = &c.camera.source {
        bail!(
            "robot config: [camera] source = {{ frames = \"{}\" }}: recorded frames do not see \
             the arm move; collecting needs a live camera (sim, ros2 or v4l2)",
            dir.display()
        );
    }
    let file = options.out.join(POSES_FILE);
    if !options.dry_run {
        crate::frames::check_new_file(&file, options.force)?;
    }
    let connected = connect(
        loaded,
        ConnectOptions {
            dry_run: options.dry_run,
            speed_scale: c.safety.max_speed_scale,
            power_on: false,
            unlock_protective_stop: false,
        },
    )?;
    let model = connected.model.clone();
    let q0 = ArmJoints::from(connected.start_q);
    let mut rig = connected.rig;
    let origin = Instant::now();
    rig.arm.set_epoch(origin);
    rig.camera.set_epoch(origin);
    let source = rig.camera.driver();
    let (intrinsics, distortion) = (rig.camera.intrinsics(), rig.camera.distortion());
    // The simulator's own mount is the truth only when its renderer made the frames.
    let simulated = c.camera.source == config::CameraSource::Sim;
    let urdf_gripper_from_camera =
        model.flange_from_gripper().inverse() * model.flange_from_camera();
    let gripper_from_camera = c
        .camera
        .hand_eye
        .as_ref()
        .map_or(urdf_gripper_from_camera, |h| {
            h.camera_from_gripper().inverse()
        });
    let speed_limit = connected
        .joint_speed_limits
        .iter()
        .fold(f64::INFINITY, |a, &b| a.min(b));
    let first_odometry = rig.base.odometry().map_err(anyhow::Error::from)?;
    let mut mover = Mover {
        world_from_odom: rig.start_base.compose(&first_odometry.pose.inverse()),
        rig,
        guard: connected.guard,
        max_speed: options.max_joint_speed.min(speed_limit),
        interrupt,
        origin,
        slices: 0,
        intrinsics,
        distortion,
    };
    writeln!(
        out,
        "hvs calibrate collect: {} poses, the UR at {}{}, frames from the {source}, joints at \
         most {:.2} rad/s",
        options.poses,
        connected.arm_address,
        if options.dry_run { " (dry run)" } else { "" },
        mover.max_speed
    )?;
    let result = mover.collect(
        &model,
        q0,
        &gripper_from_camera,
        options,
        simulated.then_some(&urdf_gripper_from_camera),
        &file,
        out,
    );
    let _ = mover.rig.arm.stop_arm();
    // Dropping the rig closes the devices.
    result
}

impl Mover {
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
            let q = self.state_at_rest()?.positions;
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
    fn state(&self) -> anyhow::Result<JointState> {
        self.rig.arm.joint_state().map_err(anyhow::Error::from)
    }

    /// The state of the arm at rest, before it is commanded: a stale one (this process kept
    /// from running, say by a long frame) is waited out for up to [`FRAME_TIMEOUT_SECS`]; any
    /// other fault is one.
    fn state_at_rest(&self) -> anyhow::Result<JointState> {
        let deadline = Instant::now() + Duration::from_secs_f64(FRAME_TIMEOUT_SECS);
        loop {
            match self.rig.arm.joint_state() {
                Err(Error::Device(f))
                    if f.kind == FaultKind::Stale && Instant::now() < deadline =>
                {
                    std::thread::sleep(Duration::from_millis(2));
                }
                r => return r.map_err(anyhow::Error::from),
            }
        }
    }

    /// Waits for the next slice, then reads the arm and the base and passes the slice in the
    /// twin (its arm mirroring the measured joints, its camera exposing the frames due).
    fn slice(&mut self) -> anyhow::Result<()> {
        self.slices += 1;
        let t = self.slices as f64 * SLICE_SECS;
        let deadline = (self.origin + Duration::from_secs_f64(t)).max(Instant::now());
        if !sleep_until(Some(&self.interrupt), deadline) {
            bail!("interrupted (Ctrl-C, SIGTERM or SIGHUP): the arm stopped, nothing written");
        }
        let joints = self.state()?;
        let odometry = self.rig.base.odometry().map_err(anyhow::Error::from)?;
        if let Some(plant) = &mut self.rig.plant {
            let odometry = BaseOdometry {
                pose: self.world_from_odom.compose(&odometry.pose),
                ..odometry
            };
            plant
                .advance(SLICE_SECS, Some(&Measured { joints, odometry }), false)
                .map_err(anyhow::Error::from)?;
            plant.begin_period(t).map_err(anyhow::Error::from)?;
        }
        Ok(())
    }

    /// Moves the arm to `target` in a straight line in joint space at most `max_speed`, stops
    /// it, and lets it rest [`SETTLE_SECS`].
    fn move_to(&mut self, target: &ArmJoints) -> anyhow::Result<()> {
        let start = Instant::now();
        let far = (target - self.state_at_rest()?.positions).amax();
        let limit = Duration::from_secs_f64(10.0 + 3.0 * far / self.max_speed);
        loop {
            let state = self.state()?;
            let err = target - state.positions;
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
            // The guard refuses a command towards a limit, and stops the arm in its place.
            self.rig
                .arm
                .command_joint_velocities(&(err * scale))
                .map_err(anyhow::Error::from)?;
            self.slice()?;
        }
        self.rig.arm.stop_arm().map_err(anyhow::Error::from)?;
        let rest = Instant::now() + Duration::from_secs_f64(SETTLE_SECS);
        while Instant::now() < rest {
            self.slice()?;
        }
        Ok(())
    }

    /// A frame taken now (the arm at rest: one exposed from now on), and the marker in it.
    fn look(&mut self) -> anyhow::Result<Observation> {
        let since = self.slices as f64 * SLICE_SECS;
        let deadline = Instant::now() + Duration::from_secs_f64(FRAME_TIMEOUT_SECS);
        // The frames already there are older.
        while self
            .rig
            .camera
            .latest_frame()
            .map_err(anyhow::Error::from)?
            .is_some()
        {}
        let frame = loop {
            self.slice()?;
            if let Some(f) = self
                .rig
                .camera
                .latest_frame()
                .map_err(anyhow::Error::from)?
                && f.stamp_secs >= since - 1e-9
            {
                break f;
            }
            if Instant::now() >= deadline {
                bail!(
                    "{}: no frame within {FRAME_TIMEOUT_SECS} s",
                    self.rig.camera.driver()
                );
            }
        };
        calibrate::observe(&frame.image, &self.intrinsics, self.distortion.as_ref())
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
    guard: &GuardSettings,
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
        let model = hvs_sim::robot_model().unwrap();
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
        let guard = GuardSettings {
            limits: [[-6.0, 6.0]; hvs_control::kinematics::ARM_DOF],
            margin_rad: 0.05,
            lookahead_secs: 0.2,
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
