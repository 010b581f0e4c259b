//! The UR controller's Dashboard server (TCP 29999): one text line per command, one line per
//! answer, after a welcome line. [`DashboardClient`] reads the controller's state as the
//! pendant shows it (robot mode, safety status, Remote Control, the program) and, when asked,
//! powers the arm on, releases its brakes and unlocks a protective stop.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use super::modes::{RobotMode, SafetyMode};
use crate::error::{Error, Result};
use crate::rtde::connect_tcp;

/// The Dashboard server's port.
pub const DASHBOARD_PORT: u16 = 29999;

/// The line a Dashboard server greets with.
pub const WELCOME: &str = "Connected: Universal Robots Dashboard Server";

/// What the Dashboard server says of the controller.
#[derive(Debug, Clone, PartialEq)]
pub struct DashboardStatus {
    /// `PolyscopeVersion`'s answer (`URSoftware 5.11.6.108249 (Jan 01 2024)`).
    pub polyscope: String,
    /// `robotmode`.
    pub robot_mode: RobotMode,
    /// `safetystatus`.
    pub safety_status: SafetyMode,
    /// `is in remote control` (e-Series); `None` where the controller has no such command
    /// (CB3: it has no local/remote switch).
    pub remote_control: Option<bool>,
    /// `programState` (`STOPPED <unnamed>`, `PLAYING hvs.urp`).
    pub program_state: String,
    /// `get loaded program` (`None`: no program loaded).
    pub loaded_program: Option<String>,
}

/// A connection to the Dashboard server.
#[derive(Debug)]
pub struct DashboardClient {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    peer: String,
    timeout: Duration,
}

