//! Streams that stop arriving during an episode. A stream that has been arriving is *silent* once nothing of it
//! arrived for [`SILENCE_PERIODS`] of its own mean interval, and at least [`SILENCE_FLOOR`]: the recorder then says
//! so at once and once (a warning, its status and its health), and again when the stream resumes. The episode's
//! index line says, per stream, the silences it came back from (a hole in the recording) and, for one still silent
//! when the episode ends, how long before the end it stopped (it did not come back: a link that dropped, an agent
//! that stopped, or a rig shut down before the episode). Sequence gaps cannot tell either: a stream that stops for
//! good, or whose publisher restarts its count, leaves no gap.
//!
//! Time is an input: every call takes the recorder's clock in ns (a sample's receive stamp, the MCAP log time), so
//! the decisions are unit-tested with simulated time.

use std::borrow::Borrow;
use std::collections::BTreeMap;

/// A stream is watched once this many of its messages arrived in the episode (its rate is known).
pub const WATCH_AFTER: u64 = 10;

/// Silent after this many of the stream's mean interval without a message ...
pub const SILENCE_PERIODS: u64 = 10;

/// ... and never sooner than this, ns (a busy machine's stall, Zenoh's batching of a slow link).
pub const SILENCE_FLOOR_NS: u64 = 1_000_000_000;

/// [`SILENCE_FLOOR_NS`] as a duration, for documents and messages.
pub const SILENCE_FLOOR: std::time::Duration = std::time::Duration::from_nanos(SILENCE_FLOOR_NS);

/// What the watch has to say of stream `K` (a topic's name; a channel's id in `dexmouse inspect`).
#[derive(Debug, Clone, PartialEq)]
pub enum WatchEvent<K = String> {
    /// `topic` has been silent since `last_ns` (its last message), which it used to arrive at `rate_hz`.
    Silent {
        /// The stream.
        topic: K,
        /// Its last message, ns.
        last_ns: u64,
        /// The rate it arrived at, Hz.
        rate_hz: f64,
    },
    /// `topic` arrived again after `silent_ns` without a message.
    Resumed {
        /// The stream.
        topic: K,
        /// How long it was silent (from its last message before this one to this one), ns.
        silent_ns: u64,
    },
}

/// One stream's silences in an episode.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Silences {
    /// How many times it went silent and came back.
    pub count: u64,
    /// The time those lasted, from the message before each to the one after it, ns.
    pub total_ns: u64,
    /// For a stream silent at the episode's end: from its last message to the end, ns (else 0).
    pub ended_early_ns: u64,
}

#[derive(Debug, Default)]
struct Stream {
    count: u64,
    last_ns: u64,
    /// The intervals between its messages, except those that ended a silence: its rate.
    interval_sum_ns: u64,
    intervals: u64,
    silent: bool,
    silences: Silences,
}

impl Stream {
    /// How long without a message makes it silent, once its rate is known.
    fn threshold_ns(&self) -> Option<u64> {
        (self.count >= WATCH_AFTER && self.intervals > 0)
            .then(|| (self.interval_sum_ns / self.intervals).saturating_mul(SILENCE_PERIODS).max(SILENCE_FLOOR_NS))
    }
}

/// The watch over one episode's streams.
#[derive(Debug)]
pub struct StreamWatch<K = String> {
    streams: BTreeMap<K, Stream>,
}

impl<K> Default for StreamWatch<K> {
    fn default() -> Self {
        Self { streams: BTreeMap::new() }
    }
}

