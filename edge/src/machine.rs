//! The edge agent's decisions as a state machine: port events, received bytes, feedback and ticks go in with
//! `now`; frames to write to the glove, glove samples to publish and log-once notices come out through
//! [`EdgeOutputs`]. It reads no clock and does no I/O: the runner in `lib.rs` owns the port and the session.

use std::collections::VecDeque;
use std::time::Duration;

use dexmouse_net::telemetry::{LatencyHistogram, PeriodLatency};
use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::link::{DeviceInfo, ForceFeedback, GloveMessage, GloveState, HostMessage};
use dexmouse_protocol::net::{FeedbackCommand, LinkState};

use crate::link::{GloveReader, LinkError};
use crate::monitor::{self, GloveMonitor};

/// The timings the edge decides by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EdgeTimings {
    /// Release the glove's force when no feedback arrived for this long.
    pub feedback_timeout: Duration,
    /// Wait between attempts to open a missing port.
    pub reconnect_interval: Duration,
    /// Repeat the handshake when the glove has been silent this long.
    pub silence_timeout: Duration,
}

/// What became of a frame handed to [`EdgeOutputs::write`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Written {
    /// On its way to the glove.
    Yes,
    /// No port is open.
    NoPort,
    /// The port refused it (full, or gone).
    Failed,
}

/// Where the edge's results go. The runner writes to the port and publishes; tests collect.
pub trait EdgeOutputs {
    /// Writes one frame to the glove's port.
    fn write(&mut self, msg: &HostMessage) -> Written;
    /// Publishes a glove state frame received at `received_ns` (Unix ns) from glove `device_id` (0 before the
    /// handshake told it).
    fn publish(&mut self, state: GloveState, received_ns: u64, device_id: u32);
    /// Something to log.
    fn notice(&mut self, notice: Notice);
    /// Now, in Unix ns (for the latencies measured after a write).
    fn now_ns(&mut self) -> u64;
}

/// Something worth a line in the log. Failures are reported once, changes of state each time.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The port could not be opened (the first failure in a row).
    OpenFailed(String),
    /// The port is open; the handshake was sent.
    Opened,
    /// The glove answered the handshake (reported when the glove or its firmware changes).
    Glove(DeviceInfo),
    /// The glove said nothing for the silence timeout: the handshake is repeated (reported once).
    Silent,
    /// The port went away.
    PortLost(String),
    /// The first corrupt bytes (later ones are only counted).
    Corrupt(LinkError),
    /// No feedback for the timeout: the glove was told to release its force.
    Released {
        /// The timeout.
        after: Duration,
    },
    /// Feedback arrives again after a release.
    FeedbackResumed,
    /// The robot agent's presence went: the glove's force was released at once.
    RobotGone,
    /// The robot agent is present again after it left.
    RobotBack,
    /// The glove's own health changed (thumb encoder, missed deadlines).
    GloveHealth(monitor::Notice),
    /// Feedback arrived older than the feedback timeout (counted from its glove frame's receive here) and was not
    /// written: stale force is not rendered (reported once until fresh feedback is written again).
    FeedbackStale {
        /// How old it was.
        age: Duration,
        /// The timeout.
        timeout: Duration,
    },
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::OpenFailed(e) => write!(f, "cannot open the glove's port: {e}; retrying"),
            Notice::Opened => f.write_str("opened the glove's port; handshaking"),
            Notice::Glove(info) => write!(
                f,
                "glove {:#x} firmware {}.{}.{} protocol {} at {} Hz",
                info.device_id,
                info.firmware_version[0],
                info.firmware_version[1],
                info.firmware_version[2],
                info.protocol_version,
                info.loop_rate_hz
            ),
            Notice::Silent => f.write_str("the glove is silent; repeating the handshake"),
            Notice::PortLost(e) => write!(f, "lost the glove's port: {e}; retrying"),
            Notice::Corrupt(e) => {
                write!(f, "corrupt bytes on the glove link ({e:?}); skipping them (further ones are only counted)")
            }
            Notice::Released { after } => {
                write!(f, "no force feedback for {} ms: released the glove's force", after.as_millis())
            }
            Notice::FeedbackResumed => f.write_str("force feedback resumed"),
            Notice::RobotGone => f.write_str("the robot agent left the rig: the glove is without force"),
            Notice::RobotBack => f.write_str("the robot agent is back on the rig"),
            Notice::GloveHealth(n) => n.fmt(f),
            Notice::FeedbackStale { age, timeout } => write!(
                f,
                "force feedback arrives {} ms after its glove frame, over the {} ms timeout: not rendering it \
                 (further stale feedback is only counted)",
                age.as_millis(),
                timeout.as_millis()
            ),
        }
    }
}

