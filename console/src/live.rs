//! The console on a live rig: Zenoh's callbacks hand samples to a bounded queue (a full queue drops and counts,
//! never blocks Zenoh), one thread owns the [`RigModel`] and refreshes a shared [`Snapshot`] ten times a second,
//! and the front ends read the newest snapshot whenever they draw. Nothing a front end does can slow a callback,
//! and so nothing it does reaches an agent.
//!
//! The console acts only through the queryables that exist: episode control (the recorder's) and the mode switch
//! and emergency stop (the robot's). See [`Control`].

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dexmouse_net::clock::{AskError, probe_all, query_all};
use dexmouse_net::contracts::{EpisodeReply, ModeReply};
use dexmouse_net::presence::{PresenceEvent, PresenceWatch};
use dexmouse_net::recorder_status::RecorderStatus;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys, Shutdown};
use dexmouse_protocol::codec::{decode, decode_prefix};
use dexmouse_protocol::net::{ArmState, GloveSample, HandState, Header, Health, RobotMode};
use dexmouse_recorder::control::Command;

use crate::model::{RigModel, Snapshot};

/// Samples waiting for the model: seconds of a 1 kHz rig. Beyond it, samples are dropped and counted.
pub const QUEUE: usize = 16_384;

/// How often the snapshot is refreshed.
pub const REFRESH: Duration = Duration::from_millis(100);

/// How often the console probes the agents' clocks and reads their versions (so an agent that starts later is
/// described within this).
pub const PROBE_EVERY: Duration = Duration::from_secs(2);

/// How long a command to an agent may take.
pub const ASK_TIMEOUT: Duration = Duration::from_secs(3);

/// What the callbacks hand the model.
#[derive(Debug)]
pub enum Event {
    /// A health report.
    Health(Health),
    /// An agent's presence came (`true`) or went.
    Presence(String, bool),
    /// A sample of a stream the console only counts.
    Stream(String, u64),
    /// A glove frame.
    Glove(GloveSample),
    /// A hand state.
    Hand(HandState),
    /// An arm state.
    Arm(ArmState),
    /// The robot's mode.
    Mode(RobotMode),
    /// The recorder's status.
    Recorder(RecorderStatus),
    /// An agent's software version.
    Version(String, String),
    /// An agent's clock offset from the console's, ns.
    Clock(String, i64),
}

impl Event {
    /// The event for a sample on `stream` (relative to the rig), or `None` for one that does not decode (counted
    /// by the caller).
    pub fn from_sample(stream: &str, payload: &[u8]) -> Option<Event> {
        Some(match stream {
            "glove/state" => Event::Glove(decode(payload).ok()?),
            "hand/state" => Event::Hand(decode(payload).ok()?),
            "arm/state" => Event::Arm(decode(payload).ok()?),
            "robot/mode" => Event::Mode(decode(payload).ok()?),
            "recorder/status" => Event::Recorder(serde_json::from_slice(payload).ok()?),
            s if s.starts_with("health/") => Event::Health(decode(payload).ok()?),
            // Every other DEX-Mouse message begins with its header: its sequence is all the console needs.
            s => Event::Stream(s.to_owned(), decode_prefix::<Header>(payload).ok()?.0.seq),
        })
    }

    fn apply(self, model: &mut RigModel, now: Duration) {
        match self {
            Event::Health(h) => model.on_health(now, &h),
            Event::Presence(agent, up) => model.on_presence(now, &agent, up),
            Event::Stream(stream, seq) => model.on_stream(now, &stream, seq),
            Event::Glove(g) => model.on_glove(now, &g),
            Event::Hand(h) => model.on_hand_state(now, &h),
            Event::Arm(a) => model.on_arm_state(now, &a),
            Event::Mode(m) => model.on_mode(now, &m),
            Event::Recorder(s) => model.on_recorder_status(now, s),
            Event::Version(agent, v) => model.on_version(&agent, &v),
            Event::Clock(agent, offset) => model.on_clock(&agent, offset),
        }
    }
}

