//! [`KortexArm`]: a Kinova Gen3 in low-level servoing behind [`ArmDriver`].
//!
//! Set-up, over TCP 10000: `CreateSession` (user, password, inactivity timeouts), `ClearFaults`; over UDP 10001:
//! `CreateSession`, then `RefreshFeedback` for where the arm is. The first [`ArmDriver::command`] enters
//! `SetServoingMode(LOW_LEVEL_SERVOING)` (an arm in low-level servoing faults when the stream does not follow, so
//! not before the loop runs); then each is one `BaseCyclic.Refresh` per control cycle (positions in degrees wrapped to 0..360,
//! velocities in degrees per second, `frame_id` = `command_id` wrapping at 65535), and waits for its `Feedback`,
//! which the next [`ArmDriver::read`] returns. A thread sends `KeepAlive` on the TCP session. On drop: back to
//! single-level servoing, both sessions closed.
//!
//! What goes wrong is reported, not hidden: a feedback that does not come within [`KortexConfig::feedback_timeout`]
//! is *missed* (after [`MISSED_FOR_FAULT`] in a row the reading says so), one that comes later is *late* and
//! dropped, an error frame and an arm whose `active_state` is not low-level servoing make the reading's `fault`.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_arm::{ArmCommand, ArmDriver, ArmError, ArmReading};
use dexmouse_rt::Shutdown;
use prost::Message;

use crate::frame::{Frame, FrameError, Header, function, parse_tcp};
use crate::messages::{
    ActuatorCommand, Command, CreateSessionInfo, Empty, Feedback, ServoingModeInformation, arm_state, from_kortex_deg,
    servoing_mode, to_kortex_deg, unwrap_near,
};

/// This many missed feedbacks in a row make the reading a fault.
pub const MISSED_FOR_FAULT: u32 = 20;

/// Where the arm is and how to log in.
#[derive(Debug, Clone, PartialEq)]
pub struct KortexConfig {
    /// The arm's address (its factory default is 192.168.1.10).
    pub host: String,
    /// The session and configuration port.
    pub tcp_port: u16,
    /// The cyclic port.
    pub udp_port: u16,
    /// The user.
    pub username: String,
    /// Their password.
    pub password: String,
    /// Session inactivity timeout, ms.
    pub session_timeout_ms: u32,
    /// Connection inactivity timeout (the arm stops this session's motions after it), ms.
    pub connection_timeout_ms: u32,
    /// How long a `Refresh` waits for its `Feedback`.
    pub feedback_timeout: Duration,
    /// How long a TCP call waits for its answer.
    pub call_timeout: Duration,
}

impl KortexConfig {
    /// The arm at `spec`: `HOST`, or `HOST:TCP_PORT:UDP_PORT`; Kinova's factory user; ros2_kortex's timeouts
    /// (60 s session, 2 s connection); 3 ms for a feedback, 2 s for a call.
    pub fn parse(spec: &str) -> Result<Self, String> {
        let parts: Vec<&str> = spec.split(':').collect();
        let port = |s: &str, what: &str| s.parse::<u16>().map_err(|e| format!("{what} port {s:?} in {spec:?}: {e}"));
        let (host, tcp_port, udp_port) = match parts.as_slice() {
            [host] => (*host, 10_000, 10_001),
            [host, tcp, udp] => (*host, port(tcp, "the TCP")?, port(udp, "the UDP")?),
            _ => return Err(format!("{spec:?} is neither HOST nor HOST:TCP_PORT:UDP_PORT")),
        };
        if host.is_empty() {
            return Err(format!("no host in {spec:?}"));
        }
        Ok(Self {
            host: host.into(),
            tcp_port,
            udp_port,
            username: "admin".into(),
            password: "admin".into(),
            session_timeout_ms: 60_000,
            connection_timeout_ms: 2_000,
            feedback_timeout: Duration::from_millis(3),
            call_timeout: Duration::from_secs(2),
        })
    }
}

/// Why the set-up or a call failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KortexError {
    /// A socket failed.
    #[error("{0}")]
    Io(String),
    /// No answer in time.
    #[error("no answer to {function:#x} within {timeout:?}")]
    Timeout {
        /// The call.
        function: u32,
        /// Waited.
        timeout: Duration,
    },
    /// The answer was no frame.
    #[error("{0}")]
    Frame(#[from] FrameError),
    /// The arm answered with an error frame.
    #[error("the arm refused {function:#x}: error {code}, sub-error {sub_code} {text:?}")]
    Refused {
        /// The call.
        function: u32,
        /// `ErrorCodes`.
        code: u8,
        /// `SubErrorCodes`.
        sub_code: u16,
        /// The arm's text.
        text: String,
    },
}

