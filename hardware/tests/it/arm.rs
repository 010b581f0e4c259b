//! The driver against the emulator: commands move the emulated arm, stops stop it, limits and
//! non-finite commands, the command time-out, the `Arm` trait, a receive-only client beside
//! the controlling one.

use std::time::{Duration, Instant};

use hvs_control::kinematics::ArmJoints;
use hvs_control::robot::Arm;
use hvs_hardware::Error;
use hvs_hardware::emulator::{EmulatorConfig, UrEmulator};
use hvs_hardware::rtde::{RtdeClient, Value};
use hvs_hardware::ur::{PROGRAM_STATE_SPEEDJ, UrArm};

use crate::common::{arm_config, emulator, poll, rtde_config, serial};

#[test]
fn commands_move_the_emulated_arm_and_stop_stops_it() {
    let _serial = serial();
    for config in [EmulatorConfig::cb3(), EmulatorConfig::e_series()] {
        let version = config.version;
        let emulator = UrEmulator::start(&config.on_free_ports()).unwrap();
        let start_q = emulator.arm_reading().q;
        let mut arm = UrArm::connect(arm_config(&emulator)).unwrap();
        let speeds = [0.2, -0.1, 0.0, 0.0, 0.05, 0.0];
        let commanded_at = Instant::now();
        let report = arm.command_speeds(&speeds).unwrap();
        assert_eq!(report.scale, 1.0);
        // 0.2 rad/s at the default 1.4 rad/s²: about 0.14 s of ramp.
        let reached = emulator
            .wait_for_arm(Duration::from_secs(2), |r| (r.qd[0] - 0.2).abs() < 1e-9)
            .unwrap();
        let ramp = commanded_at.elapsed();
        assert!((reached.qd[1] + 0.1).abs() < 1e-9 && (reached.qd[4] - 0.05).abs() < 1e-9);
        // The driver sees what the emulator does.
        let state = poll(Duration::from_secs(1), || {
            let s = arm.joint_state().ok()?;
            ((s.velocities[0] - 0.2).abs() < 1e-9).then_some(s)
        })
        .unwrap();
        assert!(state.positions[0] > start_q[0]);
        let program = arm.check().unwrap();
        assert_eq!(program.program_state, PROGRAM_STATE_SPEEDJ);
        // Hold it: keep commanding at the paper's 10 Hz for 0.5 s.
        for _ in 0..5 {
            std::thread::sleep(Duration::from_millis(100));
            arm.command_speeds(&speeds).unwrap();
        }
        let stop_at = Instant::now();
        arm.stop().unwrap();
        let stopped = emulator
            .wait_for_arm(Duration::from_secs(2), |r| r.qd == [0.0; 6])
            .unwrap();
        let to_zero = stop_at.elapsed();
        let moved = stopped.q[0] - start_q[0];
        println!(
            "{version}: ramp to 0.2 rad/s in {:.0} ms; stop() to zero speed in {:.0} ms \
             (stopj at 3 rad/s²: 67 ms); joint 1 moved {moved:.3} rad",
            ramp.as_secs_f64() * 1e3,
            to_zero.as_secs_f64() * 1e3
        );
        assert!(to_zero < Duration::from_millis(300), "{to_zero:?}");
        assert!(moved > 0.1 && moved < 0.25, "{moved}");
        assert!(
            emulator.events().iter().all(|e| !matches!(
                e,
                hvs_hardware::emulator::EmulatorEvent::WatchdogFired { .. }
            )),
            "the keep-alive let the watchdog fire: {:?}",
            emulator.events()
        );
    }
}

