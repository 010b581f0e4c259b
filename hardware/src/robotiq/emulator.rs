//! A Robotiq URCap socket emulator: the ASCII protocol of [`super::protocol`] over TCP (each
//! command answered in one write, as pyrobotiqur's one `recv` per command expects), the
//! gripper's state machine (reset → activating → active; `GTO` moves; `OBJ` from how the
//! fingers stopped), and the fingers behind a trait: [`KinematicFingers`] (a set speed, an
//! optional object in the way), or a physics simulator's.

use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::protocol::{Command, ObjectStatus, Status, Var};
use crate::error::{Error, Result};

/// What the fingers report.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FingerReading {
    /// Their position (0 open, 255 closed).
    pub position: u8,
    /// Whether they are still moving.
    pub moving: bool,
}

/// Fingers the emulator moves. `Send`: a connection's thread calls them.
pub trait EmulatedFingers: Send {
    /// Starts a move towards `position` (0 open, 255 closed) at `speed` with `force` (0-255).
    fn go_to(&mut self, position: u8, speed: u8, force: u8);
    /// Stops where they are.
    fn stop(&mut self);
    /// Their state now.
    fn read(&mut self) -> FingerReading;
}

/// Fingers moving at a speed (255: a full stroke in `full_stroke`, slower in proportion),
/// stopped by an object at `object_at` (a position) when closing past it.
#[derive(Debug, Clone)]
pub struct KinematicFingers {
    full_stroke: Duration,
    object_at: Option<u8>,
    from: f64,
    to: f64,
    rate: f64,
    since: Instant,
}

impl KinematicFingers {
    /// Open fingers taking `full_stroke` for 0 to 255 at full speed, nothing in the way.
    pub fn new(full_stroke: Duration) -> Self {
        Self {
            full_stroke,
            object_at: None,
            from: 0.0,
            to: 0.0,
            rate: 0.0,
            since: Instant::now(),
        }
    }

    /// The same with an object that stops the fingers at `position` when closing.
    #[must_use]
    pub fn with_object_at(mut self, position: u8) -> Self {
        self.object_at = Some(position);
        self
    }

    fn now(&self) -> f64 {
        let moved = self.rate * self.since.elapsed().as_secs_f64();
        let towards = (self.to - self.from).signum();
        let mut p = self.from + towards * moved.min((self.to - self.from).abs());
        if let Some(o) = self.object_at.map(f64::from)
            && self.from <= o
            && p > o
        {
            p = o;
        }
        p
    }
}

impl EmulatedFingers for KinematicFingers {
    fn go_to(&mut self, position: u8, speed: u8, _force: u8) {
        self.from = self.now();
        self.to = f64::from(position);
        self.rate = 255.0 / self.full_stroke.as_secs_f64() * (f64::from(speed.max(1)) / 255.0);
        self.since = Instant::now();
    }

    fn stop(&mut self) {
        self.from = self.now();
        self.to = self.from;
        self.since = Instant::now();
    }

    fn read(&mut self) -> FingerReading {
        let p = self.now();
        let blocked = self
            .object_at
            .map(f64::from)
            .is_some_and(|o| self.to > o && (p - o).abs() < 1e-9);
        FingerReading {
            position: p.round().clamp(0.0, 255.0) as u8,
            moving: (p - self.to).abs() > 0.5 && !blocked,
        }
    }
}

/// The gripper's registers.
struct Registers {
    act: u8,
    atr: u8,
    gto: u8,
    pre: u8,
    spe: u8,
    force: u8,
    status: Status,
    /// When the activation stroke ends.
    activating_until: Option<Instant>,
    fault: u8,
    /// When the last `GTO` started a move, and the fingers' position then: until they have
    /// left it (or a start-up window has passed) the move is reported as under way, as a
    /// real gripper's `OBJ` reads 0 straight after `GTO`.
    started: Option<(Instant, u8)>,
    fingers: Box<dyn EmulatedFingers>,
}

/// How long a move may take to leave its starting position before `OBJ` reports how it stopped.
const START_WINDOW: Duration = Duration::from_millis(150);

impl Registers {
    fn tick(&mut self) {
        if let Some(until) = self.activating_until
            && Instant::now() >= until
        {
            self.activating_until = None;
            self.status = Status::Active;
        }
    }

    fn object(&mut self) -> ObjectStatus {
        let r = self.fingers.read();
        if self.status != Status::Active || self.gto == 0 {
            return ObjectStatus::AtPosition;
        }
        let starting = self.started.is_some_and(|(at, from)| {
            r.position == from && r.position.abs_diff(self.pre) > 2 && at.elapsed() < START_WINDOW
        });
        if r.moving || starting {
            ObjectStatus::Moving
        } else if r.position.abs_diff(self.pre) <= 2 {
            ObjectStatus::AtPosition
        } else if self.pre > r.position {
            ObjectStatus::StoppedClosing
        } else {
            ObjectStatus::StoppedOpening
        }
    }

    fn get(&mut self, var: Var) -> u8 {
        self.tick();
        match var {
            Var::Act => self.act,
            Var::Atr => self.atr,
            Var::Gto => self.gto,
            Var::Pos => self.fingers.read().position,
            Var::Pre => self.pre,
            Var::Spe => self.spe,
            Var::For => self.force,
            Var::Sta => self.status.value(),
            Var::Obj => self.object().value(),
            Var::Flt => self.fault,
        }
    }

