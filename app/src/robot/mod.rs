//! `hvs robot`: the servo-and-grasp task of `hvs run` on the robot, in real time. The arm is a
//! UR over RTDE ([`hvs_hardware::ur::UrArm`]); the base and the camera are, until their drivers
//! come, a local simulator whose arm mirrors the UR's measured joints, so that the camera sees
//! what the real arm's motion shows it and the gripper meets the bottle where the arm put it.
//!
//! Each control period (the scenario's `[servo] period`, 0.1 s): stop if interrupted; expose the
//! frames due; stop if the newest frame is older than `stale_frame_periods`; one step of
//! [`GraspTask`] (the loop of `hvs run`, unchanged) through [`stack::Stack`], which checks the
//! arm's state (safety mode, robot mode, program, age, finite numbers), refuses commands that
//! would bring a joint near its limit, and sends the arm's speeds over RTDE; then, in 10 ms
//! slices paced by the wall clock, the arm is checked again and the local world steps with its
//! arm tracking the UR's. On any fault, interruption or panic, the arm (`stopj` through the
//! control program) and the base are commanded to zero in that slice, the reason is printed and
//! written to `summary.json`, and the run ends.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hvs_control::grasp::{GraspTask, Phase};
use hvs_control::kinematics::{ARM_DOF, ArmJoints};
use hvs_control::robot::{Arm, Camera, Frame, MobileBase};
use hvs_control::servo_loop::StepStatus;
use hvs_hardware::ur::UrArm;
use hvs_sim::{
    EpisodeLog, EpisodeOptions, EpisodeResult, Method, Sample, Scenario, SimCamera, SimWorld,
    TaskSettings,
};
use serde::Serialize;
use sources::{FramesSource, RosCameraLink, Tap, V4l2Link, connect_base, connect_camera};

mod collect;
pub mod config;
mod report;
mod sources;
mod stack;

pub use collect::{CollectOptions, collect};
pub use config::{BaseSource, LoadedConfig, RobotConfig, SafetySection};
pub use report::{ROBOT_FILES, robot_summary, run};
pub use stack::{DdsBase, JointGuard, SentCommand};
use stack::{check_start, connect_arm, joint_guard};

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum StopKind {
    /// The task finished (grasped and lifted, or gave up after the grasp).
    Finished,
    /// The scenario's `[servo] timeout` passed.
    Timeout,
    /// The run's `--duration` passed.
    Duration,
    /// Ctrl-C, SIGTERM or SIGHUP.
    Interrupted,
    /// The controller reports a protective stop.
    ProtectiveStop,
    /// The controller reports an emergency stop.
    EmergencyStop,
    /// Another safety stop, the robot not running or the control program not running.
    ArmNotReady,
    /// The arm's state is older than `stale_state_s`.
    StaleState,
    /// The RTDE connection is gone.
    ConnectionLost,
    /// The newest camera frame is older than `stale_frame_periods`.
    StaleFrame,
    /// The ROS 2 base's odometry is older than `[base] stale_odometry_s`, or none came (a
    /// stalled or dead base).
    StaleOdometry,
    /// A non-finite number in the state or the command.
    NonFinite,
    /// A command would bring a joint near its position limit.
    JointLimit,
    /// The loop panicked.
    Panic,
    /// The marker stayed unseen beyond the loop's coast time.
    MarkerLost,
    /// Any other device error.
    DeviceError,
}

impl StopKind {
    /// Whether the run ended without a fault.
    pub fn is_clean(self) -> bool {
        matches!(self, Self::Finished | Self::Timeout | Self::Duration)
    }
}

/// How and when the run stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    /// The kind.
    pub kind: StopKind,
    /// What happened, for people.
    pub reason: String,
    /// When it was detected (s since the run began).
    pub t_s: f64,
    /// From detection to the zero commands to arm and base being sent (ms).
    pub detect_to_zero_ms: f64,
    /// Whether the arm's stop reached the RTDE connection (not when it is lost: the
    /// controller's watchdog then stops the arm; not in a dry run: nothing is sent).
    pub arm_stop_sent: bool,
    /// Whether the base's zero command was accepted.
    pub base_zeroed: bool,
    /// When the zero commands went out.
    #[serde(skip)]
    pub zeroed_at: Option<Instant>,
}

