//! A ROS 2 node on DDS ([`RosNode`]): one RustDDS participant and one `ros2-client` node, shared
//! by every driver of the process; typed publishers ([`Publisher`]) and subscriptions read by a
//! thread ([`Listener`]); QoS in ROS 2's terms ([`Qos`]).

use std::net::{IpAddr, Ipv4Addr};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use ros2_client::qos::{Durability as RosDurability, History, Reliability as RosReliability};
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use rustdds::mio1::{Events, Interest, Poll, Token};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use super::msg::RosMessage;
use crate::error::{Error, Result};

/// Delivery guarantee, as ROS 2's QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Reliability {
    /// Lost samples are resent (ROS 2's default).
    Reliable,
    /// Samples may be lost (sensor data). A best-effort subscription also hears reliable
    /// publishers; a reliable subscription does not hear best-effort ones.
    BestEffort,
}

/// Whether late joiners get old samples, as ROS 2's QoS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Durability {
    /// Only samples published while a reader is there (ROS 2's default).
    Volatile,
    /// The last `depth` samples are kept for late joiners ("latched").
    TransientLocal,
}

/// A topic's QoS: reliability, durability and keep-last depth (deadline, lifespan and
/// liveliness are ROS 2's defaults: none, infinite, automatic).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Qos {
    /// Reliable or best effort.
    pub reliability: Reliability,
    /// Volatile or transient-local.
    pub durability: Durability,
    /// Keep-last depth (at least 1).
    pub depth: usize,
}

impl Qos {
    /// `rmw_qos_profile_default`, what ROS 2 nodes use unless told otherwise (and what
    /// `diff_drive_controller` subscribes `cmd_vel` and publishes `odom` with): reliable,
    /// volatile, keep last 10.
    pub const ROS_DEFAULT: Qos = Qos {
        reliability: Reliability::Reliable,
        durability: Durability::Volatile,
        depth: 10,
    };

    /// `rmw_qos_profile_sensor_data` (camera drivers' images): best effort, volatile, keep
    /// last 5.
    pub const SENSOR_DATA: Qos = Qos {
        reliability: Reliability::BestEffort,
        durability: Durability::Volatile,
        depth: 5,
    };

    fn profile(&self, publish_timeout: Duration) -> QosProfile {
        let reliability = match self.reliability {
            Reliability::Reliable => RosReliability::Reliable {
                when_full: ros2_client::qos::WhenFull::Wait(publish_timeout),
            },
            Reliability::BestEffort => RosReliability::BestEffort,
        };
        QosProfile::subscription_default()
            .reliability(reliability)
            .durability(match self.durability {
                Durability::Volatile => RosDurability::Volatile,
                Durability::TransientLocal => RosDurability::TransientLocal,
            })
            .history(History::KeepLast {
                depth: self.depth.max(1),
            })
    }
}

/// Where and how the node talks DDS.
///
/// # Example
///
/// ```no_run
/// use hvs_hardware::ros2::{NodeConfig, RosNode};
///
/// // Domain 0, every interface: as a ROS 2 node with ROS_DOMAIN_ID unset.
/// let node = RosNode::new(&NodeConfig::default())?;
/// // This host only (tests, an emulator beside the driver).
/// let local = RosNode::new(&NodeConfig::loopback().with_domain(42).with_name("hvs_test"))?;
/// # Ok::<(), hvs_hardware::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeConfig {
    /// The ROS domain (`ROS_DOMAIN_ID`), 0..=232 (default: 0).
    pub domain_id: u16,
    /// The node's name (default: `"hvs"`).
    pub node_name: String,
    /// The node's namespace; relative topic names are resolved in it (default: `"/"`).
    pub namespace: String,
    /// The local IPv4 addresses DDS may use: only their interfaces carry multicast and are
    /// advertised to peers (default: empty, every interface, as ROS 2). `["127.0.0.1"]` keeps
    /// everything on this host: discovery then goes by unicast to the well-known ports of
    /// 127.0.0.1 (the loopback interface has no multicast), see [`NodeConfig::loopback`].
    pub interfaces: Vec<Ipv4Addr>,
    /// How long a reliable publish may wait for room in the send window (a reader that stopped
    /// acknowledging) before it fails (s) (default: 0.02).
    pub publish_timeout_secs: f64,
}

