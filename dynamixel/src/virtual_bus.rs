//! A bus of virtual servos that answers Protocol 2.0 exactly as a chain of real servos would.
//!
//! [`VirtualBus`] is sans-io: bytes from the host go in with the time they arrived, replies come out with the
//! time each would start on a real bus (after the servo's Return Delay Time, and after the previous servo's reply
//! for group reads). [`serve`] runs one on a pseudo-terminal, pacing the replies.

use std::time::Duration;

use crate::decode::Decoder;
use crate::packet::{self, BROADCAST_ID, inst};
use crate::virtual_servo::{VirtualServo, status_error};

/// A reply the bus sends, and when a host on a real bus would have received it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    /// From the moment the host handed over the bytes to the last byte of this reply: the instruction's wire
    /// time, the servos' Return Delay Times, and the replies' wire time (and that of earlier instructions in the
    /// same batch).
    pub after: Duration,
    /// The status packet's bytes.
    pub bytes: Vec<u8>,
}

/// What the bus has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Instruction packets decoded.
    pub instructions: u64,
    /// Packets rejected (CRC, length).
    pub bad_packets: u64,
    /// Status packets sent.
    pub replies: u64,
}

/// Virtual servos sharing one bus at one baud rate.
pub struct VirtualBus {
    servos: Vec<VirtualServo>,
    baud_bps: u32,
    decoder: Decoder<4096>,
    counters: BusCounters,
}

impl VirtualBus {
    /// A bus at `baud_bps` with `servos` (each answers only if its own Baud Rate matches the bus's).
    pub fn new(servos: Vec<VirtualServo>, baud_bps: u32) -> Self {
        Self { servos, baud_bps, decoder: Decoder::new(), counters: BusCounters::default() }
    }

    /// The servos.
    pub fn servos(&self) -> &[VirtualServo] {
        &self.servos
    }

    /// The servos, to set loads or inject faults.
    pub fn servos_mut(&mut self) -> &mut [VirtualServo] {
        &mut self.servos
    }

    /// The servo with `id` that hears the bus.
    pub fn servo_mut(&mut self, id: u8) -> Option<&mut VirtualServo> {
        let baud = self.baud_bps;
        self.servos.iter_mut().find(|s| s.id() == id && s.baud_bps() == baud)
    }

    /// What the bus has seen.
    pub fn counters(&self) -> BusCounters {
        self.counters
    }

    /// The bus's baud rate.
    pub fn baud_bps(&self) -> u32 {
        self.baud_bps
    }

    /// How long `bytes` take on the wire at this baud rate (8N1: 10 bit times a byte).
    pub fn wire_time(&self, bytes: usize) -> Duration {
        Duration::from_nanos(bytes as u64 * 10_000_000_000 / u64::from(self.baud_bps.max(1)))
    }

    /// Advances every servo's physics to `now`.
    pub fn advance(&mut self, now: Duration) {
        for s in &mut self.servos {
            s.advance(now);
        }
    }

    /// Takes bytes the host sent, handed over at `now`; appends the replies to `replies`. Returns how long the
    /// batch occupies a real bus from `now` (instructions and replies on the wire, return delays).
    pub fn receive(&mut self, now: Duration, mut bytes: &[u8], replies: &mut Vec<Reply>) -> Duration {
        self.advance(now);
        let mut at = Duration::ZERO;
        while !bytes.is_empty() {
            let n = self.decoder.push(bytes);
            bytes = &bytes[n..];
            loop {
                let (id, instruction, params) = match self.decoder.poll() {
                    None => break,
                    Some(Err(_)) => {
                        self.counters.bad_packets += 1;
                        continue;
                    }
                    Some(Ok(p)) => (p.id, p.instruction, p.params.to_vec()),
                };
                if instruction == inst::STATUS {
                    continue; // another servo's reply echoed on a half-duplex line
                }
                self.counters.instructions += 1;
                let mut out = Vec::new();
                self.execute(now, id, instruction, &params, &mut out);
                // The instruction on the wire (header, id, length, instruction, CRC: 10 bytes, and its
                // parameters), then the replies, each after its servo's delay.
                at += self.wire_time(10 + params.len());
                for (delay, bytes) in out {
                    at += delay + self.wire_time(bytes.len());
                    replies.push(Reply { after: at, bytes });
                    self.counters.replies += 1;
                }
            }
        }
        at
    }

