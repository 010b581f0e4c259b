//! Monte Carlo over a scenario: the `[randomize]` section draws the start, the scene, the
//! camera, the controller's calibration, faults and gains of each episode of a batch.
//!
//! Each entry is a distribution: `{ uniform = [a, b] }`, `{ normal = [mean, std] }`,
//! `{ choice = [x, y, ...] }` (one of them, equally likely), or a grid `{ values = [x, y, ...] }`
//! that is crossed with every other grid (a sweep: each combination is a *cell*). Vector settings
//! (joint jitter, offsets per axis) draw each component independently from the one distribution.
//! Draws are clamped to the setting's valid range (a normal has unbounded tails).
//!
//! Episode `k` of a batch with seed `S` draws everything from one random stream seeded with
//! [`episode_seed`]`(S, k)`, which also seeds the episode's sensor noise, so an episode can be
//! re-run alone, bit for bit. Its grid cell is `k mod cells` (cells interleave, so a batch cut
//! short covers all of them). Parameters are drawn in the order of [`PARAMETERS`]; a start from
//! which the marker is not fully in view is drawn again (all parameters), at most
//! `max_redraws` times, unless `keep_unseen_starts`.

use hvs_control::kinematics::{ArmJoints, BasePose, MobileManipulator};
use hvs_control::vision::MarkerModel;
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::Scenario;
use crate::error::Result;
use crate::noise::Noise;

/// One distribution, as written in the scenario file.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Distribution {
    /// Uniform on `[a, b]`.
    pub uniform: Option<[f64; 2]>,
    /// Normal with `[mean, std]`.
    pub normal: Option<[f64; 2]>,
    /// One of these values, equally likely.
    pub choice: Option<Vec<f64>>,
    /// A grid: every value, crossed with the other grids.
    pub values: Option<Vec<f64>>,
}

impl Distribution {
    fn check(&self) -> std::result::Result<(), String> {
        let set = [
            self.uniform.is_some(),
            self.normal.is_some(),
            self.choice.is_some(),
            self.values.is_some(),
        ]
        .iter()
        .filter(|x| **x)
        .count();
        if set != 1 {
            return Err(
                "needs exactly one of `uniform = [a, b]`, `normal = [mean, std]`, `choice = [...]`, `values = [...]`"
                    .into(),
            );
        }
        if let Some([a, b]) = self.uniform
            && !(a.is_finite() && b.is_finite() && a <= b)
        {
            return Err(format!("uniform needs finite a <= b, got [{a}, {b}]"));
        }
        if let Some([m, s]) = self.normal
            && !(m.is_finite() && s.is_finite() && s >= 0.0)
        {
            return Err(format!(
                "normal needs a finite mean and std >= 0, got [{m}, {s}]"
            ));
        }
        for (what, v) in [("choice", &self.choice), ("values", &self.values)] {
            if let Some(v) = v
                && (v.is_empty() || !v.iter().all(|x| x.is_finite()))
            {
                return Err(format!("{what} needs at least one value, all finite"));
            }
        }
        Ok(())
    }

    /// The grid values, when this is a grid.
    fn grid(&self) -> Option<&[f64]> {
        self.values.as_deref()
    }

    /// A draw (a grid takes its cell's value elsewhere).
    fn draw(&self, rng: &mut Noise) -> f64 {
        if let Some([a, b]) = self.uniform {
            a + (b - a) * (1.0 - rng.uniform())
        } else if let Some([m, s]) = self.normal {
            m + rng.gaussian(s)
        } else if let Some(v) = &self.choice {
            let i = ((rng.uniform() * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
            v[i]
        } else {
            f64::NAN
        }
    }
}

/// `[randomize.start]`: where the episode starts.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartRandom {
    /// Distance of the base from the marker's foot point on the ground (m).
    pub distance: Option<Distribution>,
    /// Bearing of the base from the marker's normal, counter-clockwise about z (rad).
    pub bearing: Option<Distribution>,
    /// Heading of the base off the direction that faces the marker (rad).
    pub heading: Option<Distribution>,
    /// Added to each start joint (rad).
    pub joint_jitter: Option<Distribution>,
}

/// `[randomize.scene]`: the scene, off what the controller is told.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneRandom {
    /// The board's placement error along each marker axis (m).
    pub marker_offset: Option<Distribution>,
    /// The board's placement error about each marker axis (rad).
    pub marker_rotation: Option<Distribution>,
    /// Added to the bottle's position on the table, each of x and y (m).
    pub bottle_offset: Option<Distribution>,
    /// The table's height (m).
    pub table_height: Option<Distribution>,
}

