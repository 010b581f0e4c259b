//! The control program hvs runs on the UR controller, and the register map it shares with
//! the driver.
//!
//! The program reads the command from RTDE input registers each controller cycle and runs
//! `speedj(qd, a, t)` with `t` one controller step (`get_steptime()`, 8 ms on CB3, 2 ms on
//! e-Series), or `stopj(a)` in mode 0. An RTDE watchdog on the sequence register
//! (`rtde_set_watchdog("input_int_register_42", f, "stop")`) stops the program, and with it
//! the arm, when no input package has updated that register for 1/f seconds: the client
//! died, hung or lost the network.
//!
//! # Register map
//!
//! | register | direction | meaning |
//! |----------|-----------|---------|
//! | `input_int_register_42` | client → program | sequence number, +1 every package; the watchdog's variable |
//! | `input_int_register_43` | client → program | mode: 0 stop (`stopj`), 1 joint speeds (`speedj`) |
//! | `input_double_register_41` | client → program | acceleration (rad/s², leading axis); 0 or less: 1.4, above 10: 10 |
//! | `input_double_register_42`..`47` | client → program | joint speeds θ̇1..θ̇6 (rad/s) |
//! | `output_int_register_42` | program → client | the sequence number the program last acted on |
//! | `output_int_register_43` | program → client | program state: 0 never ran, 1 stopped (mode 0), 2 `speedj` |
//!
//! All of them are in the upper half of the general-purpose registers (24..=47), so they do
//! not clash with SDU's ur_rtde `RTDEControlInterface` and `RTDEIOInterface` in their
//! default (lower-range) mode, which use registers 0..=23. They do clash with both in
//! `use_upper_range_registers` mode (24..=47), and with a fieldbus (EtherNet/IP, PROFINET,
//! MODBUS) that claims them; a clash shows as `IN_USE` at set-up.
//! `input_int_register_42`/`43` and `input_double_register_42`..`46` are the ones ur_rtde's
//! `RTDEIOInterface(use_upper_range_registers=True)` can set, which the interop test uses.

use crate::error::{Error, Result};

/// `input_int_register_N` holding the sequence number (the watchdog's variable).
pub const SEQUENCE_REGISTER: usize = 42;
/// `input_int_register_N` holding the mode.
pub const MODE_REGISTER: usize = 43;
/// `input_double_register_N` holding the acceleration.
pub const ACCELERATION_REGISTER: usize = 41;
/// `input_double_register_N` of joint 1's speed; joints 2..6 follow.
pub const FIRST_SPEED_REGISTER: usize = 42;
/// `output_int_register_N` where the program echoes the sequence number it acted on.
pub const SEQUENCE_ECHO_REGISTER: usize = 42;
/// `output_int_register_N` where the program reports its state.
pub const PROGRAM_STATE_REGISTER: usize = 43;

/// Mode 0: stop (`stopj(a)`).
pub const MODE_STOP: i32 = 0;
/// Mode 1: joint speeds (`speedj(qd, a, t)`).
pub const MODE_SPEEDJ: i32 = 1;

/// Program state 1: running, stopped by mode 0.
pub const PROGRAM_STATE_STOPPED: i32 = 1;
/// Program state 2: running `speedj`.
pub const PROGRAM_STATE_SPEEDJ: i32 = 2;

/// The acceleration the program uses when the register holds 0 or less (rad/s²).
pub const DEFAULT_ACCELERATION: f64 = 1.4;
/// The largest acceleration the program uses (rad/s²).
pub const MAX_ACCELERATION: f64 = 10.0;

/// The program's name (its `def` line), by which the emulator recognises it.
pub const PROGRAM_NAME: &str = "hvs_speedj";

/// The program text; `{WATCHDOG_HZ}` is replaced by [`control_program`].
pub const CONTROL_PROGRAM_TEMPLATE: &str = r#"def hvs_speedj():
  # hvs control program (hvs-hardware): joint speeds from RTDE input registers.
  # in:  input_int_register_42 sequence (watchdog), input_int_register_43 mode (0 stop, 1 speedj),
  #      input_double_register_41 acceleration (rad/s^2), input_double_register_42..47 speeds (rad/s)
  # out: output_int_register_42 sequence acted on, output_int_register_43 state (1 stopped, 2 speedj)
  textmsg("hvs_speedj: started")
  rtde_set_watchdog("input_int_register_42", {WATCHDOG_HZ}, "stop")
  dt = get_steptime()
  while True:
    seq = read_input_integer_register(42)
    mode = read_input_integer_register(43)
    a = read_input_float_register(41)
    if a <= 0.0:
      a = 1.4
    end
    if a > 10.0:
      a = 10.0
    end
    write_output_integer_register(42, seq)
    if mode == 1:
      qd = [read_input_float_register(42), read_input_float_register(43), read_input_float_register(44), read_input_float_register(45), read_input_float_register(46), read_input_float_register(47)]
      write_output_integer_register(43, 2)
      speedj(qd, a, dt)
    else:
      write_output_integer_register(43, 1)
      stopj(a)
      sync()
    end
  end