    fn hearing(&self) -> impl Iterator<Item = usize> + '_ {
        let baud = self.baud_bps;
        self.servos.iter().enumerate().filter(move |(_, s)| s.baud_bps() == baud).map(|(i, _)| i)
    }

    fn index(&self, id: u8) -> Option<usize> {
        self.hearing().find(|&i| self.servos[i].id() == id)
    }

    /// Runs one instruction; pushes (delay before, status bytes) for each reply.
    fn execute(&mut self, now: Duration, id: u8, instruction: u8, params: &[u8], out: &mut Vec<(Duration, Vec<u8>)>) {
        let targets: Vec<usize> =
            if id == BROADCAST_ID { self.hearing().collect() } else { self.index(id).into_iter().collect() };
        for &i in &targets {
            self.servos[i].on_instruction(now);
        }
        let u16_at = |p: &[u8], at: usize| p.get(at..at + 2).map(|b| u16::from_le_bytes([b[0], b[1]]));
        match instruction {
            inst::PING => {
                for &i in &targets {
                    let (model, fw) = self.servos[i].ping();
                    let m = model.to_le_bytes();
                    self.reply(i, 0, &[m[0], m[1], fw], ReplyKind::Ping, out);
                }
            }
            inst::READ if id != BROADCAST_ID => {
                let Some(&i) = targets.first() else { return };
                match (u16_at(params, 0), u16_at(params, 2)) {
                    (Some(addr), Some(len)) if params.len() == 4 => match self.servos[i].read(addr, len) {
                        Ok(data) => self.reply(i, 0, &data, ReplyKind::Read, out),
                        Err(e) => self.reply(i, e, &[], ReplyKind::Read, out),
                    },
                    _ => self.reply(i, status_error::DATA_LENGTH, &[], ReplyKind::Read, out),
                }
            }
            inst::WRITE | inst::REG_WRITE => {
                let Some(addr) = u16_at(params, 0).filter(|_| params.len() > 2) else {
                    if let Some(&i) = targets.first().filter(|_| id != BROADCAST_ID) {
                        self.reply(i, status_error::DATA_LENGTH, &[], ReplyKind::Write, out);
                    }
                    return;
                };
                for &i in &targets {
                    let r = if instruction == inst::WRITE {
                        self.servos[i].write(now, addr, &params[2..])
                    } else {
                        self.servos[i].reg_write(now, addr, &params[2..])
                    };
                    if id != BROADCAST_ID {
                        self.reply(i, r.err().unwrap_or(0), &[], ReplyKind::Write, out);
                    }
                }
            }
            inst::ACTION | inst::REBOOT | inst::FACTORY_RESET | inst::CLEAR => {
                for &i in &targets {
                    let r = match instruction {
                        inst::ACTION => self.servos[i].action(now),
                        inst::REBOOT => {
                            self.servos[i].reboot();
                            Ok(())
                        }
                        inst::FACTORY_RESET => self.servos[i].factory_reset(params.first().copied().unwrap_or(0xFF)),
                        _ => Ok(()),
                    };
                    if id != BROADCAST_ID {
                        self.reply(i, r.err().unwrap_or(0), &[], ReplyKind::Write, out);
                    }
                }
            }
            inst::SYNC_READ | inst::FAST_SYNC_READ | inst::BULK_READ | inst::FAST_BULK_READ if id == BROADCAST_ID => {
                // A Sync Read is a Bulk Read of the same range from every listed servo.
                let reads: Vec<(u8, u16, u16)> = if matches!(instruction, inst::SYNC_READ | inst::FAST_SYNC_READ) {
                    let (Some(addr), Some(len)) = (u16_at(params, 0), u16_at(params, 2)) else { return };
                    params[4..].iter().map(|&sid| (sid, addr, len)).collect()
                } else {
                    params
                        .chunks_exact(5)
                        .map(|it| (it[0], u16::from_le_bytes([it[1], it[2]]), u16::from_le_bytes([it[3], it[4]])))
                        .collect()
                };
                let fast = matches!(instruction, inst::FAST_SYNC_READ | inst::FAST_BULK_READ);
                let mut blocks = Vec::new();
                for (sid, addr, len) in reads {
                    let Some(i) = self.index(sid) else { continue };
                    let (err, data) = match self.servos[i].read(addr, len) {
                        Ok(d) => (0, d),
                        Err(e) => (e, vec![0; usize::from(len)]),
                    };
                    if fast {
                        blocks.push((i, err, data));
                    } else {
                        self.reply(i, err, &data, ReplyKind::Read, out);
                    }
                }
                self.fast_reply(blocks, out);
            }
            inst::SYNC_WRITE if id == BROADCAST_ID => {
                let (Some(addr), Some(len)) = (u16_at(params, 0), u16_at(params, 2)) else { return };
                let len = usize::from(len);
                for item in params[4..].chunks_exact(len + 1) {
                    if let Some(i) = self.index(item[0]) {
                        let _ = self.servos[i].write(now, addr, &item[1..]);
                    }
                }
            }
            inst::BULK_WRITE if id == BROADCAST_ID => {
                let mut rest = params;
                while rest.len() >= 5 {
                    let (sid, addr, len) = (
                        rest[0],
                        u16::from_le_bytes([rest[1], rest[2]]),
                        usize::from(u16::from_le_bytes([rest[3], rest[4]])),
                    );
                    let Some(data) = rest.get(5..5 + len) else { break };
                    if let Some(i) = self.index(sid) {
                        let _ = self.servos[i].write(now, addr, data);
                    }
                    rest = &rest[5 + len..];
                }
            }
            _ => {
                if let Some(&i) = targets.first().filter(|_| id != BROADCAST_ID) {
                    self.reply(i, status_error::INSTRUCTION, &[], ReplyKind::Write, out);
                }
            }
        }
    }

    /// Queues a status from servo `i`, honouring its Status Return Level and Return Delay Time.
    fn reply(&self, i: usize, error: u8, params: &[u8], kind: ReplyKind, out: &mut Vec<(Duration, Vec<u8>)>) {
        let s = &self.servos[i];
        let level = s.status_return_level();
        let allowed = match kind {
            ReplyKind::Ping => true,
            ReplyKind::Read => level >= 1,
            ReplyKind::Write => level >= 2,
        };
        if !allowed {
            return;
        }
        let error = if s.hardware_error() != 0 { error | status_error::ALERT } else { error };
        let mut buf = vec![0u8; params.len() * 4 / 3 + 16];
        if let Ok(n) = packet::status(&mut buf, s.id(), error, params) {
            buf.truncate(n);
            out.push((Duration::from_micros(u64::from(s.return_delay_us())), buf));
        }
    }

    /// The combined reply of a fast group read: one packet, delayed by the first servo's Return Delay Time.
    fn fast_reply(&self, blocks: Vec<(usize, u8, Vec<u8>)>, out: &mut Vec<(Duration, Vec<u8>)>) {
        let Some(&(first, _, _)) = blocks.first() else { return };
        let alert = |i: usize, e: u8| if self.servos[i].hardware_error() != 0 { e | status_error::ALERT } else { e };
        let size: usize = blocks.iter().map(|(_, _, d)| d.len() + 4).sum::<usize>() + 16;
        let mut buf = vec![0u8; size];
        let items: Vec<(u8, u8, &[u8])> =
            blocks.iter().map(|(i, e, d)| (alert(*i, *e), self.servos[*i].id(), d.as_slice())).collect();
        if let Ok(n) = packet::fast_status(&mut buf, items.iter().copied()) {
            buf.truncate(n);
            out.push((Duration::from_micros(u64::from(self.servos[first].return_delay_us())), buf));
        }
    }
}

