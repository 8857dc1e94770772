//! Inspecting recordings: what an MCAP file holds (channels, rates, sequence gaps, clock estimates, metadata) and
//! what a dataset folder holds (its indexed episodes, tasks, outcomes, and files the index misses).
//!
//! Files are read linearly without requiring their end, so a file cut off by a crash is inspected up to its last
//! complete chunk (and reported as not complete). Nothing here panics on bad input: a file that is not MCAP, a
//! missing path or a malformed index line is a [`RecorderError::Io`].

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use mcap::read::{LinearReader, Options};
use mcap::records::Record;
use mcap::sans_io::{LinearReaderOptions, MessageReadEvent, MessageReader};
use serde::{Deserialize, Serialize};

use crate::RecorderError;
use crate::watch::StreamWatch;

/// The name of a dataset's episode index (one JSON object per line).
pub const INDEX_FILE: &str = "index.jsonl";
/// The topic suffix of the recorder's clock channel.
pub const CLOCK_TOPIC_SUFFIX: &str = "/recorder/clock";
/// The schema of the clock channel's messages (ros2msg, CDR encoded).
pub const CLOCK_SCHEMA: &str = "dexmouse_msgs/msg/ClockEstimate";

/// One channel of a file.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct ChannelReport {
    /// Its topic.
    pub topic: String,
    /// Its message encoding.
    pub message_encoding: String,
    /// Its schema's name (empty without a schema).
    pub schema: String,
    /// Messages read.
    pub count: u64,
    /// The earliest log time, ns (0 without messages).
    pub first_ns: u64,
    /// The latest log time, ns (0 without messages).
    pub last_ns: u64,
    /// Messages per second: (count - 1) / span; 0 with fewer than 2 messages or a zero span.
    pub rate_hz: f64,
    /// Missing sequence numbers, in file order (a sequence going backwards, a source restart, counts 0).
    pub gaps: u64,
    /// Times it stopped arriving and came back, by log time ([`crate::watch`]: ten of its mean intervals, and at
    /// least a second, without a message).
    pub silences: u64,
    /// How long those silences lasted in all, s.
    pub silent_s: f64,
    /// For a channel silent at the file's last message (of any channel): how long before it its own last came, s
    /// (else 0).
    pub ended_early_s: f64,
}

impl ChannelReport {
    /// Seconds from the first to the last log time.
    pub fn span_s(&self) -> f64 {
        self.last_ns.saturating_sub(self.first_ns) as f64 / 1e9
    }
}

/// The recorder's clock estimates for one agent.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ClockReport {
    /// The agent whose clock was estimated.
    pub agent: String,
    /// Estimates read.
    pub estimates: u64,
    /// The last estimate's offset, ns.
    pub last_offset_ns: i64,
    /// The smallest round-trip time, ns.
    pub min_rtt_ns: u64,
    /// The largest offset minus the smallest, ns.
    pub offset_spread_ns: i64,
}

/// What an MCAP file holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FileReport {
    /// The file.
    pub path: PathBuf,
    /// Whether it has a summary section (false for a file cut off by a crash: see `dexmouse recover`).
    pub complete: bool,
    /// Its channels, by topic.
    pub channels: Vec<ChannelReport>,
    /// Clock estimates per agent, by agent.
    pub clocks: Vec<ClockReport>,
    /// Metadata records by name (records of the same name merged, later keys winning).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Messages read.
    pub messages: u64,
    /// Seconds from the earliest to the latest log time of any message.
    pub duration_s: f64,
}

/// Messages, sequence gaps and silences of one stream of an episode, as the index says.
pub use crate::writer::StreamCount;

/// One line of a dataset's index: a finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    /// Its number.
    pub id: u64,
    /// Its MCAP file, relative to the dataset folder.
    pub file: String,
    /// The task performed.
    #[serde(default)]
    pub task: Option<String>,
    /// How it went ("success", "failure"), if marked.
    #[serde(default)]
    pub outcome: Option<String>,
    /// Its length in seconds (from `end_ns - start_ns` if the index does not say).
    #[serde(default)]
    pub duration_s: f64,
    /// When it started, ns since the Unix epoch.
    #[serde(default)]
    pub start_ns: u64,
    /// When it ended, ns since the Unix epoch.
    #[serde(default)]
    pub end_ns: u64,
    /// Messages and gaps per topic.
    #[serde(default)]
    pub streams: BTreeMap<String, StreamCount>,
}

