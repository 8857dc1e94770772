//! [`InspireHand`]: the RH56 behind [`HandDriver`], over a [`Link`] that carries one Modbus transaction at a time:
//! [`RtuLink`] on a serial port (RS-485 at 115200 8N1), [`TcpLink`] over Modbus TCP.
//!
//! At start the driver reads the hand's id, writes SPEED_SET and FORCE_SET from the configuration, and reads the
//! angles. Then a cycle is one write of ANGLE_SET ([`HandDriver::command`]) and, in [`HandDriver::read`], one read of
//! ANGLE_ACT and one of FORCE_ACT, and every [`ERROR_EVERY`]th read one of ERROR: an actuator with error bits is
//! reported as a joint fault with the bits in words (its reading is still the hand's). A transaction that fails
//! (no answer in time, a corrupt frame, an exception) fails the call with [`HandError::Io`]; the link drops stale
//! bytes before the next one. After a lost answer or a lost connection the hand may have restarted: SPEED_SET and
//! FORCE_SET are written again before the next command.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use dexmouse_hand::{HandDriver, HandError, HandReading, JointFault};

use crate::modbus::{FrameError, Request, Response, Side, parse_rtu, parse_tcp, rtu_frame, tcp_frame};
use crate::registers::{ACTUATORS, InspireConfig, byte_of, describe_error, reg};

/// The ERROR block is read every this many readings.
pub const ERROR_EVERY: u64 = 10;

/// Why a transaction failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LinkError {
    /// The port or socket failed.
    #[error("I/O: {0}")]
    Io(String),
    /// No (whole, matching) answer within the timeout.
    #[error("no answer within {0:?}")]
    Timeout(Duration),
    /// The answer was no Modbus frame.
    #[error("{0}")]
    Frame(FrameError),
    /// The hand refused the request.
    #[error("the hand refused function {function:#04x} with exception {code}")]
    Exception {
        /// The request's function.
        function: u8,
        /// The exception code.
        code: u8,
    },
    /// A well-formed answer to some other request.
    #[error("the answer does not match the request")]
    Mismatch,
}

/// One Modbus transaction at a time.
pub trait Link: Send {
    /// Sends `request` and returns the hand's answer (an exception is an error).
    fn transact(&mut self, request: &Request) -> Result<Response, LinkError>;
    /// Frames dropped so far as corrupt (CRC, framing) or stale.
    fn dropped(&self) -> u64;
}

fn checked(response: Response, request: &Request) -> Result<Response, LinkError> {
    match response {
        Response::Exception { function, code } if function == request.function() => {
            Err(LinkError::Exception { function, code })
        }
        r if r.answers(request) => Ok(r),
        _ => Err(LinkError::Mismatch),
    }
}

fn read_some(port: &mut impl Read, buf: &mut Vec<u8>) -> Result<(), LinkError> {
    let mut chunk = [0u8; 256];
    match port.read(&mut chunk) {
        Ok(0) => Err(LinkError::Io("the link closed".into())),
        Ok(n) => {
            buf.extend_from_slice(&chunk[..n]);
            Ok(())
        }
        Err(e) if matches!(e.kind(), std::io::ErrorKind::TimedOut | std::io::ErrorKind::WouldBlock) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => Ok(()),
        Err(e) => Err(LinkError::Io(e.to_string())),
    }
}

/// After a failed RTU transaction the line is read until it is quiet this long, so that a late answer is not
/// taken for the next request's (RTU answers carry no transaction number).
pub const RTU_QUIET: Duration = Duration::from_millis(5);

/// Modbus RTU on a serial port `P` (its read timeout short: it is polled until the answer's deadline).
pub struct RtuLink<P> {
    port: P,
    id: u8,
    timeout: Duration,
    buf: Vec<u8>,
    dropped: u64,
    /// The last transaction failed: a late answer may still be on its way.
    unsettled: bool,
}

impl<P: Read + Write + Send> RtuLink<P> {
    /// Talks to device `id` on `port`, waiting up to `timeout` for each answer.
    pub fn new(port: P, id: u8, timeout: Duration) -> Self {
        Self { port, id, timeout, buf: Vec::new(), dropped: 0, unsettled: false }
    }

    /// Reads and drops what arrives until nothing has for [`RTU_QUIET`] (for at most the answer timeout).
    fn settle(&mut self) -> Result<(), LinkError> {
        let (start, mut quiet_since) = (Instant::now(), Instant::now());
        while quiet_since.elapsed() < RTU_QUIET && start.elapsed() < self.timeout {
            let before = self.buf.len();
            read_some(&mut self.port, &mut self.buf)?;
            if self.buf.len() > before {
                quiet_since = Instant::now();
            }
        }
        if !self.buf.is_empty() {
            self.dropped += 1;
            self.buf.clear();
        }
        self.unsettled = false;
        Ok(())
    }

