//! One timeline per episode: a grid at the export's rate over the span every stream covers, and for each stream
//! and grid point the latest sample at or before it (what a policy running at that instant would have seen). The
//! distance from each grid point back to its sample is the stream's resampling error, reported per stream; a stream
//! with a gap longer than [`max_gap_ns`] inside the span makes the episode unusable. Pure: times in, indices and
//! figures out.

/// A grid of `fps` points a second from `start_ns`, `len` points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// The first point, ns since the Unix epoch.
    pub start_ns: u64,
    /// Points.
    pub len: usize,
    /// Points per second.
    pub fps: f64,
}

impl Grid {
    /// Point `k`'s time: `start + k / fps`, rounded to the nanosecond (never accumulated).
    pub fn time_ns(&self, k: usize) -> u64 {
        self.start_ns + (k as f64 * 1e9 / self.fps).round() as u64
    }

    /// The grid over `[from_ns, to_ns]` at `fps` (none if the span is empty or inverted).
    pub fn over(from_ns: u64, to_ns: u64, fps: f64) -> Option<Self> {
        if to_ns < from_ns || !(fps.is_finite() && fps > 0.0) {
            return None;
        }
        let len = ((to_ns - from_ns) as f64 * fps / 1e9).floor() as usize + 1;
        Some(Self { start_ns: from_ns, len, fps })
    }
}

/// How far a stream's samples are from their grid points, ms.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Error {
    /// Median.
    pub p50_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// Largest.
    pub max_ms: f64,
}

/// For each point of `grid`, the index of the latest of `times_ns` (increasing) at or before it, and the errors.
/// `None` if a point comes before the first sample.
pub fn latest_at_or_before(times_ns: &[u64], grid: &Grid) -> Option<(Vec<usize>, Error)> {
    let mut picks = Vec::with_capacity(grid.len);
    let mut errors_ns = Vec::with_capacity(grid.len);
    let mut i = 0usize;
    for k in 0..grid.len {
        let g = grid.time_ns(k);
        while i + 1 < times_ns.len() && times_ns[i + 1] <= g {
            i += 1;
        }
        let t = *times_ns.get(i)?;
        if t > g {
            return None;
        }
        picks.push(i);
        errors_ns.push(g - t);
    }
    Some((picks, summarise(&mut errors_ns)))
}

fn summarise(errors_ns: &mut [u64]) -> Error {
    if errors_ns.is_empty() {
        return Error::default();
    }
    errors_ns.sort_unstable();
    let at = |q: f64| errors_ns[((errors_ns.len() - 1) as f64 * q).round() as usize] as f64 / 1e6;
    Error { p50_ms: at(0.5), p99_ms: at(0.99), max_ms: at(1.0) }
}

/// The longest a stream may go without a sample inside an exported span: the largest of three grid periods, five of
/// its own median periods (a 30 Hz camera in a 100 Hz export) and 50 ms.
pub fn max_gap_ns(times_ns: &[u64], fps: f64) -> u64 {
    let mut periods: Vec<u64> = times_ns.windows(2).map(|w| w[1] - w[0]).collect();
    periods.sort_unstable();
    let median = periods.get(periods.len() / 2).copied().unwrap_or(0);
    ((3e9 / fps) as u64).max(5 * median).max(50_000_000)
}

/// The longest gap between consecutive samples of `times_ns` that overlaps `[from_ns, to_ns]`: (its start, its
/// length), both ns.
pub fn longest_gap(times_ns: &[u64], from_ns: u64, to_ns: u64) -> Option<(u64, u64)> {
    times_ns
        .windows(2)
        .filter(|w| w[1] >= from_ns && w[0] <= to_ns)
        .map(|w| (w[0], w[1] - w[0]))
        .max_by_key(|&(_, g)| g)
}
