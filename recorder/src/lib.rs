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
//! - [`run`]: the subscription, the clock prober, the writer loop and its episodes.
//! - [`translate`], [`ros2`], [`dexmouse_msgs`]: what is written for each stream.
//! - [`writer`]: one MCAP file. [`episode`]: the dataset folder and its index.
//! - [`control`]: episode commands. [`read`], [`recover`], [`inspect`]: reading recordings back.

pub mod control;
pub mod dexmouse_msgs;
pub mod episode;
pub mod inspect;
pub mod read;
pub mod recover;
pub mod ros2;
pub mod translate;
pub mod writer;

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError, TrySendError, channel, sync_channel};
use std::time::{Duration, Instant};

use control::{ControlError, EpisodeReply};
use dexmouse_net::AgentScaffold;
use dexmouse_net::clock::{ClockEstimate, probe_all, query_all};
use dexmouse_net::contracts::{AgentDescription, HandInfo, RecorderCounters, RecorderDescription};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys, Shutdown, unix_now_ns};
use dexmouse_protocol::net::LinkState;
use episode::{Dataset, EpisodeEntry, Outcome};
use translate::{Record, SchemaRef, Translator};
use writer::{McapSink, Sample};

/// The agent's name in health reports.
pub const AGENT: &str = dexmouse_net::keys::agents::RECORDER;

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

/// What the prober thread hands the writer.
enum Probe {
    Clocks(BTreeMap<String, ClockEstimate>),
    Hand { profile: String, names: Vec<String> },
}

/// The episode being recorded.
struct Current {
    id: u64,
    sink: McapSink,
    task: String,
    start_ns: u64,
    outcome: Option<Outcome>,
    /// Agents whose configuration is in this episode's metadata.
    described: std::collections::HashSet<String>,
    /// Whether the hand's description is.
    hand_described: bool,
}

/// Everything the writer loop owns.
struct Recorder<'a> {
    config: &'a RecorderConfig,
    session: &'a dexmouse_net::Session,
    dataset: Dataset,
    current: Option<Current>,
    translator: Translator,
    clocks: HashMap<String, ClockEstimate>,
    hand_profile: Option<String>,
    hand_asked: Option<Instant>,
    clock_asked: HashMap<String, Instant>,
    last_file: Option<PathBuf>,
    /// The collection mode the robot agent last published (`attached`, `teleoperation`); episodes started after it
    /// carry it instead of the configured one.
    live_mode: Option<String>,
    recorded: u64,
    outside_episodes: u64,
    episodes: u64,
    /// Sequence gaps over every finished episode's streams: samples lost upstream.
    gaps: u64,
    /// Agents whose `config/<agent>` did not decode as their description (logged once each).
    misdescribed: std::collections::HashSet<String>,
}

