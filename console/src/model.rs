//! [`RigModel`]: samples and `now` in, a [`Snapshot`] out. No clock, no I/O.

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use dexmouse_net::recorder_status::RecorderStatus;
use dexmouse_protocol::net::{ArmState, GloveSample, HandState, Health, LinkState, Mode, RobotMode};
use serde::Serialize;

/// An agent whose newest health report is older than this is stale (agents report once a second).
pub const HEALTH_STALE_AFTER: Duration = Duration::from_millis(2500);

/// Rates are counted over this much of the recent past.
pub const RATE_WINDOW: Duration = Duration::from_secs(2);

/// A stream below this fraction of its nominal rate is warned about.
pub const BELOW_RATE: f64 = 0.8;

/// The recorder reports its link up while it records and stale while idle: its episode panel says which, and an
/// idle recorder is no warning.
const RECORDER: &str = "recorder";

/// A latency warns only after this many health periods (the first ones hold the agents' start).
pub const LATENCY_WARMUP: u64 = 5;

/// A latency whose p99 over a health period is this many times its lowest p99 seen, and above
/// [`LATENCY_FLOOR_US`], is warned about as rising.
pub const RISING_LATENCY: f64 = 3.0;

/// Latencies below this never warn (a p99 of a few hundred µs tripling is still fine for a hand).
pub const LATENCY_FLOOR_US: u64 = 5_000;

/// The latencies the agents report in their health (`<name>_p50_us`, `<name>_p99_us` over the last period):
/// the name, the agent that measures it, and what the console calls it.
pub const LATENCIES: [(&str, &str, &str); 2] =
    [("glove_to_hand", "robot", "glove to hand"), ("force_loop", "edge", "force loop")];

#[derive(Debug, Clone, Default)]
struct Agent {
    health_at: Option<Duration>,
    link: Option<LinkState>,
    uptime_s: f64,
    counters: Vec<(String, u64)>,
    /// Its presence token: `Some(true)` declared, `Some(false)` gone, `None` never seen.
    present: Option<bool>,
    /// The software version its configuration names.
    version: Option<String>,
    /// Its clock's offset from the console's, as the console's probes estimate it, ns.
    clock_offset_ns: Option<i64>,
}

#[derive(Debug, Clone, Default)]
struct Stream {
    arrivals: VecDeque<Duration>,
    last_seq: Option<u64>,
    gaps: u64,
    received: u64,
    /// The highest rate over a full window so far: the stream's usual rate when none is configured.
    peak_hz: f64,
}

/// What one agent looks like now.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentRow {
    /// Its role (`edge`, `robot`, `recorder`, ...).
    pub agent: String,
    /// Up: a fresh health report and (where it declares one) its presence.
    pub up: bool,
    /// How old its newest health report is, if there was one.
    #[serde(serialize_with = "secs")]
    pub health_age: Option<Duration>,
    /// Its main link, as it reports it.
    pub link: Option<LinkState>,
    /// Seconds since it started, as of its newest report.
    pub uptime_s: f64,
    /// Its counters, as of its newest report.
    pub counters: Vec<(String, u64)>,
    /// The software version its configuration names.
    pub version: Option<String>,
    /// Its clock's offset from the console's, ns (the console's estimate).
    pub clock_offset_ns: Option<i64>,
}

/// What one stream looks like now.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StreamRow {
    /// The stream, relative to the rig (`glove/state`).
    pub stream: String,
    /// Samples a second over the last [`RATE_WINDOW`].
    pub rate_hz: f64,
    /// The rate it should have: configured, or else its usual rate (the highest over a full window so far).
    pub nominal_hz: Option<f64>,
    /// Samples missing from its sequence numbers.
    pub gaps: u64,
    /// Samples received.
    pub received: u64,
}

/// The arm, from its newest `arm/state`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ArmRow {
    /// The arm model.
    pub arm: String,
    /// The teleoperation clutch is engaged.
    pub engaged: bool,
    /// The largest distance between a joint's measured and commanded position, rad.
    pub tracking_rad: f64,
    /// Why the arm does not follow (empty: it does).
    pub fault: String,
}

