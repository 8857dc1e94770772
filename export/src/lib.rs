//! From a recorded dataset to one a policy trains on: `dexmouse export DATASET --format lerobot|zarr -o OUT`.
//!
//! Each episode's streams are resampled onto one timeline at the export's rate from their recorded, clock-corrected
//! times, never from a frame index ([`resample`]); an episode whose streams leave a gap in it is skipped, with the
//! reason. Discarded episodes are gone from the dataset; failed ones are exported only when asked
//! ([`OutcomeFilter`]). The export is written to a temporary folder beside `OUT` and renamed to `OUT` once
//! complete, so an interrupted export leaves nothing that looks finished.
//!
//! Keys: `robot_hand_joint` (the hand's measured joints), `glove_joint` (the operator's, from the glove), in
//! teleoperation `arm_joint` and `arm_tip_pose`; `action` (the hand's command, then the arm's); `timestamp`;
//! `camera_<name>` (T, H, W, 3). Two formats: LeRobot's dataset v3.0 ([`lerobot`]: `observation.state` is the
//! measured hand's, the glove's and in teleoperation the arm's joints and tip, `action` the commands, each camera
//! an H.264 video) and diffusion policy's zarr replay buffer ([`zarr`]).

pub use dexmouse_recorder::cdr;
pub mod episode;
pub mod lerobot;
pub mod resample;
pub mod shape;
pub mod zarr;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use dexmouse_recorder::episode::{Dataset, EpisodeEntry, Outcome};
use serde::Serialize;

use episode::{Episode, Series};
use lerobot::video::VideoConfig;
use lerobot::{EpisodeInfo, LeRobotWriter};
use resample::{Error, Grid, latest_at_or_before, longest_gap, max_gap_ns};
use shape::{CameraRows, EpisodeRows, Shape};
use zarr::ZarrWriter;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The dataset could not be read.
    #[error("{path}: {reason}")]
    Dataset {
        /// Its folder.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// An episode's file could not be read.
    #[error("{file}: {reason}")]
    Episode {
        /// The file.
        file: String,
        /// What went wrong.
        reason: String,
    },
    /// The export could not be written.
    #[error("{path}: {reason}")]
    Write {
        /// The file or folder.
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// Nothing to export, or a configuration that cannot be.
    #[error("export: {0}")]
    Refused(String),
}

/// Which episodes by their marked outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum OutcomeFilter {
    /// Successes and unmarked episodes: failures only on request.
    #[default]
    NotFailed,
    /// Successes only.
    Success,
    /// Failures only.
    Failure,
    /// Every episode.
    Any,
}

impl OutcomeFilter {
    fn admits(self, outcome: Option<Outcome>) -> bool {
        match self {
            Self::NotFailed => outcome != Some(Outcome::Failure),
            Self::Success => outcome == Some(Outcome::Success),
            Self::Failure => outcome == Some(Outcome::Failure),
            Self::Any => true,
        }
    }
}

/// The dataset format written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// LeRobot's dataset v3.0: parquet tables and H.264 videos.
    #[default]
    LeRobot,
    /// Diffusion policy's zarr v2 replay buffer.
    Zarr,
}

/// What to export.
#[derive(Debug, Clone)]
pub struct ExportConfig {
    /// The format.
    pub format: Format,
    /// The dataset folder (the recorder's `--out`).
    pub dataset: PathBuf,
    /// The export's folder, which must not exist.
    pub out: PathBuf,
    /// Rows per second.
    pub fps: f64,
    /// Only these episodes (by number), if given.
    pub episodes: Option<Vec<u64>>,
    /// Which outcomes.
    pub outcome: OutcomeFilter,
    /// The longest a stream may go without a sample inside an episode's span (else the episode is skipped);
    /// `None`: [`resample::max_gap_ns`] of each stream.
    pub max_gap_ns: Option<u64>,
    /// LeRobot's videos: a keyframe every this many frames (LeRobot's `g`, 2 by default).
    pub video_gop: u32,
    /// LeRobot's videos: H.264's quantiser for every frame, 0 (best) to 51.
    pub video_qp: u8,
    /// LeRobot's packing of episodes into files.
    pub file_sizes: lerobot::FileSizes,
}

/// How an export is going, after each episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Episodes done (exported or skipped), and to do.
    pub done: usize,
    /// See `done`.
    pub total: usize,
    /// Rows written so far.
    pub rows: usize,
    /// Camera frames written so far (all cameras; for LeRobot, decoded and encoded).
    pub frames: usize,
    /// Seconds since the export started.
    pub elapsed_s: f64,
}

