//! A diffusion-policy replay buffer in zarr v2, written by hand (JSON metadata and raw chunk files; no zarr crate):
//!
//! ```text
//! OUT/.zgroup  .zattrs                      {"zarr_format": 2}; the export's description
//! OUT/data/<key>/.zarray  0.0  1.0 ...      (T, D) little-endian float32, uncompressed, chunks along time
//! OUT/data/timestamp                        (T,) float64: each row's grid time, s since the Unix epoch
//! OUT/data/camera_<name>/0.0.0.0 ...        (T, H, W, 3) uint8, one chunk per frame: the recorded JPEG as it is,
//!                                           compressor {"id": "imagecodecs_jpeg"} (imagecodecs' numcodecs codec)
//! OUT/meta/episode_ends/.zarray  0          (E,) int64: each episode's end row (exclusive)
//! ```
//!
//! Chunks are written as episodes come: each image as its frame streams from the episode's file, each
//! low-dimensional chunk once it is full (the last at [`ZarrWriter::finish`], with every array's metadata). Memory
//! holds one chunk per array and no images, whatever the size of the dataset.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::ExportError;
use crate::shape::EpisodeRows;

/// An array along time whose full chunks are written as they fill: `width` elements of `elem` bytes a row.
struct Chunked {
    dir: PathBuf,
    /// `.0` after the chunk's number for a 2-D array, nothing for a 1-D one.
    suffix: &'static str,
    width: usize,
    elem: usize,
    per_chunk: usize,
    /// The chunk being filled.
    buffer: Vec<u8>,
    rows: usize,
    written: usize,
}

impl Chunked {
    /// About 1 MiB a chunk.
    fn new(dir: PathBuf, two_d: bool, width: usize, elem: usize) -> Self {
        Self::with_chunk(dir, two_d, width, elem, ((1 << 20) / (elem * width.max(1))).max(1))
    }

    fn with_chunk(dir: PathBuf, two_d: bool, width: usize, elem: usize, per_chunk: usize) -> Self {
        let suffix = if two_d { ".0" } else { "" };
        Self { dir, suffix, width, elem, per_chunk, buffer: Vec::new(), rows: 0, written: 0 }
    }

    /// Appends one row's bytes (`width * elem` of them).
    fn push(&mut self, row: impl IntoIterator<Item = u8>) -> Result<(), ExportError> {
        if self.buffer.is_empty() && self.written == 0 {
            mkdir(&self.dir)?;
        }
        self.buffer.extend(row);
        self.rows += 1;
        if self.rows.is_multiple_of(self.per_chunk) {
            write(&self.dir.join(format!("{}{}", self.written, self.suffix)), &self.buffer)?;
            self.written += 1;
            self.buffer.clear();
        }
        Ok(())
    }

    /// Writes the last chunk, padded with the fill value: its rows are the chunk's (an array shorter than one
    /// chunk is one chunk of its length). The rows per chunk.
    fn finish(&mut self) -> Result<usize, ExportError> {
        let chunk = if self.written == 0 { self.rows.max(1) } else { self.per_chunk };
        if !self.buffer.is_empty() {
            mkdir(&self.dir)?;
            self.buffer.resize(chunk * self.width * self.elem, 0);
            write(&self.dir.join(format!("{}{}", self.written, self.suffix)), &self.buffer)?;
            self.buffer = Vec::new();
        }
        Ok(chunk)
    }
}

struct LowDim {
    names: Vec<String>,
    array: Chunked,
}

struct Images {
    size: (u32, u32),
    frames: usize,
}

/// The writer of one replay buffer.
pub struct ZarrWriter {
    root: PathBuf,
    low_dim: BTreeMap<String, LowDim>,
    timestamps: Chunked,
    images: BTreeMap<String, Images>,
    episode_ends: Vec<i64>,
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    std::fs::write(path, bytes)
        .map_err(|e| ExportError::Write { path: path.display().to_string(), reason: e.to_string() })
}

fn mkdir(path: &Path) -> Result<(), ExportError> {
    std::fs::create_dir_all(path)
        .map_err(|e| ExportError::Write { path: path.display().to_string(), reason: e.to_string() })
}

