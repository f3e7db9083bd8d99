//! The OMG CDR encoding of ROS 2 messages, little-endian, as ROS 2 bags store them:
//! a 4-byte encapsulation header (`00 01 00 00`, CDR_LE), then each primitive aligned
//! to its own size (8 at most) counted from the end of that header; strings are a
//! `u32` length including the NUL, the bytes and the NUL; sequences a `u32` count and
//! the elements; fixed arrays the elements alone.
//!
//! Only what `sensor_msgs` images and camera info need. The reader refuses big-endian
//! data and checks every length against the bytes left before it allocates, so a
//! damaged message is an error, never a panic or a huge allocation.

use thiserror::Error;

/// The encapsulation header of little-endian plain CDR.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
/// Bytes of the encapsulation header; alignment counts from its end.
const HEADER_LEN: usize = 4;

/// Why a CDR message could not be read.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum CdrError {
    /// The message is shorter than its encapsulation header.
    #[error("{len} bytes: too short for a CDR message")]
    TooShort {
        /// The message's length.
        len: usize,
    },
    /// An encapsulation this reader does not decode.
    #[error("encapsulation {kind:02x?} is not little-endian plain CDR (00 01)")]
    Encapsulation {
        /// The first two header bytes.
        kind: [u8; 2],
    },
    /// The message ends before a field does.
    #[error("{field} at byte {offset} needs {needed} bytes, {left} left")]
    Truncated {
        /// The field being read.
        field: &'static str,
        /// Its offset in the message.
        offset: usize,
        /// Bytes it needs.
        needed: usize,
        /// Bytes left.
        left: usize,
    },
    /// A string that is not NUL-terminated UTF-8.
    #[error("{field} at byte {offset} is not a NUL-terminated UTF-8 string")]
    BadString {
        /// The field being read.
        field: &'static str,
        /// Its offset in the message.
        offset: usize,
    },
}

/// Builds one CDR message.
#[derive(Debug)]
pub struct CdrWriter {
    bytes: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::with_capacity(0)
    }
}

impl CdrWriter {
    /// A message with room for `capacity` bytes of payload.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut bytes = Vec::with_capacity(HEADER_LEN + capacity);
        bytes.extend_from_slice(&CDR_LE);
        Self { bytes }
    }

    fn align(&mut self, size: usize) {
        while !(self.bytes.len() - HEADER_LEN).is_multiple_of(size) {
            self.bytes.push(0);
        }
    }

    /// A `uint8` or `bool`.
    pub fn u8(&mut self, value: u8) {
        self.bytes.push(value);
    }

    /// A `uint32`.
    pub fn u32(&mut self, value: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&value.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, value: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&value.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, value: f64) {
        self.align(8);
        self.bytes.extend_from_slice(&value.to_le_bytes());
    }

    /// A sequence length (or a string's), which CDR caps at `u32`.
    fn length(&mut self, len: usize) {
        self.u32(u32::try_from(len).unwrap_or(u32::MAX));
    }

    /// A `string`.
    pub fn string(&mut self, value: &str) {
        self.length(value.len() + 1);
        self.bytes.extend_from_slice(value.as_bytes());
        self.bytes.push(0);
    }

    /// A `uint8[]`.
    pub fn byte_sequence(&mut self, value: &[u8]) {
        self.length(value.len());
        self.bytes.extend_from_slice(value);
    }

    /// A `float64[]`.
    pub fn f64_sequence(&mut self, values: &[f64]) {
        self.length(values.len());
        self.f64_array(values);
    }

    /// A `float64[N]`.
    pub fn f64_array(&mut self, values: &[f64]) {
        for &value in values {
            self.f64(value);
        }
    }

    /// The finished message.
    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Reads one CDR message, field after field.
