//! Recovering a recording whose writer died (SIGKILL, power loss): every message up to the last complete chunk,
//! into a new, finished and indexed file.
//!
//! The recorder closes a chunk and flushes it every second, so what a crash loses is the chunk being filled, at
//! most the last second. The reader here goes through the file linearly without requiring its end (summary,
//! footer, end magic) and stops at the first record it cannot read: the half-written one.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::read::{LinearReader, Options};
use mcap::records::Record;

use crate::RecorderError;

/// What a recovery found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Recovered {
    /// Messages copied.
    pub messages: u64,
    /// Messages per topic.
    pub per_topic: BTreeMap<String, u64>,
    /// Metadata records copied.
    pub metadata: u64,
    /// Why reading stopped before the end, if it did (the input was cut off).
    pub stopped_at: Option<String>,
}

/// The default output of [`recover`] for `input`: beside it, `NAME.recovered.mcap`.
pub fn default_output(input: &Path) -> PathBuf {
    let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Copies every readable message and metadata record of `input` into a complete, indexed MCAP at `output`.
pub fn recover(input: &Path, output: &Path) -> Result<Recovered, RecorderError> {
    let err = |path: &Path, reason: String| RecorderError::Io { path: path.display().to_string(), reason };
    if input == output {
        return Err(err(output, "the output must not be the input".into()));
    }
    let bytes = std::fs::read(input).map_err(|e| err(input, e.to_string()))?;
    let file = File::create(output).map_err(|e| err(output, format!("cannot create: {e}")))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .library(concat!("dexmouse-recover ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| err(output, e.to_string()))?;
    let mut out = Recovered { messages: 0, per_topic: BTreeMap::new(), metadata: 0, stopped_at: None };

    // Top-level records first: metadata (chunks are read below, message by message).
    let reader = LinearReader::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| err(input, format!("not an MCAP file: {e}")))?;
    let mut footer = false;
    for record in reader {
        match record {
            Ok(Record::Metadata(m)) => {
                writer.write_metadata(&m).map_err(|e| err(output, e.to_string()))?;
                out.metadata += 1;
            }
            Ok(Record::Footer(_)) => footer = true,
            Ok(_) => {}
            Err(_) => break,
        }
    }
    let stream = mcap::MessageStream::new_with_options(&bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| err(input, e.to_string()))?;
    for message in stream {
        match message {
            Ok(m) => {
                writer.write(&m).map_err(|e| err(output, e.to_string()))?;
                out.messages += 1;
                *out.per_topic.entry(m.channel.topic.clone()).or_insert(0) += 1;
            }
            Err(e) => {
                out.stopped_at = Some(e.to_string());
                break;
            }
        }
    }
    // A writer killed between two writes leaves whole records and no footer: cut off all the same.
    if out.stopped_at.is_none() && !footer {
        out.stopped_at = Some("the end of the file, which has no footer (its writer never finished it)".into());
    }
    writer.finish().map_err(|e| err(output, e.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::translate::Record;
    use crate::writer::McapSink;

    #[test]
    fn a_file_that_ends_between_records_without_its_footer_is_reported_cut_off() {
        let dir = std::env::temp_dir().join(format!("dexmouse-recover-unit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (path, out) = (dir.join("e.mcap"), dir.join("r.mcap"));
        let mut sink = McapSink::create(&path).unwrap();
        let rec = |k: u64| Record {
            topic: "/raw".into(),
            schema: None,
            message_encoding: "application/octet-stream".into(),
            data: vec![k as u8; 16],
            seq: Some(k),
            stamp_ns: Some(k),
            source: None,
        };
        for k in 0..10 {
            sink.write(&rec(k), k, k).unwrap();
        }
        // Flushed whole: what a recorder killed between two flushes leaves.
        sink.flush().unwrap();
        let cut = std::fs::read(&path).unwrap();
        sink.finish().unwrap();
        let complete = std::fs::read(&path).unwrap();
        std::fs::write(&path, &cut).unwrap();
        let r = recover(&path, &out).unwrap();
        assert_eq!(r.messages, 10);
        assert!(r.stopped_at.as_deref().is_some_and(|w| w.contains("no footer")), "{:?}", r.stopped_at);
        std::fs::write(&path, &complete).unwrap();
        assert_eq!(recover(&path, &out).unwrap().stopped_at, None, "a finished file is complete");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