impl DashboardClient {
    /// Connects to `host:port` and reads the welcome line; every wait at most `timeout`.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self> {
        let (stream, addr) = connect_tcp("UR Dashboard server", host, port, timeout)?;
        let peer = addr.to_string();
        stream
            .set_read_timeout(Some(timeout))
            .and_then(|()| stream.set_write_timeout(Some(timeout)))
            .map_err(|e| Error::io("setting up the Dashboard socket", &e))?;
        let writer = stream
            .try_clone()
            .map_err(|e| Error::io("setting up the Dashboard socket", &e))?;
        let mut client = Self {
            reader: BufReader::new(stream),
            writer,
            peer,
            timeout,
        };
        let welcome = client.read_line("the welcome line")?;
        if !welcome.starts_with(WELCOME) {
            return Err(Error::Dashboard {
                peer: client.peer.clone(),
                message: format!(
                    "greeted with `{welcome}`, not `{WELCOME}`: is this the Dashboard server's \
                     port?"
                ),
            });
        }
        Ok(client)
    }

    fn read_line(&mut self, waiting_for: &'static str) -> Result<String> {
        let mut line = String::new();
        match self.reader.read_line(&mut line) {
            Ok(0) => Err(Error::ConnectionLost {
                peer: self.peer.clone(),
                during: waiting_for,
                reason: "the Dashboard server closed the connection".into(),
            }),
            Ok(_) => Ok(line.trim().to_owned()),
            Err(e) if crate::error::timed_out(&e) => Err(Error::ReadTimeout {
                peer: self.peer.clone(),
                waiting_for,
                timeout_ms: self.timeout.as_millis() as u64,
            }),
            Err(e) => Err(Error::ConnectionLost {
                peer: self.peer.clone(),
                during: waiting_for,
                reason: e.to_string(),
            }),
        }
    }

    fn unexpected(&self, command: &str, answer: &str) -> Error {
        Error::Dashboard {
            peer: self.peer.clone(),
            message: format!("`{command}` answered `{answer}`"),
        }
    }

    /// Sends `command` and returns its one-line answer.
    pub fn request(&mut self, command: &str) -> Result<String> {
        self.writer
            .write_all(format!("{command}\n").as_bytes())
            .map_err(|e| Error::ConnectionLost {
                peer: self.peer.clone(),
                during: "sending a Dashboard command",
                reason: e.to_string(),
            })?;
        self.read_line("a Dashboard answer")
    }

    /// `robotmode`.
    pub fn robot_mode(&mut self) -> Result<RobotMode> {
        let answer = self.request("robotmode")?;
        answer
            .strip_prefix("Robotmode: ")
            .and_then(RobotMode::from_name)
            .ok_or_else(|| self.unexpected("robotmode", &answer))
    }

    /// `safetystatus` (`safetymode` on controllers older than it: CB3 before 3.11).
    pub fn safety_status(&mut self) -> Result<SafetyMode> {
        let mut answer = self.request("safetystatus")?;
        let mut prefix = "Safetystatus: ";
        if answer.starts_with("could not understand") {
            answer = self.request("safetymode")?;
            prefix = "Safetymode: ";
        }
        answer
            .strip_prefix(prefix)
            .and_then(SafetyMode::from_name)
            .ok_or_else(|| self.unexpected("safetystatus", &answer))
    }

    /// `is in remote control`: `None` where the controller does not know the command (CB3).
    pub fn remote_control(&mut self) -> Result<Option<bool>> {
        let answer = self.request("is in remote control")?;
        match answer.as_str() {
            "true" => Ok(Some(true)),
            "false" => Ok(Some(false)),
            a if a.starts_with("could not understand") => Ok(None),
            a => Err(self.unexpected("is in remote control", a)),
        }
    }

    /// Everything [`DashboardStatus`] holds.
    pub fn status(&mut self) -> Result<DashboardStatus> {
        let polyscope = self.request("PolyscopeVersion")?;
        let robot_mode = self.robot_mode()?;
        let safety_status = self.safety_status()?;
        let remote_control = self.remote_control()?;
        let program_state = self.request("programState")?;
        let loaded = self.request("get loaded program")?;
        let loaded_program = loaded.strip_prefix("Loaded program: ").map(str::to_owned);
        Ok(DashboardStatus {
            polyscope,
            robot_mode,
            safety_status,
            remote_control,
            program_state,
            loaded_program,
        })
    }

    /// Sends `command`, checks its answer starts with `expected`, then polls `robotmode` every
    /// 100 ms until it is `until` (at most `timeout`).
    fn command_until(
        &mut self,
        command: &str,
        expected: &str,
        until: RobotMode,
        timeout: Duration,
    ) -> Result<()> {
        let answer = self.request(command)?;
        if !answer.starts_with(expected) {
            return Err(self.unexpected(command, &answer));
        }
        let deadline = Instant::now() + timeout;
        loop {
            let mode = self.robot_mode()?;
            if mode == until {
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(Error::Dashboard {
                    peer: self.peer.clone(),
                    message: format!(
                        "after `{command}` the arm was still {} after {:.0} s, not {}",
                        mode.name(),
                        timeout.as_secs_f64(),
                        until.name()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    /// Powers the arm on and releases its brakes (the arm moves slightly as they release),
    /// waiting for robot mode `RUNNING`; returns how long it took.
    pub fn power_on(&mut self, timeout: Duration) -> Result<Duration> {
        let started = Instant::now();
        let mode = self.robot_mode()?;
        if matches!(mode, RobotMode::PowerOff | RobotMode::PowerOn) {
            self.command_until("power on", "Powering on", RobotMode::Idle, timeout)?;
        }
        if self.robot_mode()? != RobotMode::Running {
            self.command_until(
                "brake release",
                "Brake releasing",
                RobotMode::Running,
                timeout,
            )?;
        }
        Ok(started.elapsed())
    }

    /// Closes the safety pop-up and unlocks a protective stop (the controller refuses for 5 s
    /// after the stop; this retries until `timeout`), waiting for safety status `NORMAL`.
    pub fn unlock_protective_stop(&mut self, timeout: Duration) -> Result<()> {
        let deadline = Instant::now() + timeout;
        let answer = self.request("close safety popup")?;
        if !answer.starts_with("closing safety popup") {
            return Err(self.unexpected("close safety popup", &answer));
        }
        loop {
            let answer = self.request("unlock protective stop")?;
            if answer.starts_with("Protective stop releasing") {
                break;
            }
            if !answer.starts_with("Cannot unlock protective stop") || Instant::now() >= deadline {
                return Err(self.unexpected("unlock protective stop", &answer));
            }
            std::thread::sleep(Duration::from_millis(250));
        }
        loop {
            let status = self.safety_status()?;
            if status == SafetyMode::Normal {
                return Ok(());
            }
            if Instant::now() >= deadline {
                return Err(Error::Dashboard {
                    peer: self.peer.clone(),
                    message: format!(
                        "the protective stop was unlocked, but the safety status is still {}",
                        status.name()
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}
