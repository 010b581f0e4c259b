//! Sending a URScript program to the controller's secondary client interface (TCP 30002).
//!
//! The controller runs a program sent there at once, replacing the one running. The text is
//! sent as it is, newline-terminated; the interface's own output (robot state packages) is
//! read and discarded before the socket closes, so the close is a clean FIN and not a reset
//! that could discard the program on the controller's side.

use std::io::{ErrorKind, Read, Write};
use std::net::Shutdown;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::rtde::connect_tcp;

/// The controller's secondary client interface port.
pub const SECONDARY_PORT: u16 = 30002;

/// How long to read (and discard) the interface's output after sending, before closing.
const LINGER: Duration = Duration::from_millis(50);

/// Sends `program` to `host:port`: connect within `connect_timeout`, write within
/// `write_timeout`.
pub fn send_program(
    host: &str,
    port: u16,
    program: &str,
    connect_timeout: Duration,
    write_timeout: Duration,
) -> Result<()> {
    let (mut stream, addr) = connect_tcp("secondary interface", host, port, connect_timeout)?;
    let peer = addr.to_string();
    stream
        .set_write_timeout(Some(write_timeout.max(Duration::from_millis(1))))
        .map_err(|e| Error::io("setting the write time-out", &e))?;
    let mut text = program.to_owned();
    if !text.ends_with('\n') {
        text.push('\n');
    }
    stream
        .write_all(text.as_bytes())
        .and_then(|()| stream.flush())
        .map_err(|e| match e.kind() {
            ErrorKind::WouldBlock | ErrorKind::TimedOut => Error::Io {
                what: "sending the program to the secondary interface",
                kind: e.kind(),
                message: e.to_string(),
            },
            _ => Error::ConnectionLost {
                peer: peer.clone(),
                during: "sending the program",
                reason: e.to_string(),
            },
        })?;
    let _ = stream.shutdown(Shutdown::Write);
    let deadline = Instant::now() + LINGER;
    let mut sink = [0u8; 4096];
    while Instant::now() < deadline {
        let _ = stream.set_read_timeout(Some(Duration::from_millis(10)));
        match stream.read(&mut sink) {
            Ok(0) => break,
            Ok(_) => {}
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(_) => break,
        }
    }
    Ok(())
}
