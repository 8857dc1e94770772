//! A blocking Protocol 2.0 bus over any serial port.
//!
//! Every transaction waits exactly as long as the reply can take, computed from the baud rate and the packet
//! sizes: the instruction's wire time, each expected servo's Return Delay Time and turnaround, the replies' wire
//! time, plus a latency margin for the host's serial path (USB adapters deliver bytes in bursts; a pseudo-terminal
//! wakes the reader within a scheduler tick). There is no fixed 34 ms pad: a missing servo costs one computed
//! timeout, not a control cycle.

use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use crate::control_table::Item;
use crate::decode::{DecodeError, Decoder};
use crate::packet::{self, BROADCAST_ID, BufferTooSmall, inst};

/// A serial port the bus can drive: bytes both ways, and a read timeout.
pub trait Port: Read + Write {
    /// Sets how long a read waits for the first byte.
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()>;
    /// Drops bytes received but not read (stale replies).
    fn clear_input(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Port for Box<dyn serialport::SerialPort> {
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        self.set_timeout(timeout).map_err(io::Error::from)
    }
    fn clear_input(&mut self) -> io::Result<()> {
        self.clear(serialport::ClearBuffer::Input).map_err(io::Error::from)
    }
}

impl Port for serialport::TTYPort {
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        serialport::SerialPort::set_timeout(self, timeout).map_err(io::Error::from)
    }
    fn clear_input(&mut self) -> io::Result<()> {
        serialport::SerialPort::clear(self, serialport::ClearBuffer::Input).map_err(io::Error::from)
    }
}

/// Why a transaction failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// No (complete) reply from `id` within the computed timeout.
    #[error("servo {id}: no reply within {waited:?}")]
    Timeout {
        /// The servo.
        id: u8,
        /// How long the bus waited.
        waited: Duration,
    },
    /// A reply failed its CRC.
    #[error("servo {id}: reply failed its CRC")]
    Crc {
        /// The servo expected to answer.
        id: u8,
    },
    /// The servo answered with an error.
    #[error("servo {id}: {}", describe_error(*.error))]
    Servo {
        /// The servo.
        id: u8,
        /// The status packet's error byte.
        error: u8,
    },
    /// A reply from another servo than expected.
    #[error("expected a reply from servo {expected}, got one from {got}")]
    WrongId {
        /// The servo asked.
        expected: u8,
        /// The servo that answered.
        got: u8,
    },
    /// A reply shorter than the data asked for.
    #[error("servo {id}: reply has {got} data bytes, expected {expected}")]
    ShortPacket {
        /// The servo.
        id: u8,
        /// Bytes asked for.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The request does not fit a packet.
    #[error("request too large for one packet")]
    TooLarge,
    /// The port failed.
    #[error("serial port: {0}")]
    Io(#[from] io::Error),
}

/// A human description of a status error byte.
pub fn describe_error(error: u8) -> String {
    let kind = match error & 0x7F {
        0 => "no error",
        1 => "result fail",
        2 => "instruction error",
        3 => "CRC error",
        4 => "data range error",
        5 => "data length error",
        6 => "data limit error",
        7 => "access error",
        _ => "unknown error",
    };
    if error & 0x80 != 0 { format!("{kind}, hardware alert (read Hardware Error Status)") } else { kind.to_owned() }
}

impl From<BufferTooSmall> for BusError {
    fn from(_: BufferTooSmall) -> Self {
        BusError::TooLarge
    }
}

/// How the bus times its transactions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusTiming {
    /// The bus's baud rate.
    pub baud_bps: u32,
    /// The largest Return Delay Time among the servos (0 once configured as DEX-Mouse does; 500 µs by default).
    pub return_delay: Duration,
    /// A servo's internal turnaround before it starts replying (not published for the XL330; MX servos were
    /// measured at ~50 µs in all, most of it their Return Delay Time's resolution).
    pub turnaround: Duration,
    /// The host's serial path latency (USB adapter latency timer, scheduler): 1 ms with the FTDI latency timer at 1.
    pub latency_margin: Duration,
}