impl EpisodeEntry {
    /// Messages over all streams.
    pub fn messages(&self) -> u64 {
        self.streams.values().map(|s| s.count).sum()
    }

    /// Gaps over all streams.
    pub fn gaps(&self) -> u64 {
        self.streams.values().map(|s| s.gaps).sum()
    }

    /// Silences over all streams (streams that stopped arriving during the episode).
    pub fn silences(&self) -> u64 {
        self.streams.values().map(|s| s.silences).sum()
    }

    /// How long they lasted, over all streams, ms.
    pub fn silent_ms(&self) -> u64 {
        self.streams.values().map(|s| s.silent_ms).sum()
    }

    /// Streams that were silent when the episode ended, and the longest time before the end one stopped, s.
    pub fn ended_early(&self) -> (u64, f64) {
        let early = self.streams.values().filter(|s| s.ended_early_ms > 0);
        (early.clone().count() as u64, early.map(|s| s.ended_early_ms).max().unwrap_or(0) as f64 / 1e3)
    }
}

/// A table cell for `n` silences lasting `s` seconds in all, and `early` streams that stopped up to `early_s`
/// before the end: `-` for neither, else `2 (4.1 s)`, `1 ended 3.0 s early`, or both joined by `; `.
fn silences_cell(n: u64, s: f64, early: u64, early_s: f64) -> String {
    let mut parts = Vec::new();
    if n > 0 {
        parts.push(format!("{n} ({s:.1} s)"));
    }
    match early {
        0 => {}
        1 => parts.push(format!("1 ended {early_s:.1} s early")),
        _ => parts.push(format!("{early} ended up to {early_s:.1} s early")),
    }
    if parts.is_empty() { "-".to_owned() } else { parts.join("; ") }
}

/// What a dataset folder holds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetReport {
    /// The folder.
    pub path: PathBuf,
    /// The indexed episodes, in index order.
    pub episodes: Vec<EpisodeEntry>,
    /// The sum of the episodes' durations, s.
    pub total_duration_s: f64,
    /// Episodes per task (`(none)` for episodes without one).
    pub tasks: BTreeMap<String, u64>,
    /// Episodes per outcome: "success", "failure", "unmarked" (and any other outcome as written).
    pub outcomes: BTreeMap<String, u64>,
    /// `.mcap` files in the folder the index does not list (e.g. an episode interrupted by a crash), sorted.
    pub unindexed_files: Vec<String>,
}

/// What [`inspect`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Report {
    /// A single MCAP file.
    File(FileReport),
    /// A dataset folder.
    Dataset(DatasetReport),
}

fn io_err(path: &Path, reason: impl Into<String>) -> RecorderError {
    RecorderError::Io { path: path.display().to_string(), reason: reason.into() }
}

/// Inspects `path`: an MCAP file gives a [`Report::File`]; a folder with an `index.jsonl` or `.mcap` files (or
/// an `index.jsonl` itself) gives a [`Report::Dataset`].
pub fn inspect(path: &Path) -> Result<Report, RecorderError> {
    let meta = std::fs::metadata(path).map_err(|e| io_err(path, format!("cannot open: {e}")))?;
    if meta.is_dir() {
        inspect_dataset(path).map(Report::Dataset)
    } else if path.file_name().is_some_and(|n| n == INDEX_FILE) {
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        inspect_dataset(dir).map(Report::Dataset)
    } else {
        inspect_file(path).map(Report::File)
    }
}

impl ChannelReport {
    fn new(ch: &mcap::Channel<'_>) -> Self {
        let schema = ch.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        let (topic, message_encoding) = (ch.topic.clone(), ch.message_encoding.clone());
        Self { topic, message_encoding, schema, ..Self::default() }
    }