impl Default for NodeConfig {
    fn default() -> Self {
        Self {
            domain_id: 0,
            node_name: "hvs".into(),
            namespace: "/".into(),
            interfaces: Vec::new(),
            publish_timeout_secs: 0.02,
        }
    }
}

impl NodeConfig {
    /// Domain 0 on 127.0.0.1 only.
    pub fn loopback() -> Self {
        Self {
            interfaces: vec![Ipv4Addr::LOCALHOST],
            ..Self::default()
        }
    }

    /// The same on domain `domain_id`.
    #[must_use]
    pub fn with_domain(mut self, domain_id: u16) -> Self {
        self.domain_id = domain_id;
        self
    }

    /// The same with node name `name`.
    #[must_use]
    pub fn with_name(mut self, name: &str) -> Self {
        self.node_name = name.into();
        self
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<()> {
        if self.domain_id > 232 {
            return Err(Error::InvalidConfig {
                name: "domain_id",
                reason: format!(
                    "{} is above 232 (the RTPS port formula overflows)",
                    self.domain_id
                ),
            });
        }
        if !(self.publish_timeout_secs.is_finite()
            && self.publish_timeout_secs >= 0.0
            && self.publish_timeout_secs <= 10.0)
        {
            return Err(Error::InvalidConfig {
                name: "publish_timeout_secs",
                reason: format!("{} is not in 0..=10 s", self.publish_timeout_secs),
            });
        }
        NodeName::new(&self.namespace, &self.node_name).map_err(|e| Error::InvalidConfig {
            name: "node_name",
            reason: format!("`{}` in `{}`: {e:?}", self.node_name, self.namespace),
        })?;
        Ok(())
    }
}

/// The absolute ROS 2 name of `topic` in `namespace`: `"cmd_vel"` in `"/"` is `"/cmd_vel"`
/// (DDS topic `rt/cmd_vel`), in `"/robot"` `"/robot/cmd_vel"`; an absolute name stays. (Left
/// relative, `ros2-client` 0.12 makes `rt//cmd_vel` in the root namespace, a topic no other
/// ROS 2 node uses.)
fn resolve(namespace: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_owned()
    } else {
        format!("{}/{topic}", namespace.trim_end_matches('/'))
    }
}

struct NodeInner {
    node: Mutex<ros2_client::Node>,
    // Kept for the participant's lifetime (the node holds it too).
    _context: Context,
    config: NodeConfig,
}

/// A ROS 2 node: one DDS participant. Cheap to clone (a shared handle); the participant lives
/// until the last clone and the last publisher, subscription and driver made from it are
/// dropped. Make one per process and give it to every driver.
#[derive(Clone)]
pub struct RosNode {
    inner: Arc<NodeInner>,
}

impl std::fmt::Debug for RosNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosNode")
            .field("config", &self.inner.config)
            .finish_non_exhaustive()
    }
}

fn dds_error(what: impl Into<String>, e: impl std::fmt::Display) -> Error {
    Error::DdsCreate {
        what: what.into(),
        message: e.to_string(),
    }
}

impl RosNode {
    /// Joins the domain: makes the participant (its threads and sockets) and the node.
    pub fn new(config: &NodeConfig) -> Result<Self> {
        config.validate()?;
        let what = || format!("participant on domain {}", config.domain_id);
        let mut builder = rustdds::DomainParticipantBuilder::new(config.domain_id);
        if !config.interfaces.is_empty() {
            builder = builder
                .with_only_networks(config.interfaces.iter().map(|a| IpAddr::V4(*a)))
                .same_host_loopback(true);
        }
        let participant = builder.build().map_err(|e| dds_error(what(), e))?;
        let context =
            Context::from_domain_participant(participant).map_err(|e| dds_error(what(), e))?;
        let name = NodeName::new(&config.namespace, &config.node_name)
            .map_err(|e| dds_error("node", format!("{e:?}")))?;
        let node = context
            .new_node(
                name,
                NodeOptions::new()
                    .enable_rosout(false)
                    .start_parameter_services(false),
            )
            .map_err(|e| dds_error(format!("node `{}`", config.node_name), format!("{e:?}")))?;
        Ok(Self {
            inner: Arc::new(NodeInner {
                node: Mutex::new(node),
                _context: context,
                config: config.clone(),
            }),
        })
    }

