//! [`Runner`]: the one loop of the task, for a simulated episode and a real run alike.
//!
//! Each control period (at `t`, the clock's period start):
//! 1. stop when interrupted, the task done, the timeout or the duration reached;
//! 2. the plant exposes the frames due; the runtime takes the newest frame from the camera
//!    (with real-time checks: a frame older than the limit stops the run) and hands it to the
//!    recorders;
//! 3. one step of the task ([`GraspTask::step`]) on the rig's devices and that frame;
//! 4. the sample (the truth beside the loop's estimates) is logged; in real time, a non-finite
//!    number stops the run, the command's echo is awaited and its latency recorded;
//! 5. the recorders see the period;
//! 6. the clock passes the rest of the period: the plant steps (a twin mirrors the measured
//!    arm and base), and in real time the arm and base are read and checked in every slice.
//!
//! Any error ends the run with a [`Stop`] whose kind comes from the error (a device fault's
//! device and kind): the arm's stop and the base's zero command go out in the same slice. A
//! panic in the loop does the same; in real time a panic hook stops the arm before anything
//! else runs.

use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hvs_control::grasp::{GraspTask, Phase};
use hvs_control::kinematics::{ArmJoints, BasePose};
use hvs_control::law::Law;
use hvs_control::robot::{BaseOdometry, JointState};
use hvs_control::servo_loop::StepStatus;

use crate::clock::{Clock, interrupted};
use crate::log::{EpisodeLog, LogEnd};
use crate::panic_stop::PanicStop;
use crate::period::{PeriodRecord, Tracking};
use crate::recorder::{PeriodView, RecordError, Recorder, RunEnd, RunStart};
use crate::result::EpisodeResult;
use crate::rig::{Measured, Rig, RigRobot, TakenFrame, Truth, TruthSource};
use crate::stop::{Halt, Stop, StopKind};

/// What bounds a run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// The control period (s).
    pub period_secs: f64,
    /// The task's timeout (s, the scenario's `[servo] timeout`).
    pub timeout_secs: f64,
    /// End the run after this long (s) (default: none).
    pub duration_secs: Option<f64>,
    /// The real-time checks (none in a simulated episode: there a stale frame is the servo
    /// loop's to coast through, and a non-finite period is counted, not stopped on).
    pub safety: Option<SafetyChecks>,
}

/// The real robot's checks, beyond each device's own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyChecks {
    /// A newest frame older than this at a period's start stops the run (s).
    pub stale_frame_secs: f64,
    /// How long the controller may take to report a command taken (s): longer is stale state.
    pub command_echo_secs: f64,
}

/// What a finished run hands back.
#[derive(Debug)]
pub struct RunOutput {
    /// The run summed up (its stop in `result.stop`).
    pub result: EpisodeResult,
    /// Every real-time period's command and timing.
    pub periods: Vec<PeriodRecord>,
    /// The arm's tracking (real time).
    pub tracking: Tracking,
    /// The first error a recorder met (the run went on without that recorder).
    pub record_error: Option<RecordError>,
    /// The rig, its devices still open (drop it to close them).
    pub rig: Rig,
}

/// Runs the task on a rig, one period at a time, until it stops.
pub struct Runner<'r> {
    rig: Rig,
    task: GraspTask,
    law: Law,
    clock: Box<dyn Clock + 'r>,
    settings: RunSettings,
    interrupt: Option<Arc<AtomicBool>>,
    recorders: Vec<(&'r mut dyn Recorder, bool)>,
    log: EpisodeLog,
    periods: Vec<PeriodRecord>,
    tracking: Tracking,
    stop: Option<Stop>,
    origin: Instant,
    /// The odometry frame's pose in the world: the first odometry put at the rig's start.
    world_from_odom: BasePose,
    /// The newest measured joints and odometry (the truth of a rig without a plant).
    measured: Option<(JointState, BaseOdometry)>,
    record_error: Option<RecordError>,
}

impl std::fmt::Debug for Runner<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Runner")
            .field("rig", &self.rig)
            .field("settings", &self.settings)
            .field("phase", &self.task.phase())
            .finish_non_exhaustive()
    }
}

impl<'r> Runner<'r> {
    /// A run of `task` (with law `law`) on `rig`, timed by `clock`.
    pub fn new(
        rig: Rig,
        task: GraspTask,
        law: Law,
        clock: Box<dyn Clock + 'r>,
        settings: RunSettings,
    ) -> Self {
        Self {
            rig,
            task,
            law,
            clock,
            settings,
            interrupt: None,
            recorders: Vec::new(),
            log: EpisodeLog::new(),
            periods: Vec::new(),
            tracking: Tracking::default(),
            stop: None,
            origin: Instant::now(),
            world_from_odom: BasePose::default(),
            measured: None,
            record_error: None,
        }
    }