impl Progress {
    /// Seconds left, at the rate so far.
    pub fn left_s(&self) -> f64 {
        if self.done == 0 { f64::NAN } else { self.elapsed_s / self.done as f64 * (self.total - self.done) as f64 }
    }
}

/// One exported episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Exported {
    /// Its number in the dataset.
    pub episode: u64,
    /// Its task.
    pub task: String,
    /// Its marked outcome.
    pub outcome: Option<Outcome>,
    /// Rows.
    pub rows: usize,
    /// The span exported, s.
    pub seconds: f64,
    /// How far each stream's samples are from their grid points.
    pub resampling_error: BTreeMap<String, Error>,
}

/// What an export did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSummary {
    /// The export's folder.
    pub out: String,
    /// Rows per second.
    pub fps: f64,
    /// Episodes exported.
    pub exported: Vec<Exported>,
    /// Episodes left out, and why.
    pub skipped: Vec<(u64, String)>,
    /// Rows in all.
    pub rows: usize,
    /// Camera frames in all.
    pub frames: usize,
    /// The export's size on disk, bytes.
    pub bytes: u64,
    /// Wall time, s.
    pub seconds: f64,
}

/// The low-dimensional streams an episode contributes, by key, and the cameras.
fn streams(e: &Episode) -> Vec<(&'static str, &Series)> {
    let mut s = vec![("robot_hand_joint", &e.hand_state), ("hand_command", &e.hand_command)];
    for (key, series) in [
        ("glove_joint", &e.glove),
        ("arm_joint", &e.arm_state),
        ("arm_command", &e.arm_command),
        ("arm_tip_pose", &e.arm_tip),
    ] {
        if !series.times_ns.is_empty() {
            s.push((key, series));
        }
    }
    s
}

/// Resamples `e` onto a grid at `fps`: its rows, or why it cannot be exported.
fn rows(
    e: &Episode,
    fps: f64,
    max_gap: Option<u64>,
) -> Result<(EpisodeRows<'_>, BTreeMap<String, Error>, f64), String> {
    for (key, s) in [("hand/state", &e.hand_state), ("hand/command", &e.hand_command)] {
        if s.times_ns.is_empty() {
            return Err(format!("it has no {key}"));
        }
    }
    let series = streams(e);
    if let Some((key, _)) = series.iter().find(|(_, s)| s.values.first().is_some_and(Vec::is_empty)) {
        return Err(format!("{key} has no values"));
    }
    let mut all: Vec<(String, &[u64])> = series.iter().map(|(k, s)| ((*k).to_owned(), &s.times_ns[..])).collect();
    all.extend(e.cameras.iter().map(|(name, f)| (format!("camera_{name}"), &f.times_ns[..])));
    if let Some((key, _)) = all.iter().find(|(_, t)| t.is_empty()) {
        return Err(format!("{key} has no samples"));
    }
    let from = all.iter().map(|(_, t)| t[0]).max().unwrap_or(0);
    let to = all.iter().map(|(_, t)| t[t.len() - 1]).min().unwrap_or(0);
    let grid = Grid::over(from, to, fps).filter(|g| g.len >= 2).ok_or("its streams do not overlap")?;
    for (key, t) in &all {
        let allowed = max_gap.unwrap_or_else(|| max_gap_ns(t, fps));
        if let Some((at, gap)) = longest_gap(t, from, to).filter(|&(_, g)| g > allowed) {
            return Err(format!(
                "{key} has a gap of {:.0} ms, {:.2} s into the span (at most {:.0} ms allowed)",
                gap as f64 / 1e6,
                at.saturating_sub(from) as f64 / 1e9,
                allowed as f64 / 1e6
            ));
        }
    }
    let mut errors = BTreeMap::new();
    let mut picked = |key: &str, t: &[u64]| -> Result<Vec<usize>, String> {
        let (picks, error) = latest_at_or_before(t, &grid).ok_or_else(|| format!("{key} starts after the span"))?;
        errors.insert(key.to_owned(), error);
        Ok(picks)
    };
    let mut low_dim = BTreeMap::new();
    let mut action: Option<(Vec<String>, Vec<Vec<f64>>)> = None;
    for (key, s) in &series {
        let picks = picked(key, &s.times_ns)?;
        let rows: Vec<Vec<f64>> = picks.iter().map(|&i| s.values[i].clone()).collect();
        match *key {
            // The action: the hand's command, then the arm's.
            "hand_command" | "arm_command" => match &mut action {
                None => action = Some((s.names.clone(), rows)),
                Some((names, a)) => {
                    names.extend(s.names.iter().cloned());
                    a.iter_mut().zip(rows).for_each(|(row, more)| row.extend(more));
                }
            },
            _ => {
                low_dim.insert((*key).to_owned(), (s.names.clone(), rows));
            }
        }
    }
    if let Some(a) = action {
        low_dim.insert("action".to_owned(), a);
    }
    let mut images = BTreeMap::new();
    for (name, f) in &e.cameras {
        let key = format!("camera_{name}");
        let picks = picked(&key, &f.times_ns)?;
        images.insert(key, CameraRows { camera: name.clone(), size: f.size, picks });
    }
    let times_ns = (0..grid.len).map(|k| grid.time_ns(k)).collect();
    let seconds = (grid.time_ns(grid.len - 1) - grid.start_ns) as f64 / 1e9;
    Ok((EpisodeRows { low_dim, times_ns, images, frames: e }, errors, seconds))
}

