//! `hvs run --rrd FILE.rrd`, `hvs batch --rrd-on-failure` and `hvs robot --rrd`: a Rerun recording
//! of one episode on the simulation clock (of a robot run on the run's clock).
//!
//! One timeline, [`TIMELINE`] (`sim_time`, a duration in seconds: the simulator's clock). The
//! entities, frames named as in `docs/conventions.md` (every transform is `parent_from_child`):
//!
//! | entity | what |
//! | --- | --- |
//! | `world` | the world frame, z up |
//! | `world/base` | `base_footprint`, posed each period, with axes |
//! | `world/base/<link>` | each robot body of the physics (chassis with the links welded to it, wheels, arm links, fingers) as its shapes, posed each period in the base frame |
//! | `world/scene/<body>` | `ground`, `board`, `table` (fixed) and `bottle` (posed each period) |
//! | `world/scene/marker` | the marker's four squares on the board (the renderer draws them in its shader) |
//! | `world/gripper` | `gripper_tcp`, the true pose each period, with axes |
//! | `world/camera` | `camera_optical_frame` each period, a pinhole with the true intrinsics |
//! | `world/camera/image` | the rendered frame (JPEG, quality [`JPEG_QUALITY`]) at its exposure time |
//! | `world/camera/detected`, `world/camera/desired` | the four detected and desired points |
//! | `world/paths/{gripper_true,gripper_filtered,gripper_camera,base}` | the paths so far |
//! | `command/theta_dot_1` .. `command/theta_dot_6`, `command/omega`, `command/v` | the command (rad/s, m/s) |
//! | `error/position`, `error/rotation`, `error/pixel`, `error/lyapunov`, `error/true_distance` | the loop's errors, V of Eq. (36), the true distance to the grasp pose |
//! | `phase` | the task's phase at each change, then the outcome |
//!
//! The shapes are the renderer's and the physics' ([`SceneGeometry::body_meshes`]): parry's
//! triangles of every collider. Image points are shifted by half a pixel: hvs puts pixel (0, 0)
//! at the centre of the top-left pixel, Rerun at its corner.

use std::path::{Path, PathBuf};

use anyhow::Context;
use hvs_control::vision::MarkerModel;
use hvs_runtime::{PeriodView, RecordError, Recorder, RunEnd, RunStart, Sample};
use hvs_sim::SimWorld;
use hvs_sim::render::{BodyMesh, SceneGeometry};
use nalgebra::{Isometry3, Vector2};
use re_sdk::log::ChunkBatcherConfig;
use re_sdk::{RecordingStream, RecordingStreamBuilder};
use re_sdk_types::archetypes::{
    EncodedImage, LineStrips3D, Mesh3D, Pinhole, Points2D, Scalars, SeriesLines, TextLog,
    Transform3D, TransformAxes3D, ViewCoordinates,
};
use re_sdk_types::components::{MediaType, TextLogLevel};
use re_sdk_types::datatypes::Quaternion;

use crate::frames::check_new_file;

/// The recording's timeline: the simulator's clock (s).
pub const TIMELINE: &str = "sim_time";

/// The JPEG quality of the camera frames (0-100).
pub const JPEG_QUALITY: u8 = 85;

/// The application id the viewer groups recordings by.
pub const APPLICATION_ID: &str = "hvs";

/// The names of the command's scalar entities, in the command's order `(θ̇1..θ̇6, ω, v)`.
pub const COMMAND_ENTITIES: [&str; 8] = [
    "command/theta_dot_1",
    "command/theta_dot_2",
    "command/theta_dot_3",
    "command/theta_dot_4",
    "command/theta_dot_5",
    "command/theta_dot_6",
    "command/omega",
    "command/v",
];

/// The paths' entities: true, filtered and camera-only gripper, base.
pub const PATH_ENTITIES: [&str; 4] = [
    "world/paths/gripper_true",
    "world/paths/gripper_filtered",
    "world/paths/gripper_camera",
    "world/paths/base",
];

