//! A panic hook that stops the arm before anything else: the default hook may take a while
//! (with `RUST_BACKTRACE` set it symbolises a backtrace: 0.3 s measured in a debug build).
//!
//! The hook is the process's: it is installed once, in front of whatever hook was there, and
//! stops the arms of the runs on the panicking thread (each run registers its arm's stop handle
//! while it runs), then calls the previous hook. Runs on other threads, and panics elsewhere,
//! are left alone.

use std::sync::{Mutex, OnceLock, PoisonError};
use std::thread::ThreadId;
use std::time::Instant;

use hvs_control::robot::StopHandle;

/// When the hook ran, and when its stop went out.
pub(crate) type HookStop = (Instant, Option<Instant>);

/// A run registered with the hook.
struct Registered {
    id: u64,
    thread: ThreadId,
    stop: StopHandle,
    fired: Option<HookStop>,
}

static RUNS: Mutex<Vec<Registered>> = Mutex::new(Vec::new());

fn runs() -> std::sync::MutexGuard<'static, Vec<Registered>> {
    RUNS.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Installs the process's hook, once.
fn install_hook() {
    static INSTALLED: OnceLock<()> = OnceLock::new();
    INSTALLED.get_or_init(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let at = Instant::now();
            let thread = std::thread::current().id();
            // A panic while the registry is held (never, by construction) must not deadlock.
            if let Ok(mut runs) = RUNS.try_lock() {
                for r in runs.iter_mut().filter(|r| r.thread == thread) {
                    let stopped = (r.stop)().then(Instant::now);
                    r.fired.get_or_insert((at, stopped));
                }
            }
            previous(info);
        }));
    });
}

/// The hook armed for one run on this thread, while this lives.
pub(crate) struct PanicStop {
    id: u64,
}

impl PanicStop {
    /// Arms the hook: a panic on this thread calls `stop` first.
    pub(crate) fn install(stop: StopHandle) -> Self {
        static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        install_hook();
        let id = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        runs().push(Registered {
            id,
            thread: std::thread::current().id(),
            stop,
            fired: None,
        });
        Self { id }
    }

    /// When the hook ran and when its stop went out, once.
    pub(crate) fn take(&self) -> Option<HookStop> {
        runs()
            .iter_mut()
            .find(|r| r.id == self.id)
            .and_then(|r| r.fired.take())
    }
}

impl Drop for PanicStop {
    fn drop(&mut self) {
        runs().retain(|r| r.id != self.id);
    }
}
