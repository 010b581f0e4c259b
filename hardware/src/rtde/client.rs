//! An RTDE client: connects with a time-out, negotiates protocol 2, reads the controller's
//! version, sets up recipes, starts the synchronisation, then receives data packages on a
//! thread of its own into a shared latest sample.
//!
//! Every step is bounded: the connect, each reply and the data stream have time-outs, so a
//! dead, frozen or babbling controller ends in an [`Error`], never in a hang or a panic.
//!
//! # Example
//! ```no_run
//! use hvs_hardware::rtde::{RtdeClient, RtdeConfig};
//! let mut client = RtdeClient::connect(&RtdeConfig::new("192.168.1.10"))?;
//! let rate = client.controller_version().rtde_rate_hz();
//! client.setup_outputs(&["timestamp", "actual_q"], rate)?;
//! let stream = client.start()?;
//! let sample = stream.wait_for_sample(std::time::Duration::from_secs(1))?;
//! println!("{:?}", sample.values);
//! # Ok::<(), hvs_hardware::Error>(())
//! ```

use std::io::{ErrorKind, Write};
use std::net::{Shutdown, SocketAddr, TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::framing::{Fill, PackageBuffer};
use super::protocol::{
    ClientMessage, ControllerMessage, ControllerVersion, PROTOCOL_VERSION, PackageType, RawPackage,
    TextMessage,
};
use super::recipe::Recipe;
use super::types::Value;
use crate::error::{Error, Result};

/// The controller's RTDE port.
pub const RTDE_PORT: u16 = 30004;

/// Text messages kept for [`RtdeStream::take_text_messages`]; older ones are dropped.
const MAX_KEPT_TEXTS: usize = 64;

/// How the client connects and how long it waits.
#[derive(Debug, Clone, PartialEq)]
pub struct RtdeConfig {
    /// The controller's host name or address.
    pub host: String,
    /// Its RTDE port (default: 30004).
    pub port: u16,
    /// Longest wait for the TCP connection (default: 1 s).
    pub connect_timeout: Duration,
    /// Longest wait for each set-up reply, and for a send (default: 1 s).
    pub reply_timeout: Duration,
    /// Longest gap between data packages after the start before the connection is declared
    /// lost (default: 1 s; the controller sends at 125 or 500 Hz).
    pub stream_timeout: Duration,
}

impl RtdeConfig {
    /// Defaults for `host`.
    pub fn new(host: impl Into<String>) -> Self {
        Self {
            host: host.into(),
            port: RTDE_PORT,
            connect_timeout: Duration::from_secs(1),
            reply_timeout: Duration::from_secs(1),
            stream_timeout: Duration::from_secs(1),
        }
    }

    /// The same with another port.
    pub fn with_port(mut self, port: u16) -> Self {
        self.port = port;
        self
    }
}

/// Opens a TCP connection to `host:port`, trying each address it resolves to, within
/// `timeout` each.
pub(crate) fn connect_tcp(
    what: &'static str,
    host: &str,
    port: u16,
    timeout: Duration,
) -> Result<(TcpStream, SocketAddr)> {
    if timeout.is_zero() {
        return Err(Error::InvalidConfig {
            name: "connect time-out",
            reason: "must be above zero".into(),
        });
    }
    let addrs: Vec<SocketAddr> = (host, port)
        .to_socket_addrs()
        .map_err(|e| Error::Resolve {
            host: host.to_owned(),
            message: e.to_string(),
        })?
        .collect();
    let mut last = Error::Resolve {
        host: host.to_owned(),
        message: "no address".into(),
    };
    for addr in addrs {
        match TcpStream::connect_timeout(&addr, timeout) {
            Ok(stream) => {
                // Small packages at a high rate: no Nagle delay.
                stream
                    .set_nodelay(true)
                    .map_err(|e| Error::io("setting TCP_NODELAY", &e))?;
                return Ok((stream, addr));
            }
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {
                last = Error::ConnectTimeout {
                    what,
                    addr: addr.to_string(),
                    timeout_ms: millis(timeout),
                };
            }
            Err(e) => {
                last = Error::Connect {
                    what,
                    addr: addr.to_string(),
                    kind: e.kind(),
                    message: e.to_string(),
                };
            }
        }
    }
    Err(last)
}

pub(crate) fn millis(d: Duration) -> u64 {
    u64::try_from(d.as_millis()).unwrap_or(u64::MAX)
}

fn lost(peer: &str, during: &'static str, e: &std::io::Error) -> Error {
    Error::ConnectionLost {
        peer: peer.to_owned(),
        during,
        reason: e.to_string(),
    }
}

fn write_all(stream: &mut TcpStream, bytes: &[u8], peer: &str) -> Result<()> {
    stream.write_all(bytes).map_err(|e| match e.kind() {
        ErrorKind::WouldBlock | ErrorKind::TimedOut => Error::Io {
            what: "sending to the controller (its receive buffer stays full)",
            kind: e.kind(),
            message: e.to_string(),
        },
        _ => lost(peer, "sending", &e),
    })
}

/// A connected client during set-up: protocol negotiated, controller version known.
#[derive(Debug)]
pub struct RtdeClient {
    stream: TcpStream,
    peer: String,
    buffer: PackageBuffer,
    config: RtdeConfig,
    version: ControllerVersion,
    output: Option<Recipe>,
    inputs: Vec<Recipe>,
    texts: Vec<TextMessage>,
}

impl RtdeClient {
    /// Connects, negotiates protocol version 2 and reads the controller's version.
    ///
    /// Errors: [`Error::ConnectTimeout`], [`Error::Connect`] (refused, unreachable),
    /// [`Error::ProtocolVersionRefused`], [`Error::ReadTimeout`] (no reply),
    /// [`Error::Protocol`] (the peer does not speak RTDE), [`Error::ConnectionLost`].
    pub fn connect(config: &RtdeConfig) -> Result<Self> {
        let (stream, addr) =
            connect_tcp("RTDE", &config.host, config.port, config.connect_timeout)?;
        stream
            .set_write_timeout(Some(config.reply_timeout.max(Duration::from_millis(1))))
            .map_err(|e| Error::io("setting the write time-out", &e))?;
        let mut client = Self {
            stream,
            peer: addr.to_string(),
            buffer: PackageBuffer::default(),
            config: config.clone(),
            version: ControllerVersion::new(0, 0, 0, 0),
            output: None,
            inputs: Vec::new(),
            texts: Vec::new(),
        };
        client.send(&ClientMessage::RequestProtocolVersion {
            version: PROTOCOL_VERSION,
        })?;
        match client.reply(
            PackageType::RequestProtocolVersion,
            "the protocol version reply",
        )? {
            ControllerMessage::ProtocolVersion { accepted: true } => {}
            _ => {
                return Err(Error::ProtocolVersionRefused {
                    peer: client.peer,
                    requested: PROTOCOL_VERSION,
                });
            }
        }
        client.send(&ClientMessage::GetControllerVersion)?;
        if let ControllerMessage::ControllerVersion(v) =
            client.reply(PackageType::GetControllerVersion, "the controller version")?
        {
            client.version = v;
        }
        Ok(client)
    }

    /// The controller's software version.
    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// The peer's address.
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// Sets up the output recipe: `names` at `frequency_hz` (the controller's rate at most:
    /// [`ControllerVersion::rtde_rate_hz`]).
    ///
    /// Errors: [`Error::VariablesNotFound`] naming every unknown variable.
    pub fn setup_outputs(&mut self, names: &[&str], frequency_hz: f64) -> Result<Recipe> {
        if !(frequency_hz.is_finite() && frequency_hz > 0.0) {
            return Err(Error::InvalidConfig {
                name: "RTDE output frequency",
                reason: format!("{frequency_hz} Hz is not a positive rate"),
            });
        }
        let names: Vec<String> = names.iter().map(|s| (*s).to_owned()).collect();
        self.send(&ClientMessage::SetupOutputs {
            frequency_hz,
            names: names.clone(),
        })?;
        let ControllerMessage::SetupOutputs(reply) =
            self.reply(PackageType::SetupOutputs, "the output set-up reply")?
        else {
            return Err(self.unexpected("the output set-up reply", PackageType::SetupOutputs));
        };
        let recipe = Recipe::from_reply(&names, &reply, &self.peer)?;
        self.output = Some(recipe.clone());
        Ok(recipe)
    }

    /// Sets up an input recipe of `names`.
    ///
    /// Errors: [`Error::VariablesNotFound`], [`Error::VariablesInUse`] (another client or a
    /// fieldbus writes one of them).
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<Recipe> {
        let names: Vec<String> = names.iter().map(|s| (*s).to_owned()).collect();
        self.send(&ClientMessage::SetupInputs {
            names: names.clone(),
        })?;
        let ControllerMessage::SetupInputs(reply) =
            self.reply(PackageType::SetupInputs, "the input set-up reply")?
        else {
            return Err(self.unexpected("the input set-up reply", PackageType::SetupInputs));
        };
        let recipe = Recipe::from_reply(&names, &reply, &self.peer)?;
        self.inputs.push(recipe.clone());
        Ok(recipe)
    }

    /// Sends input values (a `U` package) for `recipe`.
    pub fn send_inputs(&mut self, recipe: &Recipe, values: &[Value]) -> Result<()> {
        let bytes = encode_inputs(recipe, values, &self.peer)?;
        write_all(&mut self.stream, &bytes, &self.peer)
    }

    /// Starts the synchronisation and hands the connection to a receive thread.
    ///
    /// Errors: no output recipe set up ([`Error::InvalidConfig`]), [`Error::Refused`].
    pub fn start(mut self) -> Result<RtdeStream> {
        let Some(output) = self.output.clone() else {
            return Err(Error::InvalidConfig {
                name: "RTDE output recipe",
                reason: "set up the outputs before starting".into(),
            });
        };
        self.send(&ClientMessage::Start)?;
        match self.reply(PackageType::Start, "the start reply")? {
            ControllerMessage::Start { accepted: true } => {}
            _ => return Err(Error::Refused { what: "start" }),
        }
        RtdeStream::spawn(self, output)
    }

    fn send(&mut self, message: &ClientMessage) -> Result<()> {
        let bytes = message.encode().map_err(|source| Error::Protocol {
            peer: self.peer.clone(),
            source,
        })?;
        write_all(&mut self.stream, &bytes, &self.peer)
    }

    fn unexpected(&self, expected: &'static str, got: PackageType) -> Error {
        Error::UnexpectedPackage {
            peer: self.peer.clone(),
            expected,
            got: got.letter(),
        }
    }

    /// The next reply of type `expected`; text messages in between are kept, early data
    /// packages skipped, anything else is an error.
    fn reply(&mut self, expected: PackageType, what: &'static str) -> Result<ControllerMessage> {
        let deadline = Instant::now() + self.config.reply_timeout;
        loop {
            let raw = self.next_package(deadline, what)?;
            if raw.package_type == expected {
                return ControllerMessage::decode(&raw).map_err(|source| Error::Protocol {
                    peer: self.peer.clone(),
                    source,
                });
            }
            match raw.package_type {
                PackageType::TextMessage => {
                    if let Ok(ControllerMessage::Text(t)) = ControllerMessage::decode(&raw) {
                        self.texts.push(t);
                    }
                }
                PackageType::DataPackage => {}
                other => return Err(self.unexpected(what, other)),
            }
        }
    }

    fn next_package(&mut self, deadline: Instant, what: &'static str) -> Result<RawPackage> {
        loop {
            match self.buffer.next_package() {
                Ok(Some(raw)) => return Ok(raw),
                Ok(None) => {}
                Err(source) => {
                    return Err(Error::Protocol {
                        peer: self.peer.clone(),
                        source,
                    });
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(Error::ReadTimeout {
                    peer: self.peer.clone(),
                    waiting_for: what,
                    timeout_ms: millis(self.config.reply_timeout),
                });
            }
            let wait = (deadline - now).max(Duration::from_millis(1));
            self.stream
                .set_read_timeout(Some(wait))
                .map_err(|e| Error::io("setting the read time-out", &e))?;
            match self.buffer.fill_from(&mut self.stream) {
                Ok(Fill::Data | Fill::TimedOut) => {}
                Ok(Fill::Closed) => {
                    return Err(Error::ConnectionLost {
                        peer: self.peer.clone(),
                        during: what,
                        reason: "the controller closed the connection".into(),
                    });
                }
                Err(e) => return Err(lost(&self.peer, what, &e)),
            }
        }
    }
}

fn encode_inputs(recipe: &Recipe, values: &[Value], peer: &str) -> Result<Vec<u8>> {
    let protocol = |source| Error::Protocol {
        peer: peer.to_owned(),
        source,
    };
    let values = recipe.encode(values).map_err(protocol)?;
    ClientMessage::Data {
        recipe_id: recipe.id,
        values,
    }
    .encode()
    .map_err(protocol)
}

/// One data package, decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// When it was received (this machine's clock).
    pub received_at: Instant,
    /// Its number since the start (0 for the first).
    pub index: u64,
    /// The values, in the output recipe's order.
    pub values: Vec<Value>,
}

#[derive(Debug, Default)]
struct Latest {
    sample: Option<Arc<Sample>>,
    fault: Option<Error>,
    texts: Vec<TextMessage>,
    pause_reply: Option<bool>,
}

#[derive(Debug)]
struct Shared {
    latest: Mutex<Latest>,
    changed: Condvar,
    stop: AtomicBool,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Latest> {
        // A poisoned lock only means a reader panicked while holding it; the data stays usable.
        self.latest.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// A started connection: a thread receives the data packages; inputs are sent from any
/// thread (`&self`). Dropping it closes the connection and joins the thread.
#[derive(Debug)]
pub struct RtdeStream {
    writer: Mutex<TcpStream>,
    peer: String,
    version: ControllerVersion,
    output: Recipe,
    inputs: Vec<Recipe>,
    shared: Arc<Shared>,
    reader: Option<JoinHandle<()>>,
    started_at: Instant,
    reply_timeout: Duration,
}

impl RtdeStream {
    fn spawn(client: RtdeClient, output: Recipe) -> Result<Self> {
        let reader_stream = client
            .stream
            .try_clone()
            .map_err(|e| Error::io("cloning the RTDE socket", &e))?;
        let shared = Arc::new(Shared {
            latest: Mutex::new(Latest {
                texts: client.texts,
                ..Latest::default()
            }),
            changed: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let context = ReaderContext {
            stream: reader_stream,
            buffer: client.buffer,
            peer: client.peer.clone(),
            output: output.clone(),
            shared: shared.clone(),
            stream_timeout: client.config.stream_timeout,
        };
        let reader = std::thread::Builder::new()
            .name("rtde-receive".into())
            .spawn(move || context.run())
            .map_err(|e| Error::io("starting the RTDE receive thread", &e))?;
        Ok(Self {
            writer: Mutex::new(client.stream),
            peer: client.peer,
            version: client.version,
            output,
            inputs: client.inputs,
            shared,
            reader: Some(reader),
            started_at: Instant::now(),
            reply_timeout: client.config.reply_timeout,
        })
    }

    /// The controller's software version.
    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// The output recipe.
    pub fn output_recipe(&self) -> &Recipe {
        &self.output
    }

    /// The input recipes, in set-up order.
    pub fn input_recipes(&self) -> &[Recipe] {
        &self.inputs
    }

    /// The peer's address.
    pub fn peer(&self) -> &str {
        &self.peer
    }

    /// The newest sample. Errors: the stream's fault (connection lost, time-out, invalid
    /// data) once it has one, else [`Error::NoData`] before the first package.
    pub fn latest(&self) -> Result<Arc<Sample>> {
        let latest = self.shared.lock();
        if let Some(fault) = &latest.fault {
            return Err(fault.clone());
        }
        latest.sample.clone().ok_or(Error::NoData {
            waited_ms: millis(self.started_at.elapsed()),
        })
    }

    /// The newest sample, even after a fault.
    pub fn last_sample(&self) -> Option<Arc<Sample>> {
        self.shared.lock().sample.clone()
    }

    /// The stream's fault, if it has one.
    pub fn fault(&self) -> Option<Error> {
        self.shared.lock().fault.clone()
    }

    /// Waits up to `timeout` for a sample newer than number `after` (`None`: any sample).
    pub fn wait_for_sample_after(
        &self,
        after: Option<u64>,
        timeout: Duration,
    ) -> Result<Arc<Sample>> {
        let deadline = Instant::now() + timeout;
        let mut latest = self.shared.lock();
        loop {
            if let Some(fault) = &latest.fault {
                return Err(fault.clone());
            }
            if let Some(sample) = &latest.sample
                && after.is_none_or(|a| sample.index > a)
            {
                return Ok(sample.clone());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(Error::ReadTimeout {
                    peer: self.peer.clone(),
                    waiting_for: "a data package",
                    timeout_ms: millis(timeout),
                });
            }
            latest = self
                .shared
                .changed
                .wait_timeout(latest, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// Waits up to `timeout` for the first sample.
    pub fn wait_for_sample(&self, timeout: Duration) -> Result<Arc<Sample>> {
        self.wait_for_sample_after(None, timeout)
    }

    /// The text messages received since the last call.
    pub fn take_text_messages(&self) -> Vec<TextMessage> {
        std::mem::take(&mut self.shared.lock().texts)
    }

    /// Sends input values for `recipe` (one of [`RtdeStream::input_recipes`]).
    pub fn send_inputs(&self, recipe: &Recipe, values: &[Value]) -> Result<()> {
        if let Some(fault) = self.fault() {
            return Err(fault);
        }
        let bytes = encode_inputs(recipe, values, &self.peer)?;
        let mut writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
        write_all(&mut writer, &bytes, &self.peer)
    }

    /// Pauses the synchronisation (the controller stops sending data packages).
    pub fn pause(&self) -> Result<()> {
        self.shared.lock().pause_reply = None;
        let bytes = ClientMessage::Pause
            .encode()
            .map_err(|source| Error::Protocol {
                peer: self.peer.clone(),
                source,
            })?;
        {
            let mut writer = self.writer.lock().unwrap_or_else(PoisonError::into_inner);
            write_all(&mut writer, &bytes, &self.peer)?;
        }
        let deadline = Instant::now() + self.reply_timeout;
        let mut latest = self.shared.lock();
        loop {
            if let Some(accepted) = latest.pause_reply {
                return if accepted {
                    Ok(())
                } else {
                    Err(Error::Refused { what: "pause" })
                };
            }
            if let Some(fault) = &latest.fault {
                return Err(fault.clone());
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(Error::ReadTimeout {
                    peer: self.peer.clone(),
                    waiting_for: "the pause reply",
                    timeout_ms: millis(self.reply_timeout),
                });
            }
            latest = self
                .shared
                .changed
                .wait_timeout(latest, deadline - now)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// Closes the connection and waits for the receive thread.
    pub fn close(mut self) {
        self.shut_down();
    }

    fn shut_down(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Ok(writer) = self.writer.lock() {
            let _ = writer.shutdown(Shutdown::Both);
        }
        if let Some(reader) = self.reader.take() {
            let _ = reader.join();
        }
    }
}

impl Drop for RtdeStream {
    fn drop(&mut self) {
        self.shut_down();
    }
}

/// How often the receive thread wakes when no byte comes, to check for a stop.
const POLL: Duration = Duration::from_millis(20);

struct ReaderContext {
    stream: TcpStream,
    buffer: PackageBuffer,
    peer: String,
    output: Recipe,
    shared: Arc<Shared>,
    stream_timeout: Duration,
}

impl ReaderContext {
    fn run(mut self) {
        let fault = self.receive();
        if !self.shared.stop.load(Ordering::SeqCst) {
            self.shared.lock().fault = Some(fault);
        } else {
            self.shared.lock().fault.get_or_insert(Error::Closed);
        }
        self.shared.changed.notify_all();
    }

    /// Receives until something goes wrong; returns what.
    fn receive(&mut self) -> Error {
        if let Err(e) = self.stream.set_read_timeout(Some(POLL)) {
            return Error::io("setting the read time-out", &e);
        }
        let mut last_data = Instant::now();
        let mut index = 0u64;
        loop {
            if self.shared.stop.load(Ordering::SeqCst) {
                return Error::Closed;
            }
            loop {
                match self.buffer.next_package() {
                    Ok(Some(raw)) => {
                        if let Err(e) = self.handle(&raw, &mut index) {
                            return e;
                        }
                        if raw.package_type == PackageType::DataPackage {
                            last_data = Instant::now();
                        }
                    }
                    Ok(None) => break,
                    Err(source) => {
                        return Error::Protocol {
                            peer: self.peer.clone(),
                            source,
                        };
                    }
                }
            }
            match self.buffer.fill_from(&mut self.stream) {
                Ok(Fill::Data) => {}
                Ok(Fill::TimedOut) => {
                    if last_data.elapsed() > self.stream_timeout {
                        return Error::ReadTimeout {
                            peer: self.peer.clone(),
                            waiting_for: "data packages",
                            timeout_ms: millis(self.stream_timeout),
                        };
                    }
                }
                Ok(Fill::Closed) => {
                    return Error::ConnectionLost {
                        peer: self.peer.clone(),
                        during: "receiving data packages",
                        reason: "the controller closed the connection".into(),
                    };
                }
                Err(e) => return lost(&self.peer, "receiving data packages", &e),
            }
        }
    }

    fn handle(&self, raw: &RawPackage, index: &mut u64) -> Result<()> {
        let protocol = |source| Error::Protocol {
            peer: self.peer.clone(),
            source,
        };
        match ControllerMessage::decode(raw).map_err(protocol)? {
            ControllerMessage::Data { recipe_id, values } => {
                if recipe_id != self.output.id {
                    return Err(protocol(crate::ProtocolError::WrongRecipe {
                        expected: self.output.id,
                        actual: recipe_id,
                    }));
                }
                let values = self.output.decode(&values).map_err(protocol)?;
                let sample = Arc::new(Sample {
                    received_at: Instant::now(),
                    index: *index,
                    values,
                });
                *index += 1;
                self.shared.lock().sample = Some(sample);
                self.shared.changed.notify_all();
            }
            ControllerMessage::Text(t) => {
                let mut latest = self.shared.lock();
                if latest.texts.len() >= MAX_KEPT_TEXTS {
                    latest.texts.remove(0);
                }
                latest.texts.push(t);
            }
            ControllerMessage::Pause { accepted } => {
                self.shared.lock().pause_reply = Some(accepted);
                self.shared.changed.notify_all();
            }
            // Late replies to set-ups or a repeated start: nothing to do.
            _ => {}
        }
        Ok(())
    }
}