const PATH_COLORS: [[u8; 3]; 4] = [[40, 160, 60], [30, 110, 230], [230, 120, 20], [200, 40, 40]];

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RrdSummary {
    /// The file.
    pub path: PathBuf,
    /// Its size (bytes).
    pub bytes: u64,
    /// Camera frames recorded.
    pub frames: usize,
    /// Control periods recorded.
    pub periods: usize,
}

impl std::fmt::Display for RrdSummary {
    /// `recorded FILE (X MB: N periods, M frames)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "recorded {} ({:.1} MB: {} periods, {} frames)",
            self.path.display(),
            self.bytes as f64 / 1e6,
            self.periods,
            self.frames
        )
    }
}

/// One body of the scene as recorded.
struct Body {
    name: String,
    entity: String,
    /// A robot link, posed in the base frame (else in the world frame).
    robot: bool,
    fixed: bool,
}

/// Writes one episode's recording ([the module's entities](self)).
pub struct RrdRecorder {
    rec: RecordingStream,
    path: PathBuf,
    bodies: Vec<Body>,
    paths: [Vec<[f32; 3]>; 4],
    phase: Option<&'static str>,
    /// The exposure time of the last frame recorded.
    last_frame: Option<f64>,
    frames: usize,
    periods: usize,
    /// A robot run's recording: its end is the stop (at its time), not the episode's outcome.
    robot: Option<RobotEnd>,
}

/// How a robot run's recording ends.
#[derive(Debug, Clone, Copy)]
struct RobotEnd {
    dry_run: bool,
}

impl std::fmt::Debug for RrdRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RrdRecorder")
            .field("path", &self.path)
            .field("frames", &self.frames)
            .field("periods", &self.periods)
            .finish_non_exhaustive()
    }
}

fn rerun_error(path: &Path, e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("cannot record to {}: {e}", path.display())
}

fn translation(p: &Isometry3<f64>) -> [f32; 3] {
    let t = p.translation.vector;
    [t.x as f32, t.y as f32, t.z as f32]
}

fn transform(p: &Isometry3<f64>) -> Transform3D {
    let q = p.rotation.quaternion().coords;
    Transform3D::from_translation_rotation(
        translation(p),
        Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
    )
}

/// hvs's pixel (centre of the top-left pixel at (0, 0)) in Rerun's image coordinates.
fn pixel(p: &Vector2<f64>) -> [f32; 2] {
    [(p.x + 0.5) as f32, (p.y + 0.5) as f32]
}

/// A linear colour channel (as the renderer shades) in sRGB, for the viewer.
fn srgb(linear: f32) -> u8 {
    let c = linear.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0).round() as u8
}

/// Chunks cut by size only: the default also cuts every 200 ms of wall time, a chunk per
/// entity per period when an episode runs slower than that (12 000 chunks and 19 MiB of Arrow
/// schemas for the default episode in a debug build).
fn batcher() -> ChunkBatcherConfig {
    ChunkBatcherConfig {
        flush_tick: std::time::Duration::MAX,
        ..ChunkBatcherConfig::DEFAULT
    }
}

impl RrdRecorder {
    /// Starts a recording in `path` (an existing file is refused unless `force`), titled
    /// `title` in the viewer; [`Recorder::start`] then logs what does not change.
    pub fn create(path: &Path, force: bool, title: &str) -> anyhow::Result<Self> {
        check_new_file(path, force)?;
        if path.is_dir() {
            anyhow::bail!("{} is a directory", path.display());
        }
        let rec = RecordingStreamBuilder::new(APPLICATION_ID)
            .recording_name(title)
            .enabled(true)
            .batcher_config(batcher())
            .save(path)
            .map_err(|e| rerun_error(path, e))?;
        // The simulation clock only: no wall-clock timeline.
        rec.set_log_time_enabled(false);
        rec.set_log_tick_enabled(false);
        Ok(Self {
            rec,
            path: path.to_owned(),
            bodies: Vec::new(),
            paths: Default::default(),
            phase: None,
            last_frame: None,
            frames: 0,
            periods: 0,
            robot: None,
        })
    }

    /// A robot run's recording (`hvs robot --rrd`): it ends with the run's stop, at its time;
    /// a dry run is fine when it ended without a fault.
    #[must_use]
    pub fn for_robot(mut self, dry_run: bool) -> Self {
        self.robot = Some(RobotEnd { dry_run });
        self
    }