/// One period's command and its timing.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PeriodRecord {
    /// The period's start (s since the run began).
    pub t_s: f64,
    /// When the arm command went out (s since the run began).
    pub sent_s: Option<f64>,
    /// The arm's joint speeds sent (or, in a dry run, that would have been; rad/s).
    pub qd: Option<[f64; ARM_DOF]>,
    /// The base command `(v, ω)` (m/s, rad/s).
    pub base: Option<(f64, f64)>,
    /// The command's sequence number on RTDE.
    pub sequence: Option<i32>,
    /// Age of the frame measured at the period's start (s).
    pub frame_age_s: Option<f64>,
    /// From the measured frame's exposure to the arm command going out (ms).
    pub frame_to_command_ms: Option<f64>,
    /// From the command going out to the first RTDE state in which the controller's program
    /// reports it taken (ms).
    pub command_to_controller_ms: Option<f64>,
}

/// Running statistics of the arm's tracking, sampled every slice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Tracking {
    /// Slices sampled.
    pub samples: usize,
    /// RMS over slices of |commanded − measured joint speeds| (rad/s, Euclidean over the six).
    pub speed_error_rms: f64,
    /// Its largest value (rad/s).
    pub speed_error_max: f64,
    /// RMS over slices of the largest |local − measured| joint position (rad): how closely the
    /// local world's arm mirrors the UR's.
    pub mirror_error_rms: f64,
    /// Its largest value (rad).
    pub mirror_error_max: f64,
    /// Periods whose work overran the period by more than a slice.
    pub overruns: usize,
    /// With a ROS 2 base: the largest distance between the local world's base and the
    /// odometry's pose it mirrors (m).
    pub base_mirror_error_max_m: f64,
    /// With a ROS 2 base: the odometry messages received.
    pub odometry_received: u64,
}

/// What a finished run hands back.
#[derive(Debug, Clone)]
pub struct RobotRun {
    /// The episode as `hvs run` sums it up (ground truth from the local simulator).
    pub result: EpisodeResult,
    /// How it ended.
    pub stop: Stop,
    /// Every period's command.
    pub periods: Vec<PeriodRecord>,
    /// The arm's tracking.
    pub tracking: Tracking,
    /// Whether it was a dry run.
    pub dry_run: bool,
    /// The speed scale.
    pub speed_scale: f64,
    /// The controller's version.
    pub controller: String,
    /// The joints the run started from (rad).
    pub start_q: [f64; ARM_DOF],
    /// Whether the base was a ROS 2 base (the local one mirroring its odometry).
    pub ros2_base: bool,
}

/// How to run.
#[derive(Debug, Clone, PartialEq)]
pub struct SessionOptions {
    /// The law.
    pub method: Method,
    /// Send nothing.
    pub dry_run: bool,
    /// Every speed limit times this, in (0, 1].
    pub speed_scale: f64,
    /// End after this long (s).
    pub duration_s: Option<f64>,
    /// Keep colour frames (for `--frames` and `--rrd`).
    pub keep_colour: bool,
}

/// What the observer of a period sees.
pub struct PeriodView<'a> {
    /// The period's index.
    pub index: usize,
    /// Its sample.
    pub sample: &'a Sample,
    /// Whether a frame was exposed at its start.
    pub exposed: bool,
    /// The simulator's last colour frame (with `keep_colour` and the simulator's camera).
    pub rgb: Option<&'a image::RgbImage>,
    /// The frame the loop took from a camera other than the simulator's in this period (with
    /// `keep_colour`), as the detector read it.
    pub taken: Option<&'a Frame>,
    /// The local world (the UR's joints and the base mirrored in it) at the period's start.
    pub world: &'a SimWorld,
}