fn group(path: &Path) -> Result<(), ExportError> {
    mkdir(path)?;
    write(&path.join(".zgroup"), br#"{"zarr_format": 2}"#)
}

fn zarray(
    path: &Path,
    shape: &[usize],
    chunks: &[usize],
    dtype: &str,
    compressor: serde_json::Value,
) -> Result<(), ExportError> {
    mkdir(path)?;
    let meta = json!({
        "zarr_format": 2,
        "shape": shape,
        "chunks": chunks,
        "dtype": dtype,
        "compressor": compressor,
        "fill_value": 0,
        "filters": null,
        "order": "C",
    });
    write(&path.join(".zarray"), serde_json::to_string_pretty(&meta).unwrap_or_default().as_bytes())
}

impl ZarrWriter {
    /// Starts a replay buffer in the folder `root` (which must not exist yet).
    pub fn create(root: &Path) -> Result<Self, ExportError> {
        group(root)?;
        group(&root.join("data"))?;
        group(&root.join("meta"))?;
        Ok(Self {
            root: root.to_owned(),
            low_dim: BTreeMap::new(),
            timestamps: Chunked::new(root.join("data").join("timestamp"), false, 1, 8),
            images: BTreeMap::new(),
            episode_ends: Vec::new(),
        })
    }

    /// Rows so far.
    pub fn rows(&self) -> usize {
        self.timestamps.rows
    }

    /// Camera frames so far (all cameras).
    pub fn frames(&self) -> usize {
        self.images.values().map(|i| i.frames).sum()
    }

    /// Appends an episode (of the first one's [`Shape`](crate::shape::Shape): the caller checks); its frames
    /// are written now.
    pub fn add(&mut self, ep: EpisodeRows<'_>) -> Result<(), ExportError> {
        let first_row = self.rows();
        for (key, camera) in &ep.images {
            let dir = self.root.join("data").join(key);
            mkdir(&dir)?;
            ep.each_frame(key, &mut |k, jpeg| write(&dir.join(format!("{}.0.0.0", first_row + k)), jpeg))?;
            let images = self.images.entry(key.clone()).or_insert(Images { size: camera.size, frames: 0 });
            images.frames += camera.picks.len();
        }
        for (key, (names, rows)) in ep.low_dim {
            let width = rows.first().map_or(0, Vec::len);
            let dir = self.root.join("data").join(&key);
            let low_dim =
                self.low_dim.entry(key).or_insert_with(|| LowDim { names, array: Chunked::new(dir, true, width, 4) });
            for row in &rows {
                low_dim.array.push(row.iter().flat_map(|&v| (v as f32).to_le_bytes()))?;
            }
        }
        for &t in &ep.times_ns {
            self.timestamps.push((t as f64 / 1e9).to_le_bytes())?;
        }
        self.episode_ends.push(self.rows() as i64);
        Ok(())
    }

    /// Writes the arrays' metadata, the low-dimensional chunks and the episode ends, with `attrs` as the root's
    /// `.zattrs`.
    pub fn finish(mut self, mut attrs: serde_json::Value) -> Result<(), ExportError> {
        let rows = self.rows();
        let data = self.root.join("data");
        let mut names = serde_json::Map::new();
        for (key, low_dim) in &mut self.low_dim {
            let (dir, width) = (low_dim.array.dir.clone(), low_dim.array.width);
            let chunk = low_dim.array.finish()?;
            zarray(&dir, &[rows, width], &[chunk, width], "<f4", json!(null))?;
            names.insert(key.clone(), json!(low_dim.names));
        }
        let chunk = self.timestamps.finish()?;
        zarray(&self.timestamps.dir, &[rows], &[chunk], "<f8", json!(null))?;
        for (key, images) in &self.images {
            let (w, h) = (images.size.0 as usize, images.size.1 as usize);
            zarray(&data.join(key), &[rows, h, w, 3], &[1, h, w, 3], "|u1", json!({"id": "imagecodecs_jpeg"}))?;
        }
        let ends = self.root.join("meta").join("episode_ends");
        zarray(&ends, &[self.episode_ends.len()], &[self.episode_ends.len().max(1)], "<i8", json!(null))?;
        let bytes: Vec<u8> = self.episode_ends.iter().flat_map(|v| v.to_le_bytes()).collect();
        write(&ends.join("0"), &bytes)?;
        if let Some(o) = attrs.as_object_mut() {
            o.insert("names".into(), serde_json::Value::Object(names));
        }
        write(&self.root.join(".zattrs"), serde_json::to_string_pretty(&attrs).unwrap_or_default().as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_chunks_are_written_as_they_fill_and_the_last_is_padded() {
        let dir = std::env::temp_dir().join(format!("dexmouse-zarr-chunks-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut a = Chunked::with_chunk(dir.join("a"), true, 2, 1, 3);
        for row in 1..=7u8 {
            a.push([row, row + 100]).unwrap();
            // Chunks 0 and 1 are on disk once their third row is in, before the array is finished.
            assert_eq!(dir.join("a/1.0").exists(), row >= 6, "after row {row}");
        }
        assert_eq!(a.finish().unwrap(), 3);
        let read = |name: &str| std::fs::read(dir.join("a").join(name)).unwrap();
        assert_eq!(read("0.0"), [1, 101, 2, 102, 3, 103]);
        assert_eq!(read("1.0"), [4, 104, 5, 105, 6, 106]);
        assert_eq!(read("2.0"), [7, 107, 0, 0, 0, 0], "the last chunk padded with the fill value");
        assert!(!dir.join("a/3.0").exists());

        // An array shorter than one chunk is one chunk of its own length, as before streaming.
        let mut b = Chunked::with_chunk(dir.join("b"), false, 1, 8, 1000);
        b.push(1.5f64.to_le_bytes()).unwrap();
        b.push(2.5f64.to_le_bytes()).unwrap();
        assert_eq!(b.finish().unwrap(), 2);
        assert_eq!(std::fs::read(dir.join("b/0")).unwrap().len(), 16);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
