//! The one codec: postcard. Decoding is strict: bytes left over after a message mean a desynchronised or
//! incompatible peer, and are an error.

use serde::{Deserialize, Serialize};

/// Why a message could not be encoded or decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CodecError {
    /// The output buffer is too small for the message.
    BufferTooSmall,
    /// The bytes are not a valid message of the expected type.
    Malformed,
    /// A valid message was followed by this many unexpected bytes.
    TrailingBytes(usize),
}

impl core::fmt::Display for CodecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CodecError::BufferTooSmall => f.write_str("output buffer too small for the message"),
            CodecError::Malformed => f.write_str("malformed message"),
            CodecError::TrailingBytes(n) => write!(f, "{n} unexpected bytes after the message"),
        }
    }
}

impl core::error::Error for CodecError {}

/// Encodes `msg` into `buf` and returns the encoded bytes.
pub fn encode<'a, T: Serialize>(msg: &T, buf: &'a mut [u8]) -> Result<&'a mut [u8], CodecError> {
    postcard::to_slice(msg, buf).map_err(|e| match e {
        postcard::Error::SerializeBufferFull => CodecError::BufferTooSmall,
        _ => CodecError::Malformed,
    })
}

/// Encodes `msg` into a new vector.
#[cfg(feature = "alloc")]
pub fn encode_to_vec<T: Serialize>(msg: &T) -> alloc::vec::Vec<u8> {
    // Serialising our own plain-data messages into a growable vector cannot fail.
    postcard::to_allocvec(msg).unwrap_or_default()
}

/// Decodes exactly one message from `bytes`.
pub fn decode<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, CodecError> {
    let (msg, rest) = decode_prefix(bytes)?;
    if rest.is_empty() { Ok(msg) } else { Err(CodecError::TrailingBytes(rest.len())) }
}

/// Decodes one message from the start of `bytes` and returns it with the bytes that follow it.
///
/// Used to read the [`crate::net::Header`] that begins every network message without knowing the message type.
pub fn decode_prefix<'a, T: Deserialize<'a>>(bytes: &'a [u8]) -> Result<(T, &'a [u8]), CodecError> {
    postcard::take_from_bytes(bytes).map_err(|_| CodecError::Malformed)
}
