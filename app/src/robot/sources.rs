//! The robot's devices reached over ROS 2 (the base, a camera) and a recorded frame directory
//! as the camera of a dry run.

use std::time::{Duration, Instant};

use hvs_control::kinematics::BasePose;
use hvs_hardware::ros2::{
    BaseConfig, CameraConfig, ImagePublisher, ImagePublisherConfig, NodeConfig, RosBase, RosCamera,
    RosNode,
};
use hvs_sim::SimCamera;

use super::{DdsBase, StopKind, config, stack};

/// How long the session waits for the ROS 2 base's first odometry (discovery) (s).
const FIRST_ODOMETRY_S: f64 = 5.0;

/// A camera over ROS 2 and, to test the image path without a camera, the publisher of the
/// local renderer's frames on its topic.
pub(super) struct RosCameraLink {
    pub(super) camera: RosCamera,
    /// With `publish_sim`: its own node, as a camera driver would be.
    publisher: Option<(ImagePublisher, RosNode)>,
    /// The run clock's zero in the images' header time: seconds since the Unix epoch, the
    /// system time ROS drivers stamp with. The loop sees the frames on the run's clock.
    epoch_offset_s: f64,
}

/// The system time (s since the Unix epoch).
fn epoch_now_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// How closely a frame's header stamp must come back as published (s): the conversions through
/// the epoch lose about 1 µs.
const ECHO_STAMP_TOLERANCE_S: f64 = 1e-5;

/// A camera that keeps a copy of each frame the loop takes from it (when `keep`).
pub(super) struct Tap<'a> {
    pub(super) camera: &'a mut dyn hvs_control::robot::Camera,
    pub(super) keep: bool,
    pub(super) taken: Option<hvs_control::robot::Frame>,
}

impl hvs_control::robot::Camera for Tap<'_> {
    fn intrinsics(&self) -> hvs_control::camera::Intrinsics {
        self.camera.intrinsics()
    }

    fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        self.camera.distortion()
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<hvs_control::robot::Frame>> {
        let frame = self.camera.latest_frame()?;
        if self.keep
            && let Some(f) = &frame
        {
            self.taken = Some(f.clone());
        }
        Ok(frame)
    }
}

/// A recorded frame directory played back from the run's start (opened when the run starts).
pub(super) struct FramesSource {
    pub(super) dir: std::path::PathBuf,
    pub(super) intrinsics: hvs_control::camera::Intrinsics,
    pub(super) distortion: Option<hvs_control::distortion::Distortion>,
    pub(super) camera: Option<hvs_hardware::camera::FramesCamera>,
}

/// How long a frame published by this process may take to come back (s).
const FRAME_ECHO_S: f64 = 0.1;

impl hvs_control::robot::Camera for RosCameraLink {
    fn intrinsics(&self) -> hvs_control::camera::Intrinsics {
        self.camera.intrinsics()
    }

    fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        self.camera.distortion()
    }

    /// The newest frame, stamped on the run's clock (its header stamp less
    /// [`RosCameraLink::restart_clock`]'s epoch offset).
    fn latest_frame(&mut self) -> hvs_control::Result<Option<hvs_control::robot::Frame>> {
        let frame = hvs_control::robot::Camera::latest_frame(&mut self.camera)?;
        Ok(frame.map(|mut f| {
            f.stamp_secs -= self.epoch_offset_s;
            f
        }))
    }
}

impl RosCameraLink {
    /// Puts the run clock's zero at `clock`: header stamps (system time) minus the system
    /// time at `clock` are the frames' times on the run's clock.
    pub(super) fn restart_clock(&mut self, clock: Instant) {
        self.epoch_offset_s = epoch_now_s() - clock.elapsed().as_secs_f64();
    }

    /// Whether the local renderer's frames are published on the topic (`publish_sim`).
    pub(super) fn publishes_sim(&self) -> bool {
        self.publisher.is_some()
    }

