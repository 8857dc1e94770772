//! The MCAP side of the recorder: one file, one channel per topic, counts and gaps per stream.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::RecorderError;
use crate::translate::Record;

/// A sample as it arrived.
#[derive(Debug, Clone)]
pub struct Sample {
    /// Its key.
    pub key: String,
    /// Its Zenoh encoding, as text.
    pub encoding: String,
    /// Its bytes.
    pub payload: Vec<u8>,
    /// When it arrived here, ns since the Unix epoch.
    pub received_ns: u64,
}

impl Sample {
    /// A copy of a Zenoh sample as it arrives now (`received_ns` = now): what a subscription's callback queues.
    pub fn arrived(sample: &dexmouse_net::zenoh::sample::Sample) -> Self {
        Self {
            key: sample.key_expr().as_str().to_owned(),
            encoding: sample.encoding().to_string(),
            payload: sample.payload().to_bytes().into_owned(),
            received_ns: dexmouse_net::unix_now_ns(),
        }
    }
}

struct Channel {
    id: u16,
    next_seq: u32,
}

/// What one stream of a recording holds, as the writer counts it and the dataset's index says (an index line
/// written before a field existed reads it as 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct StreamCount {
    /// Messages written.
    #[serde(default)]
    pub count: u64,
    /// Sequence numbers missing between consecutive messages (lost on the way).
    #[serde(default)]
    pub gaps: u64,
    /// Times the stream stopped arriving during the episode and came back ([`crate::watch`]); left out of the index
    /// when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub silences: u64,
    /// How long those silences lasted in all, ms; left out of the index when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub silent_ms: u64,
    /// For a stream silent when the episode ended: how long before the end its last message came, ms; left out of
    /// the index when 0.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub ended_early_ms: u64,
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// What was written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SinkSummary {
    /// Messages written.
    pub messages: u64,
    /// Channels created.
    pub channels: u64,
    /// Per topic.
    pub streams: BTreeMap<String, StreamCount>,
}

/// An MCAP file being written: one channel per topic.
pub struct McapSink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, Channel>,
    streams: BTreeMap<String, StreamCount>,
    last_seq: HashMap<String, u64>,
    messages: u64,
}