/// What the console itself counts.
#[derive(Debug, Default)]
pub struct ConsoleCounters {
    /// Samples dropped because the model's queue was full.
    pub dropped: AtomicU64,
    /// Samples that did not decode.
    pub undecodable: AtomicU64,
    /// Samples handed to the model.
    pub received: AtomicU64,
}

/// The newest snapshot, shared between the model's thread and the front ends.
#[derive(Debug, Clone)]
pub struct SnapshotCell(Arc<Mutex<(u64, Arc<Snapshot>)>>);

impl SnapshotCell {
    fn new(s: Snapshot) -> Self {
        Self(Arc::new(Mutex::new((0, Arc::new(s)))))
    }

    /// The newest snapshot and its number (which counts up with each refresh).
    pub fn latest(&self) -> (u64, Arc<Snapshot>) {
        let g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        (g.0, g.1.clone())
    }

    fn store(&self, s: Snapshot) {
        let mut g = self.0.lock().unwrap_or_else(|e| e.into_inner());
        *g = (g.0 + 1, Arc::new(s));
    }
}

/// The live console: its subscriptions, the model's thread and the prober.
pub struct Live {
    snapshot: SnapshotCell,
    counters: Arc<ConsoleCounters>,
    _subscriber: dexmouse_net::zenoh::pubsub::Subscriber<()>,
    _presence: PresenceWatch,
    threads: Vec<JoinHandle<()>>,
    stop: Shutdown,
}

