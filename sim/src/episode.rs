//! One episode of the paper's experiment: the servo-and-grasp task of hvs-control driving the
//! simulated robot through its rendered camera, with ground truth logged beside the loop's
//! estimates (the loop never sees it) and the wall-clock time split by stage.

use std::time::Instant;

use hvs_control::gain::Gain;
use hvs_control::grasp::{GraspSettings, GraspTask, Phase, TaskStep};
use hvs_control::ibvs::Ibvs;
use hvs_control::kinematics::{BasePose, Command};
use hvs_control::law::{LawOutput, ServoLaw};
use hvs_control::pbvs::Pbvs;
use hvs_control::saturation::VelocityLimits;
use hvs_control::servo_loop::{ServoConfig, ServoLoop, ServoTarget, StepStatus};
use hvs_control::vision::MarkerModel;
use nalgebra::{Isometry3, Vector2, Vector3};
use serde::Serialize;

use crate::camera::SimCamera;
use crate::error::Result;
use crate::scenario::{Scenario, pose_error};
use crate::world::SimWorld;

/// The three laws the paper compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Image-based (Eq. 31).
    Ibvs,
    /// Position-based (Eq. 27).
    Pbvs,
    /// The hybrid law (Eq. 33).
    Hvs,
}

impl Method {
    /// All three, in the paper's Table 1 order.
    pub const ALL: [Self; 3] = [Self::Ibvs, Self::Pbvs, Self::Hvs];

    /// The lower-case name (`ibvs`, `pbvs`, `hvs`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Ibvs => "ibvs",
            Self::Pbvs => "pbvs",
            Self::Hvs => "hvs",
        }
    }

    /// The law with the scenario's gains (the paper's by default).
    pub fn law(self, scenario: &Scenario) -> ServoLaw {
        let s = &scenario.servo;
        let ibvs = |g| Ibvs {
            gain: Gain::Constant(g),
            ..Ibvs::default()
        };
        let pbvs = |g| Pbvs {
            gain: Gain::Constant(g),
            ..Pbvs::default()
        };
        match self {
            Self::Ibvs => ServoLaw::Ibvs(ibvs(s.ibvs_gain)),
            Self::Pbvs => ServoLaw::Pbvs(pbvs(s.pbvs_gain)),
            Self::Hvs => ServoLaw::Hybrid {
                pbvs: pbvs(s.hvs_gains[0]),
                ibvs: ibvs(s.hvs_gains[1]),
            },
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How to run an episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeOptions {
    /// The law.
    pub method: Method,
    /// Filter the gripper pose with the Kalman filter (the paper does).
    pub kalman: bool,
}

impl EpisodeOptions {
    /// The paper's set-up for `method`.
    pub fn new(method: Method) -> Self {
        Self {
            method,
            kalman: true,
        }
    }
}

/// Wall-clock seconds spent in each stage.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    /// Rapier steps.
    pub physics: f64,
    /// Rendering and reading back the camera frames.
    pub render: f64,
    /// Marker detection.
    pub detect: f64,
    /// Planar pose.
    pub pose: f64,
    /// Frame chain, filter, law, J⁺, saturation, the grasp task.
    pub control: f64,
}

impl StageTimes {
    /// The sum.
    pub fn total(&self) -> f64 {
        self.physics + self.render + self.detect + self.pose + self.control
    }
}

/// One control period, as logged.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Simulated time at the start of the period (s).
    pub t: f64,
    /// The task's phase in this period.
    pub phase: Phase,
    /// Ground truth: the base's planar pose.
    pub base: BasePose,
    /// Ground truth: the base's forward speed (m/s).
    pub base_speed: f64,
    /// Ground truth: the gripper pose.
    pub gripper: Isometry3<f64>,
    /// The loop's Kalman-filtered gripper pose (camera-only without the filter).
    pub estimated_gripper: Option<Isometry3<f64>>,
    /// The loop's camera-only gripper pose (Eq. 51).
    pub raw_gripper: Option<Isometry3<f64>>,
    /// The command sent, `(θ̇1..θ̇6, ω, v)`.
    pub command: Command,
    /// Detected marker points (px).
    pub points: Option<[Vector2<f64>; 4]>,
    /// Desired marker points of the current stage's target (px).
    pub desired: [Vector2<f64>; 4],
    /// The loop's position error |e_t| (m), NaN when not servoing.
    pub pos_error: f64,
    /// The loop's rotation error θ (rad), NaN when not servoing.
    pub rot_error: f64,
    /// RMS image error of the four points (px), NaN when not servoing.
    pub pixel_error: f64,
    /// The Lyapunov function of Eq. (36), NaN when not servoing.
    pub lyapunov: f64,
    /// Ground truth: distance of the gripper to the grasp pose (m).
    pub true_distance: f64,
    /// Whether the marker was detected this period.
    pub marker_visible: bool,
    /// Whether the loop servoed on its filter's prediction this period (no measurement).
    pub coasting: bool,
    /// Age of the frame measured this period (s).
    pub frame_age: Option<f64>,
    /// Where the marker tracker looked, when it searched a frame this period.
    pub search: Option<hvs_control::vision::Search>,
    /// The target counted as reached this period because the servoing stalled near it.
    pub stalled: bool,
}

