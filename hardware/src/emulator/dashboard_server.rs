//! The emulated Dashboard server (TCP 29999): the welcome line, then one answer line per command
//! line, with the controller's state machine behind it: power off → (`power on`) power on →
//! idle → (`brake release`) running, a protective stop that can be unlocked 5 s after it began,
//! Remote Control (e-Series) without which nothing that moves the arm is accepted.

use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use super::shared::Shared;
use crate::ur::dashboard::WELCOME;
use crate::ur::{PROGRAM_NAME, RobotMode, SafetyMode};

/// How long powering on (power on → idle) and releasing the brakes (idle → running) take.
const POWER_UP: Duration = Duration::from_millis(500);
/// A protective stop cannot be unlocked sooner than this after it began.
const UNLOCK_AFTER: Duration = Duration::from_secs(5);
/// Longest command line read (bytes).
const MAX_LINE: usize = 4096;

/// Serves one client until it quits, the connection closes or the emulator stops.
pub(super) fn serve(stream: TcpStream, shared: &Shared, model: &str) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    if writeln!(writer, "{WELCOME}").is_err() {
        return;
    }
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !shared.stop.load(Ordering::SeqCst) {
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with('\n') => {
                let command = line.trim().to_owned();
                line.clear();
                let (answer, quit) = answer(shared, &command, model);
                if writeln!(writer, "{answer}").is_err() || quit {
                    return;
                }
            }
            Ok(_) if line.len() > MAX_LINE => return,
            Ok(_) => {}
            Err(e) if crate::error::timed_out(&e) => {}
            Err(_) => return,
        }
    }
}

/// The answer to `command`, and whether the connection then closes.
fn answer(shared: &Shared, command: &str, model: &str) -> (String, bool) {
    let now = Instant::now();
    let mut c = shared.lock();
    let e_series = c.version.major >= 5;
    let local = e_series && !c.remote_control;
    let refused_locally =
        || "Command is not allowed due to the robot being in local control".into();
    let text = match command {
        "PolyscopeVersion" => format!("URSoftware {} (Jan 01 2024)", c.version),
        "robotmode" => format!("Robotmode: {}", c.robot_mode.name()),
        "safetystatus" if e_series || c.version.minor >= 11 => {
            format!("Safetystatus: {}", c.safety_mode.name())
        }
        "safetymode" => format!("Safetymode: {}", c.safety_mode.name()),
        "is in remote control" if e_series => c.remote_control.to_string(),
        "programState" => {
            if c.program_running() {
                format!("PLAYING {PROGRAM_NAME}")
            } else {
                "STOPPED <unnamed>".into()
            }
        }
        "running" => c.program_running().to_string(),
        "get loaded program" => "No program loaded".into(),
        "get robot model" => model.trim_end_matches('e').to_ascii_uppercase(),
        "get serial number" => "20235500001".into(),
        "power on" | "brake release" | "unlock protective stop" | "power off" if local => {
            refused_locally()
        }
        "power on" => {
            if matches!(c.robot_mode, RobotMode::PowerOff) {
                c.set_robot_mode(RobotMode::PowerOn, now);
                c.pending_mode = Some((RobotMode::Idle, now + POWER_UP));
            }
            "Powering on".into()
        }
        "power off" => {
            c.set_robot_mode(RobotMode::PowerOff, now);
            "Powering off".into()
        }
        "brake release" => {
            match c.robot_mode {
                RobotMode::Idle => c.pending_mode = Some((RobotMode::Running, now + POWER_UP)),
                RobotMode::PowerOff | RobotMode::PowerOn => {
                    c.set_robot_mode(RobotMode::PowerOn, now);
                    c.pending_mode = Some((RobotMode::Running, now + 2 * POWER_UP));
                }
                _ => {}
            }
            "Brake releasing".into()
        }
        "close safety popup" => "closing safety popup".into(),
        "close popup" => "closing popup".into(),
        "unlock protective stop" => {
            let since = c
                .protective_stop_at
                .map(|t| now.saturating_duration_since(t));
            if c.safety_mode == SafetyMode::ProtectiveStop
                && since.is_some_and(|s| s < UNLOCK_AFTER)
            {
                "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of \
                 protective stop before unlocking"
                    .into()
            } else {
                if c.safety_mode == SafetyMode::ProtectiveStop {
                    c.set_safety_mode(SafetyMode::Normal, now);
                }
                "Protective stop releasing".into()
            }
        }
        "quit" => return ("Disconnected".into(), true),
        other => format!("could not understand: '{other}'"),
    };
    (text, false)
}