/// The format's writer.
enum Sink {
    LeRobot(Box<LeRobotWriter>),
    Zarr(ZarrWriter),
}

impl Sink {
    fn rows(&self) -> usize {
        match self {
            Self::LeRobot(w) => w.rows(),
            Self::Zarr(w) => w.rows(),
        }
    }

    fn frames(&self) -> usize {
        match self {
            Self::LeRobot(w) => w.frames(),
            Self::Zarr(w) => w.frames(),
        }
    }

    /// Why `ep` cannot join the episodes before it, if it cannot.
    fn refuse(&self, shape: Option<&Shape>, ep: &EpisodeRows<'_>) -> Option<String> {
        let format = match self {
            Self::LeRobot(_) => LeRobotWriter::refuse(ep),
            Self::Zarr(_) => None,
        };
        format.or_else(|| shape.and_then(|s| s.mismatch(ep)))
    }

    fn add(&mut self, ep: EpisodeRows<'_>, info: EpisodeInfo<'_>) -> Result<(), ExportError> {
        match self {
            Self::LeRobot(w) => w.add(ep, info),
            Self::Zarr(w) => w.add(ep),
        }
    }

    fn finish(self, provenance: serde_json::Value) -> Result<(), ExportError> {
        match self {
            Self::LeRobot(w) => w.finish(provenance),
            Self::Zarr(w) => w.finish(provenance),
        }
    }
}

fn size_on_disk(path: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(path) else { return 0 };
    entries
        .filter_map(Result::ok)
        .map(|e| match e.file_type() {
            Ok(t) if t.is_dir() => size_on_disk(&e.path()),
            _ => e.metadata().map_or(0, |m| m.len()),
        })
        .sum()
}

