//! A LeRobot dataset, codebase version 3.0:
//!
//! ```text
//! OUT/meta/info.json                                  features, fps, counts, paths (written last)
//! OUT/meta/stats.json                                 min max mean std count q01 q10 q50 q90 q99 per feature
//! OUT/meta/tasks.parquet                              task_index, task (the pandas index)
//! OUT/meta/episodes/chunk-000/file-000.parquet        one row per episode: length, rows, video spans, outcome
//! OUT/data/chunk-000/file-000.parquet                 observation.state, action, timestamp, frame_index, ...
//! OUT/videos/observation.images.<cam>/chunk-000/file-000.mp4   H.264 yuv420p, frame i at i/fps exactly
//! OUT/meta/dexmouse.json                              where the export came from, per-episode outcomes
//! ```
//!
//! Episodes are packed into files as LeRobot packs them: a data file takes episodes (one row group each) until it
//! passes 100 MB, a video file until it passes 200 MB ([`FileSizes`]); each episode's frames in a video file start at its
//! `from_timestamp`, with a keyframe. Frames stream from the episode's file one at a time, decoded, encoded and
//! written, so memory holds one MCAP chunk and one frame per camera, one episode's low-dimensional rows and the
//! per-episode statistics: not the episode's video, nor the dataset.

pub mod mp4;
pub mod stats;
pub mod tables;
pub mod video;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde_json::json;

use crate::ExportError;
use crate::shape::EpisodeRows;
use mp4::Mp4File;
use stats::{DatasetStats, Stats};
use tables::{DataFile, EpisodeFrames, EpisodeRow, VideoSpan};
use video::{ImageHistogram, VideoConfig, VideoEncoder};

/// LeRobot's packing: files per chunk folder.
const CHUNKS_SIZE: i64 = 1000;

/// How episodes are packed into files: a file takes episodes until it reaches this size (LeRobot's
/// `data_files_size_in_mb` and `video_files_size_in_mb`, 100 and 200 by default); 0 puts each episode in its own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileSizes {
    /// A data file's size, MB.
    pub data_mb: u64,
    /// A video file's size, MB.
    pub video_mb: u64,
}

impl Default for FileSizes {
    fn default() -> Self {
        Self { data_mb: 100, video_mb: 200 }
    }
}

/// The low-dimensional keys that make `observation.state`, in order, with their names' prefix.
const STATE: [(&str, &str); 4] =
    [("robot_hand_joint", "hand"), ("glove_joint", "glove"), ("arm_joint", "arm"), ("arm_tip_pose", "arm_tip")];

/// Where a file goes: (chunk, file) of LeRobot's numbering, advanced after `CHUNKS_SIZE` files.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct FileIndex {
    chunk: i64,
    file: i64,
}

impl FileIndex {
    fn next(self) -> Self {
        if self.file + 1 >= CHUNKS_SIZE {
            Self { chunk: self.chunk + 1, file: 0 }
        } else {
            Self { file: self.file + 1, ..self }
        }
    }

    fn path(self, root: &Path, folder: &str, ext: &str) -> PathBuf {
        root.join(folder).join(format!("chunk-{:03}", self.chunk)).join(format!("file-{:03}.{ext}", self.file))
    }
}

struct Camera {
    size: (u32, u32),
    at: FileIndex,
    file: Option<Mp4File>,
}

/// What the export knows of an episode besides its rows.
#[derive(Debug, Clone, Copy)]
pub struct EpisodeInfo<'a> {
    /// Its task's text.
    pub task: &'a str,
    /// Its marked outcome, as text (`success`, `failure`) or empty.
    pub outcome: &'a str,
    /// Its number in the recorded dataset.
    pub source_episode: u64,
}

/// The writer of one LeRobot dataset.
pub struct LeRobotWriter {
    root: PathBuf,
    video: VideoConfig,
    sizes: FileSizes,
    /// observation.state's and action's element names, from the first episode.
    features: Option<(Vec<String>, Vec<String>)>,
    data_at: FileIndex,
    data: Option<DataFile>,
    cameras: BTreeMap<String, Camera>,
    tasks: Vec<String>,
    episodes: Vec<EpisodeRow>,
    stats: DatasetStats,
    rows: usize,
    frames: usize,
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> ExportError {
    ExportError::Write { path: path.display().to_string(), reason: e.to_string() }
}

fn mkdir(path: &Path) -> Result<(), ExportError> {
    std::fs::create_dir_all(path).map_err(|e| write_err(path, e))
}

/// `camera_<name>` (the rows' key) as LeRobot's `observation.images.<name>`.
fn image_key(key: &str) -> String {
    format!("observation.images.{}", key.strip_prefix("camera_").unwrap_or(key))
}

impl LeRobotWriter {
    /// Starts a dataset in `root` (which must not exist yet), at `video.fps` frames a second, packing episodes
    /// into files of `sizes`.
    pub fn create(root: &Path, video: VideoConfig, sizes: FileSizes) -> Result<Self, ExportError> {
        mkdir(&root.join("meta"))?;
        Ok(Self {
            root: root.to_owned(),
            video,
            sizes,
            features: None,
            data_at: FileIndex::default(),
            data: None,
            cameras: BTreeMap::new(),
            tasks: Vec::new(),
            episodes: Vec::new(),
            stats: DatasetStats::default(),
            rows: 0,
            frames: 0,
        })
    }