impl McapSink {
    /// Creates the file at `path` (and its folder).
    pub fn create(path: &Path) -> Result<Self, RecorderError> {
        let io_err = |reason: String| RecorderError::Io { path: path.display().to_string(), reason };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| RecorderError::Io {
                path: dir.display().to_string(),
                reason: format!("cannot create the recording folder: {e}"),
            })?;
        }
        let file = File::create(path).map_err(|e| io_err(format!("cannot create the recording: {e}")))?;
        let writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Lz4))
            .profile("ros2")
            .library(concat!("dexmouse-recorder ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| io_err(format!("cannot start the recording: {e}")))?;
        Ok(Self {
            path: path.to_path_buf(),
            writer,
            channels: HashMap::new(),
            streams: BTreeMap::new(),
            last_seq: HashMap::new(),
            messages: 0,
        })
    }

    fn err(&self, what: &str, e: impl std::error::Error) -> RecorderError {
        // The mcap crate's errors hide their cause ("I/O error from writing"): name it (e.g. no space left).
        let mut reason = format!("{what}: {e}");
        let mut source = e.source();
        while let Some(cause) = source {
            reason.push_str(&format!(": {cause}"));
            source = cause.source();
        }
        RecorderError::Io { path: self.path.display().to_string(), reason }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Channels so far.
    pub fn channel_count(&self) -> u64 {
        self.channels.len() as u64
    }

    /// Per-topic counts and gaps so far.
    pub fn streams(&self) -> &BTreeMap<String, StreamCount> {
        &self.streams
    }

    /// Writes a metadata record.
    pub fn metadata(&mut self, name: &str, entries: BTreeMap<String, String>) -> Result<(), RecorderError> {
        let m = mcap::records::Metadata { name: name.to_owned(), metadata: entries };
        self.writer.write_metadata(&m).map_err(|e| self.err("writing metadata", e))
    }

    /// Writes one record received at `log_time_ns`, with `publish_time_ns` on the recorder's clock.
    pub fn write(&mut self, rec: &Record, log_time_ns: u64, publish_time_ns: u64) -> Result<(), RecorderError> {
        if !self.channels.contains_key(&rec.topic) {
            let schema_id = match rec.schema {
                Some(s) => self
                    .writer
                    .add_schema(s.name, s.encoding, s.text.as_bytes())
                    .map_err(|e| self.err("adding a schema", e))?,
                None => 0,
            };
            let id = self
                .writer
                .add_channel(schema_id, &rec.topic, &rec.message_encoding, &BTreeMap::new())
                .map_err(|e| self.err("adding a channel", e))?;
            self.channels.insert(rec.topic.clone(), Channel { id, next_seq: 0 });
        }
        let Some(ch) = self.channels.get_mut(&rec.topic) else { return Ok(()) };
        let sequence = rec.seq.map_or(ch.next_seq, |s| s as u32);
        ch.next_seq = ch.next_seq.wrapping_add(1);
        let channel_id = ch.id;
        let stream = self.streams.entry(rec.topic.clone()).or_default();
        stream.count += 1;
        if let Some(seq) = rec.seq
            && let Some(last) = self.last_seq.insert(rec.topic.clone(), seq)
        {
            // A source that restarted counts from 0 again: not a gap.
            stream.gaps += seq.saturating_sub(last).saturating_sub(1);
        }
        let mh = MessageHeader { channel_id, sequence, log_time: log_time_ns, publish_time: publish_time_ns };
        self.writer.write_to_known_channel(&mh, &rec.data).map_err(|e| self.err("writing", e))?;
        self.messages += 1;
        Ok(())
    }

    /// Closes the current chunk and pushes it to the disk.
    pub fn flush(&mut self) -> Result<(), RecorderError> {
        self.writer.flush().map_err(|e| self.err("flushing", e))
    }

    /// Writes the summary and index and closes the file.
    pub fn finish(mut self) -> Result<SinkSummary, RecorderError> {
        self.writer.finish().map_err(|e| self.err("finishing", e))?;
        Ok(SinkSummary { messages: self.messages, channels: self.channels.len() as u64, streams: self.streams })
    }
}

#[cfg(test)]
mod tests {
    use dexmouse_net::RigKeys;
    use dexmouse_protocol::codec::encode_to_vec;
    use dexmouse_protocol::net::{Header, Health, LinkState, NetMessage};

    use super::*;
    use crate::translate::Translator;

    #[test]
    fn our_messages_become_ros2_and_foreign_ones_are_kept_raw() {
        let path = std::env::temp_dir().join(format!("dexmouse-sink-{}.mcap", std::process::id()));
        let mut sink = McapSink::create(&path).unwrap();
        let t = Translator::new(RigKeys::new("r").unwrap());
        let health = |seq| Health {
            header: Header { seq, stamp_ns: 1_000 + seq },
            agent: "edge".into(),
            link: LinkState::Up,
            uptime_s: 1.0,
            counters: vec![("frames".into(), 3)],
        };
        for seq in [0u64, 1, 4] {
            let s = Sample {
                key: "dexmouse/r/health/edge".into(),
                encoding: Health::ENCODING.into(),
                payload: encode_to_vec(&health(seq)),
                received_ns: 5_000 + seq,
            };
            for rec in t.translate(&s) {
                assert_eq!(rec.source.as_deref(), Some("edge"));
                sink.write(&rec, s.received_ns, rec.stamp_ns.unwrap()).unwrap();
            }
        }
        let foreign = Sample {
            key: "dexmouse/r/other".into(),
            encoding: "text/plain".into(),
            payload: b"hello".to_vec(),
            received_ns: 9_000,
        };
        for rec in t.translate(&foreign) {
            sink.write(&rec, foreign.received_ns, foreign.received_ns).unwrap();
        }
        // A payload claiming to be ours but malformed is still recorded, raw.
        let bad = Sample {
            key: "dexmouse/r/health/robot".into(),
            encoding: Health::ENCODING.into(),
            payload: vec![0xFF],
            received_ns: 9_500,
        };
        for rec in t.translate(&bad) {
            assert!(rec.schema.is_none());
            sink.write(&rec, 9_500, 9_500).unwrap();
        }
        sink.flush().unwrap();
        let summary = sink.finish().unwrap();
        assert_eq!((summary.messages, summary.channels), (5, 3));
        assert_eq!(summary.streams["/dexmouse/r/health/edge"], StreamCount { count: 3, gaps: 2, ..Default::default() });

        let bytes = std::fs::read(&path).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).collect();
        let first = &msgs[0];
        assert_eq!(first.channel.message_encoding, "cdr");
        let schema = first.channel.schema.as_ref().unwrap();
        assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("dexmouse_msgs/msg/Health", "ros2msg"));
        assert!(std::str::from_utf8(&schema.data).unwrap().contains("MSG: std_msgs/Header"));
        assert_eq!((first.sequence, first.publish_time, first.log_time), (0, 1_000, 5_000));
        let raw = msgs.iter().find(|m| m.channel.topic == "/dexmouse/r/other").unwrap();
        assert_eq!((raw.channel.message_encoding.as_str(), &raw.data[..]), ("text/plain", &b"hello"[..]));
        assert!(raw.channel.schema.is_none());
        std::fs::remove_file(&path).unwrap();
    }
}
