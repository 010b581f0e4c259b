//! The hvs side of the ROS 2 interop test (`hardware/tests/python/dds/`): a [`RosBase`] or a
//! [`RosCamera`] on 127.0.0.1, printing what it reads and sends, one line each, for the peer's
//! script to check.
//!
//! ```text
//! cargo run -p hvs-hardware --example ros2_peer -- base DOMAIN
//! cargo run -p hvs-hardware --example ros2_peer -- camera DOMAIN WIDTH HEIGHT
//! ```
//!
//! - `base`: waits for `odom`, then every 0.1 s prints `odom STAMP X Y YAW V OMEGA` and sends
//!   command `i` (v = 0.05 + 0.01 i, ω = -0.1 + 0.02 i), printing `sent I V OMEGA UNIX_TIME`;
//!   when the odometry goes stale prints `stale MESSAGE` and `last V OMEGA` (the zero the
//!   driver sent), reads on for 0.5 s and ends.
//! - `camera`: prints `frame STAMP HEX` (the grey image's bytes) for each new frame and
//!   `error MESSAGE` for each malformed message, until a frame stamped 9999 s (`end`).
//!
//! Exits 1 after 60 s without an end, 2 on bad arguments.

use std::io::Write;
use std::time::{Duration, Instant};

use hvs_control::camera::Intrinsics;
use hvs_hardware::ros2::msg::unix_time_secs;
use hvs_hardware::ros2::{BaseConfig, CameraConfig, NodeConfig, RosBase, RosCamera, RosNode};

const GIVE_UP: Duration = Duration::from_secs(60);

fn usage(problem: &str) -> ! {
    eprintln!("ros2_peer: {problem}");
    eprintln!("usage: ros2_peer base DOMAIN | ros2_peer camera DOMAIN WIDTH HEIGHT");
    std::process::exit(2);
}

fn arg<T: std::str::FromStr>(args: &[String], i: usize, name: &str) -> T {
    args.get(i)
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| usage(&format!("{name} missing or not a number")))
}

fn say(line: &str) {
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "{line}");
    let _ = out.flush();
}

fn node(domain: u16) -> RosNode {
    let config = NodeConfig::loopback()
        .with_domain(domain)
        .with_name("hvs_interop");
    RosNode::new(&config).unwrap_or_else(|e| {
        eprintln!("ros2_peer: {e}");
        std::process::exit(1)
    })
}

fn base(domain: u16) -> i32 {
    let node = node(domain);
    let base = match RosBase::new(&node, &BaseConfig::default()) {
        Ok(b) => b,
        Err(e) => {
            eprintln!("ros2_peer: {e}");
            return 1;
        }
    };
    if let Err(e) = base.wait_for_odometry(Duration::from_secs(20)) {
        eprintln!("ros2_peer: {e}");
        return 1;
    }
    let started = Instant::now();
    let mut i = 0u32;
    while started.elapsed() < GIVE_UP {
        match base.odometry() {
            Ok(o) => {
                say(&format!(
                    "odom {:.9} {:e} {:e} {:e} {:e} {:e}",
                    o.stamp_secs, o.pose.x, o.pose.y, o.pose.alpha, o.v, o.omega
                ));
                let (v, omega) = (0.05 + 0.01 * f64::from(i), -0.1 + 0.02 * f64::from(i));
                let at = unix_time_secs();
                match base.command(v, omega) {
                    Ok(()) => say(&format!("sent {i} {v:e} {omega:e} {at:.6}")),
                    Err(e) => say(&format!("refused {e}")),
                }
                i += 1;
            }
            Err(e) => {
                say(&format!("stale {e}"));
                let (v, omega) = base.last_command().unwrap_or((f64::NAN, f64::NAN));
                say(&format!("last {v:e} {omega:e}"));
                // Polling a stale base goes on answering stale, without flooding cmd_vel.
                let until = Instant::now() + Duration::from_millis(500);
                while Instant::now() < until {
                    if base.odometry().is_ok() {
                        say("fresh again");
                    }
                    std::thread::sleep(Duration::from_millis(20));
                }
                say("done");
                return 0;
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    eprintln!("ros2_peer: the odometry never went stale");
    1
}

fn camera(domain: u16, width: u32, height: u32) -> i32 {
    let node = node(domain);
    let intrinsics = Intrinsics {
        fx: 100.0,
        fy: 100.0,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
        width,
        height,
    };
    let config = CameraConfig {
        stale_after_secs: GIVE_UP.as_secs_f64(),
        ..CameraConfig::new(intrinsics)
    };
    let camera = match RosCamera::new(&node, &config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("ros2_peer: {e}");
            return 1;
        }
    };
    say("ready");
    let started = Instant::now();
    while started.elapsed() < GIVE_UP {
        match camera.latest_frame() {
            Ok(Some(frame)) => {
                let hex: String = frame
                    .image
                    .as_raw()
                    .iter()
                    .map(|b| format!("{b:02x}"))
                    .collect();
                say(&format!("frame {:.9} {hex}", frame.stamp_secs));
                if frame.stamp_secs == 9999.0 {
                    return 0;
                }
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => say(&format!("error {e}")),
        }
    }
    eprintln!("ros2_peer: no end frame in {GIVE_UP:?}");
    1
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let code = match args.first().map(String::as_str) {
        Some("base") => base(arg(&args, 1, "DOMAIN")),
        Some("camera") => camera(
            arg(&args, 1, "DOMAIN"),
            arg(&args, 2, "WIDTH"),
            arg(&args, 3, "HEIGHT"),
        ),
        _ => usage("expected `base` or `camera`"),
    };
    std::process::exit(code);
}
