//! The RTDE protocol 2 messages, both ways, as bytes.
//!
//! Every package is a 3-byte header, `uint16` size (big-endian, the header included) and a
//! `uint8` type letter, then the payload:
//!
//! | type | client → controller | controller → client |
//! |------|---------------------|---------------------|
//! | `V`  | `uint16` protocol version | `uint8` accepted |
//! | `v`  | (empty) | 4 × `uint32`: major, minor, bugfix, build |
//! | `M`  | text message (below) | text message |
//! | `O`  | `double` frequency (Hz), names comma-separated | `uint8` recipe id, types comma-separated (`NOT_FOUND`) |
//! | `I`  | names comma-separated | `uint8` recipe id, types comma-separated (`NOT_FOUND`, `IN_USE`) |
//! | `S`  | (empty) | `uint8` accepted |
//! | `P`  | (empty) | `uint8` accepted |
//! | `U`  | `uint8` recipe id, values | `uint8` recipe id, values |
//!
//! A protocol-2 text message is `uint8` length + message, `uint8` length + source, `uint8`
//! warning level (0 exception, 1 error, 2 warning, 3 info). All numbers are big-endian.
//!
//! Decoding never panics: short, long, unknown or inconsistent input is a [`ProtocolError`].

use super::types::{ByteReader, DataType};
use crate::error::ProtocolError;

/// Bytes in a package header.
pub const HEADER_LEN: usize = 3;
/// The protocol version this crate speaks.
pub const PROTOCOL_VERSION: u16 = 2;
/// The largest package the size field can describe.
pub const MAX_PACKAGE_LEN: usize = u16::MAX as usize;

/// A package type letter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PackageType {
    /// `V`: request protocol version.
    RequestProtocolVersion,
    /// `v`: get the controller (URControl) version.
    GetControllerVersion,
    /// `M`: text message.
    TextMessage,
    /// `U`: data package.
    DataPackage,
    /// `O`: set up outputs.
    SetupOutputs,
    /// `I`: set up inputs.
    SetupInputs,
    /// `S`: start the synchronisation.
    Start,
    /// `P`: pause the synchronisation.
    Pause,
}

impl PackageType {
    /// The type byte.
    pub fn byte(self) -> u8 {
        match self {
            PackageType::RequestProtocolVersion => b'V',
            PackageType::GetControllerVersion => b'v',
            PackageType::TextMessage => b'M',
            PackageType::DataPackage => b'U',
            PackageType::SetupOutputs => b'O',
            PackageType::SetupInputs => b'I',
            PackageType::Start => b'S',
            PackageType::Pause => b'P',
        }
    }

    /// The type letter.
    pub fn letter(self) -> char {
        char::from(self.byte())
    }

    /// The type of byte `b`.
    pub fn from_byte(b: u8) -> Result<Self, ProtocolError> {
        Ok(match b {
            b'V' => PackageType::RequestProtocolVersion,
            b'v' => PackageType::GetControllerVersion,
            b'M' => PackageType::TextMessage,
            b'U' => PackageType::DataPackage,
            b'O' => PackageType::SetupOutputs,
            b'I' => PackageType::SetupInputs,
            b'S' => PackageType::Start,
            b'P' => PackageType::Pause,
            other => return Err(ProtocolError::UnknownType { type_byte: other }),
        })
    }
}

/// A package split into its type and payload, not interpreted yet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawPackage {
    /// The type.
    pub package_type: PackageType,
    /// The payload (the bytes after the header).
    pub payload: Vec<u8>,
}

/// Checks a 3-byte header and returns (total size, type).
///
/// Errors: fewer than 3 bytes, a size below 3 or above `max_len`, an unknown type.
pub fn decode_header(bytes: &[u8], max_len: usize) -> Result<(usize, PackageType), ProtocolError> {
    if bytes.len() < HEADER_LEN {
        return Err(ProtocolError::HeaderTooShort {
            available: bytes.len(),
        });
    }
    let size = u16::from_be_bytes([bytes[0], bytes[1]]);
    if usize::from(size) < HEADER_LEN {
        return Err(ProtocolError::SizeTooSmall { size });
    }
    if usize::from(size) > max_len {
        return Err(ProtocolError::SizeTooLarge {
            size: usize::from(size),
            max: max_len,
        });
    }
    Ok((usize::from(size), PackageType::from_byte(bytes[2])?))
}

