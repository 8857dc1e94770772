//! The console in the Foxglove app (`--foxglove ADDR`): the live rig on a WebSocket server of the official
//! `foxglove` crate (subprotocol `foxglove.sdk.v1`, which the current Foxglove app and Lichtblick speak).
//!
//! Every sample of `dexmouse/<rig>/**` goes through the recorder's [`Translator`], so the live channels carry the
//! MCAP files' topics, `ros2msg` schemas and `cdr` bytes, and one layout (`deploy/foxglove/dexmouse.json`) serves
//! live and recorded data. The recorder's status (`recorder/status`, JSON) is a channel live and in the files; on
//! `recorder/clock`, where a file has the recorder's clock estimates, the live channel has the console's own.
//!
//! Episode control and the robot's mode are JSON services ([`services`]): `/dexmouse/<rig>/recorder/episode`
//! takes the recorder's command (`{"action":"start","task":"pick"}`), `/dexmouse/<rig>/robot/set-mode` a mode
//! (`{"to":"teleop"}`), `/dexmouse/<rig>/robot/stop` nothing (`{}`); each answers with the agent's reply.
//!
//! Nothing waits for a client: Zenoh's callback copies each sample into a bounded queue (a full queue drops and
//! counts), one thread translates and logs, and the server queues at most `backlog` messages per client (by
//! default [`MESSAGE_BACKLOG`]), dropping a slow client's oldest. A stream nobody subscribes to is not even translated.

use std::collections::{BTreeMap, HashMap};
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError, SyncSender, TrySendError, sync_channel};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use dexmouse_net::clock::{ClockEstimate, GrowingTimeout, probe_all, query_all};
use dexmouse_net::contracts::HandInfo;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys, Shutdown, unix_now_ns};
use dexmouse_recorder::control::Command;
use dexmouse_recorder::translate::{Record, Translator};
use dexmouse_recorder::writer::Sample;
use foxglove::websocket::service::{Request, Service, ServiceSchema};
use foxglove::{Context, PartialMetadata, RawChannel, Schema};
use serde::Deserialize;

use crate::live::{Action, Control, PROBE_EVERY};

/// Samples waiting for the bridge's thread: seconds of a 1 kHz rig. Beyond it, samples are dropped and counted.
pub const QUEUE: usize = 16_384;

/// Messages the server holds for one client, by default, before it drops that client's oldest (about two seconds
/// of the 1 kHz demo's streams, some 4,200 messages a second).
pub const MESSAGE_BACKLOG: usize = 8_192;

/// The Foxglove front end's errors.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// The server could not start (the address is taken, say).
    #[error("the Foxglove server cannot listen on {addr}: {source}")]
    Start {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: foxglove::FoxgloveError,
    },
    /// Its runtime or threads could not start.
    #[error("starting the Foxglove server: {0}")]
    Io(std::io::Error),
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] NetError),
}

/// What the Foxglove front end counts.
#[derive(Debug, Default)]
pub struct BridgeCounters {
    /// Samples dropped because the bridge's queue was full.
    pub dropped: AtomicU64,
    /// Messages logged to channels someone subscribes to.
    pub forwarded: AtomicU64,
    /// Samples not translated because nobody subscribes to their channels.
    pub unwatched: AtomicU64,
    /// Channels that could not be made (logged once).
    pub channel_errors: AtomicU64,
}

/// What the bridge's thread is handed.
#[derive(Debug)]
pub enum Input {
    /// A sample of the rig, as the recorder receives it.
    Sample(Sample),
    /// The console's clock estimates of the agents.
    Clocks(BTreeMap<String, ClockEstimate>),
    /// The hand's joint names (the robot's `hand/info`).
    HandNames(Vec<String>),
}

/// From samples to Foxglove channels: the recorder's translation, one channel per topic, made on first use.
pub struct Bridge {
    context: Arc<Context>,
    translator: Translator,
    channels: HashMap<String, Arc<RawChannel>>,
    /// The channels each key's samples went to, so a sample nobody watches is skipped before it is translated.
    routes: HashMap<String, Vec<Arc<RawChannel>>>,
    counters: Arc<BridgeCounters>,
}

