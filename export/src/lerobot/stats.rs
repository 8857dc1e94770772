//! `meta/stats.json` as LeRobot computes it: per episode min, max, mean, std, count and the quantiles q01, q10,
//! q50, q90, q99 of every feature (per element for vectors, per channel in 0..1 for images), then aggregated over
//! episodes as LeRobot's `aggregate_stats` does: min of mins, max of maxes, count-weighted means, the pooled
//! variance, and count-weighted means of the quantiles. Memory holds one set of numbers per episode, not the rows.

use std::collections::BTreeMap;

use serde_json::{Value, json};

use super::video::ImageHistogram;

/// LeRobot's `DEFAULT_QUANTILES`, with their keys.
pub const QUANTILES: [(&str, f64); 5] = [("q01", 0.01), ("q10", 0.10), ("q50", 0.50), ("q90", 0.90), ("q99", 0.99)];

/// One feature's statistics over some rows, per element.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Rows (or sampled pixels, for an image channel).
    pub count: u64,
    /// Per element.
    pub min: Vec<f64>,
    /// Per element.
    pub max: Vec<f64>,
    /// Per element.
    pub mean: Vec<f64>,
    /// Per element (population standard deviation, as numpy's default).
    pub std: Vec<f64>,
    /// Per quantile of [`QUANTILES`], per element.
    pub quantiles: Vec<Vec<f64>>,
    /// An image feature: written with shape (3, 1, 1).
    pub image: bool,
}

/// numpy's `quantile` with linear interpolation, of sorted values.
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let lo = pos.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

impl Stats {
    /// The statistics of `rows` (all of one width, at least one row).
    pub fn of_rows(rows: &[Vec<f64>]) -> Self {
        let width = rows.first().map_or(0, Vec::len);
        let n = rows.len() as f64;
        let mut s = Self {
            count: rows.len() as u64,
            min: vec![0.0; width],
            max: vec![0.0; width],
            mean: vec![0.0; width],
            std: vec![0.0; width],
            quantiles: vec![vec![0.0; width]; QUANTILES.len()],
            image: false,
        };
        let mut column = Vec::with_capacity(rows.len());
        for j in 0..width {
            column.clear();
            column.extend(rows.iter().map(|r| r[j]));
            column.sort_by(f64::total_cmp);
            s.min[j] = column[0];
            s.max[j] = column[column.len() - 1];
            let mean = column.iter().sum::<f64>() / n;
            s.mean[j] = mean;
            s.std[j] = (column.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
            for (k, (_, q)) in QUANTILES.iter().enumerate() {
                s.quantiles[k][j] = quantile_sorted(&column, *q);
            }
        }
        s
    }

    /// The statistics of one scalar per row.
    pub fn of_scalars(values: impl Iterator<Item = f64>) -> Self {
        Self::of_rows(&values.map(|v| vec![v]).collect::<Vec<_>>())
    }

    /// An image's per-channel statistics, from its histogram.
    pub fn of_image(h: &ImageHistogram) -> Self {
        let mut s = Self {
            count: h.frames,
            min: Vec::new(),
            max: Vec::new(),
            mean: Vec::new(),
            std: Vec::new(),
            quantiles: vec![Vec::new(); QUANTILES.len()],
            image: true,
        };
        for c in 0..3 {
            let (_, min, max, mean, std) = h.moments(c);
            s.min.push(min);
            s.max.push(max);
            s.mean.push(mean);
            s.std.push(std);
            for (k, (_, q)) in QUANTILES.iter().enumerate() {
                s.quantiles[k].push(h.quantile(c, *q));
            }
        }
        s
    }

    /// Several episodes' statistics as one, the way LeRobot's `aggregate_feature_stats` combines them.
    pub fn aggregate(parts: &[Self]) -> Option<Self> {
        let first = parts.first()?;
        let width = first.mean.len();
        let total = parts.iter().map(|p| p.count).sum::<u64>().max(1) as f64;
        let weighted = |f: &dyn Fn(&Self) -> &Vec<f64>| -> Vec<f64> {
            (0..width).map(|j| parts.iter().map(|p| f(p)[j] * p.count as f64).sum::<f64>() / total).collect()
        };
        let mean = weighted(&|p| &p.mean);
        let var: Vec<f64> = (0..width)
            .map(|j| {
                parts.iter().map(|p| (p.std[j].powi(2) + (p.mean[j] - mean[j]).powi(2)) * p.count as f64).sum::<f64>()
                    / total
            })
            .collect();
        Some(Self {
            count: parts.iter().map(|p| p.count).sum(),
            min: (0..width).map(|j| parts.iter().map(|p| p.min[j]).fold(f64::INFINITY, f64::min)).collect(),
            max: (0..width).map(|j| parts.iter().map(|p| p.max[j]).fold(f64::NEG_INFINITY, f64::max)).collect(),
            mean,
            std: var.iter().map(|v| v.sqrt()).collect(),
            quantiles: (0..QUANTILES.len()).map(|k| weighted(&|p| &p.quantiles[k])).collect(),
            image: first.image,
        })
    }

    /// As `meta/stats.json` writes a feature's entry.
    pub fn to_json(&self) -> Value {
        let shape = |v: &Vec<f64>| -> Value {
            if self.image { json!(v.iter().map(|x| [[x]]).collect::<Vec<_>>()) } else { json!(v) }
        };
        let mut o = serde_json::Map::new();
        o.insert("min".into(), shape(&self.min));
        o.insert("max".into(), shape(&self.max));
        o.insert("mean".into(), shape(&self.mean));
        o.insert("std".into(), shape(&self.std));
        o.insert("count".into(), json!([self.count]));
        for (k, (key, _)) in QUANTILES.iter().enumerate() {
            o.insert((*key).into(), shape(&self.quantiles[k]));
        }
        Value::Object(o)
    }
}

/// Each feature's per-episode statistics, aggregated at the end.
#[derive(Debug, Default)]
pub struct DatasetStats {
    episodes: BTreeMap<String, Vec<Stats>>,
}

impl DatasetStats {
    /// Adds one episode's statistics of `feature`.
    pub fn add(&mut self, feature: &str, stats: Stats) {
        self.episodes.entry(feature.to_owned()).or_default().push(stats);
    }