/// Decodes one complete package (`bytes` holds exactly one).
pub fn decode_package(bytes: &[u8]) -> Result<RawPackage, ProtocolError> {
    let (size, package_type) = decode_header(bytes, MAX_PACKAGE_LEN)?;
    if size != bytes.len() {
        return Err(ProtocolError::SizeMismatch {
            declared: size,
            actual: bytes.len(),
        });
    }
    Ok(RawPackage {
        package_type,
        payload: bytes[HEADER_LEN..].to_vec(),
    })
}

/// A header plus `payload`. Errors when the whole does not fit the 16-bit size.
pub fn encode_package(package_type: PackageType, payload: &[u8]) -> Result<Vec<u8>, ProtocolError> {
    let size = HEADER_LEN + payload.len();
    let size16 = u16::try_from(size).map_err(|_| ProtocolError::SizeTooLarge {
        size,
        max: MAX_PACKAGE_LEN,
    })?;
    let mut out = Vec::with_capacity(size);
    out.extend_from_slice(&size16.to_be_bytes());
    out.push(package_type.byte());
    out.extend_from_slice(payload);
    Ok(out)
}

/// The controller's software version (`v` reply).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ControllerVersion {
    /// 3 for CB3 controllers, 5 for e-Series.
    pub major: u32,
    /// Minor version.
    pub minor: u32,
    /// Bug-fix version.
    pub bugfix: u32,
    /// Build number.
    pub build: u32,
}

impl ControllerVersion {
    /// A version.
    pub const fn new(major: u32, minor: u32, bugfix: u32, build: u32) -> Self {
        Self {
            major,
            minor,
            bugfix,
            build,
        }
    }

    /// Whether it is an e-Series (5.x or later) controller.
    pub fn is_e_series(&self) -> bool {
        self.major >= 5
    }

    /// The controller's RTDE rate: 500 Hz on e-Series, 125 Hz on CB3.
    pub fn rtde_rate_hz(&self) -> f64 {
        if self.is_e_series() { 500.0 } else { 125.0 }
    }
}

impl std::fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}.{}.{}.{}",
            self.major, self.minor, self.bugfix, self.build
        )
    }
}

/// The warning level of a text message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WarningLevel {
    /// 0.
    Exception,
    /// 1.
    Error,
    /// 2.
    Warning,
    /// 3.
    Info,
    /// Any other byte.
    Other(u8),
}

impl WarningLevel {
    /// The wire byte.
    pub fn byte(self) -> u8 {
        match self {
            WarningLevel::Exception => 0,
            WarningLevel::Error => 1,
            WarningLevel::Warning => 2,
            WarningLevel::Info => 3,
            WarningLevel::Other(b) => b,
        }
    }

    /// The level of wire byte `b`.
    pub fn from_byte(b: u8) -> Self {
        match b {
            0 => WarningLevel::Exception,
            1 => WarningLevel::Error,
            2 => WarningLevel::Warning,
            3 => WarningLevel::Info,
            other => WarningLevel::Other(other),
        }
    }
}

/// A protocol-2 text message (`M`), either way.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// The text (at most 255 bytes).
    pub message: String,
    /// Who sent it (at most 255 bytes).
    pub source: String,
    /// How serious.
    pub level: WarningLevel,
}

impl TextMessage {
    fn encode(&self, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
        for (what, text) in [
            ("text message", &self.message),
            ("message source", &self.source),
        ] {
            let len = u8::try_from(text.len()).map_err(|_| ProtocolError::TextTooLong {
                what,
                len: text.len(),
            })?;
            out.push(len);
            out.extend_from_slice(text.as_bytes());
        }
        out.push(self.level.byte());
        Ok(())
    }

    fn decode(r: &mut ByteReader<'_>) -> Result<Self, ProtocolError> {
        let n = usize::from(r.u8()?);
        let message = utf8(r.take(n)?, "text message")?;
        let n = usize::from(r.u8()?);
        let source = utf8(r.take(n)?, "message source")?;
        let level = WarningLevel::from_byte(r.u8()?);
        Ok(Self {
            message,
            source,
            level,
        })
    }
}

