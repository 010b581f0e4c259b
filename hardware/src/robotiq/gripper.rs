//! [`RobotiqGripper`]: a Robotiq 2F-85, 2F-140 or Hand-E through the Robotiq URCap's socket on
//! the UR controller (port 63352), as an [`hvs_control::robot::Gripper`].

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::{Mutex, PoisonError};
use std::time::{Duration, Instant};

use hvs_control::robot::{Gripper, GripperState};
use hvs_control::{DeviceFault, DeviceKind, FaultKind};

use super::protocol::{Command, ObjectStatus, Status, Var, fault_meaning, parse_get_reply};
use crate::error::{Error, Result};
use crate::rtde::connect_tcp;

/// The URCap's port.
pub const ROBOTIQ_PORT: u16 = 63352;

/// The driver's name in faults.
const DRIVER: &str = "Robotiq gripper";

/// A Robotiq gripper model: what its 0-255 position means in metres.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotiqModel {
    /// 2F-85: 85 mm stroke.
    TwoF85,
    /// 2F-140: 140 mm stroke.
    TwoF140,
    /// Hand-E: 50 mm stroke.
    HandE,
}

impl RobotiqModel {
    /// Every model.
    pub const ALL: [Self; 3] = [Self::TwoF85, Self::TwoF140, Self::HandE];

    /// Its name in robot.toml (`2f-85`, `2f-140`, `hand-e`).
    pub fn name(self) -> &'static str {
        match self {
            Self::TwoF85 => "2f-85",
            Self::TwoF140 => "2f-140",
            Self::HandE => "hand-e",
        }
    }

    /// Its name as Robotiq writes it (`2F-85`, `2F-140`, `Hand-E`).
    pub fn product(self) -> &'static str {
        match self {
            Self::TwoF85 => "2F-85",
            Self::TwoF140 => "2F-140",
            Self::HandE => "Hand-E",
        }
    }

    /// The model of a robot.toml name (case ignored: `2F-85` too).
    pub fn parse(name: &str) -> Option<Self> {
        let name = name.to_ascii_lowercase();
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The fingers' stroke: the opening at position 0 (m).
    pub fn stroke_m(self) -> f64 {
        match self {
            Self::TwoF85 => 0.085,
            Self::TwoF140 => 0.140,
            Self::HandE => 0.050,
        }
    }

    /// The opening at `position` (m): the URCap's linear scale, the stroke at 0, closed at 255.
    pub fn opening_m(self, position: u8) -> f64 {
        self.stroke_m() * (1.0 - f64::from(position) / 255.0)
    }
}

/// How the driver connects and moves the fingers.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotiqConfig {
    /// The UR controller running the Robotiq URCap.
    pub host: String,
    /// The URCap's port (default: 63352).
    pub port: u16,
    /// The gripper (default: 2F-85).
    pub model: RobotiqModel,
    /// Finger speed, 0 (slowest) to 255 (fastest) (default: 255).
    pub speed: u8,
    /// Grip force, 0 (least) to 255 (most) (default: 100).
    pub force: u8,
    /// Longest wait for a connection or a reply (default: 1 s).
    pub reply_timeout: Duration,
    /// Longest wait for the activation (its full stroke) (default: 10 s).
    pub activation_timeout: Duration,
    /// Whether `connect` activates a gripper that is not active yet (default: true; a dry run
    /// moves nothing, so it connects with false and only reads the status).
    pub activate: bool,
}

impl RobotiqConfig {
    /// Defaults for the URCap on `host`.
    pub fn new(host: impl Into<String>) -> Self {
        Self {
            host: host.into(),
            port: ROBOTIQ_PORT,
            model: RobotiqModel::TwoF85,
            speed: 255,
            force: 100,
            reply_timeout: Duration::from_secs(1),
            activation_timeout: Duration::from_secs(10),
            activate: true,
        }
    }
}

/// What the gripper reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RobotiqReading {
    /// Its status.
    pub status: Option<Status>,
    /// The fingers' position (0 open, 255 closed).
    pub position: u8,
    /// The position last requested.
    pub requested: u8,
    /// What the motion found.
    pub object: Option<ObjectStatus>,
    /// The fault code (0: none).
    pub fault: u8,
}