/// `[randomize.camera]`: the image.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraRandom {
    /// Sensor noise, grey levels.
    pub image_std: Option<Distribution>,
    /// Grey levels added.
    pub brightness: Option<Distribution>,
    /// Gain about mid-grey.
    pub contrast: Option<Distribution>,
    /// Probability that a frame is lost.
    pub drop_probability: Option<Distribution>,
    /// Control periods of latency (rounded to whole periods).
    pub latency_periods: Option<Distribution>,
}

/// `[randomize.controller]`: the controller's calibration errors.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerRandom {
    /// Scale of each focal length.
    pub focal_scale: Option<Distribution>,
    /// Offset of the principal point, each axis (px).
    pub principal_offset_px: Option<Distribution>,
    /// Hand-eye translation error, each axis (m).
    pub hand_eye_translation: Option<Distribution>,
    /// Hand-eye rotation error, each axis (rad).
    pub hand_eye_rotation: Option<Distribution>,
}

/// `[randomize.odometry]`: the robot's own sensors.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometryRandom {
    /// Relative noise of each wheel-speed reading (slip, as odometry sees it).
    pub wheel_speed_std: Option<Distribution>,
    /// Joint encoder noise (rad).
    pub encoder_std_rad: Option<Distribution>,
}

/// `[randomize.servo]`: the controller's gains.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoRandom {
    /// HVS κ (1/s).
    pub hvs_kappa: Option<Distribution>,
    /// HVS λ (1/s).
    pub hvs_lambda: Option<Distribution>,
    /// IBVS λ (1/s).
    pub ibvs_gain: Option<Distribution>,
    /// PBVS κ (1/s).
    pub pbvs_gain: Option<Distribution>,
}

/// `[randomize]`: what a batch draws per episode (everything optional).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomizeSetup {
    /// Keep starts from which the marker is not fully in view (default: false: redraw).
    pub keep_unseen_starts: bool,
    /// At most this many redraws of an episode's parameters (default: 50).
    pub max_redraws: u32,
    /// The start.
    pub start: StartRandom,
    /// The scene.
    pub scene: SceneRandom,
    /// The image.
    pub camera: CameraRandom,
    /// The controller's calibration.
    pub controller: ControllerRandom,
    /// The robot's sensors.
    pub odometry: OdometryRandom,
    /// The gains.
    pub servo: ServoRandom,
}

impl Default for RandomizeSetup {
    fn default() -> Self {
        Self {
            keep_unseen_starts: false,
            max_redraws: 50,
            start: StartRandom::default(),
            scene: SceneRandom::default(),
            camera: CameraRandom::default(),
            controller: ControllerRandom::default(),
            odometry: OdometryRandom::default(),
            servo: ServoRandom::default(),
        }
    }
}

/// Every parameter `[randomize]` knows: its name (`table.key` under `[randomize]`) and how many
/// components it draws. The order is the order of the draws.
pub const PARAMETERS: [(&str, usize); 23] = [
    ("start.distance", 1),
    ("start.bearing", 1),
    ("start.heading", 1),
    ("start.joint_jitter", 6),
    ("scene.marker_offset", 3),
    ("scene.marker_rotation", 3),
    ("scene.bottle_offset", 2),
    ("scene.table_height", 1),
    ("camera.image_std", 1),
    ("camera.brightness", 1),
    ("camera.contrast", 1),
    ("camera.drop_probability", 1),
    ("camera.latency_periods", 1),
    ("controller.focal_scale", 2),
    ("controller.principal_offset_px", 2),
    ("controller.hand_eye_translation", 3),
    ("controller.hand_eye_rotation", 3),
    ("odometry.wheel_speed_std", 1),
    ("odometry.encoder_std_rad", 1),
    ("servo.hvs_kappa", 1),
    ("servo.hvs_lambda", 1),
    ("servo.ibvs_gain", 1),
    ("servo.pbvs_gain", 1),
];

