//! `hvs inspect`: forward kinematics and Jacobians of a mobile manipulator at one configuration.

use std::io::Write;

use anyhow::{Context, bail};
use hvs_control::kinematics::{
    ARM_DOF, ArmJoints, BasePose, LinkNames, MobileManipulator, Robot, SerialChain, parse_urdf,
};
use hvs_control::pinv::{PseudoInverseMethod, pseudo_inverse};
use nalgebra::{Dim, Isometry3, Matrix, RawStorage};
use serde_json::{Value, json};

use crate::cli::InspectArgs;

/// Every role's link must be in the model. A missing default name means the user's model names
/// its links otherwise: say which flags to pass, and list its links.
fn check_links(robot: &Robot, names: &LinkNames, source: &str) -> anyhow::Result<()> {
    let defaults = LinkNames::default();
    let roles = [
        ("--base-link", &names.base, &defaults.base),
        ("--arm-base-link", &names.arm_base, &defaults.arm_base),
        ("--flange-link", &names.flange, &defaults.flange),
        ("--gripper-link", &names.gripper, &defaults.gripper),
        ("--camera-link", &names.camera, &defaults.camera),
    ];
    let has = |name: &str| robot.links.iter().any(|l| l.name == name);
    let missing: Vec<String> = roles
        .iter()
        .filter(|(_, name, _)| !has(name))
        .map(|(flag, name, default)| {
            if name == default {
                format!("`{name}` (the default of {flag}; pass {flag} with your model's link)")
            } else {
                format!("`{name}` (given to {flag})")
            }
        })
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
    bail!(
        "{source} has no link {}. Its links: {}",
        missing.join(", no link "),
        links.join(", ")
    )
}

