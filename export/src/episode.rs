//! One recorded episode as time series: each stream's samples at their publish times (the recorder's clock-corrected
//! capture stamps), decoded from the episode's MCAP file.

use std::collections::BTreeMap;
use std::path::Path;

use crate::ExportError;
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

/// A camera's frames.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Frames {
    /// Capture times, ns since the Unix epoch, increasing.
    pub times_ns: Vec<u64>,
    /// Each frame's JPEG, as recorded.
    pub jpegs: Vec<Vec<u8>>,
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
    let bytes = std::fs::read(path).map_err(|e| io(e.to_string()))?;
    let prefix = format!("/dexmouse/{rig}/");
    let mut e = Episode::default();
    for msg in mcap::MessageStream::new(&bytes).map_err(|e| io(e.to_string()))? {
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
                if frames.jpegs.is_empty() {
                    frames.size = size;
                } else if frames.size != size {
                    return Err(bad(format!(
                        "a {}x{} frame in a camera of {}x{}",
                        size.0, size.1, frames.size.0, frames.size.1
                    )));
                }
                frames.times_ns.push(t);
                frames.jpegs.push(jpeg.to_vec());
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
        sort_by_time(&mut f.times_ns, &mut f.jpegs);
    }
    Ok(e)
}