/// One field's answer in a setup reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FieldType {
    /// The variable exists and has this type.
    Type(DataType),
    /// `NOT_FOUND`: the controller does not know the name.
    NotFound,
    /// `IN_USE`: another client or a fieldbus already writes this input.
    InUse,
}

impl FieldType {
    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            FieldType::Type(t) => t.name(),
            FieldType::NotFound => "NOT_FOUND",
            FieldType::InUse => "IN_USE",
        }
    }

    fn from_name(name: &str) -> Result<Self, ProtocolError> {
        match name {
            "NOT_FOUND" => Ok(FieldType::NotFound),
            "IN_USE" => Ok(FieldType::InUse),
            other => DataType::from_name(other)
                .map(FieldType::Type)
                .ok_or_else(|| ProtocolError::UnknownDataType {
                    name: other.to_owned(),
                }),
        }
    }
}

/// A setup reply (`O` or `I` from the controller).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetupReply {
    /// The recipe's id (0 when the recipe was refused).
    pub recipe_id: u8,
    /// One answer per name asked for, in order.
    pub types: Vec<FieldType>,
}

/// A package from a client to the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum ClientMessage {
    /// `V`: asks for a protocol version.
    RequestProtocolVersion {
        /// The version (2).
        version: u16,
    },
    /// `v`: asks for the controller version.
    GetControllerVersion,
    /// `M`: a text message for the controller's log.
    Text(TextMessage),
    /// `O`: asks for outputs at a frequency.
    SetupOutputs {
        /// Hz (the controller's rate at most).
        frequency_hz: f64,
        /// Variable names.
        names: Vec<String>,
    },
    /// `I`: asks to write inputs.
    SetupInputs {
        /// Variable names.
        names: Vec<String>,
    },
    /// `S`: start.
    Start,
    /// `P`: pause.
    Pause,
    /// `U`: input values for a recipe.
    Data {
        /// The input recipe.
        recipe_id: u8,
        /// The values, encoded by the recipe.
        values: Vec<u8>,
    },
}

impl ClientMessage {
    /// The package type.
    pub fn package_type(&self) -> PackageType {
        match self {
            ClientMessage::RequestProtocolVersion { .. } => PackageType::RequestProtocolVersion,
            ClientMessage::GetControllerVersion => PackageType::GetControllerVersion,
            ClientMessage::Text(_) => PackageType::TextMessage,
            ClientMessage::SetupOutputs { .. } => PackageType::SetupOutputs,
            ClientMessage::SetupInputs { .. } => PackageType::SetupInputs,
            ClientMessage::Start => PackageType::Start,
            ClientMessage::Pause => PackageType::Pause,
            ClientMessage::Data { .. } => PackageType::DataPackage,
        }
    }

    /// The package's bytes, header included.
    pub fn encode(&self) -> Result<Vec<u8>, ProtocolError> {
        let mut p = Vec::new();
        match self {
            ClientMessage::RequestProtocolVersion { version } => {
                p.extend_from_slice(&version.to_be_bytes());
            }
            ClientMessage::GetControllerVersion | ClientMessage::Start | ClientMessage::Pause => {}
            ClientMessage::Text(t) => t.encode(&mut p)?,
            ClientMessage::SetupOutputs {
                frequency_hz,
                names,
            } => {
                p.extend_from_slice(&frequency_hz.to_be_bytes());
                p.extend_from_slice(names.join(",").as_bytes());
            }
            ClientMessage::SetupInputs { names } => p.extend_from_slice(names.join(",").as_bytes()),
            ClientMessage::Data { recipe_id, values } => {
                p.push(*recipe_id);
                p.extend_from_slice(values);
            }
        }
        encode_package(self.package_type(), &p)
    }

