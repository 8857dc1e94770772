//! Encoding instruction and status packets into caller-provided buffers.
//!
//! ```text
//! FF FF FD 00 | ID | LEN_L LEN_H | INST | PARAM… | CRC_L CRC_H        LEN = bytes after LEN (INST..CRC)
//! ```
//! Byte stuffing: in INST..last PARAM, every `FF FF FD` is followed by an extra `FD`; LEN counts the stuffed bytes
//! and the CRC covers them. Like ROBOTIS's SDK, packets whose unstuffed LEN is below 8 are not stuffed (they are
//! too short to carry the pattern in a meaningful place, and the SDK's peers do not expect it).

use crate::crc::crc16;

/// The first four bytes of every packet.
pub const HEADER: [u8; 4] = [0xFF, 0xFF, 0xFD, 0x00];
/// The broadcast id: every servo executes; only group reads answer.
pub const BROADCAST_ID: u8 = 0xFE;
/// The largest id a servo may have.
pub const MAX_ID: u8 = 252;

/// Instruction codes.
pub mod inst {
    /// Is a servo there? Answers model number and firmware version.
    pub const PING: u8 = 0x01;
    /// Read a range of the control table.
    pub const READ: u8 = 0x02;
    /// Write a range of the control table.
    pub const WRITE: u8 = 0x03;
    /// Write, executed on the next Action.
    pub const REG_WRITE: u8 = 0x04;
    /// Execute registered writes.
    pub const ACTION: u8 = 0x05;
    /// Restore factory settings (parameter: 0xFF all, 0x01 keep id, 0x02 keep id and baud rate).
    pub const FACTORY_RESET: u8 = 0x06;
    /// Restart the servo.
    pub const REBOOT: u8 = 0x08;
    /// Clear the multi-turn count.
    pub const CLEAR: u8 = 0x10;
    /// A status (reply) packet.
    pub const STATUS: u8 = 0x55;
    /// Read the same range of several servos; each answers with its own status.
    pub const SYNC_READ: u8 = 0x82;
    /// Write the same range of several servos; no answer.
    pub const SYNC_WRITE: u8 = 0x83;
    /// Sync Read answered by one combined status packet.
    pub const FAST_SYNC_READ: u8 = 0x8A;
    /// Read a range per servo; each answers with its own status.
    pub const BULK_READ: u8 = 0x92;
    /// Write a range per servo; no answer.
    pub const BULK_WRITE: u8 = 0x93;
    /// Bulk Read answered by one combined status packet.
    pub const FAST_BULK_READ: u8 = 0x9A;
}

/// The buffer is too small for the packet, or the packet is longer than LEN can say.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BufferTooSmall;

impl core::fmt::Display for BufferTooSmall {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("buffer too small for the packet")
    }
}

/// Writes one packet into a buffer: the header, then body bytes with stuffing, then LEN and the CRC.
pub struct PacketWriter<'a> {
    buf: &'a mut [u8],
    /// Where the body (INST..) starts.
    body: usize,
    len: usize,
    /// Unstuffed body, to decide on stuffing at the end (stuffing is applied in `finish`).
    stuff: bool,
}

impl<'a> PacketWriter<'a> {
    /// Starts a packet to `id` with instruction byte `instruction` (use [`inst::STATUS`] for a status).
    pub fn new(buf: &'a mut [u8], id: u8, instruction: u8) -> Result<Self, BufferTooSmall> {
        if buf.len() < 10 {
            return Err(BufferTooSmall);
        }
        buf[..4].copy_from_slice(&HEADER);
        buf[4] = id;
        buf[7] = instruction;
        Ok(Self { buf, body: 7, len: 8, stuff: true })
    }

    /// Appends one parameter byte.
    pub fn push(&mut self, b: u8) -> Result<&mut Self, BufferTooSmall> {
        *self.buf.get_mut(self.len).ok_or(BufferTooSmall)? = b;
        self.len += 1;
        Ok(self)
    }

    /// Appends parameter bytes.
    pub fn extend(&mut self, bytes: &[u8]) -> Result<&mut Self, BufferTooSmall> {
        let end = self.len + bytes.len();
        self.buf.get_mut(self.len..end).ok_or(BufferTooSmall)?.copy_from_slice(bytes);
        self.len = end;
        Ok(self)
    }

    /// Appends a little-endian u16.
    pub fn u16(&mut self, v: u16) -> Result<&mut Self, BufferTooSmall> {
        self.extend(&v.to_le_bytes())
    }

