//! Helpers for more than one of the binary's test files.
#![allow(dead_code, clippy::unwrap_used)]

use std::io::BufRead;
use std::process::{Child, Command, Stdio};

/// `hvs emulate ur --sim` on free loopback ports for `seconds`, as its own process; returns it,
/// its first line and its RTDE and secondary-interface ports (read from that line).
pub fn spawn_ur_emulator(seconds: u32) -> (Child, String, u16, u16) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_hvs"))
        .args(["emulate", "ur", "--sim", "--rtde-port", "0"])
        .args(["--secondary-port", "0", "--robotiq-port", "0"])
        .args(["--seconds", &seconds.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut banner = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut banner)
        .unwrap();
    let port_after = |key: &str| -> u16 {
        let rest = &banner[banner.find(key).unwrap() + key.len()..];
        let addr = rest.split([',', ' ', '\n']).next().unwrap();
        addr.rsplit(':').next().unwrap().parse().unwrap()
    };
    let (rtde, secondary) = (
        port_after("RTDE on "),
        port_after("secondary interface on "),
    );
    (child, banner, rtde, secondary)
}