fn io(e: std::io::Error) -> KortexError {
    KortexError::Io(e.to_string())
}

/// The TCP session: one call at a time.
struct TcpSession {
    stream: TcpStream,
    session: u16,
    message: u16,
    buf: Vec<u8>,
    timeout: Duration,
}

impl TcpSession {
    fn call(&mut self, function: u32, request: &impl Message) -> Result<Frame, KortexError> {
        self.message = self.message.wrapping_add(1).max(1);
        let frame = Frame::new(Header::request(function, self.session, self.message), request);
        self.stream.write_all(&frame.to_tcp()).map_err(io)?;
        let deadline = Instant::now() + self.timeout;
        let mut chunk = [0u8; 4096];
        loop {
            while let Some((answer, used)) = parse_tcp(&self.buf)? {
                self.buf.drain(..used);
                if answer.header.message_id == self.message && answer.header.function == function {
                    return checked(answer, function);
                }
            }
            if Instant::now() >= deadline {
                return Err(KortexError::Timeout { function, timeout: self.timeout });
            }
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(KortexError::Io("the arm closed the connection".into())),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(io(e)),
            }
        }
    }
}

fn checked(answer: Frame, function: u32) -> Result<Frame, KortexError> {
    match answer.error() {
        Some((code, sub_code, text)) => Err(KortexError::Refused { function, code, sub_code, text }),
        None => Ok(answer),
    }
}

/// What the cyclic link counts (shared with whoever reports it).
#[derive(Debug, Default)]
pub struct KortexCounters {
    /// `Refresh` calls sent.
    pub refreshes: AtomicU64,
    /// Feedbacks that did not come in time.
    pub missed: AtomicU64,
    /// Feedbacks that came after their time (dropped).
    pub late: AtomicU64,
    /// Error frames answered.
    pub error_frames: AtomicU64,
    /// Keep-alives that failed.
    pub keep_alive_failures: AtomicU64,
}

/// A Gen3 in low-level servoing.
pub struct KortexArm {
    joints: usize,
    tcp: Arc<Mutex<TcpSession>>,
    udp: UdpSocket,
    udp_session: u16,
    frame_id: u16,
    buf: Vec<u8>,
    feedback_timeout: Duration,
    /// The newest reading (positions unwrapped near the one before).
    reading: ArmReading,
    missed_in_a_row: u32,
    /// Why the last cycle was not a good one (an error frame, the arm's state), if it was not.
    fault: Option<String>,
    counters: Arc<KortexCounters>,
    keep_alive: Option<(Shutdown, std::thread::JoinHandle<()>)>,
    /// Low-level servoing was entered (at the first command: the arm faults if the stream does not follow).
    servoing: bool,
}

fn resolve(host: &str, port: u16) -> Result<SocketAddr, KortexError> {
    (host, port).to_socket_addrs().map_err(io)?.next().ok_or_else(|| KortexError::Io(format!("{host}: no address")))
}