/// Runs `hvs inspect`.
pub fn run(args: &InspectArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let base = match args.base.as_ref().map(|b| b.0.as_slice()) {
        None => BasePose::default(),
        Some(&[x, y, alpha]) => BasePose::new(x, y, alpha),
        Some(other) => bail!(
            "--base needs 3 comma-separated values X,Y,ALPHA, got {}: {other:?}",
            other.len()
        ),
    };
    let (text, source) = match (&args.urdf, &args.arm) {
        (Some(path), _) => (
            std::fs::read_to_string(path)
                .with_context(|| format!("cannot read URDF file {}", path.display()))?,
            path.display().to_string(),
        ),
        (None, Some(model)) => {
            let Some((text, name)) = hvs_assets::ur_urdf(model) else {
                bail!(
                    "--arm `{model}`: expected one of {}",
                    hvs_assets::UR_MODELS.join(", ")
                );
            };
            (text.to_owned(), name.to_owned())
        }
        (None, None) => (
            hvs_assets::MOBILE_MANIPULATOR_URDF.to_owned(),
            hvs_assets::MOBILE_MANIPULATOR_URDF_NAME.to_owned(),
        ),
    };
    let robot = parse_urdf(&text, &source)?;
    let names = LinkNames {
        base: args.base_link.clone(),
        arm_base: args.arm_base_link.clone(),
        flange: args.flange_link.clone(),
        gripper: args.gripper_link.clone(),
        camera: args.camera_link.clone(),
    };
    check_links(&robot, &names, &source)?;
    // The model first, so that a wrong --q is answered with what the model has.
    let arm = SerialChain::from_urdf(&robot, &names.arm_base, &names.flange)
        .with_context(|| format!("in URDF {source}"))?;
    if arm.dof() != ARM_DOF {
        let joints: Vec<&str> = arm.joints().iter().map(|j| j.name.as_str()).collect();
        bail!(
            "the arm of {source} ({} to {}) has {} joints ({}); hvs supports arms of {ARM_DOF} joints only (the paper's UR5)",
            names.arm_base,
            names.flange,
            arm.dof(),
            joints.join(", ")
        );
    }
    let q = &args.q.0;
    if q.len() != ARM_DOF {
        let joints: Vec<&str> = arm.joints().iter().map(|j| j.name.as_str()).collect();
        bail!(
            "--q needs {ARM_DOF} comma-separated joint positions (rad), one for each of {}; got {}: {:?}",
            joints.join(", "),
            q.len(),
            q
        );
    }
    let mm = MobileManipulator::from_urdf(&robot, &names)
        .with_context(|| format!("in URDF {source}"))?;
    let q = ArmJoints::from_column_slice(q);
    let k = mm.kinematics(&base, &q);
    let singular_values =
        pseudo_inverse(&k.global_jacobian, PseudoInverseMethod::default()).singular_values;

    if args.json {
        let mount = mm.base_from_arm_base().translation.vector;
        let value = json!({
            "urdf": source,
            "q": q.as_slice(),
            "base": {"x": base.x, "y": base.y, "alpha": base.alpha},
            "joint_names": mm.arm().joints().iter().map(|j| j.name.as_str()).collect::<Vec<_>>(),
            "arm_mount_abc": [mount.x, mount.y, mount.z],
            "flange_in_arm_base": rows(&k.arm_base_from_flange.to_homogeneous()),
            "arm_jacobian": rows(&k.arm_jacobian),
            "gripper_in_world": rows(&k.world_from_gripper.to_homogeneous()),
            "global_jacobian": rows(&k.global_jacobian),
            "camera_in_world": rows(&k.world_from_camera.to_homogeneous()),
            "camera_from_gripper": rows(&mm.camera_from_gripper().to_homogeneous()),
            "singular_values": singular_values,
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
        return Ok(());
    }

    writeln!(out, "robot      {} ({source})", robot.name)?;
    writeln!(
        out,
        "arm        {} -> {}: {}",
        names.arm_base,
        names.flange,
        mm.arm()
            .joints()
            .iter()
            .map(|j| j.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    )?;
    writeln!(out, "q (rad)    {}", fmt_row(q.iter().copied()))?;
    writeln!(
        out,
        "base       x = {:.4} m, y = {:.4} m, alpha = {:.4} rad",
        base.x, base.y, base.alpha
    )?;
    let mount = mm.base_from_arm_base().translation.vector;
    writeln!(
        out,
        "arm mount  (a, b, c) = ({:.4}, {:.4}, {:.4}) m",
        mount.x, mount.y, mount.z
    )?;
    writeln!(out)?;
    write_pose(out, "flange in arm base", &k.arm_base_from_flange)?;
    write_pose(out, "gripper in world", &k.world_from_gripper)?;
    write_pose(out, "camera in world", &k.world_from_camera)?;
    writeln!(
        out,
        "arm Jacobian J0 (arm base frame, at the flange; rows vx vy vz wx wy wz):"
    )?;
    write_matrix(out, &k.arm_jacobian)?;
    writeln!(
        out,
        "global Jacobian (world, at the gripper; columns q1..q6, omega, v):"
    )?;
    write_matrix(out, &k.global_jacobian)?;
    writeln!(
        out,
        "singular values of the global Jacobian: {}",
        fmt_row(singular_values.iter().copied())
    )?;
    Ok(())
}

fn rows<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(m: &Matrix<f64, R, C, S>) -> Value {
    Value::from(
        (0..m.nrows())
            .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect::<Vec<_>>())
            .collect::<Vec<_>>(),
    )
}

fn fmt_row(values: impl Iterator<Item = f64>) -> String {
    values
        .map(|x| format!("{x:9.5}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn write_matrix<R: Dim, C: Dim, S: RawStorage<f64, R, C>>(
    out: &mut dyn Write,
    m: &Matrix<f64, R, C, S>,
) -> std::io::Result<()> {
    for r in 0..m.nrows() {
        writeln!(out, "  {}", fmt_row((0..m.ncols()).map(|c| m[(r, c)])))?;
    }
    writeln!(out)
}

fn write_pose(out: &mut dyn Write, name: &str, pose: &Isometry3<f64>) -> std::io::Result<()> {
    let t = pose.translation.vector;
    let (roll, pitch, yaw) = pose.rotation.euler_angles();
    writeln!(
        out,
        "{name:<20} xyz = ({:.5}, {:.5}, {:.5}) m, rpy = ({:.5}, {:.5}, {:.5}) rad",
        t.x, t.y, t.z, roll, pitch, yaw
    )?;
    write_matrix(out, &pose.to_homogeneous())
}
