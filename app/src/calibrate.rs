//! `hvs calibrate`: hand-eye calibration, the camera's mount on the gripper.
//!
//! - `collect --sim [SCENARIO] --poses N --out DIR`: the arm moves (slowly, within its speed
//!   limits) through N poses from which the camera sees the whole marker, and at each records
//!   the gripper's pose in the arm's base frame (forward kinematics of the measured joints), the
//!   marker's 16 corners in the image and the marker's planar pose: `DIR/hand_eye_poses.json`.
//! - `hand-eye DIR [--method tsai|park|daniilidis] [--json]`: solves AX = XB in closed form,
//!   refines on the corners' reprojection error, reports the residual of every pose and the
//!   transform's uncertainty, and writes `DIR/hand_eye.toml` (the form `robot.toml` reads).

use std::io::Write;
use std::path::Path;

use anyhow::{Context, bail};
use hvs_control::calibration::{
    HandEyeMethod, HandEyeSample, RefinementView, mean_pose, refine_hand_eye, solve_hand_eye,
};
use hvs_control::camera::Intrinsics;
use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::{Arm, Camera};
use hvs_control::so3::theta_u;
use hvs_control::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};
use hvs_sim::{Scenario, SimCamera, SimWorld};
use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector2};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::frames::check_new_file;

/// The poses file `collect` writes and `hand-eye` reads.
pub const POSES_FILE: &str = "hand_eye_poses.json";
/// The result `hand-eye` writes.
pub const RESULT_FILE: &str = "hand_eye.toml";

/// One recorded pose.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PoseRecord {
    /// The measured arm joints (rad).
    pub joints: [f64; 6],
    /// The gripper in the arm's base frame (4x4, rows).
    pub base_from_gripper: [[f64; 4]; 4],
    /// The marker in the camera frame, from its 16 corners (4x4, rows).
    pub camera_from_target: [[f64; 4]; 4],
    /// The 16 corners detected (px), squares in marker order.
    pub corners_px: Vec<[f64; 2]>,
}

/// `hand_eye_poses.json`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PosesFile {
    /// `[fx, fy, cx, cy, width, height]` of the camera that saw them.
    pub intrinsics: [f64; 6],
    /// The 16 corners of the marker in its own frame (m), the order of `corners_px`.
    pub target_corners_m: Vec<[f64; 2]>,
    /// The poses.
    pub poses: Vec<PoseRecord>,
    /// The simulator's true `gripper_from_camera` (absent on a real robot).
    pub true_gripper_from_camera: Option<[[f64; 4]; 4]>,
}

pub(crate) fn rows(iso: &Isometry3<f64>) -> [[f64; 4]; 4] {
    let m = iso.to_homogeneous();
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// A 4x4 of rows as an isometry (its rotation orthonormalized); errors name what is wrong.
fn isometry(rows: &[[f64; 4]; 4], what: &str) -> anyhow::Result<Isometry3<f64>> {
    let m = Matrix4::from_fn(|r, c| rows[r][c]);
    if !m.iter().all(|x| x.is_finite()) {
        bail!("{what} is not finite");
    }
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    if (r * r.transpose() - nalgebra::Matrix3::identity()).amax() > 1e-6 || r.determinant() < 0.0 {
        bail!("{what} is not a rigid transform (its rotation is not orthonormal)");
    }
    Ok(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r)),
    ))
}

