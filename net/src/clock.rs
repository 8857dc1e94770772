//! Clock alignment across machines, NTP style.
//!
//! Every agent answers probes on `dexmouse/<rig>/clock/<agent>` ([`ClockResponder`]): it stamps a request's arrival
//! (t2) and its reply's departure (t3) on its own clock. A prober (the recorder) stamps the send (t1) and the
//! arrival of the reply (t4) on its clock and estimates, for the agent, the offset
//! `θ = ((t2 − t1) + (t3 − t4)) / 2` (agent clock minus prober clock) and the round trip `δ = (t4 − t1) − (t3 − t2)`.
//! The estimate with the smallest round trip of several is the best: its error is at most `δ / 2`.

use std::sync::OnceLock;
use std::time::Duration;

use dexmouse_protocol::codec::{decode, encode_to_vec};
use dexmouse_protocol::net::{ClockReply, ClockRequest};
use zenoh::Wait;

use crate::{NetError, RigKeys, unix_now_ns};

/// The environment variable that shifts this process's clock by a signed number of nanoseconds (for tests of
/// clock alignment, as `libfaketime` would).
pub const CLOCK_OFFSET_ENV: &str = "DEXMOUSE_CLOCK_OFFSET_NS";

/// The injected clock offset in ns (0 unless [`CLOCK_OFFSET_ENV`] is set to an integer).
pub fn injected_offset_ns() -> i64 {
    static OFFSET: OnceLock<i64> = OnceLock::new();
    *OFFSET.get_or_init(|| std::env::var(CLOCK_OFFSET_ENV).ok().and_then(|v| v.trim().parse().ok()).unwrap_or(0))
}

/// Answers clock probes for one agent while it lives.
pub struct ClockResponder {
    _queryable: zenoh::query::Queryable<()>,
}

/// Declares the clock queryable of `agent` on `keys`' rig.
pub fn serve_clock(session: &zenoh::Session, keys: &RigKeys, agent: &str) -> Result<ClockResponder, NetError> {
    let key = keys.clock(agent);
    let own = key.clone();
    let queryable = session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let t2_ns = unix_now_ns();
            let Some(request) = query.payload().and_then(|p| decode::<ClockRequest>(&p.to_bytes()).ok()) else {
                return;
            };
            let reply = ClockReply { t1_ns: request.t1_ns, t2_ns, t3_ns: unix_now_ns() };
            // Answer on our own key, not the query's (which may be a wildcard): the key names the agent.
            let _ = query.reply(own.clone(), encode_to_vec(&reply)).wait();
        })
        .wait()
        .map_err(NetError::zenoh(format!("declaring the clock queryable {key}")))?;
    Ok(ClockResponder { _queryable: queryable })
}

/// One estimate of an agent's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ClockEstimate {
    /// The agent's clock minus the prober's, ns.
    pub offset_ns: i64,
    /// The probe's round trip, excluding the agent's own processing, ns.
    pub rtt_ns: u64,
    /// When the estimate was made, on the prober's clock, ns since the Unix epoch.
    pub at_ns: u64,
}

impl ClockEstimate {
    /// The estimate from NTP's four timestamps.
    pub fn from_timestamps(t1_ns: u64, t2_ns: u64, t3_ns: u64, t4_ns: u64) -> Self {
        let (t1, t2, t3, t4) = (i128::from(t1_ns), i128::from(t2_ns), i128::from(t3_ns), i128::from(t4_ns));
        let offset = ((t2 - t1) + (t3 - t4)) / 2;
        let rtt = ((t4 - t1) - (t3 - t2)).max(0);
        Self { offset_ns: offset as i64, rtt_ns: rtt as u64, at_ns: t4_ns }
    }

    /// A time on the agent's clock, on the prober's.
    pub fn to_local_ns(&self, agent_ns: u64) -> u64 {
        agent_ns.saturating_add_signed(-self.offset_ns)
    }
}