impl std::fmt::Debug for PeriodView<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PeriodView")
            .field("index", &self.index)
            .field("sample", &self.sample)
            .field("exposed", &self.exposed)
            .field("rgb", &self.rgb.map(|i| i.dimensions()))
            .field("taken", &self.taken.map(|f| (f.sequence, f.stamp_secs)))
            .field("world_time_secs", &self.world.time_secs())
            .finish()
    }
}

type PanicHook = Box<dyn Fn(&std::panic::PanicHookInfo<'_>) + Send + Sync + 'static>;
/// When the panic hook ran, and when its stop went out.
type HookStop = (Instant, Option<Instant>);

/// The local world's slices per control period: the arm's state is checked and mirrored, and
/// the physics stepped, this often.
const SLICE_SECS: f64 = 0.01;
/// The gain pulling the local arm onto the UR's measured joints (1/s).
const MIRROR_GAIN: f64 = 20.0;
/// The gain pulling the local base onto the ROS 2 base's odometry (1/s).
const BASE_MIRROR_GAIN: f64 = 5.0;

/// A connected robot, ready to run.
pub struct RobotSession {
    scenario: Scenario,
    options: SessionOptions,
    safety: SafetySection,
    guard: JointGuard,
    arm: UrArm,
    dds_base: Option<DdsBase>,
    world: SimWorld,
    camera: SimCamera,
    ros_camera: Option<RosCameraLink>,
    frames: Option<FramesSource>,
    v4l2: Option<V4l2Link>,
    task: GraspTask,
    log: EpisodeLog,
    interrupt: Arc<AtomicBool>,
    periods: Vec<PeriodRecord>,
    tracking: Tracking,
    last_sent: Option<SentCommand>,
    stop: Option<Stop>,
    clock: Instant,
    start_q: [f64; ARM_DOF],
    controller: String,
}

impl std::fmt::Debug for RobotSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotSession")
            .field("options", &self.options)
            .field("arm", &self.arm)
            .finish_non_exhaustive()
    }
}

