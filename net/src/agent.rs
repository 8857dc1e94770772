//! The scaffold every agent stands on: its health report, its clock responder and its configuration queryable,
//! declared together under the agent's name, and the published counts they add to its stats.
//!
//! An agent's `run(config, session, devices, shutdown)` starts one [`AgentScaffold`], runs its own loop (calling
//! [`AgentScaffold::health`] from it), and hands its stats to [`AgentScaffold::finish`].

use std::time::Instant;

use dexmouse_protocol::net::LinkState;
use serde::Serialize;

use crate::clock::{ClockResponder, StaticReply, serve_clock, serve_static};
use crate::presence::{self, Presence};
use crate::telemetry::{AgentStats, HealthReporter};
use crate::{NetError, RigKeys};

/// An agent's presence on the rig: `health/<agent>` once a second, `clock/<agent>` and `config/<agent>` answered
/// while it lives, and once it has declared everything it answers, its presence token `presence/<agent>`
/// ([`AgentScaffold::announce`]).
pub struct AgentScaffold {
    name: &'static str,
    keys: RigKeys,
    health: HealthReporter,
    _clock: ClockResponder,
    _config: StaticReply,
    presence: Option<Presence>,
    _links: zenoh::session::LinkEventsListener<()>,
}

impl AgentScaffold {
    /// Declares `name`'s health publisher, clock responder and configuration queryable (answering `description`
    /// as JSON) on `keys`' rig.
    pub fn start(
        session: &zenoh::Session,
        keys: &RigKeys,
        name: &'static str,
        description: &impl Serialize,
    ) -> Result<Self, NetError> {
        let described = serde_json::to_vec(description)
            .map_err(|e| NetError::Config(format!("describing the {name} agent's configuration: {e}")))?;
        Ok(Self {
            name,
            keys: keys.clone(),
            health: HealthReporter::new(session, keys, name)?,
            _clock: serve_clock(session, keys, name)?,
            _config: serve_static(session, &keys.config(name), described)?,
            presence: None,
            _links: log_links(session, name)?,
        })
    }

    /// Declares the agent's presence token: call it once the agent has declared every queryable it answers, since
    /// clients ask as soon as they see the token ([`crate::presence::ask_agent`]). A second call does nothing.
    pub fn announce(&mut self, session: &zenoh::Session) -> Result<(), NetError> {
        if self.presence.is_none() {
            self.presence = Some(presence::declare(session, &self.keys, self.name)?);
        }
        Ok(())
    }

    /// The agent's name.
    pub fn name(&self) -> &'static str {
        self.name
    }

    /// Whether a health report is due at `now` (once a second): a caller that gathers the counters under a lock
    /// a callback takes asks first, gathers them, releases the lock and then calls [`Self::health`], so that the
    /// put never runs under the lock.
    pub fn health_due(&self, now: Instant) -> bool {
        self.health.is_due(now)
    }

    /// Publishes a health report if one is due (once a second); `counters` is only called then. With it, handshakes
    /// refused since the last report are logged, once per new reason, and from the first on the report carries
    /// their count as `refused_handshakes` ([`crate::refusals`]).
    pub fn health(&mut self, now: Instant, link: LinkState, counters: impl FnOnce() -> Vec<(String, u64)>) -> bool {
        let agent = self.name;
        self.health.tick(now, link, || {
            let total = crate::refusals::log_new(agent);
            let mut c = counters();
            if total > 0 {
                c.push(("refused_handshakes".to_owned(), total));
            }
            c
        })
    }

    /// Adds what the scaffold published to `stats` and undeclares everything.
    pub fn finish(self, stats: &mut AgentStats) {
        let (key, count) = self.health.published();
        stats.published.insert(key, count);
    }
}

/// Logs every link to another Zenoh node as it opens and closes, once each, naming the peer: its address, the
/// protocol (a stream link, or a datagram link that the best-effort streams take) and, on a paired rig, the common
/// name of its certificate (`<role>.<rig>`), so a machine that connected with a role the policy does not allow what
/// it tries is named in the log (what it is denied, Zenoh drops without a word). A peer refused at the TLS handshake
/// (no certificate of the rig's authority) never becomes a link: [`crate::refusals`] counts those.
fn log_links(
    session: &zenoh::Session,
    agent: &'static str,
) -> Result<zenoh::session::LinkEventsListener<()>, NetError> {
    use zenoh::Wait;
    use zenoh::sample::SampleKind;
    session
        .info()
        .link_events_listener()
        .callback(move |event| {
            let link = event.link();
            let kind = if link.is_streamed() { "stream" } else { "datagram" };
            let who = link.auth_identifier().map(|cn| format!(", certificate {cn}")).unwrap_or_default();
            match event.kind() {
                SampleKind::Put => {
                    tracing::info!("{agent}: {kind} link up to {} (peer {}{who})", link.dst(), link.zid())
                }
                SampleKind::Delete => {
                    tracing::info!("{agent}: {kind} link down to {} (peer {}{who})", link.dst(), link.zid())
                }
            }
        })
        .wait()
        .map_err(NetError::zenoh("listening for link events"))
}
