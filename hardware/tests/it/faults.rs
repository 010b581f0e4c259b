//! Faults: servers that send junk or nothing, ports that refuse, hosts that never answer,
//! connections dropped mid-stream, a frozen controller, safety stops.

use std::io::Write;
use std::net::{SocketAddr, TcpListener};
use std::time::{Duration, Instant};

use hvs_hardware::Error;
use hvs_hardware::rtde::{RtdeClient, RtdeConfig};
use hvs_hardware::ur::{RobotMode, SafetyMode, UrArm};

use crate::common::{arm_config, emulator, free_port, poll, rtde_config, serial};

/// A server that sends `bytes` to its first client, then holds the connection for
/// `hold` and closes it.
fn fake_server(bytes: Vec<u8>, hold: Duration) -> SocketAddr {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    std::thread::spawn(move || {
        if let Ok((mut stream, _)) = listener.accept() {
            let _ = stream.write_all(&bytes);
            std::thread::sleep(hold);
        }
    });
    addr
}

fn quick_config(addr: SocketAddr) -> RtdeConfig {
    RtdeConfig {
        reply_timeout: Duration::from_millis(300),
        ..RtdeConfig::new("127.0.0.1").with_port(addr.port())
    }
}

#[test]
fn servers_that_send_garbage_give_clear_errors_without_hanging() {
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "an HTTP server",
            b"HTTP/1.1 400 Bad Request\r\n\r\n".to_vec(),
        ),
        ("a size below the header", vec![0, 1, b'V', 1]),
        ("an unknown package type", vec![0, 4, b'x', 1]),
        ("an absurd size", vec![0xff, 0xff, b'V', 1]),
        (
            "random bytes",
            (0..64u8)
                .map(|i| i.wrapping_mul(151).wrapping_add(7))
                .collect(),
        ),
        ("a truncated package", vec![0, 40, b'V', 1]),
        ("the wrong reply", vec![0, 4, b'S', 1]),
        ("nothing", vec![]),
    ];
    for (what, bytes) in cases {
        let addr = fake_server(bytes, Duration::from_secs(2));
        let start = Instant::now();
        let err = RtdeClient::connect(&quick_config(addr)).unwrap_err();
        let took = start.elapsed();
        println!("{what}: {err} ({took:?})");
        assert!(took < Duration::from_secs(1), "{what}: took {took:?}");
        assert!(
            matches!(
                err,
                Error::Protocol { .. }
                    | Error::ReadTimeout { .. }
                    | Error::UnexpectedPackage { .. }
            ),
            "{what}: {err:?}"
        );
    }
    // A server that closes at once.
    let addr = fake_server(vec![], Duration::ZERO);
    let err = RtdeClient::connect(&quick_config(addr)).unwrap_err();
    assert!(err.is_connection_lost(), "{err:?}");
}

