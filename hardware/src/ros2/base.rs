//! A differential base through ROS 2 ([`RosBase`]): `geometry_msgs/Twist` out on `cmd_vel`,
//! `nav_msgs/Odometry` in on `odom`, as `diff_drive_controller`, the Husky, the TurtleBot and
//! RosAria's Pioneer speak them. It implements [`hvs_control::robot::MobileBase`].

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hvs_control::kinematics::BasePose;
use hvs_control::robot::{BaseOdometry, MobileBase};
use serde::{Deserialize, Serialize};

use super::msg::{Odometry, Twist};
use super::node::{Delivery, Listener, Publisher, Qos, RosNode};
use crate::error::{Error, Result};

/// Topics, QoS and time-outs of a [`RosBase`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BaseConfig {
    /// Where Twists go (default: `"cmd_vel"`).
    pub cmd_vel_topic: String,
    /// Where odometry comes from (default: `"odom"`).
    pub odom_topic: String,
    /// `cmd_vel`'s QoS (default: [`Qos::ROS_DEFAULT`], reliable, volatile, keep last 10, as
    /// `diff_drive_controller` subscribes).
    pub cmd_vel_qos: Qos,
    /// `odom`'s QoS (default: [`Qos::ROS_DEFAULT`]; make it best effort for a base that
    /// publishes odometry best effort: a reliable reader does not hear such a writer).
    pub odom_qos: Qos,
    /// Odometry received longer ago than this is stale (s) (default: 0.2, ten periods of
    /// `diff_drive_controller`'s 50 Hz `odom`, two of a 10 Hz servo loop).
    pub stale_after_secs: f64,
    /// A zero Twist goes out when no command came for this long after a moving one (s)
    /// (default: 0.25, 2.5 periods of a 10 Hz loop; 0 turns it off). The base's own
    /// time-out (`diff_drive_controller`'s `cmd_vel_timeout`, 0.5 s) stays the last line.
    pub command_timeout_secs: f64,
}

impl Default for BaseConfig {
    fn default() -> Self {
        Self {
            cmd_vel_topic: "cmd_vel".into(),
            odom_topic: "odom".into(),
            cmd_vel_qos: Qos::ROS_DEFAULT,
            odom_qos: Qos::ROS_DEFAULT,
            stale_after_secs: 0.2,
            command_timeout_secs: 0.25,
        }
    }
}

impl BaseConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<()> {
        positive_secs("stale_after_secs", self.stale_after_secs)?;
        if !(self.command_timeout_secs.is_finite() && self.command_timeout_secs >= 0.0) {
            return Err(Error::InvalidConfig {
                name: "command_timeout_secs",
                reason: format!("{} is not a duration", self.command_timeout_secs),
            });
        }
        Ok(())
    }
}

pub(crate) fn positive_secs(name: &'static str, secs: f64) -> Result<()> {
    if secs.is_finite() && secs > 0.0 && secs <= 3600.0 {
        Ok(())
    } else {
        Err(Error::InvalidConfig {
            name,
            reason: format!("{secs} s is not in (0, 3600]"),
        })
    }
}

/// The newest odometry, or why the newest sample was unusable, and when it came.
#[derive(Debug)]
struct Received {
    odometry: Result<BaseOdometry>,
    at: Instant,
}

#[derive(Debug)]
struct State {
    newest: Option<Received>,
    received: u64,
    /// The last command sent (v, ω) and when.
    last_sent: Option<((f64, f64), Instant)>,
}

struct Shared {
    state: Mutex<State>,
    twist: Publisher<Twist>,
    odom_topic: String,
    stale_after: Duration,
    command_timeout: Option<Duration>,
    created: Instant,
    domain_id: u16,
    last_fault: Mutex<Option<Error>>,
}