    fn exchange(&mut self, request: &Request) -> Result<Response, LinkError> {
        if self.unsettled {
            self.settle()?;
        }
        if !self.buf.is_empty() {
            // Bytes from an answer that came too late: not this request's.
            self.dropped += 1;
            self.buf.clear();
        }
        let mut pdu = Vec::new();
        request.encode_pdu(&mut pdu);
        self.port.write_all(&rtu_frame(self.id, &pdu)).map_err(|e| LinkError::Io(e.to_string()))?;
        let deadline = Instant::now() + self.timeout;
        loop {
            match parse_rtu(&self.buf, Side::Responses) {
                Ok(Some(frame)) => {
                    let (decoded, id) = (Response::decode_pdu(frame.pdu), frame.id);
                    self.buf.drain(..frame.len);
                    match decoded {
                        Ok(r) if id == self.id => return checked(r, request),
                        _ => self.dropped += 1,
                    }
                }
                Ok(None) => {}
                Err(_) => {
                    // Not a frame here: RTU resynchronises by dropping a byte.
                    self.buf.remove(0);
                    self.dropped += 1;
                    continue;
                }
            }
            if Instant::now() >= deadline {
                return Err(LinkError::Timeout(self.timeout));
            }
            read_some(&mut self.port, &mut self.buf)?;
        }
    }
}

