//! The recorder: every stream of a rig, from any Zenoh peer, into a dataset of MCAP episodes.
//!
//! It subscribes to `dexmouse/<rig>/**` and writes each episode to its own file, one channel per stream: log time
//! = receive time here; for DEX-Mouse messages, translated to ROS 2 ([`translate`]), publish time = the source's
//! capture stamp brought onto the recorder's clock with the latest estimate of the source's clock ([`clock`
//! probes](dexmouse_net::clock), recorded on their own channel), and sequence = the source's sequence number
//! (gaps counted per stream). Samples of other publishers are recorded raw. Nothing received during an episode is
//! dropped for not being understood.
//!
//! Zenoh's receive callback only copies each sample, with its receive stamp, into a bounded queue (a full queue drops
//! and counts, it never blocks Zenoh); the writer loop drains it every 10 ms (one wake-up per tick, not per sample)
//! and flushes every second, closing the chunk, so a crash loses at most the last second ([`recover`] rebuilds the
//! file). Episodes are started, stopped, discarded and marked through [`control`]; Ctrl-C finishes the current one
//! cleanly.
//!
//! # Layout
//! - [`run`]: the subscription, the clock prober and the episode control, around the writer loop (`recording.rs`:
//!   the episode being recorded, and the loop that feeds it).
//! - [`translate`], [`ros2`], [`dexmouse_msgs`]: what is written for each stream.
//! - [`writer`]: one MCAP file. [`episode`]: the dataset folder and its index. [`watch`]: streams that stop
//!   arriving during an episode (a warning once, the recorder's status and health, the index line).
//! - [`control`]: episode commands. [`read`], [`recover`], [`inspect`]: reading recordings back.
//! - `status.rs`: the recorder's status on `recorder/status`, once a second and on every change, so every console
//!   shows the same episode state; each one published during an episode is also recorded in it (the recorder's
//!   own subscriber never receives it), as the console's Foxglove server shows it live.

pub mod cdr;
pub mod control;
pub mod dexmouse_msgs;
pub mod episode;
pub mod inspect;
pub mod read;
mod recording;
pub mod recover;
pub mod ros2;
mod status;
pub mod translate;
pub mod watch;
pub mod writer;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{TrySendError, channel, sync_channel};
use std::time::{Duration, Instant};

use dexmouse_net::AgentScaffold;
use dexmouse_net::clock::{GrowingTimeout, probe_all, query_all};
use dexmouse_net::contracts::{RecorderCounters, RecorderDescription};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys, Shutdown};
use episode::Dataset;
use recording::{Probe, Recorder, hand_info, write_loop};
use writer::Sample;

/// The agent's name in health reports.
pub const AGENT: &str = dexmouse_net::keys::agents::RECORDER;

/// How often the recorder asks the robot for the hand's joint names (`hand/info`) until it answers.
pub const HAND_INFO_RETRY: Duration = Duration::from_millis(250);

/// How long the first question for the hand's joint names waits for the robot's answer; each unanswered one waits
/// twice as long as the one before, up to [`HAND_INFO_TIMEOUT_MAX`] (`dexmouse_net::clock::GrowingTimeout`).
pub const HAND_INFO_TIMEOUT: Duration = Duration::from_millis(200);

/// The longest the question for the hand's joint names waits for an answer.
pub const HAND_INFO_TIMEOUT_MAX: Duration = Duration::from_millis(3200);

/// How the recorder runs.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// The rig to record.
    pub keys: RigKeys,
    /// The dataset folder (created if missing; numbering continues after what is there).
    pub out_dir: PathBuf,
    /// The task label of episodes started without one.
    pub task: String,
    /// Start the first episode at once (else wait for a start command).
    pub start_at_once: bool,
    /// The collection mode written into each episode's metadata (`attached` or `teleoperation`).
    pub mode: String,
    /// Samples that may wait between Zenoh and the disk before new ones are dropped (and counted).
    pub queue_capacity: usize,
    /// The writer wakes this often and writes everything queued since (one wake-up per tick, not one per sample:
    /// at 1 kHz that leaves the CPU to the loop's agents; every sample keeps the receive stamp its callback took).
    pub write_tick: Duration,
    /// Flush (close the current chunk and write it out) at least this often.
    pub flush_interval: Duration,
    /// Probe the agents' clocks this often.
    pub clock_interval: Duration,
}

impl RecorderConfig {
    /// Defaults: task "unlabelled", first episode at once, attached mode, a queue of 65 536 samples written every
    /// 10 ms, flushed every second, clocks probed every 2 s.
    pub fn new(keys: RigKeys, out_dir: PathBuf) -> Self {
        Self {
            keys,
            out_dir,
            task: "unlabelled".into(),
            start_at_once: true,
            mode: "attached".into(),
            queue_capacity: 65_536,
            write_tick: Duration::from_millis(10),
            flush_interval: Duration::from_secs(1),
            clock_interval: Duration::from_secs(2),
        }
    }
}