impl RobotSession {
    /// Connects to the arm (uploading the control program unless a dry run), reads its joints,
    /// and builds the local world from the scene's scenario with the arm there.
    pub fn connect(
        loaded: &LoadedConfig,
        options: SessionOptions,
        interrupt: Arc<AtomicBool>,
    ) -> anyhow::Result<Self> {
        let c = &loaded.config;
        let model = crate::batch::model()?;
        let (arm, state, addr) = connect_arm(c, &model, options.dry_run, options.speed_scale)?;
        let mut scenario = loaded.scenario.clone();
        scenario.robot.joints = state.actual_q;
        let world = SimWorld::new(&scenario)?;
        let dds_base = match c.base.source {
            BaseSource::Sim => None,
            BaseSource::Ros2 => Some(connect_base(&c.base, scenario.base())?),
        };
        let mut camera = SimCamera::new(&world)?;
        // Colour frames are the simulator's camera's only: with another camera the loop keeps
        // the frames it takes from that one.
        camera.keep_colour(
            options.keep_colour && matches!(c.camera.source, config::CameraSource::Sim),
        );
        let frames = match &c.camera.source {
            config::CameraSource::Frames(dir) => {
                use hvs_control::robot::Camera;
                if !options.dry_run {
                    anyhow::bail!(
                        "robot config: [camera] source = {{ frames = \"{}\" }}: recorded frames \
                         do not see the arm move: only with --dry-run",
                        dir.display()
                    );
                }
                let (intrinsics, distortion) = (camera.intrinsics(), camera.distortion());
                let size = hvs_hardware::camera::FramesCamera::frame_size(dir)
                    .map_err(|e| anyhow::anyhow!("camera frames: {e}"))?;
                if size != (intrinsics.width, intrinsics.height) {
                    anyhow::bail!(
                        "camera frames {}: {}x{} pixels, but the scene camera is {}x{}",
                        dir.display(),
                        size.0,
                        size.1,
                        intrinsics.width,
                        intrinsics.height
                    );
                }
                Some(FramesSource {
                    dir: dir.clone(),
                    intrinsics,
                    distortion,
                    camera: None,
                })
            }
            _ => None,
        };
        let ros_camera = match &c.camera.source {
            config::CameraSource::Sim
            | config::CameraSource::Frames(_)
            | config::CameraSource::V4l2(_) => None,
            config::CameraSource::Ros2(topic) => Some(connect_camera(
                &c.camera,
                topic,
                &camera,
                c.safety.stale_frame_periods * scenario.servo.period,
            )?),
        };
        let v4l2 = match &c.camera.source {
            config::CameraSource::V4l2(v) => {
                use hvs_control::robot::Camera;
                let k = camera.intrinsics();
                // Opened here for a clear error before anything moves; its frames are stamped
                // on the run's clock once the run starts.
                Some(
                    V4l2Link::open(
                        &v.driver_config(k.width, k.height)?,
                        k,
                        camera.distortion(),
                        Instant::now(),
                    )
                    .map_err(|e| anyhow::anyhow!("camera: {e:#}"))?,
                )
            }
            _ => None,
        };
        let flange_from_camera = c
            .camera
            .hand_eye
            .as_ref()
            .map(|h| world.model().flange_from_gripper() * h.camera_from_gripper().inverse());
        let settings = TaskSettings {
            speed_scale: options.speed_scale,
            flange_from_camera,
        };
        let task = hvs_sim::grasp_task(
            &scenario,
            &world,
            EpisodeOptions::new(options.method),
            &settings,
        )?;
        let guard = joint_guard(c, &model);
        check_start(&guard, &state.actual_q, &addr)?;
        let controller = arm.controller_version().to_string();
        Ok(Self {
            scenario,
            safety: c.safety.clone(),
            options,
            guard,
            arm,
            dds_base,
            world,
            camera,
            ros_camera,
            frames,
            v4l2,
            task,
            log: EpisodeLog::new(),
            interrupt,
            periods: Vec::new(),
            tracking: Tracking::default(),
            last_sent: None,
            stop: None,
            clock: Instant::now(),
            start_q: state.actual_q,
            controller,
        })
    }

    /// The controller's version, as RTDE reported it.
    pub fn controller(&self) -> &str {
        &self.controller
    }

    /// The joints the run starts from (rad).
    pub fn start_q(&self) -> [f64; ARM_DOF] {
        self.start_q
    }

    /// The scenario of the local world (its start joints the arm's).
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The local world (the UR's joints, and the base, mirrored in it).
    pub fn world(&self) -> &SimWorld {
        &self.world
    }

    fn period_secs(&self) -> f64 {
        self.scenario.servo.period
    }

    /// Commands arm and base to zero and records why, once.
    fn halt(&mut self, kind: StopKind, reason: String, detected_at: Instant) {
        if self.stop.is_some() {
            return;
        }
        let arm_stop_sent = !self.options.dry_run && self.arm.stop().is_ok();
        let base_zeroed = match &self.dds_base {
            // A zero Twist (also in a dry run: the base is to rest whatever happened).
            Some(b) => b.base.stop().is_ok(),
            None => true,
        } && self.world.command_base_velocity(0.0, 0.0).is_ok();
        let zeroed = Instant::now();
        self.stop = Some(Stop {
            kind,
            reason,
            t_s: detected_at
                .saturating_duration_since(self.clock)
                .as_secs_f64(),
            detect_to_zero_ms: zeroed.duration_since(detected_at).as_secs_f64() * 1e3,
            arm_stop_sent,
            base_zeroed,
            zeroed_at: Some(zeroed),
        });
    }

    /// Runs until the task ends, a fault, an interruption or the time-out, calling `observe`
    /// after each period's step (inside the loop: a panic there is a panic of the loop).
    pub fn run(self, observe: &mut dyn FnMut(&PeriodView<'_>)) -> RobotRun {
        // A panic stops the arm from the panic hook, before the default hook prints (and, with
        // RUST_BACKTRACE set, symbolises a backtrace: 0.3 s measured in a debug build).
        let panicked: Arc<std::sync::Mutex<Option<HookStop>>> = Arc::default();
        let previous: Arc<PanicHook> = Arc::new(std::panic::take_hook());
        {
            let (handle, dry_run) = (self.arm.stop_handle(), self.options.dry_run);
            let (panicked, previous) = (panicked.clone(), previous.clone());
            std::panic::set_hook(Box::new(move |info| {
                let at = Instant::now();
                let stopped = (!dry_run && handle.stop()).then(Instant::now);
                if let Ok(mut p) = panicked.lock() {
                    p.get_or_insert((at, stopped));
                }
                previous(info);
            }));
        }
        let run = self.run_periods(observe, &panicked);
        let _ = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| previous(info)));
        run
    }

