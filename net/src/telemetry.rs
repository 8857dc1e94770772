//! Counters, latency histograms, the health report and the stats file.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use dexmouse_protocol::net::{Health, LinkState};
use serde::{Deserialize, Serialize};

use crate::typed::{Qos, TypedPublisher};
use crate::{NetError, RigKeys};

/// Integer counts in an HDR histogram with 3 significant digits over `0..=high`, and the exact largest value.
#[derive(Debug, Clone)]
struct Counts {
    hist: hdrhistogram::Histogram<u64>,
    max: u64,
}

impl Counts {
    const SIGNIFICANT_DIGITS: u8 = 3;

    fn new(high: u64) -> Self {
        let hist = hdrhistogram::Histogram::new_with_bounds(1, high.max(2), Self::SIGNIFICANT_DIGITS)
            .expect("1 ≤ high/2 and 3 significant digits are valid bounds");
        Self { hist, max: 0 }
    }

    fn record(&mut self, value: u64) {
        self.hist.saturating_record(value);
        self.max = self.max.max(value);
    }

    fn count(&self) -> u64 {
        self.hist.len()
    }

    /// The highest value equivalent to the `q`-quantile's bucket, at most the largest recorded value; the
    /// largest recorded value for the top bucket, where values above `high` are counted.
    fn quantile(&self, q: f64) -> Option<u64> {
        if self.hist.is_empty() {
            return None;
        }
        let v = self.hist.value_at_quantile(q.clamp(0.0, 1.0));
        Some(if v >= self.hist.high() { self.max } else { v.min(self.max) })
    }
}

/// A latency histogram with fixed memory (about 120 KiB): an HDR histogram (`hdrhistogram`) of whole
/// microseconds with 3 significant digits up to [`LatencyHistogram::HIGH_US`], plus the exact largest latency.
///
/// Recording is O(1). A quantile is the highest value of its bucket, capped at the largest recorded latency: exact
/// below 2048 µs, and beyond never below the true value and at most 0.1 % above it. Latencies above `HIGH_US` are
/// counted in the top bucket, which reports the largest.
#[derive(Debug, Clone)]
pub struct LatencyHistogram(Counts);

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self(Counts::new(Self::HIGH_US))
    }
}

impl LatencyHistogram {
    /// The largest latency resolved to 3 significant digits: 10 s.
    pub const HIGH_US: u64 = 10_000_000;

    /// Records one latency in microseconds.
    pub fn record_us(&mut self, us: u64) {
        self.0.record(us);
    }

    /// Records the latency from `from_ns` to `to_ns` (both Unix-epoch ns), in whole µs; a negative span (clocks
    /// disagree) records as 0.
    pub fn record_span_ns(&mut self, from_ns: u64, to_ns: u64) {
        self.record_us(to_ns.saturating_sub(from_ns) / 1000);
    }

    /// How many latencies were recorded.
    pub fn count(&self) -> u64 {
        self.0.count()
    }

    /// Forgets every latency recorded, keeping the memory.
    pub fn reset(&mut self) {
        self.0.hist.reset();
        self.0.max = 0;
    }

    /// The `q`-quantile (0..=1) in microseconds (see the type's accuracy), or `None` when empty.
    pub fn quantile_us(&self, q: f64) -> Option<u64> {
        self.0.quantile(q)
    }

    /// p50, p90, p99 and the exact max.
    pub fn summary(&self) -> LatencySummary {
        LatencySummary {
            count: self.count(),
            p50_us: self.quantile_us(0.5).unwrap_or(0),
            p90_us: self.quantile_us(0.9).unwrap_or(0),
            p99_us: self.quantile_us(0.99).unwrap_or(0),
            max_us: self.0.max,
        }
    }
}

/// Whether a health report's entry `name` is a [`PeriodLatency`]'s (`<name>_p50_us`, `<name>_p99_us`): a value of
/// the last period, not a count, so it has no rate.
pub fn is_period_latency(name: &str) -> bool {
    name.ends_with("_p50_us") || name.ends_with("_p99_us")
}

