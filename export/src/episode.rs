//! One recorded episode as time series: each stream's samples at their publish times (the recorder's clock-corrected
//! capture stamps), decoded from the episode's MCAP file.
//!
//! The file is streamed, one MCAP chunk at a time ([`mcap::io::MessageReader`]), never read whole. [`read`] keeps the
//! low-dimensional streams (a few hundred bytes a sample) and, of each camera, only its frames' times and places in
//! the file; [`Episode::each_frame`] streams the file again and hands out the frames an export picked, in row
//! order, holding only those a later row still needs. So an export's memory holds one chunk and the frames in
//! flight, whatever the length of the episode or the size of the dataset.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use crate::ExportError;
use crate::shape::{EachFrame, FrameSource};
use dexmouse_recorder::cdr;

/// A stream of vectors: one per sample, all of one length.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Series {
    /// Sample times, ns since the Unix epoch (the recording's publish times), increasing.
    pub times_ns: Vec<u64>,
    /// One vector per sample.
    pub values: Vec<Vec<f64>>,
    /// The vector's element names (joint names), where the stream has them.
    pub names: Vec<String>,
}

/// A camera's frames: their times and where they are in the file, not their pixels.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frames {
    /// Capture times, ns since the Unix epoch, increasing.
    pub times_ns: Vec<u64>,
    /// Each frame's place among the camera's messages in file order (frames are sorted by time; the file need
    /// not be).
    pub ordinals: Vec<u32>,
    /// Width and height (every frame's, or the episode is refused).
    pub size: (u32, u32),
}

/// The streams an export takes from an episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Episode {
    /// The hand's measured joints (`hand/state`).
    pub hand_state: Series,
    /// The hand's commanded joints (`hand/command`).
    pub hand_command: Series,
    /// The glove's joints as the recorder derives them (`glove/joints`).
    pub glove: Series,
    /// The arm's measured joints (`arm/state`), in teleoperation.
    pub arm_state: Series,
    /// The arm's commanded joints (`arm/command`).
    pub arm_command: Series,
    /// The arm's tip pose (`arm/tip`): x, y, z, qx, qy, qz, qw.
    pub arm_tip: Series,
    /// Each camera's frames, by name.
    pub cameras: BTreeMap<String, Frames>,
    /// The file, which [`Episode::each_frame`] reads again.
    pub path: PathBuf,
    /// The topics' prefix, `/dexmouse/<rig>/`.
    pub prefix: String,
}

impl Series {
    fn push(&mut self, time_ns: u64, value: Vec<f64>, names: &[String]) -> Result<(), String> {
        if let Some(first) = self.values.first() {
            if first.len() != value.len() {
                return Err(format!("a sample of {} values after samples of {}", value.len(), first.len()));
            }
        } else {
            self.names = names.to_vec();
        }
        self.times_ns.push(time_ns);
        self.values.push(value);
        Ok(())
    }
}

/// Sorts `times_ns` and `values` (one per time) by time; samples of one time keep their order (so the
/// latest-at-or-before pick takes the later).
fn sort_by_time<T: Default>(times_ns: &mut Vec<u64>, values: &mut Vec<T>) {
    let mut order: Vec<usize> = (0..times_ns.len()).collect();
    order.sort_by_key(|&i| (times_ns[i], i));
    let (t, v): (Vec<u64>, Vec<T>) = order.into_iter().map(|i| (times_ns[i], std::mem::take(&mut values[i]))).unzip();
    (*times_ns, *values) = (t, v);
}

/// Whether `name` is a camera's name as the camera agent accepts it: letters, digits, `-` and `_`.
pub fn is_camera_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// Reads the episode in `path` of rig `rig`.
pub fn read(path: &Path, rig: &str) -> Result<Episode, ExportError> {
    let file = path.display().to_string();
    let io = |reason: String| ExportError::Episode { file: file.clone(), reason };
    let prefix = format!("/dexmouse/{rig}/");
    let mut e = Episode { path: path.to_owned(), prefix: prefix.clone(), ..Episode::default() };
    for msg in messages(path).map_err(|e| io(e.to_string()))? {
        let msg = msg.map_err(|e| io(e.to_string()))?;
        let Some(stream) = msg.channel.topic.strip_prefix(&prefix) else { continue };
        let t = msg.publish_time;
        let bad = |e: String| io(format!("{}: message {}: {e}", msg.channel.topic, msg.sequence));
        let joints = |series: &mut Series| -> Result<(), ExportError> {
            let j = cdr::joint_state(&msg.data).map_err(|e| bad(e.to_string()))?;
            series.push(t, j.positions, &j.names).map_err(bad)
        };
        match stream {
            "hand/state" => joints(&mut e.hand_state)?,
            "hand/command" => joints(&mut e.hand_command)?,
            "glove/joints" => joints(&mut e.glove)?,
            "arm/state" => joints(&mut e.arm_state)?,
            "arm/command" => joints(&mut e.arm_command)?,
            "arm/tip" => {
                let pose = cdr::pose_stamped(&msg.data).map_err(|e| bad(e.to_string()))?;
                let names = ["x", "y", "z", "qx", "qy", "qz", "qw"].map(str::to_owned);
                e.arm_tip.push(t, pose.to_vec(), &names).map_err(bad)?;
            }
            // `camera/<name>` with a name as the camera agent allows (`[A-Za-z0-9_-]+`, so nothing of it can leave
            // the export's folder); `camera/<name>/timing` and anything else under `camera/` are not images.
            s if s.strip_prefix("camera/").is_some_and(is_camera_name) => {
                let name = &s["camera/".len()..];
                let (format, jpeg) = cdr::compressed_image(&msg.data).map_err(|e| bad(e.to_string()))?;
                if format != "jpeg" {
                    return Err(bad(format!("a {format:?} image: only jpeg is exported")));
                }
                let size = cdr::jpeg_size(jpeg).ok_or_else(|| bad("a JPEG without a frame header".into()))?;
                let frames = e.cameras.entry(name.to_owned()).or_default();
                if frames.times_ns.is_empty() {
                    frames.size = size;
                } else if frames.size != size {
                    return Err(bad(format!(
                        "a {}x{} frame in a camera of {}x{}",
                        size.0, size.1, frames.size.0, frames.size.1
                    )));
                }
                let ordinal = u32::try_from(frames.times_ns.len()).map_err(|_| bad("too many frames".into()))?;
                frames.times_ns.push(t);
                frames.ordinals.push(ordinal);
            }
            _ => {}
        }
    }
    for s in
        [&mut e.hand_state, &mut e.hand_command, &mut e.glove, &mut e.arm_state, &mut e.arm_command, &mut e.arm_tip]
    {
        sort_by_time(&mut s.times_ns, &mut s.values);
    }
    for f in e.cameras.values_mut() {
        sort_by_time(&mut f.times_ns, &mut f.ordinals);
    }
    Ok(e)
}