    /// Interprets a package from a client.
    pub fn decode(raw: &RawPackage) -> Result<Self, ProtocolError> {
        let mut r = ByteReader::new(&raw.payload);
        let message = match raw.package_type {
            PackageType::RequestProtocolVersion => {
                ClientMessage::RequestProtocolVersion { version: r.u16()? }
            }
            PackageType::GetControllerVersion => ClientMessage::GetControllerVersion,
            PackageType::TextMessage => ClientMessage::Text(TextMessage::decode(&mut r)?),
            PackageType::SetupOutputs => {
                let frequency_hz = r.f64()?;
                let names = split_list(&utf8(r.rest(), "variable names")?);
                ClientMessage::SetupOutputs {
                    frequency_hz,
                    names,
                }
            }
            PackageType::SetupInputs => ClientMessage::SetupInputs {
                names: split_list(&utf8(r.rest(), "variable names")?),
            },
            PackageType::Start => ClientMessage::Start,
            PackageType::Pause => ClientMessage::Pause,
            PackageType::DataPackage => ClientMessage::Data {
                recipe_id: r.u8()?,
                values: r.rest().to_vec(),
            },
        };
        finish(&r, raw.package_type)?;
        Ok(message)
    }
}

/// A package from the controller to a client.
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerMessage {
    /// `V`: whether the protocol version was accepted.
    ProtocolVersion {
        /// Accepted.
        accepted: bool,
    },
    /// `v`: the controller's version.
    ControllerVersion(ControllerVersion),
    /// `M`: a text message (a program's `textmsg`, a watchdog, an error).
    Text(TextMessage),
    /// `O`: the output recipe's id and types.
    SetupOutputs(SetupReply),
    /// `I`: the input recipe's id and types.
    SetupInputs(SetupReply),
    /// `S`: whether the synchronisation started.
    Start {
        /// Accepted.
        accepted: bool,
    },
    /// `P`: whether the synchronisation paused.
    Pause {
        /// Accepted.
        accepted: bool,
    },
    /// `U`: output values for a recipe.
    Data {
        /// The output recipe.
        recipe_id: u8,
        /// The values, encoded by the recipe.
        values: Vec<u8>,
    },
}

impl ControllerMessage {
    /// The package type.
    pub fn package_type(&self) -> PackageType {
        match self {
            ControllerMessage::ProtocolVersion { .. } => PackageType::RequestProtocolVersion,
            ControllerMessage::ControllerVersion(_) => PackageType::GetControllerVersion,
            ControllerMessage::Text(_) => PackageType::TextMessage,
            ControllerMessage::SetupOutputs(_) => PackageType::SetupOutputs,
            ControllerMessage::SetupInputs(_) => PackageType::SetupInputs,
            ControllerMessage::Start { .. } => PackageType::Start,
            ControllerMessage::Pause { .. } => PackageType::Pause,
            ControllerMessage::Data { .. } => PackageType::DataPackage,
        }
    }

    /// The package's bytes, header included.
    pub fn encode(&self) -> Result<Vec<u8>, ProtocolError> {
        let mut p = Vec::new();
        match self {
            ControllerMessage::ProtocolVersion { accepted }
            | ControllerMessage::Start { accepted }
            | ControllerMessage::Pause { accepted } => p.push(u8::from(*accepted)),
            ControllerMessage::ControllerVersion(v) => {
                for x in [v.major, v.minor, v.bugfix, v.build] {
                    p.extend_from_slice(&x.to_be_bytes());
                }
            }
            ControllerMessage::Text(t) => t.encode(&mut p)?,
            ControllerMessage::SetupOutputs(reply) | ControllerMessage::SetupInputs(reply) => {
                p.push(reply.recipe_id);
                let names: Vec<&str> = reply.types.iter().map(|t| t.name()).collect();
                p.extend_from_slice(names.join(",").as_bytes());
            }
            ControllerMessage::Data { recipe_id, values } => {
                p.push(*recipe_id);
                p.extend_from_slice(values);
            }
        }
        encode_package(self.package_type(), &p)
    }