    /// Appends the CRC of everything written so far, as if the packet ended here, unstuffed (the per-servo CRC
    /// inside a Fast Sync Read reply). Only valid once the final length is known: see
    /// [`encode_fast_status`].
    fn push_running_crc(&mut self, final_len: u16) -> Result<(), BufferTooSmall> {
        self.buf[5..7].copy_from_slice(&final_len.to_le_bytes());
        let crc = crc16(0, &self.buf[..self.len]);
        self.extend(&crc.to_le_bytes()).map(|_| ())
    }

    /// Disables stuffing (for packets whose pattern positions are fixed by the protocol, like the combined
    /// status of a Fast Sync Read, whose LEN must be known in advance).
    fn without_stuffing(mut self) -> Self {
        self.stuff = false;
        self
    }

    /// Stuffs the body, writes LEN and the CRC; returns the packet's length.
    pub fn finish(self) -> Result<usize, BufferTooSmall> {
        let Self { buf, body, mut len, stuff } = self;
        let unstuffed_len = len - body + 2;
        if stuff && unstuffed_len >= 8 {
            // Count the patterns first, then shift from the end, so stuffing is done in place.
            let count = count_patterns(&buf[body..len]);
            if count > 0 {
                let new_len = len + count;
                if new_len + 2 > buf.len() {
                    return Err(BufferTooSmall);
                }
                let (mut r, mut w) = (len, new_len);
                // Walk backwards; a pattern ends at an FD preceded by FF FF (in the unstuffed bytes).
                while r > body {
                    r -= 1;
                    w -= 1;
                    buf[w] = buf[r];
                    if buf[r] == 0xFD && r >= body + 2 && ends_pattern(&buf[body..=r]) {
                        w -= 1;
                        buf[w] = 0xFD;
                    }
                }
                len = new_len;
            }
        }
        let field = u16::try_from(len - body + 2).map_err(|_| BufferTooSmall)?;
        if len + 2 > buf.len() {
            return Err(BufferTooSmall);
        }
        buf[5..7].copy_from_slice(&field.to_le_bytes());
        let crc = crc16(0, &buf[..len]);
        buf[len..len + 2].copy_from_slice(&crc.to_le_bytes());
        Ok(len + 2)
    }
}

/// Does `bytes` end with a stuffable `FF FF FD` (not itself part of an earlier pattern's tail)?
fn ends_pattern(bytes: &[u8]) -> bool {
    // Scan forward with the same automaton the counter uses, to agree on overlapping cases like FF FF FF FD.
    let mut state = 0u8;
    let mut last = false;
    for &b in bytes {
        (state, last) = step(state, b);
    }
    last
}

/// The stuffing automaton over unstuffed bytes: returns the new state and whether `b` completed a pattern.
fn step(state: u8, b: u8) -> (u8, bool) {
    match (state, b) {
        (_, 0xFF) => ((state + 1).min(2), false),
        (2, 0xFD) => (0, true),
        _ => (0, false),
    }
}

fn count_patterns(bytes: &[u8]) -> usize {
    let mut state = 0u8;
    let mut n = 0;
    for &b in bytes {
        let (s, hit) = step(state, b);
        state = s;
        n += usize::from(hit);
    }
    n
}

/// Removes stuffing from `body` in place; returns the unstuffed length.
pub fn unstuff(body: &mut [u8]) -> usize {
    let (mut r, mut w) = (0, 0);
    let mut state = 0u8;
    while r < body.len() {
        let b = body[r];
        body[w] = b;
        w += 1;
        r += 1;
        let (s, hit) = step(state, b);
        state = s;
        if hit && r < body.len() && body[r] == 0xFD {
            r += 1; // the stuffed FD
        }
    }
    w
}

/// Ping `id`.
pub fn ping(buf: &mut [u8], id: u8) -> Result<usize, BufferTooSmall> {
    PacketWriter::new(buf, id, inst::PING)?.finish()
}

/// Read `len` bytes at `addr` of `id`.
pub fn read(buf: &mut [u8], id: u8, addr: u16, len: u16) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, id, inst::READ)?;
    w.u16(addr)?.u16(len)?;
    w.finish()
}

/// Write `data` at `addr` of `id` ([`inst::WRITE`]) or register it ([`inst::REG_WRITE`]).
pub fn write(buf: &mut [u8], id: u8, instruction: u8, addr: u16, data: &[u8]) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, id, instruction)?;
    w.u16(addr)?.extend(data)?;
    w.finish()
}