    /// The shapes, the fixed bodies' poses, the pinhole, the series' names.
    fn log_static(&mut self, world: &SimWorld) -> Result<(), re_sdk::RecordingStreamError> {
        let scenario = world.scenario();
        let rec = &self.rec;
        rec.log_static("world", &ViewCoordinates::RIGHT_HAND_Z_UP())?;
        for entity in ["world/base", "world/gripper", "world/camera"] {
            rec.log_static(entity, &TransformAxes3D::new(0.1))?;
        }
        for mesh in SceneGeometry::new(world).body_meshes(world) {
            let BodyMesh {
                name,
                robot,
                fixed,
                positions,
                normals,
                color,
            } = mesh;
            let entity = if robot {
                format!("world/base/{name}")
            } else {
                format!("world/scene/{name}")
            };
            let [r, g, b] = color.map(srgb);
            rec.log_static(
                entity.as_str(),
                &Mesh3D::new(positions)
                    .with_vertex_normals(normals)
                    .with_albedo_factor([r, g, b]),
            )?;
            let body = Body {
                name,
                entity,
                robot,
                fixed,
            };
            if body.fixed
                && let Some(pose) = world.body_pose(&body.name)
            {
                rec.log_static(body.entity.as_str(), &transform(&pose))?;
            }
            self.bodies.push(body);
        }
        // The marker's squares, 1 mm in front of the board (its z points to the viewer).
        let marker = MarkerModel::default();
        let mut squares = Vec::new();
        for s in 0..4 {
            let c = marker.square_corners(s);
            for i in [0, 1, 2, 0, 2, 3] {
                squares.push([c[i].x as f32, c[i].y as f32, 0.001]);
            }
        }
        rec.log_static(
            "world/scene/marker",
            &transform(&scenario.true_world_from_marker()),
        )?;
        rec.log_static(
            "world/scene/marker",
            &Mesh3D::new(squares).with_albedo_factor([16_u8, 16, 16]),
        )?;

        let k = scenario.intrinsics();
        rec.log_static(
            "world/camera",
            &Pinhole::from_focal_length_and_resolution(
                [k.fx as f32, k.fy as f32],
                [k.width as f32, k.height as f32],
            )
            .with_principal_point([(k.cx + 0.5) as f32, (k.cy + 0.5) as f32])
            .with_image_plane_distance(0.3),
        )?;

        let names = ["θ̇1", "θ̇2", "θ̇3", "θ̇4", "θ̇5", "θ̇6", "ω", "v"];
        for (entity, name) in COMMAND_ENTITIES.iter().zip(names) {
            rec.log_static(*entity, &SeriesLines::new().with_names([name]))?;
        }
        for (entity, name) in [
            ("error/position", "|e_t| (m)"),
            ("error/rotation", "θ (rad)"),
            ("error/pixel", "RMS image error (px)"),
            ("error/lyapunov", "V (Eq. 36)"),
            ("error/true_distance", "true distance to the grasp pose (m)"),
        ] {
            rec.log_static(entity, &SeriesLines::new().with_names([name]))?;
        }
        Ok(())
    }

    fn set_time(&self, t: f64) {
        self.rec.set_duration_secs(TIMELINE, t);
    }

    /// Poses every moving body, the base, the gripper and the camera at the world's time.
    pub fn record_world(&mut self, world: &SimWorld) -> anyhow::Result<()> {
        self.log_world(world)
            .map_err(|e| rerun_error(&self.path, e))
    }

    fn log_world(&self, world: &SimWorld) -> Result<(), re_sdk::RecordingStreamError> {
        self.set_time(world.time_secs());
        let rec = &self.rec;
        let world_from_base = world.true_world_from_base();
        rec.log("world/base", &transform(&world_from_base))?;
        let base_from_world = world_from_base.inverse();
        for body in self.bodies.iter().filter(|b| !b.fixed) {
            let Some(pose) = world.body_pose(&body.name) else {
                continue;
            };
            let pose = if body.robot {
                base_from_world * pose
            } else {
                pose
            };
            rec.log(body.entity.as_str(), &transform(&pose))?;
        }
        if let Some(p) = world.true_world_from_gripper() {
            rec.log("world/gripper", &transform(&p))?;
        }
        if let Some(p) = world.true_world_from_camera() {
            rec.log("world/camera", &transform(&p))?;
        }
        Ok(())
    }