/// Probes `key` `samples` times and keeps the estimate with the smallest round trip; `None` if nothing answered
/// within `timeout` per probe.
pub fn probe(
    session: &zenoh::Session,
    key: &str,
    samples: usize,
    timeout: Duration,
) -> Result<Option<ClockEstimate>, NetError> {
    let mut best: Option<ClockEstimate> = None;
    for _ in 0..samples {
        let t1_ns = unix_now_ns();
        let replies = session
            .get(key)
            .payload(encode_to_vec(&ClockRequest { t1_ns }))
            .timeout(timeout)
            .wait()
            .map_err(NetError::zenoh(format!("probing the clock at {key}")))?;
        while let Ok(reply) = replies.recv() {
            let t4_ns = unix_now_ns();
            let Ok(sample) = reply.result() else { continue };
            let Ok(r) = decode::<ClockReply>(&sample.payload().to_bytes()) else { continue };
            if r.t1_ns != t1_ns {
                continue;
            }
            let e = ClockEstimate::from_timestamps(r.t1_ns, r.t2_ns, r.t3_ns, t4_ns);
            if best.is_none_or(|b| e.rtt_ns < b.rtt_ns) {
                best = Some(e);
            }
        }
    }
    Ok(best)
}

/// Probes every agent of `keys`' rig at once (`dexmouse/<rig>/clock/*`), `samples` times, and keeps for each
/// agent the estimate with the smallest round trip.
pub fn probe_all(
    session: &zenoh::Session,
    keys: &RigKeys,
    samples: usize,
    timeout: Duration,
) -> Result<std::collections::BTreeMap<String, ClockEstimate>, NetError> {
    let mut best = std::collections::BTreeMap::<String, ClockEstimate>::new();
    let prefix = keys.clock("");
    for _ in 0..samples {
        let t1_ns = unix_now_ns();
        let replies = session
            .get(keys.clock("*"))
            .payload(encode_to_vec(&ClockRequest { t1_ns }))
            .timeout(timeout)
            .wait()
            .map_err(NetError::zenoh("probing the rig's clocks"))?;
        while let Ok(reply) = replies.recv() {
            let t4_ns = unix_now_ns();
            let Ok(sample) = reply.result() else { continue };
            let Some(agent) = sample.key_expr().as_str().strip_prefix(prefix.as_str()) else { continue };
            let Ok(r) = decode::<ClockReply>(&sample.payload().to_bytes()) else { continue };
            if r.t1_ns != t1_ns {
                continue;
            }
            let e = ClockEstimate::from_timestamps(r.t1_ns, r.t2_ns, r.t3_ns, t4_ns);
            let slot = best.entry(agent.to_owned()).or_insert(e);
            if e.rtt_ns < slot.rtt_ns {
                *slot = e;
            }
        }
    }
    Ok(best)
}

/// The timeouts of a question asked again until it is answered (the hand's `hand/info`): each unanswered attempt
/// waits twice as long as the one before, from `first` up to `max`. A fixed timeout drops every answer that comes
/// later than it and asks anew: on a busy machine whose answers all took longer (a stress run's recorder asked for
/// the hand's names every 250 ms for a whole episode, each answer came just after its 200 ms, and the episode's
/// hand joints were recorded unnamed) it is never answered.
#[derive(Debug, Clone)]
pub struct GrowingTimeout {
    next: Duration,
    max: Duration,
}

impl GrowingTimeout {
    /// Timeouts from `first`, doubling, up to `max`.
    pub fn new(first: Duration, max: Duration) -> Self {
        Self { next: first.min(max), max }
    }

    /// The timeout for this attempt; the next one waits twice as long (at most `max`).
    pub fn next_timeout(&mut self) -> Duration {
        let t = self.next;
        self.next = (t * 2).min(self.max);
        t
    }
}

/// Answers queries on `key` with fixed bytes (an agent's configuration, a hand's description) while it lives.
pub struct StaticReply {
    _queryable: zenoh::query::Queryable<()>,
}

