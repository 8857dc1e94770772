//! The recorder: every stream of a rig, from any Zenoh peer, into an MCAP file.
//!
//! It subscribes to `dexmouse/<rig>/**`, gives each key its own channel (the MCAP topic is the key with a leading
//! `/`), and writes each sample with log time = its receive time here, and, for DEX-Mouse messages, publish time =
//! the source's capture stamp and sequence = the source's sequence number, both read from the message's
//! [`Header`]. Samples of other publishers are recorded raw with the encoding they carried, publish time = log
//! time and a per-channel counter as sequence. Nothing received is dropped for not being understood.
//!
//! Zenoh's receive callback only copies the sample into a bounded queue (a full queue drops and counts, it never
//! blocks Zenoh); a writer loop drains it into the file and flushes it every second, closing the current chunk, so
//! a crash loses at most the last second. Ctrl-C finishes the file (summary and index) cleanly.
//!
//! # Layout
//! - [`run`]: the subscription and the writer loop.
//! - [`writer`]: the MCAP side: channels, headers, flushing.
//! - [`read`]: reading a recording back (per-channel counts), for summaries and tests.
//! - [`recover`]: a complete, indexed copy of a recording whose writer died.

pub mod read;
pub mod recover;
pub mod ros2;
pub mod writer;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, TrySendError, sync_channel};
use std::time::{Duration, Instant};

use dexmouse_net::telemetry::{AgentStats, HealthReporter};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys, Shutdown, unix_now_ns};
use dexmouse_protocol::net::{Header, LinkState};
use writer::{McapSink, Sample};

/// The agent's name in health reports.
pub const AGENT: &str = "recorder";

/// How the recorder runs.
#[derive(Debug, Clone)]
pub struct RecorderConfig {
    /// The rig to record.
    pub keys: RigKeys,
    /// The folder recordings go to (created if missing).
    pub out_dir: PathBuf,
    /// Samples that may wait between Zenoh and the disk before new ones are dropped (and counted).
    pub queue_capacity: usize,
    /// Flush (close the current chunk and write it out) at least this often.
    pub flush_interval: Duration,
}

impl RecorderConfig {
    /// Defaults: a queue of 65 536 samples, flushed every second.
    pub fn new(keys: RigKeys, out_dir: PathBuf) -> Self {
        Self { keys, out_dir, queue_capacity: 65_536, flush_interval: Duration::from_secs(1) }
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

/// Runs the recorder until `shutdown`; returns the recording's path and the recorder's stats.
pub fn run(
    config: RecorderConfig,
    session: &dexmouse_net::Session,
    shutdown: &Shutdown,
) -> Result<(PathBuf, AgentStats), RecorderError> {
    let path = config.out_dir.join(format!("{}-{}.mcap", config.keys.rig(), utc_timestamp(unix_now_ns())));
    let mut sink = McapSink::create(&path)?;
    tracing::info!("recording dexmouse/{}/** to {}", config.keys.rig(), path.display());

    let (tx, rx) = sync_channel::<Sample>(config.queue_capacity);
    let dropped = Arc::new(AtomicU64::new(0));
    let drop_logged = Arc::new(AtomicBool::new(false));
    let (cb_dropped, cb_logged) = (dropped.clone(), drop_logged.clone());
    let subscriber = session
        .declare_subscriber(config.keys.all())
        .callback(move |sample| {
            let s = Sample {
                key: sample.key_expr().as_str().to_owned(),
                encoding: sample.encoding().to_string(),
                payload: sample.payload().to_bytes().into_owned(),
                received_ns: unix_now_ns(),
            };
            if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) = tx.try_send(s) {
                cb_dropped.fetch_add(1, Ordering::Relaxed);
                if !cb_logged.swap(true, Ordering::Relaxed) {
                    tracing::warn!("recorder queue full: dropping samples (counted)");
                }
            }
        })
        .wait()
        .map_err(|e| NetError::Zenoh { context: "subscribing to the rig".into(), source: e })?;
    let mut health = HealthReporter::new(session, &config.keys, AGENT)?;
    let _clock = dexmouse_net::clock::serve_clock(session, &config.keys, AGENT)?;

    let result = write_loop(&config, &rx, &mut sink, &mut health, &dropped, shutdown);
    // Stop receiving, then write what is still queued.
    drop(subscriber);
    while let Ok(s) = rx.try_recv() {
        sink.write(s)?;
    }
    let summary = sink.finish()?;
    result?;

    let mut stats = AgentStats::new(AGENT);
    stats.counters.insert("recorded".into(), summary.messages);
    stats.counters.insert("dropped".into(), dropped.load(Ordering::Relaxed));
    stats.counters.insert("channels".into(), summary.channels);
    let (health_key, health_count) = health.published();
    stats.published.insert(health_key, health_count);
    tracing::info!("wrote {} messages on {} channels to {}", summary.messages, summary.channels, path.display());
    Ok((path, stats))
}

fn write_loop(
    config: &RecorderConfig,
    rx: &Receiver<Sample>,
    sink: &mut McapSink,
    health: &mut HealthReporter,
    dropped: &AtomicU64,
    shutdown: &Shutdown,
) -> Result<(), RecorderError> {
    let mut last_flush = Instant::now();
    while !shutdown.is_triggered() {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(s) => sink.write(s)?,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        let now = Instant::now();
        if now.duration_since(last_flush) >= config.flush_interval {
            sink.flush()?;
            last_flush = now;
        }
        health.tick(now, LinkState::Up, || {
            vec![
                ("recorded".to_owned(), sink.messages()),
                ("dropped".to_owned(), dropped.load(Ordering::Relaxed)),
                ("channels".to_owned(), sink.channel_count()),
            ]
        });
    }
    Ok(())
}

/// Reads the [`Header`] that begins every DEX-Mouse message.
pub fn dexmouse_header(encoding: &str, payload: &[u8]) -> Option<Header> {
    encoding.strip_prefix(dexmouse_protocol::net::ENCODING_PREFIX)?.strip_prefix(';')?;
    dexmouse_protocol::codec::decode_prefix::<Header>(payload).ok().map(|(h, _)| h)
}

/// `YYYYMMDDTHHMMSSZ` for a Unix time in ns (UTC, proleptic Gregorian).
pub fn utc_timestamp(unix_ns: u64) -> String {
    let secs = unix_ns / 1_000_000_000;
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_are_utc_calendar_dates() {
        assert_eq!(utc_timestamp(0), "19700101T000000Z");
        assert_eq!(utc_timestamp(951_782_400_000_000_000), "20000229T000000Z");
        assert_eq!(utc_timestamp(1_798_761_599_000_000_000), "20261231T235959Z");
    }
}