impl Bridge {
    /// A bridge for `keys`' rig, whose channels live in `context`.
    pub fn new(context: Arc<Context>, keys: RigKeys, counters: Arc<BridgeCounters>) -> Self {
        Self { context, translator: Translator::new(keys), channels: HashMap::new(), routes: HashMap::new(), counters }
    }

    /// Applies one input.
    pub fn on(&mut self, input: Input) {
        match input {
            Input::Sample(s) => self.on_sample(&s),
            Input::Clocks(estimates) => {
                let now_ns = unix_now_ns();
                for (agent, e) in &estimates {
                    let rec = self.translator.clock_estimate(agent, e);
                    self.log(&rec, now_ns);
                }
            }
            Input::HandNames(names) => self.translator.set_hand_names(names),
        }
    }

    /// True once the hand's joint names are known.
    pub fn has_hand_names(&self) -> bool {
        self.translator.has_hand_names()
    }

    /// Translates `s` and logs its records (skipped when nobody subscribes to any of its channels).
    pub fn on_sample(&mut self, s: &Sample) {
        if let Some(route) = self.routes.get(&s.key)
            && !route.iter().any(|c| c.has_sinks())
        {
            self.counters.unwatched.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let mut route = Vec::new();
        for rec in self.translator.translate(s) {
            if let Some(channel) = self.log(&rec, s.received_ns) {
                route.push(channel);
            }
        }
        self.routes.insert(s.key.clone(), route);
    }

    /// Logs `rec` on its channel (made if new) with log time `log_time_ns`; returns the channel.
    fn log(&mut self, rec: &Record, log_time_ns: u64) -> Option<Arc<RawChannel>> {
        let channel = match self.channels.get(&rec.topic) {
            Some(c) => c.clone(),
            None => {
                let schema = rec.schema.map(|s| Schema::new(s.name, s.encoding, s.text.as_bytes()));
                let made = self
                    .context
                    .channel_builder(rec.topic.clone())
                    .message_encoding(rec.message_encoding.clone())
                    .schema(schema)
                    .build_raw();
                match made {
                    Ok(c) => {
                        self.channels.insert(rec.topic.clone(), c.clone());
                        c
                    }
                    Err(e) => {
                        if self.counters.channel_errors.fetch_add(1, Ordering::Relaxed) == 0 {
                            tracing::warn!("no Foxglove channel for {}: {e} (counted; logged once)", rec.topic);
                        }
                        return None;
                    }
                }
            }
        };
        if channel.has_sinks() {
            channel.log_with_meta(&rec.data, PartialMetadata::with_log_time(log_time_ns));
            self.counters.forwarded.fetch_add(1, Ordering::Relaxed);
        }
        Some(channel)
    }

    /// The topics of the channels made so far.
    pub fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = self.channels.keys().cloned().collect();
        t.sort();
        t
    }
}

/// The services, under `/dexmouse/<rig>/`, each with the JSON schema of its request (for the Service Call panel).
pub const SERVICES: [(&str, &str); 3] =
    [("recorder/episode", EPISODE_REQUEST), ("robot/set-mode", MODE_REQUEST), ("robot/stop", STOP_REQUEST)];

const EPISODE_REQUEST: &str = r#"{"type":"object","required":["action"],"properties":{"action":{"enum":["start","stop","discard","mark","rerecord","toggle"]},"task":{"type":"string"},"outcome":{"enum":["success","failure"]}}}"#;
const MODE_REQUEST: &str =
    r#"{"type":"object","required":["to"],"properties":{"to":{"enum":["attached","teleop","hold"]}}}"#;
const STOP_REQUEST: &str = r#"{"type":"object","properties":{}}"#;

#[derive(Deserialize)]
struct ModeRequest {
    to: String,
}

