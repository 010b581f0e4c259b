//! The ROS 2 messages hvs sends and receives, laid out field by field as their `.msg` files
//! (Jazzy), so that serde + CDR (XCDR1, what ROS 2's DDS middlewares use) gives the same bytes
//! as `rclcpp`: `builtin_interfaces/Time`, `std_msgs/Header`, `geometry_msgs/Twist` (and the
//! parts of `Odometry`), `nav_msgs/Odometry`, `sensor_msgs/Image`.
//!
//! On the wire a ROS 2 type `pkg/msg/Name` is the DDS type `pkg::msg::dds_::Name_`
//! ([`RosMessage::dds_type_name`]) and a topic `/name` the DDS topic `rt/name`.

use std::fmt;

use hvs_control::kinematics::BasePose;
use serde::de::{self, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// A message type: its ROS 2 package and name.
pub trait RosMessage {
    /// The package (`"geometry_msgs"`).
    const PACKAGE: &'static str;
    /// The type name (`"Twist"`).
    const NAME: &'static str;

    /// The DDS type name, `geometry_msgs::msg::dds_::Twist_`.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// `builtin_interfaces/Time`: seconds and nanoseconds (of the Unix epoch, or of a simulator's
/// clock).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// The time `secs` (rounded to the nanosecond; saturated to the `i32` seconds range; zero
    /// for a non-finite value).
    pub fn from_secs(secs: f64) -> Self {
        if !secs.is_finite() {
            return Self::default();
        }
        let secs = secs.clamp(f64::from(i32::MIN), f64::from(i32::MAX));
        let whole = secs.floor();
        // In range by the clamp above; the cast cannot wrap.
        #[allow(clippy::cast_possible_truncation)]
        let (mut sec, mut nanosec) = (whole as i64, ((secs - whole) * 1e9).round() as i64);
        if nanosec >= 1_000_000_000 {
            sec += 1;
            nanosec -= 1_000_000_000;
        }
        Self {
            sec: i32::try_from(sec).unwrap_or(i32::MAX),
            nanosec: u32::try_from(nanosec).unwrap_or(0),
        }
    }

    /// The time in seconds.
    pub fn as_secs(&self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }

    /// The system clock now (Unix time).
    pub fn now() -> Self {
        Self::from_secs(unix_time_secs())
    }
}

/// The system clock (s since the Unix epoch; 0 if the clock is before it).
pub fn unix_time_secs() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// When the data was taken.
    pub stamp: Time,
    /// The frame the data is in.
    pub frame_id: String,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Twist`: what `cmd_vel` carries. A differential base reads `linear.x` (v,
/// m/s) and `angular.z` (ω, rad/s) and ignores the rest.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vector3,
    /// Angular velocity (rad/s).
    pub angular: Vector3,
}

impl RosMessage for Twist {
    const PACKAGE: &'static str = "geometry_msgs";
    const NAME: &'static str = "Twist";
}

impl Twist {
    /// The planar twist of a differential base: `linear.x = v`, `angular.z = omega`.
    pub fn planar(v: f64, omega: f64) -> Self {
        Self {
            linear: Vector3 {
                x: v,
                y: 0.0,
                z: 0.0,
            },
            angular: Vector3 {
                x: 0.0,
                y: 0.0,
                z: omega,
            },
        }
    }
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity, as the `.msg` default (`w = 1`).
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// A turn by `yaw` (rad) about z.
    pub fn from_yaw(yaw: f64) -> Self {
        let (s, c) = (0.5 * yaw).sin_cos();
        Self {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }

    /// The yaw (rad, in (-π, π]) of this rotation: the heading of its x axis projected on the
    /// ground plane. Any norm is accepted (the formula is scale-free); `None` for a
    /// quaternion of (nearly) zero norm or with non-finite entries.
    pub fn yaw(&self) -> Option<f64> {
        let Self { x, y, z, w } = *self;
        let n2 = x * x + y * y + z * z + w * w;
        if !n2.is_finite() || n2 < 1e-12 {
            return None;
        }
        Some((2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z))
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

/// A row-major 6x6 covariance, `float64[36]` (a CDR fixed array: no length on the wire).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Self([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let mut t = serializer.serialize_tuple(36)?;
        for x in &self.0 {
            t.serialize_element(x)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("36 float64")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut c = [0.0; 36];
                for (i, x) in c.iter_mut().enumerate() {
                    *x = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(c))
            }
        }
        deserializer.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Its covariance (x, y, z, rotation about x, y, z).
    pub covariance: Covariance,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Its covariance.
    pub covariance: Covariance,
}

/// `nav_msgs/Odometry`: the pose in `header.frame_id` (`odom`), the twist in
/// `child_frame_id` (`base_link`), as `diff_drive_controller` publishes them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and the pose's frame.
    pub header: Header,
    /// The twist's frame (the base).
    pub child_frame_id: String,
    /// Pose in the odometry frame.
    pub pose: PoseWithCovariance,
    /// Twist in the base frame.
    pub twist: TwistWithCovariance,
}

impl RosMessage for Odometry {
    const PACKAGE: &'static str = "nav_msgs";
    const NAME: &'static str = "Odometry";
}

impl Odometry {
    /// The odometry of a planar base at `pose` moving at `(v, omega)`, stamped `stamp_secs`,
    /// in frame `odom` with child frame `base_link`.
    pub fn planar(stamp_secs: f64, pose: BasePose, v: f64, omega: f64) -> Self {
        Self {
            header: Header {
                stamp: Time::from_secs(stamp_secs),
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Point {
                        x: pose.x,
                        y: pose.y,
                        z: 0.0,
                    },
                    orientation: Quaternion::from_yaw(pose.alpha),
                },
                covariance: Covariance::default(),
            },
            twist: TwistWithCovariance {
                twist: Twist::planar(v, omega),
                covariance: Covariance::default(),
            },
        }
    }
}

/// `sensor_msgs/Image`'s pixel bytes, `uint8[]`: a CDR sequence (u32 length, then the bytes),
/// written and read as one block rather than byte by byte.
#[derive(Clone, Default, PartialEq, Eq)]
pub struct ImageData(pub Vec<u8>);

impl fmt::Debug for ImageData {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ImageData({} bytes)", self.0.len())
    }
}

impl Serialize for ImageData {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(&self.0)
    }
}

impl<'de> Deserialize<'de> for ImageData {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = ImageData;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a byte sequence")
            }
            fn visit_bytes<E: de::Error>(self, v: &[u8]) -> Result<ImageData, E> {
                Ok(ImageData(v.to_vec()))
            }
            fn visit_byte_buf<E: de::Error>(self, v: Vec<u8>) -> Result<ImageData, E> {
                Ok(ImageData(v))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<ImageData, A::Error> {
                let mut v = Vec::with_capacity(seq.size_hint().unwrap_or(0).min(1 << 20));
                while let Some(b) = seq.next_element()? {
                    v.push(b);
                }
                Ok(ImageData(v))
            }
        }
        deserializer.deserialize_byte_buf(V)
    }
}

/// `sensor_msgs/Image`: rows of `step` bytes, `height` of them, pixels as `encoding` says.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Image {
    /// Stamp (the exposure) and the camera's optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel layout (`rgb8`, `mono8`, ...; see [`super::Encoding`]).
    pub encoding: String,
    /// Byte order of multi-byte pixels (unused by the 8-bit encodings read here).
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: ImageData,
}

impl RosMessage for Image {
    const PACKAGE: &'static str = "sensor_msgs";
    const NAME: &'static str = "Image";
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use byteorder::LittleEndian;
    use rustdds::cdr_encoding::{from_bytes, to_vec};

    use super::*;

    fn round_trip<T: Serialize + for<'de> Deserialize<'de> + PartialEq + fmt::Debug>(
        value: &T,
    ) -> Vec<u8> {
        let bytes = to_vec::<T, LittleEndian>(value).unwrap();
        let (back, used) = from_bytes::<T, LittleEndian>(&bytes).unwrap();
        assert_eq!(&back, value);
        assert_eq!(used, bytes.len());
        bytes
    }

    #[test]
    fn type_names_are_the_dds_mangled_ros_names() {
        assert_eq!(Twist::dds_type_name(), "geometry_msgs::msg::dds_::Twist_");
        assert_eq!(Odometry::dds_type_name(), "nav_msgs::msg::dds_::Odometry_");
        assert_eq!(Image::dds_type_name(), "sensor_msgs::msg::dds_::Image_");
    }

    #[test]
    fn twist_is_six_little_endian_doubles() {
        let bytes = round_trip(&Twist::planar(0.25, -1.5));
        let mut expected = Vec::new();
        for x in [0.25f64, 0.0, 0.0, 0.0, 0.0, -1.5] {
            expected.extend_from_slice(&x.to_le_bytes());
        }
        assert_eq!(bytes, expected);
    }

    #[test]
    fn image_bytes_match_a_hand_built_fixture() {
        let image = Image {
            header: Header {
                stamp: Time { sec: 7, nanosec: 9 },
                frame_id: "cam".into(),
            },
            height: 2,
            width: 3,
            encoding: "mono8".into(),
            is_bigendian: 0,
            step: 3,
            data: ImageData(vec![1, 2, 3, 4, 5, 6]),
        };
        let bytes = round_trip(&image);
        #[rustfmt::skip]
        let expected: Vec<u8> = vec![
            7, 0, 0, 0, 9, 0, 0, 0,             // stamp
            4, 0, 0, 0, b'c', b'a', b'm', 0,    // frame_id, with its NUL
            2, 0, 0, 0, 3, 0, 0, 0,             // height, width
            6, 0, 0, 0, b'm', b'o', b'n', b'o', b'8', 0, // encoding
            0,                                  // is_bigendian
            0,                                  // padding to 4 for step
            3, 0, 0, 0,                         // step
            6, 0, 0, 0, 1, 2, 3, 4, 5, 6,       // data
        ];
        assert_eq!(bytes, expected);
    }

    #[test]
    fn odometry_has_its_fixed_size_and_fields_in_order() {
        let odom = Odometry::planar(12.5, BasePose::new(1.0, -2.0, 0.5), 0.3, -0.2);
        let bytes = round_trip(&odom);
        // stamp 8, "odom" 4+5 -> 17, pad to 20, "base_link" 4+10 -> 34, pad to 40, pose 56,
        // covariance 288, twist 48, covariance 288.
        assert_eq!(bytes.len(), 40 + 56 + 288 + 48 + 288);
        let f64_at = |at: usize| f64::from_le_bytes(bytes[at..at + 8].try_into().unwrap());
        assert_eq!((f64_at(40), f64_at(48)), (1.0, -2.0));
        let (s, c) = 0.25f64.sin_cos();
        assert_eq!((f64_at(80), f64_at(88)), (s, c)); // quaternion z, w
        assert_eq!(f64_at(40 + 56 + 288), 0.3); // twist.linear.x
        assert_eq!(f64_at(40 + 56 + 288 + 40), -0.2); // twist.angular.z
    }

    #[test]
    fn truncated_and_garbage_bytes_are_errors() {
        let image = Image {
            encoding: "rgb8".into(),
            data: ImageData(vec![0; 12]),
            ..Image::default()
        };
        let bytes = to_vec::<Image, LittleEndian>(&image).unwrap();
        for cut in 0..bytes.len() {
            assert!(
                from_bytes::<Image, LittleEndian>(&bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        // A data length far beyond the buffer.
        let mut big = bytes.clone();
        let n = big.len();
        big[n - 16..n - 12].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(from_bytes::<Image, LittleEndian>(&big).is_err());
    }

    #[test]
    fn time_splits_seconds_and_yaw_survives_the_quaternion() {
        assert_eq!(
            Time::from_secs(3.25),
            Time {
                sec: 3,
                nanosec: 250_000_000
            }
        );
        assert_eq!(
            Time::from_secs(-0.5),
            Time {
                sec: -1,
                nanosec: 500_000_000
            }
        );
        assert_eq!(Time::from_secs(1.999_999_999_9).nanosec, 0);
        assert_eq!(Time::from_secs(f64::NAN), Time::default());
        assert!((Time::from_secs(1234.5678).as_secs() - 1234.5678).abs() < 1e-6);
        for yaw in [-3.0, -1.0, 0.0, 0.4, 2.0, 3.1] {
            let q = Quaternion::from_yaw(yaw);
            assert!((q.yaw().unwrap() - yaw).abs() < 1e-12, "{yaw}");
            let scaled = Quaternion {
                x: 0.0,
                y: 0.0,
                z: 3.0 * q.z,
                w: 3.0 * q.w,
            };
            assert!((scaled.yaw().unwrap() - yaw).abs() < 1e-12, "{yaw}");
        }
        let zero = Quaternion {
            w: 0.0,
            ..Quaternion::default()
        };
        assert_eq!(zero.yaw(), None);
    }
}