#[test]
fn a_closed_port_is_refused_at_once() {
    let port = free_port();
    let start = Instant::now();
    let err = RtdeClient::connect(&RtdeConfig::new("127.0.0.1").with_port(port)).unwrap_err();
    let took = start.elapsed();
    println!("closed port: {err} ({took:?})");
    assert!(
        matches!(
            err,
            Error::Connect {
                kind: std::io::ErrorKind::ConnectionRefused,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(took < Duration::from_millis(500), "{took:?}");
    let err = RtdeClient::connect(&RtdeConfig::new("no-such-host.invalid")).unwrap_err();
    assert!(matches!(err, Error::Resolve { .. }), "{err:?}");
}

/// A host that never answers the SYN, made on loopback: a listener with a backlog of 0
/// whose queue is already full drops further SYNs.
#[test]
fn a_host_that_never_answers_times_out_in_bounded_time() {
    let _serial = serial();
    use socket2::{Domain, Socket, Type};
    let socket = Socket::new(Domain::IPV4, Type::STREAM, None).unwrap();
    socket
        .bind(&"127.0.0.1:0".parse::<SocketAddr>().unwrap().into())
        .unwrap();
    socket.listen(0).unwrap();
    let addr = socket.local_addr().unwrap().as_socket().unwrap();
    // Fill the accept queue.
    let _fill = std::net::TcpStream::connect_timeout(&addr, Duration::from_millis(200)).unwrap();
    let config = RtdeConfig {
        connect_timeout: Duration::from_millis(200),
        ..RtdeConfig::new("127.0.0.1").with_port(addr.port())
    };
    let start = Instant::now();
    let err = RtdeClient::connect(&config).unwrap_err();
    let took = start.elapsed();
    println!("silent host: {err} ({took:?})");
    assert!(
        matches!(
            err,
            Error::ConnectTimeout {
                timeout_ms: 200,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        took >= Duration::from_millis(190) && took < Duration::from_millis(700),
        "{took:?}"
    );
}

#[test]
fn a_connection_dropped_mid_stream_is_reported_within_milliseconds() {
    let _serial = serial();
    let emulator = emulator();
    let mut client = RtdeClient::connect(&rtde_config(&emulator)).unwrap();
    client.setup_outputs(&["timestamp"], 500.0).unwrap();
    let stream = client.start().unwrap();
    stream.wait_for_sample(Duration::from_secs(1)).unwrap();
    let start = Instant::now();
    emulator.drop_connections();
    let fault = poll(Duration::from_secs(2), || stream.fault()).unwrap();
    let took = start.elapsed();
    println!(
        "dropped connection reported in {:.1} ms: {fault}",
        took.as_secs_f64() * 1e3
    );
    assert!(fault.is_connection_lost(), "{fault:?}");
    assert!(took < Duration::from_millis(100), "{took:?}");
    assert!(stream.latest().is_err());
    assert!(
        stream.last_sample().is_some(),
        "the last values stay readable"
    );
}

#[test]
fn a_frozen_controller_is_stale_at_once_and_lost_after_the_stream_timeout() {
    let _serial = serial();
    let emulator = emulator();
    let mut config = arm_config(&emulator);
    config.stale_after = Duration::from_millis(50);
    config.stream_timeout = Duration::from_millis(400);
    let arm = UrArm::connect(config).unwrap();
    arm.check().unwrap();
    let start = Instant::now();
    emulator.freeze(true);
    let stale = poll(Duration::from_secs(1), || match arm.check() {
        Err(e @ Error::StaleState { .. }) => Some(e),
        _ => None,
    })
    .unwrap();
    let stale_after = start.elapsed();
    let lost = poll(Duration::from_secs(2), || match arm.check() {
        Err(e) if e.is_connection_lost() => Some(e),
        _ => None,
    })
    .unwrap();
    let lost_after = start.elapsed();
    println!(
        "frozen controller: stale after {:.0} ms ({stale}); lost after {:.0} ms ({lost})",
        stale_after.as_secs_f64() * 1e3,
        lost_after.as_secs_f64() * 1e3
    );
    assert!(stale_after < Duration::from_millis(150), "{stale_after:?}");
    assert!(
        lost_after >= Duration::from_millis(390) && lost_after < Duration::from_millis(900),
        "{lost_after:?}"
    );
    emulator.freeze(false);
}

#[test]
fn protective_and_emergency_stops_are_reported_and_commands_refused() {
    let emulator = emulator();
    let mut arm = UrArm::connect(arm_config(&emulator)).unwrap();
    arm.command_speeds(&[0.2, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(2), |r| r.qd[0] > 0.19)
            .is_some()
    );

    emulator.set_safety_mode(SafetyMode::ProtectiveStop);
    let err = poll(Duration::from_secs(1), || arm.check().err()).unwrap();
    assert_eq!(err, Error::ProtectiveStop);
    assert!(err.is_safety_stop());
    let err = arm
        .command_speeds(&[0.2, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert_eq!(err, Error::ProtectiveStop);
    assert_eq!(arm.last_fault(), Some(Error::ProtectiveStop));
    assert!(
        emulator
            .wait_for_arm(Duration::from_secs(1), |r| r.qd == [0.0; 6])
            .is_some(),
        "the arm did not stop"
    );
    // Through the Arm trait, the same fault, structured: the arm's, a protective stop.
    let dyn_arm: &dyn hvs_control::robot::Arm = &arm;
    let err = dyn_arm.joint_state().unwrap_err();
    assert!(
        matches!(
            &err,
            hvs_control::Error::Device(f)
                if f.device == hvs_control::DeviceKind::Arm
                    && f.kind == hvs_control::FaultKind::ProtectiveStop
        ),
        "{err:?}"
    );
    println!("protective stop through the Arm trait: {err}");

    for mode in [
        SafetyMode::RobotEmergencyStop,
        SafetyMode::SystemEmergencyStop,
    ] {
        emulator.set_safety_mode(mode);
        let err = poll(Duration::from_secs(1), || match arm.check() {
            Err(e) if e == Error::EmergencyStop { mode } => Some(e),
            _ => None,
        });
        assert!(err.is_some(), "{mode:?} not reported: {:?}", arm.check());
    }
    emulator.set_safety_mode(SafetyMode::SafeguardStop);
    let err = poll(Duration::from_secs(1), || match arm.check() {
        Err(e @ Error::SafetyStop { .. }) => Some(e),
        _ => None,
    })
    .unwrap();
    assert_eq!(
        err,
        Error::SafetyStop {
            mode: SafetyMode::SafeguardStop
        }
    );

    // Back to normal: the emergency stop ended the program, which the driver reports.
    emulator.set_safety_mode(SafetyMode::Normal);
    let err = poll(Duration::from_secs(1), || match arm.check() {
        Err(e @ Error::ProgramNotRunning { .. }) => Some(e),
        _ => None,
    })
    .unwrap();
    println!("after the e-stop: {err}");
    // A new upload brings it back.
    arm.upload_program().unwrap();
    arm.wait_for_program().unwrap();
    arm.check().unwrap();

    emulator.set_robot_mode(RobotMode::Idle);
    let err = poll(Duration::from_secs(1), || arm.check().err()).unwrap();
    assert_eq!(
        err,
        Error::RobotNotRunning {
            mode: RobotMode::Idle
        }
    );
}

#[test]
fn a_lost_connection_is_reported_and_the_watchdog_stops_the_arm() {
    let _serial = serial();
    let emulator = emulator();
    let mut arm = UrArm::connect(arm_config(&emulator)).unwrap();
    let moving = poll(Duration::from_secs(3), || {
        arm.command_speeds(&[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        (emulator.arm_reading().qd[0] > 0.29).then_some(())
    });
    assert!(moving.is_some());
    let start = Instant::now();
    emulator.drop_connections();
    let lost = poll(Duration::from_secs(1), || match arm.check() {
        Err(e) if e.is_connection_lost() => Some(e),
        _ => None,
    })
    .unwrap();
    let reported = start.elapsed();
    emulator
        .wait_for_arm(Duration::from_secs(2), |r| r.qd == [0.0; 6])
        .unwrap();
    let stopped = start.elapsed();
    println!(
        "connection lost: reported in {:.1} ms ({lost}); arm at rest {:.0} ms after the drop \
         (watchdog 100 ms + stop from 0.3 rad/s at 3 rad/s², 100 ms)",
        reported.as_secs_f64() * 1e3,
        stopped.as_secs_f64() * 1e3
    );
    assert!(reported < Duration::from_millis(100), "{reported:?}");
    assert!(stopped < Duration::from_millis(400), "{stopped:?}");
    assert!(matches!(
        arm.command_speeds(&[0.3, 0.0, 0.0, 0.0, 0.0, 0.0]),
        Err(e) if e.is_connection_lost()
    ));
}
