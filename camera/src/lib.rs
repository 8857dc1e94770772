//! The camera agent: frames from a [`CameraSource`] onto `dexmouse/<rig>/camera/<name>`, as [`CameraFrame`]s with
//! their capture and receive times.
//!
//! Two sources: [`v4l2::V4l2Camera`] (a USB camera such as the paper's Logitech C270, MJPEG) and
//! [`sim::SimCamera`] (real JPEG frames of the simulated hand and its object). Each frame carries:
//! - its capture time on the agent's clock: for V4L2 the driver's timestamp (`CLOCK_MONOTONIC`; for UVC when the
//!   driver started receiving the frame, not the exposure), brought to the Unix clock; **no latency correction is
//!   applied**: the configured one ([`CameraConfig::latency_correction_ns`]) is part of the agent's description,
//!   which the recorder writes into every episode (`config/camera-<name>`), for whoever uses the frames to apply
//!   (`dexmouse export` takes the stamps as recorded);
//! - its receive time (when the agent dequeued it) and the device's frame counter, whose gaps count the frames the
//!   device or its driver dropped ([`DeviceGaps`]).
//!
//! The agent is the rig's own (health, clock, config and presence as `camera-<name>`, [`agent_name`]), runnable on
//! whichever machine the camera is plugged into.

pub mod sim;
pub mod v4l2;

use std::time::Instant;

use dexmouse_net::contracts::{CameraCounters, CameraDescription};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{AgentScaffold, NetError, Qos, RigKeys, Shutdown, TypedPublisher};
use dexmouse_protocol::net::{CameraFrame, LinkState};

/// One frame as a source delivers it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// The compressed image.
    pub data: Vec<u8>,
    /// Its compression: `jpeg`.
    pub format: &'static str,
    /// Width and height, pixels.
    pub width: u32,
    /// See `width`.
    pub height: u32,
    /// The device's frame counter.
    pub device_sequence: u64,
    /// Capture time, ns since the Unix epoch on this machine's clock (see the crate's documentation).
    pub capture_ns: u64,
    /// When the frame was taken from the device, ns since the Unix epoch.
    pub received_ns: u64,
}

/// Why a camera failed.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    /// The device could not be opened or set up.
    #[error("{device}: {reason}")]
    Device {
        /// The device's path.
        device: String,
        /// What went wrong.
        reason: String,
    },
    /// The device failed while streaming.
    #[error("{device}: {reason}")]
    Stream {
        /// The device's path.
        device: String,
        /// What went wrong.
        reason: String,
    },
    /// A configuration value is out of range.
    #[error("camera: {0}")]
    Config(String),
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] NetError),
}

/// A camera: frames, one at a time, each with its times.
pub trait CameraSource {
    /// Waits for the next frame; `Ok(None)` when `shutdown` was triggered first. A frame the device marked as
    /// corrupted is not returned (the source counts it in [`CameraSource::corrupted`]).
    fn next_frame(&mut self, shutdown: &Shutdown) -> Result<Option<Frame>, CameraError>;
    /// What it is: `v4l2` or `sim`, and the device.
    fn source(&self) -> (&'static str, String);
    /// Width, height and frames per second it delivers.
    fn format(&self) -> (u32, u32, f64);
    /// What its capture stamp means, in words, for the recording.
    fn stamp_meaning(&self) -> &'static str;
    /// Frames the device delivered marked as corrupted (and so not returned).
    fn corrupted(&self) -> u64 {
        0
    }
}

/// The agent's name of camera `name`: `camera-<name>`.
pub fn agent_name(name: &str) -> String {
    dexmouse_net::keys::camera_agent(name)
}

/// Gaps in a device's frame counter: frames it or its driver dropped. Pure.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DeviceGaps {
    last: Option<u64>,
    /// Frames missing between consecutive counters.
    pub dropped: u64,
    /// Times the counter went back (a device restarted its stream): not counted as drops.
    pub restarts: u64,
}

impl DeviceGaps {
    /// Takes the next frame's counter; returns how many frames are missing before it.
    pub fn observe(&mut self, sequence: u64) -> u64 {
        let missing = match self.last {
            Some(last) if sequence > last => sequence - last - 1,
            Some(_) => {
                self.restarts += 1;
                0
            }
            None => 0,
        };
        self.last = Some(sequence);
        self.dropped += missing;
        missing
    }
}