/// Something the operator should look at, with its cause.
#[derive(Debug, Clone, PartialEq)]
pub enum Warning {
    /// An agent's health reports stopped.
    AgentStale {
        /// The agent.
        agent: String,
        /// The age of its newest report.
        age: Duration,
    },
    /// An agent's presence went (it stopped, crashed, or its link closed).
    AgentGone {
        /// The agent.
        agent: String,
    },
    /// An agent reports its main link down or stale.
    LinkNotUp {
        /// The agent.
        agent: String,
        /// How it reports it.
        link: LinkState,
    },
    /// A stream runs below its nominal rate.
    BelowRate {
        /// The stream.
        stream: String,
        /// Its rate now.
        rate_hz: f64,
        /// Its nominal rate.
        nominal_hz: f64,
    },
    /// The hand reports faulted joints.
    HandFaults {
        /// The joints, by index, and why.
        faults: Vec<(u16, String)>,
    },
    /// The arm does not follow.
    ArmFault {
        /// Why, as the robot says it.
        reason: String,
    },
    /// A latency rose well above its lowest.
    RisingLatency {
        /// What (`glove to hand`, `force loop`).
        what: String,
        /// Its p99 over the newest health period, µs.
        p99_us: u64,
        /// Its lowest p99 so far, µs.
        lowest_us: u64,
    },
    /// The recorder's status stopped (it publishes once a second).
    RecorderSilent {
        /// The age of its newest status.
        age: Duration,
    },
    /// Streams stopped arriving at the recorder during an episode (it records on without them), as its status
    /// says: what this console receives may still be arriving.
    RecordingWithout {
        /// The streams (`glove/state`).
        streams: Vec<String>,
    },
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Warning::AgentStale { agent, age } => {
                write!(f, "{agent}: no health report for {:.1} s", age.as_secs_f64())
            }
            Warning::AgentGone { agent } => write!(f, "{agent}: left the rig"),
            Warning::LinkNotUp { agent, link } => write!(f, "{agent}: its link is {link:?}"),
            Warning::BelowRate { stream, rate_hz, nominal_hz } => {
                write!(f, "{stream}: {rate_hz:.0} Hz, below its {nominal_hz:.0} Hz")
            }
            Warning::HandFaults { faults } => {
                let list: Vec<String> = faults.iter().map(|(j, why)| format!("joint {j}: {why}")).collect();
                write!(f, "hand faults: {}", list.join("; "))
            }
            Warning::ArmFault { reason } => write!(f, "arm: {reason}"),
            Warning::RisingLatency { what, p99_us, lowest_us } => write!(
                f,
                "{what}: p99 {:.1} ms, {:.0}x its lowest ({:.1} ms)",
                *p99_us as f64 / 1e3,
                *p99_us as f64 / (*lowest_us).max(1) as f64,
                *lowest_us as f64 / 1e3
            ),
            Warning::RecorderSilent { age } => {
                write!(f, "recorder: no status for {:.1} s", age.as_secs_f64())
            }
            Warning::RecordingWithout { streams } => {
                write!(f, "recorder: {} stopped arriving; the episode records on without it", streams.join(", "))
            }
        }
    }
}

impl Serialize for Warning {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

/// A latency as an agent measures it, over its newest health period.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyRow {
    /// What (`glove to hand`, `force loop`).
    pub what: String,
    /// The agent that measures it.
    pub agent: String,
    /// Median, µs.
    pub p50_us: u64,
    /// 99th percentile, µs.
    pub p99_us: u64,
    /// The lowest p99 so far, µs.
    pub lowest_p99_us: u64,
}

/// The glove's force feedback over the last [`RATE_WINDOW`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FeedbackRow {
    /// Glove frames in which an actuator rendered force.
    pub engaged_frames: u64,
    /// Glove frames.
    pub frames: u64,
    /// The glove renders force now (its newest frame).
    pub engaged_now: bool,
    /// The newest frame's feedback is stale (the edge released the force).
    pub released_now: bool,
}

