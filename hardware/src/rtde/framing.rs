//! Cutting a TCP byte stream into RTDE packages.
//!
//! [`PackageBuffer`] collects whatever the socket delivers (a read may end anywhere, a
//! read time-out may come between two halves of a package) and hands out complete packages.
//! A header that cannot be valid (size below 3, above the limit, unknown type) is an error
//! at once, without waiting for the bytes it announces.

use std::io::{ErrorKind, Read};

use super::protocol::{HEADER_LEN, RawPackage, decode_header};
use crate::error::ProtocolError;

/// The default largest package accepted (bytes). A controller's largest packages, a
/// 2048-byte setup list or a data package of every register, are well below it.
pub const DEFAULT_MAX_PACKAGE_LEN: usize = 16 * 1024;

/// What one [`PackageBuffer::fill_from`] call found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fill {
    /// Bytes arrived.
    Data,
    /// The read timed out (or would block) before any byte arrived.
    TimedOut,
    /// The peer closed the connection.
    Closed,
}

/// Bytes received but not yet handed out as packages.
#[derive(Debug, Clone)]
pub struct PackageBuffer {
    bytes: Vec<u8>,
    max_len: usize,
}

impl Default for PackageBuffer {
    fn default() -> Self {
        Self::new(DEFAULT_MAX_PACKAGE_LEN)
    }
}

impl PackageBuffer {
    /// An empty buffer accepting packages of at most `max_len` bytes.
    pub fn new(max_len: usize) -> Self {
        Self {
            bytes: Vec::new(),
            max_len,
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.bytes.extend_from_slice(bytes);
    }

    /// Bytes waiting.
    pub fn len(&self) -> usize {
        self.bytes.len()
    }

    /// Whether no byte waits.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The next complete package, `None` if more bytes are needed.
    ///
    /// After an error the stream is out of step; the caller should drop the connection.
    pub fn next_package(&mut self) -> Result<Option<RawPackage>, ProtocolError> {
        if self.bytes.len() < HEADER_LEN {
            return Ok(None);
        }
        let (size, package_type) = decode_header(&self.bytes, self.max_len)?;
        if self.bytes.len() < size {
            return Ok(None);
        }
        let payload = self.bytes[HEADER_LEN..size].to_vec();
        self.bytes.drain(..size);
        Ok(Some(RawPackage {
            package_type,
            payload,
        }))
    }

    /// Reads once from `source` into the buffer. Time-outs and interrupted reads are
    /// reported as [`Fill::TimedOut`], not as errors.
    pub fn fill_from(&mut self, source: &mut impl Read) -> std::io::Result<Fill> {
        let mut chunk = [0u8; 4096];
        match source.read(&mut chunk) {
            Ok(0) => Ok(Fill::Closed),
            Ok(n) => {
                self.push(&chunk[..n]);
                Ok(Fill::Data)
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                Ok(Fill::TimedOut)
            }
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::rtde::protocol::{ClientMessage, PackageType};

    #[test]
    fn packages_split_anywhere_come_out_whole() {
        let mut stream = Vec::new();
        stream.extend(
            ClientMessage::RequestProtocolVersion { version: 2 }
                .encode()
                .unwrap(),
        );
        stream.extend(ClientMessage::GetControllerVersion.encode().unwrap());
        stream.extend(
            ClientMessage::SetupInputs {
                names: vec!["input_int_register_42".into()],
            }
            .encode()
            .unwrap(),
        );
        for split in 0..=stream.len() {
            let mut buffer = PackageBuffer::default();
            let mut got = Vec::new();
            for part in [&stream[..split], &stream[split..]] {
                buffer.push(part);
                while let Some(p) = buffer.next_package().unwrap() {
                    got.push(p.package_type);
                }
            }
            assert_eq!(
                got,
                [
                    PackageType::RequestProtocolVersion,
                    PackageType::GetControllerVersion,
                    PackageType::SetupInputs
                ],
                "split at {split}"
            );
            assert!(buffer.is_empty());
        }
    }

    #[test]
    fn an_impossible_header_fails_at_once() {
        let mut buffer = PackageBuffer::new(1024);
        buffer.push(&[0x40, 0x00, b'U']); // 16 KiB announced
        assert_eq!(
            buffer.next_package().unwrap_err(),
            ProtocolError::SizeTooLarge {
                size: 16384,
                max: 1024
            }
        );
        let mut buffer = PackageBuffer::default();
        buffer.push(b"HTTP/1.1 200 OK\r\n");
        assert!(buffer.next_package().is_err());
    }

    #[test]
    fn fill_reports_closed_and_data() {
        let mut buffer = PackageBuffer::default();
        let mut source: &[u8] = &[0, 3, b'S'];
        assert_eq!(buffer.fill_from(&mut source).unwrap(), Fill::Data);
        assert_eq!(buffer.fill_from(&mut source).unwrap(), Fill::Closed);
        assert_eq!(
            buffer.next_package().unwrap().unwrap().package_type,
            PackageType::Start
        );
    }

    proptest::proptest! {
        /// Random byte streams, cut anywhere, never panic the framer.
        #[test]
        fn random_streams_never_panic(
            bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200),
            cut in 0usize..200,
        ) {
            let mut buffer = PackageBuffer::new(512);
            let cut = cut.min(bytes.len());
            for part in [&bytes[..cut], &bytes[cut..]] {
                buffer.push(part);
                while let Ok(Some(_)) = buffer.next_package() {}
            }
        }
    }
}