    /// Counts a message; `last_seq` is the sequence of the channel's previous message.
    fn add(&mut self, sequence: u32, log_time: u64, last_seq: &mut Option<u32>) {
        (self.first_ns, self.last_ns) = match self.count {
            0 => (log_time, log_time),
            _ => (self.first_ns.min(log_time), self.last_ns.max(log_time)),
        };
        if let Some(prev) = last_seq.replace(sequence) {
            self.gaps += u64::from(sequence.saturating_sub(prev).saturating_sub(1));
        }
        self.count += 1;
        let span_s = self.span_s();
        self.rate_hz = if span_s > 0.0 { (self.count - 1) as f64 / span_s } else { 0.0 };
    }
}

/// Inspects one MCAP file, complete or cut off.
pub fn inspect_file(path: &Path) -> Result<FileReport, RecorderError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, format!("cannot read: {e}")))?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(io_err(path, "not an MCAP file (no MCAP magic at its start)"));
    }
    let summary = mcap::Summary::read(&bytes).ok().flatten();
    let complete = summary.is_some();

    // Top-level records: the header must parse; metadata records are collected (chunks are read below).
    let mut records = LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| io_err(path, format!("not an MCAP file: {e}")))?;
    match records.next() {
        Some(Ok(Record::Header(_))) => {}
        Some(Err(e)) => return Err(io_err(path, format!("not an MCAP file: {e}"))),
        _ => return Err(io_err(path, "not an MCAP file: it does not begin with a header record")),
    }
    let mut metadata: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    let mut largest_chunk = 0;
    for record in records {
        match record {
            Ok(Record::Metadata(m)) => metadata.entry(m.name).or_default().extend(m.metadata),
            // What a chunk can plausibly inflate to (LZ4 compresses at most ~255:1), whatever its header claims.
            Ok(Record::Chunk { header: h, .. }) => {
                let plausible = h.uncompressed_size.min(h.compressed_size.saturating_mul(256).saturating_add(4096));
                largest_chunk = largest_chunk.max(usize::try_from(plausible).unwrap_or(usize::MAX));
            }
            Ok(_) => {}
            Err(_) => break,
        }
    }

    // No record is longer than the file or the largest chunk: a corrupt length must not allocate more than that.
    let options = LinearReaderOptions::default().with_skip_end_magic(true);
    let mut reader = MessageReader::new_with_options(options.with_record_length_limit(bytes.len().max(largest_chunk)));
    let mut rest: &[u8] = &bytes;
    let mut channels: HashMap<u16, (ChannelReport, Option<u32>)> = HashMap::new();
    let mut watch = StreamWatch::<u16>::default();
    // Per agent: the report, and the smallest and largest offset.
    let mut clocks: BTreeMap<String, (ClockReport, i64, i64)> = BTreeMap::new();
    while let Some(event) = reader.next_event() {
        let msg = match event {
            Ok(MessageReadEvent::Message(m)) => m,
            Ok(MessageReadEvent::ReadRequest(n)) => {
                let n = n.min(rest.len());
                reader.insert(n).copy_from_slice(&rest[..n]);
                reader.notify_read(n);
                rest = &rest[n..];
                continue;
            }
            // A cut-off file ends in a record that cannot be read: what came before it is the recording.
            Err(_) if !complete => break,
            Err(e) => return Err(io_err(path, format!("unreadable message: {e}"))),
        };
        let (report, last_seq) =
            channels.entry(msg.channel.id).or_insert_with(|| (ChannelReport::new(&msg.channel), None));
        report.add(msg.sequence, msg.log_time, last_seq);
        watch.saw(&msg.channel.id, msg.log_time);
        let is_clock = report.topic.ends_with(CLOCK_TOPIC_SUFFIX) && report.message_encoding == "cdr";
        if is_clock && let Some(est) = decode_clock_estimate(&msg.data) {
            let (offset_ns, rtt_ns) = (est.offset_ns, est.rtt_ns);
            let (c, min, max) = clocks.entry(est.agent.clone()).or_insert_with(|| {
                let c = ClockReport {
                    agent: est.agent,
                    estimates: 0,
                    last_offset_ns: 0,
                    min_rtt_ns: rtt_ns,
                    offset_spread_ns: 0,
                };
                (c, offset_ns, offset_ns)
            });
            (*min, *max) = ((*min).min(offset_ns), (*max).max(offset_ns));
            (c.estimates, c.last_offset_ns, c.min_rtt_ns) = (c.estimates + 1, offset_ns, c.min_rtt_ns.min(rtt_ns));
            c.offset_spread_ns = max.saturating_sub(*min);
        }
    }

    let file_end_ns = channels.values().map(|(c, _)| c.last_ns).max().unwrap_or(0);
    for (id, s) in watch.finish(file_end_ns) {
        if let Some((c, _)) = channels.get_mut(&id) {
            let secs = |ns: u64| ns as f64 / 1e9;
            (c.silences, c.silent_s, c.ended_early_s) = (s.count, secs(s.total_ns), secs(s.ended_early_ns));
        }
    }
    // A complete file's summary also lists channels that never carried a message.
    let unused = summary.iter().flat_map(|s| &s.channels).filter(|(id, _)| !channels.contains_key(id));
    let unused: Vec<(u16, ChannelReport)> = unused.map(|(&id, ch)| (id, ChannelReport::new(ch))).collect();
    let mut all: Vec<(u16, ChannelReport)> = channels.into_iter().map(|(id, (r, _))| (id, r)).chain(unused).collect();
    all.sort_by(|(a_id, a), (b_id, b)| a.topic.cmp(&b.topic).then(a_id.cmp(b_id)));
    let channels: Vec<ChannelReport> = all.into_iter().map(|(_, r)| r).collect();
    let used = channels.iter().filter(|c| c.count > 0);
    let first = used.clone().map(|c| c.first_ns).min().unwrap_or(0);
    let last = used.map(|c| c.last_ns).max().unwrap_or(0);
    let messages = channels.iter().map(|c| c.count).sum();
    let duration_s = last.saturating_sub(first) as f64 / 1e9;
    let clocks = clocks.into_values().map(|(c, _, _)| c).collect();
    Ok(FileReport { path: path.to_path_buf(), complete, channels, clocks, metadata, messages, duration_s })
}

