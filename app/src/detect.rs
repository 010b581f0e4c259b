//! `hvs detect`: the marker's points, corners and pose in one image.

use std::io::Write;
use std::path::Path;

use anyhow::{Context, bail};
use hvs_control::camera::Intrinsics;
use hvs_control::camera_file::read_camera_calibration;
use hvs_control::distortion::Distortion;
use hvs_control::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};
use nalgebra::Vector2;
use serde_json::{Value, json};

use crate::cli::{DetectArgs, NumberList};

/// The marker of `--marker FILE.toml`, the paper's board without one.
pub(crate) fn read_marker(path: Option<&Path>) -> anyhow::Result<MarkerModel> {
    match path {
        None => Ok(MarkerModel::default()),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read marker file {}", path.display()))?;
            Ok(MarkerModel::from_toml(&text, &path.display().to_string())?)
        }
    }
}

/// The camera of images of `size` named `images`: a calibration file (OpenCV YAML/JSON, ROS
/// camera_info) replaces `--intrinsics` and brings the lens distortion, which is taken out of
/// the detected points before the pose.
pub(crate) fn camera_model(
    intrinsics: &NumberList,
    calibration: Option<&Path>,
    (width, height): (u32, u32),
    images: &str,
) -> anyhow::Result<(Intrinsics, Option<Distortion>)> {
    if let Some(path) = calibration {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read calibration file {}", path.display()))?;
        let c = read_camera_calibration(&text, &path.display().to_string(), Some((width, height)))?;
        if (c.intrinsics.width, c.intrinsics.height) != (width, height) {
            bail!(
                "{} is for {}x{} images, {images} is {width}x{height}",
                path.display(),
                c.intrinsics.width,
                c.intrinsics.height,
            );
        }
        return Ok((c.intrinsics, c.distortion));
    }
    let &[fx, fy, cx, cy] = intrinsics.0.as_slice() else {
        bail!(
            "--intrinsics needs 4 comma-separated values FX,FY,CX,CY, got {}: {:?}",
            intrinsics.0.len(),
            intrinsics.0
        );
    };
    Ok((
        Intrinsics::new(fx, fy, cx, cy, width.max(1), height.max(1)).context("--intrinsics")?,
        None,
    ))
}

/// Runs `hvs detect`. An image that was read is a success whether or not the marker is in it.
pub fn run(args: &DetectArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let marker = read_marker(args.vision.marker.as_deref())?;
    let image = image::ImageReader::open(&args.image)
        .with_context(|| format!("cannot open image {}", args.image.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read image {}", args.image.display()))?
        .decode()
        .with_context(|| format!("cannot decode image {}", args.image.display()))?
        .to_luma8();
    let (width, height) = image.dimensions();
    let (k, distortion) = camera_model(
        &args.vision.intrinsics,
        args.vision.calibration.as_deref(),
        (width, height),
        &args.image.display().to_string(),
    )?;
    let (fx, fy, cx, cy) = (k.fx, k.fy, k.cx, k.cy);

    let pairs = |pts: &mut dyn Iterator<Item = &Vector2<f64>>| {
        Value::from(pts.map(|p| vec![p.x, p.y]).collect::<Vec<_>>())
    };
    let mut report = json!({
        "image": args.image.display().to_string(),
        "width": width,
        "height": height,
        "intrinsics_fx_fy_cx_cy": [fx, fy, cx, cy],
    });
    match detect(&image, &marker, &DetectorConfig::default()) {
        Err(reason) => {
            report["found"] = json!(false);
            report["reason"] = json!(reason.to_string());
        }
        Ok(found) => {
            report["found"] = json!(true);
            report["points"] = pairs(&mut found.points.iter());
            report["corners"] = pairs(&mut found.all_corners());
            report["layout_rms_px"] = json!(found.layout_rms_px);
            let ideal: Option<[Vector2<f64>; 4]> = match &distortion {
                None => Some(found.points),
                Some(d) => d.undistort_pixels(&k, &found.points),
            };
            if let (Some(d), Some(ideal)) = (&distortion, &ideal) {
                report["distortion_k1_k2_p1_p2_k3"] = json!(d.coefficients());
                report["undistorted_points"] = pairs(&mut ideal.iter());
            }
            let pose = ideal.map(|ideal| {
                solve_planar_pose(&marker.centres, &ideal, &k, None, &PoseSettings::default())
            });
            match pose {
                None => {
                    report["pose_error"] =
                        json!("a point lies where the lens model does not invert");
                }
                Some(Ok(pose)) => {
                    let m = pose.camera_from_marker.to_homogeneous();
                    report["camera_from_marker"] = Value::from(
                        (0..4)
                            .map(|r| (0..4).map(|c| m[(r, c)]).collect::<Vec<_>>())
                            .collect::<Vec<_>>(),
                    );
                    report["reprojection_rms_px"] = json!(pose.reprojection_rms_px);
                    report["ambiguity_ratio"] = json!(pose.ambiguity_ratio());
                    report["alternative_rms_px"] = json!(pose.alternative.map(|(_, rms)| rms));
                }
                Some(Err(e)) => report["pose_error"] = json!(e.to_string()),
            }
        }
    }
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    writeln!(
        out,
        "image      {} ({width}x{height})",
        args.image.display()
    )?;
    if report["found"] == json!(false) {
        writeln!(
            out,
            "marker     not found: {}",
            report["reason"].as_str().unwrap_or_default()
        )?;
        return Ok(());
    }
    writeln!(
        out,
        "marker     found (layout fit {:.3} px RMS)",
        report["layout_rms_px"].as_f64().unwrap_or(f64::NAN)
    )?;
    for (name, p) in ["top-left", "top-right", "bottom-right", "bottom-left"]
        .iter()
        .zip(report["points"].as_array().into_iter().flatten())
    {
        writeln!(
            out,
            "  {name:<13} u = {:9.3}  v = {:9.3}",
            p[0].as_f64().unwrap_or(f64::NAN),
            p[1].as_f64().unwrap_or(f64::NAN)
        )?;
    }
    if let Some(m) = report["camera_from_marker"].as_array() {
        let t: Vec<f64> = (0..3)
            .map(|r| m[r][3].as_f64().unwrap_or(f64::NAN))
            .collect();
        writeln!(
            out,
            "pose       marker at ({:.4}, {:.4}, {:.4}) m in the camera frame, {:.3} m away",
            t[0],
            t[1],
            t[2],
            (t[0] * t[0] + t[1] * t[1] + t[2] * t[2]).sqrt()
        )?;
        writeln!(
            out,
            "           reprojection {:.3} px RMS",
            report["reprojection_rms_px"].as_f64().unwrap_or(f64::NAN)
        )?;
        match report["ambiguity_ratio"].as_f64() {
            Some(r) => writeln!(
                out,
                "           mirror solution {:.3} px RMS (ratio {r:.1})",
                report["alternative_rms_px"].as_f64().unwrap_or(f64::NAN)
            )?,
            None => writeln!(out, "           no distinct mirror solution")?,
        }
    } else if let Some(e) = report["pose_error"].as_str() {
        writeln!(out, "pose       {e}")?;
    }
    Ok(())
}
