//! The edge agent, on the operator's laptop: the glove's serial link to and from Zenoh.
//!
//! It opens the glove's port, does the handshake, stamps every state frame with its receive time and publishes it
//! on `dexmouse/<rig>/glove/state`; it writes the robot's force feedback from `dexmouse/<rig>/glove/feedback` to
//! the glove as it arrives. If feedback stops for longer than the timeout it tells the glove to release force;
//! if the port disappears it retries until the glove is back. Corrupt bytes are counted and skipped.
//!
//! # Layout
//! - [`port`]: the [`port::PortOpener`] trait and the real serial port behind it.
//! - [`machine`]: the agent's decisions as a state machine ([`machine::EdgeCore`]): events and `now` in, frames to
//!   write, samples to publish and notices out.
//! - [`link`]: framing helpers (sans-io).
//! - [`monitor`]: the glove's own health from its frames (thumb encoder, missed deadlines), logged when it changes.
//! - [`run`]: the thin runner: the port, the session, and the thread that reads the port. Feedback is written from
//!   Zenoh's receive callback, so the force loop never waits for the loop's next turn; the write waits at most the
//!   port's write timeout ([`port::WRITE_TIMEOUT`]) for room in the port's buffer.

pub mod link;
pub mod machine;
pub mod monitor;
pub mod port;
pub mod tracker;

use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dexmouse_net::contracts::{self, EdgeDescription};
use dexmouse_net::keys::agents;
use dexmouse_net::presence::PresenceEvent;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{AgentScaffold, NetError, Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::link::{GloveState, HostMessage};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample};
use link::host_frame;
use port::{GloveLink, PortOpener, is_timeout};

pub use crate::machine::{EdgeCore, EdgeCounters, EdgeOutputs, EdgeTimings, Notice, ProtocolMismatch, Written};

/// The agent's name in health reports.
pub const AGENT: &str = dexmouse_net::keys::agents::EDGE;

/// How the edge agent runs.
#[derive(Debug, Clone)]
pub struct EdgeConfig {
    /// The rig's keys.
    pub keys: RigKeys,
    /// The glove's serial port.
    pub port: PathBuf,
    /// The port's baud rate (ignored by pseudo-terminals).
    pub baud: u32,
    /// Release the glove's force when no feedback arrived for this long.
    pub feedback_timeout: Duration,
    /// Wait between attempts to open a missing port.
    pub reconnect_interval: Duration,
    /// Repeat the handshake when the glove has been silent this long.
    pub silence_timeout: Duration,
}

impl EdgeConfig {
    /// The defaults for `keys` and `port`: 1 Mbit/s, 100 ms feedback timeout, retry every 200 ms.
    pub fn new(keys: RigKeys, port: PathBuf) -> Self {
        Self {
            keys,
            port,
            baud: 1_000_000,
            feedback_timeout: Duration::from_millis(100),
            reconnect_interval: Duration::from_millis(200),
            silence_timeout: Duration::from_millis(500),
        }
    }
}

/// Why the edge agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum EdgeError {
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The glove speaks another protocol version.
    #[error(
        "the glove speaks protocol version {glove}, this edge agent speaks version {host}: update the firmware or the edge agent so they match"
    )]
    ProtocolMismatch {
        /// The glove's version.
        glove: u16,
        /// Ours.
        host: u16,
    },
}

/// The edge's state and the port's writing half, behind one lock: Zenoh's feedback callback writes through it
/// (so the force loop never waits for the loop's next turn), and the loop feeds it what the port reads.
struct Shared {
    core: EdgeCore,
    writer: Option<Box<dyn Write + Send>>,
}

/// The runner's side of [`EdgeOutputs`]: the port's writer, the glove frames to publish once the lock is released
/// (so a put that waits for the transport never holds up the feedback callback), the log.
struct EdgeIo<'a> {
    writer: &'a mut Option<Box<dyn Write + Send>>,
    to_publish: Option<&'a mut Vec<(GloveState, u64, u32)>>,
    port: &'a std::path::Path,
}