/// The whole episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeResult {
    /// The law.
    pub method: Method,
    /// Every control period.
    pub samples: Vec<Sample>,
    /// The grasp pose was reached (the documented criterion).
    pub converged: bool,
    /// Ground truth: the bottle was lifted clear of the table and is in the fingers.
    pub grasped: bool,
    /// The gripper reports something held after lifting (what a real robot would know).
    pub gripper_holding: bool,
    /// Simulated time until the pre-grasp pose was reached (s).
    pub pre_grasp_secs: Option<f64>,
    /// Simulated time until the grasp pose was reached (s).
    pub grasp_pose_secs: Option<f64>,
    /// Control periods until the grasp pose was reached (or all of them).
    pub iterations: usize,
    /// Why the episode ended early, if it did.
    pub failure: Option<String>,
    /// Ground truth at the end: the bottle's tilt from upright (rad).
    pub bottle_tilt_rad: f64,
    /// Ground truth at the end: the bottle's bottom is below the table top (it fell off).
    pub bottle_fell: bool,
    /// Ground truth: an arm joint was outside its URDF position range in some period.
    pub joint_limit_exceeded: bool,
    /// Periods in which the loop met a non-finite number (and stopped the robot).
    pub nonfinite_periods: usize,
    /// Wall-clock time by stage.
    pub timing: StageTimes,
    /// Wall-clock time of the whole episode (s).
    pub wall_secs: f64,
}

/// How an episode ended, for counting failures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeOutcome {
    /// The grasp pose was reached and the bottle lifted and held.
    Success,
    /// The loop met a non-finite number.
    Numerical,
    /// An arm joint left its position range.
    JointLimit,
    /// The marker stayed unseen beyond the loop's timeout.
    MarkerLost,
    /// The bottle was knocked over or off the table.
    BottleKnockedOver,
    /// The episode's time ran out before the grasp pose.
    Timeout,
    /// The grasp pose was reached but the bottle was not lifted or not held.
    NotGrasped,
}

impl EpisodeOutcome {
    /// Every outcome, success first.
    pub const ALL: [Self; 7] = [
        Self::Success,
        Self::Numerical,
        Self::JointLimit,
        Self::MarkerLost,
        Self::BottleKnockedOver,
        Self::Timeout,
        Self::NotGrasped,
    ];

    /// The snake-case name (as in reports).
    pub fn name(self) -> &'static str {
        match self {
            Self::Success => "success",
            Self::Numerical => "numerical",
            Self::JointLimit => "joint_limit",
            Self::MarkerLost => "marker_lost",
            Self::BottleKnockedOver => "bottle_knocked_over",
            Self::Timeout => "timeout",
            Self::NotGrasped => "not_grasped",
        }
    }
}

/// A running episode.
pub struct Episode {
    world: SimWorld,
    camera: SimCamera,
    task: GraspTask,
    options: EpisodeOptions,
    /// Physics steps per control period.
    steps_per_period: u64,
    log: EpisodeLog,
}

impl std::fmt::Debug for Episode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Episode")
            .field("options", &self.options)
            .field("t", &self.world.time_secs())
            .field("phase", &self.task.phase())
            .finish_non_exhaustive()
    }
}

impl Episode {
    /// Builds the world, the camera and the task of `scenario`.
    pub fn new(scenario: &Scenario, options: EpisodeOptions) -> Result<Self> {
        Self::with_renderer(scenario, options, None)
    }

