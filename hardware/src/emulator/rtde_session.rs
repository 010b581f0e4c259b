//! One RTDE connection to the emulated controller: answers the set-up, streams data packages
//! at the recipe's frequency once started, applies input packages.
//!
//! Two threads per connection: one reads and answers requests, one streams data packages.
//! The streamer times itself with `sleep` (socket read time-outs are only as fine as the
//! kernel's tick, too coarse for 500 Hz). Replies go out as the very next package after
//! each request, with no text message in between (SDU's ur_rtde reads the next package as
//! the reply); text messages are only sent once the synchronisation has started.

use std::collections::HashMap;
use std::io::Write;
use std::net::{Shutdown, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use super::shared::Shared;
use crate::rtde::{
    ClientMessage, ControllerMessage, FieldType, Fill, PROTOCOL_VERSION, PackageBuffer, RawPackage,
    Recipe, SetupReply, WarningLevel, input_type, output_type,
};

/// Longest wait for a client to take a package before the connection is dropped.
const WRITE_TIMEOUT: Duration = Duration::from_secs(1);
/// How long a thread waits when nothing is due, before it looks again.
const IDLE_POLL: Duration = Duration::from_millis(20);

struct Output {
    recipe: Recipe,
    period: Duration,
}

#[derive(Default)]
struct Streaming {
    output: Option<Output>,
    started: bool,
}

/// What both threads of a connection share.
struct Link {
    id: u64,
    writer: Mutex<TcpStream>,
    streaming: Mutex<Streaming>,
    closed: AtomicBool,
    shared: Arc<Shared>,
}

impl Link {
    fn streaming(&self) -> MutexGuard<'_, Streaming> {
        self.streaming
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
    }

    fn send(&self, message: &ControllerMessage) -> Result<(), ()> {
        let bytes = message.encode().map_err(|_| ())?;
        let mut writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
        writer.write_all(&bytes).map_err(|_| ())
    }

    fn close(&self) {
        self.closed.store(true, Ordering::SeqCst);
        if let Ok(writer) = self.writer.lock() {
            let _ = writer.shutdown(Shutdown::Both);
        }
    }

    fn running(&self) -> bool {
        !self.closed.load(Ordering::SeqCst) && !self.shared.stop.load(Ordering::SeqCst)
    }

    /// The streaming thread: data packages at the recipe's period, queued text messages.
    fn stream(&self) {
        let mut next_send = Instant::now();
        let mut was_started = false;
        while self.running() {
            let period = {
                let s = self.streaming();
                match (&s.output, s.started) {
                    (Some(output), true) => Some(output.period),
                    _ => None,
                }
            };
            let Some(period) = period else {
                was_started = false;
                std::thread::sleep(Duration::from_millis(5));
                continue;
            };
            if !was_started {
                was_started = true;
                next_send = Instant::now();
            }
            if self.shared.lock().frozen {
                std::thread::sleep(IDLE_POLL);
                next_send = Instant::now();
                continue;
            }
            let now = Instant::now();
            if now < next_send {
                std::thread::sleep(next_send - now);
                continue;
            }
            if self.send_package().is_err() {
                self.close();
                return;
            }
            next_send += period;
            if next_send + period < Instant::now() {
                // Fell behind (a loaded machine): skip ahead rather than burst.
                next_send = Instant::now() + period;
            }
        }
    }

    fn send_package(&self) -> Result<(), ()> {
        let texts = self.shared.lock().take_texts(self.id);
        for text in texts {
            self.send(&ControllerMessage::Text(text))?;
        }
        let message = {
            let s = self.streaming();
            let Some(output) = &s.output else {
                return Ok(());
            };
            let values: Vec<_> = {
                let controller = self.shared.lock();
                output
                    .recipe
                    .fields
                    .iter()
                    .map(|(name, t)| controller.output_value(name, *t))
                    .collect()
            };
            ControllerMessage::Data {
                recipe_id: output.recipe.id,
                values: output.recipe.encode(&values).map_err(|_| ())?,
            }
        };
        self.send(&message)
    }
}

/// The reading side of a connection.
pub(crate) struct Session {
    link: Arc<Link>,
    reader: TcpStream,
    buffer: PackageBuffer,
    inputs: HashMap<u8, Recipe>,
    next_input_id: u8,
}

impl Session {
    /// A session for `stream`; `None` if the socket cannot be shared between two threads.
    pub fn new(id: u64, stream: TcpStream, shared: Arc<Shared>) -> Option<Self> {
        let writer = stream.try_clone().ok()?;
        let _ = stream.set_nodelay(true);
        let _ = writer.set_write_timeout(Some(WRITE_TIMEOUT));
        Some(Self {
            link: Arc::new(Link {
                id,
                writer: Mutex::new(writer),
                streaming: Mutex::new(Streaming::default()),
                closed: AtomicBool::new(false),
                shared,
            }),
            reader: stream,
            buffer: PackageBuffer::default(),
            inputs: HashMap::new(),
            next_input_id: 1,
        })
    }

    /// Serves the connection until the client closes it, breaks the protocol, or the
    /// emulator stops.
    pub fn run(mut self) {
        self.link.shared.lock().open_session(self.link.id);
        let link = self.link.clone();
        let streamer = std::thread::Builder::new()
            .name("emulator-stream".into())
            .spawn(move || link.stream());
        if streamer.is_ok() {
            let _ = self.serve();
        }
        self.link.close();
        if let Ok(streamer) = streamer {
            let _ = streamer.join();
        }
        self.link.shared.lock().close_session(self.link.id);
    }

