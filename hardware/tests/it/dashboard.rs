//! The Dashboard client against the emulator's Dashboard server: the controller's state, its
//! power-up, a protective stop unlocked no sooner than 5 s after it began, Local Control, and
//! servers that are not a Dashboard server.

use std::io::Write;
use std::time::{Duration, Instant};

use hvs_hardware::emulator::{EmulatorConfig, UrEmulator};
use hvs_hardware::rtde::ControllerVersion;
use hvs_hardware::ur::{DashboardClient, RobotMode, SafetyMode};

const TIMEOUT: Duration = Duration::from_secs(2);

fn client(e: &UrEmulator) -> DashboardClient {
    DashboardClient::connect("127.0.0.1", e.dashboard_addr().port(), TIMEOUT).unwrap()
}

#[test]
fn the_controller_is_read_and_powered_up_as_a_pendant_shows_it() {
    let e = UrEmulator::start(&EmulatorConfig::e_series().on_free_ports()).unwrap();
    let mut d = client(&e);
    let s = d.status().unwrap();
    assert_eq!(s.polyscope, "URSoftware 5.11.6.108249 (Jan 01 2024)");
    assert_eq!(
        (s.robot_mode, s.safety_status, s.remote_control),
        (RobotMode::Running, SafetyMode::Normal, Some(true))
    );
    assert_eq!(s.program_state, "STOPPED <unnamed>");
    assert_eq!(s.loaded_program, None);

    e.set_robot_mode(RobotMode::PowerOff);
    assert_eq!(d.robot_mode().unwrap(), RobotMode::PowerOff);
    let took = d.power_on(Duration::from_secs(5)).unwrap();
    println!("power on and brake release: {:.2} s", took.as_secs_f64());
    assert_eq!(e.robot_mode(), RobotMode::Running);
    assert!(took >= Duration::from_millis(900), "{took:?}");

    // A protective stop: refused for 5 s after it began, then unlocked.
    e.set_safety_mode(SafetyMode::ProtectiveStop);
    let t = Instant::now();
    assert!(
        d.request("unlock protective stop")
            .unwrap()
            .starts_with("Cannot unlock protective stop until 5s after occurrence")
    );
    d.unlock_protective_stop(Duration::from_secs(10)).unwrap();
    let waited = t.elapsed();
    println!(
        "protective stop unlocked {:.2} s after it began",
        waited.as_secs_f64()
    );
    assert!(waited >= Duration::from_secs(5), "{waited:?}");
    assert_eq!(e.safety_mode(), SafetyMode::Normal);

    // Local Control: seen, and nothing that moves the arm is accepted.
    e.set_remote_control(false);
    assert_eq!(d.remote_control().unwrap(), Some(false));
    e.set_robot_mode(RobotMode::PowerOff);
    let e_local = d.power_on(Duration::from_secs(1)).unwrap_err().to_string();
    assert!(e_local.contains("local control"), "{e_local}");
    assert!(
        d.request("no such command")
            .unwrap()
            .starts_with("could not understand")
    );
    assert_eq!(d.request("quit").unwrap(), "Disconnected");
    e.shutdown();

    // A CB3 has no Remote Control; one before 3.11 no `safetystatus` (`safetymode` instead).
    let e = UrEmulator::start(&EmulatorConfig::cb3().on_free_ports()).unwrap();
    let s = client(&e).status().unwrap();
    assert!(
        s.polyscope.starts_with("URSoftware 3.15.8"),
        "{}",
        s.polyscope
    );
    assert_eq!(s.remote_control, None);
    e.shutdown();
    let mut config = EmulatorConfig::cb3().on_free_ports();
    config.version = ControllerVersion::new(3, 10, 0, 0);
    let e = UrEmulator::start(&config).unwrap();
    let mut d = client(&e);
    assert!(
        d.request("safetystatus")
            .unwrap()
            .starts_with("could not understand")
    );
    e.set_safety_mode(SafetyMode::ProtectiveStop);
    assert_eq!(d.safety_status().unwrap(), SafetyMode::ProtectiveStop);
    e.shutdown();
}

#[test]
fn what_is_not_a_dashboard_server_is_a_clear_error() {
    let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = closed.local_addr().unwrap().port();
    drop(closed);
    let e = DashboardClient::connect("127.0.0.1", port, TIMEOUT)
        .unwrap_err()
        .to_string();
    assert!(e.contains("Dashboard") && e.contains("refused"), "{e}");

    let other = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = other.local_addr().unwrap().port();
    let server = std::thread::spawn(move || {
        if let Ok((mut s, _)) = other.accept() {
            let _ = s.write_all(b"220 an FTP server\r\n");
            std::thread::sleep(Duration::from_millis(300));
        }
    });
    let e = DashboardClient::connect("127.0.0.1", port, TIMEOUT)
        .unwrap_err()
        .to_string();
    assert!(e.contains("220 an FTP server"), "{e}");
    server.join().unwrap();
}