#[derive(Clone, Copy)]
enum ReplyKind {
    Ping,
    Read,
    Write,
}

/// Serves `bus` on `port` (the master side of a pseudo-terminal) until `stop`: decodes what the host writes,
/// executes it, and writes each reply when it is due. When `paced`, replies come when they would on a real bus
/// at the bus's baud rate (instruction and reply wire time, Return Delay Time, one exchange at a time); else at
/// once.
pub fn serve<P: std::io::Read + std::io::Write + ?Sized>(
    bus: &mut VirtualBus,
    port: &mut P,
    paced: bool,
    stop: &dexmouse_rt::Shutdown,
) {
    let start = std::time::Instant::now();
    let mut buf = [0u8; 4096];
    let mut replies = Vec::new();
    // On a real bus the next instruction cannot start before the previous exchange has left the wire.
    let mut busy_until = start;
    while !stop.is_triggered() {
        match port.read(&mut buf) {
            Ok(n) if n > 0 => {
                let received =
                    if paced { busy_until.max(std::time::Instant::now()) } else { std::time::Instant::now() };
                let occupied = bus.receive(received - start, &buf[..n], &mut replies);
                busy_until = received + occupied;
                for r in replies.drain(..) {
                    if paced {
                        let due = received + r.after;
                        let now = std::time::Instant::now();
                        if due > now {
                            std::thread::sleep(due - now);
                        }
                    }
                    let _ = port.write_all(&r.bytes);
                }
                let _ = port.flush();
            }
            _ => bus.advance(start.elapsed()),
        }
    }
}

/// A [`crate::bus::Port`] wired straight to a virtual bus, in memory: what the host writes is executed at once
/// (at the time given by the port's clock) and the replies wait to be read. For tests and in-process simulators.
pub struct MemoryPort {
    bus: VirtualBus,
    start: std::time::Instant,
    pending: std::collections::VecDeque<u8>,
    replies: Vec<Reply>,
}

impl MemoryPort {
    /// A port on `bus`, whose clock starts now.
    pub fn new(bus: VirtualBus) -> Self {
        Self { bus, start: std::time::Instant::now(), pending: Default::default(), replies: Vec::new() }
    }

    /// The bus behind the port.
    pub fn bus_mut(&mut self) -> &mut VirtualBus {
        &mut self.bus
    }

    /// The bus behind the port.
    pub fn bus(&self) -> &VirtualBus {
        &self.bus
    }
}

impl std::io::Read for MemoryPort {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.pending.is_empty() {
            return Err(std::io::ErrorKind::TimedOut.into());
        }
        let n = buf.len().min(self.pending.len());
        for (b, v) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *b = v;
        }
        Ok(n)
    }
}

impl std::io::Write for MemoryPort {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let now = self.start.elapsed();
        let _ = self.bus.receive(now, buf, &mut self.replies);
        for r in self.replies.drain(..) {
            self.pending.extend(r.bytes);
        }
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl crate::bus::Port for MemoryPort {
    fn set_read_timeout(&mut self, _timeout: Duration) -> std::io::Result<()> {
        Ok(())
    }
    fn clear_input(&mut self) -> std::io::Result<()> {
        self.pending.clear();
        Ok(())
    }
}