/// The edge's counters (names as in its stats and health reports).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EdgeCounters {
    /// State frames received from the glove.
    pub glove_frames: u64,
    /// Frames that failed framing or their checksum.
    pub frame_errors: u64,
    /// Good frames that were not a glove message of our protocol.
    pub decode_errors: u64,
    /// Glove frames missing from the sequence.
    pub seq_gaps: u64,
    /// Times the port was opened.
    pub connects: u64,
    /// Failed attempts to open the port.
    pub open_failures: u64,
    /// Handshakes sent.
    pub handshakes: u64,
    /// Times the port went away.
    pub port_losses: u64,
    /// Frames in which the glove reported a thumb-encoder fault.
    pub glove_encoder_fault_frames: u64,
    /// Deadlines the glove's loop missed.
    pub glove_loop_overruns: u64,
    /// Feedback messages received.
    pub feedback_received: u64,
    /// Feedback frames written to the glove.
    pub feedback_written: u64,
    /// Frames the port refused.
    pub write_errors: u64,
    /// Times the glove was told to release its force.
    pub releases: u64,
    /// Of those, the ones while the glove kept streaming (feedback went missing; a release because the glove itself
    /// fell silent is expected and not counted here).
    pub releases_while_streaming: u64,
    /// Times the robot agent left the rig (its presence went).
    pub robot_departures: u64,
    /// Feedback messages not written because they arrived older than the feedback timeout.
    pub feedback_stale: u64,
}

/// Whether the glove's link is open, and what is known of it.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Port {
    Closed { next_open: Duration },
    Open { device: Option<DeviceInfo>, last_frame: Duration, last_hello: Duration },
}

/// Feedback messages remembered until the glove reports them applied.
const IN_FLIGHT: usize = 64;

/// After a tick that came more than half the feedback timeout after the one before (the edge's own thread did
/// not run, on a starved machine), a release waits this long: feedback that reached the edge meanwhile is handled
/// by Zenoh's threads, which the same stall held up, and may not be written yet. The edge's not running is no sign
/// that the robot stopped answering; the glove's own 100 ms timeout still releases the force if nothing reaches it.
pub const STALL_GRACE: Duration = Duration::from_millis(20);

/// Why the edge must stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProtocolMismatch {
    /// The glove's protocol version.
    pub glove: u16,
}

/// The edge agent's state.
pub struct EdgeCore {
    timings: EdgeTimings,
    port: Port,
    reader: GloveReader,
    monitor: GloveMonitor,
    last_glove_seq: Option<u32>,
    last_applied: u32,
    host_seq: u32,
    last_feedback: Option<Duration>,
    released: bool,
    /// The previous tick, and until when a release waits after the edge's own thread did not run (see
    /// [`STALL_GRACE`]).
    last_tick: Option<Duration>,
    stall_grace_until: Duration,
    /// Feedback written and not yet reported applied: (host seq, the answered glove frame's receive stamp).
    in_flight: VecDeque<(u32, u64)>,
    open_error_logged: bool,
    corrupt_logged: bool,
    silent_logged: bool,
    stale_logged: bool,
    /// Glove frame → feedback written to the glove's port.
    pub to_port: LatencyHistogram,
    /// The robot's stamp of a feedback message (before its put) → written to the port.
    pub robot_to_port: LatencyHistogram,
    /// The robot's stamp of a feedback message → the edge's receive callback (the hop back alone; recorded by the
    /// runner, which has the callback's stamp).
    pub robot_to_edge: LatencyHistogram,
    /// Glove frame → the glove reports having applied the feedback (the full force loop).
    pub force_loop: LatencyHistogram,
    /// The same over the current health period (its p50 and p99 go into the health report).
    pub force_loop_period: PeriodLatency,
    counters: EdgeCounters,
}