/// Inspects a dataset folder: its `index.jsonl` (if any) and the `.mcap` files beside it.
pub fn inspect_dataset(dir: &Path) -> Result<DatasetReport, RecorderError> {
    let entries = std::fs::read_dir(dir).map_err(|e| io_err(dir, format!("cannot open the folder: {e}")))?;
    let mut mcaps = BTreeSet::new();
    let mut has_index = false;
    for entry in entries {
        let entry = entry.map_err(|e| io_err(dir, format!("cannot list the folder: {e}")))?;
        let Ok(name) = entry.file_name().into_string() else { continue };
        let is_file = entry.file_type().is_ok_and(|t| t.is_file() || t.is_symlink());
        if is_file && name == INDEX_FILE {
            has_index = true;
        } else if is_file && name.ends_with(".mcap") {
            mcaps.insert(name);
        }
    }
    if !has_index && mcaps.is_empty() {
        return Err(io_err(dir, format!("not a dataset: neither an {INDEX_FILE} nor .mcap files")));
    }
    let episodes = if has_index { read_index(&dir.join(INDEX_FILE))? } else { Vec::new() };
    let mut tasks = BTreeMap::new();
    let mut outcomes = BTreeMap::new();
    for e in &episodes {
        *tasks.entry(e.task.clone().unwrap_or_else(|| "(none)".into())).or_insert(0) += 1;
        *outcomes.entry(e.outcome.clone().unwrap_or_else(|| "unmarked".into())).or_insert(0) += 1;
    }
    let indexed: BTreeSet<&str> = episodes.iter().map(|e| e.file.as_str()).collect();
    let unindexed_files = mcaps.iter().filter(|f| !indexed.contains(f.as_str())).cloned().collect();
    Ok(DatasetReport {
        path: dir.to_path_buf(),
        total_duration_s: episodes.iter().map(|e| e.duration_s).sum(),
        episodes,
        tasks,
        outcomes,
        unindexed_files,
    })
}