/// A ROS 2 differential base.
///
/// - [`RosBase::command`] sends `Twist { linear.x: v, angular.z: ω }` on `cmd_vel`.
/// - [`RosBase::odometry`] is the newest `odom`: pose (x, y, yaw from the quaternion), v
///   (`twist.linear.x`), ω (`twist.angular.z`), `stamp_secs` from its header.
/// - Odometry older than `stale_after_secs` (by when it arrived, not by its stamp: the base's
///   clock need not be this machine's), none at all, or an unusable one (non-finite, a zero
///   quaternion) is an error from both calls, and a zero Twist goes out: the servo loop stops.
/// - A zero Twist also goes out on [`RosBase::stop`], a non-finite command, no command for
///   `command_timeout_secs` after a moving one, and drop.
///
/// Through [`MobileBase`] every fault is a [`hvs_control::Error::Device`] of the base (its
/// kind from the driver's error: stale, connection lost, non-finite, ...);
/// [`RosBase::last_fault`] keeps the driver's structured error.
///
/// # Example
///
/// ```no_run
/// use hvs_hardware::ros2::{BaseConfig, NodeConfig, RosBase, RosNode};
///
/// let node = RosNode::new(&NodeConfig::default())?;
/// let base = RosBase::new(&node, &BaseConfig::default())?;
/// let odometry = base.wait_for_odometry(std::time::Duration::from_secs(2))?;
/// base.command(0.1, 0.0)?;
/// base.stop()?;
/// # Ok::<(), hvs_hardware::Error>(())
/// ```
pub struct RosBase {
    shared: Arc<Shared>,
    listener: Option<Listener>,
}

impl std::fmt::Debug for RosBase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosBase")
            .field("cmd_vel", &self.shared.twist.topic())
            .field("odom", &self.shared.odom_topic)
            .finish_non_exhaustive()
    }
}

/// Checks an odometry message and turns it into the planar reading.
pub fn planar_odometry(msg: &Odometry) -> std::result::Result<BaseOdometry, String> {
    let p = msg.pose.pose.position;
    let q = msg.pose.pose.orientation;
    let t = msg.twist.twist;
    let values = [p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.angular.z];
    if let Some(i) = values.iter().position(|x| !x.is_finite()) {
        let names = [
            "position.x",
            "position.y",
            "orientation.x",
            "orientation.y",
            "orientation.z",
            "orientation.w",
            "twist.linear.x",
            "twist.angular.z",
        ];
        return Err(format!("{} is {}", names[i], values[i]));
    }
    let alpha = q
        .yaw()
        .ok_or_else(|| format!("orientation {q:?} is not a rotation"))?;
    Ok(BaseOdometry {
        stamp_secs: msg.header.stamp.as_secs(),
        pose: BasePose::new(p.x, p.y, alpha),
        v: t.linear.x,
        omega: t.angular.z,
    })
}

impl Shared {
    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn remember(&self, e: Error) -> Error {
        *self
            .last_fault
            .lock()
            .unwrap_or_else(PoisonError::into_inner) = Some(e.clone());
        e
    }

    /// The newest odometry, or the reason there is none usable.
    fn check(&self, state: &State, now: Instant) -> Result<BaseOdometry> {
        let Some(newest) = &state.newest else {
            return Err(Error::NoMessage {
                topic: self.odom_topic.clone(),
                what: "odometry",
                waited_ms: u64::try_from(now.duration_since(self.created).as_millis())
                    .unwrap_or(u64::MAX),
                domain_id: self.domain_id,
            });
        };
        let age = now.saturating_duration_since(newest.at);
        if age > self.stale_after {
            return Err(Error::Stale {
                topic: self.odom_topic.clone(),
                what: "odometry",
                age_ms: age.as_secs_f64() * 1e3,
                limit_ms: self.stale_after.as_secs_f64() * 1e3,
            });
        }
        newest.odometry.clone()
    }

    /// Sends (v, ω) and records it.
    fn send(&self, state: &mut State, v: f64, omega: f64, now: Instant) -> Result<()> {
        let result = self.twist.publish(Twist::planar(v, omega));
        state.last_sent = Some(((v, omega), now));
        result
    }