    /// With `publish_sim`: publishes the frame the local camera delivered this period and waits
    /// for it to come back. Then checks the newest frame's age against `limit_s`.
    pub(super) fn pass_on(
        &self,
        local: &mut SimCamera,
        limit_s: f64,
    ) -> Result<(), (StopKind, String)> {
        let stale = |why: String| {
            (
                StopKind::StaleFrame,
                format!("ROS 2 camera {}: {why}", self.camera.topic()),
            )
        };
        if let Some((publisher, _)) = &self.publisher
            && let Some(frame) = hvs_control::robot::Camera::latest_frame(local)
                .map_err(|e| (StopKind::DeviceError, format!("camera: {e}")))?
        {
            // Stamped with the system time, as a camera driver stamps.
            let header_stamp = frame.stamp_secs + self.epoch_offset_s;
            publisher
                .publish_gray(&frame.image, header_stamp)
                .map_err(|e| (StopKind::DeviceError, format!("camera publisher: {e}")))?;
            let deadline = Instant::now() + Duration::from_secs_f64(FRAME_ECHO_S);
            loop {
                match self.camera.pending() {
                    Some(Ok(stamp)) if (stamp - header_stamp).abs() < ECHO_STAMP_TOLERANCE_S => {
                        break;
                    }
                    // A malformed message (another publisher on the topic): the loop stops on it.
                    Some(Err(e)) => {
                        return Err((StopKind::DeviceError, format!("ROS 2 camera: {e}")));
                    }
                    _ => {}
                }
                if Instant::now() >= deadline {
                    return Err(stale(format!(
                        "the frame exposed at {:.2} s was not received {:.0} ms after it was \
                         published",
                        frame.stamp_secs,
                        FRAME_ECHO_S * 1e3
                    )));
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        match self.camera.newest_age() {
            None => Err(stale("no frame received".into())),
            Some(age) if age.as_secs_f64() > limit_s + 1e-9 => Err(stale(format!(
                "the newest frame arrived {:.0} ms ago, more than {:.0} ms",
                age.as_secs_f64() * 1e3,
                limit_s * 1e3
            ))),
            Some(_) => Ok(()),
        }
    }
}

/// How long the session waits for the camera's first frame (discovery) (s).
const FIRST_FRAME_S: f64 = 5.0;

/// Subscribes to the camera's topic (frames of the scene camera's size) and, with
/// `publish_sim`, makes the publisher of the local frames; waits for a first frame.
pub(super) fn connect_camera(
    section: &config::CameraSection,
    topic: &str,
    local: &SimCamera,
    stale_after_secs: f64,
) -> anyhow::Result<RosCameraLink> {
    use hvs_control::robot::Camera;
    let where_ = format!("ROS 2 camera (domain {}, {topic})", section.domain_id);
    let fail = |e: hvs_hardware::Error| anyhow::anyhow!("{where_}: {e}");
    let node_config = |name: &str| {
        if section.loopback {
            NodeConfig::loopback()
        } else {
            NodeConfig::default()
        }
        .with_domain(section.domain_id)
        .with_name(name)
    };
    let qos = match section.qos {
        config::QosReliability::BestEffort => hvs_hardware::ros2::Qos::SENSOR_DATA,
        config::QosReliability::Reliable => hvs_hardware::ros2::Qos::ROS_DEFAULT,
    };
    let intrinsics = local.intrinsics();
    let config = CameraConfig {
        topic: topic.into(),
        qos,
        stale_after_secs,
        intrinsics,
        distortion: local.distortion(),
    };
    let node = RosNode::new(&node_config("hvs_camera")).map_err(fail)?;
    let camera = RosCamera::new(&node, &config).map_err(fail)?;
    let publisher = if section.publish_sim {
        let node = RosNode::new(&node_config("hvs_sim_camera")).map_err(fail)?;
        let publisher = ImagePublisher::new(
            &node,
            &ImagePublisherConfig {
                topic: topic.into(),
                qos,
                ..ImagePublisherConfig::default()
            },
        )
        .map_err(fail)?;
        // Black frames until one comes through (discovery), then the late ones drained.
        let black = image::GrayImage::new(intrinsics.width, intrinsics.height);
        let deadline = Instant::now() + Duration::from_secs_f64(FIRST_FRAME_S);
        while camera.frames_received() == 0 && Instant::now() < deadline {
            publisher.publish_gray(&black, -1.0).map_err(fail)?;
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(100));
        Some((publisher, node))
    } else {
        None
    };
    camera
        .wait_for_frame(Duration::from_secs_f64(FIRST_FRAME_S))
        .map_err(fail)?;
    Ok(RosCameraLink {
        camera,
        publisher,
        epoch_offset_s: epoch_now_s(),
    })
}

/// Joins the ROS domain and waits for the base's first odometry; its frame is put where the
/// local world's base starts (`start`).
pub(super) fn connect_base(
    section: &config::BaseSection,
    start: BasePose,
) -> anyhow::Result<DdsBase> {
    let where_ = format!(
        "ROS 2 base (domain {}, {} / {})",
        section.domain_id, section.cmd_vel, section.odom
    );
    let node_config = if section.loopback {
        NodeConfig::loopback()
    } else {
        NodeConfig::default()
    }
    .with_domain(section.domain_id);
    let node = RosNode::new(&node_config).map_err(|e| anyhow::anyhow!("{where_}: {e}"))?;
    let config = BaseConfig {
        cmd_vel_topic: section.cmd_vel.clone(),
        odom_topic: section.odom.clone(),
        cmd_vel_qos: section.cmd_vel_qos.qos(),
        odom_qos: section.odom_qos.qos(),
        stale_after_secs: section.stale_odometry_s,
        ..BaseConfig::default()
    };
    let base = RosBase::new(&node, &config).map_err(|e| anyhow::anyhow!("{where_}: {e}"))?;
    let first = base
        .wait_for_odometry(Duration::from_secs_f64(FIRST_ODOMETRY_S))
        .map_err(|e| anyhow::anyhow!("{where_}: {e}"))?;
    let world_from_odom = stack::compose(&start, &stack::inverse(&first.pose));
    Ok(DdsBase {
        base,
        world_from_odom,
    })
}

/// An open V4L2 camera and the newest frame it gave, for the loop to take.
pub(super) struct V4l2Link {
    camera: hvs_hardware::camera::v4l2::V4l2Camera,
    pending: Option<hvs_control::robot::Frame>,
    newest_s: Option<f64>,
    clock: Instant,
}

impl V4l2Link {
    /// Opens and starts the device, its frames stamped on `clock`, and waits for a first frame.
    pub(super) fn open(
        config: &hvs_hardware::camera::v4l2::V4l2Config,
        intrinsics: hvs_control::camera::Intrinsics,
        distortion: Option<hvs_control::distortion::Distortion>,
        clock: Instant,
    ) -> anyhow::Result<Self> {
        let camera = hvs_hardware::camera::v4l2::V4l2Camera::open(config, intrinsics, clock)
            .map_err(|e| anyhow::anyhow!("{e}"))?
            .with_distortion(distortion);
        let mut link = Self {
            camera,
            pending: None,
            newest_s: None,
            clock,
        };
        link.wait_for_first_frame()?;
        Ok(link)
    }

    /// Stamps the frames on `clock` from now on (a run's clock), forgets the frames read so
    /// far and waits for a new one.
    pub(super) fn restart_clock(&mut self, clock: Instant) -> anyhow::Result<()> {
        self.camera.set_clock(clock);
        self.clock = clock;
        self.pending = None;
        self.newest_s = None;
        self.wait_for_first_frame()
    }

    fn wait_for_first_frame(&mut self) -> anyhow::Result<()> {
        let deadline = Instant::now() + Duration::from_secs_f64(FIRST_FRAME_S);
        while self.newest_s.is_none() {
            self.read().map_err(|(_, why)| anyhow::anyhow!("{why}"))?;
            if Instant::now() >= deadline {
                anyhow::bail!(
                    "V4L2 camera {}: no frame within {FIRST_FRAME_S} s of starting it",
                    self.camera.device().display()
                );
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(())
    }

    /// Takes the newest frame the driver has, if a new one came.
    fn read(&mut self) -> Result<(), (StopKind, String)> {
        match self.camera.read() {
            Ok(Some(frame)) => {
                self.newest_s = Some(frame.stamp_secs);
                self.pending = Some(frame);
                Ok(())
            }
            Ok(None) => Ok(()),
            Err(e) => Err((StopKind::DeviceError, format!("camera: {e}"))),
        }
    }

    /// Reads the driver, then checks the newest frame's age against `limit_s`.
    pub(super) fn poll(&mut self, limit_s: f64) -> Result<(), (StopKind, String)> {
        self.read()?;
        let now = self.clock.elapsed().as_secs_f64();
        let newest = self.newest_s.unwrap_or(f64::NEG_INFINITY);
        if now - newest > limit_s + 1e-9 {
            return Err((
                StopKind::StaleFrame,
                format!(
                    "V4L2 camera: the newest frame was captured {:.0} ms ago, more than {:.0} ms",
                    (now - newest) * 1e3,
                    limit_s * 1e3
                ),
            ));
        }
        Ok(())
    }

    /// Waits up to `timeout` for a frame captured at or after `since_s` (s on the run's clock).
    pub(super) fn frame_after(
        &mut self,
        since_s: f64,
        timeout: Duration,
    ) -> Result<hvs_control::robot::Frame, (StopKind, String)> {
        let deadline = Instant::now() + timeout;
        loop {
            self.read()?;
            if let Some(frame) = self.pending.take_if(|f| f.stamp_secs >= since_s) {
                return Ok(frame);
            }
            if Instant::now() >= deadline {
                return Err((
                    StopKind::StaleFrame,
                    format!(
                        "V4L2 camera: no frame within {:.1} s",
                        timeout.as_secs_f64()
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl hvs_control::robot::Camera for V4l2Link {
    fn intrinsics(&self) -> hvs_control::camera::Intrinsics {
        self.camera.intrinsics()
    }

    fn distortion(&self) -> Option<hvs_control::distortion::Distortion> {
        self.camera.distortion()
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<hvs_control::robot::Frame>> {
        Ok(self.pending.take())
    }
}