#[test]
fn the_arm_trait_drives_it_with_limits_and_refuses_non_finite_commands() {
    let emulator = emulator();
    let mut arm = UrArm::connect(arm_config(&emulator)).unwrap();
    let a: &mut dyn Arm = &mut arm;
    let mut qd = ArmJoints::zeros();
    qd[0] = 6.3; // twice the UR5's 3.15 rad/s
    qd[1] = -1.0;
    // 3.15 rad/s at 1.4 rad/s²: 2.25 s of ramp, commanded at 10 Hz meanwhile.
    let reached = poll(Duration::from_secs(5), || {
        a.command_joint_velocities(&qd).unwrap();
        std::thread::sleep(Duration::from_millis(100));
        let r = emulator.arm_reading();
        ((r.qd[0] - 3.15).abs() < 1e-6).then_some(r)
    })
    .unwrap();
    assert!(
        (reached.qd[1] + 0.5).abs() < 1e-6,
        "direction kept: {:?}",
        reached.qd
    );
    let state = a.joint_state().unwrap();
    assert!(state.stamp_secs > 0.0);

    qd[2] = f64::NAN;
    let err = a.command_joint_velocities(&qd).unwrap_err();
    assert!(
        matches!(
            &err,
            hvs_control::Error::Device(f)
                if f.device == hvs_control::DeviceKind::Arm
                    && f.kind == hvs_control::FaultKind::NonFinite
        ),
        "{err:?}"
    );
    assert!(matches!(
        arm.last_fault(),
        Some(Error::NonFinite { index: 2, .. })
    ));
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(3), |r| r.qd == [0.0; 6])
            .is_some(),
        "a non-finite command did not stop the arm"
    );
}

#[test]
fn a_loop_that_stops_commanding_is_stopped_by_the_command_timeout() {
    let _serial = serial();
    let emulator = emulator();
    let mut config = arm_config(&emulator);
    config.command_timeout = Duration::from_millis(100);
    let mut arm = UrArm::connect(config).unwrap();
    let commanded_at = Instant::now();
    arm.command_speeds(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(1), |r| r.qd[0] > 0.05)
            .is_some()
    );
    emulator
        .wait_for_arm(Duration::from_secs(2), |r| r.qd == [0.0; 6])
        .unwrap();
    let to_zero = commanded_at.elapsed();
    println!(
        "last command to zero speed with a 100 ms command time-out: {:.0} ms",
        to_zero.as_secs_f64() * 1e3
    );
    assert_eq!(arm.command_timeouts(), 1);
    assert!(to_zero > Duration::from_millis(100) && to_zero < Duration::from_millis(400));
    // The program still runs (the keep-alive holds the watchdog off): a new command works.
    arm.command_speeds(&[0.1, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(1), |r| r.qd[0] > 0.05)
            .is_some()
    );
}

#[test]
fn a_receive_only_client_watches_beside_the_controlling_one() {
    let emulator = emulator();
    let mut watcher = RtdeClient::connect(&rtde_config(&emulator)).unwrap();
    watcher
        .setup_outputs(&["timestamp", "actual_qd", "output_int_register_42"], 500.0)
        .unwrap();
    let watcher = watcher.start().unwrap();
    let mut arm = UrArm::connect(arm_config(&emulator)).unwrap();
    arm.command_speeds(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.3]).unwrap();
    let seen = poll(Duration::from_secs(2), || {
        let s = watcher.latest().ok()?;
        match s.values[1] {
            Value::Vector6d(qd) if qd[5] > 0.29 => Some(s),
            _ => None,
        }
    });
    assert!(seen.is_some(), "the watcher never saw the arm move");
    // The program echoes the driver's sequence numbers.
    let echoed = poll(Duration::from_secs(1), || {
        let s = watcher.latest().ok()?;
        match s.values[2] {
            Value::Int32(seq) if seq > 0 && seq <= arm.sequence() => Some(seq),
            _ => None,
        }
    });
    assert!(echoed.is_some());
    // The text message of the program's start reached the watcher.
    let texts = watcher.take_text_messages();
    assert!(
        texts
            .iter()
            .any(|t| t.message.contains("hvs_speedj: started")),
        "{texts:?}"
    );
    drop(arm);
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(2), |r| r.qd == [0.0; 6])
            .is_some(),
        "dropping the driver did not stop the arm"
    );
}

#[test]
fn the_driver_refuses_a_controller_that_is_not_ready() {
    let emulator = emulator();
    emulator.set_safety_mode(hvs_hardware::ur::SafetyMode::ProtectiveStop);
    let mut config = arm_config(&emulator);
    config.program_start_timeout = Duration::from_millis(300);
    let err = UrArm::connect(config).unwrap_err();
    assert_eq!(err, Error::ProtectiveStop);
}