    /// Interprets a package from the controller.
    pub fn decode(raw: &RawPackage) -> Result<Self, ProtocolError> {
        let mut r = ByteReader::new(&raw.payload);
        let message = match raw.package_type {
            PackageType::RequestProtocolVersion => ControllerMessage::ProtocolVersion {
                accepted: r.u8()? != 0,
            },
            PackageType::GetControllerVersion => {
                ControllerMessage::ControllerVersion(ControllerVersion {
                    major: r.u32()?,
                    minor: r.u32()?,
                    bugfix: r.u32()?,
                    build: r.u32()?,
                })
            }
            PackageType::TextMessage => ControllerMessage::Text(TextMessage::decode(&mut r)?),
            PackageType::SetupOutputs => {
                ControllerMessage::SetupOutputs(decode_setup_reply(&mut r)?)
            }
            PackageType::SetupInputs => ControllerMessage::SetupInputs(decode_setup_reply(&mut r)?),
            PackageType::Start => ControllerMessage::Start {
                accepted: r.u8()? != 0,
            },
            PackageType::Pause => ControllerMessage::Pause {
                accepted: r.u8()? != 0,
            },
            PackageType::DataPackage => ControllerMessage::Data {
                recipe_id: r.u8()?,
                values: r.rest().to_vec(),
            },
        };
        finish(&r, raw.package_type)?;
        Ok(message)
    }
}

fn decode_setup_reply(r: &mut ByteReader<'_>) -> Result<SetupReply, ProtocolError> {
    let recipe_id = r.u8()?;
    let types = split_list(&utf8(r.rest(), "variable types")?)
        .iter()
        .map(|name| FieldType::from_name(name))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(SetupReply { recipe_id, types })
}

/// Splits a comma-separated list. One trailing comma is tolerated (SDU's ur_rtde sends
/// `"a,b,"`); an empty list gives no names.
pub fn split_list(text: &str) -> Vec<String> {
    if text.is_empty() {
        return Vec::new();
    }
    let text = text.strip_suffix(',').unwrap_or(text);
    text.split(',').map(str::to_owned).collect()
}

fn utf8(bytes: &[u8], what: &'static str) -> Result<String, ProtocolError> {
    String::from_utf8(bytes.to_vec()).map_err(|_| ProtocolError::InvalidUtf8 { what })
}