#[derive(Debug)]
pub struct CdrReader<'a> {
    bytes: &'a [u8],
    position: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        let header = bytes
            .get(..HEADER_LEN)
            .ok_or(CdrError::TooShort { len: bytes.len() })?;
        if header[..2] != CDR_LE[..2] {
            return Err(CdrError::Encapsulation {
                kind: [header[0], header[1]],
            });
        }
        Ok(Self {
            bytes,
            position: HEADER_LEN,
        })
    }

    fn take(&mut self, field: &'static str, needed: usize) -> Result<&'a [u8], CdrError> {
        let left = self.bytes.len() - self.position;
        if needed > left {
            return Err(CdrError::Truncated {
                field,
                offset: self.position,
                needed,
                left,
            });
        }
        let taken = &self.bytes[self.position..self.position + needed];
        self.position += needed;
        Ok(taken)
    }

    fn align(&mut self, field: &'static str, size: usize) -> Result<(), CdrError> {
        let padding = (size - (self.position - HEADER_LEN) % size) % size;
        self.take(field, padding).map(|_| ())
    }

    fn fixed<const N: usize>(&mut self, field: &'static str) -> Result<[u8; N], CdrError> {
        self.align(field, N)?;
        let mut out = [0; N];
        out.copy_from_slice(self.take(field, N)?);
        Ok(out)
    }

    /// A `uint8` or `bool`.
    pub fn u8(&mut self, field: &'static str) -> Result<u8, CdrError> {
        Ok(self.take(field, 1)?[0])
    }

    /// A `uint32`.
    pub fn u32(&mut self, field: &'static str) -> Result<u32, CdrError> {
        self.fixed(field).map(u32::from_le_bytes)
    }

    /// An `int32`.
    pub fn i32(&mut self, field: &'static str) -> Result<i32, CdrError> {
        self.fixed(field).map(i32::from_le_bytes)
    }

    /// A `float64`.
    pub fn f64(&mut self, field: &'static str) -> Result<f64, CdrError> {
        self.fixed(field).map(f64::from_le_bytes)
    }

    /// A `string`.
    pub fn string(&mut self, field: &'static str) -> Result<&'a str, CdrError> {
        let len = self.u32(field)? as usize;
        let offset = self.position;
        let bad = CdrError::BadString { field, offset };
        let bytes = self.take(field, len)?;
        match bytes.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| bad),
            // Some writers leave the NUL out of an empty string's zero length.
            None => Ok(""),
            Some(_) => Err(bad),
        }
    }

    /// A `uint8[]`, borrowed from the message.
    pub fn byte_sequence(&mut self, field: &'static str) -> Result<&'a [u8], CdrError> {
        let len = self.u32(field)? as usize;
        self.take(field, len)
    }

    /// A `float64[]`.
    pub fn f64_sequence(&mut self, field: &'static str) -> Result<Vec<f64>, CdrError> {
        let len = self.u32(field)? as usize;
        self.align(field, 8)?;
        let left = self.bytes.len() - self.position;
        if len.saturating_mul(8) > left {
            return Err(CdrError::Truncated {
                field,
                offset: self.position,
                needed: len.saturating_mul(8),
                left,
            });
        }
        (0..len).map(|_| self.f64(field)).collect()
    }

    /// A `float64[N]`.
    pub fn f64_array<const N: usize>(&mut self, field: &'static str) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for value in &mut out {
            *value = self.f64(field)?;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primitives_are_aligned_from_the_end_of_the_header() {
        let mut w = CdrWriter::default();
        w.u8(7);
        w.u32(0x0102_0304);
        w.u8(1);
        w.f64(1.5);
        w.string("ab");
        let bytes = w.finish();
        let expected: Vec<u8> = [
            &CDR_LE[..],
            &[7, 0, 0, 0],
            &[4, 3, 2, 1],
            &[1, 0, 0, 0, 0, 0, 0, 0],
            &1.5f64.to_le_bytes(),
            &[3, 0, 0, 0, b'a', b'b', 0],
        ]
        .concat();
        assert_eq!(bytes, expected);
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.u8("a").unwrap(), 7);
        assert_eq!(r.u32("b").unwrap(), 0x0102_0304);
        assert_eq!(r.u8("c").unwrap(), 1);
        assert_eq!(r.f64("d").unwrap(), 1.5);
        assert_eq!(r.string("e").unwrap(), "ab");
    }

    #[test]
    fn sequences_round_trip() {
        let mut w = CdrWriter::default();
        w.byte_sequence(&[9, 8, 7]);
        w.f64_sequence(&[0.25, -2.0]);
        w.f64_array(&[1.0, 2.0, 3.0]);
        let bytes = w.finish();
        let mut r = CdrReader::new(&bytes).unwrap();
        assert_eq!(r.byte_sequence("a").unwrap(), [9, 8, 7]);
        assert_eq!(r.f64_sequence("b").unwrap(), [0.25, -2.0]);
        assert_eq!(r.f64_array::<3>("c").unwrap(), [1.0, 2.0, 3.0]);
    }

    #[test]
    fn damaged_messages_are_errors_naming_the_field() {
        assert_eq!(
            CdrReader::new(&[0, 1]).unwrap_err(),
            CdrError::TooShort { len: 2 }
        );
        assert_eq!(
            CdrReader::new(&[0, 0, 0, 0]).unwrap_err(),
            CdrError::Encapsulation { kind: [0, 0] }
        );
        // A byte sequence claiming 4 GB in a 12-byte message.
        let mut bytes = CDR_LE.to_vec();
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(&[1, 2, 3, 4]);
        let error = CdrReader::new(&bytes)
            .unwrap()
            .byte_sequence("data")
            .unwrap_err();
        assert_eq!(
            error.to_string(),
            "data at byte 8 needs 4294967295 bytes, 4 left"
        );
        let mut r = CdrReader::new(&bytes).unwrap();
        assert!(r.f64_sequence("d").is_err());
        let mut unterminated = CDR_LE.to_vec();
        unterminated.extend_from_slice(&[2, 0, 0, 0, b'a', b'b']);
        assert!(matches!(
            CdrReader::new(&unterminated).unwrap().string("frame_id"),
            Err(CdrError::BadString { .. })
        ));
    }
}
