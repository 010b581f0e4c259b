//! Scenario files: where the robot, marker, table and bottle are, the camera, the physics rate
//! and the sensor noise. The paper's set-up (`assets/paper.toml`) is the default.

use std::path::Path;

use hvs_control::camera::Intrinsics;
use hvs_control::kinematics::{ArmJoints, BasePose};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::error::{Error, Result};
use randomize::RandomizeSetup;

pub use setup::{
    BottleSetup, CameraSetup, ControllerSetup, GoalSetup, MarkerSetup, NoiseSetup, PhysicsSetup,
    RobotSetup, ServoSetup, TableSetup, WheelJoints, pose_error,
};
pub use validate::{MAX_CAMERA_HZ, MAX_IMAGE_SIDE_PX, MAX_PHYSICS_HZ, MIN_PHYSICS_HZ};

pub mod randomize;
mod setup;
mod validate;

/// A whole scenario. Every section and key is optional; missing ones take the paper's values.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A name for reports.
    pub name: String,
    /// The robot's start.
    pub robot: RobotSetup,
    /// The grasp configuration the servo drives to.
    pub goal: GoalSetup,
    /// The eye-in-hand camera.
    pub camera: CameraSetup,
    /// The physics.
    pub physics: PhysicsSetup,
    /// Sensor noise.
    pub noise: NoiseSetup,
    /// The marker board.
    pub marker: MarkerSetup,
    /// The table in front of the marker.
    pub table: TableSetup,
    /// The bottle to grasp.
    pub bottle: BottleSetup,
    /// The servo loop's gains and limits.
    pub servo: ServoSetup,
    /// What the controller believes of the camera (its calibration), when it differs from the
    /// truth the simulator renders with.
    pub controller: ControllerSetup,
    /// What a batch draws per episode (see [`crate::randomize`]).
    pub randomize: RandomizeSetup,
    /// Where the scenario was read from, so that errors found later (the renderer's size
    /// limit) name the file, the line and the key.
    #[serde(skip)]
    pub source: ScenarioSource,
}

/// The name and text a scenario was read from (empty for a scenario built in code). It takes
/// no part in comparisons: two scenarios with the same settings are equal.
#[derive(Debug, Clone, Default)]
pub struct ScenarioSource {
    name: String,
    text: String,
}

impl PartialEq for ScenarioSource {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// The line (1-based) of `key` inside `[table]` of a TOML text, for messages. A dotted key
/// (`start.distance` in `[randomize]`) may also be written in a sub-table (`distance` in
/// `[randomize.start]`).
pub fn line_of(text: &str, table: &str, key: &str) -> Option<usize> {
    let mut splits = vec![(table.to_owned(), key.to_owned())];
    for (i, _) in key.match_indices('.') {
        splits.push((format!("{table}.{}", &key[..i]), key[i + 1..].to_owned()));
    }
    let mut current = String::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
            current = name.trim().to_owned();
        } else if t.contains('=')
            && splits
                .iter()
                .any(|(tb, k)| current == *tb && t.split('=').next().is_some_and(|x| x.trim() == k))
        {
            return Some(i + 1);
        }
    }
    None
}

// The paper's set-up, also written out in `assets/paper.toml` (a test keeps the two equal).
impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "paper".into(),
            robot: RobotSetup::default(),
            goal: GoalSetup::default(),
            camera: CameraSetup::default(),
            physics: PhysicsSetup::default(),
            noise: NoiseSetup::default(),
            marker: MarkerSetup::default(),
            table: TableSetup::default(),
            bottle: BottleSetup::default(),
            servo: ServoSetup::default(),
            controller: ControllerSetup::default(),
            randomize: RandomizeSetup::default(),
            source: ScenarioSource::default(),
        }
    }
}

impl Scenario {
    /// Reads a scenario; keys missing from `text` take the paper's values. Errors name the file,
    /// the line and the key.
    pub fn from_toml(text: &str, source_name: &str) -> Result<Self> {
        let mut scenario: Scenario = toml::from_str(text).map_err(|e| Error::Scenario {
            source_name: source_name.to_owned(),
            message: e.to_string().trim_end().to_owned(),
        })?;
        scenario.source = ScenarioSource {
            name: source_name.to_owned(),
            text: text.to_owned(),
        };
        scenario.validate()?;
        Ok(scenario)
    }