    /// The node's configuration.
    pub fn config(&self) -> &NodeConfig {
        &self.inner.config
    }

    /// The domain.
    pub fn domain_id(&self) -> u16 {
        self.inner.config.domain_id
    }

    fn topic<M: RosMessage>(&self, topic: &str, qos: &Qos) -> Result<(rustdds::Topic, String)> {
        let absolute = resolve(&self.inner.config.namespace, topic);
        let name = Name::parse(&absolute).map_err(|e| Error::InvalidConfig {
            name: "topic",
            reason: format!("`{topic}` is not a ROS 2 topic name: {e:?}"),
        })?;
        let t = self
            .node()
            .create_topic(
                &name,
                MessageTypeName::new(M::PACKAGE, M::NAME),
                &qos.profile(self.publish_timeout()),
            )
            .map_err(|e| dds_error(format!("topic `{topic}`"), e))?;
        Ok((t, name.to_string()))
    }

    fn node(&self) -> std::sync::MutexGuard<'_, ros2_client::Node> {
        self.inner
            .node
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn publish_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.inner.config.publish_timeout_secs)
    }

    /// A publisher of `M` on `topic` (a ROS 2 name, `"cmd_vel"` or `"/robot/cmd_vel"`; DDS
    /// topic `rt/...`).
    pub fn publisher<M: RosMessage + Serialize>(
        &self,
        topic: &str,
        qos: &Qos,
    ) -> Result<Publisher<M>> {
        let (t, name) = self.topic::<M>(topic, qos)?;
        let mut node = self.node();
        let publisher = node
            .create_publisher(&t, Some(qos.profile(self.publish_timeout())))
            .map_err(|e| dds_error(format!("writer for `{name}`"), e))?;
        drop(node);
        Ok(Publisher {
            writer: Mutex::new(publisher),
            topic: name,
            _node: self.clone(),
        })
    }

    /// Subscribes to `M` on `topic` and hands every sample (and every sample that does not
    /// decode) to `handler`, on a thread of its own, as it arrives. The handler also gets a
    /// [`Delivery::Tick`] at least every `tick` (for time-outs). Dropping the [`Listener`]
    /// stops the thread (within one `tick`).
    pub fn listen<M, F>(
        &self,
        topic: &str,
        qos: &Qos,
        tick: Duration,
        handler: F,
    ) -> Result<Listener>
    where
        M: RosMessage + DeserializeOwned + Send + 'static,
        F: FnMut(Delivery<M>) + Send + 'static,
    {
        let (t, name) = self.topic::<M>(topic, qos)?;
        let mut node = self.node();
        let subscription = node
            .create_subscription::<M>(&t, Some(qos.profile(self.publish_timeout())))
            .map_err(|e| dds_error(format!("reader for `{name}`"), e))?;
        drop(node);
        Listener::spawn(name, subscription, tick, handler, self.clone())
    }
}

/// A typed publisher. `Sync`: drivers publish from their caller's thread and their own.
pub struct Publisher<M: Serialize> {
    writer: Mutex<ros2_client::Publisher<M>>,
    topic: String,
    _node: RosNode,
}

impl<M: Serialize> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("topic", &self.topic)
            .finish_non_exhaustive()
    }
}

impl<M: Serialize> Publisher<M> {
    /// Sends `message`. A reliable publisher waits at most the node's publish time-out for
    /// room in its send window.
    pub fn publish(&self, message: M) -> Result<()> {
        let writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
        writer.publish(message).map_err(|e| Error::Publish {
            topic: self.topic.clone(),
            message: e.to_string(),
        })
    }

