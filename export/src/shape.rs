//! One episode's rows as every format takes them, and what every episode of one export must share: its keys, each
//! low-dimensional key's width, each camera's size.

use std::collections::BTreeMap;

use crate::ExportError;

/// What takes each row's frame: `(row, jpeg)`.
pub type EachFrame<'f, E = ExportError> = dyn FnMut(usize, &[u8]) -> Result<(), E> + 'f;

/// Where a camera's recorded frames come from: the episode's file, streamed ([`crate::episode::Episode`]).
pub trait FrameSource {
    /// Calls `each(row, jpeg)` for every row, in row order, with the JPEG of frame `picks[row]` of `camera`.
    fn each_frame(&self, camera: &str, picks: &[usize], each: &mut EachFrame<'_>) -> Result<(), ExportError>;
}

/// A camera's rows: its name, its frames' width and height, and each row's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraRows {
    /// The camera's name in the recording.
    pub camera: String,
    /// Width and height.
    pub size: (u32, u32),
    /// Each row's frame (an index into the camera's frames, in time order).
    pub picks: Vec<usize>,
}

/// One episode's rows: for each low-dimensional key its rows (all of one width) and names, the grid's times (ns),
/// and for each camera key the frame each row takes, with the source that streams them.
pub struct EpisodeRows<'a> {
    /// Low-dimensional arrays: key → (names, rows).
    pub low_dim: BTreeMap<String, (Vec<String>, Vec<Vec<f64>>)>,
    /// Each row's time, ns since the Unix epoch.
    pub times_ns: Vec<u64>,
    /// Cameras: key → its rows.
    pub images: BTreeMap<String, CameraRows>,
    /// The frames.
    pub frames: &'a dyn FrameSource,
}

impl EpisodeRows<'_> {
    /// Calls `each(row, jpeg)` for camera key `key`'s every row, in row order.
    pub fn each_frame(&self, key: &str, each: &mut EachFrame<'_>) -> Result<(), ExportError> {
        let Some(c) = self.images.get(key) else { return Ok(()) };
        self.frames.each_frame(&c.camera, &c.picks, each)
    }
}

/// The first episode's keys, widths and image sizes.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Shape {
    widths: BTreeMap<String, usize>,
    sizes: BTreeMap<String, (u32, u32)>,
}

impl Shape {
    /// The shape of `ep`.
    pub fn of(ep: &EpisodeRows<'_>) -> Self {
        Self {
            widths: ep.low_dim.iter().map(|(k, (_, rows))| (k.clone(), rows.first().map_or(0, Vec::len))).collect(),
            sizes: ep.images.iter().map(|(k, c)| (k.clone(), c.size)).collect(),
        }
    }

    /// Why `ep` cannot join the episodes of this shape (other keys, widths or image sizes), if it cannot.
    pub fn mismatch(&self, ep: &EpisodeRows<'_>) -> Option<String> {
        let theirs = Self::of(ep);
        let keys: Vec<&String> = theirs.widths.keys().chain(theirs.sizes.keys()).collect();
        let mine: Vec<&String> = self.widths.keys().chain(self.sizes.keys()).collect();
        if keys != mine {
            return Some(format!("its streams {keys:?} differ from the earlier episodes' {mine:?}"));
        }
        for (k, width) in &theirs.widths {
            if self.widths[k] != *width {
                return Some(format!("{k} has {width} values, the earlier episodes' {}", self.widths[k]));
            }
        }
        for (k, size) in &theirs.sizes {
            let mine = self.sizes[k];
            if mine != *size {
                return Some(format!("{k} is {}x{}, the earlier episodes' {}x{}", size.0, size.1, mine.0, mine.1));
            }
        }
        None
    }
}