    fn set(&mut self, var: Var, value: u8, activation: Duration) {
        self.tick();
        match var {
            Var::Act => {
                self.act = u8::from(value != 0);
                if value == 0 {
                    self.status = Status::Reset;
                    self.activating_until = None;
                    self.gto = 0;
                    self.fingers.stop();
                } else if self.status == Status::Reset {
                    // The activation stroke: the fingers close and open once.
                    self.status = Status::Activating;
                    self.activating_until = Some(Instant::now() + activation);
                    self.fingers.go_to(0, 255, 255);
                }
            }
            Var::Atr => self.atr = value,
            Var::Pos => {}
            Var::Spe => self.spe = value,
            Var::For => self.force = value,
            Var::Gto => {
                self.gto = u8::from(value != 0);
                if self.gto == 1 {
                    if self.status == Status::Active {
                        self.fault = 0;
                        let from = self.fingers.read().position;
                        self.fingers.go_to(self.pre, self.spe, self.force);
                        self.started = Some((Instant::now(), from));
                    } else {
                        // "The activation bit must be set prior to action."
                        self.fault = 0x07;
                    }
                } else {
                    self.fingers.stop();
                }
            }
            // Read-only registers: written, they change nothing.
            Var::Pre | Var::Sta | Var::Obj | Var::Flt => {}
        }
        if var == Var::Pos {
            self.pre = value;
        }
    }
}

/// How the emulator serves.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotiqEmulatorConfig {
    /// Where it listens (default: 127.0.0.1:63352; port 0 for a free one).
    pub bind: SocketAddr,
    /// How long the activation stroke takes (default: 0.5 s).
    pub activation: Duration,
}

impl Default for RobotiqEmulatorConfig {
    fn default() -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], super::ROBOTIQ_PORT)),
            activation: Duration::from_millis(500),
        }
    }
}

/// The emulator: one thread accepting, one per connection. Stops when dropped.
pub struct RobotiqEmulator {
    registers: Arc<Mutex<Registers>>,
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for RobotiqEmulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RobotiqEmulator")
            .field("addr", &self.addr)
            .finish_non_exhaustive()
    }
}

fn lock(r: &Mutex<Registers>) -> MutexGuard<'_, Registers> {
    r.lock().unwrap_or_else(PoisonError::into_inner)
}

impl RobotiqEmulator {
    /// Serves `fingers` (reset, not activated).
    pub fn start(
        config: &RobotiqEmulatorConfig,
        fingers: Box<dyn EmulatedFingers>,
    ) -> Result<Self> {
        let listener = TcpListener::bind(config.bind)
            .map_err(|e| Error::io("binding the Robotiq emulator's port", &e))?;
        let addr = listener
            .local_addr()
            .map_err(|e| Error::io("reading the Robotiq emulator's port", &e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| Error::io("setting up the Robotiq emulator", &e))?;
        let registers = Arc::new(Mutex::new(Registers {
            act: 0,
            atr: 0,
            gto: 0,
            pre: 0,
            spe: 255,
            force: 255,
            status: Status::Reset,
            activating_until: None,
            fault: 0,
            started: None,
            fingers,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (r, s, activation) = (registers.clone(), stop.clone(), config.activation);
        let thread = std::thread::Builder::new()
            .name("robotiq-emulator".into())
            .spawn(move || accept(&listener, &r, &s, activation))
            .map_err(|e| Error::io("starting the Robotiq emulator", &e))?;
        Ok(Self {
            registers,
            addr,
            stop,
            thread: Some(thread),
        })
    }

    /// Where it listens.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The gripper's status.
    pub fn status(&self) -> Status {
        let mut r = lock(&self.registers);
        r.tick();
        r.status
    }

    /// The fingers' position (0 open, 255 closed).
    pub fn position(&self) -> u8 {
        lock(&self.registers).fingers.read().position
    }

    /// Sets a fault code (as a real gripper's overcurrent or overheating would).
    pub fn set_fault(&self, code: u8) {
        lock(&self.registers).fault = code;
    }

    /// Stops serving.
    pub fn shutdown(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for RobotiqEmulator {
    fn drop(&mut self) {
        self.halt();
    }
}

fn accept(
    listener: &TcpListener,
    registers: &Arc<Mutex<Registers>>,
    stop: &Arc<AtomicBool>,
    activation: Duration,
) {
    let mut sessions = Vec::new();
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (r, s) = (registers.clone(), stop.clone());
                sessions.push(std::thread::spawn(move || {
                    serve(stream, &r, &s, activation)
                }));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
    for s in sessions {
        let _ = s.join();
    }
}

/// Answers one connection's commands, each in one write.
fn serve(stream: TcpStream, registers: &Mutex<Registers>, stop: &AtomicBool, activation: Duration) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let _ = stream.set_nodelay(true);
    let Ok(mut writer) = stream.try_clone() else {
        return;
    };
    let mut reader = BufReader::new(stream);
    let mut line = String::new();
    while !stop.load(Ordering::SeqCst) {
        match reader.read_line(&mut line) {
            Ok(0) => return,
            Ok(_) if line.ends_with('\n') => {
                let reply = match Command::parse(line.trim()) {
                    Ok(Command::Get(v)) => format!("{} {}\n", v.name(), lock(registers).get(v)),
                    Ok(Command::Set(v, x)) => {
                        lock(registers).set(v, x, activation);
                        "ack\n".to_owned()
                    }
                    // What the URCap answers a command it does not know.
                    Err(_) => "?\n".to_owned(),
                };
                line.clear();
                if writer.write_all(reply.as_bytes()).is_err() {
                    return;
                }
            }
            Ok(_) => {}
            Err(e) if crate::error::timed_out(&e) => {}
            Err(_) => return,
        }
    }
}
