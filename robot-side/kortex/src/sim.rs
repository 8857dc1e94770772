//! [`SimGen3`]: a simulated Kinova Gen3's Kortex server, sans I/O: frames and `now` in, answers out. It issues
//! sessions (one per transport, with a user and password), enforces the servoing mode, echoes message ids, answers
//! `Refresh` from a [`SimArm`]'s dynamics, answers bad requests with error frames, and faults when the low-level
//! stream stops, as a real arm does. The socket servers around it are in [`crate::server`].
//!
//! Taken from the sources, not observed on an arm: which error code and sub-code a refusal carries (from
//! `Errors.proto`'s names), and the watchdog's time (an arm in low-level servoing is documented to need the 1 kHz
//! stream; the exact timeout is ours, [`SimConfig::watchdog`]).

use std::collections::BTreeMap;
use std::time::Duration;

use dexmouse_arm::{ArmCommand, ArmDriver, SimArm};
use prost::Message;

use crate::frame::{ErrorPayload, Frame, Header, error, frame_type, function};
use crate::messages::{
    ActuatorFeedback, BaseFeedback, Command, CreateSessionInfo, Feedback, ServoingModeInformation, arm_state,
    from_kortex_deg, servoing_mode, to_kortex_deg, unwrap_near,
};

/// Which transport a frame came over: sessions belong to one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Transport {
    /// TCP 10000.
    Tcp,
    /// UDP 10001.
    Udp,
}

/// The simulated arm's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The user allowed in.
    pub username: String,
    /// Their password.
    pub password: String,
    /// In low-level servoing, no `Refresh` for this long faults the arm.
    pub watchdog: Duration,
}

impl Default for SimConfig {
    /// The Gen3's factory user (`admin`/`admin`); a 500 ms watchdog (a real arm's is not documented in the
    /// sources; this one tolerates a busy test machine descheduling the client for a hundred milliseconds).
    fn default() -> Self {
        Self { username: "admin".into(), password: "admin".into(), watchdog: Duration::from_millis(500) }
    }
}

/// The fault bank A bit the simulator raises when the cyclic stream stops (its own choice of bit).
pub const FAULT_STREAM_STOPPED: u32 = 1 << 0;

/// The simulator's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimCounters {
    /// Requests answered.
    pub requests: u64,
    /// Of those, answered with an error frame.
    pub errors: u64,
    /// Refresh calls that moved the arm.
    pub refreshes: u64,
    /// Times the watchdog faulted the arm.
    pub watchdog_faults: u64,
    /// Sessions created.
    pub sessions: u64,
}

/// The simulated Gen3.
pub struct SimGen3 {
    config: SimConfig,
    arm: SimArm,
    joints: usize,
    sessions: BTreeMap<u16, Transport>,
    next_session: u16,
    mode: i32,
    fault_bank_a: u32,
    last_refresh: Duration,
    counters: SimCounters,
}

type Answer = Result<Vec<u8>, (u8, u16, String)>;

impl SimGen3 {
    /// An arm of `arm`'s joints, at rest, in single-level servoing, no session open.
    pub fn new(arm: SimArm, config: SimConfig) -> Self {
        let joints = arm.joint_count();
        Self {
            config,
            arm,
            joints,
            sessions: BTreeMap::new(),
            next_session: 1,
            mode: servoing_mode::SINGLE_LEVEL,
            fault_bank_a: 0,
            last_refresh: Duration::ZERO,
            counters: SimCounters::default(),
        }
    }

    /// The arm's state as `BaseFeedback.active_state` says it.
    pub fn arm_state(&self) -> i32 {
        if self.fault_bank_a != 0 {
            arm_state::IN_FAULT
        } else if self.mode == servoing_mode::LOW_LEVEL {
            arm_state::SERVOING_LOW_LEVEL
        } else {
            arm_state::SERVOING_READY
        }
    }

    /// The counters.
    pub fn counters(&self) -> SimCounters {
        self.counters
    }

    /// The arm's joint positions now, rad.
    pub fn positions_rad(&mut self, now: Duration) -> Vec<f64> {
        self.arm.read(now).map(|r| r.positions_rad).unwrap_or_default()
    }

    /// Time passes: in low-level servoing a stream that stopped faults the arm, which then holds where it is.
    pub fn tick(&mut self, now: Duration) {
        if self.mode == servoing_mode::LOW_LEVEL
            && self.fault_bank_a == 0
            && now.saturating_sub(self.last_refresh) > self.config.watchdog
        {
            self.fault_bank_a |= FAULT_STREAM_STOPPED;
            self.mode = servoing_mode::SINGLE_LEVEL;
            self.counters.watchdog_faults += 1;
            self.hold(now);
        }
    }

    fn hold(&mut self, now: Duration) {
        let q = self.positions_rad(now);
        let hold = ArmCommand { velocities_rad_s: vec![0.0; q.len()], positions_rad: q };
        let _ = self.arm.command(now, &hold);
    }