    /// Reads a scenario file.
    pub fn from_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Scenario {
            source_name: path.display().to_string(),
            message: format!("cannot read: {e}"),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The file the scenario was read from (empty when built in code).
    pub fn source_name(&self) -> &str {
        &self.source.name
    }

    /// A fingerprint of the settings (not of comments or layout): FNV-1a of their debug form.
    /// Two scenarios with the same settings have the same fingerprint.
    pub fn fingerprint(&self) -> u64 {
        let mut s = self.clone();
        s.source = ScenarioSource::default();
        format!("{s:?}")
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
            })
    }

    /// An error about the setting `[table] key`, naming the file and the line where it was
    /// read from (or the built-in defaults).
    pub fn setting_error(&self, table: &str, key: &str, why: impl std::fmt::Display) -> Error {
        let at = line_of(&self.source.text, table, key)
            .map(|l| format!("line {l}, "))
            .unwrap_or_default();
        let source_name = if self.source.name.is_empty() {
            "<built-in defaults>".to_owned()
        } else {
            self.source.name.clone()
        };
        Error::Scenario {
            source_name,
            message: format!("{at}key `{table}.{key}`: {why}"),
        }
    }

    /// A renderer for this scenario's camera; an image larger than the adapter can draw is an
    /// error about `[camera] size`.
    pub fn renderer(&self) -> Result<crate::render::Renderer> {
        let [w, h] = self.camera.size;
        self.renderer_of_size(w, h)
    }

    /// A renderer of `width` x `height` (a distorting lens's canvas), errors as
    /// [`Scenario::renderer`].
    pub fn renderer_of_size(&self, width: u32, height: u32) -> Result<crate::render::Renderer> {
        crate::render::Renderer::new(width, height).map_err(|e| match e {
            e @ crate::render::RenderError::TooLarge { .. } => {
                self.setting_error("camera", "size", e)
            }
            e => e.into(),
        })
    }

    /// The base's start pose.
    pub fn base(&self) -> BasePose {
        let [x, y, a] = self.robot.base;
        BasePose::new(x, y, a)
    }

    /// The arm's start configuration.
    pub fn joints(&self) -> ArmJoints {
        ArmJoints::from(self.robot.joints)
    }

    /// The grasp configuration's base pose.
    pub fn goal_base(&self) -> BasePose {
        let [x, y, a] = self.goal.base;
        BasePose::new(x, y, a)
    }

    /// The grasp configuration's arm joints.
    pub fn goal_joints(&self) -> ArmJoints {
        ArmJoints::from(self.goal.joints)
    }

    /// The camera intrinsics.
    pub fn intrinsics(&self) -> Intrinsics {
        let [fx, fy, cx, cy] = self.camera.intrinsics;
        Intrinsics::new(fx, fy, cx, cy, self.camera.size[0], self.camera.size[1])
            .expect("validated")
    }

    /// Where the board really is: [`Scenario::world_from_marker`] moved by `[marker]
    /// placement_error` (what the simulator builds and renders).
    pub fn true_world_from_marker(&self) -> Isometry3<f64> {
        self.world_from_marker() * pose_error(&self.marker.placement_error)
    }

    /// The lens distortion (`None` when all coefficients are zero).
    pub fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        hvs_control::distortion::Distortion::from_coefficients(&self.camera.distortion)
            .ok()
            .filter(|d| !d.is_zero())
    }

    /// The intrinsics the controller uses: the true ones with `[controller]` focal_scale and
    /// principal_offset_px applied.
    pub fn controller_intrinsics(&self) -> Intrinsics {
        let [fx, fy, cx, cy] = self.camera.intrinsics;
        let c = &self.controller;
        Intrinsics::new(
            fx * c.focal_scale[0],
            fy * c.focal_scale[1],
            cx + c.principal_offset_px[0],
            cy + c.principal_offset_px[1],
            self.camera.size[0],
            self.camera.size[1],
        )
        .expect("validated")
    }

    /// `world_from_marker` as the controller knows it (the nominal pose): marker x along the
    /// board to the viewer's right, y up, z the normal.
    pub fn world_from_marker(&self) -> Isometry3<f64> {
        let z = Vector3::new(self.marker.yaw.cos(), self.marker.yaw.sin(), 0.0);
        let y = Vector3::z();
        let x = y.cross(&z);
        let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let [cx, cy, cz] = self.marker.centre;
        Isometry3::from_parts(
            Translation3::new(cx, cy, cz),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_file_is_the_default() {
        let s = Scenario::from_toml(
            hvs_assets::PAPER_SCENARIO_TOML,
            hvs_assets::PAPER_SCENARIO_TOML_NAME,
        )
        .expect("valid");
        assert_eq!(s, Scenario::default());
    }

    #[test]
    fn default_is_the_paper_and_partial_files_fill_in() {
        let s = Scenario::default();
        assert_eq!(s.physics.rate_hz, 1000.0);
        let m = s.world_from_marker();
        // The board faces −y: its normal (marker z) is world −y, its x is world x.
        assert!((m.rotation * Vector3::z() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((m.rotation * Vector3::x() - Vector3::x()).norm() < 1e-12);
        let partial =
            Scenario::from_toml("[robot]\nbase = [0.5, -2.0, 1.0]\n", "mine.toml").expect("valid");
        assert_eq!(partial.robot.base, [0.5, -2.0, 1.0]);
        assert_eq!(partial.robot.joints, s.robot.joints);
        assert_eq!(partial.bottle, s.bottle);
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let e = Scenario::from_toml("[physics]\nrate_hz = 0.0\n", "mine.toml")
            .expect_err("zero rate")
            .to_string();
        assert!(
            e.contains("mine.toml") && e.contains("line 2") && e.contains("physics.rate_hz"),
            "{e}"
        );
        let e = Scenario::from_toml(
            "name = \"x\"\n[table]\nsize = [0.8, -0.5, 0.6]\n",
            "mine.toml",
        )
        .expect_err("negative")
        .to_string();
        assert!(e.contains("line 3") && e.contains("table.size"), "{e}");
        let e = Scenario::from_toml("[bottle]\ncolour = 3\n", "mine.toml")
            .expect_err("unknown key")
            .to_string();
        assert!(
            e.contains("mine.toml") && e.contains("colour") && e.contains("line 2"),
            "{e}"
        );
        let e = Scenario::from_toml("[camera]\nrate_hz = \"fast\"\n", "mine.toml")
            .expect_err("type")
            .to_string();
        assert!(e.contains("mine.toml") && e.contains("rate_hz"), "{e}");
        let e = Scenario::from_toml("[camera\n", "mine.toml")
            .expect_err("syntax")
            .to_string();
        assert!(e.contains("mine.toml") && e.contains("line 1"), "{e}");
    }
}
