//! What a rig looks like from one machine: which agents are up, since when, how healthy, at what rates. A pure
//! model (presence changes and health reports in, with the time they arrived; a snapshot out), fed by
//! `dexmouse status` from Zenoh and unit-tested with time as an input.

use std::collections::BTreeMap;
use std::time::Duration;

use dexmouse_protocol::net::{Health, LinkState};
use serde::Serialize;

use crate::clock::ClockEstimate;

/// How old an agent's last health report may be before it counts as stale (reports come once a second).
pub const HEALTH_STALE_AFTER: Duration = Duration::from_millis(2500);

/// One agent as the snapshot shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgentStatus {
    /// The agent's name (`edge`, `robot`, `recorder`, `tracker`, ...).
    pub agent: String,
    /// Whether its presence token is up (`false`: seen only by its health reports, e.g. a peer of an older
    /// version, or one that has just left).
    pub present: bool,
    /// Up: present with a recent health report; `stale`: no report for [`HEALTH_STALE_AFTER`]; `gone`: its
    /// presence went.
    pub state: AgentState,
    /// The version from its configuration queryable, if it answered.
    pub version: Option<String>,
    /// Its uptime in its last health report.
    pub uptime_s: Option<f64>,
    /// Seconds since its last health report arrived.
    pub health_age_s: Option<f64>,
    /// The state of its main link in that report.
    pub link: Option<String>,
    /// Its counters in that report.
    pub counters: BTreeMap<String, u64>,
    /// Per second, from its last two reports (by their stamps): the rate of every counter.
    pub rates_per_s: BTreeMap<String, f64>,
    /// Its clock against this machine's, if it answered a probe: offset and round trip, ms.
    pub clock_offset_ms: Option<f64>,
    /// The probe's round trip, ms.
    pub clock_rtt_ms: Option<f64>,
}

/// An agent's state in a snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AgentState {
    /// Present, reporting.
    Up,
    /// Present (or reporting) but its last report is older than [`HEALTH_STALE_AFTER`], or none came yet.
    Stale,
    /// Its presence went.
    Gone,
}

#[derive(Debug, Default)]
struct Entry {
    present: Option<bool>,
    last: Option<(Duration, Health)>,
    previous: Option<Health>,
    version: Option<String>,
    clock: Option<ClockEstimate>,
}

/// The rig as seen so far.
#[derive(Debug, Default)]
pub struct RigView {
    agents: BTreeMap<String, Entry>,
}

impl RigView {
    /// An empty view.
    pub fn new() -> Self {
        Self::default()
    }

    /// `agent`'s presence came (`true`) or went (`false`) at `now`.
    pub fn on_presence(&mut self, agent: &str, present: bool, _now: Duration) {
        self.agents.entry(agent.to_owned()).or_default().present = Some(present);
    }

    /// A health report arrived at `now`.
    pub fn on_health(&mut self, health: Health, now: Duration) {
        let e = self.agents.entry(health.agent.clone()).or_default();
        // A report older than the last one (reordered, or a restarted agent's sequence) replaces nothing.
        if e.last.as_ref().is_some_and(|(_, h)| h.header.stamp_ns >= health.header.stamp_ns) {
            return;
        }
        e.previous = e.last.take().map(|(_, h)| h);
        e.last = Some((now, health));
    }

    /// `agent`'s version, from its configuration.
    pub fn on_version(&mut self, agent: &str, version: String) {
        self.agents.entry(agent.to_owned()).or_default().version = Some(version);
    }

    /// An estimate of `agent`'s clock.
    pub fn on_clock(&mut self, agent: &str, clock: ClockEstimate) {
        self.agents.entry(agent.to_owned()).or_default().clock = Some(clock);
    }

    /// True when every agent listed by [`RigView::agents`] that is present has sent two reports (so it has rates).
    pub fn complete(&self) -> bool {
        self.agents.values().filter(|e| e.present == Some(true)).all(|e| e.previous.is_some())
    }

    /// The agents present or reporting (not those only known to have gone without ever reporting).
    pub fn agents(&self) -> Vec<String> {
        self.agents
            .iter()
            .filter(|(_, e)| e.present == Some(true) || e.last.is_some())
            .map(|(a, _)| a.clone())
            .collect()
    }

    /// Every agent seen, at `now`, by name.
    pub fn snapshot(&self, now: Duration) -> Vec<AgentStatus> {
        self.agents
            .iter()
            .map(|(agent, e)| {
                let age = e.last.as_ref().map(|(at, _)| now.saturating_sub(*at));
                let health = e.last.as_ref().map(|(_, h)| h);
                let state = match (e.present, age) {
                    (Some(false), _) => AgentState::Gone,
                    (_, Some(age)) if age <= HEALTH_STALE_AFTER => AgentState::Up,
                    _ => AgentState::Stale,
                };
                AgentStatus {
                    agent: agent.clone(),
                    present: e.present == Some(true),
                    state,
                    version: e.version.clone(),
                    uptime_s: health.map(|h| h.uptime_s),
                    health_age_s: age.map(|a| a.as_secs_f64()),
                    link: health.map(|h| link_name(h.link).to_owned()),
                    counters: health.map(|h| h.counters.iter().cloned().collect()).unwrap_or_default(),
                    rates_per_s: match (e.previous.as_ref(), health) {
                        (Some(a), Some(b)) => rates(a, b),
                        _ => BTreeMap::new(),
                    },
                    clock_offset_ms: e.clock.map(|c| c.offset_ns as f64 / 1e6),
                    clock_rtt_ms: e.clock.map(|c| c.rtt_ns as f64 / 1e6),
                }
            })
            .collect()
    }
}