    /// The answer to `request`, which came over `transport` at `now`; `None` for a frame that is no request (a
    /// real server answers nothing to those either).
    pub fn handle(&mut self, now: Duration, transport: Transport, request: &Frame) -> Option<Frame> {
        let h = request.header;
        if h.frame_type != frame_type::REQUEST {
            return None;
        }
        self.tick(now);
        self.counters.requests += 1;
        let mut answer_header = h.response(error::NONE, 0);
        let answer = if h.function == function::CREATE_SESSION {
            self.create_session(transport, request).map(|session| {
                answer_header.session_id = session;
                Vec::new()
            })
        } else if self.sessions.get(&h.session_id) != Some(&transport) {
            Err((error::PROTOCOL_CLIENT, error::INVALID_SESSION, format!("no session {} here", h.session_id)))
        } else {
            self.call(now, h, request)
        };
        Some(match answer {
            Ok(payload) => Frame { header: answer_header, payload },
            Err((code, sub, text)) => {
                self.counters.errors += 1;
                let payload = ErrorPayload {
                    error_code: u32::from(code),
                    error_sub_code: u32::from(sub),
                    error_sub_string: text,
                };
                Frame::new(h.response(code, sub), &payload)
            }
        })
    }

    fn create_session(&mut self, transport: Transport, request: &Frame) -> Result<u16, (u8, u16, String)> {
        let info: CreateSessionInfo = decode(request)?;
        if info.username != self.config.username {
            return Err((error::DEVICE, error::USER_NOT_FOUND, format!("no user {:?}", info.username)));
        }
        if info.password != self.config.password {
            return Err((error::DEVICE, error::INVALID_PASSWORD, "wrong password".into()));
        }
        let id = self.next_session;
        self.next_session = self.next_session.wrapping_add(1).max(1);
        self.sessions.insert(id, transport);
        self.counters.sessions += 1;
        Ok(id)
    }

    fn call(&mut self, now: Duration, h: Header, request: &Frame) -> Answer {
        match h.function {
            function::CLOSE_SESSION => {
                self.sessions.remove(&h.session_id);
                Ok(Vec::new())
            }
            function::KEEP_ALIVE => Ok(Vec::new()),
            function::CLEAR_FAULTS => {
                self.fault_bank_a = 0;
                Ok(Vec::new())
            }
            function::SET_SERVOING_MODE => {
                let m: ServoingModeInformation = decode(request)?;
                if self.fault_bank_a != 0 {
                    return Err((error::DEVICE, error::ROBOT_IN_FAULT, "clear the faults first".into()));
                }
                if m.servoing_mode != servoing_mode::LOW_LEVEL && m.servoing_mode != servoing_mode::SINGLE_LEVEL {
                    return Err((error::DEVICE, error::WRONG_SERVOING_MODE, format!("mode {}", m.servoing_mode)));
                }
                if m.servoing_mode == servoing_mode::LOW_LEVEL && self.mode != servoing_mode::LOW_LEVEL {
                    // The stream's watchdog starts now; the arm holds where it is until the first command.
                    self.last_refresh = now;
                    self.hold(now);
                }
                self.mode = m.servoing_mode;
                Ok(Vec::new())
            }
            function::REFRESH => {
                let command: Command = decode(request)?;
                if self.mode != servoing_mode::LOW_LEVEL {
                    let why = if self.fault_bank_a != 0 { error::ROBOT_IN_FAULT } else { error::WRONG_SERVOING_MODE };
                    return Err((error::DEVICE, why, "Refresh needs low-level servoing".into()));
                }
                if command.actuators.len() != self.joints {
                    let got = command.actuators.len();
                    return Err((error::DEVICE, 57, format!("{got} actuator commands for {} actuators", self.joints)));
                }
                let now_q = self.positions_rad(now);
                let positions_rad: Vec<f64> = command
                    .actuators
                    .iter()
                    .zip(&now_q)
                    .map(|(a, q)| unwrap_near(from_kortex_deg(a.position), *q))
                    .collect();
                let velocities_rad_s = command.actuators.iter().map(|a| f64::from(a.velocity).to_radians()).collect();
                let _ = self.arm.command(now, &ArmCommand { positions_rad, velocities_rad_s });
                self.last_refresh = now;
                self.counters.refreshes += 1;
                Ok(self.feedback(now, command.frame_id).encode_to_vec())
            }
            function::REFRESH_FEEDBACK => Ok(self.feedback(now, 0).encode_to_vec()),
            other => Err((error::PROTOCOL_CLIENT, error::UNSUPPORTED_METHOD, format!("function {other:#x}"))),
        }
    }

    fn feedback(&mut self, now: Duration, frame_id: u32) -> Feedback {
        let r = self.arm.read(now).unwrap_or_default();
        Feedback {
            frame_id,
            base: Some(BaseFeedback {
                active_state: self.arm_state(),
                fault_bank_a: self.fault_bank_a,
                fault_bank_b: 0,
            }),
            actuators: r
                .positions_rad
                .iter()
                .zip(&r.velocities_rad_s)
                .map(|(q, v)| ActuatorFeedback {
                    command_id: frame_id,
                    status_flags: 0,
                    position: to_kortex_deg(*q),
                    velocity: v.to_degrees() as f32,
                    torque: 0.0,
                    fault_bank_a: 0,
                    fault_bank_b: 0,
                })
                .collect(),
        }
    }
}

fn decode<M: Message + Default>(request: &Frame) -> Result<M, (u8, u16, String)> {
    request.message().map_err(|e| (error::PROTOCOL_CLIENT, error::PAYLOAD_DECODING_ERR, e.to_string()))
}

#[cfg(test)]
#[path = "sim_tests.rs"]
mod tests;