/// What a service call asks for, from its JSON request; `Err` says why it is not a request.
pub fn service_action(service: &str, rig: &str, payload: &[u8]) -> Result<Action, String> {
    let name = service.strip_prefix(&format!("/dexmouse/{rig}/")).unwrap_or(service);
    match name {
        "recorder/episode" => {
            let command: Command = serde_json::from_slice(payload).map_err(|e| {
                format!("not an episode command ({e}); e.g. {{\"action\":\"start\",\"task\":\"pick\"}}")
            })?;
            if command == Command::Quit {
                return Err("the console does not quit the recorder".to_owned());
            }
            Ok(Action::Episode(command))
        }
        "robot/set-mode" => {
            let m: ModeRequest =
                serde_json::from_slice(payload).map_err(|e| format!("not a mode ({e}); e.g. {{\"to\":\"teleop\"}}"))?;
            if !["attached", "teleop", "hold"].contains(&m.to.as_str()) {
                return Err(format!("mode {:?}: expected attached, teleop or hold", m.to));
            }
            Ok(Action::Mode(m.to))
        }
        "robot/stop" => Ok(Action::Stop),
        other => Err(format!("no service {other}")),
    }
}

/// The services: episode control, the mode switch and the emergency stop, each through the agent's own queryable.
pub fn services(rig: &str, control: &Control) -> Vec<Service> {
    SERVICES
        .into_iter()
        .map(|(name, request)| {
            let full = format!("/dexmouse/{rig}/{name}");
            let schema = ServiceSchema::new(format!("dexmouse/{name}")).with_request(
                "json",
                Schema::new(format!("dexmouse/{name}/request"), "jsonschema", request.as_bytes()),
            );
            let (control, rig) = (control.clone(), rig.to_owned());
            // Blocking: the handler asks an agent over Zenoh (up to its timeout), off the server's thread.
            Service::builder(full, schema).blocking_handler_fn(move |req: Request| {
                let action = service_action(req.service_name(), &rig, req.payload())?;
                control.act(&action).map(String::into_bytes).map_err(|e| e.to_string())
            })
        })
        .collect()
}

/// The running Foxglove front end: its subscription, the bridge's and the prober's threads, and the server.
pub struct FoxgloveServer {
    addr: SocketAddr,
    counters: Arc<BridgeCounters>,
    _subscriber: dexmouse_net::zenoh::pubsub::Subscriber<()>,
    threads: Vec<JoinHandle<()>>,
    stop: Shutdown,
}

impl FoxgloveServer {
    /// Serves `keys`' rig on `addr` until `shutdown` (or until dropped), holding at most `backlog` messages for
    /// each client; acts through `control`.
    pub fn start(
        session: &dexmouse_net::Session,
        keys: &RigKeys,
        addr: SocketAddr,
        backlog: usize,
        control: &Control,
        shutdown: &Shutdown,
    ) -> Result<Self, FoxgloveError> {
        let rig = keys.rig().to_owned();
        let context = Context::new();
        // The server's own runtime: one thread, for the server only (the handlers' blocking calls use its pool).
        let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(FoxgloveError::Io)?;
        let server = context
            .websocket_server()
            .name(format!("dexmouse console (rig {rig})"))
            .bind(addr.ip().to_string(), addr.port())
            .server_info(HashMap::from([("rig".to_owned(), rig.clone())]))
            .message_backlog_size(backlog.max(1))
            .supported_encodings(["json"])
            .services(services(&rig, control));
        let handle = runtime.block_on(server.start()).map_err(|source| FoxgloveError::Start { addr, source })?;
        let bound = SocketAddr::new(addr.ip(), handle.port());
        let stop = shutdown.clone();
        let server_thread = {
            let stop = stop.clone();
            std::thread::Builder::new()
                .name("console-foxglove".into())
                .spawn(move || {
                    runtime.block_on(async move {
                        while !stop.is_triggered() {
                            tokio::time::sleep(Duration::from_millis(50)).await;
                        }
                        // Connections are closed, not waited for: a stalled client must not hold up the exit.
                        handle.stop().detach_all();
                    });
                    runtime.shutdown_background();
                })
                .map_err(FoxgloveError::Io)?
        };

        let counters = Arc::new(BridgeCounters::default());
        let (tx, rx) = sync_channel::<Input>(QUEUE);
        let subscriber = {
            let (tx, counters) = (tx.clone(), counters.clone());
            session
                .declare_subscriber(keys.all())
                .callback(move |sample| {
                    let s = Sample::arrived(&sample);
                    let _ = hand_over(&tx, &counters, Input::Sample(s));
                })
                .wait()
                .map_err(|source| NetError::Zenoh { context: "subscribing to the rig".into(), source })?
        };
        let bridge = {
            let (bridge, stop) = (Bridge::new(context, keys.clone(), counters.clone()), stop.clone());
            std::thread::Builder::new()
                .name("console-bridge".into())
                .spawn(move || bridge_loop(bridge, &rx, &stop))
                .map_err(FoxgloveError::Io)?
        };
        let prober = {
            let (session, keys, stop, counters) = (session.clone(), keys.clone(), stop.clone(), counters.clone());
            std::thread::Builder::new()
                .name("console-fox-probe".into())
                .spawn(move || probe_loop(&session, &keys, &tx, &counters, &stop))
                .map_err(FoxgloveError::Io)?
        };
        tracing::info!(
            "Foxglove server on ws://{bound} (open it in the Foxglove app: Open connection, Foxglove WebSocket; layout: deploy/foxglove/dexmouse.json)"
        );
        Ok(Self { addr: bound, counters, _subscriber: subscriber, threads: vec![server_thread, bridge, prober], stop })
    }