impl Recorder<'_> {
    fn start(&mut self, task: Option<String>) -> Result<EpisodeReply, ControlError> {
        if let Some(c) = &self.current {
            return Err(ControlError::AlreadyRecording(c.id));
        }
        let (id, path) = self.dataset.next_episode();
        let mut sink = McapSink::create(&path)?;
        let task = task.unwrap_or_else(|| self.config.task.clone());
        let start_ns = unix_now_ns();
        let meta = BTreeMap::from([
            ("episode".to_owned(), id.to_string()),
            ("task".to_owned(), task.clone()),
            ("rig".to_owned(), self.config.keys.rig().to_owned()),
            ("mode".to_owned(), self.live_mode.clone().unwrap_or_else(|| self.config.mode.clone())),
            ("software_version".to_owned(), concat!("dexmouse ", env!("CARGO_PKG_VERSION")).to_owned()),
            ("start_ns".to_owned(), start_ns.to_string()),
        ]);
        sink.metadata("episode", meta)?;
        for (agent, e) in self.clocks.clone() {
            self.write_clock(&mut sink, &agent, &e)?;
        }
        tracing::info!("episode {id} ({task:?}) recording to {}", path.display());
        self.current = Some(Current {
            id,
            sink,
            task: task.clone(),
            start_ns,
            outcome: None,
            described: Default::default(),
            hand_described: false,
        });
        // The configurations of the agents already running; agents that join later are described when their
        // first health report arrives.
        let configs =
            query_all(self.session, &self.config.keys.config("*"), Duration::from_millis(300)).unwrap_or_default();
        self.describe(configs)?;
        self.describe_hand()?;
        Ok(EpisodeReply::Started { episode: id, task, file: path.display().to_string() })
    }

    fn stop(&mut self) -> Result<EpisodeReply, ControlError> {
        let c = self.current.take().ok_or(ControlError::NotRecording)?;
        let path = c.sink.path().to_path_buf();
        let summary = c.sink.finish()?;
        let end_ns = unix_now_ns();
        let entry = EpisodeEntry {
            id: c.id,
            file: path.file_name().map(|f| f.to_string_lossy().into_owned()).unwrap_or_default(),
            task: c.task,
            outcome: c.outcome,
            rig: self.config.keys.rig().to_owned(),
            start_ns: c.start_ns,
            end_ns,
            duration_s: end_ns.saturating_sub(c.start_ns) as f64 / 1e9,
            streams: summary.streams,
        };
        let gaps: u64 = entry.streams.values().map(|s| s.gaps).sum();
        self.gaps += gaps;
        tracing::info!(
            "episode {} finished: {:.1} s, {} messages on {} channels, {gaps} gaps",
            c.id,
            entry.duration_s,
            summary.messages,
            summary.channels
        );
        let reply = EpisodeReply::Stopped {
            episode: c.id,
            messages: summary.messages,
            gaps,
            duration_s: entry.duration_s,
            file: path.display().to_string(),
        };
        self.dataset.add(entry)?;
        self.last_file = Some(path);
        self.episodes += 1;
        Ok(reply)
    }

    fn discard(&mut self) -> Result<EpisodeReply, ControlError> {
        if let Some(c) = self.current.take() {
            let path = c.sink.path().to_path_buf();
            let _ = c.sink.finish();
            let _ = std::fs::remove_file(&path);
            tracing::info!("episode {} discarded", c.id);
            return Ok(EpisodeReply::Discarded { discarded: c.id });
        }
        match self.dataset.discard_last()? {
            Some(id) => {
                tracing::info!("episode {id} discarded");
                Ok(EpisodeReply::Discarded { discarded: id })
            }
            None => Err(ControlError::NothingToDiscard),
        }
    }

    fn execute(&mut self, command: control::Command) -> Result<EpisodeReply, ControlError> {
        use control::Command;
        match command {
            Command::Start { task } => self.start(task),
            Command::Stop => self.stop(),
            Command::Toggle if self.current.is_some() => self.stop(),
            Command::Toggle => self.start(None),
            Command::Discard => self.discard(),
            Command::Mark { outcome } => match &mut self.current {
                Some(c) => {
                    c.outcome = Some(outcome);
                    Ok(EpisodeReply::Marked { episode: c.id, outcome })
                }
                None => match self.dataset.mark_last(outcome)? {
                    Some(id) => Ok(EpisodeReply::Marked { episode: id, outcome }),
                    None => Err(ControlError::NothingToMark),
                },
            },
            Command::Rerecord => {
                let task = match &self.current {
                    Some(c) => Some(c.task.clone()),
                    None => self.dataset.entries().last().map(|e| e.task.clone()),
                };
                self.discard()?;
                self.start(task)
            }
            Command::Quit => Ok(EpisodeReply::Quitting { quitting: true }),
        }
    }

    fn write_clock(&mut self, sink: &mut McapSink, agent: &str, e: &ClockEstimate) -> Result<(), RecorderError> {
        let rec = Record {
            topic: format!("/{}", self.config.keys.recorder_clock()),
            schema: Some(SchemaRef::from(&dexmouse_msgs::CLOCK_ESTIMATE)),
            message_encoding: ros2::MESSAGE_ENCODING.to_owned(),
            data: dexmouse_msgs::clock_estimate(agent, e),
            seq: None,
            stamp_ns: Some(e.at_ns),
            source: None,
        };
        sink.write(&rec, e.at_ns, e.at_ns)
    }

    fn on_probe(&mut self, p: Probe) -> Result<(), RecorderError> {
        match p {
            Probe::Clocks(estimates) => {
                for (agent, e) in estimates {
                    if let Some(mut c) = self.current.take() {
                        let r = self.write_clock(&mut c.sink, &agent, &e);
                        self.current = Some(c);
                        r?;
                    }
                    self.clocks.insert(agent, e);
                }
            }
            Probe::Hand { profile, names } => {
                self.translator.set_hand_names(names);
                self.hand_profile = Some(profile);
                self.describe_hand()?;
            }
        }
        Ok(())
    }

    /// Writes agents' configurations (query answers `(key, json)`) into the current episode's metadata, once each,
    /// as the agent sent them (entry `json`). One that does not decode as its agent's [`AgentDescription`] is
    /// recorded all the same, with a warning (once per agent).
    fn describe(&mut self, configs: Vec<(String, Vec<u8>)>) -> Result<(), RecorderError> {
        let prefix = self.config.keys.config("");
        let Some(c) = self.current.as_mut() else { return Ok(()) };
        for (key, json) in configs {
            let agent = key.strip_prefix(&prefix).unwrap_or(&key).to_owned();
            if c.described.insert(agent.clone()) {
                if let Err(e) = AgentDescription::decode(&agent, &json) {
                    if self.misdescribed.insert(agent.clone()) {
                        tracing::warn!("{key} is not a description of the {agent} (recorded as it is): {e}");
                    }
                }
                let entry = BTreeMap::from([("json".to_owned(), String::from_utf8_lossy(&json).into_owned())]);
                c.sink.metadata(&format!("config/{agent}"), entry)?;
            }
        }
        Ok(())
    }

    /// Writes the hand's description into the current episode's metadata, once known.
    fn describe_hand(&mut self) -> Result<(), RecorderError> {
        let (Some(c), Some(profile)) = (self.current.as_mut(), self.hand_profile.as_ref()) else { return Ok(()) };
        if !c.hand_described {
            c.hand_described = true;
            let entry = BTreeMap::from([
                ("profile".to_owned(), profile.clone()),
                ("joint_names".to_owned(), self.translator.hand_names().join(",")),
            ]);
            c.sink.metadata("hand", entry)?;
        }
        Ok(())
    }

    fn on_sample(&mut self, s: &Sample) -> Result<(), RecorderError> {
        if self.config.keys.stream(&s.key) == Some("robot/mode") {
            use dexmouse_protocol::net::{Mode, RobotMode};
            if let Ok(m) = dexmouse_protocol::codec::decode::<RobotMode>(&s.payload) {
                match m.mode {
                    Mode::Attached => self.live_mode = Some("attached".into()),
                    Mode::Teleop => self.live_mode = Some("teleoperation".into()),
                    // Holding says nothing about how the data is being collected.
                    Mode::Hold => {}
                }
            }
        }
        if self.current.is_none() {
            self.outside_episodes += 1;
            return Ok(());
        }
        // An agent seen for the first time in this episode: record how it is configured.
        if let Some(agent) = self.config.keys.stream(&s.key).and_then(|st| st.strip_prefix("health/")) {
            if self.current.as_ref().is_some_and(|c| !c.described.contains(agent)) {
                let answers = query_all(self.session, &self.config.keys.config(agent), Duration::from_millis(300))
                    .unwrap_or_default();
                if answers.is_empty() {
                    // Not every publisher describes itself; do not ask again in this episode.
                    if let Some(c) = self.current.as_mut() {
                        c.described.insert(agent.to_owned());
                    }
                }
                self.describe(answers)?;
            }
        }
        // The hand's joint names are needed before its first JointState: ask the robot (at most once a second).
        let is_hand = self.config.keys.stream(&s.key).is_some_and(|st| st.starts_with("hand/"));
        if is_hand
            && !self.translator.has_hand_names()
            && self.hand_asked.is_none_or(|t| t.elapsed() > Duration::from_secs(1))
        {
            self.hand_asked = Some(Instant::now());
            let info =
                query_all(self.session, &self.config.keys.hand_info(), Duration::from_millis(300)).unwrap_or_default();
            if let Some((profile, names)) = info.first().and_then(|(_, b)| hand_info(b)) {
                self.on_probe(Probe::Hand { profile, names })?;
            }
        }
        // A source whose clock is not yet known: measure it now rather than at the next periodic probe, so its
        // stamps are corrected from (nearly) its first message on.
        if let Some(agent) = self.config.keys.stream(&s.key).and_then(dexmouse_net::keys::publisher_of) {
            let asked = self.clock_asked.get(agent).is_some_and(|t| t.elapsed() < Duration::from_secs(1));
            if !self.clocks.contains_key(agent) && !asked {
                self.clock_asked.insert(agent.to_owned(), Instant::now());
                let key = self.config.keys.clock(agent);
                if let Ok(Some(e)) = dexmouse_net::clock::probe(self.session, &key, 3, Duration::from_millis(200)) {
                    self.on_probe(Probe::Clocks(BTreeMap::from([(agent.to_owned(), e)])))?;
                }
            }
        }
        let Some(c) = self.current.as_mut() else { return Ok(()) };
        for rec in self.translator.translate(s) {
            let publish_ns = match (rec.stamp_ns, rec.source.as_deref().and_then(|a| self.clocks.get(a))) {
                (Some(stamp), Some(clock)) => clock.to_local_ns(stamp),
                (Some(stamp), None) => stamp,
                (None, _) => s.received_ns,
            };
            c.sink.write(&rec, s.received_ns, publish_ns)?;
            self.recorded += 1;
        }
        Ok(())
    }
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
            let mut have_names = false;
            loop {
                if let Ok(e) = probe_all(&session, &keys, 5, Duration::from_millis(200)) {
                    if !e.is_empty() && probe_tx.send(Probe::Clocks(e)).is_err() {
                        break;
                    }
                }
                if !have_names {
                    let info = query_all(&session, &keys.hand_info(), Duration::from_millis(200)).unwrap_or_default();
                    if let Some((profile, names)) = info.first().and_then(|(_, b)| hand_info(b)) {
                        have_names = probe_tx.send(Probe::Hand { profile, names }).is_ok();
                    }
                }
                if stop.sleep(interval) {
                    break;
                }
            }
        })
    };

    let mut rec = Recorder {
        config: &config,
        session,
        dataset,
        current: None,
        translator: Translator::new(config.keys.clone()),
        clocks: HashMap::new(),
        hand_profile: None,
        hand_asked: None,
        clock_asked: HashMap::new(),
        last_file: None,
        live_mode: None,
        recorded: 0,
        outside_episodes: 0,
        episodes: 0,
        gaps: 0,
        misdescribed: Default::default(),
    };
    // Give the first clock probe (and the hand's description) a moment, so the first episode starts aligned.
    if let Ok(p) = probe_rx.recv_timeout(Duration::from_millis(500)) {
        rec.on_probe(p)?;
    }
    if config.start_at_once {
        rec.start(None).map_err(|e| e.into_recorder_error(&config.out_dir))?;
    }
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
    }
    .write_into(&mut stats);
    agent.finish(&mut stats);
    let path = rec.last_file.clone().unwrap_or_else(|| config.out_dir.clone());
    Ok((path, stats))
}

