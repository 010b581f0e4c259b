//! The Robotiq driver against the URCap socket emulator with kinematic fingers: activation, a
//! close on nothing and on an object (the object detection), a fault, a connection that goes.

use std::time::{Duration, Instant};

use hvs_control::robot::Gripper;
use hvs_control::{DeviceKind, FaultKind};
use hvs_hardware::robotiq::{
    KinematicFingers, RobotiqConfig, RobotiqEmulator, RobotiqEmulatorConfig, RobotiqGripper,
    RobotiqModel, Status,
};

fn emulator(fingers: KinematicFingers) -> RobotiqEmulator {
    let config = RobotiqEmulatorConfig {
        bind: "127.0.0.1:0".parse().unwrap(),
        activation: Duration::from_millis(200),
    };
    RobotiqEmulator::start(&config, Box::new(fingers)).unwrap()
}

fn connect(emulator: &RobotiqEmulator) -> RobotiqGripper {
    let mut config = RobotiqConfig::new("127.0.0.1");
    config.port = emulator.addr().port();
    RobotiqGripper::connect(config).unwrap()
}

/// Polls the gripper until its object detection says something (the fingers stopped).
fn settle(g: &RobotiqGripper) -> hvs_control::robot::GripperState {
    let deadline = Instant::now() + Duration::from_secs(3);
    loop {
        let s = g.gripper_state().unwrap();
        if s.object_detected.is_some() || Instant::now() > deadline {
            return s;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn connecting_activates_and_the_object_detection_says_what_was_closed_on() {
    let stroke = Duration::from_millis(300);
    let e = emulator(KinematicFingers::new(stroke));
    assert_eq!(e.status(), Status::Reset);
    let mut g = connect(&e);
    assert_eq!(e.status(), Status::Active);
    assert!(
        g.activation() >= Duration::from_millis(150),
        "{:?}",
        g.activation()
    );
    // Open, at the stroke.
    let s = g.gripper_state().unwrap();
    assert!((s.opening_m - 0.085).abs() < 1e-9 && !s.closing, "{s:?}");
    // Closed on nothing: at the position asked for, no object.
    g.command_gripper(true).unwrap();
    let moving = g.gripper_state().unwrap();
    assert_eq!(moving.object_detected, None, "still moving: {moving:?}");
    let s = settle(&g);
    assert_eq!(s.object_detected, Some(false), "{s:?}");
    assert!(s.opening_m < 1e-3 && s.closing, "{s:?}");
    g.command_gripper(false).unwrap();
    assert_eq!(settle(&g).object_detected, Some(false));

    // An object at position 128 stops the fingers: held, 42 mm apart.
    let e = emulator(KinematicFingers::new(stroke).with_object_at(128));
    let mut g = connect(&e);
    g.command_gripper(true).unwrap();
    let s = settle(&g);
    assert_eq!(s.object_detected, Some(true), "{s:?}");
    let expected = RobotiqModel::TwoF85.opening_m(128);
    assert!(
        (s.opening_m - expected).abs() < 1e-9,
        "{} vs {expected}",
        s.opening_m
    );
    assert!((expected - 0.0423).abs() < 1e-4);
    assert_eq!(RobotiqModel::TwoF140.opening_m(0), 0.140);
    assert_eq!(RobotiqModel::HandE.opening_m(255), 0.0);
}

#[test]
fn faults_and_a_lost_connection_are_the_grippers_structured_faults() {
    let e = emulator(KinematicFingers::new(Duration::from_millis(300)));
    let mut g = connect(&e);
    e.set_fault(0x0E);
    let Err(hvs_control::Error::Device(f)) = g.gripper_state() else {
        panic!("a fault is an error");
    };
    assert_eq!(f.device, DeviceKind::Gripper);
    assert!(
        f.message.contains("0x0E") && f.message.contains("overcurrent"),
        "{f}"
    );
    e.set_fault(0);
    g.command_gripper(true).unwrap();
    e.shutdown();
    let Err(hvs_control::Error::Device(f)) = g.gripper_state() else {
        panic!("a lost connection is an error");
    };
    assert_eq!(f.device, DeviceKind::Gripper);
    assert!(
        matches!(f.kind, FaultKind::ConnectionLost | FaultKind::Stale),
        "{f:?}"
    );
}

#[test]
fn nothing_listening_is_a_clear_connection_error() {
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = closed.local_addr().unwrap().port();
    drop(closed);
    let mut config = RobotiqConfig::new("127.0.0.1");
    config.port = port;
    let e = RobotiqGripper::connect(config).unwrap_err().to_string();
    assert!(e.contains("Robotiq URCap") && e.contains("refused"), "{e}");
}