/// Exports `config.dataset` to `config.out`, calling `progress` after each episode.
pub fn export(config: &ExportConfig, mut progress: impl FnMut(Progress)) -> Result<ExportSummary, ExportError> {
    let started = Instant::now();
    if !(config.fps.is_finite() && (0.5..=1000.0).contains(&config.fps)) {
        return Err(ExportError::Refused(format!("--fps {} is not within 0.5..=1000", config.fps)));
    }
    if config.format == Format::LeRobot && (config.fps.fract() != 0.0 || config.fps < 1.0) {
        return Err(ExportError::Refused(format!("--fps {}: a LeRobot dataset's rate is a whole number", config.fps)));
    }
    if config.video_qp > 51 {
        return Err(ExportError::Refused(format!("--video-qp {}: H.264's quantiser is 0 to 51", config.video_qp)));
    }
    if config.video_gop == 0 {
        return Err(ExportError::Refused("--video-gop 0: a keyframe every 0 frames".into()));
    }
    let dataset_err = |reason: String| ExportError::Dataset { path: config.dataset.display().to_string(), reason };
    if !config.dataset.join("index.jsonl").is_file() {
        return Err(dataset_err("not a dataset: it has no index.jsonl (the recorder's --out folder has one)".into()));
    }
    if config.out.exists() {
        return Err(ExportError::Refused(format!("{} exists: give a new folder", config.out.display())));
    }
    let dataset = Dataset::open(&config.dataset).map_err(|e| dataset_err(e.to_string()))?;
    let chosen: Vec<&EpisodeEntry> = dataset
        .entries()
        .iter()
        .filter(|e| config.episodes.as_ref().is_none_or(|ids| ids.contains(&e.id)))
        .filter(|e| config.outcome.admits(e.outcome))
        .collect();
    if let Some(ids) = &config.episodes
        && let Some(missing) = ids.iter().find(|id| !dataset.entries().iter().any(|e| e.id == **id))
    {
        return Err(dataset_err(format!("it has no episode {missing}")));
    }
    if chosen.is_empty() {
        return Err(ExportError::Refused("no episode of the dataset matches the selection".into()));
    }
    let name = config.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "export".into());
    let partial = config.out.with_file_name(format!(".{name}.partial-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&partial);
    let result = (|| {
        let mut writer = match config.format {
            Format::LeRobot => {
                let video = VideoConfig { fps: config.fps as u32, gop: config.video_gop, qp: config.video_qp };
                Sink::LeRobot(Box::new(LeRobotWriter::create(&partial, video, config.file_sizes)?))
            }
            Format::Zarr => Sink::Zarr(ZarrWriter::create(&partial)?),
        };
        let mut shape: Option<Shape> = None;
        let (mut exported, mut skipped) = (Vec::new(), Vec::new());
        for (k, entry) in chosen.iter().enumerate() {
            // An episode that does not read (a corrupt file, an image that is no JPEG) is skipped with the reason.
            let e = match episode::read(&config.dataset.join(&entry.file), &entry.rig) {
                Ok(e) => e,
                Err(why) => {
                    skipped.push((entry.id, why.to_string()));
                    progress(Progress {
                        done: k + 1,
                        total: chosen.len(),
                        rows: writer.rows(),
                        frames: writer.frames(),
                        elapsed_s: started.elapsed().as_secs_f64(),
                    });
                    continue;
                }
            };
            match rows(&e, config.fps, config.max_gap_ns) {
                Ok((r, resampling_error, seconds)) => match writer.refuse(shape.as_ref(), &r) {
                    Some(why) => skipped.push((entry.id, why)),
                    None => {
                        let n = r.times_ns.len();
                        shape.get_or_insert_with(|| Shape::of(&r));
                        let outcome = match entry.outcome {
                            Some(Outcome::Success) => "success",
                            Some(Outcome::Failure) => "failure",
                            None => "",
                        };
                        writer.add(r, EpisodeInfo { task: &entry.task, outcome, source_episode: entry.id })?;
                        let (task, outcome) = (entry.task.clone(), entry.outcome);
                        exported.push(Exported {
                            episode: entry.id,
                            task,
                            outcome,
                            rows: n,
                            seconds,
                            resampling_error,
                        });
                    }
                },
                Err(why) => skipped.push((entry.id, why)),
            }
            let elapsed_s = started.elapsed().as_secs_f64();
            let (rows, frames) = (writer.rows(), writer.frames());
            progress(Progress { done: k + 1, total: chosen.len(), rows, frames, elapsed_s });
        }
        if exported.is_empty() {
            return Err(ExportError::Refused(format!("every episode was skipped: {skipped:?}")));
        }
        let (rows, frames) = (writer.rows(), writer.frames());
        let attrs = serde_json::json!({
            "source": concat!("dexmouse ", env!("CARGO_PKG_VERSION")),
            "dataset": config.dataset.display().to_string(),
            "fps": config.fps,
            "episodes": exported.iter().map(|e| serde_json::json!({
                "episode": e.episode, "task": e.task, "outcome": e.outcome, "rows": e.rows,
                "resampling_error": e.resampling_error,
            })).collect::<Vec<_>>(),
        });
        writer.finish(attrs)?;
        Ok((exported, skipped, rows, frames))
    })();
    let (exported, skipped, rows, frames) = match result {
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&partial);
            return Err(e);
        }
    };
    // Renamed only if nothing has appeared at `OUT` meanwhile (a plain rename would replace an empty folder).
    use nix::fcntl::{AT_FDCWD, RenameFlags, renameat2};
    if let Err(e) = renameat2(AT_FDCWD, &partial, AT_FDCWD, &config.out, RenameFlags::RENAME_NOREPLACE) {
        let _ = std::fs::remove_dir_all(&partial);
        return Err(ExportError::Write {
            path: config.out.display().to_string(),
            reason: format!("renaming the export into place: {e}"),
        });
    }
    Ok(ExportSummary {
        out: config.out.display().to_string(),
        fps: config.fps,
        exported,
        skipped,
        rows,
        frames,
        bytes: size_on_disk(&config.out),
        seconds: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests;