    /// Rows so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Video frames encoded so far (all cameras).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Why `ep` cannot be written as LeRobot stores video (odd sizes), if it cannot.
    pub fn refuse(ep: &EpisodeRows<'_>) -> Option<String> {
        ep.images
            .iter()
            .find(|(_, c)| c.size.0 % 2 != 0 || c.size.1 % 2 != 0 || c.size.0 > 4096 || c.size.1 > 4096)
            .map(|(k, c)| format!("{k} is {}x{}: H.264 in yuv420p takes even sizes up to 4096", c.size.0, c.size.1))
    }

    fn state_rows(ep: &EpisodeRows<'_>) -> (Vec<String>, Vec<Vec<f64>>) {
        let mut names = Vec::new();
        let mut rows = vec![Vec::new(); ep.times_ns.len()];
        for (key, prefix) in STATE {
            let Some((n, r)) = ep.low_dim.get(key) else { continue };
            let width = r.first().map_or(0, Vec::len);
            if n.len() == width {
                names.extend(n.iter().map(|n| format!("{prefix}.{n}")));
            } else {
                names.extend((0..width).map(|i| format!("{prefix}.{i}")));
            }
            rows.iter_mut().zip(r).for_each(|(row, more)| row.extend(more));
        }
        (names, rows)
    }

    /// Appends an episode (check [`LeRobotWriter::refuse`] and the shape first): its rows, its frames encoded.
    pub fn add(&mut self, ep: EpisodeRows<'_>, info: EpisodeInfo<'_>) -> Result<(), ExportError> {
        if let Some(why) = Self::refuse(&ep) {
            return Err(write_err(&self.root, why));
        }
        let len = ep.times_ns.len();
        let episode_index = self.episodes.len() as i64;
        let (state_names, state) = Self::state_rows(&ep);
        let (action_names, action): (&[String], &[Vec<f64>]) =
            ep.low_dim.get("action").map_or((&[], &[]), |(names, rows)| (names, rows));
        self.features.get_or_insert_with(|| (state_names, action_names.to_vec()));
        let task_index = match self.tasks.iter().position(|t| t == info.task) {
            Some(k) => k,
            None => {
                self.tasks.push(info.task.to_owned());
                self.tasks.len() - 1
            }
        } as i64;

        // Videos first: a frame that does not decode skips nothing else written.
        let mut videos = Vec::new();
        for (key, rows) in &ep.images {
            let size = rows.size;
            let camera =
                self.cameras.entry(key.clone()).or_insert(Camera { size, at: FileIndex::default(), file: None });
            let lerobot_key = image_key(key);
            let folder = format!("videos/{lerobot_key}");
            if camera.file.is_none() {
                let path = camera.at.path(&self.root, &folder, "mp4");
                mkdir(path.parent().unwrap_or(&self.root))?;
                let file = Mp4File::create(&path, self.video.fps, size.0 as u16, size.1 as u16)
                    .map_err(|e| write_err(&path, e))?;
                camera.file = Some(file);
            }
            let path = camera.at.path(&self.root, &folder, "mp4");
            let file = camera.file.as_mut().ok_or_else(|| write_err(&path, "no open video file"))?;
            let first = file.frames();
            let mut encoder =
                VideoEncoder::new(self.video, size.0 as usize, size.1 as usize).map_err(|e| write_err(&path, e))?;
            encoder.keyframe_next();
            let mut histogram = ImageHistogram::default();
            // The frames stream from the episode's file in row order: one is decoded and encoded at a time.
            ep.each_frame(key, &mut |frame, jpeg| {
                let access_unit = encoder.encode_jpeg(jpeg, frame, &mut histogram).map_err(|e| write_err(&path, e))?;
                file.push(&access_unit).map_err(|e| write_err(&path, e))
            })?;
            self.frames += rows.picks.len();
            let fps = f64::from(self.video.fps);
            videos.push(VideoSpan {
                chunk_index: camera.at.chunk,
                file_index: camera.at.file,
                from_timestamp: first as f64 / fps,
                to_timestamp: (first + len) as f64 / fps,
            });
            self.stats.add(&lerobot_key, Stats::of_image(&histogram));
            if file.bytes() >= self.sizes.video_mb << 20 {
                if let Some(done) = camera.file.take() {
                    done.finish().map_err(|e| write_err(&path, e))?;
                }
                camera.at = camera.at.next();
            }
        }

        let path = self.data_at.path(&self.root, "data", "parquet");
        if self.data.is_none() {
            mkdir(path.parent().unwrap_or(&self.root))?;
            let schema = tables::data_schema(&[
                ("observation.state".into(), state.first().map_or(0, Vec::len)),
                ("action".into(), action.first().map_or(0, Vec::len)),
            ]);
            self.data = Some(DataFile::create(&path, schema).map_err(|e| write_err(&path, e))?);
        }
        let data = self.data.as_mut().ok_or_else(|| write_err(&path, "no open data file"))?;
        let first_index = self.rows as i64;
        let fps = f64::from(self.video.fps);
        data.append(&EpisodeFrames { vectors: vec![&state, action], episode_index, first_index, task_index, fps })
            .map_err(|e| write_err(&path, e))?;
        self.episodes.push(EpisodeRow {
            episode_index,
            task: info.task.to_owned(),
            length: len as i64,
            data_chunk_index: self.data_at.chunk,
            data_file_index: self.data_at.file,
            dataset_from_index: first_index,
            dataset_to_index: first_index + len as i64,
            videos,
            source_episode: info.source_episode as i64,
            outcome: info.outcome.to_owned(),
        });
        if data.bytes() as u64 >= self.sizes.data_mb << 20 {
            if let Some(done) = self.data.take() {
                done.close().map_err(|e| write_err(&path, e))?;
            }
            self.data_at = self.data_at.next();
        }

        self.stats.add("observation.state", Stats::of_rows(&state));
        self.stats.add("action", Stats::of_rows(action));
        self.stats.add("timestamp", Stats::of_scalars((0..len).map(|i| ((i as f64 / fps) as f32).into())));
        self.stats.add("frame_index", Stats::of_scalars((0..len).map(|i| i as f64)));
        self.stats.add("episode_index", Stats::of_scalars(std::iter::repeat_n(episode_index as f64, len)));
        self.stats.add("index", Stats::of_scalars((0..len).map(|i| (first_index + i as i64) as f64)));
        self.stats.add("task_index", Stats::of_scalars(std::iter::repeat_n(task_index as f64, len)));
        self.rows += len;
        Ok(())
    }

