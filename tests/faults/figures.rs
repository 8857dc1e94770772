//! The figures the fault tests print and check: streams' counts and rates, windows of health reports, the
//! recording's streams, percentiles, the agents' log timestamps, and the goals met or not.

use std::collections::BTreeMap;
use std::path::Path;

use dexmouse_protocol::net::Health;

/// Nanoseconds as milliseconds.
pub fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// The counter `name` of one health report.
pub fn counter(h: &Health, name: &str) -> Option<u64> {
    h.counters.iter().find(|(k, _)| k == name).map(|&(_, v)| v)
}

/// The counter `name` of `reports` (one agent's, in order) at `at_ns`, interpolated between the reports around it.
pub fn counter_at(reports: &[(u64, Health)], name: &str, at_ns: u64) -> Option<f64> {
    let points: Vec<(u64, u64)> =
        reports.iter().filter_map(|(_, h)| Some((h.header.stamp_ns, counter(h, name)?))).collect();
    let after = points.iter().position(|&(t, _)| t >= at_ns)?;
    let (t1, v1) = points[after];
    let Some(&(t0, v0)) = after.checked_sub(1).map(|i| &points[i]) else { return Some(v1 as f64) };
    let f = (at_ns - t0) as f64 / (t1 - t0).max(1) as f64;
    Some(v0 as f64 + f * (v1 as f64 - v0 as f64))
}

/// Two health reports of one agent: what its counters did between them.
pub struct Window {
    first: Health,
    last: Health,
}

impl Window {
    pub fn new(first: Health, last: Health) -> Self {
        Self { first, last }
    }

    /// How much `name` grew.
    pub fn delta(&self, name: &str) -> u64 {
        let get = |h: &Health| counter(h, name).unwrap_or_else(|| panic!("the {} reports no {name}", h.agent));
        get(&self.last).saturating_sub(get(&self.first))
    }

    /// When the first and the last report were taken, ns since the epoch.
    pub fn stamps_ns(&self) -> (u64, u64) {
        (self.first.header.stamp_ns, self.last.header.stamp_ns)
    }

    /// The seconds between the two reports, on the agent's clock.
    pub fn seconds(&self) -> f64 {
        ms(self.last.header.stamp_ns.saturating_sub(self.first.header.stamp_ns)) / 1e3
    }
}

/// One stream over a window: what arrived of what was sent.
pub struct Stream {
    pub name: String,
    pub received: u64,
    pub sent: u64,
    pub seconds: f64,
    /// The longest time without a message, where known.
    pub longest_gap_ms: Option<f64>,
}

impl Stream {
    pub fn new(name: &str, received: u64, sent: u64, seconds: f64) -> Self {
        Self { name: name.to_owned(), received, sent, seconds, longest_gap_ms: None }
    }

    /// The share that arrived (1 for a stream that sent nothing).
    pub fn fraction(&self) -> f64 {
        if self.sent == 0 { 1.0 } else { self.received as f64 / self.sent as f64 }
    }

    pub fn line(&self) -> String {
        let rate = if self.seconds > 0.0 { self.received as f64 / self.seconds } else { 0.0 };
        let longest = self.longest_gap_ms.map_or(String::new(), |g| format!(", longest gap {g:.0} ms"));
        format!(
            "{:<34} {:>6}/{:<6} ({:5.1} %) {:7.1}/s  gaps {}{longest}",
            self.name,
            self.received,
            self.sent,
            self.fraction() * 100.0,
            rate,
            self.sent.saturating_sub(self.received)
        )
    }
}

/// Prints one line per stream.
pub fn print_streams(streams: &[Stream]) {
    for s in streams {
        println!("  {}", s.line());
    }
}

/// Median, 99th percentile and largest of some values.
#[derive(Debug, Clone, Copy, Default)]
pub struct Percentiles {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// The percentiles of `values` (nearest rank); zeros without values.
pub fn percentiles(values: &[f64]) -> Percentiles {
    if values.is_empty() {
        return Percentiles::default();
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() as f64 * q).ceil() as usize).clamp(1, v.len()) - 1];
    Percentiles { p50: at(0.50), p99: at(0.99), max: v[v.len() - 1] }
}

/// An MCAP recording's messages: (sequence, log time) per topic, in file order.
pub struct Recording {
    /// Whether the file has its summary (the recorder finished it).
    pub complete: bool,
    topics: BTreeMap<String, Vec<(u32, u64)>>,
}

impl Recording {
    pub fn read(path: &Path) -> Self {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
        let complete = matches!(mcap::Summary::read(&bytes), Ok(Some(_)));
        let mut topics: BTreeMap<String, Vec<(u32, u64)>> = BTreeMap::new();
        for msg in mcap::MessageStream::new(&bytes).unwrap() {
            let msg = msg.unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            topics.entry(msg.channel.topic.clone()).or_default().push((msg.sequence, msg.log_time));
        }
        Self { complete, topics }
    }