/// A latency over one health period, for the health report: its median and 99th percentile go in as
/// `<name>_p50_us` and `<name>_p99_us` (nothing when the period saw no sample), then it starts again. A console
/// shows them live; the whole run's histogram stays in the agent's stats.
#[derive(Debug, Clone, Default)]
pub struct PeriodLatency(LatencyHistogram);

impl PeriodLatency {
    /// Records the latency from `from_ns` to `to_ns`, as [`LatencyHistogram::record_span_ns`].
    pub fn record_span_ns(&mut self, from_ns: u64, to_ns: u64) {
        self.0.record_span_ns(from_ns, to_ns);
    }

    /// Appends the period's p50 and p99 to `counters` as `<name>_p50_us`, `<name>_p99_us`, and starts a new period.
    pub fn report_into(&mut self, name: &str, counters: &mut Vec<(String, u64)>) {
        if let (Some(p50), Some(p99)) = (self.0.quantile_us(0.5), self.0.quantile_us(0.99)) {
            counters.push((format!("{name}_p50_us"), p50));
            counters.push((format!("{name}_p99_us"), p99));
        }
        self.0.reset();
    }
}

/// A histogram of non-negative `f64` values (a duration in µs, a distance in mm) with fixed memory: the values
/// are counted as whole multiples of `resolution` in an HDR histogram with 3 significant digits up to `high`,
/// plus the exact largest value.
///
/// A quantile is the highest value of its bucket, capped at the largest recorded value: never below the true value
/// (once rounded to `resolution`), and at most 0.1 % above it. Values above `high` are counted in the top bucket,
/// which reports the largest. Non-finite values are not recorded; negative ones are recorded as 0.
#[derive(Debug, Clone)]
pub struct ValueHistogram {
    counts: Counts,
    resolution: f64,
}

impl ValueHistogram {
    /// A histogram that resolves `resolution` (for example 0.001 to count µs as ns) up to `high` (in the values'
    /// unit); its memory grows with the logarithm of `high / resolution` (about 200 KiB for 10¹⁰).
    ///
    /// # Panics
    /// If `resolution` is not positive and finite, or `high / resolution` is not below 2⁶³.
    pub fn new(resolution: f64, high: f64) -> Self {
        assert!(resolution.is_finite() && resolution > 0.0, "resolution must be positive: {resolution}");
        let high_counts = (high / resolution).ceil();
        assert!(high_counts < 2f64.powi(63), "high / resolution too large: {high_counts}");
        Self { counts: Counts::new(high_counts as u64), resolution }
    }

    /// Records one value (non-finite values are skipped).
    pub fn record(&mut self, value: f64) {
        if value.is_finite() {
            // `as` saturates: negative values count as 0, huge ones as u64::MAX (the top bucket).
            self.counts.record((value / self.resolution).round() as u64);
        }
    }

    /// How many values were recorded.
    pub fn count(&self) -> u64 {
        self.counts.count()
    }

    /// The `q`-quantile (0..=1), or `None` when empty.
    pub fn quantile(&self, q: f64) -> Option<f64> {
        self.counts.quantile(q).map(|n| n as f64 * self.resolution)
    }

    /// The largest recorded value (to `resolution`), or `None` when empty.
    pub fn max(&self) -> Option<f64> {
        (self.count() > 0).then_some(self.counts.max as f64 * self.resolution)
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
    /// CPU time the process used, user and system, all threads, in seconds ([`cpu_time_s`]).
    #[serde(default)]
    pub cpu_s: f64,
}

impl AgentStats {
    /// Empty stats for `agent`.
    pub fn new(agent: &str) -> Self {
        Self { agent: agent.to_owned(), ..Self::default() }
    }

    /// Fills in the peak RSS and the CPU time, and writes the stats as JSON to `path`.
    pub fn write(mut self, path: &Path) -> Result<(), NetError> {
        self.peak_rss_mb = peak_rss_mb().unwrap_or(0.0);
        self.cpu_s = cpu_time_s().unwrap_or(0.0);
        let json = serde_json::to_vec_pretty(&self).unwrap_or_default();
        std::fs::write(path, json).map_err(|source| NetError::Io { path: path.display().to_string(), source })
    }

