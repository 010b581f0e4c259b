//! A camera through ROS 2 ([`RosCamera`]): `sensor_msgs/Image` in, decoded to grey, stamped
//! from its header; it implements [`hvs_control::robot::Camera`]. And the other way,
//! [`ImagePublisher`], for an emulator that publishes rendered frames.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hvs_control::camera::Intrinsics;
use hvs_control::distortion::Distortion;
use hvs_control::robot::{Camera, Frame};
use image::{GrayImage, RgbImage};
use serde::{Deserialize, Serialize};

use super::base::positive_secs;
use super::encoding::{Encoding, decode_gray, encode_gray, encode_rgb};
use super::msg::{Header, Image, Time};
use super::node::{Delivery, Listener, Publisher, Qos, RosNode};
use crate::error::{Error, ImageError, Result};

/// Topic, QoS, time-out and optics of a [`RosCamera`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// The image topic (default: `"image_raw"`, as `usb_cam`, `v4l2_camera` and most camera
    /// drivers name it; a ZED's is `"zed/zed_node/rgb/image_rect_color"`).
    pub topic: String,
    /// The QoS (default: [`Qos::SENSOR_DATA`], best effort: hears best-effort and reliable
    /// publishers alike).
    pub qos: Qos,
    /// A frame that arrived longer ago than this is stale (s) (default: 0.5).
    pub stale_after_secs: f64,
    /// The pinhole intrinsics of the frames (not in a config file: from the calibration;
    /// default: [`Intrinsics::default`]). Frames of another size are an error.
    #[serde(skip)]
    pub intrinsics: Intrinsics,
    /// The lens distortion, when the frames are not rectified (default: none).
    #[serde(skip)]
    pub distortion: Option<Distortion>,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            topic: "image_raw".into(),
            qos: Qos::SENSOR_DATA,
            stale_after_secs: 0.5,
            intrinsics: Intrinsics::default(),
            distortion: None,
        }
    }
}

impl CameraConfig {
    /// The defaults with `intrinsics`.
    pub fn new(intrinsics: Intrinsics) -> Self {
        Self {
            intrinsics,
            ..Self::default()
        }
    }

    /// Checks the values.
    pub fn validate(&self) -> Result<()> {
        positive_secs("stale_after_secs", self.stale_after_secs)?;
        if self.intrinsics.width == 0 || self.intrinsics.height == 0 {
            return Err(Error::InvalidConfig {
                name: "intrinsics",
                reason: format!(
                    "the image size {}x{} is empty",
                    self.intrinsics.width, self.intrinsics.height
                ),
            });
        }
        Ok(())
    }
}

#[derive(Debug)]
struct State {
    /// The newest frame (or why the newest message was unusable), `None` once
    /// `latest_frame` has returned it, and when it came.
    newest: Option<(Option<Result<Frame>>, Instant)>,
    /// The first malformed message not reported yet: a newer good frame does not hide it.
    fault: Option<Error>,
    received: u64,
}

/// A ROS 2 camera.
///
/// [`RosCamera::latest_frame`] returns each new frame once (`Ok(None)` until the next one),
/// decoded to grey (see [`Encoding`] for rgb8, bgr8, mono8, yuv422 (UYVY) and yuv422_yuy2
/// (YUYV)) on the listener's thread as it arrives; `stamp_secs` is the header's stamp,
/// `sequence` counts messages received (ROS 2 headers have none). A malformed message (size,
/// step or encoding mismatch, unknown encoding, a size other than the intrinsics') is returned
/// once as an error, even when good frames came after it; a frame older than `stale_after_secs` (by arrival), or none at all by
/// then, is an error until a fresh one comes.
///
/// Through [`Camera`] the errors are [`hvs_control::Error::Device`] faults of the camera, and the
/// frames' stamps are the header stamps (system time, as ROS drivers stamp) less the system
/// time at [`Camera::set_epoch`]'s origin (none set: the header stamps as they are); a frame's
/// age ([`Camera::newest_frame_age_secs`]) is the time since it arrived.
pub struct RosCamera {
    /// The system time (s since the Unix epoch) of [`Camera::set_epoch`]'s origin.
    epoch_unix_secs: f64,
    state: Arc<Mutex<State>>,
    topic: String,
    intrinsics: Intrinsics,
    distortion: Option<Distortion>,
    stale_after: Duration,
    created: Instant,
    domain_id: u16,
    _listener: Listener,
}