impl KortexArm {
    /// Connects to the arm of `joints` actuators and puts it in low-level servoing (see the module's
    /// documentation).
    pub fn connect(config: &KortexConfig, joints: usize) -> Result<Self, KortexError> {
        let tcp_addr = resolve(&config.host, config.tcp_port)?;
        let stream = TcpStream::connect_timeout(&tcp_addr, config.call_timeout).map_err(io)?;
        stream.set_nodelay(true).map_err(io)?;
        stream.set_read_timeout(Some(Duration::from_millis(5))).map_err(io)?;
        let mut tcp = TcpSession { stream, session: 0, message: 0, buf: Vec::new(), timeout: config.call_timeout };
        let login = CreateSessionInfo {
            username: config.username.clone(),
            session_inactivity_timeout: config.session_timeout_ms,
            password: config.password.clone(),
            connection_inactivity_timeout: config.connection_timeout_ms,
        };
        tcp.session = tcp.call(function::CREATE_SESSION, &login)?.header.session_id;
        tcp.call(function::CLEAR_FAULTS, &Empty {})?;

        let udp = UdpSocket::bind(if tcp_addr.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" }).map_err(io)?;
        udp.connect(resolve(&config.host, config.udp_port)?).map_err(io)?;
        let mut arm = Self {
            joints,
            tcp: Arc::new(Mutex::new(tcp)),
            udp,
            udp_session: 0,
            frame_id: 0,
            buf: vec![0u8; 65_536],
            feedback_timeout: config.feedback_timeout,
            reading: ArmReading::default(),
            missed_in_a_row: 0,
            fault: None,
            counters: Arc::default(),
            keep_alive: None,
            servoing: false,
        };
        let answer = arm.udp_call(function::CREATE_SESSION, &login, 0, config.call_timeout)?;
        arm.udp_session = answer.header.session_id;
        let first = arm.udp_call(function::REFRESH_FEEDBACK, &Empty {}, 0, config.call_timeout)?;
        let feedback: Feedback = first.message()?;
        if feedback.actuators.len() != joints {
            return Err(KortexError::Io(format!("the arm has {} actuators, not {joints}", feedback.actuators.len())));
        }
        arm.take(&feedback);
        arm.start_keep_alive();
        Ok(arm)
    }

    /// The cyclic link's counters.
    pub fn counters(&self) -> Arc<KortexCounters> {
        self.counters.clone()
    }

    fn start_keep_alive(&mut self) {
        let (stop, tcp, counters) = (Shutdown::new(), self.tcp.clone(), self.counters.clone());
        let thread_stop = stop.clone();
        let handle = std::thread::spawn(move || {
            while !thread_stop.sleep(Duration::from_millis(500)) {
                let result = tcp.lock().unwrap_or_else(|p| p.into_inner()).call(function::KEEP_ALIVE, &Empty {});
                if result.is_err() {
                    counters.keep_alive_failures.fetch_add(1, Ordering::Relaxed);
                }
            }
        });
        self.keep_alive = Some((stop, handle));
    }

    /// A call over UDP, waiting up to `timeout` for the answer with its message id.
    fn udp_call(
        &mut self,
        function: u32,
        request: &impl Message,
        message: u16,
        timeout: Duration,
    ) -> Result<Frame, KortexError> {
        let frame = Frame::new(Header::request(function, self.udp_session, message), request);
        self.udp.send(&frame.encode()).map_err(io)?;
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(KortexError::Timeout { function, timeout });
            }
            self.udp.set_read_timeout(Some(left.max(Duration::from_micros(100)))).map_err(io)?;
            match self.udp.recv(&mut self.buf) {
                Ok(n) => {
                    let answer = Frame::decode(&self.buf[..n])?;
                    if answer.header.function == function && answer.header.message_id == message {
                        return checked(answer, function);
                    }
                    // An answer to an earlier call that came after its time.
                    self.counters.late.fetch_add(1, Ordering::Relaxed);
                }
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(io(e)),
            }
        }
    }

    /// Takes a feedback as the reading: positions unwrapped near the last ones, the arm's state as a fault when it
    /// is not servoing.
    fn take(&mut self, feedback: &Feedback) {
        // In place: this runs every 1 kHz cycle.
        let r = &mut self.reading;
        let fresh = r.positions_rad.len() != feedback.actuators.len();
        r.positions_rad.resize(feedback.actuators.len(), 0.0);
        r.velocities_rad_s.resize(feedback.actuators.len(), 0.0);
        for ((q, v), a) in r.positions_rad.iter_mut().zip(&mut r.velocities_rad_s).zip(&feedback.actuators) {
            let measured = from_kortex_deg(a.position);
            *q = if fresh { measured } else { unwrap_near(measured, *q) };
            *v = f64::from(a.velocity).to_radians();
        }
        let base = feedback.base.unwrap_or_default();
        let faults = base.fault_bank_a != 0 || base.fault_bank_b != 0;
        self.fault = match base.active_state {
            arm_state::IN_FAULT => Some(format!(
                "the arm is in fault (fault banks {:#010x} {:#010x}); restart the robot agent to clear it",
                base.fault_bank_a, base.fault_bank_b
            )),
            _ if faults => {
                Some(format!("the arm reports faults {:#010x} {:#010x}", base.fault_bank_a, base.fault_bank_b))
            }
            arm_state::SERVOING_LOW_LEVEL => None,
            // Before the first command the arm is not servoing yet, as set up.
            _ if !self.servoing => None,
            state => Some(format!("the arm left low-level servoing (arm state {state})")),
        };
    }
}