    /// The counter `name`; a missing one is an error naming the agent and the counter.
    pub fn counter(&self, name: &str) -> Result<u64, MissingStat> {
        self.counters.get(name).copied().ok_or_else(|| self.missing(StatKind::Counter, name))
    }

    /// The value `name`; a missing one is an error naming the agent and the value.
    pub fn value(&self, name: &str) -> Result<f64, MissingStat> {
        self.values.get(name).copied().ok_or_else(|| self.missing(StatKind::Value, name))
    }

    /// The latency summary `name`; a missing one is an error naming the agent and the latency.
    pub fn latency_summary(&self, name: &str) -> Result<LatencySummary, MissingStat> {
        self.latency.get(name).copied().ok_or_else(|| self.missing(StatKind::Latency, name))
    }

    /// The note `name`; a missing one is an error naming the agent and the note.
    pub fn note(&self, name: &str) -> Result<&str, MissingStat> {
        self.notes.get(name).map(String::as_str).ok_or_else(|| self.missing(StatKind::Note, name))
    }

    fn missing(&self, kind: StatKind, name: &str) -> MissingStat {
        MissingStat { agent: self.agent.clone(), kind, name: name.to_owned() }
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

/// Which map of [`AgentStats`] an entry is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatKind {
    /// [`AgentStats::counters`].
    Counter,
    /// [`AgentStats::values`].
    Value,
    /// [`AgentStats::latency`].
    Latency,
    /// [`AgentStats::notes`].
    Note,
}

impl std::fmt::Display for StatKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StatKind::Counter => "counter",
            StatKind::Value => "value",
            StatKind::Latency => "latency",
            StatKind::Note => "note",
        })
    }
}

/// An entry a reader of [`AgentStats`] needs is not there.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the {agent}'s stats have no {kind} {name:?}")]
pub struct MissingStat {
    /// The agent whose stats they are.
    pub agent: String,
    /// Which map.
    pub kind: StatKind,
    /// The entry's name.
    pub name: String,
}

