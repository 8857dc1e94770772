//! [`RigModel`]: samples and `now` in, a [`Snapshot`] out. No clock, no I/O.

use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;

use dexmouse_protocol::net::{ArmState, HandState, Health, LinkState, Mode, RobotMode};

/// An agent whose newest health report is older than this is stale (agents report once a second).
pub const HEALTH_STALE_AFTER: Duration = Duration::from_millis(2500);

/// Rates are counted over this much of the recent past.
pub const RATE_WINDOW: Duration = Duration::from_secs(2);

/// A stream below this fraction of its nominal rate is warned about.
pub const BELOW_RATE: f64 = 0.8;

#[derive(Debug, Clone, Default)]
struct Agent {
    health_at: Option<Duration>,
    link: Option<LinkState>,
    uptime_s: f64,
    counters: Vec<(String, u64)>,
    /// Its presence token: `Some(true)` declared, `Some(false)` gone, `None` never seen.
    present: Option<bool>,
}

#[derive(Debug, Clone, Default)]
struct Stream {
    arrivals: VecDeque<Duration>,
    last_seq: Option<u64>,
    gaps: u64,
    received: u64,
}

/// What one agent looks like now.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentRow {
    /// Its role (`edge`, `robot`, `recorder`, ...).
    pub agent: String,
    /// Up: a fresh health report and (where it declares one) its presence.
    pub up: bool,
    /// How old its newest health report is, if there was one.
    pub health_age: Option<Duration>,
    /// Its main link, as it reports it.
    pub link: Option<LinkState>,
    /// Seconds since it started, as of its newest report.
    pub uptime_s: f64,
    /// Its counters, as of its newest report.
    pub counters: Vec<(String, u64)>,
}

/// What one stream looks like now.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamRow {
    /// The stream, relative to the rig (`glove/state`).
    pub stream: String,
    /// Samples a second over the last [`RATE_WINDOW`].
    pub rate_hz: f64,
    /// The rate it should have, where one is known.
    pub nominal_hz: Option<f64>,
    /// Samples missing from its sequence numbers.
    pub gaps: u64,
    /// Samples received.
    pub received: u64,
}

/// The arm, from its newest `arm/state`.
#[derive(Debug, Clone, PartialEq)]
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
        }
    }
}

/// The rig at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Every agent seen, by name.
    pub agents: Vec<AgentRow>,
    /// Every stream seen, by name.
    pub streams: Vec<StreamRow>,
    /// The robot's mode and why, from its newest report.
    pub mode: Option<(Mode, String)>,
    /// The arm, if the robot drives one.
    pub arm: Option<ArmRow>,
    /// What to look at, most serious first.
    pub warnings: Vec<Warning>,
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
        while s.arrivals.front().is_some_and(|t| now.saturating_sub(*t) > RATE_WINDOW) {
            s.arrivals.pop_front();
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
                } else if let Some(link) = a.link.filter(|l| *l != LinkState::Up && fresh) {
                    warnings.push(Warning::LinkNotUp { agent: name.clone(), link });
                }
                AgentRow {
                    agent: name.clone(),
                    up,
                    health_age: age,
                    link: a.link,
                    uptime_s: a.uptime_s,
                    counters: a.counters.clone(),
                }
            })
            .collect();
        let streams = self
            .streams
            .iter()
            .map(|(name, s)| {
                let recent = s.arrivals.iter().filter(|t| now.saturating_sub(**t) <= RATE_WINDOW).count();
                let rate_hz = recent as f64 / RATE_WINDOW.as_secs_f64();
                let nominal_hz = self.nominal_hz.get(name).copied();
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
        warnings.sort_by_key(severity);
        Snapshot { agents, streams, mode: self.mode.clone(), arm: self.arm.clone(), warnings }
    }
}

/// Lower is more serious.
fn severity(w: &Warning) -> u8 {
    match w {
        Warning::AgentGone { .. } | Warning::ArmFault { .. } => 0,
        Warning::AgentStale { .. } | Warning::HandFaults { .. } => 1,
        Warning::LinkNotUp { .. } => 2,
        Warning::BelowRate { .. } => 3,
    }
}

#[cfg(test)]
#[path = "model_tests.rs"]
mod tests;