/// Every counter's rate between two reports of one agent, per second of the reports' own stamps; a counter that
/// went down (the agent restarted) has none, and neither has a latency of the last period (not a count).
fn rates(a: &Health, b: &Health) -> BTreeMap<String, f64> {
    let dt_s = b.header.stamp_ns.saturating_sub(a.header.stamp_ns) as f64 / 1e9;
    if dt_s <= 0.0 {
        return BTreeMap::new();
    }
    let before: BTreeMap<&str, u64> = a.counters.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    b.counters
        .iter()
        .filter(|(k, _)| !crate::telemetry::is_period_latency(k))
        .filter_map(|(k, v)| {
            let was = *before.get(k.as_str())?;
            (*v >= was).then(|| (k.clone(), (v - was) as f64 / dt_s))
        })
        .collect()
}

/// A link state's name as `status` prints it.
pub fn link_name(link: LinkState) -> &'static str {
    match link {
        LinkState::Up => "up",
        LinkState::Stale => "stale",
        LinkState::Down => "down",
    }
}

#[cfg(test)]
mod tests {
    use dexmouse_protocol::net::Header;

    use super::*;

    fn health(agent: &str, stamp_s: f64, counters: &[(&str, u64)]) -> Health {
        Health {
            header: Header { seq: 0, stamp_ns: (stamp_s * 1e9) as u64 },
            agent: agent.into(),
            link: LinkState::Up,
            uptime_s: stamp_s,
            counters: counters.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
        }
    }

    fn s(v: f64) -> Duration {
        Duration::from_secs_f64(v)
    }

    #[test]
    fn rates_come_from_two_reports_by_their_own_stamps() {
        let mut v = RigView::new();
        v.on_presence("edge", true, s(0.0));
        v.on_health(
            health("edge", 10.0, &[("glove_frames", 1000), ("releases", 3), ("glove_to_hand_p99_us", 300)]),
            s(0.1),
        );
        let first = &v.snapshot(s(0.2))[0];
        assert_eq!((first.state, first.rates_per_s.len()), (AgentState::Up, 0), "one report: no rates yet");
        // The second report arrived 0.3 s after the first but was taken 1.0 s after it: 100 frames in 1 s.
        v.on_health(
            health("edge", 11.0, &[("glove_frames", 1100), ("releases", 3), ("glove_to_hand_p99_us", 900)]),
            s(0.4),
        );
        let e = &v.snapshot(s(0.5))[0];
        assert_eq!(e.rates_per_s["glove_frames"], 100.0);
        assert_eq!(e.rates_per_s["releases"], 0.0);
        assert!(!e.rates_per_s.contains_key("glove_to_hand_p99_us"), "a latency has no rate: {:?}", e.rates_per_s);
        assert_eq!(e.counters["glove_frames"], 1100);
        assert_eq!(e.link.as_deref(), Some("up"));
        assert!((e.health_age_s.unwrap() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn an_agent_is_stale_without_recent_reports_and_gone_when_its_presence_goes() {
        let mut v = RigView::new();
        v.on_presence("robot", true, s(0.0));
        assert_eq!(v.snapshot(s(0.1))[0].state, AgentState::Stale, "present, no report yet");
        v.on_health(health("robot", 5.0, &[]), s(1.0));
        assert_eq!(v.snapshot(s(3.5))[0].state, AgentState::Up);
        assert_eq!(v.snapshot(s(3.6))[0].state, AgentState::Stale, "2.6 s after its last report");
        v.on_presence("robot", false, s(4.0));
        let r = &v.snapshot(s(4.0))[0];
        assert_eq!((r.state, r.present), (AgentState::Gone, false));
        assert_eq!(v.agents(), vec!["robot".to_owned()], "it reported, so it is listed as gone");
        // An agent that only ever left (its token went before any report) is not listed as running.
        v.on_presence("camera", false, s(4.0));
        assert_eq!(v.agents(), vec!["robot".to_owned()]);
    }

    #[test]
    fn a_report_older_than_the_last_and_counters_that_went_down_give_no_rates() {
        let mut v = RigView::new();
        v.on_health(health("recorder", 20.0, &[("recorded", 500)]), s(1.0));
        v.on_health(health("recorder", 19.0, &[("recorded", 400)]), s(1.1));
        assert_eq!(v.snapshot(s(1.2))[0].counters["recorded"], 500, "the older report is ignored");
        // The recorder restarted: its counters start again.
        v.on_health(health("recorder", 21.0, &[("recorded", 10)]), s(2.0));
        let r = &v.snapshot(s(2.0))[0];
        assert!(r.rates_per_s.is_empty(), "{:?}", r.rates_per_s);
        assert!(!r.present, "seen by its reports only");
        assert_eq!(r.state, AgentState::Up);
    }

    #[test]
    fn version_and_clock_are_shown_as_given() {
        let mut v = RigView::new();
        v.on_presence("tracker", true, s(0.0));
        v.on_version("tracker", "0.1.0".into());
        v.on_clock("tracker", ClockEstimate { offset_ns: -2_500_000, rtt_ns: 400_000, at_ns: 0 });
        let t = &v.snapshot(s(0.0))[0];
        assert_eq!(t.version.as_deref(), Some("0.1.0"));
        assert_eq!((t.clock_offset_ms, t.clock_rtt_ms), (Some(-2.5), Some(0.4)));
    }
}