/// The process's peak resident set size in MiB, where the OS reports it (Linux).
pub fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// The CPU time the process has used so far (user and system, all threads), in seconds, where the OS reports it
/// (Linux: `/proc/self/stat`, in clock ticks of 1/100 s, the value of `CLK_TCK` on every Linux this runs on).
pub fn cpu_time_s() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (in parentheses, which may hold spaces): utime and stime are fields 14 and 15.
    let (_, rest) = stat.rsplit_once(')')?;
    let mut fields = rest.split_ascii_whitespace().skip(11);
    let (utime, stime): (u64, u64) = (fields.next()?.parse().ok()?, fields.next()?.parse().ok()?);
    Some((utime + stime) as f64 / 100.0)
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

    /// Whether a report is due at `now`: a period has passed since the last one, or none was sent.
    pub fn is_due(&self, now: Instant) -> bool {
        self.last.is_none_or(|t| now.duration_since(t) >= Self::PERIOD)
    }

    /// Publishes a report if one is due ([`Self::is_due`]); `counters` is only called then. Returns true if it
    /// published.
    pub fn tick(&mut self, now: Instant, link: LinkState, counters: impl FnOnce() -> Vec<(String, u64)>) -> bool {
        if !self.is_due(now) {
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
    fn a_period_latency_reports_its_own_period_then_starts_again() {
        let mut p = PeriodLatency::default();
        let mut c = Vec::new();
        p.report_into("glove_to_hand", &mut c);
        assert!(c.is_empty(), "nothing measured, nothing said");
        for us in [100, 200, 300, 5000] {
            p.record_span_ns(0, us * 1000);
        }
        p.report_into("glove_to_hand", &mut c);
        assert_eq!(c, [("glove_to_hand_p50_us".to_owned(), 200), ("glove_to_hand_p99_us".to_owned(), 5000)]);
        c.clear();
        p.record_span_ns(0, 50_000);
        p.report_into("x", &mut c);
        assert_eq!(c, [("x_p50_us".to_owned(), 50), ("x_p99_us".to_owned(), 50)], "the old period is gone");
    }

    #[test]
    fn quantiles_are_within_three_significant_digits() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile_us(0.5), None);
        assert_eq!(h.summary(), LatencySummary::default());
        for us in 1..=1000 {
            h.record_us(us);
        }
        assert_eq!(h.count(), 1000);
        // Below 2048 every µs has its own bucket: exact.
        assert_eq!(h.quantile_us(0.5), Some(500));
        assert_eq!(h.quantile_us(0.99), Some(990));
        assert_eq!(h.quantile_us(1.0), Some(1000));
        assert_eq!(h.quantile_us(0.0), Some(1));
        h.record_us(15_555);
        h.record_us(150_555);
        h.record_us(50_000_000); // above HIGH_US: the top bucket, reported as the exact max
        assert_eq!(h.quantile_us(1.0), Some(50_000_000));
        assert_eq!(h.summary().max_us, 50_000_000);
        assert_eq!(h.summary().count, 1003);

        // Above 2048 µs: the bucket's highest value, never below the latency and within 0.1 % above it, and
        // never above the largest latency recorded.
        for us in [2_049u64, 15_555, 150_555, 1_234_567, 9_999_999] {
            let mut h = LatencyHistogram::default();
            h.record_us(us);
            h.record_us(us + 1);
            let p50 = h.quantile_us(0.5).unwrap();
            assert!(p50 >= us && p50 <= us + us / 1000, "{us} µs reported as {p50}");
            assert_eq!(h.quantile_us(1.0), Some(us + 1));
        }
        let mut h = LatencyHistogram::default();
        h.record_us(15_555);
        assert_eq!(h.quantile_us(0.5), Some(15_555), "capped at the max");
        h.record_span_ns(10, 5);
        assert_eq!(h.quantile_us(0.0), Some(0), "a negative span records as 0");
        h.record_span_ns(1_000, 2_000_999);
        assert_eq!(h.summary().max_us, 15_555);
        assert_eq!(h.count(), 3);
    }

    #[test]
    fn value_histogram_scales_and_skips_non_finite_values() {
        let mut h = ValueHistogram::new(0.001, 1e7);
        assert_eq!((h.quantile(0.5), h.max()), (None, None));
        h.record(f64::NAN);
        h.record(f64::INFINITY);
        assert_eq!(h.count(), 0);
        for i in 1..=1000 {
            h.record(f64::from(i) * 0.5); // 0.5 ..= 500.0
        }
        h.record(-3.0);
        assert_eq!(h.count(), 1001);
        assert_eq!(h.quantile(0.0), Some(0.0), "negative values count as 0");
        let p50 = h.quantile(0.5).unwrap();
        assert!((250.0..=250.0 * 1.001).contains(&p50), "p50 {p50}");
        let p99 = h.quantile(0.99).unwrap();
        assert!((495.0..=495.0 * 1.001).contains(&p99), "p99 {p99}");
        assert_eq!(h.quantile(1.0), Some(500.0));
        assert_eq!(h.max(), Some(500.0));
        h.record(1e9); // above high
        assert_eq!(h.max(), Some(1e9));
        assert_eq!(h.quantile(1.0), Some(1e9));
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
        // Work until the process's CPU time has grown by two ticks (20 ms), however long a loaded machine takes to
        // give this thread that much of a core; it fails only if work is never counted. (Ticks are 10 ms, so the
        // comparison leaves a hair for the division's rounding: 0.07 + 0.02 > 0.09 in floating point.)
        let before = cpu_time_s().unwrap();
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        let mut counted = before;
        while counted < before + 0.02 - 1e-9 && std::time::Instant::now() < deadline {
            for _ in 0..1000 {
                std::hint::black_box(std::time::Instant::now());
            }
            counted = cpu_time_s().unwrap();
        }
        assert!(counted >= before + 0.02 - 1e-9, "work is counted: {before} s of CPU, then {counted} s after 30 s");
        std::fs::remove_file(&dir).unwrap();
    }
}
