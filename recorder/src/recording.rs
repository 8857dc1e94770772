//! The episode being recorded and the writer loop that owns it: samples, clock estimates and episode commands in,
//! MCAP records and episode files out ([`crate::run`] subscribes, starts the threads and hands this their queues).

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

use dexmouse_net::AgentScaffold;
use dexmouse_net::clock::{ClockEstimate, query_all};
use dexmouse_net::contracts::{AgentDescription, HandInfo};
use dexmouse_net::{Shutdown, unix_now_ns};
use dexmouse_protocol::net::LinkState;

use crate::control::{self, ControlError, EpisodeReply};
use crate::episode::{Dataset, EpisodeEntry, Outcome};
use crate::status::StatusPublisher;
use crate::translate::Translator;
use crate::watch::{StreamWatch, WatchEvent};
use crate::writer::{McapSink, Sample};
use crate::{RecorderConfig, RecorderError};

/// What the prober thread hands the writer.
pub(crate) enum Probe {
    Clocks(BTreeMap<String, ClockEstimate>),
    Hand { profile: String, names: Vec<String> },
}

/// The episode being recorded.
pub(crate) struct Current {
    pub(crate) id: u64,
    pub(crate) sink: McapSink,
    pub(crate) task: String,
    pub(crate) start_ns: u64,
    pub(crate) outcome: Option<Outcome>,
    /// Agents whose configuration is in this episode's metadata.
    pub(crate) described: std::collections::HashSet<String>,
    /// Whether the hand's description is.
    pub(crate) hand_described: bool,
    /// Streams that stop arriving.
    pub(crate) watch: StreamWatch,
}

/// Everything the writer loop owns.
pub(crate) struct Recorder<'a> {
    pub(crate) config: &'a RecorderConfig,
    pub(crate) session: &'a dexmouse_net::Session,
    pub(crate) dataset: Dataset,
    pub(crate) current: Option<Current>,
    pub(crate) translator: Translator,
    pub(crate) clocks: HashMap<String, ClockEstimate>,
    pub(crate) hand_profile: Option<String>,
    pub(crate) hand_asked: Option<Instant>,
    pub(crate) clock_asked: HashMap<String, Instant>,
    pub(crate) last_file: Option<PathBuf>,
    /// The collection mode the robot agent last published (`attached`, `teleoperation`); episodes started after it
    /// carry it instead of the configured one.
    pub(crate) live_mode: Option<String>,
    pub(crate) recorded: u64,
    pub(crate) outside_episodes: u64,
    pub(crate) episodes: u64,
    /// Sequence gaps over every finished episode's streams: samples lost upstream.
    pub(crate) gaps: u64,
    /// Times a stream stopped arriving, over every finished episode.
    pub(crate) silences: u64,
    /// Agents whose `config/<agent>` did not decode as their description (logged once each).
    pub(crate) misdescribed: std::collections::HashSet<String>,
    /// Where the recorder's status goes (`recorder/status`).
    pub(crate) status_publisher: Option<StatusPublisher>,
}

impl<'a> Recorder<'a> {
    pub(crate) fn new(config: &'a RecorderConfig, session: &'a dexmouse_net::Session, dataset: Dataset) -> Self {
        Recorder {
            config,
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
            silences: 0,
            misdescribed: Default::default(),
            status_publisher: None,
        }
    }
}