/// Runs `hvs calibrate collect --sim`.
pub fn collect_sim(
    scenario: &Scenario,
    poses: usize,
    dir: &Path,
    force: bool,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    if !(3..=200).contains(&poses) {
        bail!("--poses {poses}: must be 3 to 200");
    }
    let file = dir.join(POSES_FILE);
    check_new_file(&file, force)?;
    // The base 1.6 m in front of the marker, facing it; the arm at the grasp configuration's
    // joints (the camera pitched up at the board), then varied.
    let mut s = scenario.clone();
    let [mx, my, _] = s.marker.centre;
    let normal = s.marker.yaw;
    let back = 1.6;
    s.robot.base = [
        mx + back * normal.cos(),
        my + back * normal.sin(),
        normal + std::f64::consts::PI,
    ];
    s.robot.joints = s.goal.joints;
    s.validate()?;
    let mut world = SimWorld::new(&s)?;
    let mut camera = SimCamera::new(&world)?;
    let model = world.model().clone();
    let k = s.intrinsics();
    let mut uniform = uniform_source(0x5eed);
    let nominal = ArmJoints::from(s.goal.joints);
    let mut records = Vec::new();
    let mut tries = 0;
    writeln!(out, "hvs calibrate collect: {poses} poses on the simulator")?;
    while records.len() < poses {
        tries += 1;
        if tries > 50 * poses {
            bail!("found only {} poses that see the marker", records.len());
        }
        let q = nominal + ArmJoints::from_fn(|i, _| POSE_SPREAD_RAD[i] * uniform());
        let mut probe = s.clone();
        probe.robot.joints = q.into();
        if !probe.marker_in_view_at_start(&model) {
            continue;
        }
        // Move there at most 0.3 rad/s per joint, then settle.
        for _ in 0..20_000 {
            let now = world.joint_state()?.positions;
            let err = q - now;
            if err.amax() < 2e-4 {
                break;
            }
            let rate = err.map(|e| (3.0 * e).clamp(-0.3, 0.3));
            world.command_joint_velocities(&rate)?;
            world.step();
        }
        world.command_joint_velocities(&ArmJoints::zeros())?;
        world.step_for(0.3);
        camera.capture(&world)?;
        let Some(frame) = camera.latest_frame()? else {
            continue;
        };
        let Ok(seen) = observe(&frame.image, &k, camera.distortion().as_ref()) else {
            continue;
        };
        let joints = world.joint_state()?.positions;
        records.push(seen.record(&model.arm_base_from_gripper(&joints), &joints));
        writeln!(
            out,
            "  pose {:>2}: reprojection {:.3} px",
            records.len(),
            seen.reprojection_rms_px
        )?;
    }
    let truth = model.flange_from_gripper().inverse() * model.flange_from_camera();
    write_poses(&file, &k, records, Some(&truth), out)
}

/// How far from the nominal joints the poses of a collection go, per joint (rad): the
/// shoulder and elbow little (the camera's position), the wrists more (its orientation, which
/// is what a hand-eye calibration needs to vary).
pub(crate) const POSE_SPREAD_RAD: [f64; 6] = [0.12, 0.1, 0.1, 0.25, 0.25, 0.4];