/// An instruction with one optional parameter byte: Action, Reboot, Factory Reset (mode).
pub fn simple(buf: &mut [u8], id: u8, instruction: u8, param: Option<u8>) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, id, instruction)?;
    if let Some(p) = param {
        w.push(p)?;
    }
    w.finish()
}

/// Sync Read or Fast Sync Read (`instruction`) of `len` bytes at `addr` from `ids`.
pub fn sync_read(buf: &mut [u8], instruction: u8, addr: u16, len: u16, ids: &[u8]) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID, instruction)?;
    w.u16(addr)?.u16(len)?.extend(ids)?;
    w.finish()
}

/// Sync Write of `len` bytes at `addr`: `data` holds `len` bytes per id, in the order of `ids`.
pub fn sync_write(buf: &mut [u8], addr: u16, len: u16, ids: &[u8], data: &[u8]) -> Result<usize, BufferTooSmall> {
    if data.len() != ids.len() * usize::from(len) {
        return Err(BufferTooSmall);
    }
    let mut w = PacketWriter::new(buf, BROADCAST_ID, inst::SYNC_WRITE)?;
    w.u16(addr)?.u16(len)?;
    for (id, chunk) in ids.iter().zip(data.chunks(usize::from(len).max(1))) {
        w.push(*id)?.extend(chunk)?;
    }
    w.finish()
}

/// Bulk Read or Fast Bulk Read (`instruction`): per servo `(id, addr, len)`.
pub fn bulk_read(buf: &mut [u8], instruction: u8, items: &[(u8, u16, u16)]) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID, instruction)?;
    for &(id, addr, len) in items {
        w.push(id)?.u16(addr)?.u16(len)?;
    }
    w.finish()
}

/// Bulk Write: per servo `(id, addr, data)`.
pub fn bulk_write<'d>(
    buf: &mut [u8],
    items: impl IntoIterator<Item = (u8, u16, &'d [u8])>,
) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, BROADCAST_ID, inst::BULK_WRITE)?;
    for (id, addr, data) in items {
        let len = u16::try_from(data.len()).map_err(|_| BufferTooSmall)?;
        w.push(id)?.u16(addr)?.u16(len)?.extend(data)?;
    }
    w.finish()
}

/// A status packet from `id` with error byte `error` and `params`.
pub fn status(buf: &mut [u8], id: u8, error: u8, params: &[u8]) -> Result<usize, BufferTooSmall> {
    let mut w = PacketWriter::new(buf, id, inst::STATUS)?;
    w.push(error)?.extend(params)?;
    w.finish()
}