    /// As [`Episode::new`], the camera drawing with `renderer` if it has the right size (see
    /// [`Episode::finish_with_renderer`]).
    pub fn with_renderer(
        scenario: &Scenario,
        options: EpisodeOptions,
        renderer: Option<crate::render::Renderer>,
    ) -> Result<Self> {
        let world = SimWorld::new(scenario)?;
        let camera = SimCamera::with_renderer(&world, renderer)?;
        let task = grasp_task(scenario, &world, options, &TaskSettings::default())?;
        Ok(Self {
            world,
            camera,
            task,
            options,
            steps_per_period: (scenario.servo.period * scenario.physics.rate_hz).round() as u64,
            log: EpisodeLog::new(),
        })
    }

    /// The simulated world (ground truth).
    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    /// The camera (its last colour frame, for saving).
    pub fn camera(&self) -> &SimCamera {
        &self.camera
    }

    /// The camera, to change what it keeps ([`SimCamera::keep_colour`] for saving frames).
    pub fn camera_mut(&mut self) -> &mut SimCamera {
        &mut self.camera
    }

    /// The task.
    pub fn task(&self) -> &GraspTask {
        &self.task
    }

    /// The samples so far.
    pub fn samples(&self) -> &[Sample] {
        &self.log.samples
    }

    /// Whether the episode is over (grasp finished, failed, or timed out).
    pub fn is_finished(&self) -> bool {
        matches!(self.task.phase(), Phase::Done(_))
            || self.log.failure.is_some()
            || self.world.time_secs() >= self.world.scenario().servo.timeout
    }

    /// Exposes the frames due by now (see [`SimCamera::expose_due_frames`]), timing them.
    fn expose_due_frames(&mut self) -> Result<usize> {
        let clock = Instant::now();
        let exposed = self.camera.expose_due_frames(&self.world)?;
        self.log.timing.render += clock.elapsed().as_secs_f64();
        Ok(exposed)
    }

    /// Runs one control period: the frames due now, the task, then the physics until the next
    /// period, exposing the frames that fall due on the way (the loop sees them next period,
    /// with their own time stamps). Returns whether a frame was exposed at this period's start.
    /// Does nothing once finished.
    pub fn step(&mut self) -> Result<bool> {
        if self.is_finished() {
            return Ok(false);
        }
        let t = self.world.time_secs();
        let rendered = self.expose_due_frames()? > 0;
        self.camera.deliver(t);

        let desired = self.task.servo().target().desired.pixels;
        let clock = Instant::now();
        let step = match self.task.step(&mut self.world, &mut self.camera) {
            Ok(step) => step,
            Err(hvs_control::Error::MarkerLost { reason, secs }) => {
                self.log.failure = Some(marker_lost_message(&reason, secs));
                return Ok(rendered);
            }
            Err(e) => return Err(e.into()),
        };
        self.log
            .record(&self.world, &self.task, t, &step, desired, clock.elapsed());

        for i in 0..self.steps_per_period {
            let clock = Instant::now();
            self.world.step();
            self.log.timing.physics += clock.elapsed().as_secs_f64();
            // Frames due at the next period's start are exposed then.
            if i + 1 < self.steps_per_period {
                self.expose_due_frames()?;
            }
        }
        self.log.check_joint_limits(&self.world);
        Ok(rendered)
    }

    /// Runs to the end, calling `observe` after every period (progress, frame saving).
    pub fn run(mut self, mut observe: impl FnMut(&Self, bool)) -> Result<EpisodeResult> {
        while !self.is_finished() {
            let rendered = self.step()?;
            observe(&self, rendered);
        }
        Ok(self.finish())
    }

    /// Ends the episode and sums it up, handing back the renderer for the next episode.
    pub fn finish_with_renderer(self) -> (EpisodeResult, crate::render::Renderer) {
        let (result, camera) = self.finish_parts();
        (result, camera.into_renderer())
    }

    /// Ends the episode and sums it up.
    pub fn finish(self) -> EpisodeResult {
        self.finish_parts().0
    }

    fn finish_parts(self) -> (EpisodeResult, SimCamera) {
        let result = self
            .log
            .finish(&self.world, &self.task, self.options.method);
        (result, self.camera)
    }
}

/// The message of an episode that ended because the marker stayed unseen (what
/// [`EpisodeOutcome::MarkerLost`] recognises).
pub fn marker_lost_message(reason: &str, secs: f64) -> String {
    format!("marker not seen for {secs:.1} s (last reason: {reason})")
}

/// What a task run by something other than [`Episode`] changes (the real robot's loop).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSettings {
    /// Every velocity limit times this, in (0, 1] (default: 1, the scenario's).
    pub speed_scale: f64,
    /// A calibrated camera mount replacing the URDF's (and `[controller] hand_eye_error`).
    pub flange_from_camera: Option<Isometry3<f64>>,
}