/// How the camera agent runs.
#[derive(Debug, Clone)]
pub struct CameraConfig {
    /// The rig's keys.
    pub keys: RigKeys,
    /// The camera's name: its key `camera/<name>` and its agent `camera-<name>`.
    pub name: String,
    /// The camera's latency, ns, from the instant its stamp stands for to the exposure's middle, as calibrated
    /// (for example with a clock on a screen): recorded with the agent's description, not applied to any stamp.
    pub latency_correction_ns: i64,
}

impl CameraConfig {
    /// Defaults: no latency correction.
    pub fn new(keys: RigKeys, name: &str) -> Self {
        Self { keys, name: name.to_owned(), latency_correction_ns: 0 }
    }

    fn validate(&self) -> Result<(), CameraError> {
        let ok = !self.name.is_empty()
            && self.name.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            && self.latency_correction_ns.unsigned_abs() <= 1_000_000_000;
        if ok {
            Ok(())
        } else {
            Err(CameraError::Config(format!(
                "name {:?} must be letters, digits, - and _; the latency correction within ±1 s",
                self.name
            )))
        }
    }
}

/// Publishes `source`'s frames until `shutdown`; returns the agent's stats. A device that fails while streaming
/// ends the run with its error (the service manager restarts the agent); a failed put is counted and logged once.
pub fn run(
    config: CameraConfig,
    session: &dexmouse_net::Session,
    source: &mut dyn CameraSource,
    shutdown: &Shutdown,
) -> Result<AgentStats, CameraError> {
    config.validate()?;
    let keys = &config.keys;
    // The scaffold's names live as long as the process (one agent per process).
    let agent: &'static str = Box::leak(agent_name(&config.name).into_boxed_str());
    let mut publisher = TypedPublisher::<CameraFrame>::declare(session, &keys.camera(&config.name), Qos::Telemetry)?;
    let (kind, device) = source.source();
    let (width, height, fps) = source.format();
    let description = CameraDescription {
        agent: agent.into(),
        camera: config.name.clone(),
        source: kind.into(),
        device: device.clone(),
        width,
        height,
        fps,
        format: "jpeg".into(),
        stamp: source.stamp_meaning().into(),
        latency_correction_ns: config.latency_correction_ns,
        version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut scaffold = AgentScaffold::start(session, keys, agent, &description)?;
    scaffold.announce(session)?;
    tracing::info!("{agent}: {kind} camera {device} at {width}x{height}, {fps} fps, on {}", publisher.key());
    let mut counters = CameraCounters::default();
    let mut gaps = DeviceGaps::default();
    let mut put_failed = false;
    let result = loop {
        let frame = match source.next_frame(shutdown) {
            Ok(Some(f)) => f,
            Ok(None) => break Ok(()),
            Err(e) => break Err(e),
        };
        let missing = gaps.observe(frame.device_sequence);
        if missing > 0 && gaps.dropped == missing {
            tracing::warn!("{agent}: the device dropped {missing} frame(s) (further drops are counted)");
        }
        let msg = CameraFrame {
            header: publisher.next_header(frame.capture_ns),
            camera: config.name.clone(),
            format: frame.format.into(),
            width: frame.width,
            height: frame.height,
            received_ns: frame.received_ns,
            device_sequence: frame.device_sequence,
            data: frame.data,
        };
        match publisher.put(&msg) {
            Ok(()) => counters.frames += 1,
            Err(e) => {
                counters.publish_errors += 1;
                if !std::mem::replace(&mut put_failed, true) {
                    tracing::warn!("{agent}: {e} (further failures are counted)");
                }
            }
        }
        // A frame the device flagged as corrupted is a gap in the counter too: counted once, as corrupted.
        counters.corrupted = source.corrupted();
        counters.device_drops = gaps.dropped.saturating_sub(counters.corrupted);
        scaffold.health(Instant::now(), LinkState::Up, || counters.to_pairs());
    };
    let mut stats = AgentStats::new(agent);
    counters.write_into(&mut stats);
    stats.published.insert(publisher.key(), publisher.sequenced());
    scaffold.finish(&mut stats);
    result.map(|()| stats)
}

#[cfg(test)]
mod tests;