    /// The messages of `topic` (none if it was not recorded).
    pub fn messages(&self, topic: &str) -> &[(u32, u64)] {
        self.topics.get(topic).map_or(&[], Vec::as_slice)
    }

    /// `topic` as a stream over the messages logged within `[from_ns, to_ns]`: sent is the span of their sequence
    /// numbers (one source, no restart within the window).
    pub fn stream_in(&self, name: &str, topic: &str, from_ns: u64, to_ns: u64) -> Stream {
        let inside: Vec<(u32, u64)> =
            self.messages(topic).iter().copied().filter(|(_, t)| (from_ns..=to_ns).contains(t)).collect();
        let span = match (inside.iter().map(|m| m.0).min(), inside.iter().map(|m| m.0).max()) {
            (Some(a), Some(b)) => u64::from(b - a) + 1,
            _ => 0,
        };
        let seconds = match (inside.first(), inside.last()) {
            _ if to_ns < u64::MAX && from_ns > 0 => ms(to_ns - from_ns) / 1e3,
            (Some(a), Some(b)) => ms(b.1 - a.1) / 1e3,
            _ => 0.0,
        };
        let mut s = Stream::new(name, inside.len() as u64, span, seconds);
        s.longest_gap_ms = Some(longest_gap(&inside));
        s
    }
}

/// The longest time between two consecutive messages, ms.
pub fn longest_gap(messages: &[(u32, u64)]) -> f64 {
    messages.windows(2).map(|w| ms(w[1].1.saturating_sub(w[0].1))).fold(0.0, f64::max)
}

/// When each line of `log` that contains `needle` was written: the timestamp tracing puts first on the line
/// (`2025-06-01T12:34:56.789012Z`, UTC), in ns since the Unix epoch.
pub fn logged_at(log: &str, needle: &str) -> Vec<u64> {
    log.lines().filter(|l| l.contains(needle)).filter_map(|l| parse_time(l.split_whitespace().next()?)).collect()
}

fn parse_time(s: &str) -> Option<u64> {
    let s = s.strip_suffix('Z')?;
    let (date, time) = s.split_once('T')?;
    let mut d = date.split('-').map(|p| p.parse::<i64>());
    let (y, m, day) = (d.next()?.ok()?, d.next()?.ok()?, d.next()?.ok()?);
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let mut t = hms.split(':').map(|p| p.parse::<i64>());
    let (h, mi, sec) = (t.next()?.ok()?, t.next()?.ok()?, t.next()?.ok()?);
    let frac_ns = format!("{frac:0<9}")[..9].parse::<i64>().ok()?;
    let secs = days_from_civil(y, m, day) * 86_400 + h * 3_600 + mi * 60 + sec;
    u64::try_from(secs * 1_000_000_000 + frac_ns).ok()
}

/// Days since 1970-01-01 of a proleptic Gregorian date (Howard Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// What one run is held to, each printed met or not: `required` checks (asserted when the run enforces them) and
/// `aims` (the figures for a quiet machine, printed only: a busy machine's own stalls may miss them).
#[derive(Default)]
pub struct Goals(Vec<(bool, bool, String)>);

impl Goals {
    /// A check the run must pass (when enforced).
    pub fn require(&mut self, met: bool, what: String) {
        self.0.push((true, met, what));
    }

    /// A figure the run aims for, printed only.
    pub fn aim(&mut self, met: bool, what: String) {
        self.0.push((false, met, what));
    }

    /// Prints every check; fails the test if a required one failed and `enforce`.
    pub fn finish(self, name: &str, enforce: bool) {
        for (required, met, what) in &self.0 {
            let kind = if *required && enforce { "required" } else { "aim" };
            println!("  {kind} {}: {what}", if *met { "met" } else { "NOT MET" });
        }
        let unmet: Vec<&str> = self.0.iter().filter(|(r, m, _)| *r && !m).map(|(_, _, w)| w.as_str()).collect();
        assert!(!enforce || unmet.is_empty(), "{name}: required checks not met: {unmet:#?}");
    }
}

#[test]
fn log_timestamps_parse() {
    assert_eq!(parse_time("1970-01-01T00:00:01.5Z"), Some(1_500_000_000));
    assert_eq!(parse_time("2024-03-01T12:00:00.000001Z"), Some(1_709_294_400_000_001_000));
    let log = "2024-03-01T12:00:00.000001Z  WARN dexmouse_edge: released the glove's force\nnoise\n";
    assert_eq!(logged_at(log, "released"), vec![1_709_294_400_000_001_000]);
}