impl Default for TaskSettings {
    fn default() -> Self {
        Self {
            speed_scale: 1.0,
            flange_from_camera: None,
        }
    }
}

/// The servo-and-grasp task of `scenario` for the robot of `world`: the controller's model (the
/// camera mount as it believes it: `[controller] hand_eye_error` on the URDF's, or the
/// settings' calibrated one), the target from the goal configuration, the law of `options`,
/// the velocity limits times the settings' scale.
pub fn grasp_task(
    scenario: &Scenario,
    world: &SimWorld,
    options: EpisodeOptions,
    settings: &TaskSettings,
) -> Result<GraspTask> {
    let model = {
        let m = world.model();
        let mount = settings.flange_from_camera.unwrap_or_else(|| {
            m.flange_from_camera() * pose_error(&scenario.controller.hand_eye_error)
        });
        m.clone().with_flange_from_camera(mount)
    };
    let marker = MarkerModel::default();
    let k = scenario.controller_intrinsics();
    let target = ServoTarget::from_configuration(
        &model,
        &marker,
        &scenario.world_from_marker(),
        &scenario.goal_base(),
        &scenario.goal_joints(),
        &k,
    );
    let s = &scenario.servo;
    let limits = VelocityLimits::from_arm(model.arm(), s.max_base_turn_rate, s.max_base_speed)?
        .scaled(settings.speed_scale)?;
    let mut config = ServoConfig::paper(limits);
    config.law = options.method.law(scenario);
    config.period_secs = s.period;
    config.coast_secs = s.coast;
    config.max_frame_age_secs = 2.0 * s.period;
    if !options.kalman {
        config.kalman = None;
    }
    let servo = ServoLoop::new(config, model, marker, target);
    let grasp = GraspSettings {
        standoff_m: s.standoff,
        ..GraspSettings::default()
    };
    Ok(GraspTask::new(servo, grasp, &k))
}

/// What an episode logs as it runs, whoever drives the robot (the simulator's [`Episode`], or
/// the real-robot loop with simulated parts): the samples with the world's ground truth beside
/// the loop's estimates, the wall time by stage and the faults met. [`EpisodeLog::finish`]
/// sums it up.
#[derive(Debug, Clone)]
pub struct EpisodeLog {
    /// Every control period so far.
    pub samples: Vec<Sample>,
    /// Wall-clock time by stage.
    pub timing: StageTimes,
    /// When the pre-grasp pose was reached (s).
    pub pre_grasp_secs: Option<f64>,
    /// Why the episode ended early, if it did.
    pub failure: Option<String>,
    /// An arm joint was outside its URDF position range in some period.
    pub joint_limit_exceeded: bool,
    /// Periods in which the loop met a non-finite number.
    pub nonfinite_periods: usize,
    started: Instant,
}

impl Default for EpisodeLog {
    fn default() -> Self {
        Self::new()
    }
}

impl EpisodeLog {
    /// An empty log; its wall clock starts now.
    pub fn new() -> Self {
        Self {
            samples: Vec::new(),
            timing: StageTimes::default(),
            pre_grasp_secs: None,
            failure: None,
            joint_limit_exceeded: false,
            nonfinite_periods: 0,
            started: Instant::now(),
        }
    }

    /// Logs one task step taken at time `t` (s) towards `desired` (the target's points when the
    /// period began), which took `elapsed` of wall time (detection and pose included).
    pub fn record(
        &mut self,
        world: &SimWorld,
        task: &GraspTask,
        t: f64,
        step: &TaskStep,
        desired: [Vector2<f64>; 4],
        elapsed: std::time::Duration,
    ) {
        let mut control = elapsed.as_secs_f64();
        if let Some(report) = &step.servo {
            if report.status == StepStatus::NonFinite {
                self.nonfinite_periods += 1;
            }
            self.timing.detect += report.timing.detect_secs;
            self.timing.pose += report.timing.pose_secs;
            control -= report.timing.detect_secs + report.timing.pose_secs;
            if step.phase == Phase::PreGrasp && task.phase() == Phase::Approach {
                self.pre_grasp_secs = Some(t);
            }
        }
        self.timing.control += control;
        self.samples.push(sample(world, task, t, step, desired));
    }