    fn run_periods(
        mut self,
        observe: &mut dyn FnMut(&PeriodView<'_>),
        panicked: &std::sync::Mutex<Option<HookStop>>,
    ) -> RobotRun {
        self.clock = Instant::now();
        if let Some(f) = &mut self.frames {
            // Played back from the run's start.
            match hvs_hardware::camera::FramesCamera::open(&f.dir, f.intrinsics, self.clock) {
                Ok(camera) => f.camera = Some(camera.with_distortion(f.distortion)),
                Err(e) => self.halt(
                    StopKind::DeviceError,
                    format!("camera frames: {e}"),
                    Instant::now(),
                ),
            }
        }
        if let Some(link) = &mut self.ros_camera {
            link.restart_clock(self.clock);
        }
        if let Some(v) = &mut self.v4l2
            && let Err(e) = v.restart_clock(self.clock)
        {
            self.halt(
                StopKind::DeviceError,
                format!("camera: {e:#}"),
                Instant::now(),
            );
        }
        let mut index = 0usize;
        while self.stop.is_none() {
            let t = index as f64 * self.period_secs();
            let outcome =
                std::panic::catch_unwind(AssertUnwindSafe(|| self.period(index, t, observe)));
            let detected_at = Instant::now();
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err((kind, reason))) => self.halt(kind, reason, detected_at),
                Err(panic) => {
                    let message = panic
                        .downcast_ref::<&str>()
                        .map(|s| (*s).to_owned())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "(no message)".into());
                    let hook = panicked.lock().ok().and_then(|mut p| p.take());
                    let at = hook.map_or(detected_at, |(at, _)| at);
                    self.halt(StopKind::Panic, format!("the loop panicked: {message}"), at);
                    // The hook's stop went out first.
                    if let (Some(stop), Some((_, Some(sent)))) = (self.stop.as_mut(), hook) {
                        stop.zeroed_at = Some(sent);
                        stop.detect_to_zero_ms = sent.duration_since(at).as_secs_f64() * 1e3;
                        stop.arm_stop_sent = true;
                    }
                }
            }
            index += 1;
        }
        self.finish()
    }

    /// One period; `Err` is why the run must stop.
    fn period(
        &mut self,
        index: usize,
        t: f64,
        observe: &mut dyn FnMut(&PeriodView<'_>),
    ) -> Result<(), (StopKind, String)> {
        if self.interrupt.load(Ordering::SeqCst) {
            return Err(interrupted());
        }
        if matches!(self.task.phase(), Phase::Done(_)) {
            return Err((StopKind::Finished, "the task finished".into()));
        }
        if t >= self.scenario.servo.timeout - 1e-9 {
            return Err((
                StopKind::Timeout,
                format!(
                    "timed out after {:.1} s in phase {}",
                    t,
                    self.task.phase().name()
                ),
            ));
        }
        if let Some(d) = self.options.duration_s
            && t >= d - 1e-9
        {
            return Err((StopKind::Duration, format!("--duration {d} s reached")));
        }
        let period = self.period_secs();
        let render = Instant::now();
        let exposed = self
            .camera
            .expose_due_frames(&self.world)
            .map_err(|e| (StopKind::DeviceError, format!("camera: {e}")))?
            > 0;
        self.log.timing.render += render.elapsed().as_secs_f64();
        self.camera.deliver(t);
        let newest = self.camera.newest_delivered_stamp().unwrap_or(0.0);
        let limit = self.safety.stale_frame_periods * period;
        // With a ROS 2 or V4L2 camera, its frames' age is what counts (checked below).
        if self.ros_camera.is_none() && self.v4l2.is_none() && t - newest > limit + 1e-9 {
            return Err((
                StopKind::StaleFrame,
                format!(
                    "the newest camera frame is {:.0} ms old (exposed at {newest:.2} s), more \
                     than {} periods ({:.0} ms)",
                    (t - newest) * 1e3,
                    self.safety.stale_frame_periods,
                    limit * 1e3
                ),
            ));
        }

        if let Some(link) = &self.ros_camera {
            link.pass_on(&mut self.camera, limit)?;
        }
        if let Some(link) = &mut self.v4l2 {
            link.poll(limit)?;
        }
        if let Some(end) = self
            .frames
            .as_ref()
            .and_then(|f| f.camera.as_ref())
            .map(|c| c.duration_s())
            && t > end + period + 1e-9
        {
            return Err((
                StopKind::Duration,
                format!("the recorded frames ended at {end:.2} s"),
            ));
        }
        let desired = self.task.servo().target().desired.pixels;
        let step_clock = Instant::now();
        let mut stack = stack::Stack {
            arm: &mut self.arm,
            world: &mut self.world,
            dds_base: self.dds_base.as_ref(),
            clock: self.clock,
            dry_run: self.options.dry_run,
            guard: &self.guard,
            stale_after: Duration::from_secs_f64(self.safety.stale_state_s),
            sent: None,
            base: None,
            fault: std::cell::RefCell::new(None),
        };
        let frames = self.frames.as_mut().and_then(|f| f.camera.as_mut());
        let source: Option<&mut dyn Camera> = match (&mut self.ros_camera, frames, &mut self.v4l2) {
            (Some(link), _, _) => Some(link),
            (None, Some(frames), _) => Some(frames),
            (None, None, Some(v4l2)) => Some(v4l2),
            (None, None, None) => None,
        };
        let mut taken = None;
        let step = match source {
            Some(camera) => {
                let mut tap = Tap {
                    camera,
                    keep: self.options.keep_colour,
                    taken: None,
                };
                let step = self.task.step(&mut stack, &mut tap);
                taken = tap.taken;
                step
            }
            None => self.task.step(&mut stack, &mut self.camera),
        };
        let (sent, base, fault) = (stack.sent, stack.base, stack.fault.into_inner());
        if let Some(fault) = fault {
            return Err(fault);
        }
        let step = match step {
            Ok(step) => step,
            Err(hvs_control::Error::MarkerLost { reason, secs }) => {
                let message = hvs_sim::marker_lost_message(&reason, secs);
                self.log.failure = Some(message.clone());
                return Err((StopKind::MarkerLost, message));
            }
            Err(e) => return Err((StopKind::DeviceError, e.to_string())),
        };
        self.log.record(
            &self.world,
            &self.task,
            t,
            &step,
            desired,
            step_clock.elapsed(),
        );
        if step
            .servo
            .as_ref()
            .is_some_and(|r| r.status == StepStatus::NonFinite)
        {
            return Err((
                StopKind::NonFinite,
                "the loop met a non-finite number (it commanded zero)".into(),
            ));
        }
        let frame_age = step.servo.as_ref().and_then(|r| r.frame_age_secs);
        let since = |at: Instant| at.saturating_duration_since(self.clock).as_secs_f64();
        let mut record = PeriodRecord {
            t_s: t,
            sent_s: sent.map(|s| since(s.at)),
            qd: sent.map(|s| s.qd),
            base,
            sequence: sent.and_then(|s| s.sequence),
            frame_age_s: frame_age,
            frame_to_command_ms: match (sent, frame_age) {
                (Some(s), Some(age)) => Some((since(s.at) - (t - age)) * 1e3),
                _ => None,
            },
            command_to_controller_ms: None,
        };
        if let Some(s) = sent {
            self.last_sent = Some(s);
            if let Some(seq) = s.sequence {
                // No state within the stale limit is stale state, not (yet) a lost connection.
                let stale_after = Duration::from_secs_f64(self.safety.stale_state_s);
                let echo = self
                    .arm
                    .wait_for_sequence(seq, stale_after)
                    .map_err(|e| match e {
                        hvs_hardware::Error::ReadTimeout { .. } => (
                            StopKind::StaleState,
                            format!(
                                "UR arm: no state within {:.0} ms of command {seq}: {e}",
                                stale_after.as_secs_f64() * 1e3
                            ),
                        ),
                        e => (stack::kind_of(&e), format!("UR arm: {e}")),
                    })?;
                record.command_to_controller_ms = Some(
                    echo.received_at
                        .saturating_duration_since(s.at)
                        .as_secs_f64()
                        * 1e3,
                );
            }
        }
        self.periods.push(record);
        if let Some(sample) = self.log.samples.last() {
            observe(&PeriodView {
                index,
                sample,
                exposed,
                // None with another camera: the simulator's then keeps no colour.
                rgb: self.camera.last_rgb(),
                taken: taken.as_ref(),
                world: &self.world,
            });
        }
        self.advance(t, period)?;
        self.log.check_joint_limits(&self.world);
        Ok(())
    }

    /// The rest of the period, in slices paced by the wall clock: check the arm, mirror its
    /// joints in the local world, step the physics.
    fn advance(&mut self, t: f64, period: f64) -> Result<(), (StopKind, String)> {
        let slices = (period / SLICE_SECS).round().max(1.0) as usize;
        let slice = period / slices as f64;
        let steps = ((slice * self.scenario.physics.rate_hz).round() as usize).max(1);
        let stale_after = Duration::from_secs_f64(self.safety.stale_state_s);
        for i in 1..=slices {
            let deadline = self.clock + Duration::from_secs_f64(t + i as f64 * slice);
            sleep_until(&self.interrupt, deadline)?;
            let state = stack::checked_state(&self.arm, self.options.dry_run, stale_after)?;
            let local = mirror_arm(&mut self.world, &state);
            self.sample_tracking(&state, &local);
            self.mirror_base()?;
            let physics = Instant::now();
            for _ in 0..steps {
                self.world.step();
            }
            self.log.timing.physics += physics.elapsed().as_secs_f64();
        }
        let late = Instant::now()
            .saturating_duration_since(self.clock + Duration::from_secs_f64(t + period + slice));
        if !late.is_zero() {
            self.tracking.overruns += 1;
        }
        Ok(())
    }

    /// With a ROS 2 base: checks its odometry and steers the local world's base onto it (its
    /// measured speeds plus a pull on the pose error), so that the gripper and the camera are
    /// where the real base put them.
    fn mirror_base(&mut self) -> Result<(), (StopKind, String)> {
        let Some(b) = &self.dds_base else {
            return Ok(());
        };
        let odometry = b.odometry()?;
        self.tracking.odometry_received = b.base.odometry_received();
        let local = self.world.true_base_pose();
        let target = odometry.pose;
        let (dx, dy) = (target.x - local.x, target.y - local.y);
        let (s, c) = local.alpha.sin_cos();
        let heading = (target.alpha - local.alpha + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        let v = odometry.v + BASE_MIRROR_GAIN * (c * dx + s * dy);
        let omega = odometry.omega + BASE_MIRROR_GAIN * heading;
        let _ = self.world.command_base_velocity(v, omega);
        let error = dx.hypot(dy);
        self.tracking.base_mirror_error_max_m = self.tracking.base_mirror_error_max_m.max(error);
        Ok(())
    }

    fn sample_tracking(&mut self, state: &hvs_hardware::ur::ArmState, local: &ArmJoints) {
        let tr = &mut self.tracking;
        let mirror = (0..ARM_DOF)
            .map(|j| (local[j] - state.actual_q[j]).abs())
            .fold(0.0, f64::max);
        let commanded = if self.options.dry_run {
            [0.0; ARM_DOF]
        } else {
            self.last_sent.map_or([0.0; ARM_DOF], |s| s.qd)
        };
        let speed = (0..ARM_DOF)
            .map(|j| (commanded[j] - state.actual_qd[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        // Running sums of squares, turned into RMS in `finish`.
        tr.samples += 1;
        tr.speed_error_rms += speed * speed;
        tr.speed_error_max = tr.speed_error_max.max(speed);
        tr.mirror_error_rms += mirror * mirror;
        tr.mirror_error_max = tr.mirror_error_max.max(mirror);
    }

    fn finish(mut self) -> RobotRun {
        let stop = self.stop.take().unwrap_or_else(|| Stop {
            kind: StopKind::DeviceError,
            reason: "the run ended without a reason".into(),
            t_s: self.clock.elapsed().as_secs_f64(),
            detect_to_zero_ms: f64::NAN,
            arm_stop_sent: false,
            base_zeroed: false,
            zeroed_at: None,
        });
        if !stop.kind.is_clean() && self.log.failure.is_none() {
            self.log.failure = Some(stop.reason.clone());
        }
        let n = self.tracking.samples.max(1) as f64;
        self.tracking.speed_error_rms = (self.tracking.speed_error_rms / n).sqrt();
        self.tracking.mirror_error_rms = (self.tracking.mirror_error_rms / n).sqrt();
        let result = self
            .log
            .finish(&self.world, &self.task, self.options.method);
        // Closing stops the arm again and ends the keep-alive; the program then ends on its
        // watchdog.
        self.arm.close();
        RobotRun {
            result,
            stop,
            periods: self.periods,
            tracking: self.tracking,
            dry_run: self.options.dry_run,
            speed_scale: self.options.speed_scale,
            controller: self.controller,
            start_q: self.start_q,
            ros2_base: self.dds_base.is_some(),
        }
    }
}

/// Sleeps until `deadline`, waking every 5 ms to see whether the process was interrupted.
fn sleep_until(interrupt: &AtomicBool, deadline: Instant) -> Result<(), (StopKind, String)> {
    loop {
        if interrupt.load(Ordering::SeqCst) {
            return Err(interrupted());
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(());
        }
        std::thread::sleep(left.min(Duration::from_millis(5)));
    }
}

/// Steers the local world's arm onto the UR's measured joints (their speeds plus a pull on the
/// position error); returns the local joints it started from.
fn mirror_arm(world: &mut SimWorld, state: &hvs_hardware::ur::ArmState) -> ArmJoints {
    let local = world.true_joint_positions();
    let rate: [f64; ARM_DOF] =
        std::array::from_fn(|j| state.actual_qd[j] + MIRROR_GAIN * (state.actual_q[j] - local[j]));
    let _ = world.command_joint_velocities(&ArmJoints::from(rate));
    local
}

fn interrupted() -> (StopKind, String) {
    (
        StopKind::Interrupted,
        "interrupted (Ctrl-C, SIGTERM or SIGHUP)".into(),
    )
}

/// The process's interrupt flag: set by Ctrl-C, SIGTERM and SIGHUP (the handler is installed
/// on the first call).
pub fn interrupt_flag() -> anyhow::Result<Arc<AtomicBool>> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(flag) = FLAG.get() {
        return Ok(flag.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    let handler = flag.clone();
    ctrlc::set_handler(move || handler.store(true, Ordering::SeqCst))
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C/SIGTERM handler: {e}"))?;
    Ok(FLAG.get_or_init(|| flag).clone())
}