end
"#;

/// The program text for a watchdog of `watchdog_hz` (the arm stops when the sequence
/// register has not been updated for `1 / watchdog_hz` seconds).
pub fn control_program(watchdog_hz: f64) -> Result<String> {
    if !(watchdog_hz.is_finite() && watchdog_hz > 0.0 && watchdog_hz <= 1000.0) {
        return Err(Error::InvalidConfig {
            name: "watchdog frequency",
            reason: format!("{watchdog_hz} Hz is not in (0, 1000]"),
        });
    }
    Ok(CONTROL_PROGRAM_TEMPLATE.replace("{WATCHDOG_HZ}", &format!("{watchdog_hz:.3}")))
}

/// The watchdog a program sets, as found in its text.
#[derive(Debug, Clone, PartialEq)]
pub struct WatchdogSetting {
    /// The input variable watched.
    pub variable: String,
    /// Updates per second expected at least.
    pub min_frequency_hz: f64,
    /// `"ignore"`, `"pause"` (the default) or `"stop"`.
    pub action: String,
}

/// Finds the first `rtde_set_watchdog("name", f, "action")` call in `program`.
pub fn find_watchdog(program: &str) -> Option<WatchdogSetting> {
    let start = program.find("rtde_set_watchdog(")? + "rtde_set_watchdog(".len();
    let args = &program[start..];
    let args = &args[..args.find(')')?];
    let mut parts = args.split(',').map(str::trim);
    let variable = parts.next()?.trim_matches('"').to_owned();
    let min_frequency_hz: f64 = parts.next()?.parse().ok()?;
    let action = parts
        .next()
        .map_or("pause", |a| a.trim_matches('"'))
        .to_ascii_lowercase();
    Some(WatchdogSetting {
        variable,
        min_frequency_hz,
        action,
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_program_reads_the_documented_registers() {
        let text = control_program(10.0).unwrap();
        assert!(text.starts_with(&format!("def {PROGRAM_NAME}():\n")));
        assert!(text.ends_with("end\n"));
        assert!(!text.contains("{WATCHDOG_HZ}"));
        assert!(text.contains(&format!("read_input_integer_register({SEQUENCE_REGISTER})")));
        assert!(text.contains(&format!("read_input_integer_register({MODE_REGISTER})")));
        assert!(text.contains(&format!(
            "read_input_float_register({ACCELERATION_REGISTER})"
        )));
        for j in 0..6 {
            assert!(text.contains(&format!(
                "read_input_float_register({})",
                FIRST_SPEED_REGISTER + j
            )));
        }
        assert!(text.contains(&format!(
            "write_output_integer_register({SEQUENCE_ECHO_REGISTER}, seq)"
        )));
        assert!(text.contains(&format!(
            "write_output_integer_register({PROGRAM_STATE_REGISTER}, {PROGRAM_STATE_SPEEDJ})"
        )));
        assert!(text.contains(&format!("if mode == {MODE_SPEEDJ}:")));
        assert!(text.contains(&format!("a = {DEFAULT_ACCELERATION}")));
        assert!(text.contains(&format!("if a > {MAX_ACCELERATION:.1}:")));
        let watchdog = find_watchdog(&text).unwrap();
        assert_eq!(
            watchdog,
            WatchdogSetting {
                variable: format!("input_int_register_{SEQUENCE_REGISTER}"),
                min_frequency_hz: 10.0,
                action: "stop".into()
            }
        );
        // Balanced blocks: every def/while/if has its end (a URScript syntax error would
        // only show on the controller).
        let opens = text
            .lines()
            .filter(|l| {
                let l = l.trim_start();
                l.starts_with("def ") || l.starts_with("while ") || l.starts_with("if ")
            })
            .count();
        let ends = text.lines().filter(|l| l.trim() == "end").count();
        assert_eq!(opens, ends);
    }

    #[test]
    fn impossible_watchdogs_are_refused() {
        for hz in [0.0, -1.0, f64::NAN, f64::INFINITY, 5000.0] {
            assert!(control_program(hz).is_err(), "{hz}");
        }
    }

    #[test]
    fn watchdog_calls_are_parsed_with_the_default_action() {
        let w = find_watchdog("rtde_set_watchdog(\"input_int_register_0\", 10)").unwrap();
        assert_eq!(w.action, "pause");
        let w =
            find_watchdog("  rtde_set_watchdog( \"input_double_register_3\" , 2.5 , \"STOP\" )")
                .unwrap();
        assert_eq!(
            (w.variable.as_str(), w.min_frequency_hz, w.action.as_str()),
            ("input_double_register_3", 2.5, "stop")
        );
        assert_eq!(find_watchdog("textmsg(1)"), None);
        assert_eq!(
            find_watchdog("rtde_set_watchdog(\"x\", fast, \"stop\")"),
            None
        );
    }
}