    /// The address it serves on (with the port the system chose for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// What it counted.
    pub fn counters(&self) -> &BridgeCounters {
        &self.counters
    }
}

impl Drop for FoxgloveServer {
    fn drop(&mut self) {
        self.stop.trigger();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Hands `input` to the bridge's thread; false if its queue was full (dropped and counted).
fn hand_over(tx: &SyncSender<Input>, counters: &BridgeCounters, input: Input) -> bool {
    match tx.try_send(input) {
        Ok(()) => true,
        Err(TrySendError::Full(_)) => {
            if counters.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                tracing::warn!(
                    "the Foxglove bridge's queue is full: dropping samples (counted); the rig is not slowed"
                );
            }
            false
        }
        Err(TrySendError::Disconnected(_)) => false,
    }
}

fn bridge_loop(mut bridge: Bridge, rx: &Receiver<Input>, stop: &Shutdown) {
    while !stop.is_triggered() {
        match rx.recv_timeout(Duration::from_millis(100)) {
            Ok(input) => bridge.on(input),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }
}

/// Every [`PROBE_EVERY`]: the agents' clocks (for `recorder/clock`); and the hand's joint names every
/// [`dexmouse_recorder::HAND_INFO_RETRY`] until the robot answers, each question waiting longer than the one before,
/// as the recorder asks, so the hand's JointStates are named as in the files from the robot's first answer on.
fn probe_loop(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    tx: &SyncSender<Input>,
    counters: &BridgeCounters,
    stop: &Shutdown,
) {
    let (mut have_names, mut next_clocks) = (false, Instant::now());
    let mut hand_timeout =
        GrowingTimeout::new(dexmouse_recorder::HAND_INFO_TIMEOUT, dexmouse_recorder::HAND_INFO_TIMEOUT_MAX);
    loop {
        if !have_names {
            let info = query_all(session, &keys.hand_info(), hand_timeout.next_timeout()).unwrap_or_default();
            if let Some(info) = info.first().and_then(|(_, b)| serde_json::from_slice::<HandInfo>(b).ok()) {
                // Asked again if the bridge's queue was full: the names must not be lost with a sample.
                have_names = hand_over(tx, counters, Input::HandNames(info.joint_names));
            }
        }
        if Instant::now() >= next_clocks {
            next_clocks = Instant::now() + PROBE_EVERY;
            if let Ok(estimates) = probe_all(session, keys, 3, Duration::from_millis(200))
                && !estimates.is_empty()
            {
                let _ = hand_over(tx, counters, Input::Clocks(estimates));
            }
        }
        let retry = Instant::now() + dexmouse_recorder::HAND_INFO_RETRY;
        if stop.sleep_until(if have_names { next_clocks } else { next_clocks.min(retry) }) {
            break;
        }
    }
}

#[cfg(test)]
#[path = "foxglove_server_tests.rs"]
mod tests;