impl<K: Ord + Clone> StreamWatch<K> {
    /// A message of `topic` arrived at `now_ns`; `Resumed` if the stream had been silent.
    pub fn saw<Q>(&mut self, topic: &Q, now_ns: u64) -> Option<WatchEvent<K>>
    where
        K: Borrow<Q>,
        Q: Ord + ToOwned<Owned = K> + ?Sized,
    {
        if !self.streams.contains_key(topic) {
            self.streams.insert(topic.to_owned(), Stream::default());
        }
        let s = self.streams.get_mut(topic)?;
        let interval_ns = now_ns.saturating_sub(s.last_ns);
        let first = s.count == 0;
        (s.count, s.last_ns) = (s.count + 1, now_ns.max(s.last_ns));
        if first {
            return None;
        }
        if s.silent {
            s.silent = false;
            s.silences.count += 1;
            s.silences.total_ns += interval_ns;
            return Some(WatchEvent::Resumed { topic: topic.to_owned(), silent_ns: interval_ns });
        }
        // A pause past the threshold that no poll saw (the recorder was busy) is a silence all the same.
        if s.threshold_ns().is_some_and(|t| interval_ns >= t) {
            s.silences.count += 1;
            s.silences.total_ns += interval_ns;
            return Some(WatchEvent::Resumed { topic: topic.to_owned(), silent_ns: interval_ns });
        }
        s.interval_sum_ns += interval_ns;
        s.intervals += 1;
        None
    }

    /// The streams that went silent by `now_ns` since the last poll.
    pub fn poll(&mut self, now_ns: u64) -> Vec<WatchEvent<K>> {
        let mut events = Vec::new();
        for (topic, s) in &mut self.streams {
            let Some(threshold_ns) = s.threshold_ns() else { continue };
            if !s.silent && now_ns.saturating_sub(s.last_ns) >= threshold_ns {
                s.silent = true;
                let rate_hz = 1e9 * s.intervals as f64 / s.interval_sum_ns.max(1) as f64;
                events.push(WatchEvent::Silent { topic: topic.clone(), last_ns: s.last_ns, rate_hz });
            }
        }
        events
    }

    /// The streams silent now (as the last poll found them), in name order.
    pub fn silent(&self) -> Vec<K> {
        self.streams.iter().filter(|(_, s)| s.silent).map(|(t, _)| t.clone()).collect()
    }

    /// Silences streams came back from so far, over every stream.
    pub fn silences(&self) -> u64 {
        self.streams.values().map(|s| s.silences.count).sum()
    }