impl Live {
    /// Subscribes to `keys`' rig and starts the model; it runs until `shutdown`.
    pub fn start(session: &dexmouse_net::Session, keys: &RigKeys, shutdown: &Shutdown) -> Result<Self, NetError> {
        let (tx, rx) = sync_channel::<Event>(QUEUE);
        let counters = Arc::new(ConsoleCounters::default());
        let subscriber = {
            let (tx, counters, rig) = (tx.clone(), counters.clone(), keys.clone());
            session
                .declare_subscriber(keys.all())
                .callback(move |sample| {
                    let key = sample.key_expr().as_str();
                    let Some(stream) = rig.stream(key) else { return };
                    let payload = sample.payload().to_bytes();
                    match Event::from_sample(stream, &payload) {
                        Some(e) => hand_over(&tx, &counters, e),
                        None => {
                            counters.undecodable.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                })
                .wait()
                .map_err(|source| NetError::Zenoh { context: "subscribing to the rig".into(), source })?
        };
        let presence = {
            let (tx, counters) = (tx.clone(), counters.clone());
            dexmouse_net::presence::watch(session, keys, None, move |e| {
                let e = match e {
                    PresenceEvent::Up(agent) => Event::Presence(agent, true),
                    PresenceEvent::Down(agent) => Event::Presence(agent, false),
                };
                hand_over(&tx, &counters, e);
            })?
        };
        let snapshot = SnapshotCell::new(RigModel::new().snapshot(Duration::ZERO));
        let stop = shutdown.clone();
        let model = {
            let (cell, stop) = (snapshot.clone(), stop.clone());
            std::thread::Builder::new()
                .name("console-model".into())
                .spawn(move || model_loop(&rx, &cell, &stop))
                .map_err(|e| NetError::Config(format!("starting the console's model: {e}")))?
        };
        let prober = {
            let (session, keys, stop, counters) = (session.clone(), keys.clone(), stop.clone(), counters.clone());
            std::thread::Builder::new()
                .name("console-probe".into())
                .spawn(move || probe_loop(&session, &keys, &tx, &counters, &stop))
                .map_err(|e| NetError::Config(format!("starting the console's prober: {e}")))?
        };
        Ok(Self {
            snapshot,
            counters,
            _subscriber: subscriber,
            _presence: presence,
            threads: vec![model, prober],
            stop,
        })
    }

    /// The newest snapshot and its number.
    pub fn latest(&self) -> (u64, Arc<Snapshot>) {
        self.snapshot.latest()
    }

    /// The shared snapshot, for a front end on another thread.
    pub fn cell(&self) -> SnapshotCell {
        self.snapshot.clone()
    }

    /// What the console counted.
    pub fn counters(&self) -> &ConsoleCounters {
        &self.counters
    }
}

impl Drop for Live {
    fn drop(&mut self) {
        self.stop.trigger();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

fn hand_over(tx: &SyncSender<Event>, counters: &ConsoleCounters, e: Event) {
    match tx.try_send(e) {
        Ok(()) => {
            counters.received.fetch_add(1, Ordering::Relaxed);
        }
        Err(TrySendError::Full(_)) => {
            if counters.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::warn!("the console's queue is full: dropping samples (counted); the rig is not slowed");
            }
        }
        Err(TrySendError::Disconnected(_)) => {}
    }
}

fn model_loop(rx: &Receiver<Event>, cell: &SnapshotCell, stop: &Shutdown) {
    let start = Instant::now();
    let mut model = RigModel::new();
    let mut next = start;
    while !stop.is_triggered() {
        match rx.recv_timeout(next.saturating_duration_since(Instant::now())) {
            Ok(e) => e.apply(&mut model, start.elapsed()),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
        if Instant::now() >= next {
            cell.store(model.snapshot(start.elapsed()));
            next = (next + REFRESH).max(Instant::now());
        }
    }
}

fn probe_loop(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    tx: &SyncSender<Event>,
    counters: &ConsoleCounters,
    stop: &Shutdown,
) {
    let configs = keys.config("");
    loop {
        if let Ok(estimates) = probe_all(session, keys, 3, Duration::from_millis(200)) {
            for (agent, e) in estimates {
                hand_over(tx, counters, Event::Clock(agent, e.offset_ns));
            }
        }
        for (key, json) in query_all(session, &keys.config("*"), Duration::from_millis(300)).unwrap_or_default() {
            let Some(agent) = key.strip_prefix(&configs) else { continue };
            let version = serde_json::from_slice::<serde_json::Value>(&json)
                .ok()
                .and_then(|v| v.get("version").and_then(|v| v.as_str()).map(str::to_owned));
            if let Some(version) = version {
                hand_over(tx, counters, Event::Version(agent.to_owned(), version));
            }
        }
        if stop.sleep(PROBE_EVERY) {
            break;
        }
    }
}

/// What the console asks of the rig, through the agents' own queryables.
#[derive(Clone)]
pub struct Control {
    session: dexmouse_net::Session,
    keys: RigKeys,
}

/// A console action, as the front ends name them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Action {
    /// The recorder's episode control.
    Episode(Command),
    /// The robot's mode (`attached`, `teleop`, `hold`).
    Mode(String),
    /// The emergency stop: the robot holds until a mode is set again.
    Stop,
}

impl Control {
    /// Control of `keys`' rig over `session`.
    pub fn new(session: &dexmouse_net::Session, keys: &RigKeys) -> Self {
        Self { session: session.clone(), keys: keys.clone() }
    }

    /// Carries out `action` and returns the agent's answer as one line (its JSON), or why it failed.
    pub fn act(&self, action: &Action) -> Result<String, AskError> {
        use dexmouse_net::keys::agents::{RECORDER, ROBOT};
        use dexmouse_net::presence::ask_agent;
        let (s, k) = (&self.session, &self.keys);
        match action {
            Action::Episode(c) => {
                let payload = serde_json::to_vec(c).unwrap_or_default();
                let r: EpisodeReply =
                    ask_agent(s, k, RECORDER, &k.episode_control(), Some(payload), ASK_TIMEOUT, "recorder")?;
                Ok(serde_json::to_string(&r).unwrap_or_default())
            }
            Action::Mode(to) => {
                let payload = Some(to.as_bytes().to_vec());
                let r: ModeReply = ask_agent(s, k, ROBOT, &k.mode_control(), payload, ASK_TIMEOUT, "robot agent")?;
                Ok(serde_json::to_string(&r).unwrap_or_default())
            }
            Action::Stop => {
                let selector = format!("{}?to=hold;why=stop", k.mode_control());
                let r: ModeReply = ask_agent(s, k, ROBOT, &selector, None, ASK_TIMEOUT, "robot agent")?;
                Ok(serde_json::to_string(&r).unwrap_or_default())
            }
        }
    }
}
