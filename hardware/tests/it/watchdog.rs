//! The controller's RTDE watchdog: a client that goes silent, and a client process that is
//! killed, both leave the arm stopped within the watchdog period (plus the deceleration).

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use hvs_hardware::emulator::{ArmReading, EmulatorEvent, UrEmulator};
use hvs_hardware::rtde::{RtdeClient, Value};
use hvs_hardware::ur::{RuntimeState, UrArm, UrArmConfig, control_program, send_program};

use crate::common::{emulator, poll, rtde_config, serial};

/// The watchdog event of `emulator`, waiting up to `timeout`.
fn watchdog_event(emulator: &UrEmulator, timeout: Duration) -> Option<(Instant, Option<Instant>)> {
    poll(timeout, || {
        emulator.events().into_iter().find_map(|e| match e {
            EmulatorEvent::WatchdogFired {
                at, last_update, ..
            } => Some((at, last_update)),
            _ => None,
        })
    })
}

fn at_rest(r: &ArmReading) -> bool {
    r.qd == [0.0; 6]
}

#[test]
fn a_client_that_stops_sending_is_stopped_by_the_watchdog() {
    let _serial = serial();
    let emulator = emulator();
    let mut client = RtdeClient::connect(&rtde_config(&emulator)).unwrap();
    client.setup_outputs(&["timestamp"], 500.0).unwrap();
    let input = client
        .setup_inputs(&[
            "input_int_register_42",
            "input_int_register_43",
            "input_double_register_41",
            "input_double_register_42",
            "input_double_register_43",
            "input_double_register_44",
            "input_double_register_45",
            "input_double_register_46",
            "input_double_register_47",
        ])
        .unwrap();
    let stream = client.start().unwrap();
    let command = |seq: i32| {
        let mut values = vec![Value::Int32(seq), Value::Int32(1), Value::Double(2.0)];
        values.extend([0.5, 0.0, 0.0, 0.0, 0.0, 0.0].map(Value::Double));
        stream.send_inputs(&input, &values).unwrap();
    };
    command(1);
    let program = control_program(10.0).unwrap();
    let secondary = emulator.secondary_addr();
    send_program(
        "127.0.0.1",
        secondary.port(),
        &program,
        Duration::from_secs(1),
        Duration::from_secs(1),
    )
    .unwrap();
    // Command at 100 Hz until the arm is at speed.
    let mut seq = 1;
    let moving = poll(Duration::from_secs(2), || {
        seq += 1;
        command(seq);
        std::thread::sleep(Duration::from_millis(10));
        (emulator.arm_reading().qd[0] > 0.49).then_some(())
    });
    assert!(
        moving.is_some(),
        "the arm never reached the commanded speed"
    );
    let silent_from = Instant::now();
    let (fired_at, last_update) = watchdog_event(&emulator, Duration::from_secs(2)).unwrap();
    emulator
        .wait_for_arm(Duration::from_secs(2), at_rest)
        .unwrap();
    let zero_at = Instant::now();
    let last = last_update.unwrap();
    println!(
        "silent client (watchdog 10 Hz = 100 ms, stop at 3 rad/s² from 0.5 rad/s = 167 ms): \
         last command -> watchdog {:.0} ms, -> zero speed {:.0} ms",
        fired_at.duration_since(last).as_secs_f64() * 1e3,
        zero_at.duration_since(last).as_secs_f64() * 1e3
    );
    assert!(last <= silent_from);
    let fire = fired_at.duration_since(last);
    assert!(
        fire >= Duration::from_millis(100) && fire < Duration::from_millis(200),
        "{fire:?}"
    );
    assert!(zero_at.duration_since(last) < Duration::from_millis(450));
    assert_eq!(emulator.runtime_state(), RuntimeState::Stopped);
    // The watchdog's text message reached the client.
    let texts = poll(Duration::from_secs(1), || {
        let t = stream.take_text_messages();
        t.iter()
            .any(|m| m.message.contains("watchdog"))
            .then_some(t)
    });
    assert!(texts.is_some(), "no watchdog text message");
}

const HELPER_ENV: &str = "HVS_UR_HELPER_PORTS";

/// Not a test: the client process that `a_killed_client_process_...` starts and kills. Does
/// nothing unless the environment names an emulator.
#[test]
#[ignore = "helper process of a_killed_client_process_leaves_the_arm_stopped"]
fn helper_client_process() {
    let Ok(ports) = std::env::var(HELPER_ENV) else {
        return;
    };
    let (rtde, secondary) = ports.split_once(',').unwrap();
    let mut config = UrArmConfig::new("127.0.0.1");
    config.rtde_port = rtde.parse().unwrap();
    config.secondary_port = secondary.parse().unwrap();
    let mut arm = UrArm::connect(config).unwrap();
    println!("HELPER connected");
    loop {
        arm.command_speeds(&[0.5, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_killed_client_process_leaves_the_arm_stopped() {
    let _serial = serial();
    let emulator = emulator();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "watchdog::helper_client_process",
            "--ignored",
            "--nocapture",
        ])
        .env(
            HELPER_ENV,
            format!(
                "{},{}",
                emulator.rtde_addr().port(),
                emulator.secondary_addr().port()
            ),
        )
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let connected = poll(Duration::from_secs(10), || {
        rx.try_recv()
            .ok()
            .filter(|l| l.contains("HELPER connected"))
    });
    assert!(connected.is_some(), "the helper never connected");
    let moving = emulator.wait_for_arm(Duration::from_secs(3), |r| r.qd[0] > 0.49);
    assert!(moving.is_some(), "the helper never moved the arm");
    let killed_at = Instant::now();
    child.kill().unwrap();
    let _ = child.wait();
    let (fired_at, last_update) = watchdog_event(&emulator, Duration::from_secs(2)).unwrap();
    emulator
        .wait_for_arm(Duration::from_secs(2), at_rest)
        .unwrap();
    let zero_at = Instant::now();
    let last = last_update.unwrap();
    println!(
        "killed client process (watchdog 100 ms, stop 167 ms): kill -> watchdog {:.0} ms, \
         last package -> watchdog {:.0} ms, last package -> zero speed {:.0} ms",
        fired_at.duration_since(killed_at).as_secs_f64() * 1e3,
        fired_at.duration_since(last).as_secs_f64() * 1e3,
        zero_at.duration_since(last).as_secs_f64() * 1e3
    );
    let fire = fired_at.duration_since(last);
    assert!(
        fire >= Duration::from_millis(100) && fire < Duration::from_millis(200),
        "{fire:?}"
    );
    assert!(zero_at.duration_since(last) < Duration::from_millis(450));
    assert_eq!(emulator.runtime_state(), RuntimeState::Stopped);
}
