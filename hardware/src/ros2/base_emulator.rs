//! A ROS 2 differential base emulator ([`BaseEmulator`]): it subscribes to `cmd_vel`, drives an
//! [`EmulatedBase`] and publishes `odom`, as `diff_drive_controller` does, so [`super::RosBase`]
//! (or any ROS 2 node) can be run without a robot.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hvs_control::kinematics::BasePose;

use super::base::positive_secs;
use super::msg::{Odometry, Twist, unix_time_secs};
use super::node::{Delivery, Listener, Publisher, Qos, RosNode};
use crate::emulator::{BaseReading, EmulatedBase, UnicycleBase};
use crate::error::{Error, Result};

/// Topics, rates and start pose of a [`BaseEmulator`].
#[derive(Debug, Clone, PartialEq)]
pub struct BaseEmulatorConfig {
    /// Twists come in here (default: `"cmd_vel"`).
    pub cmd_vel_topic: String,
    /// Odometry goes out here (default: `"odom"`).
    pub odom_topic: String,
    /// `cmd_vel`'s QoS (default: [`Qos::ROS_DEFAULT`]).
    pub cmd_vel_qos: Qos,
    /// `odom`'s QoS (default: [`Qos::ROS_DEFAULT`]).
    pub odom_qos: Qos,
    /// `odom` rate, in the base's time (Hz) (default: 50, `diff_drive_controller`'s
    /// `publish_rate`).
    pub odom_rate_hz: f64,
    /// The emulator thread's step when it owns the clock (s) (default: 0.005).
    pub step_secs: f64,
    /// A Twist older than this no longer drives the base: it is commanded to zero (s)
    /// (default: 0.5, `diff_drive_controller`'s `cmd_vel_timeout`).
    pub command_timeout_secs: f64,
    /// The kinematic base's start pose, in the odometry frame (default: the origin).
    pub start_pose: BasePose,
    /// `header.frame_id` (default: `"odom"`).
    pub frame_id: String,
    /// `child_frame_id` (default: `"base_link"`).
    pub child_frame_id: String,
}

impl Default for BaseEmulatorConfig {
    fn default() -> Self {
        Self {
            cmd_vel_topic: "cmd_vel".into(),
            odom_topic: "odom".into(),
            cmd_vel_qos: Qos::ROS_DEFAULT,
            odom_qos: Qos::ROS_DEFAULT,
            odom_rate_hz: 50.0,
            step_secs: 0.005,
            command_timeout_secs: 0.5,
            start_pose: BasePose::default(),
            frame_id: "odom".into(),
            child_frame_id: "base_link".into(),
        }
    }
}

impl BaseEmulatorConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<()> {
        positive_secs("odom period (1 / odom_rate_hz)", 1.0 / self.odom_rate_hz)?;
        positive_secs("step_secs", self.step_secs)?;
        positive_secs("command_timeout_secs", self.command_timeout_secs)?;
        let p = self.start_pose;
        if ![p.x, p.y, p.alpha].iter().all(|x| x.is_finite()) {
            return Err(Error::InvalidConfig {
                name: "start_pose",
                reason: format!("{p:?} is not finite"),
            });
        }
        Ok(())
    }
}

/// A Twist the emulator received.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReceivedTwist {
    /// The message.
    pub twist: Twist,
    /// When it arrived.
    pub at: Instant,
}

impl ReceivedTwist {
    /// Whether it commands the base to rest (`linear.x` and `angular.z` zero).
    pub fn is_zero(&self) -> bool {
        self.twist.linear.x == 0.0 && self.twist.angular.z == 0.0
    }
}

/// Twists kept for [`BaseEmulator::twists`].
const TWIST_LOG: usize = 100_000;

struct Shared {
    twists: Mutex<VecDeque<ReceivedTwist>>,
    odom: Publisher<Odometry>,
    config: BaseEmulatorConfig,
    publishing: AtomicBool,
    /// The base's stamp of the last `odom` sent, and the newest reading.
    published: Mutex<(Option<f64>, Option<BaseReading>)>,
    odom_sent: Mutex<u64>,
}

