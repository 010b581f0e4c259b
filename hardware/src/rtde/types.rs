//! RTDE data types and values: the ten types a recipe can hold, their names on the wire, their
//! sizes, and big-endian encoding and decoding.

use crate::error::ProtocolError;

/// An RTDE data type, as named in a setup reply (`"VECTOR6D"`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DataType {
    /// One byte, 0 or 1.
    Bool,
    /// Unsigned 8-bit integer.
    Uint8,
    /// Unsigned 32-bit integer.
    Uint32,
    /// Unsigned 64-bit integer.
    Uint64,
    /// Signed 32-bit integer.
    Int32,
    /// IEEE 754 double.
    Double,
    /// Three doubles.
    Vector3d,
    /// Six doubles.
    Vector6d,
    /// Six signed 32-bit integers.
    Vector6Int32,
    /// Six unsigned 32-bit integers.
    Vector6Uint32,
}

impl DataType {
    /// Every type, for tables and tests.
    pub const ALL: [DataType; 10] = [
        DataType::Bool,
        DataType::Uint8,
        DataType::Uint32,
        DataType::Uint64,
        DataType::Int32,
        DataType::Double,
        DataType::Vector3d,
        DataType::Vector6d,
        DataType::Vector6Int32,
        DataType::Vector6Uint32,
    ];

    /// The name used on the wire.
    pub fn name(self) -> &'static str {
        match self {
            DataType::Bool => "BOOL",
            DataType::Uint8 => "UINT8",
            DataType::Uint32 => "UINT32",
            DataType::Uint64 => "UINT64",
            DataType::Int32 => "INT32",
            DataType::Double => "DOUBLE",
            DataType::Vector3d => "VECTOR3D",
            DataType::Vector6d => "VECTOR6D",
            DataType::Vector6Int32 => "VECTOR6INT32",
            DataType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// The type with wire name `name`, if any.
    pub fn from_name(name: &str) -> Option<DataType> {
        DataType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Bytes one value takes in a data package.
    pub fn size(self) -> usize {
        match self {
            DataType::Bool | DataType::Uint8 => 1,
            DataType::Uint32 | DataType::Int32 => 4,
            DataType::Uint64 | DataType::Double => 8,
            DataType::Vector3d => 24,
            DataType::Vector6d => 48,
            DataType::Vector6Int32 | DataType::Vector6Uint32 => 24,
        }
    }
}

impl std::fmt::Display for DataType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One value of a data package.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// [`DataType::Bool`].
    Bool(bool),
    /// [`DataType::Uint8`].
    Uint8(u8),
    /// [`DataType::Uint32`].
    Uint32(u32),
    /// [`DataType::Uint64`].
    Uint64(u64),
    /// [`DataType::Int32`].
    Int32(i32),
    /// [`DataType::Double`].
    Double(f64),
    /// [`DataType::Vector3d`].
    Vector3d([f64; 3]),
    /// [`DataType::Vector6d`].
    Vector6d([f64; 6]),
    /// [`DataType::Vector6Int32`].
    Vector6Int32([i32; 6]),
    /// [`DataType::Vector6Uint32`].
    Vector6Uint32([u32; 6]),
}

impl Value {
    /// The value's type.
    pub fn data_type(&self) -> DataType {
        match self {
            Value::Bool(_) => DataType::Bool,
            Value::Uint8(_) => DataType::Uint8,
            Value::Uint32(_) => DataType::Uint32,
            Value::Uint64(_) => DataType::Uint64,
            Value::Int32(_) => DataType::Int32,
            Value::Double(_) => DataType::Double,
            Value::Vector3d(_) => DataType::Vector3d,
            Value::Vector6d(_) => DataType::Vector6d,
            Value::Vector6Int32(_) => DataType::Vector6Int32,
            Value::Vector6Uint32(_) => DataType::Vector6Uint32,
        }
    }

