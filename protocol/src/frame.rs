//! Framing of the glove's serial link.
//!
//! A frame on the wire is `COBS(payload ‖ crc16_le(payload)) ‖ 0x00`: consistent-overhead byte stuffing removes
//! every zero from the body, so `0x00` only ever marks the end of a frame. A receiver that starts mid-stream, or
//! that sees garbage, resynchronises at the next `0x00`; the CRC-16 ([`crate::crc`]) rejects anything that is not
//! a frame the sender built. The overhead is 3 bytes plus one per 254 payload bytes.

use crate::crc::crc16;

/// The largest payload a frame carries.
pub const MAX_PAYLOAD: usize = 256;
/// The largest frame on the wire: payload, CRC, COBS overhead and the delimiter.
pub const MAX_FRAME: usize = MAX_PAYLOAD + 2 + MAX_PAYLOAD.div_ceil(254) + 1 + 1;

/// Why bytes between two delimiters were not a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// More bytes than the largest frame arrived without a delimiter.
    TooLong,
    /// The COBS stuffing is invalid (a code byte points past the end of the frame).
    BadStuffing,
    /// The frame is shorter than its CRC.
    TooShort,
    /// The CRC does not match the payload.
    BadCrc,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FrameError::TooLong => "frame longer than the maximum without a delimiter",
            FrameError::BadStuffing => "invalid byte stuffing",
            FrameError::TooShort => "frame shorter than its checksum",
            FrameError::BadCrc => "checksum mismatch",
        })
    }
}

impl core::error::Error for FrameError {}

/// Encodes `payload` as one frame into `out` and returns the frame's length, or `None` if the payload is larger
/// than [`MAX_PAYLOAD`] or `out` is too small.
pub fn encode_frame(payload: &[u8], out: &mut [u8]) -> Option<usize> {
    if payload.len() > MAX_PAYLOAD {
        return None;
    }
    let crc = crc16(payload).to_le_bytes();
    let body = payload.iter().chain(crc.iter()).copied();
    let mut code_at = 0;
    let mut len = 1;
    let mut code: u8 = 1;
    for b in body {
        if b == 0 {
            *out.get_mut(code_at)? = code;
            code_at = len;
            len += 1;
            code = 1;
        } else {
            *out.get_mut(len)? = b;
            len += 1;
            code += 1;
            if code == 0xFF {
                *out.get_mut(code_at)? = code;
                code_at = len;
                len += 1;
                code = 1;
            }
        }
    }
    *out.get_mut(code_at)? = code;
    *out.get_mut(len)? = 0;
    Some(len + 1)
}

/// Encodes `msg` with the [codec](crate::codec) and frames it into `out`; returns the frame's length, or `None`
/// if the message does not fit a frame or `out`.
pub fn encode_message<T: serde::Serialize>(msg: &T, out: &mut [u8]) -> Option<usize> {
    let mut payload = [0u8; MAX_PAYLOAD];
    let bytes = crate::codec::encode(msg, &mut payload).ok()?;
    encode_frame(bytes, out)
}

/// Undoes COBS in place; returns the decoded length.
fn cobs_decode_in_place(buf: &mut [u8]) -> Result<usize, FrameError> {
    let (mut read, mut write) = (0, 0);
    while read < buf.len() {
        let code = usize::from(buf[read]);
        if code == 0 || read + code > buf.len() {
            return Err(FrameError::BadStuffing);
        }
        read += 1;
        for _ in 1..code {
            buf[write] = buf[read];
            write += 1;
            read += 1;
        }
        if code != 0xFF && read < buf.len() {
            buf[write] = 0;
            write += 1;
        }
    }
    Ok(write)
}

/// A streaming frame decoder: push received bytes in any chunking, get payloads out.
///
/// It holds one frame's worth of bytes, never allocates, and never panics on any input.
pub struct FrameDecoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overflowed: bool,
}

impl Default for FrameDecoder {
    fn default() -> Self {
        Self::new()
    }
}

impl FrameDecoder {
    /// A decoder that waits for the first delimiter.
    pub const fn new() -> Self {
        Self { buf: [0; MAX_FRAME], len: 0, overflowed: false }
    }