/// The rig at one moment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Snapshot {
    /// Every agent seen, by name.
    pub agents: Vec<AgentRow>,
    /// Every stream seen, by name.
    pub streams: Vec<StreamRow>,
    /// The robot's mode and why, from its newest report.
    #[serde(serialize_with = "mode_and_reason")]
    pub mode: Option<(Mode, String)>,
    /// The arm, if the robot drives one.
    pub arm: Option<ArmRow>,
    /// The latencies the agents measure.
    pub latencies: Vec<LatencyRow>,
    /// The glove's force feedback, once glove frames arrive.
    pub feedback: Option<FeedbackRow>,
    /// The recorder's newest status.
    pub recorder: Option<RecorderStatus>,
    /// What to look at, most serious first.
    pub warnings: Vec<Warning>,
}

fn secs<S: serde::Serializer>(d: &Option<Duration>, s: S) -> Result<S::Ok, S::Error> {
    match d {
        Some(d) => s.serialize_some(&d.as_secs_f64()),
        None => s.serialize_none(),
    }
}

fn mode_and_reason<S: serde::Serializer>(m: &Option<(Mode, String)>, s: S) -> Result<S::Ok, S::Error> {
    match m {
        Some((mode, reason)) => s.serialize_some(&(mode_name(*mode), reason)),
        None => s.serialize_none(),
    }
}

/// The mode as the robot's `set-mode` queryable names it.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Attached => "attached",
        Mode::Teleop => "teleop",
        Mode::Hold => "hold",
        Mode::Replay => "replay",
    }
}

/// The live rig as a console sees it.
#[derive(Debug, Clone, Default)]
pub struct RigModel {
    agents: BTreeMap<String, Agent>,
    streams: BTreeMap<String, Stream>,
    nominal_hz: BTreeMap<String, f64>,
    mode: Option<(Mode, String)>,
    hand_faults: Vec<(u16, String)>,
    arm: Option<ArmRow>,
    /// Glove frame arrivals over the rate window, with whether force was rendered in each.
    engaged: VecDeque<(Duration, bool)>,
    released_now: bool,
    /// Per latency: its lowest p99 after the warm-up, and the periods seen.
    lowest_p99_us: BTreeMap<&'static str, (u64, u64)>,
    recorder: Option<(Duration, RecorderStatus)>,
}

impl RigModel {
    /// An empty model.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets the rate `stream` should run at (from the agents' configurations, or the operator's).
    pub fn set_nominal(&mut self, stream: &str, hz: f64) {
        self.nominal_hz.insert(stream.to_owned(), hz);
    }

    /// An agent's health report arrived at `now`.
    pub fn on_health(&mut self, now: Duration, health: &Health) {
        let a = self.agents.entry(health.agent.clone()).or_default();
        a.health_at = Some(now);
        a.link = Some(health.link);
        a.uptime_s = health.uptime_s;
        a.counters.clone_from(&health.counters);
        for (name, agent, _) in LATENCIES {
            if health.agent != agent {
                continue;
            }
            if let Some(p99) = counter(&health.counters, &format!("{name}_p99_us")) {
                let (lowest, periods) = self.lowest_p99_us.entry(name).or_insert((u64::MAX, 0));
                *periods += 1;
                if *periods > LATENCY_WARMUP {
                    *lowest = (*lowest).min(p99);
                }
            }
        }
    }

    /// An agent's configuration named its software version.
    pub fn on_version(&mut self, agent: &str, version: &str) {
        self.agents.entry(agent.to_owned()).or_default().version = Some(version.to_owned());
    }

    /// The console's probes estimate `agent`'s clock `offset_ns` ahead of its own.
    pub fn on_clock(&mut self, agent: &str, offset_ns: i64) {
        self.agents.entry(agent.to_owned()).or_default().clock_offset_ns = Some(offset_ns);
    }

    /// A glove frame arrived.
    pub fn on_glove(&mut self, now: Duration, glove: &GloveSample) {
        self.on_stream(now, "glove/state", glove.header.seq);
        let engaged = glove.state.feedback.engaged_mask != 0;
        self.engaged.push_back((now, engaged));
        self.released_now = glove.state.feedback.stale;
        while self.engaged.front().is_some_and(|(t, _)| now.saturating_sub(*t) > RATE_WINDOW) {
            self.engaged.pop_front();
        }
    }

