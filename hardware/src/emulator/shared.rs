//! The state the emulator's threads share: the controller, the stop flag, the open RTDE
//! sessions (its own module, so that the server and the sessions both use it without using each
//! other).

use std::collections::HashMap;
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard, PoisonError};

use super::controller::Controller;

/// State shared by the emulator's threads.
pub(crate) struct Shared {
    controller: Mutex<Controller>,
    pub stop: AtomicBool,
    pub refuse_protocol: bool,
    sessions: Mutex<HashMap<u64, TcpStream>>,
    next_session: AtomicU64,
}

impl Shared {
    pub fn new(controller: Controller, refuse_protocol: bool) -> Self {
        Self {
            controller: Mutex::new(controller),
            stop: AtomicBool::new(false),
            refuse_protocol,
            sessions: Mutex::new(HashMap::new()),
            next_session: AtomicU64::new(1),
        }
    }

    /// A new session's number.
    pub fn next_session_id(&self) -> u64 {
        self.next_session.fetch_add(1, Ordering::SeqCst)
    }

    pub fn lock(&self) -> MutexGuard<'_, Controller> {
        self.controller
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    pub fn sessions(&self) -> MutexGuard<'_, HashMap<u64, TcpStream>> {
        self.sessions.lock().unwrap_or_else(PoisonError::into_inner)
    }
}
