//! The MCAP side of the recorder.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::MessageHeader;

use crate::{RecorderError, dexmouse_header};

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

struct Channel {
    id: u16,
    next_seq: u32,
}

/// What was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SinkSummary {
    /// Messages written.
    pub messages: u64,
    /// Channels created.
    pub channels: u64,
}

/// An MCAP file being written: one channel per key.
pub struct McapSink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<String, Channel>,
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
            .profile("")
            .library(concat!("dexmouse-recorder ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| io_err(format!("cannot start the recording: {e}")))?;
        Ok(Self { path: path.to_path_buf(), writer, channels: HashMap::new(), messages: 0 })
    }

    fn err(&self, what: &str, e: impl std::fmt::Display) -> RecorderError {
        RecorderError::Io { path: self.path.display().to_string(), reason: format!("{what}: {e}") }
    }

    /// Messages written so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Channels so far.
    pub fn channel_count(&self) -> u64 {
        self.channels.len() as u64
    }

    /// Writes one sample, creating its channel on first sight.
    pub fn write(&mut self, s: Sample) -> Result<(), RecorderError> {
        let header = dexmouse_header(&s.encoding, &s.payload);
        if !self.channels.contains_key(&s.key) {
            let (message_encoding, type_name) = match s.encoding.split_once(';') {
                Some((prefix, ty)) if header.is_some() => (prefix.strip_prefix("application/").unwrap_or(prefix), ty),
                _ => (s.encoding.as_str(), ""),
            };
            let mut metadata = BTreeMap::new();
            metadata.insert("zenoh_key".to_owned(), s.key.clone());
            metadata.insert("zenoh_encoding".to_owned(), s.encoding.clone());
            if !type_name.is_empty() {
                metadata.insert("type".to_owned(), type_name.to_owned());
            }
            let topic = format!("/{}", s.key);
            let id = self
                .writer
                .add_channel(0, &topic, message_encoding, &metadata)
                .map_err(|e| self.err("adding a channel", e))?;
            self.channels.insert(s.key.clone(), Channel { id, next_seq: 0 });
        }
        let Some(ch) = self.channels.get_mut(&s.key) else { return Ok(()) };
        let (sequence, publish_time) = match header {
            Some(h) => (h.seq as u32, h.stamp_ns),
            None => (ch.next_seq, s.received_ns),
        };
        ch.next_seq = ch.next_seq.wrapping_add(1);
        let mh = MessageHeader { channel_id: ch.id, sequence, log_time: s.received_ns, publish_time };
        self.writer.write_to_known_channel(&mh, &s.payload).map_err(|e| self.err("writing", e))?;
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
        Ok(SinkSummary { messages: self.messages, channels: self.channels.len() as u64 })
    }
}

#[cfg(test)]
mod tests {
    use dexmouse_protocol::codec::encode_to_vec;
    use dexmouse_protocol::net::{Header, Health, LinkState, NetMessage};

    use super::*;

    #[test]
    fn our_messages_keep_their_stamps_and_foreign_ones_are_kept_raw() {
        let path = std::env::temp_dir().join(format!("dexmouse-sink-{}.mcap", std::process::id()));
        let mut sink = McapSink::create(&path).unwrap();
        let health = Health {
            header: Header { seq: 7, stamp_ns: 1_000 },
            agent: "edge".into(),
            link: LinkState::Up,
            uptime_s: 1.0,
            counters: vec![],
        };
        let ours = |received_ns| Sample {
            key: "dexmouse/r/health/edge".into(),
            encoding: Health::ENCODING.into(),
            payload: encode_to_vec(&health),
            received_ns,
        };
        sink.write(ours(5_000)).unwrap();
        for i in 0..3 {
            let foreign = Sample {
                key: "dexmouse/r/other".into(),
                encoding: "text/plain".into(),
                payload: format!("hello {i}").into_bytes(),
                received_ns: 9_000 + i,
            };
            sink.write(foreign).unwrap();
        }
        // A payload claiming to be ours but too short for a header is still recorded, raw.
        sink.write(Sample { payload: vec![0xFF], ..ours(6_000) }).unwrap();
        sink.flush().unwrap();
        assert_eq!(sink.finish().unwrap(), SinkSummary { messages: 5, channels: 2 });

        let bytes = std::fs::read(&path).unwrap();
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes).unwrap().map(Result::unwrap).collect();
        assert_eq!(msgs.len(), 5);
        let first = &msgs[0];
        assert_eq!(first.channel.topic, "/dexmouse/r/health/edge");
        assert_eq!(first.channel.message_encoding, "postcard");
        assert_eq!(first.channel.metadata["type"], "dexmouse.Health");
        assert_eq!((first.sequence, first.publish_time, first.log_time), (7, 1_000, 5_000));
        let foreign: Vec<_> = msgs.iter().filter(|m| m.channel.topic == "/dexmouse/r/other").collect();
        assert_eq!(foreign.len(), 3);
        assert_eq!(foreign[2].channel.message_encoding, "text/plain");
        assert_eq!((foreign[2].sequence, foreign[2].publish_time), (2, 9_002));
        assert_eq!(&foreign[2].data[..], b"hello 2");
        let short = msgs.iter().find(|m| m.data.len() == 1).unwrap();
        assert_eq!(short.publish_time, 6_000);
        std::fs::remove_file(&path).unwrap();
    }
}