fn finish(r: &ByteReader<'_>, package_type: PackageType) -> Result<(), ProtocolError> {
    if r.remaining() > 0 {
        return Err(ProtocolError::TrailingBytes {
            package: package_type.letter(),
            extra: r.remaining(),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn client(bytes: &[u8]) -> Result<ClientMessage, ProtocolError> {
        ClientMessage::decode(&decode_package(bytes)?)
    }

    fn controller(bytes: &[u8]) -> Result<ControllerMessage, ProtocolError> {
        ControllerMessage::decode(&decode_package(bytes)?)
    }

    /// Fixtures written by hand from the protocol description: each message's bytes, then
    /// encode must give them and decode must give the message back.
    #[test]
    fn client_messages_match_hand_built_bytes() {
        let text = TextMessage {
            message: "hi".into(),
            source: "hvs".into(),
            level: WarningLevel::Info,
        };
        let cases: Vec<(ClientMessage, Vec<u8>)> = vec![
            (
                ClientMessage::RequestProtocolVersion { version: 2 },
                vec![0x00, 0x05, b'V', 0x00, 0x02],
            ),
            (ClientMessage::GetControllerVersion, vec![0x00, 0x03, b'v']),
            (ClientMessage::Start, vec![0x00, 0x03, b'S']),
            (ClientMessage::Pause, vec![0x00, 0x03, b'P']),
            (
                ClientMessage::Text(text),
                vec![0, 11, b'M', 2, b'h', b'i', 3, b'h', b'v', b's', 3],
            ),
            (
                ClientMessage::SetupOutputs {
                    frequency_hz: 125.0,
                    names: vec!["timestamp".into(), "actual_q".into()],
                },
                // 125.0 = 0x405F_4000_0000_0000
                [
                    &[0, 29, b'O'][..],
                    &[0x40, 0x5f, 0x40, 0, 0, 0, 0, 0],
                    b"timestamp,actual_q",
                ]
                .concat(),
            ),
            (
                ClientMessage::SetupInputs {
                    names: vec![
                        "input_int_register_42".into(),
                        "input_double_register_41".into(),
                    ],
                },
                [
                    &[0, 49, b'I'][..],
                    b"input_int_register_42,input_double_register_41",
                ]
                .concat(),
            ),
            (
                ClientMessage::Data {
                    recipe_id: 1,
                    values: vec![0, 0, 0, 7],
                },
                vec![0, 8, b'U', 1, 0, 0, 0, 7],
            ),
        ];
        for (i, (message, bytes)) in cases.iter().enumerate() {
            assert_eq!(
                &message.encode().unwrap(),
                bytes,
                "case {i}: encode {message:?}"
            );
            assert_eq!(&client(bytes).unwrap(), message, "case {i}: decode");
        }
    }

    #[test]
    fn controller_messages_match_hand_built_bytes() {
        let cases: Vec<(ControllerMessage, Vec<u8>)> = vec![
            (
                ControllerMessage::ProtocolVersion { accepted: true },
                vec![0, 4, b'V', 1],
            ),
            (
                ControllerMessage::ProtocolVersion { accepted: false },
                vec![0, 4, b'V', 0],
            ),
            (
                ControllerMessage::ControllerVersion(ControllerVersion::new(5, 11, 6, 108_249)),
                // 108249 = 0x0001_A6D9
                vec![
                    0, 19, b'v', 0, 0, 0, 5, 0, 0, 0, 11, 0, 0, 0, 6, 0, 0x01, 0xa6, 0xd9,
                ],
            ),
            (
                ControllerMessage::SetupOutputs(SetupReply {
                    recipe_id: 1,
                    types: vec![
                        FieldType::Type(DataType::Double),
                        FieldType::Type(DataType::Vector6d),
                        FieldType::NotFound,
                    ],
                }),
                [&[0, 29, b'O', 1][..], b"DOUBLE,VECTOR6D,NOT_FOUND"].concat(),
            ),
            (
                ControllerMessage::SetupInputs(SetupReply {
                    recipe_id: 2,
                    types: vec![FieldType::Type(DataType::Int32), FieldType::InUse],
                }),
                [&[0, 16, b'I', 2][..], b"INT32,IN_USE"].concat(),
            ),
            (
                ControllerMessage::Start { accepted: true },
                vec![0, 4, b'S', 1],
            ),
            (
                ControllerMessage::Pause { accepted: true },
                vec![0, 4, b'P', 1],
            ),
            (
                ControllerMessage::Text(TextMessage {
                    message: "stop".into(),
                    source: "".into(),
                    level: WarningLevel::Warning,
                }),
                vec![0, 10, b'M', 4, b's', b't', b'o', b'p', 0, 2],
            ),
            (
                ControllerMessage::Data {
                    recipe_id: 1,
                    values: 1.0f64.to_be_bytes().to_vec(),
                },
                vec![0, 12, b'U', 1, 0x3f, 0xf0, 0, 0, 0, 0, 0, 0],
            ),
        ];
        for (i, (message, bytes)) in cases.iter().enumerate() {
            assert_eq!(
                &message.encode().unwrap(),
                bytes,
                "case {i}: encode {message:?}"
            );
            assert_eq!(&controller(bytes).unwrap(), message, "case {i}: decode");
        }
    }

    #[test]
    fn trailing_comma_of_ur_rtde_is_tolerated() {
        let bytes = [&[0, 25, b'I'][..], b"input_int_register_23,"].concat();
        assert_eq!(
            client(&bytes).unwrap(),
            ClientMessage::SetupInputs {
                names: vec!["input_int_register_23".into()]
            }
        );
        let bytes = [&[0, 15, b'O', 1][..], b"INT32,BOOL,"].concat();
        let ControllerMessage::SetupOutputs(reply) = controller(&bytes).unwrap() else {
            panic!("not a setup reply");
        };
        assert_eq!(reply.types.len(), 2);
        assert_eq!(split_list(""), Vec::<String>::new());
        assert_eq!(split_list("a,,b"), vec!["a", "", "b"]);
    }

    #[test]
    fn garbage_gives_clear_errors() {
        use ProtocolError as P;
        let cases: Vec<(&[u8], P)> = vec![
            (&[], P::HeaderTooShort { available: 0 }),
            (&[0, 3], P::HeaderTooShort { available: 2 }),
            (&[0, 2, b'V'], P::SizeTooSmall { size: 2 }),
            (&[0, 0, b'V'], P::SizeTooSmall { size: 0 }),
            (&[0, 3, b'x'], P::UnknownType { type_byte: b'x' }),
            (
                &[0, 5, b'V', 0],
                P::SizeMismatch {
                    declared: 5,
                    actual: 4,
                },
            ),
            (
                &[0, 4, b'V', 0, 2],
                P::SizeMismatch {
                    declared: 4,
                    actual: 5,
                },
            ),
        ];
        for (i, (bytes, expected)) in cases.into_iter().enumerate() {
            assert_eq!(
                decode_package(bytes).unwrap_err(),
                expected,
                "case {i}: {bytes:?}"
            );
        }
        // Truncated payloads: a version reply without its byte, a controller version with 3
        // of its 4 numbers, a text message whose length runs past the end.
        assert!(matches!(
            controller(&[0, 3, b'V']).unwrap_err(),
            P::Truncated {
                needed: 1,
                available: 0
            }
        ));
        assert!(matches!(
            controller(&[0, 15, b'v', 0, 0, 0, 5, 0, 0, 0, 1, 0, 0, 0, 2]).unwrap_err(),
            P::Truncated { .. }
        ));
        assert!(matches!(
            controller(&[0, 6, b'M', 9, b'a', b'b']).unwrap_err(),
            P::Truncated { .. }
        ));
        // Too long: a start reply with two bytes.
        assert_eq!(
            controller(&[0, 5, b'S', 1, 1]).unwrap_err(),
            P::TrailingBytes {
                package: 'S',
                extra: 1
            }
        );
        // A type name the protocol does not have, and text that is not UTF-8.
        assert_eq!(
            controller(&[&[0, 11, b'O', 1][..], b"FLOAT32"].concat()).unwrap_err(),
            P::UnknownDataType {
                name: "FLOAT32".into()
            }
        );
        assert!(matches!(
            client(&[0, 6, b'I', 0xff, 0xfe, 0xfd]).unwrap_err(),
            P::InvalidUtf8 { .. }
        ));
        // A header limit below the declared size.
        assert_eq!(
            decode_header(&[0xff, 0xff, b'U'], 4096).unwrap_err(),
            P::SizeTooLarge {
                size: 65535,
                max: 4096
            }
        );
    }

    #[test]
    fn encoding_refuses_what_does_not_fit() {
        let long = "x".repeat(256);
        let err = ControllerMessage::Text(TextMessage {
            message: long,
            source: String::new(),
            level: WarningLevel::Info,
        })
        .encode()
        .unwrap_err();
        assert!(matches!(err, ProtocolError::TextTooLong { len: 256, .. }));
        let err = encode_package(PackageType::DataPackage, &vec![0; MAX_PACKAGE_LEN]).unwrap_err();
        assert!(matches!(err, ProtocolError::SizeTooLarge { .. }));
    }

    #[test]
    fn controller_rate_follows_the_major_version() {
        assert_eq!(ControllerVersion::new(3, 15, 8, 0).rtde_rate_hz(), 125.0);
        assert_eq!(ControllerVersion::new(5, 11, 0, 0).rtde_rate_hz(), 500.0);
        assert_eq!(ControllerVersion::new(5, 11, 6, 1).to_string(), "5.11.6.1");
    }

    proptest::proptest! {
        /// Random bytes never panic either decoder.
        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..80)) {
            if let Ok(raw) = decode_package(&bytes) {
                let _ = ClientMessage::decode(&raw);
                let _ = ControllerMessage::decode(&raw);
            }
        }

        /// Random payloads behind a valid header of every type never panic either decoder.
        #[test]
        fn random_payloads_never_panic(
            type_index in 0usize..8,
            payload in proptest::collection::vec(proptest::num::u8::ANY, 0..64),
        ) {
            let types = b"VvMUOISP";
            let t = PackageType::from_byte(types[type_index]).unwrap();
            let bytes = encode_package(t, &payload).unwrap();
            let raw = decode_package(&bytes).unwrap();
            let _ = ClientMessage::decode(&raw);
            let _ = ControllerMessage::decode(&raw);
        }
    }
}
