//! A streaming packet decoder: push received bytes in any chunking, pull packets out.
//!
//! It finds the next header after garbage (`FF FF FD 00`; `FF FF FD FD` is stuffing, never a header), waits for
//! the whole packet, checks the CRC on the stuffed bytes and removes the stuffing. A packet that fails its CRC is
//! reported and the search resumes one byte after its header, so a good packet that follows, even one that was
//! swallowed by a corrupt length field, is still found.

use crate::crc::crc16;
use crate::packet::{HEADER, inst, unstuff};

/// Why bytes were not a packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// The CRC does not match.
    Crc,
    /// LEN is impossible (shorter than an instruction and a CRC, or longer than the decoder holds).
    BadLength(u16),
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            DecodeError::Crc => f.write_str("CRC mismatch"),
            DecodeError::BadLength(n) => write!(f, "impossible length field {n}"),
        }
    }
}

/// A decoded packet (stuffing removed).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet<'a> {
    /// The id field.
    pub id: u8,
    /// The instruction byte ([`inst::STATUS`] for a status packet).
    pub instruction: u8,
    /// Everything between the instruction and the CRC: for a status packet, the error byte then the parameters.
    pub params: &'a [u8],
}

impl<'a> Packet<'a> {
    /// For a status packet: its error byte and its parameters.
    pub fn status(&self) -> Option<(u8, &'a [u8])> {
        if self.instruction == inst::STATUS { self.params.split_first().map(|(e, p)| (*e, p)) } else { None }
    }
}

/// The decoder, holding up to `N` bytes.
pub struct Decoder<const N: usize> {
    raw: [u8; N],
    len: usize,
    out: [u8; N],
    discarded: usize,
}

impl<const N: usize> Default for Decoder<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Decoder<N> {
    /// An empty decoder.
    pub const fn new() -> Self {
        Self { raw: [0; N], len: 0, out: [0; N], discarded: 0 }
    }

    /// Forgets everything buffered.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Bytes buffered, not yet decoded.
    pub fn buffered(&self) -> usize {
        self.len
    }

    /// Bytes skipped as garbage so far.
    pub fn discarded(&self) -> usize {
        self.discarded
    }

    /// Buffers as many of `bytes` as fit; returns how many. Call [`Decoder::poll`] until it returns `None`, then
    /// push the rest.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        let n = bytes.len().min(N - self.len);
        self.raw[self.len..self.len + n].copy_from_slice(&bytes[..n]);
        self.len += n;
        n
    }

    fn drop_front(&mut self, n: usize) {
        self.raw.copy_within(n..self.len, 0);
        self.len -= n;
    }

    /// The next packet or error, or `None` if more bytes are needed.
    pub fn poll(&mut self) -> Option<Result<Packet<'_>, DecodeError>> {
        match self.step() {
            Step::NeedMore => None,
            Step::Error(e) => Some(Err(e)),
            Step::Packet { id, n } => Some(Ok(self.packet(id, n))),
        }
    }

    /// At the end of a stream (a reply's deadline passed): gives up on an incomplete packet at the front, in case
    /// its header was noise with a long length, and looks for a complete packet behind it.
    pub fn poll_or_skip(&mut self) -> Option<Result<Packet<'_>, DecodeError>> {
        loop {
            match self.step() {
                Step::NeedMore if self.len >= 7 => {
                    self.drop_front(1);
                    self.discarded += 1;
                }
                Step::NeedMore => return None,
                Step::Error(e) => return Some(Err(e)),
                Step::Packet { id, n } => return Some(Ok(self.packet(id, n))),
            }
        }
    }

    fn packet(&self, id: u8, n: usize) -> Packet<'_> {
        Packet { id, instruction: self.out[0], params: &self.out[1..n] }
    }

    fn step(&mut self) -> Step {
        // Find a header; keep a possible partial header at the end.
        let start = (0..self.len).find(|&i| {
            let tail = &self.raw[i..self.len];
            let k = tail.len().min(4);
            tail[..k] == HEADER[..k]
        });
        let Some(start) = start else {
            self.discarded += self.len;
            self.len = 0;
            return Step::NeedMore;
        };
        if start > 0 {
            self.discarded += start;
            self.drop_front(start);
        }
        if self.len < 7 {
            return Step::NeedMore;
        }
        let field = u16::from_le_bytes([self.raw[5], self.raw[6]]);
        let total = 7 + usize::from(field);
        if field < 3 || total > N {
            self.drop_front(1);
            self.discarded += 1;
            return Step::Error(DecodeError::BadLength(field));
        }
        if self.len < total {
            return Step::NeedMore;
        }
        let crc = u16::from_le_bytes([self.raw[total - 2], self.raw[total - 1]]);
        if crc16(0, &self.raw[..total - 2]) != crc {
            self.drop_front(1);
            self.discarded += 1;
            return Step::Error(DecodeError::Crc);
        }
        let id = self.raw[4];
        let body = total - 9;
        self.out[..body].copy_from_slice(&self.raw[7..total - 2]);
        let n = unstuff(&mut self.out[..body]);
        self.drop_front(total);
        Step::Packet { id, n }
    }
}

enum Step {
    NeedMore,
    Error(DecodeError),
    Packet { id: u8, n: usize },
}

#[cfg(test)]
#[path = "decode_tests.rs"]
mod tests;