impl std::fmt::Debug for RosCamera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RosCamera")
            .field("topic", &self.topic)
            .field("intrinsics", &self.intrinsics)
            .finish_non_exhaustive()
    }
}

/// A grey frame from an image message, checked against the expected size.
fn frame_of(msg: &Image, sequence: u64, intrinsics: &Intrinsics) -> Result<Frame, ImageError> {
    let image = decode_gray(msg)?;
    if (image.width(), image.height()) != (intrinsics.width, intrinsics.height) {
        return Err(ImageError::SizeMismatch {
            expected_width: intrinsics.width,
            expected_height: intrinsics.height,
            width: image.width(),
            height: image.height(),
        });
    }
    Ok(Frame {
        stamp_secs: msg.header.stamp.as_secs(),
        sequence,
        image,
        colour: None,
    })
}

impl RosCamera {
    /// Subscribes to the image topic.
    pub fn new(node: &RosNode, config: &CameraConfig) -> Result<Self> {
        config.validate()?;
        let state = Arc::new(Mutex::new(State {
            newest: None,
            fault: None,
            received: 0,
        }));
        let (for_thread, intrinsics) = (Arc::clone(&state), config.intrinsics);
        let topic = config.topic.clone();
        let listener = node.listen::<Image, _>(
            &config.topic,
            &config.qos,
            Duration::from_millis(50),
            move |delivery| {
                let (frame, at) = match delivery {
                    Delivery::Sample(msg, at) => {
                        let sequence = for_thread
                            .lock()
                            .unwrap_or_else(PoisonError::into_inner)
                            .received
                            + 1;
                        let frame =
                            frame_of(&msg, sequence, &intrinsics).map_err(|source| Error::Image {
                                topic: topic.clone(),
                                source,
                            });
                        (frame, at)
                    }
                    Delivery::Malformed(message, at) => (
                        Err(Error::Decode {
                            topic: topic.clone(),
                            message,
                        }),
                        at,
                    ),
                    Delivery::Tick(_) => return,
                };
                let mut state = for_thread.lock().unwrap_or_else(PoisonError::into_inner);
                state.received += 1;
                if let Err(e) = &frame
                    && state.fault.is_none()
                {
                    state.fault = Some(e.clone());
                }
                state.newest = Some((Some(frame), at));
            },
        )?;
        Ok(Self {
            epoch_unix_secs: 0.0,
            state,
            topic: listener.topic().to_owned(),
            intrinsics: config.intrinsics,
            distortion: config.distortion,
            stale_after: Duration::from_secs_f64(config.stale_after_secs),
            created: Instant::now(),
            domain_id: node.domain_id(),
            _listener: listener,
        })
    }

    /// The newest frame if `latest_frame` has not returned it yet; stale or missing frames
    /// and malformed messages as errors (see [`RosCamera`]).
    pub fn latest_frame(&self) -> Result<Option<Frame>> {
        let now = Instant::now();
        let mut state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(fault) = state.fault.take() {
            // Reported once, here, whatever came after it; the malformed message itself too.
            if let Some((newest @ Some(Err(_)), _)) = &mut state.newest {
                *newest = None;
            }
            return Err(fault);
        }
        let Some((frame, at)) = &mut state.newest else {
            let waited = now.duration_since(self.created);
            return if waited > self.stale_after {
                Err(Error::NoMessage {
                    topic: self.topic.clone(),
                    what: "image",
                    waited_ms: u64::try_from(waited.as_millis()).unwrap_or(u64::MAX),
                    domain_id: self.domain_id,
                })
            } else {
                Ok(None)
            };
        };
        let age = now.saturating_duration_since(*at);
        if age > self.stale_after {
            return Err(Error::Stale {
                topic: self.topic.clone(),
                what: "image",
                age_ms: age.as_secs_f64() * 1e3,
                limit_ms: self.stale_after.as_secs_f64() * 1e3,
            });
        }
        frame.take().transpose()
    }

