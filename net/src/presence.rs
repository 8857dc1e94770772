//! Presence: which agents of a rig are up, seen from any machine of the rig.
//!
//! Every agent declares a Zenoh liveliness token on `dexmouse/<rig>/presence/<agent>` once it answers its queries
//! ([`crate::AgentScaffold::announce`], called after the agent declared its last queryable), and the token goes
//! when the agent stops, crashes (its connections close) or is cut off (its lease runs out). Liveliness reaches
//! every peer of the rig like any declaration: directly in a peer mesh (Zenoh's gossip tells a newcomer the other
//! peers' addresses and it connects to them, which takes a moment after it connects to the first) and through the
//! router in a routed rig.
//!
//! So a client never asks before it can be answered: [`ask_agent`] waits for the agent's token first, then asks,
//! and says "not up" apart from "did not answer". [`watch`] reports agents coming and going, with the ones already
//! up reported at once.

use std::time::{Duration, Instant};

use zenoh::Wait;
use zenoh::sample::SampleKind;

use crate::clock::{AskError, ask};
use crate::{NetError, RigKeys};

/// An agent's liveliness token: the agent is present while it is held.
pub struct Presence {
    _token: zenoh::liveliness::LivelinessToken,
}

/// Declares `agent`'s presence on `keys`' rig.
pub fn declare(session: &zenoh::Session, keys: &RigKeys, agent: &str) -> Result<Presence, NetError> {
    let key = keys.presence(agent);
    let token = session
        .liveliness()
        .declare_token(key.clone())
        .wait()
        .map_err(NetError::zenoh(format!("declaring the presence token {key}")))?;
    Ok(Presence { _token: token })
}

/// A change of an agent's presence.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PresenceEvent {
    /// The agent is up (or was already when the watch started).
    Up(String),
    /// The agent went away: stopped, crashed or cut off.
    Down(String),
}

impl PresenceEvent {
    /// The agent it is about.
    pub fn agent(&self) -> &str {
        match self {
            Self::Up(a) | Self::Down(a) => a,
        }
    }
}

/// A running presence watch; dropping it stops the callbacks.
pub struct PresenceWatch {
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// The agent a presence key names (its last segment), if it is one of `keys`' rig.
pub fn agent_of(keys: &RigKeys, key: &str) -> Option<String> {
    let prefix = keys.presence("");
    key.strip_prefix(&prefix).filter(|a| !a.is_empty() && !a.contains('/')).map(str::to_owned)
}

/// Calls `on_change` for every agent of `keys`' rig that comes or goes (`agent`: one agent, or `None` for all);
/// agents already up are reported as [`PresenceEvent::Up`] at once. The callback runs on Zenoh's thread: it must
/// not block.
pub fn watch(
    session: &zenoh::Session,
    keys: &RigKeys,
    agent: Option<&str>,
    on_change: impl Fn(PresenceEvent) + Send + Sync + 'static,
) -> Result<PresenceWatch, NetError> {
    let key = keys.presence(agent.unwrap_or("*"));
    let rig = keys.clone();
    let subscriber = session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample| {
            let Some(agent) = agent_of(&rig, sample.key_expr().as_str()) else { return };
            on_change(match sample.kind() {
                SampleKind::Put => PresenceEvent::Up(agent),
                SampleKind::Delete => PresenceEvent::Down(agent),
            });
        })
        .wait()
        .map_err(NetError::zenoh(format!("watching presence on {key}")))?;
    Ok(PresenceWatch { _subscriber: subscriber })
}

/// Waits until `agent` of `keys`' rig is present, at most `timeout`; returns how long it took.
pub fn wait_for(
    session: &zenoh::Session,
    keys: &RigKeys,
    agent: &str,
    timeout: Duration,
) -> Result<Duration, AskError> {
    let start = Instant::now();
    let (tx, rx) = std::sync::mpsc::channel();
    let wanted = agent.to_owned();
    let _watch = watch(session, keys, Some(agent), move |e| {
        if e == PresenceEvent::Up(wanted.clone()) {
            let _ = tx.send(());
        }
    })
    .map_err(|e| AskError::Absent {
        agent: agent.to_owned(),
        rig: keys.rig().to_owned(),
        timeout,
        why: e.to_string(),
    })?;
    rx.recv_timeout(timeout).map(|()| start.elapsed()).map_err(|_| AskError::Absent {
        agent: agent.to_owned(),
        rig: keys.rig().to_owned(),
        timeout,
        why: format!("no presence token {} appeared", keys.presence(agent)),
    })
}

