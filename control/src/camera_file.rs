//! Camera calibration files as users have them: OpenCV's `FileStorage` YAML or JSON
//! (`camera_matrix`, `distortion_coefficients`, `image_width`, `image_height`) and ROS's
//! `camera_info` YAML (the same keys, plus `distortion_model: plumb_bob`). Errors name the file
//! and the key.

use serde::Deserialize;

use crate::camera::Intrinsics;
use crate::distortion::Distortion;
use crate::error::{Error, Result};

/// What a calibration file says of a camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraCalibration {
    /// The pinhole part.
    pub intrinsics: Intrinsics,
    /// The lens distortion (`None` when the file has none, or all zeros).
    pub distortion: Option<Distortion>,
}

#[derive(Deserialize)]
struct MatrixEntry {
    rows: Option<usize>,
    cols: Option<usize>,
    data: Vec<f64>,
}

#[derive(Deserialize)]
struct CameraFile {
    image_width: Option<u32>,
    image_height: Option<u32>,
    camera_matrix: Option<MatrixEntry>,
    distortion_model: Option<String>,
    distortion_coefficients: Option<MatrixEntry>,
}

fn bad(source: &str, message: impl Into<String>) -> Error {
    Error::InvalidParameter {
        name: "camera calibration file",
        reason: format!("{source}: {}", message.into()),
    }
}

/// Reads a calibration file's text (`source` names it in messages). `size` is the image size to
/// use when the file does not give one.
pub fn read_camera_calibration(
    text: &str,
    source: &str,
    size: Option<(u32, u32)>,
) -> Result<CameraCalibration> {
    // OpenCV writes a `%YAML:1.0` directive (not valid YAML 1.2) and `!!opencv-matrix` tags.
    let cleaned: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("%YAML"))
        .map(|l| l.replace("!!opencv-matrix", ""))
        .collect::<Vec<_>>()
        .join("\n");
    let file: CameraFile = serde_yaml::from_str(&cleaned).map_err(|e| {
        let at = e
            .location()
            .map(|l| format!("line {}: ", l.line()))
            .unwrap_or_default();
        bad(source, format!("{at}{e}"))
    })?;
    let m = file
        .camera_matrix
        .ok_or_else(|| bad(source, "no `camera_matrix`"))?;
    if m.data.len() != 9 || m.rows.is_some_and(|r| r != 3) || m.cols.is_some_and(|c| c != 3) {
        return Err(bad(
            source,
            format!("`camera_matrix` must be 3x3, got {} values", m.data.len()),
        ));
    }
    let d = &m.data;
    if d[1].abs() > 1e-9 * d[0].abs() || d[3] != 0.0 || d[6] != 0.0 || d[7] != 0.0 || d[8] != 1.0 {
        return Err(bad(
            source,
            "`camera_matrix` must be [fx, 0, cx; 0, fy, cy; 0, 0, 1] (no skew)",
        ));
    }
    let (width, height) = match (file.image_width, file.image_height, size) {
        (Some(w), Some(h), _) => (w, h),
        (_, _, Some(s)) => s,
        _ => return Err(bad(source, "no `image_width` and `image_height`")),
    };
    let intrinsics = Intrinsics::new(d[0], d[4], d[2], d[5], width, height)
        .map_err(|e| bad(source, format!("`camera_matrix`: {e}")))?;
    if let Some(model) = &file.distortion_model
        && !matches!(model.as_str(), "plumb_bob" | "rational_polynomial")
    {
        return Err(bad(
            source,
            format!("`distortion_model: {model}` is not supported (plumb_bob is)"),
        ));
    }
    let distortion = match file.distortion_coefficients {
        None => None,
        Some(c) => {
            // OpenCV may write 8 or more coefficients (rational model); beyond the fifth they
            // must be zero for the plumb-bob model.
            let (head, tail) = c.data.split_at(c.data.len().min(5));
            if tail.iter().any(|x| *x != 0.0) {
                return Err(bad(
                    source,
                    format!(
                        "`distortion_coefficients` has {} values and the rational terms are not zero: only the plumb-bob model (k1, k2, p1, p2, k3) is supported",
                        c.data.len()
                    ),
                ));
            }
            let d = Distortion::from_coefficients(head)
                .map_err(|e| bad(source, format!("`distortion_coefficients`: {e}")))?;
            (!d.is_zero()).then_some(d)
        }
    };
    Ok(CameraCalibration {
        intrinsics,
        distortion,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    const OPENCV_YAML: &str = "%YAML:1.0\n---\nimage_width: 1280\nimage_height: 720\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 7.0e+02, 0., 6.4e+02, 0., 7.01e+02, 3.6e+02, 0., 0., 1. ]\ndistortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [ -0.17, 0.025, 3.0e-04, -2.0e-04, 0. ]\n";
    const ROS_YAML: &str = "image_width: 640\nimage_height: 480\ncamera_name: narrow_stereo\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [500.0, 0.0, 320.5, 0.0, 501.0, 240.5, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [-0.2, 0.05, 0.0, 0.0, 0.0]\nrectification_matrix:\n  rows: 3\n  cols: 3\n  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]\n";
    const OPENCV_JSON: &str = r#"{"camera_matrix": {"type_id": "opencv-matrix", "rows": 3, "cols": 3, "dt": "d", "data": [700.0, 0.0, 640.0, 0.0, 700.0, 360.0, 0.0, 0.0, 1.0]}, "distortion_coefficients": {"type_id": "opencv-matrix", "rows": 1, "cols": 4, "dt": "d", "data": [0.0, 0.0, 0.0, 0.0]}}"#;

    #[test]
    fn reads_opencv_yaml_ros_camera_info_and_opencv_json() {
        let c = read_camera_calibration(OPENCV_YAML, "cam.yml", None).unwrap();
        assert_eq!(
            (c.intrinsics.fx, c.intrinsics.fy, c.intrinsics.cx),
            (700.0, 701.0, 640.0)
        );
        assert_eq!(
            c.distortion.unwrap().coefficients(),
            [-0.17, 0.025, 3e-4, -2e-4, 0.0]
        );
        let c = read_camera_calibration(ROS_YAML, "left.yaml", None).unwrap();
        assert_eq!((c.intrinsics.width, c.intrinsics.cy), (640, 240.5));
        assert_eq!(c.distortion.unwrap().k1, -0.2);
        let c = read_camera_calibration(OPENCV_JSON, "cam.json", Some((1280, 720))).unwrap();
        assert!(
            c.distortion.is_none(),
            "all-zero coefficients are no distortion"
        );
        let e = read_camera_calibration(OPENCV_JSON, "cam.json", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("cam.json") && e.contains("image_width"), "{e}");
        let e = read_camera_calibration("camera_matrix: [1, 2", "x.yaml", None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("x.yaml") && e.contains("line"), "{e}");
        let e = read_camera_calibration(
            &ROS_YAML.replace("plumb_bob", "equidistant"),
            "f.yaml",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("equidistant") && e.contains("not supported"),
            "{e}"
        );
    }
}