impl EdgeCore {
    /// An edge with no port open yet; the first attempt to open it is due at once.
    pub fn new(timings: EdgeTimings) -> Self {
        Self {
            timings,
            port: Port::Closed { next_open: Duration::ZERO },
            reader: GloveReader::default(),
            monitor: GloveMonitor::default(),
            last_glove_seq: None,
            last_applied: 0,
            host_seq: 0,
            last_feedback: None,
            released: true,
            last_tick: None,
            stall_grace_until: Duration::ZERO,
            in_flight: VecDeque::with_capacity(IN_FLIGHT),
            open_error_logged: false,
            corrupt_logged: false,
            silent_logged: false,
            stale_logged: false,
            to_port: LatencyHistogram::default(),
            robot_to_port: LatencyHistogram::default(),
            robot_to_edge: LatencyHistogram::default(),
            force_loop: LatencyHistogram::default(),
            force_loop_period: PeriodLatency::default(),
            counters: EdgeCounters::default(),
        }
    }

    /// True when no port is open and the next attempt to open it is due.
    pub fn should_open(&self, now: Duration) -> bool {
        matches!(self.port, Port::Closed { next_open } if now >= next_open)
    }

    /// True while a port is open.
    pub fn is_open(&self) -> bool {
        matches!(self.port, Port::Open { .. })
    }

    /// The port opened at `now`: say hello.
    pub fn on_opened(&mut self, now: Duration, out: &mut impl EdgeOutputs) {
        self.counters.connects += 1;
        self.open_error_logged = false;
        self.silent_logged = false;
        self.reader.reset();
        self.port = Port::Open { device: None, last_frame: now, last_hello: now };
        out.notice(Notice::Opened);
        self.hello(out);
    }

    /// Opening the port failed at `now`: try again after the reconnect interval.
    pub fn on_open_failed(&mut self, now: Duration, error: &dyn std::fmt::Display, out: &mut impl EdgeOutputs) {
        self.counters.open_failures += 1;
        self.port = Port::Closed { next_open: now + self.timings.reconnect_interval };
        if !self.open_error_logged {
            self.open_error_logged = true;
            out.notice(Notice::OpenFailed(error.to_string()));
        }
    }

    /// The port went away at `now`: the glove has no force without us; reopen at once.
    pub fn on_port_lost(&mut self, now: Duration, error: &dyn std::fmt::Display, out: &mut impl EdgeOutputs) {
        self.counters.port_losses += 1;
        self.port = Port::Closed { next_open: now };
        self.released = true;
        out.notice(Notice::PortLost(error.to_string()));
    }

