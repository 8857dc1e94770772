//! `dexmouse export`: a dataset of MCAP episodes to a dataset a policy trains on.

use std::io::IsTerminal;
use std::path::PathBuf;

use clap::{Args, ValueEnum};
use dexmouse_export::{ExportConfig, ExportSummary, OutcomeFilter};

/// The formats an export writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// LeRobot's dataset v3.0: parquet tables, H.264 videos, meta/info.json and stats.json.
    Lerobot,
    /// Diffusion policy's (and UMI's) zarr v2 replay buffer: `data/<key>` arrays, `meta/episode_ends`.
    Zarr,
}

/// Which episodes, by outcome.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OutcomeArg {
    /// Successes and unmarked episodes (failures only on request).
    NotFailed,
    /// Successes only.
    Success,
    /// Failures only.
    Failure,
    /// Every episode.
    Any,
}

/// Flags of `export`.
#[derive(Args)]
pub struct ExportArgs {
    /// The dataset folder (the recorder's --out).
    dataset: PathBuf,
    /// The format.
    #[arg(long, value_enum)]
    format: Format,
    /// The export's folder (must not exist; written beside it and renamed when complete).
    #[arg(short = 'o', long = "out", value_name = "OUT")]
    out: PathBuf,
    /// Rows per second: every stream is resampled onto one timeline at this rate from its recorded times.
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Only these episodes, e.g. `1,3-5`.
    #[arg(long, value_name = "LIST")]
    episodes: Option<String>,
    /// Which episodes by their marked outcome.
    #[arg(long, value_enum, default_value_t = OutcomeArg::NotFailed)]
    outcome: OutcomeArg,
    /// The longest any stream may go without a sample inside an episode (else the episode is skipped, with the
    /// reason); by default the largest of three rows' time, five of the stream's median periods, and 50 ms.
    #[arg(long, value_name = "MS")]
    max_gap_ms: Option<f64>,
    /// LeRobot's videos: a keyframe every N frames (LeRobot's `g`; each episode also starts with one).
    #[arg(long, value_name = "N", default_value_t = 2)]
    video_gop: u32,
    /// LeRobot's videos: H.264's quantiser for every frame, 0 (best) to 51 (about x264's CRF of the same number).
    #[arg(long, value_name = "QP", default_value_t = 23)]
    video_qp: u8,
    /// LeRobot: a data file takes episodes until it reaches this size (0: one episode per file).
    #[arg(long, value_name = "MB", default_value_t = 100)]
    data_file_mb: u64,
    /// LeRobot: a video file takes episodes until it reaches this size (0: one episode per file).
    #[arg(long, value_name = "MB", default_value_t = 200)]
    video_file_mb: u64,
    /// Also write the summary as JSON here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
}

/// `1,3-5` as [1, 3, 4, 5].
fn parse_episodes(text: &str) -> anyhow::Result<Vec<u64>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let n = |v: &str| v.trim().parse::<u64>().map_err(|e| anyhow::anyhow!("--episodes {text:?}: {v:?}: {e}"));
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (n(a)?, n(b)?);
                anyhow::ensure!(a <= b && b - a < 1_000_000, "--episodes {text:?}: {part:?} is no range");
                ids.extend(a..=b);
            }
            None => ids.push(n(part)?),
        }
    }
    anyhow::ensure!(!ids.is_empty(), "--episodes {text:?} names no episode");
    Ok(ids)
}

fn print_summary(s: &ExportSummary) {
    println!(
        "exported {} episode(s) to {}: {} rows at {} fps, {} camera frames, {:.1} MiB, in {:.1} s",
        s.exported.len(),
        s.out,
        s.rows,
        s.fps,
        s.frames,
        s.bytes as f64 / (1 << 20) as f64,
        s.seconds
    );
    for e in &s.exported {
        let outcome = e.outcome.map_or("unmarked".to_owned(), |o| format!("{o:?}").to_lowercase());
        println!(
            "  episode {} ({:?}, {outcome}): {} rows, {:.2} s; resampling error p50 / p99 / max ms:",
            e.episode, e.task, e.rows, e.seconds
        );
        for (stream, err) in &e.resampling_error {
            println!("    {stream:<18} {:.1} / {:.1} / {:.1}", err.p50_ms, err.p99_ms, err.max_ms);
        }
    }
    for (id, why) in &s.skipped {
        println!("  skipped episode {id}: {why}");
    }
}

/// `dexmouse export`.
pub fn export(args: ExportArgs) -> anyhow::Result<()> {
    let config = ExportConfig {
        format: match args.format {
            Format::Lerobot => dexmouse_export::Format::LeRobot,
            Format::Zarr => dexmouse_export::Format::Zarr,
        },
        dataset: args.dataset.clone(),
        out: args.out.clone(),
        fps: args.fps,
        episodes: args.episodes.as_deref().map(parse_episodes).transpose()?,
        outcome: match args.outcome {
            OutcomeArg::NotFailed => OutcomeFilter::NotFailed,
            OutcomeArg::Success => OutcomeFilter::Success,
            OutcomeArg::Failure => OutcomeFilter::Failure,
            OutcomeArg::Any => OutcomeFilter::Any,
        },
        max_gap_ns: args.max_gap_ms.map(|ms| (ms.max(0.0) * 1e6) as u64),
        video_gop: args.video_gop,
        video_qp: args.video_qp,
        file_sizes: dexmouse_export::lerobot::FileSizes { data_mb: args.data_file_mb, video_mb: args.video_file_mb },
    };
    let terminal = std::io::stderr().is_terminal();
    let summary = dexmouse_export::export(&config, |p| {
        if terminal {
            let left = p.left_s();
            eprint!(
                "\rexport: episode {} of {}, {} rows, {} frames, {:.0} s left   ",
                p.done,
                p.total,
                p.rows,
                p.frames,
                if left.is_finite() { left } else { 0.0 }
            );
            if p.done == p.total {
                eprintln!();
            }
        }
    })?;
    print_summary(&summary);
    if let Some(path) = &args.summary {
        std::fs::write(path, serde_json::to_vec_pretty(&summary)?)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn episode_lists_parse_and_bad_ones_say_why() {
        assert_eq!(super::parse_episodes("1,3-5, 9").unwrap(), [1, 3, 4, 5, 9]);
        assert!(super::parse_episodes("5-3").unwrap_err().to_string().contains("no range"));
        assert!(super::parse_episodes("x").is_err());
        assert!(super::parse_episodes(",").is_err());
    }
}