    /// Notes whether an arm joint of `world` is outside its URDF position range.
    pub fn check_joint_limits(&mut self, world: &SimWorld) {
        let q = world.true_joint_positions();
        self.joint_limit_exceeded |= world
            .model()
            .arm()
            .joints()
            .iter()
            .zip(q.iter())
            .any(|(j, &qi)| qi < j.limits.lower || qi > j.limits.upper);
    }

    /// Sums the episode up from the world's final state: converged, grasped (ground truth:
    /// lifted clear of the table and in the fingers), held (what the gripper reports), the
    /// bottle's state. Without a failure and a finished task, the failure is a time-out.
    pub fn finish(mut self, world: &SimWorld, task: &GraspTask, method: Method) -> EpisodeResult {
        let outcome = match task.phase() {
            Phase::Done(outcome) => Some(outcome),
            _ => None,
        };
        if self.failure.is_none() && outcome.is_none() {
            self.failure = Some(format!(
                "timed out after {:.1} s in phase {}",
                world.time_secs(),
                task.phase().name()
            ));
        }
        let grasp_pose_secs = task.grasp_pose_reached_secs();
        let iterations = grasp_pose_secs.map_or(self.samples.len(), |t| {
            self.samples.iter().take_while(|s| s.t < t - 1e-9).count() + 1
        });
        let tcp = world.true_world_from_gripper();
        let bottle = world.bottle_pose().translation.vector;
        let grasped = outcome.is_some()
            && world.bottle_clearance() > 0.02
            && tcp.is_some_and(|g| (g.translation.vector - bottle).norm() < 0.03);
        let up = world.bottle_pose().rotation * Vector3::y();
        EpisodeResult {
            bottle_tilt_rad: up.z.clamp(-1.0, 1.0).acos(),
            bottle_fell: world.bottle_clearance() < -0.02,
            joint_limit_exceeded: self.joint_limit_exceeded,
            nonfinite_periods: self.nonfinite_periods,
            method,
            samples: self.samples,
            converged: grasp_pose_secs.is_some(),
            grasped,
            gripper_holding: outcome.is_some_and(|o| o.holding),
            pre_grasp_secs: self.pre_grasp_secs,
            grasp_pose_secs,
            iterations,
            failure: self.failure,
            timing: self.timing,
            wall_secs: self.started.elapsed().as_secs_f64(),
        }
    }
}

/// One period's sample: the world's ground truth beside the step's report.
fn sample(
    world: &SimWorld,
    task: &GraspTask,
    t: f64,
    step: &TaskStep,
    desired: [Vector2<f64>; 4],
) -> Sample {
    let gripper = world
        .true_world_from_gripper()
        .unwrap_or_else(Isometry3::identity);
    let goal = &task.grasp_target().world_from_goal;
    let report = step.servo.as_ref();
    let law = report.and_then(|r| r.law.as_ref());
    let nan = f64::NAN;
    Sample {
        t,
        phase: step.phase,
        base: world.true_base_pose(),
        base_speed: world.true_base_velocity().0,
        gripper,
        estimated_gripper: report.and_then(|r| r.estimated_gripper),
        raw_gripper: report.and_then(|r| r.raw_gripper),
        command: step.command,
        points: report.and_then(|r| r.points),
        desired,
        pos_error: law.map_or(nan, LawOutput::position_error),
        rot_error: law.map_or(nan, LawOutput::rotation_error),
        pixel_error: law.map_or(nan, LawOutput::pixel_rms),
        lyapunov: law.map_or(nan, LawOutput::lyapunov),
        true_distance: (gripper.translation.vector - goal.translation.vector).norm(),
        marker_visible: report.is_some_and(|r| r.points.is_some()),
        coasting: report.is_some_and(|r| matches!(r.status, StepStatus::Coasting { .. })),
        frame_age: report.and_then(|r| r.frame_age_secs),
        search: report.and_then(|r| r.search),
        stalled: report.is_some_and(|r| r.stalled),
    }
}

/// The paper's Table 1 figures of one episode, over the servoing (start to grasp pose).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Table1 {
    /// Straight-line distance from the base's start to its end (m).
    pub base_displacement_m: f64,
    /// Length of the base's path (m).
    pub base_distance_m: f64,
    /// Distance / displacement of the base.
    pub base_path_ratio: f64,
    /// Straight-line distance from the gripper's start to its end (m).
    pub gripper_displacement_m: f64,
    /// Length of the gripper's path (m).
    pub gripper_distance_m: f64,
    /// Distance / displacement of the gripper.
    pub gripper_path_ratio: f64,
    /// Time until the grasp pose was reached (s); `None` if it was not.
    pub time_s: Option<f64>,
    /// Peak forward speed of the base, ground truth (m/s).
    pub max_base_speed_mps: f64,
}

