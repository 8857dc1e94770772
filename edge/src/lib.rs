//! The edge agent, on the operator's laptop: the glove's serial link to and from Zenoh.
//!
//! It opens the glove's port, does the handshake, stamps every state frame with its receive time and publishes it
//! on `dexmouse/<rig>/glove/state`; it writes the robot's force feedback from `dexmouse/<rig>/glove/feedback` to
//! the glove as it arrives. If feedback stops for longer than the timeout it tells the glove to release force;
//! if the port disappears it retries until the glove is back. Corrupt bytes are counted and skipped.
//!
//! # Layout
//! - [`port`]: the [`port::PortOpener`] trait and the real serial port behind it.
//! - [`link`]: framing helpers (sans-io).
//! - [`monitor`]: the glove's own health from its frames (thumb encoder, missed deadlines), logged when it changes.
//! - [`run`]: the agent's loop. Feedback is written from Zenoh's receive callback, so the force loop never waits
//!   for the loop's next turn.

pub mod link;
pub mod monitor;
pub mod port;
pub mod tracker;

use std::collections::VecDeque;
use std::io::Write;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dexmouse_net::telemetry::{AgentStats, HealthReporter, LatencyHistogram};
use dexmouse_net::{NetError, Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::link::{DeviceInfo, ForceFeedback, GloveMessage, HostMessage};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample, LinkState};
use link::{GloveReader, host_frame};
use monitor::{GloveMonitor, Notice};
use port::{GloveLink, PortOpener, is_timeout};

/// The agent's name in health reports.
pub const AGENT: &str = "edge";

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

/// State shared between the loop and the feedback callback.
struct Shared {
    writer: Option<Box<dyn Write + Send>>,
    host_seq: u32,
    last_feedback: Option<Instant>,
    released: bool,
    /// Glove frame → feedback written to the glove's port.
    to_port: LatencyHistogram,
    /// Glove frame → the glove reports having applied the feedback (the full force loop).
    force_loop: LatencyHistogram,
    /// Feedback written and not yet reported applied: (host seq, the answered glove frame's receive stamp).
    in_flight: VecDeque<(u32, u64)>,
    feedback_received: u64,
    feedback_written: u64,
    write_errors: u64,
    releases: u64,
}

impl Shared {
    fn write(&mut self, msg: &HostMessage) -> bool {
        let Some(w) = self.writer.as_mut() else { return false };
        let ok = w.write_all(&host_frame(msg)).and_then(|()| w.flush()).is_ok();
        if !ok {
            self.write_errors += 1;
        }
        ok
    }
}

impl Shared {
    /// The glove reports (in a frame received at `received_ns`) that feedback `seq` is the last it applied.
    fn applied(&mut self, seq: u32, received_ns: u64) {
        while let Some(&(s, stamp_ns)) = self.in_flight.front() {
            // Sequence numbers wrap: compare by signed distance.
            let ahead = seq.wrapping_sub(s) as i32;
            if ahead < 0 {
                break;
            }
            self.in_flight.pop_front();
            if ahead == 0 {
                self.force_loop.record_span_ns(stamp_ns, received_ns);
                break;
            }
        }
    }
}

/// Feedback messages remembered until the glove reports them applied.
const IN_FLIGHT: usize = 64;

fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    // A panic elsewhere cannot leave these counters inconsistent in a way that matters; keep going.
    shared.lock().unwrap_or_else(|p| p.into_inner())
}