    /// Each stream's silences when the episode ends at `end_ns` (after a last [`poll`](Self::poll) at `end_ns`:
    /// a stream silent then ended early); streams that were never silent are left out.
    pub fn finish(&mut self, end_ns: u64) -> BTreeMap<K, Silences> {
        self.poll(end_ns);
        let mut out = BTreeMap::new();
        for (topic, s) in &self.streams {
            let mut silences = s.silences;
            if s.silent {
                silences.ended_early_ns = end_ns.saturating_sub(s.last_ns);
            }
            if silences.count > 0 || silences.ended_early_ns > 0 {
                out.insert(topic.clone(), silences);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const T0: u64 = 1_765_000_000_000_000_000;

    /// `n` messages of `topic` every `every_ms`, the first at `from_ns`; returns the last one's time.
    fn feed(w: &mut StreamWatch, topic: &str, from_ns: u64, every_ms: u64, n: u64) -> u64 {
        for i in 0..n {
            assert_eq!(w.saw(topic, from_ns + i * every_ms * MS), None, "{topic} message {i} is no news");
        }
        from_ns + (n - 1) * every_ms * MS
    }

    #[test]
    fn a_stream_that_stops_is_silent_once_after_ten_intervals_and_no_sooner_than_a_second() {
        let mut w = StreamWatch::<String>::default();
        let glove = feed(&mut w, "/glove", T0, 10, 100); // 100 Hz: silent after 1 s (the floor).
        let hand = feed(&mut w, "/hand", T0, 200, 20); // 5 Hz: after 2 s.
        assert_eq!(w.poll(glove + 999 * MS), vec![]);
        assert_eq!(
            w.poll(glove + 1000 * MS),
            vec![WatchEvent::Silent { topic: "/glove".into(), last_ns: glove, rate_hz: 100.0 }]
        );
        assert_eq!(w.poll(glove + 1500 * MS), vec![], "said once");
        assert_eq!(w.silent(), ["/glove"]);
        assert_eq!(w.poll(hand + 1999 * MS), vec![]);
        assert_eq!(
            w.poll(hand + 2000 * MS),
            vec![WatchEvent::Silent { topic: "/hand".into(), last_ns: hand, rate_hz: 5.0 }]
        );
        assert_eq!((w.silent(), w.silences()), (vec!["/glove".to_owned(), "/hand".to_owned()], 0), "none came back");
    }

    #[test]
    fn a_stream_is_watched_only_once_its_rate_is_known() {
        let mut w = StreamWatch::<String>::default();
        let last = feed(&mut w, "/mode", T0, 10, WATCH_AFTER - 1);
        assert_eq!(w.poll(last + 60_000 * MS), vec![], "nine messages say no rate");
        let mut w = StreamWatch::<String>::default();
        let last = feed(&mut w, "/mode", T0, 10, WATCH_AFTER);
        assert_eq!(w.poll(last + 1000 * MS).len(), 1);
    }

    #[test]
    fn a_resumed_stream_says_how_long_it_was_silent_and_its_rate_is_not_spoilt_by_the_pause() {
        let mut w = StreamWatch::<String>::default();
        let last = feed(&mut w, "/glove", T0, 10, 50);
        assert_eq!(w.poll(last + 1200 * MS).len(), 1);
        let back = last + 4000 * MS;
        assert_eq!(w.saw("/glove", back), Some(WatchEvent::Resumed { topic: "/glove".into(), silent_ns: 4000 * MS }));
        assert!(w.silent().is_empty());
        // The 4 s pause is not an interval of its rate: 1 s of silence is again enough.
        let last = feed(&mut w, "/glove", back + 10 * MS, 10, 20);
        assert_eq!(w.poll(last + 999 * MS), vec![]);
        assert_eq!(w.poll(last + 1000 * MS).len(), 1);
        let end = last + 2500 * MS;
        assert_eq!(w.finish(end)["/glove"], Silences { count: 1, total_ns: 4000 * MS, ended_early_ns: 2500 * MS });
    }

    #[test]
    fn a_pause_no_poll_saw_is_a_silence_all_the_same_and_a_steady_stream_has_none() {
        let mut w = StreamWatch::<String>::default();
        let last = feed(&mut w, "/glove", T0, 10, 50);
        feed(&mut w, "/hand", T0, 10, 350); // On through the glove's pause.
        assert_eq!(
            w.saw("/glove", last + 3000 * MS),
            Some(WatchEvent::Resumed { topic: "/glove".into(), silent_ns: 3000 * MS })
        );
        let finished = w.finish(last + 3000 * MS);
        assert_eq!(finished["/glove"], Silences { count: 1, total_ns: 3000 * MS, ended_early_ns: 0 });
        assert!(!finished.contains_key("/hand"), "{finished:?}");
    }

    #[test]
    fn a_stream_that_stopped_before_the_end_ended_early_and_its_last_silence_is_found_at_the_end() {
        let mut w = StreamWatch::<String>::default();
        let glove = feed(&mut w, "/glove", T0, 10, 100);
        let hand = feed(&mut w, "/hand", T0, 10, 200);
        // No poll saw the glove stop: finishing looks once more.
        let end = glove + 1500 * MS;
        let finished = w.finish(end);
        assert_eq!(finished["/glove"], Silences { count: 0, total_ns: 0, ended_early_ns: 1500 * MS });
        assert!(!finished.contains_key("/hand"), "the hand's last came {} ms before the end", (end - hand) / MS);
    }

    #[test]
    fn a_stamp_from_the_past_is_no_pause_and_no_panic() {
        let mut w = StreamWatch::<String>::default();
        let last = feed(&mut w, "/glove", T0, 10, 50);
        assert_eq!(w.saw("/glove", last - 500 * MS), None);
        assert_eq!(w.poll(last + 999 * MS), vec![], "the newest stamp counts");
        assert_eq!(w.poll(0), vec![]);
    }
}