    /// Waits up to `timeout` for a frame (start-up), then returns it as `latest_frame` would.
    pub fn wait_for_frame(&self, timeout: Duration) -> Result<Frame> {
        let deadline = Instant::now() + timeout;
        loop {
            let ready = self
                .state
                .lock()
                .unwrap_or_else(PoisonError::into_inner)
                .newest
                .as_ref()
                .is_some_and(|(frame, _)| frame.is_some());
            if ready || Instant::now() >= deadline {
                return match self.latest_frame()? {
                    Some(frame) => Ok(frame),
                    None => Err(Error::NoMessage {
                        topic: self.topic.clone(),
                        what: "image",
                        waited_ms: u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX),
                        domain_id: self.domain_id,
                    }),
                };
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// The newest message when `latest_frame` has not returned it yet: its frame's stamp, or
    /// why it did not decode (for a publisher in this process waiting for its frame to come
    /// through).
    pub fn pending(&self) -> Option<Result<f64>> {
        let state = self.state.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(fault) = &state.fault {
            return Some(Err(fault.clone()));
        }
        match &state.newest {
            Some((Some(frame), _)) => {
                Some(frame.as_ref().map(|f| f.stamp_secs).map_err(Clone::clone))
            }
            _ => None,
        }
    }

    /// How long ago the newest image message arrived (`None` before the first).
    pub fn newest_age(&self) -> Option<Duration> {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .newest
            .as_ref()
            .map(|(_, at)| at.elapsed())
    }

    /// Image messages received so far (malformed ones included).
    pub fn frames_received(&self) -> u64 {
        self.state
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .received
    }

    /// The ROS topic.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

impl Camera for RosCamera {
    fn intrinsics(&self) -> Intrinsics {
        self.intrinsics
    }

    fn distortion(&self) -> Option<Distortion> {
        self.distortion
    }

    fn latest_frame(&mut self) -> hvs_control::Result<Option<Frame>> {
        let frame = RosCamera::latest_frame(self)
            .map_err(|e| e.fault(hvs_control::DeviceKind::Camera, "ROS 2 camera"))?;
        Ok(frame.map(|mut f| {
            f.stamp_secs -= self.epoch_unix_secs;
            f
        }))
    }

    fn newest_frame_age_secs(&self, _now_secs: f64) -> Option<f64> {
        self.newest_age().map(|a| a.as_secs_f64())
    }

    fn set_epoch(&mut self, epoch: Instant) {
        self.epoch_unix_secs = crate::ros2::msg::unix_time_secs() - epoch.elapsed().as_secs_f64();
    }

    fn driver(&self) -> String {
        format!("ROS 2 camera {}", self.topic)
    }
}

/// Topic, QoS and frame of an [`ImagePublisher`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImagePublisherConfig {
    /// The topic (default: `"image_raw"`).
    pub topic: String,
    /// The QoS (default: [`Qos::SENSOR_DATA`], as camera drivers publish).
    pub qos: Qos,
    /// `header.frame_id` (default: `"camera_optical_frame"`).
    pub frame_id: String,
}

impl Default for ImagePublisherConfig {
    fn default() -> Self {
        Self {
            topic: "image_raw".into(),
            qos: Qos::SENSOR_DATA,
            frame_id: "camera_optical_frame".into(),
        }
    }
}

/// Publishes images as a camera driver would (an emulator's rendered frames).
#[derive(Debug)]
pub struct ImagePublisher {
    publisher: Publisher<Image>,
    frame_id: String,
}

impl ImagePublisher {
    /// The publisher.
    pub fn new(node: &RosNode, config: &ImagePublisherConfig) -> Result<Self> {
        Ok(Self {
            publisher: node.publisher(&config.topic, &config.qos)?,
            frame_id: config.frame_id.clone(),
        })
    }

    fn header(&self, stamp_secs: f64) -> Header {
        Header {
            stamp: Time::from_secs(stamp_secs),
            frame_id: self.frame_id.clone(),
        }
    }

    /// Publishes a grey image as `mono8`, stamped `stamp_secs`.
    pub fn publish_gray(&self, image: &GrayImage, stamp_secs: f64) -> Result<()> {
        self.publisher
            .publish(encode_gray(image, self.header(stamp_secs)))
    }

    /// Publishes a colour image in `encoding`, stamped `stamp_secs`.
    pub fn publish_rgb(&self, image: &RgbImage, encoding: Encoding, stamp_secs: f64) -> Result<()> {
        let msg = encode_rgb(image, encoding, self.header(stamp_secs)).map_err(|source| {
            Error::Image {
                topic: self.publisher.topic().to_owned(),
                source,
            }
        })?;
        self.publisher.publish(msg)
    }

    /// Publishes `message` as it is (tests send malformed ones).
    pub fn publish(&self, message: Image) -> Result<()> {
        self.publisher.publish(message)
    }

    /// The ROS topic.
    pub fn topic(&self) -> &str {
        self.publisher.topic()
    }
}