/// Declares a queryable on `key` that answers every query with `payload`.
pub fn serve_static(session: &zenoh::Session, key: &str, payload: Vec<u8>) -> Result<StaticReply, NetError> {
    let own = key.to_owned();
    let queryable = session
        .declare_queryable(key.to_owned())
        .callback(move |query| {
            let _ = query.reply(own.clone(), payload.clone()).wait();
        })
        .wait()
        .map_err(NetError::zenoh(format!("declaring the queryable {key}")))?;
    Ok(StaticReply { _queryable: queryable })
}

/// Asks `selector` and returns every answer as (key, bytes), waiting at most `timeout`.
pub fn query_all(
    session: &zenoh::Session,
    selector: &str,
    timeout: Duration,
) -> Result<Vec<(String, Vec<u8>)>, NetError> {
    let replies =
        session.get(selector).timeout(timeout).wait().map_err(NetError::zenoh(format!("querying {selector}")))?;
    let mut out = Vec::new();
    while let Ok(reply) = replies.recv() {
        if let Ok(sample) = reply.result() {
            out.push((sample.key_expr().as_str().to_owned(), sample.payload().to_bytes().into_owned()));
        }
    }
    Ok(out)
}

/// Why [`ask`] got no answer it could use.
#[derive(Debug, thiserror::Error)]
pub enum AskError {
    /// Nothing answered within the timeout.
    #[error("no {who} answered on {key} within {timeout:?}")]
    NoReply {
        /// Who was asked (`recorder`, `robot agent`).
        who: String,
        /// The key asked.
        key: String,
        /// How long it waited.
        timeout: Duration,
    },
    /// The agent to ask is not up: its presence token did not appear within the timeout.
    #[error(
        "no {agent} is up on rig {rig:?} (waited {timeout:?}: {why}); is it running, and is this machine connected to \
         the rig (--connect, --rig-dir)?"
    )]
    Absent {
        /// The agent (`recorder`, `robot`).
        agent: String,
        /// The rig.
        rig: String,
        /// How long it waited.
        timeout: Duration,
        /// What was seen instead.
        why: String,
    },
    /// The agent is up, but every query came back at once with no answer: its queryable is not there, or this
    /// machine may not ask it (the rig's access policy drops a query it denies without a word).
    #[error(
        "the {who} is up but nothing answered on {key} for {waited:?}: it does not serve it, or this machine's role \
         may not ask it (the rig's access policy)"
    )]
    Unanswered {
        /// Who was asked.
        who: String,
        /// The key asked.
        key: String,
        /// How long it kept asking.
        waited: Duration,
    },
    /// The answerer refused, with this reason (its error reply, as text).
    #[error("{0}")]
    Refused(String),
    /// The answer is not the JSON of the expected type.
    #[error("the {who}'s answer on {key} does not decode: {source}")]
    Decode {
        /// Who answered.
        who: String,
        /// The key asked.
        key: String,
        /// Why it does not decode.
        #[source]
        source: serde_json::Error,
    },
    /// Zenoh could not send the query.
    #[error("asking the {who} on {key}: {source}")]
    Zenoh {
        /// Who was asked.
        who: String,
        /// The key asked.
        key: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
}