/// Reads a dataset index: one [`EpisodeEntry`] per non-blank line; a line that is not one is an error naming it.
pub fn read_index(path: &Path) -> Result<Vec<EpisodeEntry>, RecorderError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, format!("cannot read: {e}")))?;
    let mut episodes = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let mut e: EpisodeEntry =
            serde_json::from_str(line).map_err(|err| io_err(path, format!("line {}: {err}", i + 1)))?;
        if e.duration_s == 0.0 && e.end_ns > e.start_ns {
            e.duration_s = (e.end_ns - e.start_ns) as f64 / 1e9;
        }
        episodes.push(e);
    }
    Ok(episodes)
}

/// A decoded `dexmouse_msgs/msg/ClockEstimate`.
#[derive(Debug, Clone, PartialEq, Eq)]
struct ClockEstimate {
    agent: String,
    offset_ns: i64,
    rtt_ns: u64,
}

/// A little-endian CDR reader over the bytes after the encapsulation header.
struct Cdr<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cdr<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let bytes = self.buf.get(self.pos..self.pos.checked_add(n)?)?;
        self.pos += n;
        Some(bytes)
    }

    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.pos = self.pos.checked_next_multiple_of(N)?;
        self.take(N)?.try_into().ok()
    }

    fn u32(&mut self) -> Option<u32> {
        self.array().map(u32::from_le_bytes)
    }

    fn string(&mut self) -> Option<String> {
        let n = usize::try_from(self.u32()?).ok()?;
        let bytes = self.take(n)?;
        let text = match bytes.split_last() {
            Some((0, text)) => text,
            Some(_) => return None,
            None => bytes,
        };
        Some(String::from_utf8_lossy(text).into_owned())
    }
}

/// Decodes a CDR `ClockEstimate`: header (int32 sec, uint32 nanosec, string frame_id), string agent, int64
/// offset_ns, uint64 rtt_ns. `None` if the bytes are not one.
fn decode_clock_estimate(data: &[u8]) -> Option<ClockEstimate> {
    let payload = data.strip_prefix(&[0x00, 0x01, 0x00, 0x00][..])?;
    let mut r = Cdr { buf: payload, pos: 0 };
    let _sec = r.array::<4>()?;
    let _nanosec = r.u32()?;
    let _frame_id = r.string()?;
    let agent = r.string()?;
    let offset_ns = r.array().map(i64::from_le_bytes)?;
    let rtt_ns = r.array().map(u64::from_le_bytes)?;
    Some(ClockEstimate { agent, offset_ns, rtt_ns })
}

