//! The camera subcommands: `camera` (a V4L2 device) and `sim-camera` (the simulated hand, drawn).

use std::path::PathBuf;

use clap::Args;
use dexmouse_camera::sim::{SimCamera, SimCameraConfig};
use dexmouse_camera::v4l2::{V4l2Camera, V4l2Config};
use dexmouse_camera::{CameraConfig, CameraSource};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs};

/// A size as `WxH`, e.g. `640x480`.
fn parse_size(text: &str) -> Result<(u32, u32), String> {
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(|| format!("{text:?}: expected WxH, e.g. 640x480"))?;
    let n = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("{text:?}: {e}"));
    Ok((n(w)?, n(h)?))
}

/// Flags common to both cameras.
#[derive(Args)]
pub struct CameraCommon {
    /// The rig's name (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// The camera's name: it publishes on `dexmouse/<rig>/camera/<name>` as the agent `camera-<name>`.
    #[arg(long)]
    name: String,
    /// Image size.
    #[arg(long, value_name = "WxH", value_parser = parse_size, default_value = "640x480")]
    size: (u32, u32),
    /// Frames per second.
    #[arg(long, default_value_t = 30)]
    fps: u32,
    /// The camera's calibrated latency (ms): how long before a frame's stamp its exposure was. Recorded with the
    /// agent's description for the exporter; no stamp is changed.
    #[arg(long, value_name = "MS", default_value_t = 0.0, allow_negative_numbers = true)]
    latency_correction_ms: f64,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `camera`.
#[derive(Args)]
pub struct CameraArgs {
    /// The V4L2 device, e.g. /dev/video0 (MJPEG, as UVC webcams such as the Logitech C270 offer).
    #[arg(long, value_name = "PATH")]
    device: PathBuf,
    #[command(flatten)]
    common: CameraCommon,
}

/// Flags of `sim-camera`.
#[derive(Args)]
pub struct SimCameraArgs {
    /// JPEG quality, 1 to 100.
    #[arg(long, default_value_t = 80)]
    quality: u8,
    /// Leave out every N-th frame, as a camera that drops frames (the device counter shows the gaps).
    #[arg(long, value_name = "N")]
    drop_every: Option<u64>,
    #[command(flatten)]
    common: CameraCommon,
}

fn run(
    common: &CameraCommon,
    session: &dexmouse_net::Session,
    source: &mut dyn CameraSource,
    shutdown: &Shutdown,
) -> anyhow::Result<()> {
    let mut config = CameraConfig::new(common.zenoh.rig_keys(common.rig.as_deref())?, &common.name);
    config.latency_correction_ns = (common.latency_correction_ms * 1e6).round() as i64;
    let stats = dexmouse_camera::run(config, session, source, shutdown)?;
    if let Some(path) = &common.stats {
        stats.write(path)?;
    }
    Ok(())
}

/// `dexmouse camera`.
pub fn camera(args: CameraArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let c = &args.common;
    let v4l2 = V4l2Config { device: args.device.clone(), width: c.size.0, height: c.size.1, fps: c.fps, buffers: 4 };
    let mut source = V4l2Camera::open(&v4l2)?;
    let session = c.zenoh.open()?;
    let result = run(c, &session, &mut source, shutdown);
    let _ = session.close().wait();
    result
}

/// `dexmouse sim-camera`.
pub fn sim_camera(args: SimCameraArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let c = &args.common;
    let keys = c.zenoh.rig_keys(c.rig.as_deref())?;
    let session = c.zenoh.open()?;
    let config = SimCameraConfig {
        width: c.size.0,
        height: c.size.1,
        fps: f64::from(c.fps),
        quality: args.quality,
        drop_every: args.drop_every,
    };
    let result = SimCamera::new(config, &session, &keys)
        .map_err(anyhow::Error::from)
        .and_then(|mut source| run(c, &session, &mut source, shutdown));
    let _ = session.close().wait();
    result
}

#[cfg(test)]
mod tests {
    #[test]
    fn sizes_parse_and_bad_ones_say_why() {
        assert_eq!(super::parse_size("640x480"), Ok((640, 480)));
        assert_eq!(super::parse_size("320X240"), Ok((320, 240)));
        assert!(super::parse_size("640").unwrap_err().contains("expected WxH"));
        assert!(super::parse_size("ax480").is_err());
    }
}