    /// Forgets any partial frame.
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
    }

    /// Consumes bytes from `input` up to and including the next delimiter.
    ///
    /// Returns how many bytes were consumed and, if a delimiter was reached, the frame's payload or why it was
    /// not a frame. Empty frames (two delimiters in a row, as a sender may use to flush a line) are skipped.
    pub fn push<'a>(&'a mut self, input: &[u8]) -> (usize, Option<Result<&'a [u8], FrameError>>) {
        for (i, &b) in input.iter().enumerate() {
            if b != 0 {
                if self.len < MAX_FRAME {
                    self.buf[self.len] = b;
                    self.len += 1;
                } else {
                    self.overflowed = true;
                }
                continue;
            }
            let (len, overflowed) = (self.len, self.overflowed);
            self.reset();
            if overflowed {
                return (i + 1, Some(Err(FrameError::TooLong)));
            }
            if len == 0 {
                continue;
            }
            let result = cobs_decode_in_place(&mut self.buf[..len]).and_then(|n| {
                if n < 2 {
                    return Err(FrameError::TooShort);
                }
                let (payload, crc) = self.buf[..n].split_at(n - 2);
                if crc16(payload).to_le_bytes() == [crc[0], crc[1]] { Ok(n - 2) } else { Err(FrameError::BadCrc) }
            });
            return (i + 1, Some(result.map(|n| &self.buf[..n])));
        }
        (input.len(), None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    extern crate std;
    use std::vec;
    use std::vec::Vec;

    fn decode_all(stream: &[u8]) -> (Vec<Vec<u8>>, Vec<FrameError>) {
        let mut dec = FrameDecoder::new();
        let (mut frames, mut errors) = (Vec::new(), Vec::new());
        let mut rest = stream;
        while !rest.is_empty() {
            let (used, out) = dec.push(rest);
            match out {
                Some(Ok(p)) => frames.push(p.to_vec()),
                Some(Err(e)) => errors.push(e),
                None => {}
            }
            rest = &rest[used..];
        }
        (frames, errors)
    }

    fn frame(payload: &[u8]) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode_frame(payload, &mut out).unwrap();
        out[..n].to_vec()
    }

    #[test]
    fn round_trip_of_every_length_and_zero_pattern() {
        for len in 0..=MAX_PAYLOAD {
            for fill in [0u8, 1, 0xFF] {
                let payload: Vec<u8> = (0..len).map(|i| if i % 7 == 3 { fill } else { (i % 251) as u8 + 1 }).collect();
                let f = frame(&payload);
                assert!(f.len() <= MAX_FRAME);
                assert_eq!(f.iter().filter(|&&b| b == 0).count(), 1, "only the delimiter is zero");
                assert_eq!(decode_all(&f), (vec![payload], vec![]));
            }
        }
    }

    #[test]
    fn oversized_payload_is_refused() {
        let mut out = [0u8; 2 * MAX_FRAME];
        assert_eq!(encode_frame(&[1; MAX_PAYLOAD + 1], &mut out), None);
        assert_eq!(encode_frame(&[1; 10], &mut out[..5]), None);
    }

    #[test]
    fn resynchronises_after_garbage_and_keeps_the_next_frame() {
        let mut stream = b"\x13\x37garbage without delimiter".to_vec();
        stream.push(0);
        stream.extend(frame(b"first"));
        stream.extend([0xAA; 3 * MAX_FRAME]); // a run longer than any frame
        stream.push(0);
        stream.extend(frame(b"second"));
        let (frames, errors) = decode_all(&stream);
        assert_eq!(frames, vec![b"first".to_vec(), b"second".to_vec()]);
        assert_eq!(errors.len(), 2);
        assert!(errors.contains(&FrameError::TooLong));
    }

    #[test]
    fn a_flipped_bit_is_caught_by_the_crc() {
        let good = frame(b"glove state 1234");
        for i in 0..good.len() - 1 {
            for bit in 0..8 {
                let mut bad = good.clone();
                bad[i] ^= 1 << bit;
                let (frames, errors) = decode_all(&bad);
                // Flipping a byte to zero splits the frame; anything else must fail the CRC or the stuffing.
                assert!(frames.is_empty(), "corruption at byte {i} bit {bit} went unnoticed");
                assert!(!errors.is_empty());
            }
        }
    }

    #[test]
    fn byte_by_byte_feeding_equals_bulk() {
        let mut stream = frame(b"a");
        stream.extend(frame(&[0, 0, 0]));
        stream.extend(frame(&[]));
        let mut dec = FrameDecoder::new();
        let mut got = Vec::new();
        for b in &stream {
            if let (_, Some(r)) = dec.push(core::slice::from_ref(b)) {
                got.push(r.unwrap().to_vec());
            }
        }
        assert_eq!(got, vec![b"a".to_vec(), vec![0, 0, 0], vec![]]);
    }

    #[test]
    fn frame_bytes_are_pinned() {
        // The wire bytes, CRC included, of the glove's hello and the host's hello (see link.rs): a new CRC
        // implementation must produce exactly these.
        assert_eq!(frame(&[0, 7, 1, 2, 3, 1, 100]), [0x01, 0x09, 0x07, 0x01, 0x02, 0x03, 0x01, 0x64, 0xF5, 0x38, 0x00]);
        assert_eq!(frame(&[0, 1]), [0x01, 0x04, 0x01, 0x2E, 0x0D, 0x00]);
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        let mut rng = fastrand::Rng::with_seed(0x1234_5678);
        let mut dec = FrameDecoder::new();
        for _ in 0..200_000 {
            let b = [rng.u8(..5)]; // many zeros and small codes
            let _ = dec.push(&b);
        }
    }
}