impl<P: Read + Write + Send> Link for RtuLink<P> {
    fn transact(&mut self, request: &Request) -> Result<Response, LinkError> {
        let result = self.exchange(request);
        if result.is_err() {
            self.unsettled = true;
        }
        result
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// A lost Modbus TCP connection is tried again at most this often.
pub const RECONNECT_EVERY: Duration = Duration::from_millis(500);

/// Modbus TCP. A connection that fails (the hand restarted, a cable pulled) fails the transaction; the next
/// transaction after [`RECONNECT_EVERY`] connects again, so the hand comes back by itself.
pub struct TcpLink {
    addr: std::net::SocketAddr,
    stream: Option<TcpStream>,
    /// Not before this, the next attempt to connect.
    next_connect: Instant,
    unit: u8,
    timeout: Duration,
    transaction: u16,
    buf: Vec<u8>,
    dropped: u64,
    reconnects: u64,
}

fn open_tcp(addr: &std::net::SocketAddr, timeout: Duration) -> Result<TcpStream, LinkError> {
    let io = |e: std::io::Error| LinkError::Io(format!("{addr}: {e}"));
    let stream = TcpStream::connect_timeout(addr, timeout).map_err(io)?;
    stream.set_nodelay(true).map_err(io)?;
    stream.set_read_timeout(Some(Duration::from_millis(5))).map_err(io)?;
    Ok(stream)
}

impl TcpLink {
    /// Connects to `addr` (the RH56's default is 192.168.11.210:6000), unit `unit`, waiting up to `timeout` for
    /// the connection and for each answer. Fails if the first connection does.
    pub fn connect(addr: &str, unit: u8, timeout: Duration) -> Result<Self, LinkError> {
        use std::net::ToSocketAddrs;
        let sockaddr = addr
            .to_socket_addrs()
            .map_err(|e| LinkError::Io(format!("{addr}: {e}")))?
            .next()
            .ok_or_else(|| LinkError::Io(format!("{addr}: no address")))?;
        let stream = open_tcp(&sockaddr, timeout)?;
        Ok(Self {
            addr: sockaddr,
            stream: Some(stream),
            next_connect: Instant::now(),
            unit,
            timeout,
            transaction: 0,
            buf: Vec::new(),
            dropped: 0,
            reconnects: 0,
        })
    }

    /// Times the connection was made again after it failed.
    pub fn reconnects(&self) -> u64 {
        self.reconnects
    }

    fn exchange(&mut self, request: &Request) -> Result<Response, LinkError> {
        if self.stream.is_none() {
            let now = Instant::now();
            if now < self.next_connect {
                return Err(LinkError::Io(format!("{}: not connected; trying again shortly", self.addr)));
            }
            self.next_connect = now + RECONNECT_EVERY;
            self.stream = Some(open_tcp(&self.addr, self.timeout)?);
            self.reconnects += 1;
            self.buf.clear();
        }
        let Some(stream) = self.stream.as_mut() else { unreachable!("connected above") };
        self.transaction = self.transaction.wrapping_add(1);
        let mut pdu = Vec::new();
        request.encode_pdu(&mut pdu);
        stream.write_all(&tcp_frame(self.transaction, self.unit, &pdu)).map_err(|e| LinkError::Io(e.to_string()))?;
        let deadline = Instant::now() + self.timeout;
        loop {
            match parse_tcp(&self.buf) {
                Ok(Some(frame)) => {
                    let (decoded, transaction) = (Response::decode_pdu(frame.pdu), frame.transaction);
                    self.buf.drain(..frame.len);
                    match decoded {
                        Ok(r) if transaction == self.transaction => return checked(r, request),
                        // A late answer to an earlier request, or a malformed one.
                        _ => self.dropped += 1,
                    }
                    continue;
                }
                Ok(None) => {}
                Err(e) => {
                    // A stream out of step cannot be resynchronised: drop what is buffered, fail this request.
                    self.buf.clear();
                    self.dropped += 1;
                    return Err(LinkError::Frame(e));
                }
            }
            if Instant::now() >= deadline {
                return Err(LinkError::Timeout(self.timeout));
            }
            read_some(stream, &mut self.buf)?;
        }
    }
}

impl Link for TcpLink {
    fn transact(&mut self, request: &Request) -> Result<Response, LinkError> {
        let result = self.exchange(request);
        if let Err(LinkError::Io(_)) = &result {
            // The connection is gone (or never came back): connect again later.
            if self.stream.take().is_some() {
                self.next_connect = Instant::now() + RECONNECT_EVERY;
            }
        }
        result
    }

    fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// The RH56 behind [`HandDriver`].
pub struct InspireHand {
    link: Box<dyn Link>,
    config: InspireConfig,
    reads: u64,
    /// The last ERROR block, one byte per register slot.
    errors: [u8; ACTUATORS],
    /// A transaction failed: the hand may have restarted with its own speed and force limit, so they are written
    /// again before the next command or read.
    needs_setup: bool,
}

fn io(what: &str, e: LinkError) -> HandError {
    HandError::Io(format!("{what}: {e}"))
}

impl InspireHand {
    /// Sets up the hand on `link`: checks it answers, writes its speed and force limit.
    pub fn open(mut link: Box<dyn Link>, config: InspireConfig) -> Result<Self, HandError> {
        config.validate().map_err(|e| HandError::Config(e.to_string()))?;
        link.transact(&Request::ReadHolding { addr: reg::ID, count: 1 }).map_err(|e| io("reading the hand's id", e))?;
        let mut hand = Self { link, config, reads: 0, errors: [0; ACTUATORS], needs_setup: true };
        hand.set_up()?;
        Ok(hand)
    }

    /// Writes SPEED_SET and FORCE_SET from the configuration, if a failure since the last time asks for it.
    fn set_up(&mut self) -> Result<(), HandError> {
        if !self.needs_setup {
            return Ok(());
        }
        for (addr, value, what) in [
            (reg::SPEED_SET, self.config.speed, "setting the speed"),
            (reg::FORCE_SET, self.config.force_limit, "the force limit"),
        ] {
            self.transact(&Request::WriteMultiple { addr, values: vec![value; ACTUATORS] }, what)?;
        }
        self.needs_setup = false;
        Ok(())
    }

    fn transact(&mut self, request: &Request, what: &str) -> Result<Response, HandError> {
        self.link.transact(request).map_err(|e| {
            if matches!(e, LinkError::Io(_) | LinkError::Timeout(_)) {
                self.needs_setup = true;
            }
            io(what, e)
        })
    }

    /// Frames the link dropped as corrupt or stale.
    pub fn dropped(&self) -> u64 {
        self.link.dropped()
    }

    fn registers(&mut self, addr: u16, count: u16, what: &str) -> Result<Vec<u16>, HandError> {
        match self.transact(&Request::ReadHolding { addr, count }, what)? {
            Response::ReadHolding(v) => Ok(v),
            _ => Err(io(what, LinkError::Mismatch)),
        }
    }
}

impl HandDriver for InspireHand {
    fn joint_count(&self) -> usize {
        ACTUATORS
    }

    fn read(&mut self, _now: Duration) -> Result<HandReading, HandError> {
        self.set_up()?;
        let angles = self.registers(reg::ANGLE_ACT, ACTUATORS as u16, "reading the angles")?;
        let forces = self.registers(reg::FORCE_ACT, ACTUATORS as u16, "reading the forces")?;
        if self.reads.is_multiple_of(ERROR_EVERY) {
            let e = self.registers(reg::ERROR, (ACTUATORS / 2) as u16, "reading the error codes")?;
            self.errors = std::array::from_fn(|k| byte_of(&e, k));
        }
        self.reads += 1;
        let faults = self
            .config
            .actuators
            .iter()
            .enumerate()
            .filter(|(_, a)| self.errors[a.register] != 0)
            .map(|(joint, a)| JointFault {
                joint,
                id: None,
                reason: format!("actuator {}: {}", a.register, describe_error(self.errors[a.register])),
            })
            .collect();
        Ok(HandReading {
            positions_rad: self.config.angles_rad(&angles),
            currents_ma: vec![0.0; ACTUATORS],
            forces_n: self.config.forces_n(&forces),
            faults,
        })
    }

    /// A cycle (command, two reads) is three Modbus transactions, longer than a 100 Hz glove's period at 115200
    /// bit/s: only the newest waiting glove frame is commanded.
    fn coalesces_backlog(&self) -> bool {
        true
    }

    fn command(&mut self, _now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        if targets_rad.len() != ACTUATORS {
            return Err(HandError::WrongLength { expected: ACTUATORS, got: targets_rad.len() });
        }
        self.set_up()?;
        let values = self.config.angle_set(targets_rad).to_vec();
        self.transact(&Request::WriteMultiple { addr: reg::ANGLE_SET, values }, "commanding")?;
        Ok(())
    }
}