/// A Robotiq gripper through the URCap's socket. `connect` activates it (it makes a full
/// stroke, open and close, then opens); `command_gripper` starts a move to fully closed or open
/// at the configured speed and force and returns at once; `gripper_state` reads the position
/// (as an opening in metres, the model's linear scale) and the object detection: something is
/// held when the fingers stopped on an object while closing (`OBJ` 2), nothing when they
/// reached the position asked for (`OBJ` 3), unknown while they move. A fault code (`FLT`) is
/// a [`hvs_control::Error::Device`] fault of the gripper.
#[derive(Debug)]
pub struct RobotiqGripper {
    link: Mutex<Link>,
    config: RobotiqConfig,
    peer: String,
    closing: Mutex<bool>,
    activation: Duration,
}

/// The connection.
#[derive(Debug)]
struct Link {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
}

impl RobotiqGripper {
    /// Connects to the URCap and, unless it is active already or `config.activate` is false,
    /// activates the gripper (it moves: a full stroke).
    pub fn connect(config: RobotiqConfig) -> Result<Self> {
        let (stream, socket) = connect_tcp(
            "Robotiq URCap",
            &config.host,
            config.port,
            config.reply_timeout,
        )?;
        let addr = socket.to_string();
        stream
            .set_read_timeout(Some(config.reply_timeout))
            .and_then(|()| stream.set_write_timeout(Some(config.reply_timeout)))
            .map_err(|e| Error::io("setting up the Robotiq socket", &e))?;
        let writer = stream
            .try_clone()
            .map_err(|e| Error::io("setting up the Robotiq socket", &e))?;
        let mut gripper = Self {
            link: Mutex::new(Link {
                reader: BufReader::new(stream),
                writer,
            }),
            config,
            peer: addr,
            closing: Mutex::new(false),
            activation: Duration::ZERO,
        };
        if gripper.config.activate {
            gripper.activation = gripper.activate()?;
        } else {
            gripper.fault_check()?;
        }
        Ok(gripper)
    }

    /// Whether the gripper reports itself active (`STA` 3).
    pub fn is_active(&self) -> Result<bool> {
        Ok(Status::of(self.get(Var::Sta)?) == Some(Status::Active))
    }

    /// How long the activation took at connect (zero when it was active already or not
    /// activated).
    pub fn activation(&self) -> Duration {
        self.activation
    }

    /// The configuration.
    pub fn config(&self) -> &RobotiqConfig {
        &self.config
    }

    /// Sends one command and reads its one-line reply.
    fn exchange(&self, command: Command) -> Result<String> {
        let mut link = self.link.lock().unwrap_or_else(PoisonError::into_inner);
        let line = format!("{}\n", command.line());
        link.writer
            .write_all(line.as_bytes())
            .map_err(|e| self.lost(&e, "sending"))?;
        let mut reply = String::new();
        let n = link
            .reader
            .read_line(&mut reply)
            .map_err(|e| self.lost(&e, "waiting for a reply"))?;
        if n == 0 {
            return Err(Error::ConnectionLost {
                peer: self.peer.clone(),
                during: "waiting for a reply",
                reason: "the URCap closed the connection".into(),
            });
        }
        Ok(reply.trim().to_owned())
    }

    fn lost(&self, e: &std::io::Error, during: &'static str) -> Error {
        if crate::error::timed_out(e) {
            Error::ReadTimeout {
                peer: self.peer.clone(),
                waiting_for: "a Robotiq reply",
                timeout_ms: self.config.reply_timeout.as_millis() as u64,
            }
        } else {
            Error::ConnectionLost {
                peer: self.peer.clone(),
                during,
                reason: e.to_string(),
            }
        }
    }

    /// Reads a variable.
    pub fn get(&self, var: Var) -> Result<u8> {
        let reply = self.exchange(Command::Get(var))?;
        parse_get_reply(var, &reply).map_err(|message| Error::GripperReply {
            peer: self.peer.clone(),
            message,
        })
    }

    /// Writes a variable.
    pub fn set(&self, var: Var, value: u8) -> Result<()> {
        let reply = self.exchange(Command::Set(var, value))?;
        if reply == "ack" {
            Ok(())
        } else {
            Err(Error::GripperReply {
                peer: self.peer.clone(),
                message: format!("SET {} {value} answered `{reply}`, not `ack`", var.name()),
            })
        }
    }