/// The messages of the MCAP file at `path`, in file order, read a chunk at a time.
fn messages(path: &Path) -> std::io::Result<mcap::io::MessageReader<BufReader<File>>> {
    Ok(mcap::io::MessageReader::new(BufReader::with_capacity(1 << 16, File::open(path)?)))
}

impl FrameSource for Episode {
    fn each_frame(&self, camera: &str, picks: &[usize], each: &mut EachFrame<'_>) -> Result<(), ExportError> {
        let file = self.path.display().to_string();
        let io = |reason: String| ExportError::Episode { file: file.clone(), reason };
        let frames = self.cameras.get(camera).ok_or_else(|| io(format!("no camera {camera:?}")))?;
        let wanted = picks
            .iter()
            .map(|&i| frames.ordinals.get(i).copied().ok_or_else(|| io(format!("camera {camera:?} has no frame {i}"))))
            .collect::<Result<Vec<u32>, _>>()?;
        let mut order = InOrder::new(wanted);
        let topic = format!("{}camera/{camera}", self.prefix);
        let mut ordinal = 0u32;
        for msg in messages(&self.path).map_err(|e| io(e.to_string()))? {
            if order.done() {
                break;
            }
            let msg = msg.map_err(|e| io(e.to_string()))?;
            if msg.channel.topic != topic {
                continue;
            }
            let (_, jpeg) =
                cdr::compressed_image(&msg.data).map_err(|e| io(format!("{topic}: message {}: {e}", msg.sequence)))?;
            order.arrive(ordinal, jpeg, each)?;
            ordinal += 1;
        }
        if !order.done() {
            return Err(io(format!("{topic}: the file changed while it was exported (frames are missing)")));
        }
        Ok(())
    }
}

/// Hands out the frames rows pick, in row order, as they arrive in file order: each frame is read once and kept
/// only until the last row that needs it, so in a file in time order it holds one frame.
#[derive(Debug)]
pub struct InOrder {
    /// Each row's frame, by its place in the file.
    wanted: Vec<u32>,
    /// Each wanted frame's last row.
    last_row: HashMap<u32, usize>,
    /// Frames read and still wanted.
    held: HashMap<u32, Vec<u8>>,
    next_row: usize,
    most_held: usize,
}

impl InOrder {
    /// Rows that want, each, the frame at `wanted[row]` (its place in file order).
    pub fn new(wanted: Vec<u32>) -> Self {
        let last_row = wanted.iter().enumerate().map(|(row, &o)| (o, row)).collect();
        Self { wanted, last_row, held: HashMap::new(), next_row: 0, most_held: 0 }
    }

    /// Whether every row has had its frame.
    pub fn done(&self) -> bool {
        self.next_row == self.wanted.len()
    }

    /// The most frames held at once so far.
    pub fn most_held(&self) -> usize {
        self.most_held
    }

    /// Takes the frame at `ordinal` in file order and calls `each(row, frame)` for every row, in order, whose frame
    /// has now arrived.
    pub fn arrive<E>(&mut self, ordinal: u32, frame: &[u8], each: &mut EachFrame<'_, E>) -> Result<(), E> {
        if self.last_row.get(&ordinal).is_none_or(|&last| last < self.next_row) {
            return Ok(());
        }
        self.held.insert(ordinal, frame.to_vec());
        self.most_held = self.most_held.max(self.held.len());
        while let Some(&o) = self.wanted.get(self.next_row) {
            let Some(frame) = self.held.get(&o) else { break };
            each(self.next_row, frame)?;
            if self.last_row[&o] == self.next_row {
                self.held.remove(&o);
            }
            self.next_row += 1;
        }
        Ok(())
    }
}