/// How much earlier than its timeout a query must end to count as ended without an agent: Zenoh ends a query
/// that nobody received (no queryable, or one the access policy denied, which Zenoh answers with an empty final
/// since 1.3) as soon as the routers say so, and one that an agent received with its reply or at the timeout, never
/// before it. The slack only absorbs the timer's own imprecision; on a loaded machine an empty end may take
/// seconds, and it still ended early.
const TIMER_SLACK: Duration = Duration::from_millis(50);

/// How long queries to a present agent may keep coming back empty before their timeout before [`ask_agent`] gives
/// up: its declarations have long arrived by then, so the query is not served, or the access policy denies it.
const UNANSWERED_FOR: Duration = Duration::from_secs(2);

/// What [`ask_agent`] does with a query that came back without an answer after `took`, sent with `budget` to
/// spare, `asking_for` after the first query.
#[derive(Debug, PartialEq, Eq)]
enum Empty {
    /// It ended before its timeout (no agent received it): send it again.
    Again,
    /// It ended before its timeout, and has done so for [`UNANSWERED_FOR`]: unanswered.
    Unanswered,
    /// It ran out its timeout: nothing answered.
    TimedOut,
}

fn after_empty(took: Duration, budget: Duration, asking_for: Duration) -> Empty {
    if took + TIMER_SLACK >= budget {
        Empty::TimedOut
    } else if asking_for >= UNANSWERED_FOR {
        Empty::Unanswered
    } else {
        Empty::Again
    }
}

/// Asks `agent` of `keys`' rig on `selector` as [`ask`] does, once it is present (waiting for it at most
/// `timeout`, then `timeout` for the answer). Right after the token arrives, a peer may not have seen the agent's
/// queryables yet (through a router the declarations travel separately): a query that came back empty before its
/// timeout, so no agent received it, is sent again until one answers or `timeout` runs out; a query an agent
/// received is never sent twice. Queries that keep coming back empty early for `UNANSWERED_FOR` end in
/// [`AskError::Unanswered`]. `who` names the agent in the errors.
pub fn ask_agent<T: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    keys: &RigKeys,
    agent: &str,
    selector: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
    who: &str,
) -> Result<T, AskError> {
    wait_for(session, keys, agent, timeout)?;
    let start = Instant::now();
    let deadline = start + timeout;
    loop {
        let sent = Instant::now();
        let budget = deadline.saturating_duration_since(sent);
        match ask(session, selector, payload.clone(), budget, who) {
            Err(AskError::NoReply { who, key, .. }) => match after_empty(sent.elapsed(), budget, start.elapsed()) {
                Empty::Again => std::thread::sleep(Duration::from_millis(20)),
                Empty::Unanswered => return Err(AskError::Unanswered { who, key, waited: start.elapsed() }),
                Empty::TimedOut => return Err(AskError::NoReply { who, key, timeout }),
            },
            other => return other,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_agent_is_the_last_segment_of_its_rigs_presence_key() {
        let keys = RigKeys::new("lab").unwrap();
        assert_eq!(agent_of(&keys, "dexmouse/lab/presence/robot").as_deref(), Some("robot"));
        assert_eq!(agent_of(&keys, &keys.presence("camera-wrist")).as_deref(), Some("camera-wrist"));
        assert_eq!(agent_of(&keys, "dexmouse/other/presence/robot"), None, "another rig");
        assert_eq!(agent_of(&keys, "dexmouse/lab/presence/"), None);
        assert_eq!(agent_of(&keys, "dexmouse/lab/presence/a/b"), None);
        assert_eq!(agent_of(&keys, "dexmouse/lab/health/robot"), None);
    }

    #[test]
    fn an_empty_end_before_the_timeout_is_sent_again_then_unanswered_however_slow() {
        let ms = Duration::from_millis;
        // At once, or after 3 s on a loaded machine: both ended before their 5 s, so no agent received them.
        assert_eq!(after_empty(ms(2), ms(5000), ms(2)), Empty::Again);
        assert_eq!(after_empty(ms(3000), ms(5000), ms(1900)), Empty::Again);
        assert_eq!(after_empty(ms(3000), ms(5000), ms(3000)), Empty::Unanswered);
        // Ran out its budget (or its timer fired a hair early): an agent had it and said nothing.
        assert_eq!(after_empty(ms(5000), ms(5000), ms(5000)), Empty::TimedOut);
        assert_eq!(after_empty(ms(4990), ms(5000), ms(4990)), Empty::TimedOut);
        assert_eq!(after_empty(ms(900), ms(900), ms(4100)), Empty::TimedOut);
    }
}