    /// The recorder's status arrived.
    pub fn on_recorder_status(&mut self, now: Duration, status: RecorderStatus) {
        self.on_stream(now, "recorder/status", status.seq);
        self.recorder = Some((now, status));
    }

    /// An agent's presence token was declared (`up`) or went.
    pub fn on_presence(&mut self, _now: Duration, agent: &str, up: bool) {
        self.agents.entry(agent.to_owned()).or_default().present = Some(up);
    }

    /// A sample of `stream` numbered `seq` arrived at `now`.
    pub fn on_stream(&mut self, now: Duration, stream: &str, seq: u64) {
        let s = self.streams.entry(stream.to_owned()).or_default();
        s.received += 1;
        if let Some(last) = s.last_seq {
            // A sequence that starts again (a restarted publisher) is no gap.
            if seq > last + 1 {
                s.gaps += seq - last - 1;
            }
        }
        s.last_seq = Some(seq);
        s.arrivals.push_back(now);
        let mut full = false;
        while s.arrivals.front().is_some_and(|t| now.saturating_sub(*t) > RATE_WINDOW) {
            s.arrivals.pop_front();
            full = true;
        }
        // Once the window is full (arrivals older than it dropped), its count is a rate.
        if full {
            s.peak_hz = s.peak_hz.max(s.arrivals.len() as f64 / RATE_WINDOW.as_secs_f64());
        }
    }

    /// The robot's mode report arrived.
    pub fn on_mode(&mut self, now: Duration, mode: &RobotMode) {
        self.on_stream(now, "robot/mode", mode.header.seq);
        self.mode = Some((mode.mode, mode.reason.clone()));
    }

    /// A hand state arrived.
    pub fn on_hand_state(&mut self, now: Duration, state: &HandState) {
        self.on_stream(now, "hand/state", state.header.seq);
        self.hand_faults = state.faults.iter().map(|f| (f.joint, f.reason.clone())).collect();
    }

    /// An arm state arrived.
    pub fn on_arm_state(&mut self, now: Duration, state: &ArmState) {
        self.on_stream(now, "arm/state", state.header.seq);
        let tracking_rad =
            state.positions_rad.iter().zip(&state.commanded_rad).map(|(q, c)| (q - c).abs()).fold(0.0, f64::max);
        self.arm =
            Some(ArmRow { arm: state.arm.clone(), engaged: state.engaged, tracking_rad, fault: state.fault.clone() });
    }

