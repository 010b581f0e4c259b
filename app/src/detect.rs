//! `hvs detect`: the marker's points, corners and pose in one image.

use std::io::Write;

use anyhow::{Context, bail};
use hvs_control::camera::Intrinsics;
use hvs_control::camera_file::read_camera_calibration;
use hvs_control::vision::{DetectorConfig, MarkerModel, PoseSettings, detect, solve_planar_pose};
use nalgebra::Vector2;
use serde_json::{Value, json};

use crate::cli::DetectArgs;

/// Runs `hvs detect`. An image that was read is a success whether or not the marker is in it.
pub fn run(args: &DetectArgs, out: &mut dyn Write) -> anyhow::Result<()> {
    let &[fx, fy, cx, cy] = args.intrinsics.0.as_slice() else {
        bail!(
            "--intrinsics needs 4 comma-separated values FX,FY,CX,CY, got {}: {:?}",
            args.intrinsics.0.len(),
            args.intrinsics.0
        );
    };
    let marker = match &args.marker {
        None => MarkerModel::default(),
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read marker file {}", path.display()))?;
            MarkerModel::from_toml(&text, &path.display().to_string())?
        }
    };
    let image = image::ImageReader::open(&args.image)
        .with_context(|| format!("cannot open image {}", args.image.display()))?
        .with_guessed_format()
        .with_context(|| format!("cannot read image {}", args.image.display()))?
        .decode()
        .with_context(|| format!("cannot decode image {}", args.image.display()))?
        .to_luma8();
    let (width, height) = image.dimensions();
    // A calibration file (OpenCV YAML/JSON, ROS camera_info) replaces --intrinsics and brings
    // the lens distortion, which is taken out of the detected points before the pose.
    let (k, distortion) = match &args.calibration {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read calibration file {}", path.display()))?;
            let c =
                read_camera_calibration(&text, &path.display().to_string(), Some((width, height)))?;
            if (c.intrinsics.width, c.intrinsics.height) != (width, height) {
                bail!(
                    "{} is for {}x{} images, {} is {width}x{height}",
                    path.display(),
                    c.intrinsics.width,
                    c.intrinsics.height,
                    args.image.display()
                );
            }
            (c.intrinsics, c.distortion)
        }
        None => (
            Intrinsics::new(fx, fy, cx, cy, width.max(1), height.max(1)).context("--intrinsics")?,
            None,
        ),
    };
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
                Some(d) => {
                    let u = found.points.map(|p| d.undistort_pixel(&k, &p));
                    u.iter()
                        .all(Option::is_some)
                        .then(|| u.map(|p| p.unwrap_or_default()))
                }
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