    /// Closes the files, writes the metadata (`meta/info.json` last) with `provenance` as `meta/dexmouse.json`.
    pub fn finish(mut self, provenance: serde_json::Value) -> Result<(), ExportError> {
        let data_path = self.data_at.path(&self.root, "data", "parquet");
        if let Some(done) = self.data.take() {
            done.close().map_err(|e| write_err(&data_path, e))?;
        }
        let mut features = serde_json::Map::new();
        let (state_names, action_names) = self.features.clone().unwrap_or_default();
        features.insert(
            "observation.state".into(),
            json!({"dtype": "float32", "shape": [state_names.len()], "names": state_names}),
        );
        features
            .insert("action".into(), json!({"dtype": "float32", "shape": [action_names.len()], "names": action_names}));
        let fps = self.video.fps;
        let mut video_keys = Vec::new();
        for (key, camera) in &mut self.cameras {
            let lerobot_key = image_key(key);
            let path = camera.at.path(&self.root, &format!("videos/{lerobot_key}"), "mp4");
            if let Some(done) = camera.file.take() {
                done.finish().map_err(|e| write_err(&path, e))?;
            }
            let (w, h) = camera.size;
            features.insert(
                lerobot_key.clone(),
                json!({
                    "dtype": "video",
                    "shape": [h, w, 3],
                    "names": ["height", "width", "channels"],
                    "info": {
                        "video.height": h, "video.width": w, "video.codec": "h264", "video.pix_fmt": "yuv420p",
                        "video.is_depth_map": false, "video.fps": fps, "video.channels": 3,
                        "video.g": self.video.gop, "has_audio": false,
                    },
                }),
            );
            video_keys.push(lerobot_key);
        }
        features.insert("timestamp".into(), json!({"dtype": "float32", "shape": [1], "names": null}));
        for name in ["frame_index", "episode_index", "index", "task_index"] {
            features.insert(name.into(), json!({"dtype": "int64", "shape": [1], "names": null}));
        }
        let meta = self.root.join("meta");
        let episodes_path = meta.join("episodes").join("chunk-000").join("file-000.parquet");
        mkdir(episodes_path.parent().unwrap_or(&meta))?;
        tables::write_episodes(&episodes_path, &self.episodes, &video_keys)
            .map_err(|e| write_err(&episodes_path, e))?;
        let tasks_path = meta.join("tasks.parquet");
        tables::write_tasks(&tasks_path, &self.tasks).map_err(|e| write_err(&tasks_path, e))?;
        let write_json = |name: &str, value: &serde_json::Value| {
            let path = meta.join(name);
            let text = serde_json::to_string_pretty(value).unwrap_or_default();
            std::fs::write(&path, text).map_err(|e| write_err(&path, e))
        };
        write_json("stats.json", &self.stats.to_json())?;
        write_json("dexmouse.json", &provenance)?;
        let e = self.episodes.len();
        let info = json!({
            "codebase_version": "v3.0",
            "robot_type": "dexmouse",
            "fps": fps,
            "total_episodes": e,
            "total_frames": self.rows,
            "total_tasks": self.tasks.len(),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": self.sizes.data_mb,
            "video_files_size_in_mb": self.sizes.video_mb,
            "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
            "video_path": if video_keys.is_empty() {
                serde_json::Value::Null
            } else {
                json!("videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4")
            },
            "splits": {"train": format!("0:{e}")},
            "features": features,
        });
        write_json("info.json", &info)
    }
}