    /// The ROS topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// What a [`Listener`] hands its handler.
#[derive(Debug)]
pub enum Delivery<M> {
    /// A sample and when it was taken from DDS.
    Sample(M, Instant),
    /// A sample that did not decode (the reason), and when.
    Malformed(String, Instant),
    /// Nothing new; time passes.
    Tick(Instant),
}

/// The thread that reads one subscription (see [`RosNode::listen`]). Dropping it stops the
/// thread and unsubscribes.
pub struct Listener {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    topic: String,
}

impl std::fmt::Debug for Listener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Listener")
            .field("topic", &self.topic)
            .finish_non_exhaustive()
    }
}

/// Failed takes in a row after which a listener waits for the next wake-up.
const MAX_FAILED_TAKES: usize = 64;

impl Listener {
    fn spawn<M, F>(
        topic: String,
        mut subscription: ros2_client::Subscription<M>,
        tick: Duration,
        mut handler: F,
        node: RosNode,
    ) -> Result<Self>
    where
        M: DeserializeOwned + Send + 'static,
        F: FnMut(Delivery<M>) + Send + 'static,
    {
        let what = || format!("poll for `{topic}`");
        let mut poll = Poll::new().map_err(|e| dds_error(what(), e))?;
        poll.registry()
            .register(&mut subscription, Token(0), Interest::READABLE)
            .map_err(|e| dds_error(what(), e))?;
        let stop = Arc::new(AtomicBool::new(false));
        let stop_flag = Arc::clone(&stop);
        let tick = tick.clamp(Duration::from_millis(1), Duration::from_millis(100));
        let thread = std::thread::Builder::new()
            .name(format!("hvs-ros2 {topic}"))
            .spawn(move || {
                let _node = node; // the participant outlives its reader
                let mut events = Events::with_capacity(8);
                while !stop_flag.load(Ordering::Acquire) {
                    if poll.poll(&mut events, Some(tick)).is_err() {
                        // EINTR or a broken poll: do not spin.
                        std::thread::sleep(tick);
                    }
                    // Edge-triggered: take everything there is, whatever woke us. A failed
                    // take moves past its sample; a reader that only fails (a broken cache)
                    // is left until the next wake-up rather than spun on.
                    let mut failures = 0;
                    while failures < MAX_FAILED_TAKES {
                        match subscription.take() {
                            Ok(Some((m, _info))) => handler(Delivery::Sample(m, Instant::now())),
                            Ok(None) => break,
                            Err(e) => {
                                failures += 1;
                                handler(Delivery::Malformed(e.to_string(), Instant::now()));
                            }
                        }
                    }
                    handler(Delivery::Tick(Instant::now()));
                }
            })
            .map_err(|e| dds_error(format!("thread for `{topic}`"), e))?;
        Ok(Self {
            stop,
            thread: Some(thread),
            topic,
        })
    }

    /// The ROS topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl Drop for Listener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    /// Regression: relative names in the root namespace became DDS topics `rt//cmd_vel`, which
    /// Cyclone DDS peers (and ROS 2 nodes) never match.
    #[test]
    fn relative_topics_resolve_to_single_slash_dds_names() {
        assert_eq!(resolve("/", "cmd_vel"), "/cmd_vel");
        assert_eq!(resolve("/robot", "odom"), "/robot/odom");
        assert_eq!(resolve("/robot/", "odom"), "/robot/odom");
        assert_eq!(resolve("/robot", "/odom"), "/odom");
        let node = NodeName::new("/", "hvs").unwrap();
        for (topic, dds) in [("cmd_vel", "rt/cmd_vel"), ("/zed/image", "rt/zed/image")] {
            let name = Name::parse(&resolve("/", topic)).unwrap();
            assert_eq!(name.to_dds_name("rt", &node, ""), dds, "{topic}");
        }
    }
}