    /// Sends a zero Twist unless one went out within the stale age (so that a loop polling
    /// a stale base does not flood `cmd_vel`).
    fn zero_once(&self, state: &mut State, now: Instant) {
        let recent_zero = state.last_sent.is_some_and(|((v, w), at)| {
            v == 0.0 && w == 0.0 && now.duration_since(at) < self.stale_after
        });
        if !recent_zero {
            let _ = self.send(state, 0.0, 0.0, now);
        }
    }

    /// The command time-out: a zero Twist when the last moving command is too old.
    fn on_tick(&self, now: Instant) {
        let Some(timeout) = self.command_timeout else {
            return;
        };
        let mut state = self.state();
        if let Some(((v, w), at)) = state.last_sent
            && (v != 0.0 || w != 0.0)
            && now.duration_since(at) > timeout
        {
            let _ = self.send(&mut state, 0.0, 0.0, now);
        }
    }
}

impl RosBase {
    /// Subscribes to `odom` and makes the `cmd_vel` publisher.
    pub fn new(node: &RosNode, config: &BaseConfig) -> Result<Self> {
        config.validate()?;
        let twist = node.publisher::<Twist>(&config.cmd_vel_topic, &config.cmd_vel_qos)?;
        let shared = Arc::new(Shared {
            state: Mutex::new(State {
                newest: None,
                received: 0,
                last_sent: None,
            }),
            twist,
            odom_topic: config.odom_topic.clone(),
            stale_after: Duration::from_secs_f64(config.stale_after_secs),
            command_timeout: (config.command_timeout_secs > 0.0)
                .then(|| Duration::from_secs_f64(config.command_timeout_secs)),
            created: Instant::now(),
            domain_id: node.domain_id(),
            last_fault: Mutex::new(None),
        });
        let for_thread = Arc::clone(&shared);
        let listener = node.listen::<Odometry, _>(
            &config.odom_topic,
            &config.odom_qos,
            Duration::from_millis(10),
            move |delivery| match delivery {
                Delivery::Sample(msg, at) => {
                    let odometry = planar_odometry(&msg).map_err(|reason| Error::InvalidMessage {
                        topic: for_thread.odom_topic.clone(),
                        what: "odometry",
                        reason,
                    });
                    let mut state = for_thread.state();
                    state.newest = Some(Received { odometry, at });
                    state.received += 1;
                }
                Delivery::Malformed(message, at) => {
                    for_thread.state().newest = Some(Received {
                        odometry: Err(Error::Decode {
                            topic: for_thread.odom_topic.clone(),
                            message,
                        }),
                        at,
                    });
                }
                Delivery::Tick(now) => for_thread.on_tick(now),
            },
        )?;
        Ok(Self {
            shared,
            listener: Some(listener),
        })
    }

    /// The newest odometry. Stale, missing or unusable odometry is an error, and a zero
    /// Twist goes out (once per stale age while it lasts).
    pub fn odometry(&self) -> Result<BaseOdometry> {
        let now = Instant::now();
        let mut state = self.shared.state();
        self.shared.check(&state, now).map_err(|e| {
            self.shared.zero_once(&mut state, now);
            self.shared.remember(e)
        })
    }