impl Shared {
    /// The command in force at `now`: the newest Twist unless it is older than the time-out
    /// (or not finite).
    fn command(&self, now: Instant) -> (f64, f64) {
        let twists = self.twists.lock().unwrap_or_else(PoisonError::into_inner);
        match twists.back() {
            Some(t)
                if now.saturating_duration_since(t.at).as_secs_f64()
                    <= self.config.command_timeout_secs
                    && t.twist.linear.x.is_finite()
                    && t.twist.angular.z.is_finite() =>
            {
                (t.twist.linear.x, t.twist.angular.z)
            }
            _ => (0.0, 0.0),
        }
    }

    fn drive(&self, base: &mut dyn EmulatedBase, dt_secs: f64) -> Result<BaseReading> {
        let (v, omega) = self.command(Instant::now());
        base.command(v, omega);
        base.advance(dt_secs);
        let reading = base.read();
        let period = 1.0 / self.config.odom_rate_hz;
        let mut published = self
            .published
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        published.1 = Some(reading);
        // Due when a period of the base's time has passed (a hair early is on time: the
        // steps need not divide the period).
        let due = published
            .0
            .is_none_or(|last| reading.stamp_secs - last >= period * (1.0 - 1e-6));
        if due && self.publishing.load(Ordering::Acquire) {
            published.0 = Some(reading.stamp_secs);
            drop(published);
            let mut msg =
                Odometry::planar(reading.stamp_secs, reading.pose, reading.v, reading.omega);
            msg.header.frame_id.clone_from(&self.config.frame_id);
            msg.child_frame_id.clone_from(&self.config.child_frame_id);
            self.odom.publish(msg)?;
            *self
                .odom_sent
                .lock()
                .unwrap_or_else(PoisonError::into_inner) += 1;
        }
        Ok(reading)
    }
}

/// A ROS 2 differential base on DDS: Twists from `cmd_vel` drive an [`EmulatedBase`] (the
/// built-in [`UnicycleBase`] or a simulator's), whose state goes out on `odom` at
/// `odom_rate_hz` of the base's time. A Twist older than `command_timeout_secs` (0.5 s) stops
/// the base, as `diff_drive_controller`. Who advances the base is the caller's choice (see
/// [`crate::emulator::EmulatedBase`]'s module): [`BaseEmulator::start`] and
/// [`BaseEmulator::start_with_base`] step it on a thread in real time,
/// [`BaseEmulator::start_external`] leaves it to the caller's [`BaseEmulator::drive`].
///
/// # Example
///
/// ```no_run
/// use hvs_hardware::ros2::{BaseEmulator, BaseEmulatorConfig, NodeConfig, RosNode};
///
/// // Domain 0, `cmd_vel` and `odom`, a kinematic base at the origin.
/// let node = RosNode::new(&NodeConfig::default().with_name("hvs_base_emulator"))?;
/// let emulator = BaseEmulator::start(&node, &BaseEmulatorConfig::default())?;
/// // ... drive it over ROS 2, then:
/// println!("{} Twists received", emulator.twists().len());
/// # Ok::<(), hvs_hardware::Error>(())
/// ```
pub struct BaseEmulator {
    shared: Arc<Shared>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    _listener: Listener,
}

impl std::fmt::Debug for BaseEmulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BaseEmulator")
            .field("config", &self.shared.config)
            .finish_non_exhaustive()
    }
}

impl BaseEmulator {
    /// A kinematic unicycle at `config.start_pose`, its clock starting at the Unix time (so
    /// stamps look like a robot's), stepped in real time.
    pub fn start(node: &RosNode, config: &BaseEmulatorConfig) -> Result<Self> {
        let base = UnicycleBase::new(config.start_pose).with_start_time(unix_time_secs());
        Self::start_with_base(node, config, Box::new(base))
    }