    /// Logs what does not change (the shapes, the fixed bodies, the pinhole, the series' names)
    /// from the world at its start: first, before any other record.
    pub fn start(&mut self, world: &SimWorld) -> anyhow::Result<()> {
        self.log_static(world)
            .map_err(|e| rerun_error(&self.path, e))
    }

    /// Records one control period's sample, at the period's start (`hvs robot`'s periods).
    pub fn record_sample(&mut self, sample: &Sample) -> anyhow::Result<()> {
        self.log_sample(sample)
            .map_err(|e| rerun_error(&self.path, e))?;
        self.periods += 1;
        Ok(())
    }

    fn log_sample(&mut self, s: &Sample) -> Result<(), re_sdk::RecordingStreamError> {
        self.set_time(s.t);
        let rec = &self.rec;
        for (entity, v) in COMMAND_ENTITIES.iter().zip(s.command.iter()) {
            if v.is_finite() {
                rec.log(*entity, &Scalars::single(*v))?;
            }
        }
        for (entity, v) in [
            ("error/position", s.pos_error),
            ("error/rotation", s.rot_error),
            ("error/pixel", s.pixel_error),
            ("error/lyapunov", s.lyapunov),
            ("error/true_distance", s.true_distance),
        ] {
            if v.is_finite() {
                rec.log(entity, &Scalars::single(v))?;
            }
        }
        let detected: Vec<[f32; 2]> = s.points.iter().flatten().map(pixel).collect();
        rec.log(
            "world/camera/detected",
            &Points2D::new(detected)
                .with_colors([[40_u8, 220, 60]])
                .with_radii([4.0_f32]),
        )?;
        rec.log(
            "world/camera/desired",
            &Points2D::new(s.desired.iter().map(pixel))
                .with_colors([[230_u8, 40, 40]])
                .with_radii([4.0_f32])
                .with_labels(["1", "2", "3", "4"]),
        )?;

        let base = [s.base.x as f32, s.base.y as f32, 0.0];
        let points = [
            Some(translation(&s.gripper)),
            s.estimated_gripper.as_ref().map(translation),
            s.raw_gripper.as_ref().map(translation),
            Some(base),
        ];
        for (i, point) in points.into_iter().enumerate() {
            let Some(p) = point.filter(|p| p.iter().all(|x| x.is_finite())) else {
                continue;
            };
            self.paths[i].push(p);
            rec.log(
                PATH_ENTITIES[i],
                &LineStrips3D::new([self.paths[i].iter().copied()])
                    .with_colors([PATH_COLORS[i]])
                    .with_radii([0.004_f32]),
            )?;
        }

        let phase = s.phase.name();
        if self.phase != Some(phase) {
            self.phase = Some(phase);
            rec.log("phase", &TextLog::new(phase).with_level(TextLogLevel::INFO))?;
        }
        Ok(())
    }

    /// Records a colour frame exposed at `stamp` (s) unless one with that stamp was.
    pub fn record_rgb(&mut self, rgb: &image::RgbImage, stamp: f64) -> anyhow::Result<()> {
        let (w, h) = rgb.dimensions();
        self.record_image(rgb.as_raw(), w, h, image::ExtendedColorType::Rgb8, stamp)
    }

    /// Records a grey frame (a camera's, as the detector read it) exposed at `stamp` (s)
    /// unless one with that stamp was.
    pub fn record_grey(&mut self, grey: &image::GrayImage, stamp: f64) -> anyhow::Result<()> {
        let (w, h) = grey.dimensions();
        self.record_image(grey.as_raw(), w, h, image::ExtendedColorType::L8, stamp)
    }

