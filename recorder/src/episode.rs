//! A dataset: a folder of episodes, one MCAP file each, and `index.jsonl`, one line per finished episode.
//!
//! The index is rewritten whole (to a temporary file, then renamed over the old one) whenever an episode ends, is
//! marked or discarded, so a crash leaves either the old index or the new one, never half of one.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::RecorderError;
use crate::writer::StreamCount;

/// How an episode went, as the operator marked it (defined with the episode replies, which carry it).
pub use dexmouse_net::contracts::{Outcome, UnknownOutcome};

/// One line of the index.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    /// The episode's number, from 1.
    pub id: u64,
    /// Its file, relative to the dataset folder.
    pub file: String,
    /// The task label.
    pub task: String,
    /// The outcome, if marked.
    pub outcome: Option<Outcome>,
    /// The rig.
    pub rig: String,
    /// Start and end, ns since the Unix epoch on the recorder's clock.
    pub start_ns: u64,
    /// End.
    pub end_ns: u64,
    /// Duration, s.
    pub duration_s: f64,
    /// Messages and gaps per stream.
    pub streams: BTreeMap<String, StreamCount>,
}

/// The file name of episode `id`.
pub fn episode_file(id: u64) -> String {
    format!("episode-{id:06}.mcap")
}

/// A dataset folder and its index.
#[derive(Debug)]
pub struct Dataset {
    dir: PathBuf,
    entries: Vec<EpisodeEntry>,
    next_id: u64,
}

impl Dataset {
    /// Opens (or creates) the dataset in `dir`, continuing its numbering.
    pub fn open(dir: &Path) -> Result<Self, RecorderError> {
        let io = |reason: String| RecorderError::Io { path: dir.display().to_string(), reason };
        std::fs::create_dir_all(dir).map_err(|e| io(format!("cannot create the dataset folder: {e}")))?;
        let index = dir.join("index.jsonl");
        let mut entries = Vec::new();
        if let Ok(text) = std::fs::read_to_string(&index) {
            for (n, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
                let e: EpisodeEntry = serde_json::from_str(line).map_err(|e| RecorderError::Io {
                    path: index.display().to_string(),
                    reason: format!("line {}: {e}", n + 1),
                })?;
                entries.push(e);
            }
        }
        // Continue after every episode in the index and every episode file on disk (one cut off by a crash
        // has a file but no index line, and must not be overwritten).
        let on_disk = std::fs::read_dir(dir)
            .map_err(|e| io(e.to_string()))?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter_map(|name| name.strip_prefix("episode-")?.split('.').next()?.parse::<u64>().ok())
            .max()
            .unwrap_or(0);
        let next_id = entries.iter().map(|e| e.id).max().unwrap_or(0).max(on_disk) + 1;
        Ok(Self { dir: dir.to_path_buf(), entries, next_id })
    }

    /// The folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The finished episodes.
    pub fn entries(&self) -> &[EpisodeEntry] {
        &self.entries
    }

    /// Takes the next episode id and returns it with its file's path.
    pub fn next_episode(&mut self) -> (u64, PathBuf) {
        let id = self.next_id;
        self.next_id += 1;
        (id, self.dir.join(episode_file(id)))
    }

    /// Adds a finished episode to the index.
    pub fn add(&mut self, entry: EpisodeEntry) -> Result<(), RecorderError> {
        self.entries.push(entry);
        self.save()
    }

    /// Marks the last finished episode's outcome; returns its id.
    pub fn mark_last(&mut self, outcome: Outcome) -> Result<Option<u64>, RecorderError> {
        let Some(last) = self.entries.last_mut() else { return Ok(None) };
        last.outcome = Some(outcome);
        let id = last.id;
        self.save()?;
        Ok(Some(id))
    }

    /// Removes the last finished episode, file and index line; returns its id.
    pub fn discard_last(&mut self) -> Result<Option<u64>, RecorderError> {
        let Some(last) = self.entries.pop() else { return Ok(None) };
        let _ = std::fs::remove_file(self.dir.join(&last.file));
        self.save()?;
        Ok(Some(last.id))
    }

    fn save(&self) -> Result<(), RecorderError> {
        let index = self.dir.join("index.jsonl");
        let tmp = self.dir.join(".index.jsonl.tmp");
        let io = |e: std::io::Error| RecorderError::Io { path: index.display().to_string(), reason: e.to_string() };
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        for e in &self.entries {
            let line = serde_json::to_string(e).unwrap_or_default();
            writeln!(f, "{line}").map_err(io)?;
        }
        f.sync_all().map_err(io)?;
        std::fs::rename(&tmp, &index).map_err(io)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(id: u64) -> EpisodeEntry {
        EpisodeEntry {
            id,
            file: episode_file(id),
            task: "pick".into(),
            outcome: None,
            rig: "r".into(),
            start_ns: 1,
            end_ns: 2_000_000_001,
            duration_s: 2.0,
            streams: BTreeMap::from([(
                "/dexmouse/r/glove/state".to_owned(),
                StreamCount { count: 200, gaps: 1, ..Default::default() },
            )]),
        }
    }

    #[test]
    fn the_index_survives_reopening_and_numbering_continues() {
        let dir = std::env::temp_dir().join(format!("dexmouse-dataset-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut d = Dataset::open(&dir).unwrap();
        let (id, path) = d.next_episode();
        assert_eq!((id, path.file_name().unwrap().to_str().unwrap()), (1, "episode-000001.mcap"));
        std::fs::write(&path, b"x").unwrap();
        d.add(entry(1)).unwrap();
        assert_eq!(d.mark_last(Outcome::Success).unwrap(), Some(1));
        // A crash leaves episode 2's file without an index line: the next one is 3.
        let (id, path) = d.next_episode();
        std::fs::write(&path, b"cut off").unwrap();
        assert_eq!(id, 2);
        let mut d = Dataset::open(&dir).unwrap();
        assert_eq!(d.entries().len(), 1);
        assert_eq!(d.entries()[0].outcome, Some(Outcome::Success));
        assert_eq!(d.next_episode().0, 3);
        assert_eq!(d.discard_last().unwrap(), Some(1));
        assert!(!dir.join("episode-000001.mcap").exists());
        assert!(Dataset::open(&dir).unwrap().entries().is_empty());
        std::fs::write(dir.join("index.jsonl"), "{not json}\n").unwrap();
        assert!(Dataset::open(&dir).unwrap_err().to_string().contains("line 1"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