/// Counters of the loop.
#[derive(Debug, Default)]
struct Counters {
    glove_frames: u64,
    frame_errors: u64,
    decode_errors: u64,
    seq_gaps: u64,
    connects: u64,
    open_failures: u64,
    handshakes: u64,
    port_losses: u64,
    glove_encoder_fault_frames: u64,
    glove_loop_overruns: u64,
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
    let mut health = HealthReporter::new(session, keys, AGENT)?;
    let _clock = dexmouse_net::clock::serve_clock(session, keys, AGENT)?;
    let described = serde_json::json!({
        "agent": AGENT,
        "rig": keys.rig(),
        "port": config.port.display().to_string(),
        "baud": config.baud,
        "feedback_timeout_ms": config.feedback_timeout.as_millis() as u64,
        "protocol_version": PROTOCOL_VERSION,
        "version": env!("CARGO_PKG_VERSION"),
    });
    let _config = dexmouse_net::clock::serve_static(session, &keys.config(AGENT), described.to_string().into_bytes())?;
    let shared = Arc::new(Mutex::new(Shared {
        writer: None,
        host_seq: 0,
        last_feedback: None,
        released: true,
        to_port: LatencyHistogram::default(),
        force_loop: LatencyHistogram::default(),
        in_flight: VecDeque::with_capacity(IN_FLIGHT),
        feedback_received: 0,
        feedback_written: 0,
        write_errors: 0,
        releases: 0,
    }));
    let cb_shared = shared.clone();
    let (_feedback_sub, feedback_decode_errors) =
        subscribe::<FeedbackCommand, _>(session, &keys.glove_feedback(), move |rx| {
            let mut s = lock(&cb_shared);
            s.feedback_received += 1;
            s.host_seq = s.host_seq.wrapping_add(1);
            let msg = HostMessage::Feedback(ForceFeedback {
                seq: s.host_seq,
                glove_seq: rx.msg.glove_seq,
                robot_position_ticks: rx.msg.robot_position_ticks,
            });
            if s.write(&msg) {
                s.feedback_written += 1;
                // The glove frame's stamp is this agent's own receive time: the force loop on one clock.
                s.to_port.record_span_ns(rx.msg.glove_stamp_ns, unix_now_ns());
                if s.in_flight.len() == IN_FLIGHT {
                    s.in_flight.pop_front();
                }
                let seq = s.host_seq;
                s.in_flight.push_back((seq, rx.msg.glove_stamp_ns));
                if s.released && s.last_feedback.is_some() {
                    tracing::info!("force feedback resumed");
                }
                s.last_feedback = Some(Instant::now());
                s.released = false;
            }
        })?;

    let mut c = Counters::default();
    let mut reader = GloveReader::default();
    let mut link: Option<Box<dyn std::io::Read + Send>> = None;
    let mut device: Option<DeviceInfo> = None;
    let mut last_frame = Instant::now();
    let mut last_hello = Instant::now();
    let mut last_glove_seq: Option<u32> = None;
    let mut last_applied = 0u32;
    let mut next_open = Instant::now();
    let mut open_error_logged = false;
    let mut corrupt_logged = false;
    let mut monitor = GloveMonitor::default();
    let mut buf = [0u8; 4096];
    tracing::info!("edge agent for rig {:?} on {}", keys.rig(), config.port.display());

