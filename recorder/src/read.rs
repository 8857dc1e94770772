//! Reading a recording back.

use std::collections::BTreeMap;
use std::path::Path;

use crate::RecorderError;

/// Messages per topic in the MCAP file at `path`.
pub fn message_counts(path: &Path) -> Result<BTreeMap<String, u64>, RecorderError> {
    let io = |reason: String| RecorderError::Io { path: path.display().to_string(), reason };
    let bytes = std::fs::read(path).map_err(|e| io(e.to_string()))?;
    let mut counts = BTreeMap::new();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| io(e.to_string()))? {
        let msg = msg.map_err(|e| io(e.to_string()))?;
        *counts.entry(msg.channel.topic.clone()).or_insert(0) += 1;
    }
    Ok(counts)
}
