//! The recorder's status on `dexmouse/<rig>/recorder/status` (`RecorderStatus`, JSON): once a second, and at once
//! when it changes. [`due`] decides, with time as an input; [`StatusPublisher`] is the thin part that puts.

use std::time::{Duration, Instant};

use dexmouse_net::recorder_status::{CurrentEpisode, FinishedEpisode, RecorderStatus};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::zenoh::bytes::Encoding;
use dexmouse_net::zenoh::sample::Locality;
use dexmouse_net::{NetError, RigKeys};

use crate::RecorderError;
use crate::episode::Outcome;
use crate::recording::Recorder;

/// The status is published at least this often.
pub const STATUS_INTERVAL: Duration = Duration::from_secs(1);

/// Whether a status is due at `now`: the first one, one that changed from the last published, or the interval
/// since the last.
pub fn due(now: Instant, last: Option<(Instant, &RecorderStatus)>, status: &RecorderStatus) -> bool {
    match last {
        None => true,
        Some((at, last)) => status.changed_from(last) || now.saturating_duration_since(at) >= STATUS_INTERVAL,
    }
}

/// Puts the recorder's status when it is due.
pub(crate) struct StatusPublisher {
    publisher: dexmouse_net::zenoh::pubsub::Publisher<'static>,
    seq: u64,
    last: Option<(Instant, RecorderStatus)>,
    failed: bool,
}

impl StatusPublisher {
    pub(crate) fn declare(session: &dexmouse_net::Session, keys: &RigKeys) -> Result<Self, RecorderError> {
        let key = keys.recorder_status();
        let publisher = session
            .declare_publisher(key.clone())
            .encoding(Encoding::APPLICATION_JSON)
            // The recorder records the rig, not its own status: its own subscriber never receives it.
            .allowed_destination(Locality::Remote)
            .wait()
            .map_err(|source| NetError::Zenoh { context: format!("declaring {key}"), source })?;
        Ok(Self { publisher, seq: 0, last: None, failed: false })
    }

    /// Publishes `status` (its `seq` and `stamp_ns` filled in here) if it is due at `now`; returns the JSON it
    /// published (the recorder records it in the current episode).
    pub(crate) fn tick(&mut self, now: Instant, stamp_ns: u64, mut status: RecorderStatus) -> Option<Vec<u8>> {
        if !due(now, self.last.as_ref().map(|(at, s)| (*at, s)), &status) {
            return None;
        }
        self.seq += 1;
        (status.seq, status.stamp_ns) = (self.seq, stamp_ns);
        // Numbers and strings only: serializing cannot fail.
        let json = serde_json::to_vec(&status).unwrap_or_default();
        match self.publisher.put(json.clone()).wait() {
            Ok(()) => self.failed = false,
            Err(e) if !self.failed => {
                self.failed = true;
                tracing::warn!("publishing the recorder's status failed: {e} (logged once until it works again)");
            }
            Err(_) => {}
        }
        self.last = Some((now, status));
        Some(json)
    }
}

impl Recorder<'_> {
    /// The status now (`seq` and `stamp_ns` are the publisher's to fill).
    pub(crate) fn status(&self, unix_now_ns: u64) -> RecorderStatus {
        let entries = self.dataset.entries();
        let count = |o: Outcome| entries.iter().filter(|e| e.outcome == Some(o)).count() as u64;
        RecorderStatus {
            seq: 0,
            stamp_ns: 0,
            dataset: self.dataset.dir().display().to_string(),
            current: self.current.as_ref().map(|c| CurrentEpisode {
                episode: c.id,
                task: c.task.clone(),
                elapsed_s: unix_now_ns.saturating_sub(c.start_ns) as f64 / 1e9,
                messages: c.sink.messages(),
                gaps: c.sink.streams().values().map(|s| s.gaps).sum(),
                outcome: c.outcome,
                // `glove/state` for the topic `/dexmouse/<rig>/glove/state`.
                silent: c
                    .watch
                    .silent()
                    .iter()
                    .map(|topic| {
                        let key = topic.strip_prefix('/').unwrap_or(topic);
                        self.config.keys.stream(key).unwrap_or(key).to_owned()
                    })
                    .collect(),
            }),
            episodes: entries.len() as u64,
            successes: count(Outcome::Success),
            failures: count(Outcome::Failure),
            last: entries.last().map(|e| FinishedEpisode {
                episode: e.id,
                task: e.task.clone(),
                duration_s: e.duration_s,
                outcome: e.outcome,
            }),
            default_task: self.config.task.clone(),
            hand: self.hand_profile.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(episodes: u64, elapsed_s: Option<f64>) -> RecorderStatus {
        RecorderStatus {
            seq: 0,
            stamp_ns: 0,
            dataset: "d".into(),
            current: elapsed_s.map(|elapsed_s| CurrentEpisode {
                episode: episodes + 1,
                task: "t".into(),
                elapsed_s,
                messages: 0,
                gaps: 0,
                outcome: None,
                silent: vec![],
            }),
            episodes,
            successes: 0,
            failures: 0,
            last: None,
            default_task: "t".into(),
            hand: None,
        }
    }

    #[test]
    fn the_status_goes_out_first_on_every_change_and_else_once_a_second() {
        let t0 = Instant::now();
        let ms = |n| t0 + Duration::from_millis(n);
        let idle = status(0, None);
        assert!(due(t0, None, &idle), "the first one");
        assert!(!due(ms(10), Some((t0, &idle)), &idle));
        assert!(!due(ms(999), Some((t0, &idle)), &idle));
        assert!(due(ms(1000), Some((t0, &idle)), &idle), "a second later");
        let recording = status(0, Some(0.0));
        assert!(due(ms(10), Some((t0, &idle)), &recording), "an episode started: at once");
        assert!(!due(ms(500), Some((t0, &recording)), &status(0, Some(0.5))), "time passing is no change");
        assert!(due(ms(20), Some((t0, &recording)), &status(1, None)), "stopped: at once");
    }
}