/// How the Kalman filter changed the gripper position estimate, against ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FilterStats {
    /// Periods compared (those with both estimates).
    pub samples: usize,
    /// RMS error of the camera-only gripper position (m).
    pub raw_rms_error_m: f64,
    /// RMS error of the filtered gripper position (m).
    pub filtered_rms_error_m: f64,
    /// RMS change of the camera-only position error from one period to the next (m): the
    /// estimate's jitter (a constant bias does not count).
    pub raw_jitter_m: f64,
    /// The same for the filtered position (m).
    pub filtered_jitter_m: f64,
}

fn path_length(points: &[Vector3<f64>]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

impl EpisodeResult {
    /// How the episode ended (the first that applies: numerical, joint limit, marker lost,
    /// bottle knocked over, timeout, not grasped; success when it grasped and holds).
    pub fn outcome(&self) -> EpisodeOutcome {
        if self.nonfinite_periods > 0 {
            EpisodeOutcome::Numerical
        } else if self.joint_limit_exceeded {
            EpisodeOutcome::JointLimit
        } else if self.converged && self.grasped && self.gripper_holding {
            EpisodeOutcome::Success
        } else if self
            .failure
            .as_deref()
            .is_some_and(|f| f.starts_with("marker not seen"))
        {
            EpisodeOutcome::MarkerLost
        } else if self.bottle_fell || self.bottle_tilt_rad > 20f64.to_radians() {
            EpisodeOutcome::BottleKnockedOver
        } else if !self.converged {
            EpisodeOutcome::Timeout
        } else {
            EpisodeOutcome::NotGrasped
        }
    }

    /// The samples of the servoing, up to the one where the grasp pose was reached.
    pub fn servo_samples(&self) -> &[Sample] {
        let n = self
            .samples
            .iter()
            .position(|s| !s.phase.is_servoing())
            .unwrap_or(self.samples.len());
        &self.samples[..n]
    }

    /// Table 1's figures.
    pub fn table1(&self) -> Table1 {
        let servo = self.servo_samples();
        let base: Vec<Vector3<f64>> = servo
            .iter()
            .map(|s| Vector3::new(s.base.x, s.base.y, 0.0))
            .collect();
        let gripper: Vec<Vector3<f64>> =
            servo.iter().map(|s| s.gripper.translation.vector).collect();
        let displacement = |p: &[Vector3<f64>]| match (p.first(), p.last()) {
            (Some(a), Some(b)) => (b - a).norm(),
            _ => 0.0,
        };
        let (bd, bl) = (displacement(&base), path_length(&base));
        let (gd, gl) = (displacement(&gripper), path_length(&gripper));
        Table1 {
            base_displacement_m: bd,
            base_distance_m: bl,
            base_path_ratio: bl / bd,
            gripper_displacement_m: gd,
            gripper_distance_m: gl,
            gripper_path_ratio: gl / gd,
            time_s: self.grasp_pose_secs,
            max_base_speed_mps: servo.iter().map(|s| s.base_speed.abs()).fold(0.0, f64::max),
        }
    }

    /// The Kalman filter's effect on the gripper position estimate.
    pub fn filter_stats(&self) -> FilterStats {
        let errors: Vec<(Vector3<f64>, Vector3<f64>)> = self
            .samples
            .iter()
            .filter_map(|s| {
                let truth = s.gripper.translation.vector;
                Some((
                    s.raw_gripper?.translation.vector - truth,
                    s.estimated_gripper?.translation.vector - truth,
                ))
            })
            .collect();
        let rms = |v: &mut dyn Iterator<Item = f64>| {
            let (sum, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x * x, n + 1));
            if n == 0 {
                f64::NAN
            } else {
                (sum / n as f64).sqrt()
            }
        };
        FilterStats {
            samples: errors.len(),
            raw_rms_error_m: rms(&mut errors.iter().map(|e| e.0.norm())),
            filtered_rms_error_m: rms(&mut errors.iter().map(|e| e.1.norm())),
            raw_jitter_m: rms(&mut errors.windows(2).map(|w| (w[1].0 - w[0].0).norm())),
            filtered_jitter_m: rms(&mut errors.windows(2).map(|w| (w[1].1 - w[0].1).norm())),
        }
    }
}