impl Recorder<'_> {
    pub(crate) fn start(&mut self, task: Option<String>) -> Result<EpisodeReply, ControlError> {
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
            watch: StreamWatch::default(),
        });
        // The configurations of the agents already running; agents that join later are described when their
        // first health report arrives.
        let configs =
            query_all(self.session, &self.config.keys.config("*"), Duration::from_millis(300)).unwrap_or_default();
        self.describe(configs)?;
        self.describe_hand()?;
        Ok(EpisodeReply::Started { episode: id, task, file: path.display().to_string() })
    }

    pub(crate) fn stop(&mut self) -> Result<EpisodeReply, ControlError> {
        let c = self.current.take().ok_or(ControlError::NotRecording)?;
        let path = c.sink.path().to_path_buf();
        let mut summary = c.sink.finish()?;
        let end_ns = unix_now_ns();
        let mut watch = c.watch;
        let silent = watch.finish(end_ns);
        for (topic, s) in &silent {
            let stream = summary.streams.entry(topic.clone()).or_default();
            let ms = |ns: u64| ns / 1_000_000;
            (stream.silences, stream.silent_ms, stream.ended_early_ms) =
                (s.count, ms(s.total_ns), ms(s.ended_early_ns));
        }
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
        let silences: u64 = silent.values().map(|s| s.count).sum();
        (self.gaps, self.silences) = (self.gaps + gaps, self.silences + silences);
        let s = |ns: u64| ns as f64 / 1e9;
        let silent_text: Vec<String> = silent
            .iter()
            .map(|(topic, x)| match (x.count, x.ended_early_ns) {
                (n, 0) => format!("{topic}: {n} silences, {:.1} s", s(x.total_ns)),
                (0, early) => format!("{topic}: stopped {:.1} s before the end", s(early)),
                (n, early) => {
                    format!("{topic}: {n} silences, {:.1} s, stopped {:.1} s before the end", s(x.total_ns), s(early))
                }
            })
            .collect();
        let silent_text = if silent_text.is_empty() { String::new() } else { format!(" ({})", silent_text.join("; ")) };
        tracing::info!(
            "episode {} finished: {:.1} s, {} messages on {} channels, {gaps} gaps, {silences} silences{silent_text}",
            c.id,
            entry.duration_s,
            summary.messages,
            summary.channels
        );
        let reply = EpisodeReply::Stopped {
            episode: c.id,
            messages: summary.messages,
            gaps,
            silences,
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

    pub(crate) fn execute(&mut self, command: control::Command) -> Result<EpisodeReply, ControlError> {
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
        sink.write(&self.translator.clock_estimate(agent, e), e.at_ns, e.at_ns)
    }

    /// Records the recorder's own status (`json`, what it just published) in the current episode, as the
    /// console's Foxglove server shows it live: the recorder's own subscriber never receives it.
    fn record_status(&mut self, json: Vec<u8>) -> Result<(), RecorderError> {
        let Some(c) = self.current.as_mut() else { return Ok(()) };
        let received_ns = unix_now_ns();
        let key = self.config.keys.recorder_status();
        let encoding = dexmouse_net::zenoh::bytes::Encoding::APPLICATION_JSON.to_string();
        for rec in self.translator.translate(&Sample { key, encoding, payload: json, received_ns }) {
            c.sink.write(&rec, received_ns, received_ns)?;
        }
        Ok(())
    }

    pub(crate) fn on_probe(&mut self, p: Probe) -> Result<(), RecorderError> {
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
                if let Err(e) = AgentDescription::decode(&agent, &json)
                    && self.misdescribed.insert(agent.clone())
                {
                    tracing::warn!("{key} is not a description of the {agent} (recorded as it is): {e}");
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

    pub(crate) fn on_sample(&mut self, s: &Sample) -> Result<(), RecorderError> {
        if self.config.keys.stream(&s.key) == Some("robot/mode") {
            use dexmouse_protocol::net::{Mode, RobotMode};
            if let Ok(m) = dexmouse_protocol::codec::decode::<RobotMode>(&s.payload) {
                match m.mode {
                    Mode::Attached => self.live_mode = Some("attached".into()),
                    Mode::Teleop => self.live_mode = Some("teleoperation".into()),
                    Mode::Replay => self.live_mode = Some("replay".into()),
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
        if let Some(agent) = self.config.keys.stream(&s.key).and_then(|st| st.strip_prefix("health/"))
            && self.current.as_ref().is_some_and(|c| !c.described.contains(agent))
        {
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
            let agent = agent.as_ref();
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
        let records = self.translator.translate(s);
        // A sample is watched once, by its first record's topic (a glove sample also makes `glove/joints`).
        if let Some(WatchEvent::Resumed { topic, silent_ns }) =
            records.first().and_then(|first| c.watch.saw(&first.topic, s.received_ns))
        {
            tracing::info!(
                "episode {}: {topic} arrives again, after {:.1} s without a message",
                c.id,
                silent_ns as f64 / 1e9
            );
        }
        for rec in records {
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

    /// Says which of the current episode's streams stopped arriving by `now_ns` (once each, until they resume).
    pub(crate) fn watch_streams(&mut self, now_ns: u64) {
        let Some(c) = self.current.as_mut() else { return };
        for event in c.watch.poll(now_ns) {
            if let WatchEvent::Silent { topic, last_ns, rate_hz } = event {
                tracing::warn!(
                    "episode {}: {topic} stopped arriving ({:.1} s without a message; it came at {rate_hz:.0} Hz): \
                     the episode goes on recording without it",
                    c.id,
                    now_ns.saturating_sub(last_ns) as f64 / 1e9
                );
            }
        }
    }
}

/// The robot's `hand/info` ([`HandInfo`]): its profile's name and joint names; `None` for an answer that is not
/// one (logged once per process).
pub(crate) fn hand_info(json: &[u8]) -> Option<(String, Vec<String>)> {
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

/// The writer loop: every tick, what the queue holds, the clock prober's estimates and the episode commands;
/// flushes and health on their intervals. Returns on `shutdown`, a quit command or a failed write.
pub(crate) fn write_loop(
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
        rec.watch_streams(unix_now_ns());
        let now = Instant::now();
        if now.duration_since(last_flush) >= rec.config.flush_interval {
            if let Some(c) = rec.current.as_mut() {
                c.sink.flush()?;
            }
            last_flush = now;
        }
        let status = rec.status(unix_now_ns());
        if let Some(json) = rec.status_publisher.as_mut().and_then(|p| p.tick(now, unix_now_ns(), status)) {
            rec.record_status(json)?;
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
                // Streams of the current episode that stopped arriving and are silent now.
                ("silent_streams".to_owned(), rec.current.as_ref().map_or(0, |c| c.watch.silent().len() as u64)),
                // Times a stream stopped arriving, over every episode including the current one.
                ("silences".to_owned(), rec.silences + rec.current.as_ref().map_or(0, |c| c.watch.silences())),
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