    /// `meta/stats.json`.
    pub fn to_json(&self) -> Value {
        Value::Object(
            self.episodes
                .iter()
                .filter_map(|(k, parts)| Some((k.clone(), Stats::aggregate(parts)?.to_json())))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_interpolate_like_numpy() {
        // numpy.quantile([1, 2, 3, 4], [0.01, 0.1, 0.5, 0.9, 0.99]) = [1.03, 1.3, 2.5, 3.7, 3.97]
        let s = Stats::of_scalars([4.0, 1.0, 3.0, 2.0].into_iter());
        let got: Vec<f64> = s.quantiles.iter().map(|q| q[0]).collect();
        for (g, want) in got.iter().zip([1.03, 1.3, 2.5, 3.7, 3.97]) {
            assert!((g - want).abs() < 1e-12, "{got:?}");
        }
        assert_eq!((s.min[0], s.max[0], s.mean[0], s.count), (1.0, 4.0, 2.5, 4));
        assert!((s.std[0] - 1.25f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn aggregation_gives_the_pooled_mean_and_std_of_all_rows() {
        let a: Vec<Vec<f64>> = (0..10).map(|i| vec![i as f64, 1.0]).collect();
        let b: Vec<Vec<f64>> = (0..30).map(|i| vec![100.0 + i as f64 * 0.5, -1.0]).collect();
        let whole = Stats::of_rows(&[a.clone(), b.clone()].concat());
        let agg = Stats::aggregate(&[Stats::of_rows(&a), Stats::of_rows(&b)]).unwrap();
        assert_eq!(agg.count, 40);
        for j in 0..2 {
            assert!((agg.mean[j] - whole.mean[j]).abs() < 1e-9);
            assert!((agg.std[j] - whole.std[j]).abs() < 1e-9);
            assert_eq!((agg.min[j], agg.max[j]), (whole.min[j], whole.max[j]));
        }
    }

    #[test]
    fn image_statistics_have_shape_three_by_one_by_one() {
        let mut h = ImageHistogram::default();
        h.add(&[255, 0, 51, 255, 0, 51, 255, 0, 51, 255, 0, 51], 2, 2);
        let v = Stats::of_image(&h).to_json();
        assert_eq!(v["mean"], json!([[[1.0]], [[0.0]], [[0.2]]]));
        assert_eq!(v["count"], json!([1]));
        assert_eq!(v["q50"], json!([[[1.0]], [[0.0]], [[0.2]]]));
    }
}