    /// Encodes the raw pixels as JPEG (in hvs-sim: [`hvs_sim::render::encode_jpeg`] says why)
    /// and logs them at `stamp`.
    fn record_image(
        &mut self,
        pixels: &[u8],
        width: u32,
        height: u32,
        colour: image::ExtendedColorType,
        stamp: f64,
    ) -> anyhow::Result<()> {
        if self.last_frame == Some(stamp) {
            return Ok(());
        }
        self.last_frame = Some(stamp);
        let jpeg = hvs_sim::render::encode_jpeg(pixels, width, height, colour, JPEG_QUALITY)
            .context("cannot encode a camera frame as JPEG")?;
        self.set_time(stamp);
        self.rec
            .log(
                "world/camera/image",
                &EncodedImage::from_file_contents(jpeg).with_media_type(MediaType::jpeg()),
            )
            .map_err(|e| rerun_error(&self.path, e))?;
        self.frames += 1;
        Ok(())
    }

    /// Records `outcome` in `phase` (a warning unless `ok`; at `t_secs` if given, else at the
    /// last time recorded).
    fn record_outcome(&self, outcome: &str, ok: bool, t_secs: Option<f64>) -> anyhow::Result<()> {
        if let Some(t) = t_secs {
            self.set_time(t);
        }
        let level = if ok {
            TextLogLevel::INFO
        } else {
            TextLogLevel::WARN
        };
        self.rec
            .log("phase", &TextLog::new(outcome).with_level(level))
            .map_err(|e| rerun_error(&self.path, e))
    }

    /// Closes the file (after [`Recorder::finish`]) and says what it holds.
    pub fn close(self) -> anyhow::Result<RrdSummary> {
        self.rec
            .flush_blocking()
            .map_err(|e| rerun_error(&self.path, e))?;
        let Self {
            rec,
            path,
            frames,
            periods,
            ..
        } = self;
        // The last handle: the file sink writes its footer and closes.
        drop(rec);
        let bytes = std::fs::metadata(&path)
            .with_context(|| format!("cannot read {}", path.display()))?
            .len();
        Ok(RrdSummary {
            path,
            bytes,
            frames,
            periods,
        })
    }
}

/// The simulated world a recorder is shown, when it is one.
fn world_of(scene: Option<&dyn std::any::Any>) -> Option<&SimWorld> {
    scene.and_then(|s| s.downcast_ref::<SimWorld>())
}

impl Recorder for RrdRecorder {
    fn wants_frames(&self) -> bool {
        true
    }

    fn wants_colour(&self) -> bool {
        true
    }

    fn start(&mut self, start: &RunStart<'_>) -> Result<(), RecordError> {
        if let Some(world) = world_of(start.scene) {
            RrdRecorder::start(self, world)?;
        }
        Ok(())
    }

    fn frame(
        &mut self,
        _index: usize,
        frame: &hvs_control::robot::Frame,
    ) -> Result<(), RecordError> {
        match &frame.colour {
            Some(rgb) => self.record_rgb(rgb, frame.stamp_secs)?,
            None => self.record_grey(&frame.image, frame.stamp_secs)?,
        }
        Ok(())
    }

    fn period(&mut self, view: &PeriodView<'_>) -> Result<(), RecordError> {
        if let Some(world) = world_of(view.scene) {
            self.record_world(world)?;
        }
        self.record_sample(view.sample)?;
        Ok(())
    }

    fn finish(&mut self, end: &RunEnd<'_>) -> Result<(), RecordError> {
        // An episode's world at its end; a robot run's recording ends with its last period's.
        if let (None, Some(world)) = (self.robot, world_of(end.scene)) {
            self.record_world(world)?;
        }
        let result = end.result;
        match self.robot {
            Some(robot) => {
                let stop = &result.stop;
                let ok = if robot.dry_run {
                    stop.kind.is_clean()
                } else {
                    crate::output::robot_succeeded(result)
                };
                let text = format!("stopped at {:.2} s: {}", stop.t_secs, stop.reason);
                self.record_outcome(&text, ok, Some(stop.t_secs))?;
            }
            None => {
                let (text, ok) = match (crate::output::succeeded(result), &result.failure) {
                    (true, _) => ("success: grasp pose reached, bottle held".to_owned(), true),
                    (false, Some(why)) => (format!("failed: {why}"), false),
                    (false, None) => (format!("failed: {}", result.outcome().name()), false),
                };
                self.record_outcome(&text, ok, None)?;
            }
        }
        Ok(())
    }
}