/// The combined status of a Fast Sync Read (or Fast Bulk Read): one packet from the broadcast id, made of one
/// block per servo, `[ERR][ID][DATA…][CRC]`, where each block's CRC is the CRC of the packet up to it and the last
/// block's CRC is the packet's own. `8 + Σ(len + 4)` bytes; not stuffed, as the reader locates blocks by offset.
pub fn fast_status<'d>(
    buf: &mut [u8],
    blocks: impl IntoIterator<Item = (u8, u8, &'d [u8])> + Clone,
) -> Result<usize, BufferTooSmall> {
    let body: usize = blocks.clone().into_iter().map(|(_, _, d)| d.len() + 4).sum();
    let final_len = u16::try_from(body + 1).map_err(|_| BufferTooSmall)?;
    let mut w = PacketWriter::new(buf, BROADCAST_ID, inst::STATUS)?.without_stuffing();
    let mut iter = blocks.into_iter().peekable();
    while let Some((error, id, data)) = iter.next() {
        w.push(error)?.push(id)?.extend(data)?;
        if iter.peek().is_some() {
            w.push_running_crc(final_len)?;
        }
    }
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bytes(f: impl FnOnce(&mut [u8]) -> Result<usize, BufferTooSmall>) -> std::vec::Vec<u8> {
        let mut buf = [0u8; 256];
        let n = f(&mut buf).unwrap();
        buf[..n].to_vec()
    }

    extern crate std;

    #[test]
    fn instruction_packets_match_the_emanual() {
        assert_eq!(bytes(|b| ping(b, 1)), [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]);
        assert_eq!(
            bytes(|b| read(b, 1, 132, 4)),
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x02, 0x84, 0x00, 0x04, 0x00, 0x1D, 0x15]
        );
        assert_eq!(
            bytes(|b| write(b, 1, inst::WRITE, 116, &512u32.to_le_bytes())),
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x09, 0x00, 0x03, 0x74, 0x00, 0x00, 0x02, 0x00, 0x00, 0xCA, 0x89]
        );
        assert_eq!(
            bytes(|b| sync_read(b, inst::SYNC_READ, 132, 4, &[1, 2])),
            [0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x09, 0x00, 0x82, 0x84, 0x00, 0x04, 0x00, 0x01, 0x02, 0xCE, 0xFA]
        );
        let mut data = std::vec::Vec::new();
        data.extend(150u32.to_le_bytes());
        data.extend(170u32.to_le_bytes());
        assert_eq!(
            bytes(|b| sync_write(b, 116, 4, &[1, 2], &data)),
            [
                0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x11, 0x00, 0x83, 0x74, 0x00, 0x04, 0x00, 0x01, 0x96, 0x00, 0x00, 0x00,
                0x02, 0xAA, 0x00, 0x00, 0x00, 0x82, 0x87
            ]
        );
        assert_eq!(
            bytes(|b| bulk_read(b, inst::BULK_READ, &[(1, 144, 2), (2, 146, 1)])),
            [
                0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x0D, 0x00, 0x92, 0x01, 0x90, 0x00, 0x02, 0x00, 0x02, 0x92, 0x00, 0x01,
                0x00, 0x1A, 0x05
            ]
        );
    }

    #[test]
    fn status_packets_match_the_emanual() {
        assert_eq!(
            bytes(|b| status(b, 1, 0, &166u32.to_le_bytes())),
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x08, 0x00, 0x55, 0x00, 0xA6, 0x00, 0x00, 0x00, 0x8C, 0xC0]
        );
        assert_eq!(
            bytes(|b| status(b, 1, 0, &[0x06, 0x04, 0x26])),
            [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26, 0x65, 0x5D]
        );
        assert_eq!(bytes(|b| status(b, 1, 0, &[])), [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x04, 0x00, 0x55, 0x00, 0xA1, 0x0C]);
    }

    #[test]
    fn stuffing_inserts_fd_after_each_pattern_and_round_trips() {
        // Write at 0x0010 of FF FF FD 01 FF FF FF FD: two patterns.
        let p = bytes(|b| write(b, 1, inst::WRITE, 0x10, &[0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFF, 0xFD]));
        let body = &p[7..p.len() - 2];
        assert_eq!(body, [0x03, 0x10, 0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x01, 0xFF, 0xFF, 0xFF, 0xFD, 0xFD]);
        assert_eq!(u16::from_le_bytes([p[5], p[6]]) as usize, body.len() + 2);
        assert_eq!(crc16(0, &p[..p.len() - 2]).to_le_bytes(), [p[p.len() - 2], p[p.len() - 1]]);
        let mut copy = body.to_vec();
        let n = unstuff(&mut copy);
        assert_eq!(&copy[..n], [0x03, 0x10, 0x00, 0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFF, 0xFD]);
        // Short packets are not stuffed (as in the SDK).
        let short = bytes(|b| write(b, 1, inst::WRITE, 0xFFFF, &[0xFD]));
        assert_eq!(&short[7..short.len() - 2], [0x03, 0xFF, 0xFF, 0xFD]);
    }

    #[test]
    fn fast_sync_status_has_one_block_per_servo() {
        let p = bytes(|b| fast_status(b, [(0u8, 1u8, &[1u8, 2][..]), (0, 2, &[3, 4]), (0x80, 3, &[5, 6])]));
        assert_eq!(p.len(), 8 + 3 * (2 + 4));
        assert_eq!(u16::from_le_bytes([p[5], p[6]]) as usize, p.len() - 7);
        assert_eq!((p[4], p[7]), (BROADCAST_ID, inst::STATUS));
        for (i, id) in [1u8, 2, 3].into_iter().enumerate() {
            let block = 8 + i * 6;
            assert_eq!(p[block + 1], id);
            assert_eq!(&p[block + 2..block + 4], [2 * id - 1, 2 * id]);
            let crc = crc16(0, &p[..block + 4]).to_le_bytes();
            assert_eq!(&p[block + 4..block + 6], crc, "block {i} ends with the CRC so far");
        }
    }

    #[test]
    fn too_small_buffers_are_errors_not_panics() {
        let mut buf = [0u8; 12];
        assert_eq!(write(&mut buf, 1, inst::WRITE, 0, &[0; 8]), Err(BufferTooSmall));
        assert_eq!(ping(&mut buf[..5], 1), Err(BufferTooSmall));
        let mut buf = [0u8; 16];
        assert_eq!(write(&mut buf, 1, inst::WRITE, 0x10, &[0xFF, 0xFF, 0xFD, 0]), Err(BufferTooSmall));
    }
}
