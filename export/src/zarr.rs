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
//! Image chunks are written as episodes come, so memory holds the dataset's low-dimensional rows (a few hundred
//! bytes a row) but no images; the low-dimensional arrays are written at [`ZarrWriter::finish`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::ExportError;
use crate::shape::EpisodeRows;

/// Rows of a low-dimensional chunk: about 1 MiB of float32 per chunk.
fn chunk_rows(width: usize) -> usize {
    ((1 << 20) / (4 * width.max(1))).max(1)
}

struct LowDim {
    width: usize,
    names: Vec<String>,
    values: Vec<f32>,
}

struct Images {
    size: (u32, u32),
    frames: usize,
}

/// The writer of one replay buffer.
pub struct ZarrWriter {
    root: PathBuf,
    low_dim: BTreeMap<String, LowDim>,
    timestamps: Vec<f64>,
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
            timestamps: Vec::new(),
            images: BTreeMap::new(),
            episode_ends: Vec::new(),
        })
    }

    /// Rows so far.
    pub fn rows(&self) -> usize {
        self.timestamps.len()
    }

    /// Camera frames so far (all cameras).
    pub fn frames(&self) -> usize {
        self.images.values().map(|i| i.frames).sum()
    }

    /// Appends an episode (of the first one's [`Shape`](crate::shape::Shape): the caller checks); its frames
    /// are written now.
    pub fn add(&mut self, ep: EpisodeRows<'_>) -> Result<(), ExportError> {
        let first_row = self.rows();
        for (key, (size, jpegs)) in &ep.images {
            let dir = self.root.join("data").join(key);
            mkdir(&dir)?;
            for (k, jpeg) in jpegs.iter().enumerate() {
                write(&dir.join(format!("{}.0.0.0", first_row + k)), jpeg)?;
            }
            let images = self.images.entry(key.clone()).or_insert(Images { size: *size, frames: 0 });
            images.frames += jpegs.len();
        }
        for (key, (names, rows)) in ep.low_dim {
            let width = rows.first().map_or(0, Vec::len);
            let array = self.low_dim.entry(key).or_insert(LowDim { width, names, values: Vec::new() });
            array.values.extend(rows.iter().flatten().map(|&v| v as f32));
        }
        self.timestamps.extend(ep.times_ns.iter().map(|&t| t as f64 / 1e9));
        self.episode_ends.push(self.rows() as i64);
        Ok(())
    }

    /// Writes the arrays' metadata, the low-dimensional chunks and the episode ends, with `attrs` as the root's
    /// `.zattrs`.
    pub fn finish(self, mut attrs: serde_json::Value) -> Result<(), ExportError> {
        let rows = self.rows();
        let data = self.root.join("data");
        let mut names = serde_json::Map::new();
        for (key, array) in &self.low_dim {
            let dir = data.join(key);
            let per_chunk = chunk_rows(array.width);
            zarray(&dir, &[rows, array.width], &[per_chunk.min(rows.max(1)), array.width], "<f4", json!(null))?;
            for (c, chunk) in array.values.chunks(per_chunk * array.width.max(1)).enumerate() {
                let mut bytes: Vec<u8> = chunk.iter().flat_map(|v| v.to_le_bytes()).collect();
                // A last chunk shorter than the others is written whole, padded with the fill value.
                bytes.resize(per_chunk.min(rows.max(1)) * array.width * 4, 0);
                write(&dir.join(format!("{c}.0")), &bytes)?;
            }
            names.insert(key.clone(), json!(array.names));
        }
        let dir = data.join("timestamp");
        let per_chunk = chunk_rows(2);
        zarray(&dir, &[rows], &[per_chunk.min(rows.max(1))], "<f8", json!(null))?;
        for (c, chunk) in self.timestamps.chunks(per_chunk).enumerate() {
            let mut bytes: Vec<u8> = chunk.iter().flat_map(|v| v.to_le_bytes()).collect();
            bytes.resize(per_chunk.min(rows.max(1)) * 8, 0);
            write(&dir.join(c.to_string()), &bytes)?;
        }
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