impl BusTiming {
    /// Timing for `baud_bps` with Return Delay Time 0, 10 µs turnaround per servo and a 1 ms latency margin.
    pub fn new(baud_bps: u32) -> Self {
        Self {
            baud_bps,
            return_delay: Duration::ZERO,
            turnaround: Duration::from_micros(10),
            latency_margin: Duration::from_millis(1),
        }
    }

    /// How long `bytes` take on the wire (8N1).
    pub fn wire(&self, bytes: usize) -> Duration {
        Duration::from_nanos(bytes as u64 * 10_000_000_000 / u64::from(self.baud_bps.max(1)))
    }

    /// How long to wait for the one combined reply of a fast group read from `servos` servos, `reply_bytes`
    /// long: the servos answer in one chain, so the turnaround counts once, each servo's Return Delay Time still
    /// counts.
    pub fn fast_read_timeout(&self, request_bytes: usize, servos: usize, reply_bytes: usize) -> Duration {
        self.wire(request_bytes)
            + self.turnaround
            + self.return_delay * servos as u32
            + self.wire(reply_bytes)
            + self.latency_margin
    }

    /// How long to wait for `replies` status packets totalling `reply_bytes` after sending `request_bytes`.
    pub fn timeout(&self, request_bytes: usize, replies: usize, reply_bytes: usize) -> Duration {
        self.wire(request_bytes)
            + (self.return_delay + self.turnaround) * replies as u32
            + self.wire(reply_bytes)
            + self.latency_margin
    }
}

/// Ping's answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PingInfo {
    /// Model number.
    pub model_number: u16,
    /// Firmware version.
    pub firmware_version: u8,
}

/// The outcome for one servo of a group read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReadStatus {
    /// Data received.
    Ok,
    /// No reply (missing, or the combined reply broke off before it).
    Missing,
    /// Replied with this error byte (data may still be valid if only the alert bit is set).
    Error(u8),
}

impl ReadStatus {
    /// A reply with error byte `error` and `got` data bytes of the `want` asked for.
    fn of(error: u8, got: usize, want: usize) -> Self {
        if error != 0 {
            ReadStatus::Error(error)
        } else if got < want {
            ReadStatus::Missing
        } else {
            ReadStatus::Ok
        }
    }
}

/// A Protocol 2.0 bus on a port.
pub struct Bus<P: Port> {
    port: P,
    timing: BusTiming,
    decoder: Decoder<4096>,
    tx: Vec<u8>,
    rx: [u8; 1024],
    /// When the bytes sent so far have left the wire: an instruction written right after a Sync Write waits for
    /// it in the adapter, so its reply's deadline counts from here.
    wire_free_at: Instant,
}

/// How long the last read after a reply's deadline waits: not at all, in effect (a poll of the port's buffer).
const LAST_LOOK: Duration = Duration::from_micros(1);

/// Status bytes of a reply with `data` bytes: header 4, id, len 2, inst, err, data, crc 2.
const fn status_len(data: usize) -> usize {
    11 + data
}

impl<P: Port> Bus<P> {
    /// A bus on `port` with `timing`.
    pub fn new(port: P, timing: BusTiming) -> Self {
        Self { port, timing, decoder: Decoder::new(), tx: vec![0; 4096], rx: [0; 1024], wire_free_at: Instant::now() }
    }

    /// The timing in use.
    pub fn timing(&self) -> BusTiming {
        self.timing
    }

    /// Changes the timing (after reconfiguring Return Delay Time or the baud rate).
    pub fn set_timing(&mut self, timing: BusTiming) {
        self.timing = timing;
    }

    /// The port.
    pub fn port_mut(&mut self) -> &mut P {
        &mut self.port
    }

    /// Sends `n` bytes of the transmit buffer; returns when they start on the wire (after what is still queued).
    fn send(&mut self, n: usize) -> Result<Instant, BusError> {
        // A late reply from an earlier transaction must not be taken for this one's.
        self.decoder.clear();
        let _ = self.port.clear_input();
        self.port.write_all(&self.tx[..n])?;
        self.port.flush()?;
        let start = self.wire_free_at.max(Instant::now());
        self.wire_free_at = start + self.timing.wire(n);
        Ok(start)
    }