/// Sends one query to `key` (with `payload`, if any) and decodes the first answer as JSON of `T`; an error reply
/// is [`AskError::Refused`] with its text. `who` names the answerer in the errors ("no {who} answered on KEY
/// within ...").
pub fn ask<T: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    payload: Option<Vec<u8>>,
    timeout: Duration,
    who: &str,
) -> Result<T, AskError> {
    let mut get = session.get(key).timeout(timeout);
    if let Some(p) = payload {
        get = get.payload(p);
    }
    let replies = get.wait().map_err(|source| AskError::Zenoh { who: who.to_owned(), key: key.to_owned(), source })?;
    match replies.recv_timeout(timeout) {
        Ok(Some(reply)) => match reply.result() {
            Ok(sample) => serde_json::from_slice(&sample.payload().to_bytes()).map_err(|source| AskError::Decode {
                who: who.to_owned(),
                key: key.to_owned(),
                source,
            }),
            Err(e) => Err(AskError::Refused(String::from_utf8_lossy(&e.payload().to_bytes()).into_owned())),
        },
        _ => Err(AskError::NoReply { who: who.to_owned(), key: key.to_owned(), timeout }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_question_asked_again_waits_longer_each_time_up_to_the_most() {
        let mut t = GrowingTimeout::new(Duration::from_millis(200), Duration::from_millis(1500));
        let ms: Vec<u128> = (0..6).map(|_| t.next_timeout().as_millis()).collect();
        assert_eq!(ms, [200, 400, 800, 1500, 1500, 1500]);
        let mut small = GrowingTimeout::new(Duration::from_secs(5), Duration::from_secs(1));
        assert_eq!(small.next_timeout(), Duration::from_secs(1), "never longer than the most");
    }

    #[test]
    fn offset_and_round_trip_from_four_timestamps() {
        // The agent's clock is 50 ms ahead; 1 ms each way; 0.2 ms inside the agent.
        let e = ClockEstimate::from_timestamps(1_000_000_000, 1_051_000_000, 1_051_200_000, 1_002_200_000);
        assert_eq!(e.offset_ns, 50_000_000);
        assert_eq!(e.rtt_ns, 2_000_000);
        assert_eq!(e.to_local_ns(1_051_000_000), 1_001_000_000);
        // An asymmetric path errs by half the asymmetry, bounded by half the round trip.
        let e = ClockEstimate::from_timestamps(0, 3_000_000, 3_000_000, 4_000_000);
        assert_eq!((e.offset_ns, e.rtt_ns), (1_000_000, 4_000_000));
    }

    #[test]
    fn ask_decodes_the_answer_or_says_why_not() {
        use crate::contracts::ModeReply;
        use dexmouse_protocol::net::Mode;
        let session = crate::ZenohArgs { no_multicast_scouting: true, ..Default::default() }.open().unwrap();
        let t = Duration::from_secs(2);
        let good = serde_json::to_vec(&ModeReply { mode: Mode::Teleop, previous: Mode::Attached }).unwrap();
        let _good = serve_static(&session, "ask-test/good", good).unwrap();
        let reply: ModeReply = ask(&session, "ask-test/good", None, t, "robot agent").unwrap();
        assert_eq!(reply, ModeReply { mode: Mode::Teleop, previous: Mode::Attached });

        let _bad = serve_static(&session, "ask-test/bad", br#"{"mode":"teleop"}"#.to_vec()).unwrap();
        let e = ask::<ModeReply>(&session, "ask-test/bad", None, t, "robot agent").unwrap_err();
        assert!(matches!(&e, AskError::Decode { key, .. } if key == "ask-test/bad"), "{e}");
        assert!(e.to_string().contains("missing field `previous`"), "{e}");

        let _refuses = session
            .declare_queryable("ask-test/refuses")
            .callback(|q| {
                let _ = q.reply_err("no episode is recording").wait();
            })
            .wait()
            .unwrap();
        let e = ask::<ModeReply>(&session, "ask-test/refuses", None, t, "recorder").unwrap_err();
        assert!(matches!(&e, AskError::Refused(r) if r == "no episode is recording"), "{e}");

        let short = Duration::from_millis(200);
        let e = ask::<ModeReply>(&session, "ask-test/nobody", None, short, "recorder").unwrap_err();
        assert!(matches!(&e, AskError::NoReply { key, timeout, .. } if key == "ask-test/nobody" && *timeout == short));
        assert_eq!(e.to_string(), "no recorder answered on ask-test/nobody within 200ms");
        let _ = session.close().wait();
    }
}