    /// The rig at `now`.
    pub fn snapshot(&self, now: Duration) -> Snapshot {
        let mut warnings = Vec::new();
        let agents = self
            .agents
            .iter()
            .map(|(name, a)| {
                let age = a.health_at.map(|t| now.saturating_sub(t));
                let fresh = age.is_some_and(|age| age <= HEALTH_STALE_AFTER);
                let up = fresh && a.present != Some(false);
                if a.present == Some(false) {
                    warnings.push(Warning::AgentGone { agent: name.clone() });
                } else if let Some(age) = age.filter(|_| !fresh) {
                    warnings.push(Warning::AgentStale { agent: name.clone(), age });
                } else if let Some(link) = a.link.filter(|l| *l != LinkState::Up && fresh && name != RECORDER) {
                    warnings.push(Warning::LinkNotUp { agent: name.clone(), link });
                }
                AgentRow {
                    agent: name.clone(),
                    up,
                    health_age: age,
                    link: a.link,
                    uptime_s: a.uptime_s,
                    counters: a.counters.clone(),
                    version: a.version.clone(),
                    clock_offset_ns: a.clock_offset_ns,
                }
            })
            .collect();
        let streams = self
            .streams
            .iter()
            .map(|(name, s)| {
                let recent = s.arrivals.iter().filter(|t| now.saturating_sub(**t) <= RATE_WINDOW).count();
                let rate_hz = recent as f64 / RATE_WINDOW.as_secs_f64();
                let usual = (s.peak_hz > 0.0).then_some(s.peak_hz);
                let nominal_hz = self.nominal_hz.get(name).copied().or(usual);
                if let Some(nominal_hz) = nominal_hz.filter(|n| rate_hz < BELOW_RATE * n) {
                    warnings.push(Warning::BelowRate { stream: name.clone(), rate_hz, nominal_hz });
                }
                StreamRow { stream: name.clone(), rate_hz, nominal_hz, gaps: s.gaps, received: s.received }
            })
            .collect();
        if !self.hand_faults.is_empty() {
            warnings.push(Warning::HandFaults { faults: self.hand_faults.clone() });
        }
        if let Some(arm) = self.arm.as_ref().filter(|a| !a.fault.is_empty()) {
            warnings.push(Warning::ArmFault { reason: arm.fault.clone() });
        }
        let mut latencies = Vec::new();
        for (name, agent, what) in LATENCIES {
            let Some(a) = self.agents.get(agent) else { continue };
            let (p50, p99) =
                (counter(&a.counters, &format!("{name}_p50_us")), counter(&a.counters, &format!("{name}_p99_us")));
            let (Some(p50_us), Some(p99_us)) = (p50, p99) else { continue };
            let (lowest, periods) = self.lowest_p99_us.get(name).copied().unwrap_or((u64::MAX, 0));
            let lowest_p99_us = lowest.min(p99_us);
            let warmed_up = periods > LATENCY_WARMUP;
            if warmed_up && p99_us > LATENCY_FLOOR_US && p99_us as f64 > RISING_LATENCY * lowest_p99_us as f64 {
                warnings.push(Warning::RisingLatency { what: what.to_owned(), p99_us, lowest_us: lowest_p99_us });
            }
            latencies.push(LatencyRow {
                what: what.to_owned(),
                agent: agent.to_owned(),
                p50_us,
                p99_us,
                lowest_p99_us,
            });
        }
        let recent: Vec<bool> =
            self.engaged.iter().filter(|(t, _)| now.saturating_sub(*t) <= RATE_WINDOW).map(|(_, e)| *e).collect();
        let feedback = self.engaged.back().map(|(_, engaged_now)| FeedbackRow {
            engaged_frames: recent.iter().filter(|e| **e).count() as u64,
            frames: recent.len() as u64,
            engaged_now: *engaged_now,
            released_now: self.released_now,
        });
        if let Some((at, _)) = &self.recorder {
            let age = now.saturating_sub(*at);
            if age > HEALTH_STALE_AFTER {
                warnings.push(Warning::RecorderSilent { age });
            }
        }
        if let Some((at, RecorderStatus { current: Some(c), .. })) = &self.recorder
            && !c.silent.is_empty()
            && now.saturating_sub(*at) <= HEALTH_STALE_AFTER
        {
            warnings.push(Warning::RecordingWithout { streams: c.silent.clone() });
        }
        warnings.sort_by_key(severity);
        Snapshot {
            agents,
            streams,
            mode: self.mode.clone(),
            arm: self.arm.clone(),
            latencies,
            feedback,
            recorder: self.recorder.as_ref().map(|(_, s)| s.clone()),
            warnings,
        }
    }
}

/// Lower is more serious.
fn severity(w: &Warning) -> u8 {
    match w {
        Warning::AgentGone { .. } | Warning::ArmFault { .. } => 0,
        Warning::AgentStale { .. } | Warning::HandFaults { .. } | Warning::RecordingWithout { .. } => 1,
        Warning::LinkNotUp { .. } | Warning::RecorderSilent { .. } => 2,
        Warning::BelowRate { .. } | Warning::RisingLatency { .. } => 3,
    }
}

/// The counter `name` in a health report's counters.
fn counter(counters: &[(String, u64)], name: &str) -> Option<u64> {
    counters.iter().find(|(k, _)| k == name).map(|(_, v)| *v)
}

#[cfg(test)]
#[path = "model_tests.rs"]
mod tests;