    /// Sends a request with no reply.
    fn send_only(&mut self, n: usize) -> Result<(), BusError> {
        self.send(n).map(|_| ())
    }

    /// Waits until `deadline` for the next status packet; copies its params after the error byte into `data`.
    /// Once the deadline has passed, the port is read once more without waiting before the reply is called lost:
    /// a thread that did not run until after the deadline (a busy machine) finds the reply that arrived meanwhile
    /// in the port's buffer (a stress run's unit test lost a servo's reply so, with 1.6 ms to wait).
    fn receive(&mut self, expect: u8, deadline: Instant, data: &mut [u8]) -> Result<(u8, u8, usize), BusError> {
        let mut looked_after_deadline = false;
        loop {
            if let Some(r) = self.decoder.poll() {
                match r {
                    Ok(p) => {
                        let Some((err, params)) = p.status() else { continue };
                        let n = params.len().min(data.len());
                        data[..n].copy_from_slice(&params[..n]);
                        return Ok((p.id, err, params.len()));
                    }
                    Err(DecodeError::Crc) => return Err(BusError::Crc { id: expect }),
                    Err(DecodeError::BadLength(_)) => continue,
                }
            }
            let now = Instant::now();
            let wait = if now < deadline {
                deadline - now
            } else if !looked_after_deadline {
                looked_after_deadline = true;
                LAST_LOOK
            } else {
                if let Some(Ok(p)) = self.decoder.poll_or_skip()
                    && let Some((err, params)) = p.status()
                {
                    let n = params.len().min(data.len());
                    data[..n].copy_from_slice(&params[..n]);
                    return Ok((p.id, err, params.len()));
                }
                return Err(BusError::Timeout { id: expect, waited: Duration::ZERO });
            };
            self.port.set_read_timeout(wait)?;
            match self.port.read(&mut self.rx) {
                Ok(n) => {
                    let mut rest = &self.rx[..n];
                    while !rest.is_empty() {
                        let used = self.decoder.push(rest);
                        rest = &rest[used..];
                        if used == 0 {
                            break;
                        }
                    }
                }
                Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => {}
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e.into()),
            }
        }
    }

    /// One instruction to one servo and its status reply with `data.len()` data bytes.
    fn transact(&mut self, id: u8, n: usize, data: &mut [u8]) -> Result<(), BusError> {
        let timeout = self.timing.timeout(n, 1, status_len(data.len()));
        let deadline = self.send(n)? + timeout;
        let (got_id, err, len) = self.receive(id, deadline, data).map_err(|e| match e {
            BusError::Timeout { id, .. } => BusError::Timeout { id, waited: timeout },
            e => e,
        })?;
        if got_id != id {
            return Err(BusError::WrongId { expected: id, got: got_id });
        }
        if err & 0x7F != 0 {
            return Err(BusError::Servo { id, error: err });
        }
        if len < data.len() {
            return Err(BusError::ShortPacket { id, expected: data.len(), got: len });
        }
        Ok(())
    }

    /// Pings `id`.
    pub fn ping(&mut self, id: u8) -> Result<PingInfo, BusError> {
        let n = packet::ping(&mut self.tx, id)?;
        let mut d = [0u8; 3];
        self.transact(id, n, &mut d)?;
        Ok(PingInfo { model_number: u16::from_le_bytes([d[0], d[1]]), firmware_version: d[2] })
    }

    /// Reads `data.len()` bytes at `addr` of `id`.
    pub fn read(&mut self, id: u8, addr: u16, data: &mut [u8]) -> Result<(), BusError> {
        let len = u16::try_from(data.len()).map_err(|_| BusError::TooLarge)?;
        let n = packet::read(&mut self.tx, id, addr, len)?;
        self.transact(id, n, data)
    }

    /// Writes `data` at `addr` of `id` and waits for its status (no wait for the broadcast id).
    pub fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), BusError> {
        self.write_with(inst::WRITE, id, addr, data)
    }

    /// Registers a write at `addr` of `id`, executed on [`Bus::action`].
    pub fn reg_write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), BusError> {
        self.write_with(inst::REG_WRITE, id, addr, data)
    }

    fn write_with(&mut self, instruction: u8, id: u8, addr: u16, data: &[u8]) -> Result<(), BusError> {
        let n = packet::write(&mut self.tx, id, instruction, addr, data)?;
        if id == BROADCAST_ID {
            return self.send_only(n);
        }
        self.transact(id, n, &mut [])
    }

    fn simple(&mut self, id: u8, instruction: u8, param: Option<u8>) -> Result<(), BusError> {
        let n = packet::simple(&mut self.tx, id, instruction, param)?;
        if id == BROADCAST_ID {
            return self.send_only(n);
        }
        self.transact(id, n, &mut [])
    }

    /// Executes registered writes (`id` may be the broadcast id).
    pub fn action(&mut self, id: u8) -> Result<(), BusError> {
        self.simple(id, inst::ACTION, None)
    }

    /// Reboots `id`.
    pub fn reboot(&mut self, id: u8) -> Result<(), BusError> {
        self.simple(id, inst::REBOOT, None)
    }

    /// Factory-resets `id` (`mode`: 0xFF all, 0x01 keep id, 0x02 keep id and baud rate).
    pub fn factory_reset(&mut self, id: u8, mode: u8) -> Result<(), BusError> {
        self.simple(id, inst::FACTORY_RESET, Some(mode))
    }

    /// Reads a control-table item of `id`, sign-extended when the item is signed.
    pub fn read_item(&mut self, id: u8, item: &Item) -> Result<i64, BusError> {
        let mut d = [0u8; 4];
        let size = usize::from(item.size).min(4);
        self.read(id, item.address, &mut d[..size])?;
        Ok(item_value(item, &d[..size]))
    }

    /// Writes a control-table item of `id` (the value is truncated to the item's size).
    pub fn write_item(&mut self, id: u8, item: &Item, value: i64) -> Result<(), BusError> {
        let size = usize::from(item.size).min(4);
        self.write(id, item.address, &value.to_le_bytes()[..size])
    }

    /// Sync Read (one status per servo) of `len` bytes at `addr` from `ids` into `out` (`len` bytes per id);
    /// `status[i]` tells how servo `ids[i]` answered. Fails only if the port fails.
    pub fn sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
        out: &mut [u8],
        status: &mut [ReadStatus],
    ) -> Result<(), BusError> {
        let l = usize::from(len);
        if out.len() < ids.len() * l || status.len() < ids.len() {
            return Err(BusError::TooLarge);
        }
        let n = packet::sync_read(&mut self.tx, inst::SYNC_READ, addr, len, ids)?;
        let timeout = self.timing.timeout(n, ids.len(), ids.len() * status_len(l));
        let deadline = self.send(n)? + timeout;
        let slots: Vec<(u8, usize)> = ids.iter().map(|&id| (id, l)).collect();
        self.collect(deadline, &slots, out, status)
    }

    /// Fast Sync Read (one combined status) of `len` bytes at `addr` from `ids` into `out` (`len` bytes per id);
    /// `status[i]` tells how servo `ids[i]` answered. Fails only if the port fails.
    pub fn fast_sync_read(
        &mut self,
        addr: u16,
        len: u16,
        ids: &[u8],
        out: &mut [u8],
        status: &mut [ReadStatus],
    ) -> Result<(), BusError> {
        let l = usize::from(len);
        if out.len() < ids.len() * l || status.len() < ids.len() {
            return Err(BusError::TooLarge);
        }
        let n = packet::sync_read(&mut self.tx, inst::FAST_SYNC_READ, addr, len, ids)?;
        let reply_len = 8 + ids.len() * (l + 4);
        let timeout = self.timing.fast_read_timeout(n, ids.len(), reply_len);
        let deadline = self.send(n)? + timeout;
        status[..ids.len()].fill(ReadStatus::Missing);
        let mut params = vec![0u8; reply_len];
        let (_, first_err, got) = match self.receive(BROADCAST_ID, deadline, &mut params) {
            Ok(r) => r,
            Err(BusError::Timeout { .. } | BusError::Crc { .. }) => return Ok(()),
            Err(e) => return Err(e),
        };
        // params (after the first error byte): [ID][DATA][CRC] then [ERR][ID][DATA][CRC]... the last without CRC.
        let mut err = first_err;
        let mut at = 0;
        let got = got.min(params.len());
        while at < got {
            let Some(&id) = params.get(at) else { break };
            let data = params.get(at + 1..at + 1 + l);
            if let (Some(k), Some(data)) = (ids.iter().position(|&x| x == id), data) {
                out[k * l..(k + 1) * l].copy_from_slice(data);
                status[k] = if err != 0 { ReadStatus::Error(err) } else { ReadStatus::Ok };
            }
            at += 1 + l + 2;
            match params.get(at) {
                Some(&e) if at < got => {
                    err = e;
                    at += 1;
                }
                _ => break,
            }
        }
        Ok(())
    }

    /// Sync Write of `len` bytes at `addr`: `data` holds `len` bytes per id, in the order of `ids`. No reply.
    pub fn sync_write(&mut self, addr: u16, len: u16, ids: &[u8], data: &[u8]) -> Result<(), BusError> {
        let n = packet::sync_write(&mut self.tx, addr, len, ids, data)?;
        self.send_only(n)
    }

    /// Bulk Read: per servo `(id, addr, len)`; `out` receives the data back to back; `status[i]` for item `i`.
    pub fn bulk_read(
        &mut self,
        items: &[(u8, u16, u16)],
        out: &mut [u8],
        status: &mut [ReadStatus],
    ) -> Result<(), BusError> {
        let total: usize = items.iter().map(|&(_, _, l)| usize::from(l)).sum();
        if out.len() < total || status.len() < items.len() {
            return Err(BusError::TooLarge);
        }
        let n = packet::bulk_read(&mut self.tx, inst::BULK_READ, items)?;
        let reply: usize = items.iter().map(|&(_, _, l)| status_len(usize::from(l))).sum();
        let timeout = self.timing.timeout(n, items.len(), reply);
        let deadline = self.send(n)? + timeout;
        let slots: Vec<(u8, usize)> = items.iter().map(|&(id, _, l)| (id, usize::from(l))).collect();
        self.collect(deadline, &slots, out, status)
    }

    /// Collects one status per slot `(id, len)` until `deadline`, each slot's data into its place in `out`
    /// (slots back to back), its outcome into `status`.
    fn collect(
        &mut self,
        deadline: Instant,
        slots: &[(u8, usize)],
        out: &mut [u8],
        status: &mut [ReadStatus],
    ) -> Result<(), BusError> {
        status[..slots.len()].fill(ReadStatus::Missing);
        let mut buf = vec![0u8; slots.iter().map(|&(_, l)| l).max().unwrap_or(0)];
        for _ in 0..slots.len() {
            match self.receive(BROADCAST_ID, deadline, &mut buf) {
                Ok((id, err, got)) => {
                    let mut offset = 0;
                    for (k, &(slot_id, l)) in slots.iter().enumerate() {
                        if slot_id == id {
                            if got >= l {
                                out[offset..offset + l].copy_from_slice(&buf[..l]);
                            }
                            status[k] = ReadStatus::of(err, got, l);
                            break;
                        }
                        offset += l;
                    }
                }
                Err(BusError::Timeout { .. }) => break,
                Err(BusError::Crc { .. }) => continue,
                Err(e) => return Err(e),
            }
        }
        Ok(())
    }

    /// Bulk Write: per servo `(id, addr, data)`. No reply.
    pub fn bulk_write<'d>(&mut self, items: impl IntoIterator<Item = (u8, u16, &'d [u8])>) -> Result<(), BusError> {
        let n = packet::bulk_write(&mut self.tx, items)?;
        self.send_only(n)
    }
}

/// An item's value from its little-endian bytes, sign-extended when the item is signed.
pub fn item_value(item: &Item, bytes: &[u8]) -> i64 {
    let mut v = [0u8; 8];
    v[..bytes.len()].copy_from_slice(bytes);
    let raw = i64::from_le_bytes(v);
    if item.signed && !bytes.is_empty() {
        let shift = 64 - 8 * bytes.len() as u32;
        (raw << shift) >> shift
    } else {
        raw
    }
}

#[cfg(test)]
#[path = "bus_tests.rs"]
mod tests;