impl ArmDriver for KortexArm {
    fn joint_count(&self) -> usize {
        self.joints
    }

    fn read(&mut self, _now: Duration) -> Result<ArmReading, ArmError> {
        let mut r = self.reading.clone();
        r.fault = if self.missed_in_a_row >= MISSED_FOR_FAULT {
            Some(format!("no feedback from the arm for {} cycles", self.missed_in_a_row))
        } else {
            self.fault.clone()
        };
        Ok(r)
    }

    fn command(&mut self, _now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        let n = self.joints;
        if command.positions_rad.len() != n || command.velocities_rad_s.len() != n {
            return Err(ArmError::JointCount { expected: n, got: command.positions_rad.len() });
        }
        if !self.servoing {
            let low = ServoingModeInformation { servoing_mode: servoing_mode::LOW_LEVEL };
            self.tcp
                .lock()
                .unwrap_or_else(|p| p.into_inner())
                .call(function::SET_SERVOING_MODE, &low)
                .map_err(|e| ArmError::Device(format!("entering low-level servoing: {e}")))?;
            self.servoing = true;
        }
        self.frame_id = self.frame_id.wrapping_add(1);
        let id = u32::from(self.frame_id);
        let refresh = Command {
            frame_id: id,
            actuators: command
                .positions_rad
                .iter()
                .zip(&command.velocities_rad_s)
                .map(|(q, v)| ActuatorCommand {
                    command_id: id,
                    flags: 1,
                    position: to_kortex_deg(*q),
                    velocity: v.to_degrees() as f32,
                    torque_joint: 0.0,
                    current_motor: 0.0,
                })
                .collect(),
        };
        self.counters.refreshes.fetch_add(1, Ordering::Relaxed);
        match self.udp_call(function::REFRESH, &refresh, self.frame_id, self.feedback_timeout) {
            Ok(answer) => {
                self.missed_in_a_row = 0;
                let feedback: Feedback =
                    answer.message().map_err(|e| ArmError::Device(format!("a feedback that does not decode: {e}")))?;
                self.take(&feedback);
                Ok(())
            }
            Err(KortexError::Timeout { .. }) => {
                self.missed_in_a_row += 1;
                self.counters.missed.fetch_add(1, Ordering::Relaxed);
                Ok(())
            }
            Err(KortexError::Refused { code, sub_code, text, .. }) => {
                self.counters.error_frames.fetch_add(1, Ordering::Relaxed);
                self.fault = Some(if sub_code == crate::frame::error::ROBOT_IN_FAULT {
                    format!(
                        "the arm is in fault: it refuses the cyclic command ({text:?}); restart the robot agent to clear it"
                    )
                } else {
                    format!("the arm refused the cyclic command: error {code}/{sub_code} {text:?}")
                });
                Ok(())
            }
            Err(e) => Err(ArmError::Device(e.to_string())),
        }
    }

    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        self.counter_pairs()
    }
}

impl KortexArm {
    fn counter_pairs(&self) -> Vec<(&'static str, u64)> {
        let c = &self.counters;
        [
            ("refreshes", &c.refreshes),
            ("feedback_missed", &c.missed),
            ("feedback_late", &c.late),
            ("error_frames", &c.error_frames),
            ("keep_alive_failures", &c.keep_alive_failures),
        ]
        .into_iter()
        .map(|(k, v)| (k, v.load(Ordering::Relaxed)))
        .collect()
    }
}

impl Drop for KortexArm {
    fn drop(&mut self) {
        if let Some((stop, handle)) = self.keep_alive.take() {
            stop.trigger();
            let _ = handle.join();
        }
        let quick = Duration::from_millis(200);
        let _ = self.udp_call(function::CLOSE_SESSION, &Empty {}, 0xFFFF, quick);
        let mut tcp = self.tcp.lock().unwrap_or_else(|p| p.into_inner());
        tcp.timeout = quick;
        let single = ServoingModeInformation { servoing_mode: servoing_mode::SINGLE_LEVEL };
        let _ = tcp.call(function::SET_SERVOING_MODE, &single);
        let _ = tcp.call(function::CLOSE_SESSION, &Empty {});
    }
}
