//! `dexmouse plot EPISODE.mcap -o FILE.png|svg`: one episode's fingers, force feedback, latency and camera frame
//! times, with a few numbers printed.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

/// Flags of `plot`.
#[derive(Args)]
pub struct PlotArgs {
    /// The episode's MCAP file.
    episode: PathBuf,
    /// The image to write: .png or .svg.
    #[arg(short = 'o', long = "out", value_name = "FILE")]
    out: PathBuf,
}

/// The `p`-quantile (0..=1) of `values`, if any.
fn quantile(values: &mut [f64], p: f64) -> Option<f64> {
    values.sort_by(f64::total_cmp);
    let last = values.len().checked_sub(1)?;
    Some(values[((last as f64) * p).round() as usize])
}

/// `dexmouse plot`.
pub fn plot(args: PlotArgs) -> anyhow::Result<()> {
    let p = dexmouse_plot::plot_file(&args.episode, &args.out)
        .with_context(|| format!("plotting {}", args.episode.display()))?;
    println!("plotted {} ({:.1} s, rig {}) to {}", args.episode.display(), p.duration_s, p.rig, args.out.display());
    for (name, f) in dexmouse_plot::series::FINGERS.iter().zip(&p.fingers) {
        let engaged = f.engaged.iter().map(|(a, b)| b - a).fold(0.0, |s, d| s + d);
        println!(
            "  {name:<14} {} glove frames, {} robot positions, force engaged {:.1} s in {} span(s)",
            f.operator_deg.len(),
            f.robot_deg.len(),
            engaged,
            f.engaged.len()
        );
    }
    let mut latency: Vec<f64> = p.feedback_latency_ms.iter().map(|x| x.1).collect();
    if let (Some(p50), Some(p99)) = (quantile(&mut latency, 0.5), quantile(&mut latency, 0.99)) {
        println!(
            "  glove frame to feedback: p50 {p50:.1} ms, p99 {p99:.1} ms over {} feedback messages",
            latency.len()
        );
    }
    for (name, c) in &p.cameras {
        println!("  camera {name}: {} frames, {} dropped", c.capture_to_receive_ms.len(), c.dropped);
    }
    if p.undecoded > 0 {
        println!("  {} message(s) did not decode and were left out", p.undecoded);
    }
    Ok(())
}
