//! Counters, latency histograms, the health report and the stats file.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use dexmouse_protocol::net::{Health, LinkState};
use serde::{Deserialize, Serialize};

use crate::typed::{Qos, TypedPublisher};
use crate::{NetError, RigKeys};

/// A latency histogram with fixed memory: 1 µs buckets to 2 ms, 10 µs to 20 ms, 100 µs to 200 ms, then one
/// overflow bucket. Recording is O(1); percentiles are exact to the bucket width.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: Vec<u64>,
    count: u64,
    max_us: u64,
}

const FINE: u64 = 2_000;
const MEDIUM: u64 = 20_000;
const COARSE: u64 = 200_000;
const BUCKETS: usize = (FINE + (MEDIUM - FINE) / 10 + (COARSE - MEDIUM) / 100 + 1) as usize;

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { buckets: vec![0; BUCKETS], count: 0, max_us: 0 }
    }
}

impl LatencyHistogram {
    fn bucket(us: u64) -> usize {
        (if us < FINE {
            us
        } else if us < MEDIUM {
            FINE + (us - FINE) / 10
        } else if us < COARSE {
            FINE + (MEDIUM - FINE) / 10 + (us - MEDIUM) / 100
        } else {
            BUCKETS as u64 - 1
        }) as usize
    }

    fn bucket_floor_us(b: usize) -> u64 {
        let b = b as u64;
        let medium_start = FINE;
        let coarse_start = FINE + (MEDIUM - FINE) / 10;
        if b < medium_start {
            b
        } else if b < coarse_start {
            FINE + (b - medium_start) * 10
        } else {
            MEDIUM + (b - coarse_start) * 100
        }
    }

    /// Records one latency in microseconds.
    pub fn record_us(&mut self, us: u64) {
        self.buckets[Self::bucket(us)] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Records the latency from `from_ns` to `to_ns` (both Unix-epoch ns); a negative span (clocks disagree)
    /// records as 0.
    pub fn record_span_ns(&mut self, from_ns: u64, to_ns: u64) {
        self.record_us(to_ns.saturating_sub(from_ns) / 1000);
    }

    /// How many latencies were recorded.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The `q`-quantile (0..=1) in microseconds (the lower edge of its bucket), or `None` when empty.
    pub fn quantile_us(&self, q: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (b, &n) in self.buckets.iter().enumerate() {
            seen += n;
            if seen >= rank {
                return Some(if b == BUCKETS - 1 { self.max_us } else { Self::bucket_floor_us(b) });
            }
        }
        Some(self.max_us)
    }

    /// p50, p90, p99 and max.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.count,
            p50_us: self.quantile_us(0.5).unwrap_or(0),
            p90_us: self.quantile_us(0.9).unwrap_or(0),
            p99_us: self.quantile_us(0.99).unwrap_or(0),
            max_us: self.max_us,
        }
    }
}

/// Percentiles of a [`LatencyHistogram`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LatencySummary {
    /// Samples recorded.
    pub count: u64,
    /// Median, µs.
    pub p50_us: u64,
    /// 90th percentile, µs.
    pub p90_us: u64,
    /// 99th percentile, µs.
    pub p99_us: u64,
    /// Largest, µs.
    pub max_us: u64,
}

/// What an agent writes to its stats file when it stops (`--stats FILE`): everything the demo summarises.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct AgentStats {
    /// The agent's role.
    pub agent: String,
    /// Monotonic counters by name.
    pub counters: BTreeMap<String, u64>,
    /// Latency summaries by name.
    pub latency: BTreeMap<String, LatencySummary>,
    /// Gauges and extremes by name (e.g. the largest penetration).
    pub values: BTreeMap<String, f64>,
    /// Messages published, by key.
    pub published: BTreeMap<String, u64>,
    /// Facts worth reporting as text, by name (e.g. the recording's path).
    pub notes: BTreeMap<String, String>,
    /// Peak resident memory of the process, in MiB (from `/proc/self/status`, `VmHWM`).
    pub peak_rss_mb: f64,
}