    /// Bytes from the glove arrived at `now` (`received_ns` on the Unix clock, the stamp of every frame in them).
    pub fn on_bytes(
        &mut self,
        now: Duration,
        received_ns: u64,
        bytes: &[u8],
        out: &mut impl EdgeOutputs,
    ) -> Result<(), ProtocolMismatch> {
        let Port::Open { device, last_frame, .. } = &mut self.port else { return Ok(()) };
        let mut refused = None;
        let (c, monitor, last_glove_seq, corrupt_logged) =
            (&mut self.counters, &mut self.monitor, &mut self.last_glove_seq, &mut self.corrupt_logged);
        let mut applied = None;
        self.reader.feed(bytes, |msg| match msg {
            Ok(GloveMessage::State(state)) => {
                c.glove_frames += 1;
                *last_frame = now;
                if let Some(prev) = *last_glove_seq {
                    let gap = state.seq.wrapping_sub(prev).wrapping_sub(1);
                    if gap != 0 && gap < u32::MAX / 2 {
                        c.seq_gaps += u64::from(gap);
                    }
                }
                *last_glove_seq = Some(state.seq);
                monitor.observe(&state, now, |n| out.notice(Notice::GloveHealth(n)));
                c.glove_encoder_fault_frames = monitor.encoder_fault_frames();
                c.glove_loop_overruns = monitor.overruns();
                applied = Some(state.feedback_seq);
                out.publish(state, received_ns, device.map_or(0, |d| d.device_id));
            }
            Ok(GloveMessage::Hello(info)) => {
                *last_frame = now;
                if info.protocol_version != PROTOCOL_VERSION {
                    refused = Some(info.protocol_version);
                } else {
                    if *device != Some(info) {
                        out.notice(Notice::Glove(info));
                    }
                    *device = Some(info);
                }
            }
            Ok(GloveMessage::Refused { glove_protocol_version, .. }) => refused = Some(glove_protocol_version),
            Err(e) => {
                match e {
                    LinkError::Frame(_) => c.frame_errors += 1,
                    LinkError::Decode => c.decode_errors += 1,
                }
                if !*corrupt_logged {
                    *corrupt_logged = true;
                    out.notice(Notice::Corrupt(e));
                }
            }
        });
        if let Some(seq) = applied.filter(|&s| s != self.last_applied) {
            self.last_applied = seq;
            self.applied(seq, received_ns);
        }
        match refused {
            Some(glove) => Err(ProtocolMismatch { glove }),
            None => Ok(()),
        }
    }

    /// Force feedback from the robot arrived at `now`: write it to the glove at once.
    pub fn on_feedback(&mut self, now: Duration, fb: &FeedbackCommand, out: &mut impl EdgeOutputs) {
        self.counters.feedback_received += 1;
        // The glove frame's stamp is this agent's own receive time: its age is on one clock. Feedback older than
        // the timeout describes a robot the operator's hand has moved on from; it is dropped, and does not count
        // as feedback arriving (so the glove is released if nothing fresher comes).
        let age = Duration::from_nanos(out.now_ns().saturating_sub(fb.glove_stamp_ns));
        if age > self.timings.feedback_timeout {
            self.counters.feedback_stale += 1;
            if !self.stale_logged {
                self.stale_logged = true;
                out.notice(Notice::FeedbackStale { age, timeout: self.timings.feedback_timeout });
            }
            return;
        }
        self.host_seq = self.host_seq.wrapping_add(1);
        let msg = HostMessage::Feedback(ForceFeedback {
            seq: self.host_seq,
            glove_seq: fb.glove_seq,
            robot_position_ticks: fb.robot_position_ticks,
        });
        if !self.write(&msg, out) {
            return;
        }
        self.counters.feedback_written += 1;
        self.stale_logged = false;
        let written_ns = out.now_ns();
        self.to_port.record_span_ns(fb.glove_stamp_ns, written_ns);
        self.robot_to_port.record_span_ns(fb.header.stamp_ns, written_ns);
        if self.in_flight.len() == IN_FLIGHT {
            self.in_flight.pop_front();
        }
        self.in_flight.push_back((self.host_seq, fb.glove_stamp_ns));
        if self.released && self.last_feedback.is_some() {
            out.notice(Notice::FeedbackResumed);
        }
        self.last_feedback = Some(now);
        self.released = false;
    }