impl RandomizeSetup {
    /// The distribution of parameter `name` (one of [`PARAMETERS`]).
    fn get(&self, name: &str) -> Option<&Distribution> {
        match name {
            "start.distance" => self.start.distance.as_ref(),
            "start.bearing" => self.start.bearing.as_ref(),
            "start.heading" => self.start.heading.as_ref(),
            "start.joint_jitter" => self.start.joint_jitter.as_ref(),
            "scene.marker_offset" => self.scene.marker_offset.as_ref(),
            "scene.marker_rotation" => self.scene.marker_rotation.as_ref(),
            "scene.bottle_offset" => self.scene.bottle_offset.as_ref(),
            "scene.table_height" => self.scene.table_height.as_ref(),
            "camera.image_std" => self.camera.image_std.as_ref(),
            "camera.brightness" => self.camera.brightness.as_ref(),
            "camera.contrast" => self.camera.contrast.as_ref(),
            "camera.drop_probability" => self.camera.drop_probability.as_ref(),
            "camera.latency_periods" => self.camera.latency_periods.as_ref(),
            "controller.focal_scale" => self.controller.focal_scale.as_ref(),
            "controller.principal_offset_px" => self.controller.principal_offset_px.as_ref(),
            "controller.hand_eye_translation" => self.controller.hand_eye_translation.as_ref(),
            "controller.hand_eye_rotation" => self.controller.hand_eye_rotation.as_ref(),
            "odometry.wheel_speed_std" => self.odometry.wheel_speed_std.as_ref(),
            "odometry.encoder_std_rad" => self.odometry.encoder_std_rad.as_ref(),
            "servo.hvs_kappa" => self.servo.hvs_kappa.as_ref(),
            "servo.hvs_lambda" => self.servo.hvs_lambda.as_ref(),
            "servo.ibvs_gain" => self.servo.ibvs_gain.as_ref(),
            "servo.pbvs_gain" => self.servo.pbvs_gain.as_ref(),
            _ => None,
        }
    }

    /// The parameters that are set, with their distributions, in draw order.
    fn entries(&self) -> impl Iterator<Item = (&'static str, usize, &Distribution)> {
        PARAMETERS
            .iter()
            .filter_map(|&(name, n)| self.get(name).map(|d| (name, n, d)))
    }

    /// Whether anything is randomized.
    pub fn is_empty(&self) -> bool {
        self.entries().next().is_none()
    }

    /// The grids, in draw order: parameter name and values.
    pub fn grids(&self) -> Vec<(&'static str, &[f64])> {
        self.entries()
            .filter_map(|(name, _, d)| d.grid().map(|v| (name, v)))
            .collect()
    }

    /// Number of grid cells (1 without grids).
    pub fn cells(&self) -> usize {
        self.grids().iter().map(|(_, v)| v.len()).product()
    }

    /// The grid values of cell `c` (mixed radix over the grids in draw order, the first fastest).
    pub fn cell_values(&self, c: usize) -> Vec<(&'static str, f64)> {
        let mut rest = c;
        self.grids()
            .into_iter()
            .map(|(name, v)| {
                let i = rest % v.len();
                rest /= v.len();
                (name, v[i])
            })
            .collect()
    }

    /// Checks every distribution: the first bad one as `(parameter, why)`.
    pub(crate) fn check(&self) -> std::result::Result<(), (&'static str, String)> {
        for (name, _, d) in self.entries() {
            d.check().map_err(|why| (name, why))?;
        }
        if self.max_redraws > 10_000 {
            return Err(("max_redraws", "must be at most 10000".into()));
        }
        let cells = self
            .grids()
            .iter()
            .try_fold(1usize, |acc, (_, v)| acc.checked_mul(v.len()));
        if cells.is_none_or(|c| c > 100_000) {
            return Err(("values", "the grids cross to more than 100000 cells".into()));
        }
        Ok(())
    }
}