/// Why the recorder stopped.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The recording could not be created or written.
    #[error("{path}: {reason}")]
    Io {
        /// The file or folder.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

/// Runs the recorder until `shutdown` (or a quit command); returns the last episode's file (or the dataset folder)
/// and the recorder's stats.
pub fn run(
    config: RecorderConfig,
    session: &dexmouse_net::Session,
    shutdown: &Shutdown,
) -> Result<(PathBuf, AgentStats), RecorderError> {
    let dataset = Dataset::open(&config.out_dir)?;
    tracing::info!("recording dexmouse/{}/** into the dataset {}", config.keys.rig(), config.out_dir.display());
    let (tx, rx) = sync_channel::<Sample>(config.queue_capacity);
    let dropped = Arc::new(AtomicU64::new(0));
    let drop_logged = Arc::new(AtomicBool::new(false));
    let (cb_dropped, cb_logged) = (dropped.clone(), drop_logged.clone());
    let subscriber = session
        .declare_subscriber(config.keys.all())
        .callback(move |sample| {
            let s = Sample::arrived(&sample);
            if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(s) {
                cb_dropped.fetch_add(1, Ordering::Relaxed);
                if !cb_logged.swap(true, Ordering::Relaxed) {
                    tracing::warn!("recorder queue full: dropping samples (counted)");
                }
            }
        })
        .wait()
        .map_err(|e| NetError::Zenoh { context: "subscribing to the rig".into(), source: e })?;
    let description = RecorderDescription {
        agent: AGENT.into(),
        rig: config.keys.rig().into(),
        out_dir: config.out_dir.display().to_string(),
        task: config.task.clone(),
        start_at_once: config.start_at_once,
        mode: config.mode.clone(),
        version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut agent = AgentScaffold::start(session, &config.keys, AGENT, &description)?;
    let status = status::StatusPublisher::declare(session, &config.keys)?;
    let (control_tx, control_rx) = channel::<control::Request>();
    let _control = control::serve(session, &config.keys, control_tx.clone())?;
    agent.announce(session)?;
    let _keyboard = if std::io::IsTerminal::is_terminal(&std::io::stdin()) {
        let k = control::keyboard::start(control_tx.clone());
        if k.is_some() {
            tracing::info!("{}", control::keyboard::HELP);
        }
        k
    } else {
        None
    };
    let (probe_tx, probe_rx) = channel::<Probe>();
    let prober = {
        let (session, keys, stop, interval) =
            (session.clone(), config.keys.clone(), shutdown.clone(), config.clock_interval);
        std::thread::spawn(move || {
            // The hand's joint names are asked for every HAND_INFO_RETRY until the robot answers (they name the
            // hand's JointStates from the first one), the clocks every `interval`.
            let (mut have_names, mut next_clocks) = (false, Instant::now());
            let mut hand_timeout = GrowingTimeout::new(HAND_INFO_TIMEOUT, HAND_INFO_TIMEOUT_MAX);
            loop {
                if Instant::now() >= next_clocks {
                    next_clocks = Instant::now() + interval;
                    if let Ok(e) = probe_all(&session, &keys, 5, Duration::from_millis(200))
                        && !e.is_empty()
                        && probe_tx.send(Probe::Clocks(e)).is_err()
                    {
                        break;
                    }
                }
                if !have_names {
                    let info = query_all(&session, &keys.hand_info(), hand_timeout.next_timeout()).unwrap_or_default();
                    if let Some((profile, names)) = info.first().and_then(|(_, b)| hand_info(b)) {
                        have_names = probe_tx.send(Probe::Hand { profile, names }).is_ok();
                    }
                }
                let wake = if have_names { next_clocks } else { next_clocks.min(Instant::now() + HAND_INFO_RETRY) };
                if stop.sleep_until(wake) {
                    break;
                }
            }
        })
    };

    let mut rec = Recorder::new(&config, session, dataset);
    // Give the first clock probe (and the hand's description) a moment, so the first episode starts aligned.
    if let Ok(p) = probe_rx.recv_timeout(Duration::from_millis(500)) {
        rec.on_probe(p)?;
    }
    if config.start_at_once {
        rec.start(None).map_err(|e| e.into_recorder_error(&config.out_dir))?;
    }
    rec.status_publisher = Some(status);
    let mut result = write_loop(&mut rec, &rx, &control_rx, &probe_rx, &mut agent, &dropped, shutdown);
    drop(subscriber);
    // Write what is still queued, then finish the episode. After a failure (a full disk) the first error is the
    // one reported: the file refuses every later write with an error of its own that says nothing of the cause.
    if result.is_ok() {
        result = std::iter::from_fn(|| rx.try_recv().ok()).try_for_each(|s| rec.on_sample(&s));
    }
    if rec.current.is_some() {
        let stopped = rec.stop().map_err(|e| e.into_recorder_error(&config.out_dir));
        result = result.and(stopped.map(drop));
    }
    shutdown.trigger();
    let _ = prober.join();
    result?;

    let mut stats = AgentStats::new(AGENT);
    RecorderCounters {
        recorded: rec.recorded,
        dropped: dropped.load(Ordering::Relaxed),
        outside_episodes: rec.outside_episodes,
        episodes: rec.episodes,
        gaps: rec.gaps,
        silences: rec.silences,
    }
    .write_into(&mut stats);
    agent.finish(&mut stats);
    let path = rec.last_file.clone().unwrap_or_else(|| config.out_dir.clone());
    Ok((path, stats))
}

/// Reads the [`dexmouse_protocol::net::Header`] that begins every DEX-Mouse message.
pub fn dexmouse_header(encoding: &str, payload: &[u8]) -> Option<dexmouse_protocol::net::Header> {
    encoding.strip_prefix(dexmouse_protocol::net::ENCODING_PREFIX)?.strip_prefix(';')?;
    dexmouse_protocol::codec::decode_prefix::<dexmouse_protocol::net::Header>(payload).ok().map(|(h, _)| h)
}