    /// Resets and activates the gripper, waiting until it is active; returns how long it took.
    pub fn activate(&self) -> Result<Duration> {
        let started = Instant::now();
        let deadline = started + self.config.activation_timeout;
        let poll = Duration::from_millis(20);
        if Status::of(self.get(Var::Sta)?) != Some(Status::Active) {
            loop {
                self.set(Var::Act, 0)?;
                self.set(Var::Atr, 0)?;
                if self.get(Var::Act)? == 0
                    && Status::of(self.get(Var::Sta)?) == Some(Status::Reset)
                {
                    break;
                }
                if Instant::now() >= deadline {
                    return Err(self.not_active("the reset"));
                }
                std::thread::sleep(poll);
            }
            self.set(Var::Act, 1)?;
            while !(self.get(Var::Act)? == 1
                && Status::of(self.get(Var::Sta)?) == Some(Status::Active))
            {
                if Instant::now() >= deadline {
                    return Err(self.not_active("the activation"));
                }
                std::thread::sleep(poll);
            }
        }
        self.fault_check()?;
        Ok(started.elapsed())
    }

    fn not_active(&self, what: &str) -> Error {
        Error::GripperReply {
            peer: self.peer.clone(),
            message: format!(
                "{what} did not complete within {:.0} s (is the gripper connected to the \
                 controller's tool flange, and the Robotiq URCap installed?)",
                self.config.activation_timeout.as_secs_f64()
            ),
        }
    }

    /// An error when the gripper reports a fault.
    fn fault_check(&self) -> Result<()> {
        let code = self.get(Var::Flt)?;
        match fault_meaning(code) {
            None => Ok(()),
            Some(meaning) => Err(Error::GripperFault { code, meaning }),
        }
    }

    /// Starts a move to `position` (0 open, 255 closed) at the configured speed and force.
    pub fn go_to(&self, position: u8) -> Result<()> {
        self.set(Var::Pos, position)?;
        self.set(Var::Spe, self.config.speed)?;
        self.set(Var::For, self.config.force)?;
        self.set(Var::Gto, 1)
    }

    /// What the gripper reports now.
    pub fn reading(&self) -> Result<RobotiqReading> {
        Ok(RobotiqReading {
            status: Status::of(self.get(Var::Sta)?),
            position: self.get(Var::Pos)?,
            requested: self.get(Var::Pre)?,
            object: ObjectStatus::of(self.get(Var::Obj)?),
            fault: self.get(Var::Flt)?,
        })
    }

    fn to_control(e: &Error) -> hvs_control::Error {
        let kind = match e {
            Error::GripperFault {
                code: 0x05 | 0x07, ..
            } => FaultKind::NotReady,
            Error::GripperFault { .. } => FaultKind::Other,
            Error::GripperReply { .. } => FaultKind::Protocol,
            other => other.fault_kind(),
        };
        DeviceFault::new(DeviceKind::Gripper, kind, DRIVER, e.to_string()).into()
    }
}

impl Gripper for RobotiqGripper {
    fn command_gripper(&mut self, close: bool) -> hvs_control::Result<()> {
        *self.closing.lock().unwrap_or_else(PoisonError::into_inner) = close;
        self.go_to(if close { 255 } else { 0 })
            .map_err(|e| Self::to_control(&e))
    }

    /// The opening of the model's scale, and the object detection: `Some(true)` stopped on
    /// an object while closing, `Some(false)` at the position asked for (or stopped while
    /// opening), `None` while moving.
    fn gripper_state(&self) -> hvs_control::Result<GripperState> {
        let r = self.reading().map_err(|e| Self::to_control(&e))?;
        if let Some(meaning) = fault_meaning(r.fault) {
            return Err(Self::to_control(&Error::GripperFault {
                code: r.fault,
                meaning,
            }));
        }
        if r.status != Some(Status::Active) {
            return Err(DeviceFault::new(
                DeviceKind::Gripper,
                FaultKind::NotReady,
                DRIVER,
                format!("the gripper is not active (status {:?})", r.status),
            )
            .into());
        }
        let closing = *self.closing.lock().unwrap_or_else(PoisonError::into_inner);
        Ok(GripperState {
            opening_m: self.config.model.opening_m(r.position),
            closing,
            object_detected: match r.object {
                Some(ObjectStatus::StoppedClosing) => Some(true),
                Some(ObjectStatus::AtPosition | ObjectStatus::StoppedOpening) => Some(false),
                Some(ObjectStatus::Moving) | None => None,
            },
        })
    }

    fn driver(&self) -> String {
        format!("Robotiq {} at {}", self.config.model.product(), self.peer)
    }

    fn detects_objects(&self) -> bool {
        true
    }
}