/// Uniform numbers in [-1, 1) from `seed` (a 64-bit LCG): the poses of a collection.
pub(crate) fn uniform_source(seed: u64) -> impl FnMut() -> f64 {
    let mut rng = seed;
    move || {
        rng = rng
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// The 16 corners of the marker in its own frame (m), squares in marker order.
pub(crate) fn target_corners() -> Vec<Vector2<f64>> {
    let marker = MarkerModel::default();
    (0..4).flat_map(|i| marker.square_corners(i)).collect()
}

/// One view of the marker.
#[derive(Debug, Clone)]
pub(crate) struct Observation {
    /// Its 16 corners (px), undistorted when the camera has lens distortion.
    pub corners: [Vector2<f64>; 16],
    /// Its pose from them.
    pub camera_from_target: Isometry3<f64>,
    /// The pose's reprojection error (px RMS).
    pub reprojection_rms_px: f64,
}

impl Observation {
    /// The record of this view with the gripper at `base_from_gripper`, joints `q`.
    pub fn record(&self, base_from_gripper: &Isometry3<f64>, q: &ArmJoints) -> PoseRecord {
        PoseRecord {
            joints: (*q).into(),
            base_from_gripper: rows(base_from_gripper),
            camera_from_target: rows(&self.camera_from_target),
            corners_px: self.corners.iter().map(|c| [c.x, c.y]).collect(),
        }
    }
}

/// Finds the whole marker in `image` and its pose (the corners undistorted first when the
/// camera has `distortion`).
pub(crate) fn observe(
    image: &image::GrayImage,
    k: &Intrinsics,
    distortion: Option<&hvs_control::distortion::Distortion>,
) -> anyhow::Result<Observation> {
    let marker = MarkerModel::default();
    let found = detect(image, &marker, &DetectorConfig::default())
        .map_err(|e| anyhow::anyhow!("the marker is not found: {e}"))?;
    let seen: Vec<Vector2<f64>> = found.all_corners().copied().collect();
    let mut corners: [Vector2<f64>; 16] = seen
        .try_into()
        .map_err(|_| anyhow::anyhow!("the marker is only partly visible"))?;
    if let Some(d) = distortion {
        corners = d
            .undistort_pixels(k, &corners)
            .context("a corner lies where the lens model does not invert")?;
    }
    let pose = solve_planar_pose(
        &target_corners(),
        &corners,
        k,
        None,
        &PoseSettings::default(),
    )?;
    Ok(Observation {
        corners,
        camera_from_target: pose.camera_from_marker,
        reprojection_rms_px: pose.reprojection_rms_px,
    })
}

/// Writes `hand_eye_poses.json` (creating its directory).
pub(crate) fn write_poses(
    file: &Path,
    k: &Intrinsics,
    poses: Vec<PoseRecord>,
    truth: Option<&Isometry3<f64>>,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let data = PosesFile {
        intrinsics: [
            k.fx,
            k.fy,
            k.cx,
            k.cy,
            f64::from(k.width),
            f64::from(k.height),
        ],
        target_corners_m: target_corners().iter().map(|c| [c.x, c.y]).collect(),
        poses,
        true_gripper_from_camera: truth.map(rows),
    };
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(file, serde_json::to_string_pretty(&data)?)
        .with_context(|| format!("cannot write {}", file.display()))?;
    writeln!(out, "wrote {}", file.display())?;
    Ok(())
}

/// The solved and refined transform.
#[derive(Debug, Clone)]
pub struct HandEyeResult {
    /// The closed form of each method.
    pub closed_forms: Vec<(HandEyeMethod, Isometry3<f64>)>,
    /// The refinement (started from the chosen method's closed form).
    pub refined: hvs_control::calibration::RefinedHandEye,
    /// The truth, when the poses came from the simulator.
    pub truth: Option<Isometry3<f64>>,
}

/// Reads `DIR/hand_eye_poses.json` and solves it.
pub fn solve_dir(dir: &Path, method: HandEyeMethod) -> anyhow::Result<HandEyeResult> {
    let file = dir.join(POSES_FILE);
    let text = std::fs::read_to_string(&file)
        .with_context(|| format!("cannot read {}", file.display()))?;
    let data: PosesFile = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a hand-eye poses file", file.display()))?;
    let [fx, fy, cx, cy, w, h] = data.intrinsics;
    let k = Intrinsics::new(fx, fy, cx, cy, w as u32, h as u32)
        .with_context(|| format!("{}: bad intrinsics", file.display()))?;
    let mut samples = Vec::new();
    let mut views = Vec::new();
    let target: Vec<Point3<f64>> = data
        .target_corners_m
        .iter()
        .map(|c| Point3::new(c[0], c[1], 0.0))
        .collect();
    for (i, p) in data.poses.iter().enumerate() {
        let at = |what: &str| format!("{}: pose {} {what}", file.display(), i + 1);
        let base_from_gripper = isometry(&p.base_from_gripper, &at("base_from_gripper"))?;
        let camera_from_target = isometry(&p.camera_from_target, &at("camera_from_target"))?;
        if p.corners_px.len() != target.len() {
            bail!(
                "{}",
                at(&format!(
                    "has {} corners, {} expected",
                    p.corners_px.len(),
                    target.len()
                ))
            );
        }
        samples.push(HandEyeSample {
            base_from_gripper,
            camera_from_target,
        });
        views.push(RefinementView {
            base_from_gripper,
            target_points: target.clone(),
            image_points: p
                .corners_px
                .iter()
                .map(|c| Vector2::new(c[0], c[1]))
                .collect(),
        });
    }
    let closed_forms = HandEyeMethod::ALL
        .iter()
        .map(|&m| solve_hand_eye(&samples, m).map(|x| (m, x)))
        .collect::<Result<Vec<_>, _>>()
        .with_context(|| format!("{}: cannot solve", file.display()))?;
    let start = closed_forms
        .iter()
        .find(|(m, _)| *m == method)
        .map(|(_, x)| *x)
        .context("no closed form")?;
    let targets: Vec<Isometry3<f64>> = samples
        .iter()
        .map(|s| s.base_from_gripper * start * s.camera_from_target)
        .collect();
    let base_from_target = mean_pose(&targets).context("no poses")?;
    let refined = refine_hand_eye(&views, &k, &start, &base_from_target)?;
    let truth = data
        .true_gripper_from_camera
        .map(|t| isometry(&t, "true_gripper_from_camera"))
        .transpose()?;
    Ok(HandEyeResult {
        closed_forms,
        refined,
        truth,
    })
}

fn error_to(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    (
        (a.translation.vector - b.translation.vector).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

/// The TOML `robot.toml` reads: `[camera.hand_eye]` as `camera_from_gripper` (the paper's T_c2e).
pub fn hand_eye_toml(x: &Isometry3<f64>, method: HandEyeMethod, dir: &Path) -> String {
    let c = x.inverse();
    let t = c.translation.vector;
    let r = theta_u(&c.rotation.to_rotation_matrix());
    format!(
        "# Hand-eye calibration by `hvs calibrate hand-eye {}` ({}, refined on the reprojection error).\n\
         # camera_from_gripper (the paper's T_c2e): a translation (m) and a rotation vector θu (rad).\n\
         [camera.hand_eye]\n\
         camera_from_gripper_translation = [{:.9}, {:.9}, {:.9}]\n\
         camera_from_gripper_theta_u = [{:.9}, {:.9}, {:.9}]\n",
        dir.display(),
        method.name(),
        t.x,
        t.y,
        t.z,
        r.x,
        r.y,
        r.z
    )
}

/// Runs `hvs calibrate hand-eye`.
pub fn hand_eye(
    dir: &Path,
    method: HandEyeMethod,
    json_out: bool,
    force: bool,
    out: &mut dyn Write,
) -> anyhow::Result<()> {
    let r = solve_dir(dir, method)?;
    let x = r.refined.gripper_from_camera;
    let result = dir.join(RESULT_FILE);
    check_new_file(&result, force)?;
    std::fs::write(&result, hand_eye_toml(&x, method, dir))
        .with_context(|| format!("cannot write {}", result.display()))?;
    let vs_truth = r.truth.map(|t| error_to(&x, &t));
    if json_out {
        let v = json!({
            "method": method.name(),
            "gripper_from_camera": rows(&x),
            "camera_from_gripper": rows(&x.inverse()),
            "closed_forms": r.closed_forms.iter().map(|(m, c)| (m.name(), rows(c))).collect::<std::collections::BTreeMap<_, _>>(),
            "rms_px": r.refined.rms_px,
            "pose_rms_px": r.refined.view_rms_px,
            "std_translation_m": [r.refined.std[0], r.refined.std[1], r.refined.std[2]],
            "std_rotation_rad": [r.refined.std[3], r.refined.std[4], r.refined.std[5]],
            "error_to_truth": vs_truth.map(|(t, a)| json!({"translation_m": t, "rotation_rad": a})),
            "written": result.display().to_string(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "hand-eye calibration of {} poses ({})",
        r.refined.view_rms_px.len(),
        dir.display()
    )?;
    for (m, c) in &r.closed_forms {
        let truth = r
            .truth
            .map(|t| {
                let (dt, da) = error_to(c, &t);
                format!(
                    ", {:.3} mm / {:.4}° from the truth",
                    dt * 1e3,
                    da.to_degrees()
                )
            })
            .unwrap_or_default();
        writeln!(out, "  {:>10}: closed form{truth}", m.name())?;
    }
    let s = &r.refined.std;
    writeln!(
        out,
        "  refined ({} start, {} iterations): RMS {:.3} px; 1σ {:.3} {:.3} {:.3} mm, {:.4} {:.4} {:.4}°",
        method.name(),
        r.refined.iterations,
        r.refined.rms_px,
        s[0] * 1e3,
        s[1] * 1e3,
        s[2] * 1e3,
        s[3].to_degrees(),
        s[4].to_degrees(),
        s[5].to_degrees()
    )?;
    let per_pose: Vec<String> = r
        .refined
        .view_rms_px
        .iter()
        .map(|e| format!("{e:.2}"))
        .collect();
    writeln!(out, "  residual per pose (px): {}", per_pose.join(" "))?;
    if let Some((dt, da)) = vs_truth {
        writeln!(
            out,
            "  refined: {:.3} mm / {:.4}° from the simulator's truth",
            dt * 1e3,
            da.to_degrees()
        )?;
    }
    writeln!(out, "wrote {}", result.display())?;
    Ok(())
}
