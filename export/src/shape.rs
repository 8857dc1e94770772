//! One episode's rows as every format takes them, and what every episode of one export must share: its keys, each
//! low-dimensional key's width, each camera's size.

use std::collections::BTreeMap;

/// A camera's frames in row order: their width and height, and one JPEG per row.
pub type CameraRows<'a> = ((u32, u32), Vec<&'a [u8]>);

/// One episode's rows: for each low-dimensional key its rows (all of one width) and names, the grid's times (ns),
/// and for each camera key its frames' JPEGs in row order with their size.
pub struct EpisodeRows<'a> {
    /// Low-dimensional arrays: key → (names, rows).
    pub low_dim: BTreeMap<String, (Vec<String>, Vec<Vec<f64>>)>,
    /// Each row's time, ns since the Unix epoch.
    pub times_ns: Vec<u64>,
    /// Cameras: key → (width and height, one JPEG per row).
    pub images: BTreeMap<String, CameraRows<'a>>,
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
            sizes: ep.images.iter().map(|(k, (size, _))| (k.clone(), *size)).collect(),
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