    while !shutdown.is_triggered() {
        let now = Instant::now();
        let link_state = match (&link, device) {
            (None, _) => LinkState::Down,
            (Some(_), Some(_)) if now.duration_since(last_frame) <= config.silence_timeout => LinkState::Up,
            (Some(_), _) => LinkState::Stale,
        };
        health.tick(now, link_state, || counters_list(&c, &lock(&shared), glove_pub.sequenced()));

        // Not connected: try to open the port.
        let Some(rd) = link.as_mut() else {
            if now < next_open {
                shutdown.sleep(Duration::from_millis(10));
                continue;
            }
            next_open = now + config.reconnect_interval;
            match opener.open(&config.port, config.baud) {
                Ok(GloveLink { reader: r, writer: w }) => {
                    c.connects += 1;
                    open_error_logged = false;
                    reader.reset();
                    let mut s = lock(&shared);
                    s.writer = Some(w);
                    s.write(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
                    drop(s);
                    c.handshakes += 1;
                    last_hello = now;
                    last_frame = now;
                    device = None;
                    link = Some(r);
                    tracing::info!("opened {}; handshaking", config.port.display());
                }
                Err(e) => {
                    c.open_failures += 1;
                    if !open_error_logged {
                        tracing::warn!("cannot open the glove at {}: {e}; retrying", config.port.display());
                        open_error_logged = true;
                    }
                    shutdown.sleep(Duration::from_millis(10));
                }
            }
            continue;
        };

        // Connected: read what arrived.
        match rd.read(&mut buf) {
            Ok(0) => {}
            Ok(n) => {
                let received_ns = unix_now_ns();
                let mut refused = None;
                reader.feed(&buf[..n], |msg| match msg {
                    Ok(GloveMessage::State(state)) => {
                        c.glove_frames += 1;
                        last_frame = Instant::now();
                        if let Some(prev) = last_glove_seq {
                            let gap = state.seq.wrapping_sub(prev).wrapping_sub(1);
                            if gap != 0 && gap < u32::MAX / 2 {
                                c.seq_gaps += u64::from(gap);
                            }
                        }
                        last_glove_seq = Some(state.seq);
                        monitor.observe(&state, last_frame, |n| match n {
                            Notice::EncoderHealthy => tracing::info!("{n}"),
                            _ => tracing::warn!("{n}"),
                        });
                        c.glove_encoder_fault_frames = monitor.encoder_fault_frames();
                        c.glove_loop_overruns = monitor.overruns();
                        if state.feedback_seq != last_applied {
                            last_applied = state.feedback_seq;
                            lock(&shared).applied(state.feedback_seq, received_ns);
                        }
                        let sample = GloveSample {
                            header: glove_pub.next_header(received_ns),
                            device_id: device.map_or(0, |d| d.device_id),
                            state,
                        };
                        if let Err(e) = glove_pub.put(&sample) {
                            tracing::debug!("{e}");
                        }
                    }
                    Ok(GloveMessage::Hello(info)) => {
                        last_frame = Instant::now();
                        if info.protocol_version != PROTOCOL_VERSION {
                            refused = Some(info.protocol_version);
                        } else {
                            if device != Some(info) {
                                tracing::info!(
                                    "glove {:#x} firmware {}.{}.{} protocol {} at {} Hz",
                                    info.device_id,
                                    info.firmware_version[0],
                                    info.firmware_version[1],
                                    info.firmware_version[2],
                                    info.protocol_version,
                                    info.loop_rate_hz
                                );
                            }
                            device = Some(info);
                        }
                    }
                    Ok(GloveMessage::Refused { glove_protocol_version, .. }) => refused = Some(glove_protocol_version),
                    Err(e) => {
                        match e {
                            link::LinkError::Frame(_) => c.frame_errors += 1,
                            link::LinkError::Decode => c.decode_errors += 1,
                        }
                        if !corrupt_logged {
                            tracing::warn!(
                                "corrupt bytes on the glove link ({e:?}); skipping them (further ones are only counted)"
                            );
                            corrupt_logged = true;
                        }
                    }
                });
                if let Some(glove) = refused {
                    lock(&shared).writer = None;
                    return Err(EdgeError::ProtocolMismatch { glove, host: PROTOCOL_VERSION });
                }
            }
            Err(e) if is_timeout(&e) => {}
            Err(e) => {
                c.port_losses += 1;
                tracing::warn!("lost the glove at {}: {e}; retrying", config.port.display());
                link = None;
                device = None;
                let mut s = lock(&shared);
                s.writer = None;
                s.released = true;
                next_open = Instant::now();
                continue;
            }
        }

        let now = Instant::now();
        // A silent glove (rebooted, or never answered): say hello again.
        if now.duration_since(last_frame) > config.silence_timeout
            && now.duration_since(last_hello) > config.silence_timeout
        {
            lock(&shared).write(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
            c.handshakes += 1;
            last_hello = now;
            if c.handshakes == 2 {
                tracing::warn!("the glove at {} is silent; repeating the handshake", config.port.display());
            }
        }
        // Feedback gone quiet: release the glove's force, once.
        let mut s = lock(&shared);
        if !s.released && s.last_feedback.is_some_and(|t| now.duration_since(t) > config.feedback_timeout) {
            s.write(&HostMessage::Release);
            s.released = true;
            s.releases += 1;
            tracing::warn!(
                "no force feedback for {} ms: released the glove's force",
                config.feedback_timeout.as_millis()
            );
        }
    }

    // Leave the glove without force.
    let mut s = lock(&shared);
    s.write(&HostMessage::Release);
    s.writer = None;
    let mut stats = AgentStats::new(AGENT);
    stats.counters = counters_list(&c, &s, glove_pub.sequenced()).into_iter().collect();
    stats.counters.insert("feedback_decode_errors".into(), feedback_decode_errors.count());
    stats.latency.insert("force_loop".into(), s.force_loop.summary());
    stats.latency.insert("feedback_to_port".into(), s.to_port.summary());
    stats.published.insert(glove_pub.key(), glove_pub.sequenced());
    let (health_key, health_count) = health.published();
    stats.published.insert(health_key, health_count);
    Ok(stats)
}

fn counters_list(c: &Counters, s: &Shared, published: u64) -> Vec<(String, u64)> {
    [
        ("glove_frames", c.glove_frames),
        ("glove_published", published),
        ("frame_errors", c.frame_errors),
        ("decode_errors", c.decode_errors),
        ("seq_gaps", c.seq_gaps),
        ("connects", c.connects),
        ("open_failures", c.open_failures),
        ("handshakes", c.handshakes),
        ("port_losses", c.port_losses),
        ("glove_encoder_fault_frames", c.glove_encoder_fault_frames),
        ("glove_loop_overruns", c.glove_loop_overruns),
        ("feedback_received", s.feedback_received),
        ("feedback_written", s.feedback_written),
        ("write_errors", s.write_errors),
        ("releases", s.releases),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}