    /// Stops the run when `flag` is set (Ctrl-C, SIGTERM, SIGHUP: [`crate::interrupt_flag`]).
    #[must_use]
    pub fn with_interrupt(mut self, flag: Arc<AtomicBool>) -> Self {
        self.interrupt = Some(flag);
        self
    }

    /// Adds a recorder.
    #[must_use]
    pub fn with_recorder(mut self, recorder: &'r mut dyn Recorder) -> Self {
        self.recorders.push((recorder, true));
        self
    }

    /// The task.
    pub fn task(&self) -> &GraspTask {
        &self.task
    }

    /// Runs to the end: the task done, a fault, an interruption, a panic, the timeout or the
    /// duration.
    pub fn run(mut self) -> RunOutput {
        let real_time = self.clock.is_real_time();
        let panic_stop = if real_time {
            self.rig.arm.stop_handle().map(PanicStop::install)
        } else {
            None
        };
        if self
            .recorders
            .iter()
            .any(|(r, _)| r.wants_frames() && r.wants_colour())
        {
            self.rig.camera.keep_colour(true);
        }
        // The recorders start before the clock does: a slow start (a recording's meshes) must
        // not put the first period behind real time.
        let begun = self.begin();
        self.origin = self.clock.start();
        if real_time {
            self.rig.arm.set_epoch(self.origin);
            self.rig.camera.set_epoch(self.origin);
        }
        if let Err(halt) = begun {
            self.halt(halt, Instant::now(), 0.0);
        }
        let mut index = 0usize;
        while self.stop.is_none() {
            let t = self.clock.period_start(index, self.settings.period_secs);
            let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| self.period(index, t)));
            let detected_at = Instant::now();
            match outcome {
                Ok(Ok(())) => {}
                Ok(Err(halt)) => self.halt(halt, detected_at, t),
                Err(panic) => {
                    let message = panic
                        .downcast_ref::<&str>()
                        .map(|s| (*s).to_owned())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_else(|| "(no message)".into());
                    let hook = panic_stop.as_ref().and_then(PanicStop::take);
                    let at = hook.map_or(detected_at, |(at, _)| at);
                    self.halt(
                        Halt::new(StopKind::Panic, format!("the loop panicked: {message}")),
                        at,
                        t,
                    );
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
        drop(panic_stop);
        self.finish()
    }

    /// Before the clock starts: the odometry frame put at the rig's start (real time), the
    /// recorders started.
    fn begin(&mut self) -> Result<(), Halt> {
        if self.clock.is_real_time() {
            let first = self.rig.base.odometry()?;
            self.world_from_odom = self.rig.start_base.compose(&first.pose.inverse());
        }
        let Self {
            rig,
            task,
            recorders,
            record_error,
            ..
        } = self;
        let mut start = |scene: Option<&dyn std::any::Any>| {
            each(recorders, record_error, |r| {
                r.start(&RunStart { task, scene })
            });
        };
        match &rig.plant {
            Some(plant) => plant.with_scene(&mut |scene| start(Some(scene))),
            None => start(None),
        }
        Ok(())
    }

    /// One period; `Err` is why the run must stop.
    fn period(&mut self, index: usize, t: f64) -> Result<(), Halt> {
        let settings = self.settings.clone();
        if self
            .interrupt
            .as_ref()
            .is_some_and(|i| i.load(Ordering::SeqCst))
        {
            return Err(interrupted());
        }
        if matches!(self.task.phase(), Phase::Done(_)) {
            return Err(Halt::new(StopKind::Finished, "the task finished"));
        }
        if t >= settings.timeout_secs - 1e-9 {
            return Err(Halt::new(
                StopKind::Timeout,
                format!(
                    "timed out after {t:.1} s in phase {}",
                    self.task.phase().name()
                ),
            ));
        }
        if let Some(d) = settings.duration_secs
            && t >= d - 1e-9
        {
            return Err(Halt::new(
                StopKind::Duration,
                format!("--duration {d} s reached"),
            ));
        }
        let started = Instant::now();
        if let Some(plant) = &mut self.rig.plant {
            plant.begin_period(t)?;
        }
        let frame = self.rig.camera.latest_frame()?;
        if let Some(safety) = &settings.safety {
            let age = self.rig.camera.newest_frame_age_secs(t).unwrap_or(t);
            if age > safety.stale_frame_secs + 1e-9 {
                return Err(Halt::new(
                    StopKind::StaleFrame,
                    format!(
                        "{}: the newest frame is {:.0} ms old, more than {:.0} ms",
                        self.rig.camera.driver(),
                        age * 1e3,
                        safety.stale_frame_secs * 1e3
                    ),
                ));
            }
        }
        // A copy for the recorders that keep frames, handed to them after the step.
        let kept = frame
            .as_ref()
            .filter(|_| self.recorders.iter().any(|(r, w)| *w && r.wants_frames()))
            .cloned();

        let desired = self.task.servo().target().desired.pixels;
        let Self { rig, task, .. } = self;
        let mut robot = RigRobot {
            arm: rig.arm.as_mut(),
            base: rig.base.as_mut(),
            gripper: rig.gripper.as_deref_mut().map(|g| g as _),
            joints: std::cell::Cell::new(None),
            odometry: std::cell::Cell::new(None),
            sent: None,
            base_command: None,
        };
        let mut camera = TakenFrame {
            camera: rig.camera.as_ref(),
            frame,
        };
        let step_clock = Instant::now();
        let step = task.step(&mut robot, &mut camera)?;
        let elapsed = step_clock.elapsed();
        let (sent, base_command) = (robot.sent, robot.base_command);
        if let (Some(j), Some(o)) = (robot.joints.get(), robot.odometry.get()) {
            self.measured = Some((j, o));
        }
        let truth = self.truth();
        self.log
            .record(&truth, &self.task, t, &step, desired, elapsed);
        if let Some(f) = &kept {
            each(&mut self.recorders, &mut self.record_error, |r| {
                if r.wants_frames() {
                    r.frame(index, f)
                } else {
                    Ok(())
                }
            });
        }

        let mut record = None;
        if let Some(safety) = &settings.safety {
            if step
                .servo
                .as_ref()
                .is_some_and(|r| r.status == StepStatus::NonFinite)
            {
                return Err(Halt::new(
                    StopKind::NonFinite,
                    "the loop met a non-finite number (it commanded zero)",
                ));
            }
            let frame_age = step.servo.as_ref().and_then(|r| r.frame_age_secs);
            let since = |at: Instant| at.saturating_duration_since(self.origin).as_secs_f64();
            let driver = self.rig.arm.last_sent().filter(|s| s.at >= started);
            let sent_at = driver.map(|s| s.at).or(sent.map(|s| s.1));
            let mut r = PeriodRecord {
                t_secs: t,
                sent_secs: sent_at.map(since),
                qd: driver
                    .map(|s| s.velocities)
                    .or(sent.map(|s| s.0))
                    .map(|v| v.iter().copied().collect()),
                base: base_command,
                sequence: driver.and_then(|s| s.sequence),
                frame_age_secs: frame_age,
                frame_to_command_ms: match (sent_at, frame_age) {
                    (Some(at), Some(age)) => Some((since(at) - (t - age)) * 1e3),
                    _ => None,
                },
                command_to_controller_ms: None,
                speed_scaling: self.rig.arm.speed_scaling(),
            };
            if let Some(at) = sent_at
                && let Some(taken) = self
                    .rig
                    .arm
                    .confirm_command(Duration::from_secs_f64(safety.command_echo_secs))?
            {
                r.command_to_controller_ms =
                    Some(taken.saturating_duration_since(at).as_secs_f64() * 1e3);
            }
            self.periods.push(r);
            record = self.periods.last();
        }
        if let Some(sample) = self.log.samples.last() {
            let Self {
                rig,
                recorders,
                record_error,
                ..
            } = self;
            let mut period = |scene: Option<&dyn std::any::Any>| {
                each(recorders, record_error, |r| {
                    r.period(&PeriodView {
                        index,
                        sample,
                        record,
                        scene,
                    })
                });
            };
            match &rig.plant {
                Some(plant) => plant.with_scene(&mut |scene| period(Some(scene))),
                None => period(None),
            }
        }
        self.advance(t)?;
        let truth = self.truth();
        let arm = self.task.servo().model().arm().clone();
        self.log.check_joint_limits(&truth, &arm);
        Ok(())
    }

    /// The rest of the period `t`: the plant steps; in real time the arm and the base are read
    /// (and so checked) in every slice, the plant mirroring them.
    fn advance(&mut self, t: f64) -> Result<(), Halt> {
        let period = self.settings.period_secs;
        let real_time = self.clock.is_real_time();
        let Self {
            rig,
            clock,
            tracking,
            measured,
            world_from_odom,
            ..
        } = self;
        let world_from_odom = *world_from_odom;
        clock.advance(t, period, &mut |dt, last| {
            if !real_time {
                if let Some(plant) = &mut rig.plant {
                    plant.advance(dt, None, last)?;
                }
                return Ok(());
            }
            let joints = rig.arm.joint_state()?;
            let odometry = rig.base.odometry()?;
            *measured = Some((joints, odometry));
            // What the controller was asked to do: the speeds sent, times its own scaling.
            let scaling = rig
                .arm
                .speed_scaling()
                .filter(|s| s.is_finite())
                .unwrap_or(1.0);
            let commanded = rig
                .arm
                .last_sent()
                .map_or(ArmJoints::zeros(), |s| s.velocities * scaling);
            tracking.sample_speed((commanded - joints.velocities).norm());
            if let Some(plant) = &mut rig.plant {
                let odometry = BaseOdometry {
                    pose: world_from_odom.compose(&odometry.pose),
                    ..odometry
                };
                plant.advance(dt, Some(&Measured { joints, odometry }), last)?;
            }
            Ok(())
        })
    }

    /// The truth now: the plant's, or the newest measured joints and odometry through the
    /// model.
    fn truth(&self) -> Truth {
        if let Some(plant) = &self.rig.plant {
            return plant.truth();
        }
        let Some((joints, odometry)) = &self.measured else {
            return Truth {
                base: self.rig.start_base,
                base_speed: 0.0,
                world_from_gripper: None,
                joints: ArmJoints::zeros(),
            };
        };
        let base = self.world_from_odom.compose(&odometry.pose);
        Truth {
            base,
            base_speed: odometry.v,
            world_from_gripper: Some(
                self.rig
                    .model
                    .kinematics(&base, &joints.positions)
                    .world_from_gripper,
            ),
            joints: joints.positions,
        }
    }

    /// Commands arm and base to zero and records why, once.
    fn halt(&mut self, halt: Halt, detected_at: Instant, t: f64) {
        if self.stop.is_some() {
            return;
        }
        let arm_stop_sent = self.rig.arm.stop_arm().is_ok();
        let base_zeroed = self.rig.base.stop_base().is_ok();
        let zeroed = Instant::now();
        let t_secs = if self.clock.is_real_time() {
            detected_at
                .saturating_duration_since(self.origin)
                .as_secs_f64()
        } else {
            t
        };
        self.stop = Some(Stop {
            kind: halt.kind,
            reason: halt.reason,
            t_secs,
            detect_to_zero_ms: zeroed.duration_since(detected_at).as_secs_f64() * 1e3,
            arm_stop_sent,
            base_zeroed,
            zeroed_at: Some(zeroed),
        });
    }

    fn finish(mut self) -> RunOutput {
        let stop = self.stop.take().unwrap_or_else(|| Stop {
            kind: StopKind::DeviceError,
            reason: "the run ended without a reason".into(),
            t_secs: self.origin.elapsed().as_secs_f64(),
            detect_to_zero_ms: f64::NAN,
            arm_stop_sent: false,
            base_zeroed: false,
            zeroed_at: None,
        });
        self.tracking.finish();
        self.tracking.overruns = self.clock.overruns();
        if let Some(m) = self.rig.plant.as_ref().and_then(|p| p.mirror_stats()) {
            self.tracking.mirror_error_rms = m.arm_error_rms;
            self.tracking.mirror_error_max = m.arm_error_max;
            self.tracking.base_mirror_error_max_m = m.base_error_max_m;
        }
        self.tracking.odometry_received = self.rig.base.messages_received().unwrap_or(0);
        let plant = self.rig.plant.as_ref();
        let log = std::mem::take(&mut self.log);
        let result = log.finish(LogEnd {
            task: &self.task,
            law: self.law,
            stop: &stop,
            scene: plant.and_then(|p| p.scene_truth()),
            truth: plant.map_or(TruthSource::Proprioception, |p| p.source()),
            plant_timing: plant.map_or((0.0, 0.0), |p| p.timing()),
        });
        {
            let Self {
                rig,
                recorders,
                record_error,
                periods,
                tracking,
                ..
            } = &mut self;
            let mut end = |scene: Option<&dyn std::any::Any>| {
                each(recorders, record_error, |r| {
                    r.finish(&RunEnd {
                        result: &result,
                        periods,
                        tracking,
                        scene,
                    })
                });
            };
            match &rig.plant {
                Some(plant) => plant.with_scene(&mut |scene| end(Some(scene))),
                None => end(None),
            }
        }
        RunOutput {
            result,
            periods: self.periods,
            tracking: self.tracking,
            record_error: self.record_error,
            rig: self.rig,
        }
    }
}

/// Calls `f` on every recorder still working; the first error is kept and its recorder left
/// out from then on.
fn each(
    recorders: &mut [(&mut dyn Recorder, bool)],
    first_error: &mut Option<RecordError>,
    mut f: impl FnMut(&mut dyn Recorder) -> Result<(), RecordError>,
) {
    for (r, working) in recorders.iter_mut().filter(|(_, w)| *w) {
        if let Err(e) = f(&mut **r) {
            *working = false;
            first_error.get_or_insert(e);
        }
    }
}