    /// The zero (false) value of `data_type`.
    pub fn zero(data_type: DataType) -> Value {
        match data_type {
            DataType::Bool => Value::Bool(false),
            DataType::Uint8 => Value::Uint8(0),
            DataType::Uint32 => Value::Uint32(0),
            DataType::Uint64 => Value::Uint64(0),
            DataType::Int32 => Value::Int32(0),
            DataType::Double => Value::Double(0.0),
            DataType::Vector3d => Value::Vector3d([0.0; 3]),
            DataType::Vector6d => Value::Vector6d([0.0; 6]),
            DataType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            DataType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }

    /// Appends the value, big-endian, to `out`.
    pub fn encode(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(x) => out.push(*x),
            Value::Uint32(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Uint64(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Int32(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Double(x) => out.extend_from_slice(&x.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => {
                v.iter()
                    .for_each(|x| out.extend_from_slice(&x.to_be_bytes()));
            }
            Value::Vector6Uint32(v) => {
                v.iter()
                    .for_each(|x| out.extend_from_slice(&x.to_be_bytes()));
            }
        }
    }

    /// Reads one value of `data_type` from `reader`.
    pub fn decode(
        data_type: DataType,
        reader: &mut ByteReader<'_>,
    ) -> Result<Value, ProtocolError> {
        Ok(match data_type {
            DataType::Bool => match reader.u8()? {
                0 => Value::Bool(false),
                1 => Value::Bool(true),
                other => return Err(ProtocolError::InvalidBool { byte: other }),
            },
            DataType::Uint8 => Value::Uint8(reader.u8()?),
            DataType::Uint32 => Value::Uint32(reader.u32()?),
            DataType::Uint64 => Value::Uint64(reader.u64()?),
            DataType::Int32 => Value::Int32(reader.i32()?),
            DataType::Double => Value::Double(reader.f64()?),
            DataType::Vector3d => Value::Vector3d([reader.f64()?, reader.f64()?, reader.f64()?]),
            DataType::Vector6d => {
                let mut v = [0.0; 6];
                for x in &mut v {
                    *x = reader.f64()?;
                }
                Value::Vector6d(v)
            }
            DataType::Vector6Int32 => {
                let mut v = [0; 6];
                for x in &mut v {
                    *x = reader.i32()?;
                }
                Value::Vector6Int32(v)
            }
            DataType::Vector6Uint32 => {
                let mut v = [0; 6];
                for x in &mut v {
                    *x = reader.u32()?;
                }
                Value::Vector6Uint32(v)
            }
        })
    }

    /// The value as a double, for `DOUBLE`.
    pub fn as_f64(&self) -> Option<f64> {
        match self {
            Value::Double(x) => Some(*x),
            _ => None,
        }
    }

    /// The value as an `i32`, for `INT32`.
    pub fn as_i32(&self) -> Option<i32> {
        match self {
            Value::Int32(x) => Some(*x),
            _ => None,
        }
    }

    /// The value as a `u32`, for `UINT32`.
    pub fn as_u32(&self) -> Option<u32> {
        match self {
            Value::Uint32(x) => Some(*x),
            _ => None,
        }
    }

    /// The value as six doubles, for `VECTOR6D`.
    pub fn as_vector6d(&self) -> Option<[f64; 6]> {
        match self {
            Value::Vector6d(v) => Some(*v),
            _ => None,
        }
    }
}

/// A cursor over a byte slice that reads big-endian numbers and reports running out as
/// [`ProtocolError::Truncated`].
#[derive(Debug, Clone)]
pub struct ByteReader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> ByteReader<'a> {
    /// A reader at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.bytes.len() - self.at
    }

    /// The bytes not read yet, consuming them.
    pub fn rest(&mut self) -> &'a [u8] {
        let rest = &self.bytes[self.at..];
        self.at = self.bytes.len();
        rest
    }

    /// The next `n` bytes.
    pub fn take(&mut self, n: usize) -> Result<&'a [u8], ProtocolError> {
        if self.remaining() < n {
            return Err(ProtocolError::Truncated {
                needed: n,
                available: self.remaining(),
            });
        }
        let out = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(out)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ProtocolError> {
        let mut out = [0; N];
        out.copy_from_slice(self.take(N)?);
        Ok(out)
    }

    /// An unsigned byte.
    pub fn u8(&mut self) -> Result<u8, ProtocolError> {
        Ok(self.array::<1>()?[0])
    }

    /// A big-endian `u16`.
    pub fn u16(&mut self) -> Result<u16, ProtocolError> {
        Ok(u16::from_be_bytes(self.array()?))
    }

    /// A big-endian `u32`.
    pub fn u32(&mut self) -> Result<u32, ProtocolError> {
        Ok(u32::from_be_bytes(self.array()?))
    }

    /// A big-endian `u64`.
    pub fn u64(&mut self) -> Result<u64, ProtocolError> {
        Ok(u64::from_be_bytes(self.array()?))
    }

    /// A big-endian `i32`.
    pub fn i32(&mut self) -> Result<i32, ProtocolError> {
        Ok(i32::from_be_bytes(self.array()?))
    }

    /// A big-endian IEEE 754 double.
    pub fn f64(&mut self) -> Result<f64, ProtocolError> {
        Ok(f64::from_be_bytes(self.array()?))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn names_round_trip_and_sizes_are_the_protocols() {
        let sizes = [1, 1, 4, 8, 4, 8, 24, 48, 24, 24];
        for (t, size) in DataType::ALL.into_iter().zip(sizes) {
            assert_eq!(DataType::from_name(t.name()), Some(t));
            assert_eq!(t.size(), size, "{t}");
            let mut out = Vec::new();
            Value::zero(t).encode(&mut out);
            assert_eq!(out.len(), size, "{t}");
        }
        assert_eq!(DataType::from_name("NOT_FOUND"), None);
        assert_eq!(DataType::from_name("vector6d"), None);
    }

    #[test]
    fn values_encode_big_endian() {
        let cases: [(Value, &[u8]); 6] = [
            (Value::Bool(true), &[1]),
            (Value::Uint8(0xab), &[0xab]),
            (Value::Uint32(0x0102_0304), &[1, 2, 3, 4]),
            (Value::Int32(-2), &[0xff, 0xff, 0xff, 0xfe]),
            (
                Value::Uint64(0x0102_0304_0506_0708),
                &[1, 2, 3, 4, 5, 6, 7, 8],
            ),
            // 1.0 = 0x3FF0_0000_0000_0000
            (Value::Double(1.0), &[0x3f, 0xf0, 0, 0, 0, 0, 0, 0]),
        ];
        for (i, (value, bytes)) in cases.iter().enumerate() {
            let mut out = Vec::new();
            value.encode(&mut out);
            assert_eq!(&out[..], *bytes, "case {i}: {value:?}");
            let back = Value::decode(value.data_type(), &mut ByteReader::new(bytes)).unwrap();
            assert_eq!(back, *value, "case {i}");
        }
    }

    #[test]
    fn vectors_round_trip() {
        let values = [
            Value::Vector3d([1.5, -2.0, 3.25]),
            Value::Vector6d([0.1, 0.2, 0.3, -0.4, 0.5, 6.0]),
            Value::Vector6Int32([1, -2, 3, -4, 5, i32::MIN]),
            Value::Vector6Uint32([1, 2, 3, 4, 5, u32::MAX]),
        ];
        for value in values {
            let mut out = Vec::new();
            value.encode(&mut out);
            assert_eq!(out.len(), value.data_type().size());
            let mut r = ByteReader::new(&out);
            assert_eq!(Value::decode(value.data_type(), &mut r).unwrap(), value);
            assert_eq!(r.remaining(), 0);
        }
    }

    #[test]
    fn short_input_and_bad_bools_are_errors() {
        let err = Value::decode(DataType::Vector6d, &mut ByteReader::new(&[0; 47])).unwrap_err();
        assert!(matches!(err, ProtocolError::Truncated { .. }), "{err}");
        let err = Value::decode(DataType::Bool, &mut ByteReader::new(&[2])).unwrap_err();
        assert_eq!(err, ProtocolError::InvalidBool { byte: 2 });
    }
}