/// The robot's `hand/info` ([`HandInfo`]): its profile's name and joint names; `None` for an answer that is not
/// one (logged once per process).
fn hand_info(json: &[u8]) -> Option<(String, Vec<String>)> {
    static LOGGED: AtomicBool = AtomicBool::new(false);
    match serde_json::from_slice::<HandInfo>(json) {
        Ok(info) => Some((info.profile, info.joint_names)),
        Err(e) => {
            if !LOGGED.swap(true, Ordering::Relaxed) {
                tracing::warn!("the robot's hand/info is not a hand description: {e}");
            }
            None
        }
    }
}

fn write_loop(
    rec: &mut Recorder<'_>,
    rx: &Receiver<Sample>,
    control_rx: &Receiver<control::Request>,
    probe_rx: &Receiver<Probe>,
    agent: &mut AgentScaffold,
    dropped: &AtomicU64,
    shutdown: &Shutdown,
) -> Result<(), RecorderError> {
    let mut last_flush = Instant::now();
    let mut next_tick = Instant::now();
    while !shutdown.is_triggered() {
        // Everything queued since the last tick, then sleep to the next (the queue holds seconds of samples).
        loop {
            match rx.try_recv() {
                Ok(s) => rec.on_sample(&s)?,
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => return Ok(()),
            }
        }
        while let Ok(p) = probe_rx.try_recv() {
            rec.on_probe(p)?;
        }
        while let Ok(request) = control_rx.try_recv() {
            let quit = request.command == control::Command::Quit;
            let result = rec.execute(request.command.clone());
            request.answer(result);
            if quit {
                return Ok(());
            }
        }
        let now = Instant::now();
        if now.duration_since(last_flush) >= rec.config.flush_interval {
            if let Some(c) = rec.current.as_mut() {
                c.sink.flush()?;
            }
            last_flush = now;
        }
        let link = if rec.current.is_some() { LinkState::Up } else { LinkState::Stale };
        agent.health(now, link, || {
            vec![
                ("recorded".to_owned(), rec.recorded),
                ("dropped".to_owned(), dropped.load(Ordering::Relaxed)),
                ("episodes".to_owned(), rec.episodes),
                ("recording".to_owned(), u64::from(rec.current.is_some())),
                // Sequence gaps in the current episode, over all streams: lost samples, live.
                (
                    "gaps".to_owned(),
                    rec.current.as_ref().map_or(0, |c| c.sink.streams().values().map(|s| s.gaps).sum()),
                ),
            ]
        });
        // A tick missed on a busy machine is not made up: the next one is a tick from now.
        next_tick = (next_tick + rec.config.write_tick).max(Instant::now());
        if shutdown.sleep_until(next_tick) {
            break;
        }
    }
    Ok(())
}

/// Reads the [`dexmouse_protocol::net::Header`] that begins every DEX-Mouse message.
pub fn dexmouse_header(encoding: &str, payload: &[u8]) -> Option<dexmouse_protocol::net::Header> {
    encoding.strip_prefix(dexmouse_protocol::net::ENCODING_PREFIX)?.strip_prefix(';')?;
    dexmouse_protocol::codec::decode_prefix::<dexmouse_protocol::net::Header>(payload).ok().map(|(h, _)| h)
}

#[cfg(test)]
mod hand_info_tests {
    #[test]
    fn hand_info_reads_the_robots_answer_and_nothing_else() {
        let json = br#"{"profile":"blue-robin","joint_names":["thumb","index"]}"#;
        assert_eq!(
            super::hand_info(json),
            Some(("blue-robin".to_owned(), vec!["thumb".to_owned(), "index".to_owned()]))
        );
        assert_eq!(super::hand_info(br#"{"profile":"blue-robin","joint_names":[1]}"#), None);
        assert_eq!(super::hand_info(b"not json"), None);
    }
}
