//! The process's interrupt flag (Ctrl-C, SIGTERM, SIGHUP) and a sleep that wakes for it.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How often [`sleep_until`] looks at the interrupt flag.
pub const INTERRUPT_POLL: Duration = Duration::from_millis(5);

/// The process's interrupt flag: set by Ctrl-C, SIGTERM and SIGHUP (the handler is installed
/// on the first call; later calls return the same flag).
pub fn interrupt_flag() -> std::io::Result<Arc<AtomicBool>> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(flag) = FLAG.get() {
        return Ok(flag.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    let handler = flag.clone();
    ctrlc::set_handler(move || handler.store(true, Ordering::SeqCst)).map_err(|e| {
        std::io::Error::other(format!("cannot install the Ctrl-C/SIGTERM handler: {e}"))
    })?;
    Ok(FLAG.get_or_init(|| flag).clone())
}

/// Sleeps until `deadline`, waking every [`INTERRUPT_POLL`] to see whether `interrupt` was
/// set; returns `false` when it was.
pub fn sleep_until(interrupt: Option<&AtomicBool>, deadline: Instant) -> bool {
    loop {
        if interrupt.is_some_and(|i| i.load(Ordering::SeqCst)) {
            return false;
        }
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        std::thread::sleep(left.min(INTERRUPT_POLL));
    }
}