/// The random stream seed of episode `k` of a batch seeded `seed`: SplitMix64's finalizer of
/// `seed · 0x9E3779B97F4A7C15 + k` (a bijection of `k` for each seed).
pub fn episode_seed(seed: u64, k: u64) -> u64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k)
        .wrapping_add(0x632B_E59B_D9B4_E019);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// What was drawn for one episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeDraw {
    /// The episode's index in the batch.
    pub index: u64,
    /// Its random stream seed ([`episode_seed`]).
    pub seed: u64,
    /// Its grid cell.
    pub cell: usize,
    /// How many draws were refused because the marker was not fully in view at the start.
    pub redraws: u32,
    /// Whether the marker is fully in view at the start (false only when the redraws ran out, or
    /// with `keep_unseen_starts`).
    pub marker_in_view: bool,
    /// Every drawn value: `name` or `name[i]` for vector parameters, in draw order.
    pub values: Vec<(String, f64)>,
}

impl Scenario {
    /// Episode `k` of a batch seeded `seed`: this scenario with its `[randomize]` draws applied
    /// (and `[randomize]` kept, so the result can be drawn from again only by index).
    pub fn draw_episode(
        &self,
        model: &MobileManipulator,
        seed: u64,
        k: u64,
    ) -> Result<(Scenario, EpisodeDraw)> {
        let r = &self.randomize;
        let episode = episode_seed(seed, k);
        let mut rng = Noise::new(episode);
        let cell = (k % r.cells() as u64) as usize;
        let grid = r.cell_values(cell);
        let mut redraws = 0;
        loop {
            let mut values = Vec::new();
            for (name, n, d) in r.entries() {
                let grid_value = grid.iter().find(|(g, _)| *g == name).map(|(_, v)| *v);
                for i in 0..n {
                    let v = grid_value.unwrap_or_else(|| d.draw(&mut rng));
                    let label = if n == 1 {
                        name.to_owned()
                    } else {
                        format!("{name}[{i}]")
                    };
                    values.push((label, v));
                }
            }
            let mut s = self.clone();
            s.noise.seed = episode;
            s.apply(&values);
            s.validate()?;
            let in_view = s.marker_in_view_at_start(model);
            if in_view || r.keep_unseen_starts || redraws >= r.max_redraws {
                let draw = EpisodeDraw {
                    index: k,
                    seed: episode,
                    cell,
                    redraws,
                    marker_in_view: in_view,
                    values,
                };
                return Ok((s, draw));
            }
            redraws += 1;
        }
    }

    /// Whether the camera sees all 16 square corners of the board at the start (3 px inside the
    /// image), from the kinematic model (before any physics).
    pub fn marker_in_view_at_start(&self, model: &MobileManipulator) -> bool {
        let camera = model
            .kinematics(&self.base(), &self.joints())
            .world_from_camera;
        let camera_from_marker = camera.inverse() * self.true_world_from_marker();
        let k = self.intrinsics();
        let marker = MarkerModel::default();
        (0..4).flat_map(|s| marker.square_corners(s)).all(|c| {
            let p = camera_from_marker * Point3::new(c.x, c.y, 0.0);
            let px = k.project(&p);
            let margin = 3.0;
            p.z > 0.05
                && px.x >= margin
                && px.y >= margin
                && px.x <= f64::from(k.width) - 1.0 - margin
                && px.y <= f64::from(k.height) - 1.0 - margin
        })
    }