impl AgentStats {
    /// Empty stats for `agent`.
    pub fn new(agent: &str) -> Self {
        Self { agent: agent.to_owned(), ..Self::default() }
    }

    /// Fills in the peak RSS and writes the stats as JSON to `path`.
    pub fn write(mut self, path: &Path) -> Result<(), NetError> {
        self.peak_rss_mb = peak_rss_mb().unwrap_or(0.0);
        let json = serde_json::to_vec_pretty(&self).unwrap_or_default();
        std::fs::write(path, json).map_err(|source| NetError::Io { path: path.display().to_string(), source })
    }

    /// Reads a stats file.
    pub fn read(path: &Path) -> Result<Self, NetError> {
        let bytes = std::fs::read(path).map_err(|source| NetError::Io { path: path.display().to_string(), source })?;
        serde_json::from_slice(&bytes).map_err(|e| NetError::Io {
            path: path.display().to_string(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        })
    }
}

/// The process's peak resident set size in MiB, where the OS reports it (Linux).
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Publishes an agent's [`Health`] on `dexmouse/<rig>/health/<agent>` at most once a second.
pub struct HealthReporter {
    publisher: TypedPublisher<Health>,
    agent: String,
    started: Instant,
    last: Option<Instant>,
}

impl HealthReporter {
    /// The period between reports.
    pub const PERIOD: Duration = Duration::from_secs(1);

    /// Declares the health publisher of `agent` on `keys`' rig.
    pub fn new(session: &zenoh::Session, keys: &RigKeys, agent: &str) -> Result<Self, NetError> {
        Ok(Self {
            publisher: TypedPublisher::declare(session, &keys.health(agent), Qos::Telemetry)?,
            agent: agent.to_owned(),
            started: Instant::now(),
            last: None,
        })
    }

    /// Publishes a report if a period has passed since the last one (or none was sent); `counters` is only
    /// called when a report is due. Returns true if it published.
    pub fn tick(&mut self, now: Instant, link: LinkState, counters: impl FnOnce() -> Vec<(String, u64)>) -> bool {
        if self.last.is_some_and(|t| now.duration_since(t) < Self::PERIOD) {
            return false;
        }
        self.last = Some(now);
        let health = Health {
            header: self.publisher.next_header(crate::unix_now_ns()),
            agent: self.agent.clone(),
            link,
            uptime_s: now.duration_since(self.started).as_secs_f64(),
            counters: counters(),
        };
        if let Err(e) = self.publisher.put(&health) {
            tracing::debug!("health report not sent: {e}");
        }
        true
    }

    /// Reports published, by key.
    pub fn published(&self) -> (String, u64) {
        (self.publisher.key(), self.publisher.sequenced())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_exact_to_the_bucket() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.5), None);
        for us in 1..=1000 {
            h.record_us(us);
        }
        assert_eq!(h.quantile_us(0.5), Some(500));
        assert_eq!(h.quantile_us(0.99), Some(990));
        assert_eq!(h.quantile_us(1.0), Some(1000));
        h.record_us(15_555);
        h.record_us(150_555);
        h.record_us(5_000_000);
        assert_eq!(h.quantile_us(1.0), Some(5_000_000));
        assert_eq!(h.summary().max_us, 5_000_000);
        let mut h = LatencyHistogram::default();
        h.record_us(15_555);
        assert_eq!(h.quantile_us(0.5), Some(15_550));
        let mut h = LatencyHistogram::default();
        h.record_us(150_555);
        assert_eq!(h.quantile_us(0.5), Some(150_500));
        h.record_span_ns(10, 5);
        assert_eq!(h.quantile_us(0.0), Some(0));
    }

    #[test]
    fn stats_round_trip_through_a_file() {
        let dir = std::env::temp_dir().join(format!("dexmouse-stats-{}", std::process::id()));
        let mut s = AgentStats::new("edge");
        s.counters.insert("frames".into(), 3);
        s.clone().write(&dir).unwrap();
        let back = AgentStats::read(&dir).unwrap();
        assert_eq!(back.counters, s.counters);
        assert!(back.peak_rss_mb > 0.0);
        std::fs::remove_file(&dir).unwrap();
    }
}