    /// Waits up to `timeout` for usable odometry (for start-up: a peer takes some 10 to
    /// 100 ms to be discovered), then reads it as [`RosBase::odometry`].
    pub fn wait_for_odometry(&self, timeout: Duration) -> Result<BaseOdometry> {
        let deadline = Instant::now() + timeout;
        loop {
            let now = Instant::now();
            let result = self.shared.check(&self.shared.state(), now);
            if result.is_ok() || now >= deadline {
                return result.map_err(|e| self.shared.remember(e));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Commands forward speed `v` (m/s) and turn rate `omega` (rad/s). Refused, with a zero
    /// Twist sent instead, when a value is not finite or the odometry is not usable.
    pub fn command(&self, v: f64, omega: f64) -> Result<()> {
        let now = Instant::now();
        let mut state = self.shared.state();
        if let Some(index) = [v, omega].iter().position(|x| !x.is_finite()) {
            let _ = self.shared.send(&mut state, 0.0, 0.0, now);
            return Err(self.shared.remember(Error::NonFinite {
                what: "base velocity command (v, ω)",
                index,
            }));
        }
        if let Err(e) = self.shared.check(&state, now) {
            self.shared.zero_once(&mut state, now);
            return Err(self.shared.remember(e));
        }
        self.shared
            .send(&mut state, v, omega, now)
            .map_err(|e| self.shared.remember(e))
    }

    /// Sends a zero Twist (whatever the odometry).
    pub fn stop(&self) -> Result<()> {
        let now = Instant::now();
        let mut state = self.shared.state();
        self.shared
            .send(&mut state, 0.0, 0.0, now)
            .map_err(|e| self.shared.remember(e))
    }

    /// Odometry messages received so far.
    pub fn odometry_received(&self) -> u64 {
        self.shared.state().received
    }

    /// The last command sent (v, ω), zeros included.
    pub fn last_command(&self) -> Option<(f64, f64)> {
        self.shared.state().last_sent.map(|(c, _)| c)
    }

    /// The last error a call returned (the structured form of what [`MobileBase`] reports).
    pub fn last_fault(&self) -> Option<Error> {
        self.shared
            .last_fault
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }
}

impl Drop for RosBase {
    fn drop(&mut self) {
        // The listener first: its command time-out must not race the last zero.
        drop(self.listener.take());
        let _ = self.stop();
    }
}

fn to_control(e: &Error) -> hvs_control::Error {
    e.fault(hvs_control::DeviceKind::Base, "ROS 2 base")
}

impl MobileBase for RosBase {
    fn odometry(&self) -> hvs_control::Result<BaseOdometry> {
        RosBase::odometry(self).map_err(|e| to_control(&e))
    }

    fn command_base_velocity(&mut self, v: f64, omega: f64) -> hvs_control::Result<()> {
        self.command(v, omega).map_err(|e| to_control(&e))
    }

    fn stop_base(&mut self) -> hvs_control::Result<()> {
        self.stop().map_err(|e| to_control(&e))
    }

    fn messages_received(&self) -> Option<u64> {
        Some(self.odometry_received())
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn odometry_messages_become_planar_readings() {
        let msg = Odometry::planar(5.5, BasePose::new(1.0, 2.0, -0.7), 0.3, 0.1);
        let o = planar_odometry(&msg).unwrap();
        assert_eq!((o.stamp_secs, o.v, o.omega), (5.5, 0.3, 0.1));
        assert!((o.pose.alpha + 0.7).abs() < 1e-12 && o.pose.x == 1.0 && o.pose.y == 2.0);
        let mut bad = msg.clone();
        bad.pose.pose.position.y = f64::NAN;
        assert_eq!(planar_odometry(&bad).unwrap_err(), "position.y is NaN");
        let mut bad = msg.clone();
        bad.twist.twist.angular.z = f64::INFINITY;
        assert_eq!(planar_odometry(&bad).unwrap_err(), "twist.angular.z is inf");
        let mut bad = msg;
        bad.pose.pose.orientation.z = 0.0;
        bad.pose.pose.orientation.w = 0.0;
        assert!(
            planar_odometry(&bad)
                .unwrap_err()
                .contains("not a rotation")
        );
    }

    #[test]
    fn config_checks_its_values() {
        BaseConfig::default().validate().unwrap();
        for bad in [0.0, -1.0, f64::NAN, 1e9] {
            let c = BaseConfig {
                stale_after_secs: bad,
                ..BaseConfig::default()
            };
            assert!(c.validate().is_err(), "{bad}");
        }
        let c = BaseConfig {
            command_timeout_secs: f64::NAN,
            ..BaseConfig::default()
        };
        assert!(c.validate().is_err());
    }
}
