//! Helpers: emulators on free ports, driver configurations for them, a lock for timing tests.

use std::sync::{Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use hvs_hardware::emulator::{EmulatorConfig, UrEmulator};
use hvs_hardware::rtde::RtdeConfig;
use hvs_hardware::ur::UrArmConfig;

static SERIAL: Mutex<()> = Mutex::new(());

/// Held by tests that measure times, so they do not share the machine with each other.
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(PoisonError::into_inner)
}

/// An e-Series emulator on free ports.
pub fn emulator() -> UrEmulator {
    UrEmulator::start(&EmulatorConfig::e_series().on_free_ports()).unwrap()
}

/// An RTDE client configuration for `emulator`.
pub fn rtde_config(emulator: &UrEmulator) -> RtdeConfig {
    RtdeConfig::new("127.0.0.1").with_port(emulator.rtde_addr().port())
}

/// A driver configuration for `emulator`.
pub fn arm_config(emulator: &UrEmulator) -> UrArmConfig {
    let mut config = UrArmConfig::new("127.0.0.1");
    config.rtde_port = emulator.rtde_addr().port();
    config.secondary_port = emulator.secondary_addr().port();
    config
}

/// A free loopback port (bound, then released).
pub fn free_port() -> u16 {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    listener.local_addr().unwrap().port()
}

/// Polls `f` every millisecond for up to `timeout`; the first `Some` it returns.
pub fn poll<T>(timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(x) = f() {
            return Some(x);
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}