    /// The periodic check: say hello again to a silent glove; release the glove's force when feedback stopped.
    pub fn on_tick(&mut self, now: Duration, out: &mut impl EdgeOutputs) {
        let silence = self.timings.silence_timeout;
        let silent = match &mut self.port {
            Port::Open { last_frame, last_hello, .. }
                if now.saturating_sub(*last_frame) > silence && now.saturating_sub(*last_hello) > silence =>
            {
                *last_hello = now;
                true
            }
            _ => false,
        };
        if silent {
            self.hello(out);
            if !self.silent_logged {
                self.silent_logged = true;
                out.notice(Notice::Silent);
            }
        }
        if self.last_tick.replace(now).is_some_and(|t| now.saturating_sub(t) > self.timings.feedback_timeout / 2) {
            self.stall_grace_until = now + STALL_GRACE;
        }
        let in_grace = now < self.stall_grace_until;
        if !self.released
            && !in_grace
            && self.last_feedback.is_some_and(|t| now.saturating_sub(t) > self.timings.feedback_timeout)
        {
            let streaming = matches!(self.port, Port::Open { last_frame, .. }
                if now.saturating_sub(last_frame) < self.timings.feedback_timeout / 2);
            self.counters.releases_while_streaming += u64::from(streaming);
            self.release(out);
            out.notice(Notice::Released { after: self.timings.feedback_timeout });
        }
    }

    /// The robot agent left the rig (its presence token went) at `now`: release the glove's force at once,
    /// without waiting for the feedback timeout. Feedback from a robot that came back engages it again.
    pub fn on_robot_gone(&mut self, _now: Duration, out: &mut impl EdgeOutputs) {
        self.counters.robot_departures += 1;
        if !self.released {
            self.release(out);
        }
        out.notice(Notice::RobotGone);
    }

    /// The robot agent is present (again).
    pub fn on_robot_back(&mut self, _now: Duration, out: &mut impl EdgeOutputs) {
        if self.counters.robot_departures > 0 {
            out.notice(Notice::RobotBack);
        }
    }

    /// Leaving: the glove without force.
    pub fn on_shutdown(&mut self, out: &mut impl EdgeOutputs) {
        if self.is_open() {
            self.write(&HostMessage::Release, out);
        }
    }

    /// The link as health reports it at `now`.
    pub fn link_state(&self, now: Duration) -> LinkState {
        match self.port {
            Port::Closed { .. } => LinkState::Down,
            Port::Open { device: Some(_), last_frame, .. }
                if now.saturating_sub(last_frame) <= self.timings.silence_timeout =>
            {
                LinkState::Up
            }
            Port::Open { .. } => LinkState::Stale,
        }
    }

    /// The glove, once it answered the handshake.
    pub fn device(&self) -> Option<DeviceInfo> {
        match self.port {
            Port::Open { device, .. } => device,
            Port::Closed { .. } => None,
        }
    }

    /// True once the glove was told to release its force and no feedback came since.
    pub fn is_released(&self) -> bool {
        self.released
    }

    /// The counters.
    pub fn counters(&self) -> EdgeCounters {
        self.counters
    }

    fn hello(&mut self, out: &mut impl EdgeOutputs) {
        self.write(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION }, out);
        self.counters.handshakes += 1;
    }

    fn release(&mut self, out: &mut impl EdgeOutputs) {
        self.write(&HostMessage::Release, out);
        self.released = true;
        self.counters.releases += 1;
    }

    fn write(&mut self, msg: &HostMessage, out: &mut impl EdgeOutputs) -> bool {
        match out.write(msg) {
            Written::Yes => true,
            Written::NoPort => false,
            Written::Failed => {
                self.counters.write_errors += 1;
                false
            }
        }
    }

    /// The glove reports (in a frame received at `received_ns`) that feedback `seq` is the last it applied.
    fn applied(&mut self, seq: u32, received_ns: u64) {
        while let Some(&(s, stamp_ns)) = self.in_flight.front() {
            // Sequence numbers wrap: compare by signed distance.
            let ahead = seq.wrapping_sub(s) as i32;
            if ahead < 0 {
                break;
            }
            self.in_flight.pop_front();
            if ahead == 0 {
                self.force_loop.record_span_ns(stamp_ns, received_ns);
                self.force_loop_period.record_span_ns(stamp_ns, received_ns);
                break;
            }
        }
    }
}

#[cfg(test)]
#[path = "machine_tests.rs"]
mod tests;