impl EdgeOutputs for EdgeIo<'_> {
    fn write(&mut self, msg: &HostMessage) -> Written {
        let Some(w) = self.writer.as_mut() else { return Written::NoPort };
        // Written, not drained: a serial port's `flush` is `tcdrain`, which waits with no timeout until the adapter
        // has sent the bytes (the frame's wire time and a USB round trip, or for ever on a port that stopped
        // draining), and this runs in Zenoh's receive callback. The kernel sends what `write` queued at once.
        match w.write_all(&host_frame(msg)) {
            Ok(()) => Written::Yes,
            Err(_) => Written::Failed,
        }
    }

    fn publish(&mut self, state: GloveState, received_ns: u64, device_id: u32) {
        if let Some(pending) = self.to_publish.as_mut() {
            pending.push((state, received_ns, device_id));
        }
    }

    fn notice(&mut self, notice: Notice) {
        let port = self.port.display();
        match notice {
            Notice::Opened | Notice::Glove(_) | Notice::FeedbackResumed => tracing::info!("{port}: {notice}"),
            Notice::GloveHealth(monitor::Notice::EncoderHealthy) => tracing::info!("{port}: {notice}"),
            _ => tracing::warn!("{port}: {notice}"),
        }
    }

    fn now_ns(&mut self) -> u64 {
        unix_now_ns()
    }
}

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic elsewhere cannot leave these counters inconsistent in a way that matters; keep going.
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs the edge agent until `shutdown`; returns its stats.
pub fn run(
    config: EdgeConfig,
    session: &dexmouse_net::Session,
    opener: &mut dyn PortOpener,
    shutdown: &Shutdown,
) -> Result<AgentStats, EdgeError> {
    let keys = &config.keys;
    let mut glove_pub = TypedPublisher::<GloveSample>::declare(session, &keys.glove_state(), Qos::Control)?;
    let description = EdgeDescription {
        agent: AGENT.into(),
        rig: keys.rig().into(),
        port: config.port.display().to_string(),
        baud: config.baud,
        feedback_timeout_ms: config.feedback_timeout.as_millis() as u64,
        protocol_version: PROTOCOL_VERSION,
        version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut agent = AgentScaffold::start(session, keys, AGENT, &description)?;
    let timings = EdgeTimings {
        feedback_timeout: config.feedback_timeout,
        reconnect_interval: config.reconnect_interval,
        silence_timeout: config.silence_timeout,
    };
    let shared = Arc::new(Mutex::new(Shared { core: EdgeCore::new(timings), writer: None }));
    let start = Instant::now();
    let port_path: Arc<std::path::Path> = config.port.clone().into();
    let (_feedback_sub, feedback_decode_errors) = {
        let (shared, port) = (shared.clone(), port_path.clone());
        subscribe::<FeedbackCommand, _>(session, &keys.glove_feedback(), move |rx| {
            let mut s = lock(&shared);
            let Shared { core, writer } = &mut *s;
            core.robot_to_edge.record_span_ns(rx.msg.header.stamp_ns, rx.received_ns);
            core.on_feedback(start.elapsed(), &rx.msg, &mut EdgeIo { writer, to_publish: None, port: &port });
        })?
    };

    // The robot leaving (stopped, crashed, its connection closed) releases the glove at once, before the feedback
    // timeout would.
    let _robot_presence = {
        let (shared, port) = (shared.clone(), port_path.clone());
        dexmouse_net::presence::watch(session, keys, Some(agents::ROBOT), move |event| {
            let mut s = lock(&shared);
            let Shared { core, writer } = &mut *s;
            let mut io = EdgeIo { writer, to_publish: None, port: &port };
            match event {
                PresenceEvent::Up(_) => core.on_robot_back(start.elapsed(), &mut io),
                PresenceEvent::Down(_) => core.on_robot_gone(start.elapsed(), &mut io),
            }
        })?
    };
    agent.announce(session)?;

    let mut link: Option<Box<dyn std::io::Read + Send>> = None;
    let mut buf = [0u8; 4096];
    let mut to_publish = Vec::with_capacity(16);
    let mut to_zenoh = dexmouse_net::telemetry::LatencyHistogram::default();
    tracing::info!("edge agent for rig {:?} on {}", keys.rig(), config.port.display());
    let mut outcome = Ok(());
    while !shutdown.is_triggered() {
        let now = start.elapsed();
        // The report's figures are taken under the lock, and the report is put after it is released: the
        // feedback callback takes the same lock, and a put may wait for the transport.
        if agent.health_due(Instant::now()) {
            let (link, counters) = {
                let mut s = lock(&shared);
                let mut c =
                    stat_counters(&s.core.counters(), glove_pub.sequenced(), feedback_decode_errors.count()).to_pairs();
                s.core.force_loop_period.report_into("force_loop", &mut c);
                (s.core.link_state(now), c)
            };
            agent.health(Instant::now(), link, || counters);
        }

        // Not connected: open the port when the next attempt is due.
        let Some(rd) = link.as_mut() else {
            if lock(&shared).core.should_open(now) {
                let opened = opener.open(&config.port, config.baud);
                let mut s = lock(&shared);
                let Shared { core, writer } = &mut *s;
                match opened {
                    Ok(GloveLink { reader, writer: w }) => {
                        *writer = Some(w);
                        core.on_opened(now, &mut EdgeIo { writer, to_publish: None, port: &port_path });
                        link = Some(reader);
                        continue;
                    }
                    Err(e) => core.on_open_failed(now, &e, &mut EdgeIo { writer, to_publish: None, port: &port_path }),
                }
            }
            shutdown.sleep(Duration::from_millis(10));
            continue;
        };

        // Connected: read what arrived (the read times out within a few ms, so the checks below keep running).
        let read = rd.read(&mut buf);
        let received_ns = unix_now_ns();
        let now = start.elapsed();
        let mut s = lock(&shared);
        let Shared { core, writer } = &mut *s;
        let mut io = EdgeIo { writer, to_publish: Some(&mut to_publish), port: &port_path };
        match read {
            Ok(0) => {}
            Ok(n) => {
                if let Err(ProtocolMismatch { glove }) = core.on_bytes(now, received_ns, &buf[..n], &mut io) {
                    *io.writer = None;
                    outcome = Err(EdgeError::ProtocolMismatch { glove, host: PROTOCOL_VERSION });
                    break;
                }
            }
            Err(e) if is_timeout(&e) => {}
            Err(e) => {
                core.on_port_lost(now, &e, &mut io);
                *io.writer = None;
                link = None;
            }
        }
        core.on_tick(now, &mut io);
        drop(s);
        for (state, received_ns, device_id) in to_publish.drain(..) {
            let sample = GloveSample { header: glove_pub.next_header(received_ns), device_id, state };
            if let Err(e) = glove_pub.put(&sample) {
                tracing::debug!("{e}");
            }
            to_zenoh.record_span_ns(received_ns, unix_now_ns());
        }
    }

    // Leave the glove without force.
    let mut s = lock(&shared);
    let Shared { core, writer } = &mut *s;
    if outcome.is_ok() {
        core.on_shutdown(&mut EdgeIo { writer, to_publish: None, port: &port_path });
    }
    *writer = None;
    outcome?;
    let mut stats = AgentStats::new(AGENT);
    stat_counters(&core.counters(), glove_pub.sequenced(), feedback_decode_errors.count()).write_into(&mut stats);
    contracts::EdgeLatency {
        force_loop: core.force_loop.summary(),
        feedback_to_port: core.to_port.summary(),
        robot_to_port: core.robot_to_port.summary(),
        robot_to_edge: core.robot_to_edge.summary(),
        receive_to_put: to_zenoh.summary(),
    }
    .write_into(&mut stats);
    stats.published.insert(glove_pub.key(), glove_pub.sequenced());
    agent.finish(&mut stats);
    Ok(stats)
}

/// The counters as the stats file and the health report name them.
fn stat_counters(c: &EdgeCounters, published: u64, feedback_decode_errors: u64) -> contracts::EdgeCounters {
    contracts::EdgeCounters {
        glove_frames: c.glove_frames,
        glove_published: published,
        frame_errors: c.frame_errors,
        decode_errors: c.decode_errors,
        seq_gaps: c.seq_gaps,
        connects: c.connects,
        open_failures: c.open_failures,
        handshakes: c.handshakes,
        port_losses: c.port_losses,
        glove_encoder_fault_frames: c.glove_encoder_fault_frames,
        glove_loop_overruns: c.glove_loop_overruns,
        feedback_received: c.feedback_received,
        feedback_written: c.feedback_written,
        write_errors: c.write_errors,
        releases: c.releases,
        releases_while_streaming: c.releases_while_streaming,
        robot_departures: c.robot_departures,
        feedback_decode_errors,
        feedback_stale: c.feedback_stale,
    }
}