    /// Applies drawn values (clamped to each setting's range).
    fn apply(&mut self, values: &[(String, f64)]) {
        let get = |name: &str| values.iter().find(|(n, _)| n == name).map(|(_, v)| *v);
        let vector = |name: &str, n: usize| -> Option<Vec<f64>> {
            (0..n).map(|i| get(&format!("{name}[{i}]"))).collect()
        };
        // The start as distance and bearing from the marker's foot point, and heading off facing it.
        let [mx, my, _] = self.marker.centre;
        let nominal = self.base();
        let (dx, dy) = (nominal.x - mx, nominal.y - my);
        let normal_angle = self.marker.yaw;
        let distance = get("start.distance").map_or((dx * dx + dy * dy).sqrt(), |d| d.max(0.3));
        let bearing = get("start.bearing").unwrap_or_else(|| dy.atan2(dx) - normal_angle);
        let (x, y) = (
            mx + distance * (normal_angle + bearing).cos(),
            my + distance * (normal_angle + bearing).sin(),
        );
        let facing = (my - y).atan2(mx - x);
        let heading_off = get("start.heading").unwrap_or_else(|| {
            let off = nominal.alpha - (-dy).atan2(-dx);
            (off + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
        });
        let base = BasePose::new(x, y, facing + heading_off);
        self.robot.base = [base.x, base.y, base.alpha];
        if let Some(j) = vector("start.joint_jitter", 6) {
            let q = ArmJoints::from(self.robot.joints) + ArmJoints::from_column_slice(&j);
            self.robot.joints = q.into();
        }
        if let Some(o) = vector("scene.marker_offset", 3) {
            self.marker.placement_error[..3].copy_from_slice(&o);
        }
        if let Some(o) = vector("scene.marker_rotation", 3) {
            self.marker.placement_error[3..].copy_from_slice(&o);
        }
        if let Some(o) = vector("scene.bottle_offset", 2) {
            self.bottle.position[0] += o[0];
            self.bottle.position[1] += o[1];
        }
        if let Some(h) = get("scene.table_height") {
            self.table.size[2] = h.max(0.05);
        }
        if let Some(v) = get("camera.image_std") {
            self.noise.image_std = v.clamp(0.0, 40.0);
        }
        if let Some(v) = get("camera.brightness") {
            self.camera.brightness = v.clamp(-255.0, 255.0);
        }
        if let Some(v) = get("camera.contrast") {
            self.camera.contrast = v.clamp(0.0, 10.0);
        }
        if let Some(v) = get("camera.drop_probability") {
            self.camera.drop_probability = v.clamp(0.0, 1.0);
        }
        if let Some(v) = get("camera.latency_periods") {
            self.camera.latency_periods = v.round().clamp(0.0, 20.0) as u32;
        }
        if let Some(v) = vector("controller.focal_scale", 2) {
            self.controller.focal_scale = [v[0].clamp(0.5, 2.0), v[1].clamp(0.5, 2.0)];
        }
        if let Some(v) = vector("controller.principal_offset_px", 2) {
            self.controller.principal_offset_px = [v[0], v[1]];
        }
        if let Some(v) = vector("controller.hand_eye_translation", 3) {
            self.controller.hand_eye_error[..3].copy_from_slice(&v);
        }
        if let Some(v) = vector("controller.hand_eye_rotation", 3) {
            for (e, x) in self.controller.hand_eye_error[3..].iter_mut().zip(v) {
                *e = x.clamp(-0.5, 0.5);
            }
        }
        if let Some(v) = get("odometry.wheel_speed_std") {
            self.noise.wheel_speed_std = v.max(0.0);
        }
        if let Some(v) = get("odometry.encoder_std_rad") {
            self.noise.encoder_std_rad = v.max(0.0);
        }
        let gain = |v: f64| v.max(1e-3);
        if let Some(v) = get("servo.hvs_kappa") {
            self.servo.hvs_gains[0] = gain(v);
        }
        if let Some(v) = get("servo.hvs_lambda") {
            self.servo.hvs_gains[1] = gain(v);
        }
        if let Some(v) = get("servo.ibvs_gain") {
            self.servo.ibvs_gain = gain(v);
        }
        if let Some(v) = get("servo.pbvs_gain") {
            self.servo.pbvs_gain = gain(v);
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use hvs_control::kinematics::{LinkNames, default_robot};

    fn model() -> MobileManipulator {
        MobileManipulator::from_urdf(&default_robot(), &LinkNames::default()).unwrap()
    }

    fn scenario(randomize: &str) -> Scenario {
        Scenario::from_toml(&format!("[randomize]\n{randomize}"), "test.toml").unwrap()
    }

    #[test]
    fn no_draws_keep_the_scenario_and_the_start_geometry_round_trips() {
        let s = Scenario::default();
        let (d, draw) = s.draw_episode(&model(), 5, 3).unwrap();
        assert!(draw.values.is_empty());
        assert_eq!(d.noise.seed, episode_seed(5, 3));
        for (a, b) in d.robot.base.iter().zip(s.robot.base) {
            assert!(
                (a - b).abs() < 1e-12,
                "{:?} vs {:?}",
                d.robot.base,
                s.robot.base
            );
        }
        // The paper's start is 3.0 m from the marker's foot point, 30° off its normal.
        let s = scenario(
            "start.distance = { values = [3.0] }\nstart.bearing = { values = [0.5236] }\nstart.heading = { values = [0.0] }\n",
        );
        let (d, _) = s.draw_episode(&model(), 1, 0).unwrap();
        let [x, y, a] = d.robot.base;
        assert!(
            (x - 1.5).abs() < 1e-3 && (y + 2.598).abs() < 1e-3 && (a - 2.0944).abs() < 1e-3,
            "{:?}",
            d.robot.base
        );
    }

    #[test]
    fn draws_follow_their_distributions_and_grids_cross() {
        let s = scenario(
            "start.distance = { uniform = [2.5, 3.5] }\nstart.joint_jitter = { normal = [0.0, 0.01] }\ncamera.latency_periods = { choice = [0, 2] }\ncamera.drop_probability = { values = [0.0, 0.1, 0.2] }\ncamera.image_std = { values = [1.0, 3.0] }\n",
        );
        assert_eq!(s.randomize.cells(), 6);
        let m = model();
        let mut distances = Vec::new();
        for k in 0..60 {
            let (d, draw) = s.draw_episode(&m, 9, k).unwrap();
            let get = |n: &str| draw.values.iter().find(|(x, _)| x == n).unwrap().1;
            let dist = get("start.distance");
            assert!((2.5..=3.5).contains(&dist), "{dist}");
            distances.push(dist);
            assert!([0, 2].contains(&d.camera.latency_periods));
            // Cell k mod 6, the grids in draw order, the first fastest: image noise, then drops.
            let cell = (k % 6) as usize;
            assert_eq!(draw.cell, cell);
            assert_eq!(d.noise.image_std, [1.0, 3.0][cell % 2]);
            assert_eq!(d.camera.drop_probability, [0.0, 0.1, 0.2][cell / 2]);
            assert_eq!(
                draw.values
                    .iter()
                    .filter(|(n, _)| n.starts_with("start.joint_jitter["))
                    .count(),
                6
            );
            // The same (seed, k) draws the same.
            assert_eq!(s.draw_episode(&m, 9, k).unwrap().1, draw);
        }
        let mean = distances.iter().sum::<f64>() / distances.len() as f64;
        assert!((mean - 3.0).abs() < 0.15, "mean {mean}");
    }

    #[test]
    fn starts_without_the_marker_in_view_are_drawn_again() {
        // Headings off by up to 90°: many starts do not see the marker.
        let s = scenario("start.heading = { uniform = [-1.5, 1.5] }\n");
        let m = model();
        let mut redraws = 0;
        for k in 0..20 {
            let (d, draw) = s.draw_episode(&m, 2, k).unwrap();
            assert!(
                draw.marker_in_view && d.marker_in_view_at_start(&m),
                "episode {k}"
            );
            redraws += draw.redraws;
        }
        assert!(redraws > 5, "only {redraws} redraws");
        let keep =
            scenario("keep_unseen_starts = true\nstart.heading = { uniform = [-1.5, 1.5] }\n");
        let unseen = (0..20)
            .filter(|&k| !keep.draw_episode(&m, 2, k).unwrap().1.marker_in_view)
            .count();
        assert!(unseen > 0);
    }

    #[test]
    fn episode_seeds_differ() {
        let seeds: std::collections::BTreeSet<u64> =
            (0..1000).map(|k| episode_seed(1, k)).collect();
        assert_eq!(seeds.len(), 1000);
        assert_ne!(episode_seed(1, 0), episode_seed(2, 0));
    }
}