    /// `base`, advanced by `step_secs` every `step_secs` of wall time on the emulator's
    /// thread (the emulator owns the clock).
    pub fn start_with_base(
        node: &RosNode,
        config: &BaseEmulatorConfig,
        mut base: Box<dyn EmulatedBase>,
    ) -> Result<Self> {
        let mut emulator = Self::start_external(node, config)?;
        let (shared, stop) = (Arc::clone(&emulator.shared), Arc::clone(&emulator.stop));
        let step = Duration::from_secs_f64(config.step_secs);
        let thread = std::thread::Builder::new()
            .name("hvs base emulator".into())
            .spawn(move || {
                let mut next = Instant::now() + step;
                while !stop.load(Ordering::Acquire) {
                    let now = Instant::now();
                    if next > now {
                        std::thread::sleep(next - now);
                    }
                    let _ = shared.drive(base.as_mut(), step.as_secs_f64());
                    next += step;
                    // A stall (a suspended process) is not made up for in a burst.
                    if Instant::now() > next + 10 * step {
                        next = Instant::now() + step;
                    }
                }
            })
            .map_err(|e| Error::DdsCreate {
                what: "base emulator thread".into(),
                message: e.to_string(),
            })?;
        emulator.thread = Some(thread);
        Ok(emulator)
    }

    /// Subscribes and makes the publisher, but advances nothing: the caller owns the base
    /// and the clock, and calls [`BaseEmulator::drive`] whenever it steps.
    pub fn start_external(node: &RosNode, config: &BaseEmulatorConfig) -> Result<Self> {
        config.validate()?;
        let shared = Arc::new(Shared {
            twists: Mutex::new(VecDeque::new()),
            odom: node.publisher(&config.odom_topic, &config.odom_qos)?,
            config: config.clone(),
            publishing: AtomicBool::new(true),
            published: Mutex::new((None, None)),
            odom_sent: Mutex::new(0),
        });
        let for_thread = Arc::clone(&shared);
        let listener = node.listen::<Twist, _>(
            &config.cmd_vel_topic,
            &config.cmd_vel_qos,
            Duration::from_millis(50),
            move |delivery| {
                if let Delivery::Sample(twist, at) = delivery {
                    let mut twists = for_thread
                        .twists
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner);
                    if twists.len() == TWIST_LOG {
                        twists.pop_front();
                    }
                    twists.push_back(ReceivedTwist { twist, at });
                }
            },
        )?;
        Ok(Self {
            shared,
            stop: Arc::new(AtomicBool::new(false)),
            thread: None,
            _listener: listener,
        })
    }

    /// One step of an externally clocked base: the command in force goes in
    /// ([`EmulatedBase::command`]), `base.advance(dt_secs)`, and `odom` goes out if a publish
    /// period of the base's time has passed since the last. Returns the reading. Do not call
    /// it on an emulator whose own thread drives a base.
    pub fn drive(&self, base: &mut dyn EmulatedBase, dt_secs: f64) -> Result<BaseReading> {
        self.shared.drive(base, dt_secs)
    }

    /// The command in force now (v, ω): the newest Twist, or zeros when it is older than the
    /// command time-out or not finite.
    pub fn command(&self) -> (f64, f64) {
        self.shared.command(Instant::now())
    }

    /// The Twists received so far (the newest 100 000), oldest first.
    pub fn twists(&self) -> Vec<ReceivedTwist> {
        self.shared
            .twists
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .iter()
            .copied()
            .collect()
    }

    /// The base's newest reading (`None` before its first step).
    pub fn reading(&self) -> Option<BaseReading> {
        self.shared
            .published
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .1
    }

    /// Odometry messages sent so far.
    pub fn odometry_sent(&self) -> u64 {
        *self
            .shared
            .odom_sent
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    /// Fault injection: stops (`false`) or resumes `odom`, the base moving on as before (a
    /// stalled odometry publisher, its participant still alive).
    pub fn set_publishing(&self, publishing: bool) {
        self.shared.publishing.store(publishing, Ordering::Release);
    }

    /// Stops the thread and leaves the domain (as dropping it does).
    pub fn shutdown(self) {}
}

impl Drop for BaseEmulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