    fn serve(&mut self) -> Result<(), ()> {
        self.reader
            .set_read_timeout(Some(IDLE_POLL))
            .map_err(|_| ())?;
        while self.link.running() {
            if self.link.shared.lock().frozen {
                // A frozen controller neither reads nor writes.
                std::thread::sleep(IDLE_POLL);
                continue;
            }
            match self.buffer.fill_from(&mut self.reader) {
                Ok(Fill::Data | Fill::TimedOut) => {}
                Ok(Fill::Closed) | Err(_) => return Err(()),
            }
            loop {
                match self.buffer.next_package() {
                    Ok(Some(raw)) => self.handle(&raw)?,
                    Ok(None) => break,
                    // Out of step: a real controller drops such a client too.
                    Err(_) => return Err(()),
                }
            }
        }
        Ok(())
    }

    fn handle(&mut self, raw: &RawPackage) -> Result<(), ()> {
        let Ok(message) = ClientMessage::decode(raw) else {
            return Err(());
        };
        match message {
            ClientMessage::RequestProtocolVersion { version } => {
                let accepted = version == PROTOCOL_VERSION && !self.link.shared.refuse_protocol;
                self.link
                    .send(&ControllerMessage::ProtocolVersion { accepted })
            }
            ClientMessage::GetControllerVersion => {
                let version = self.link.shared.lock().version;
                self.link
                    .send(&ControllerMessage::ControllerVersion(version))
            }
            ClientMessage::Text(_) => Ok(()),
            ClientMessage::SetupOutputs {
                frequency_hz,
                names,
            } => self.setup_outputs(frequency_hz, &names),
            ClientMessage::SetupInputs { names } => self.setup_inputs(&names),
            ClientMessage::Start => {
                let accepted = self.link.streaming().output.is_some() || !self.inputs.is_empty();
                self.link.send(&ControllerMessage::Start { accepted })?;
                if accepted {
                    // After the reply, so the first data package follows it.
                    self.link.streaming().started = true;
                }
                Ok(())
            }
            ClientMessage::Pause => {
                self.link.streaming().started = false;
                self.link.send(&ControllerMessage::Pause { accepted: true })
            }
            ClientMessage::Data { recipe_id, values } => {
                self.apply(recipe_id, &values);
                Ok(())
            }
        }
    }

    fn setup_outputs(&mut self, frequency_hz: f64, names: &[String]) -> Result<(), ()> {
        let (version, rate) = {
            let c = self.link.shared.lock();
            (c.version, c.rate_hz)
        };
        let types: Vec<FieldType> = names
            .iter()
            .map(|n| output_type(n, &version).map_or(FieldType::NotFound, FieldType::Type))
            .collect();
        let complete = !names.is_empty() && types.iter().all(|t| matches!(t, FieldType::Type(_)));
        let reply = SetupReply {
            recipe_id: u8::from(complete),
            types,
        };
        if complete && let Ok(recipe) = Recipe::from_reply(names, &reply, "client") {
            // The controller's rate at most; a rate it cannot use gives its own.
            let hz = if frequency_hz.is_finite() && frequency_hz >= 1.0 {
                frequency_hz.min(rate)
            } else {
                rate
            };
            self.link.streaming().output = Some(Output {
                recipe,
                period: Duration::from_secs_f64(1.0 / hz),
            });
        }
        self.link.send(&ControllerMessage::SetupOutputs(reply))
    }

    fn setup_inputs(&mut self, names: &[String]) -> Result<(), ()> {
        let id = self.link.id;
        let types: Vec<FieldType> = {
            let c = self.link.shared.lock();
            names
                .iter()
                .map(|n| match input_type(n, &c.version) {
                    None => FieldType::NotFound,
                    Some(_) if c.in_use_by_other(n, id) => FieldType::InUse,
                    Some(t) => FieldType::Type(t),
                })
                .collect()
        };
        let complete = !names.is_empty()
            && types.iter().all(|t| matches!(t, FieldType::Type(_)))
            && self.next_input_id != 0;
        let recipe_id = if complete { self.next_input_id } else { 0 };
        let reply = SetupReply { recipe_id, types };
        if complete && let Ok(recipe) = Recipe::from_reply(names, &reply, "client") {
            self.link.shared.lock().claim(names, id);
            self.inputs.insert(recipe_id, recipe);
            self.next_input_id = self.next_input_id.wrapping_add(1);
        }
        self.link.send(&ControllerMessage::SetupInputs(reply))
    }

    fn apply(&mut self, recipe_id: u8, values: &[u8]) {
        let now = Instant::now();
        let Some(recipe) = self.inputs.get(&recipe_id) else {
            self.link.shared.lock().broadcast(
                &format!("RTDE: data package for unknown input recipe {recipe_id}"),
                WarningLevel::Error,
            );
            return;
        };
        match recipe.decode(values) {
            Ok(values) => self
                .link
                .shared
                .lock()
                .apply_inputs(&recipe.fields, &values, now),
            Err(e) => self
                .link
                .shared
                .lock()
                .broadcast(&format!("RTDE: {e}"), WarningLevel::Error),
        }
    }
}