/// Writes a table, indented and separated by two spaces; `align` has one `l` or `r` per column.
fn table(f: &mut fmt::Formatter<'_>, head: &[&str], align: &str, rows: &[Vec<String>]) -> fmt::Result {
    let mut widths: Vec<usize> = head.iter().map(|h| h.chars().count()).collect();
    for row in rows {
        for (w, cell) in widths.iter_mut().zip(row) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let head: Vec<String> = head.iter().map(|h| (*h).to_owned()).collect();
    for row in std::iter::once(&head).chain(rows) {
        let mut line = String::new();
        for ((cell, w), a) in row.iter().zip(&widths).zip(align.chars().chain(std::iter::repeat('l'))) {
            line.push_str("  ");
            if a == 'r' {
                line.push_str(&format!("{cell:>w$}"));
            } else {
                line.push_str(&format!("{cell:<w$}"));
            }
        }
        writeln!(f, "{}", line.trim_end())?;
    }
    Ok(())
}

fn ms(ns: f64) -> String {
    format!("{:.3}", ns / 1e6)
}

impl fmt::Display for FileReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let state = if self.complete { "complete" } else { "INCOMPLETE: no summary, cut off" };
        writeln!(f, "{} ({state})", self.path.display())?;
        writeln!(f, "{} messages on {} channels over {:.3} s", self.messages, self.channels.len(), self.duration_s)?;
        if !self.complete {
            writeln!(f, "run `dexmouse recover {}` for a complete, indexed copy", self.path.display())?;
        }
        if !self.channels.is_empty() {
            writeln!(f, "\nchannels:")?;
            let rows: Vec<Vec<String>> = self
                .channels
                .iter()
                .map(|c| {
                    vec![
                        c.topic.clone(),
                        c.message_encoding.clone(),
                        c.schema.clone(),
                        c.count.to_string(),
                        format!("{:.1}", c.rate_hz),
                        format!("{:.3}", c.span_s()),
                        c.gaps.to_string(),
                        silences_cell(c.silences, c.silent_s, u64::from(c.ended_early_s > 0.0), c.ended_early_s),
                    ]
                })
                .collect();
            let header = ["topic", "encoding", "schema", "count", "rate Hz", "span s", "gaps", "silent"];
            table(f, &header, "lllrrrrr", &rows)?;
        }
        if !self.clocks.is_empty() {
            writeln!(f, "\nclock offsets:")?;
            let rows: Vec<Vec<String>> = self
                .clocks
                .iter()
                .map(|c| {
                    vec![
                        c.agent.clone(),
                        c.estimates.to_string(),
                        ms(c.last_offset_ns as f64),
                        ms(c.offset_spread_ns as f64),
                        ms(c.min_rtt_ns as f64),
                    ]
                })
                .collect();
            table(f, &["agent", "estimates", "offset ms", "spread ms", "min rtt ms"], "lrrrr", &rows)?;
        }
        for (name, entries) in &self.metadata {
            writeln!(f, "\nmetadata {name}:")?;
            let rows: Vec<Vec<String>> = entries.iter().map(|(k, v)| vec![k.clone(), v.clone()]).collect();
            table(f, &["key", "value"], "ll", &rows)?;
        }
        Ok(())
    }
}

impl fmt::Display for DatasetReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "dataset {}", self.path.display())?;
        writeln!(f, "{} episodes, total duration {:.1} s", self.episodes.len(), self.total_duration_s)?;
        if !self.episodes.is_empty() {
            writeln!(f, "\nepisodes:")?;
            let rows: Vec<Vec<String>> = self
                .episodes
                .iter()
                .map(|e| {
                    let (early, early_s) = e.ended_early();
                    vec![
                        e.id.to_string(),
                        e.task.clone().unwrap_or_else(|| "-".into()),
                        e.outcome.clone().unwrap_or_else(|| "unmarked".into()),
                        format!("{:.1}", e.duration_s),
                        e.messages().to_string(),
                        e.gaps().to_string(),
                        silences_cell(e.silences(), e.silent_ms() as f64 / 1e3, early, early_s),
                        e.file.clone(),
                    ]
                })
                .collect();
            let header = ["id", "task", "outcome", "duration s", "messages", "gaps", "silent", "file"];
            table(f, &header, "rllrrrrl", &rows)?;
        }
        for (title, counts) in [("tasks", &self.tasks), ("outcomes", &self.outcomes)] {
            if !counts.is_empty() {
                writeln!(f, "\n{title}:")?;
                let rows: Vec<Vec<String>> = counts.iter().map(|(k, n)| vec![k.clone(), n.to_string()]).collect();
                table(f, &[title.trim_end_matches('s'), "episodes"], "lr", &rows)?;
            }
        }
        if !self.unindexed_files.is_empty() {
            let n = self.unindexed_files.len();
            writeln!(f, "\n{n} unindexed .mcap file(s), not in {INDEX_FILE} (interrupted episodes?):")?;
            for file in &self.unindexed_files {
                writeln!(f, "  {file}")?;
            }
            let example = self.path.join(&self.unindexed_files[0]);
            writeln!(f, "run `dexmouse recover FILE` on each (e.g. `dexmouse recover {}`)", example.display())?;
        }
        Ok(())
    }
}

impl fmt::Display for Report {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::File(r) => r.fmt(f),
            Self::Dataset(r) => r.fmt(f),
        }
    }
}

#[cfg(test)]
#[path = "inspect_tests.rs"]
mod tests;
