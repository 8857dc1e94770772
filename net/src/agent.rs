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

    /// Publishes a health report if one is due (once a second); `counters` is only called then.
    pub fn health(&mut self, now: Instant, link: LinkState, counters: impl FnOnce() -> Vec<(String, u64)>) -> bool {
        self.health.tick(now, link, counters)
    }

    /// Adds what the scaffold published to `stats` and undeclares everything.
    pub fn finish(self, stats: &mut AgentStats) {
        let (key, count) = self.health.published();
        stats.published.insert(key, count);
    }
}
