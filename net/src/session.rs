//! The network flags every agent takes, and opening a Zenoh session from them.
//!
//! The configuration starts from the `--zenoh-config` file if one is given, else from Zenoh's defaults with
//! [`TUNING`] applied; the flags are applied on top in this order: `--mode`, `--listen`, `--connect`,
//! `--no-multicast-scouting`. With no file and no flags an agent is a Zenoh peer with multicast scouting on, which is
//! what a single-machine lab wants; `deploy/zenoh/` has configurations for real rigs (they carry the same tuning).

use std::path::PathBuf;

use zenoh::Wait;

use crate::NetError;

/// Zenoh's modes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ZenohMode {
    /// Talks to peers directly (and routes for no one).
    Peer,
    /// Talks only through the router it connects to.
    Client,
    /// Routes for its clients and peers.
    Router,
}

impl ZenohMode {
    /// The mode's name in a Zenoh configuration.
    pub fn name(self) -> &'static str {
        match self {
            ZenohMode::Peer => "peer",
            ZenohMode::Client => "client",
            ZenohMode::Router => "router",
        }
    }
}

/// The common Zenoh flags, flattened into every agent's arguments.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// A Zenoh configuration file (JSON5); the flags below override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode.
    #[arg(long, value_enum, value_name = "MODE")]
    pub mode: Option<ZenohMode>,
    /// Endpoints to connect to, e.g. tcp/192.168.1.10:7447 (repeatable or comma-separated).
    #[arg(long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeatable or comma-separated).
    #[arg(long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub listen: Vec<String>,
    /// Turn off UDP multicast scouting (use explicit endpoints; multicast is unreliable on Wi-Fi).
    #[arg(long)]
    pub no_multicast_scouting: bool,
    /// This machine's bundle from `dexmouse pair add`: speak only TLS with mutual authentication under the rig's
    /// authority, with its access policy; the rig's name comes from it (so --rig may be left out).
    #[arg(long = "rig-dir", value_name = "BUNDLE_DIR")]
    pub rig_dir: Option<PathBuf>,
}

impl ZenohArgs {
    /// The Zenoh configuration these flags describe: the file's, or Zenoh's defaults with [`TUNING`], then the
    /// flags.
    pub fn to_config(&self) -> Result<zenoh::Config, NetError> {
        let mut config = match &self.zenoh_config {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|e| NetError::Config(format!("{}: {e}", path.display())))?
            }
            None => {
                let mut config = zenoh::Config::default();
                for (key, value) in TUNING {
                    config.insert_json5(key, value).map_err(|e| NetError::Config(format!("{key} = {value}: {e}")))?;
                }
                config
            }
        };
        if let Some(dir) = &self.rig_dir {
            let bundle = dexmouse_rig::Bundle::open(dir)?;
            for (key, value) in bundle.zenoh_settings()? {
                config
                    .insert_json5(&key, &value)
                    .map_err(|e| NetError::Config(format!("{key} from the bundle {}: {e}", dir.display())))?;
            }
        }
        let mut set = |key: &str, value: String| {
            config.insert_json5(key, &value).map_err(|e| NetError::Config(format!("{key} = {value}: {e}")))
        };
        if let Some(mode) = self.mode {
            set("mode", format!("{:?}", mode.name()))?;
        }
        if !self.listen.is_empty() {
            set("listen/endpoints", json_list(&self.listen))?;
        } else if self.rig_dir.is_some() && self.zenoh_config.is_none() && self.mode != Some(ZenohMode::Client) {
            // Zenoh's default listener is plain TCP, which a bundle's TLS-only transport refuses: a peer listens on
            // TLS instead, on a port of the system's choosing (as Zenoh's default does), for gossip to reach.
            set("listen/endpoints", json_list(&["tls/[::]:0".to_owned()]))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", json_list(&self.connect))?;
        }
        if self.no_multicast_scouting {
            set("scouting/multicast/enabled", "false".into())?;
        }
        Ok(config)
    }

    /// Opens a session with these flags.
    pub fn open(&self) -> Result<zenoh::Session, NetError> {
        let config = self.to_config()?;
        zenoh::open(config).wait().map_err(NetError::zenoh("opening the session"))
    }

    /// The flags as command-line arguments, to pass the same network setup to a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(path) = &self.zenoh_config {
            args.extend(["--zenoh-config".to_owned(), path.display().to_string()]);
        }
        if let Some(mode) = self.mode {
            args.extend(["--mode".to_owned(), mode.name().to_owned()]);
        }
        for e in &self.connect {
            args.extend(["--connect".to_owned(), e.clone()]);
        }
        for e in &self.listen {
            args.extend(["--listen".to_owned(), e.clone()]);
        }
        if self.no_multicast_scouting {
            args.push("--no-multicast-scouting".to_owned());
        }
        if let Some(dir) = &self.rig_dir {
            args.extend(["--rig-dir".to_owned(), dir.display().to_string()]);
        }
        args
    }

    /// The rig's name: `flag` (`--rig`), or the bundle's (`--rig-dir`); both must agree when both are given.
    pub fn rig_name(&self, flag: Option<&str>) -> Result<String, NetError> {
        let bundle = match &self.rig_dir {
            Some(dir) => Some(dexmouse_rig::Bundle::open(dir)?.file.rig),
            None => None,
        };
        match (flag, bundle) {
            (Some(a), Some(b)) if a != b => {
                Err(NetError::WhichRig(format!("--rig {a:?} but the bundle (--rig-dir) is of rig {b:?}")))
            }
            (Some(a), _) => Ok(a.to_owned()),
            (None, Some(b)) => Ok(b),
            (None, None) => Err(NetError::WhichRig("name the rig: --rig NAME, or --rig-dir BUNDLE_DIR".into())),
        }
    }

    /// The rig's keys, from [`ZenohArgs::rig_name`].
    pub fn rig_keys(&self, flag: Option<&str>) -> Result<crate::RigKeys, NetError> {
        crate::RigKeys::new(&self.rig_name(flag)?)
    }
}

/// What [`ZenohArgs::to_config`] changes from Zenoh's defaults when no configuration file is given (the files in
/// `deploy/zenoh/` carry the same settings; a file given with `--zenoh-config` is used as it is). The real-time and
/// interactive-high queues (control and state streams) hold 8 batches instead of 2, and a message waits up to 20 ms
/// instead of 1 ms for a free batch before it is dropped.
///
/// In Zenoh 1.10 every express sample takes a batch of its own, so at 1 kHz two batches are 2 ms of samples, and a
/// sample that finds no free batch after `wait_before_drop` is dropped and marks the queue congested: until the
/// transmit task frees a batch, every further sample of that priority is dropped at once. The transmit task is one
/// thread per process (`ZRuntime::TX`), so a process descheduled for about 3 ms on a loaded machine lost samples
/// although nothing was congested; with these settings it takes 28 ms. Measured in BENCHMARKS.md ("Sustained 1 kHz"):
/// a 60 s demo at 1 kHz beside two CPU-bound processes lost 2405 glove samples between edge and robot and 5831
/// samples on the way to the recorder with Zenoh's defaults, and 1 and 0 with these. The cost: a put waits (up to
/// 20 ms) while its queue is full, never in steady state; a publisher with several subscribers waits for the slowest.
///
/// And a session may have two links to a peer (`transport/unicast/max_links`; both sides must allow it): given a
/// `tcp/` and a `udp/` endpoint of the same peer (`--listen tcp/IP:P,udp/IP:P` on one side, the same `--connect` on
/// the other), Zenoh sends the best-effort real-time streams ([`crate::Qos::Control`], [`crate::Qos::State`]) over
/// the datagram link and everything else over the stream link.
pub const TUNING: &[(&str, &str)] = &[
    ("transport/unicast/max_links", "2"),
    ("transport/link/tx/queue/size/real_time", "8"),
    ("transport/link/tx/queue/size/interactive_high", "8"),
    ("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "20000"),
];

/// The environment variable Zenoh reads its runtimes' threads from once, when the process first uses them
/// (`zenoh-runtime`; [RON](https://github.com/ron-rs/ron)), and what the project's launchers set it to when it is
/// not set already: the demo for the processes it starts, the systemd units in `deploy/systemd/`.
pub const ZENOH_RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// [`ZENOH_RUNTIME_ENV`]'s value for the agents. The runtimes that open links (`acc` accepts them, `net` dials
/// them) are handed over to the receive runtime, so a link's socket belongs to the I/O driver of the runtime that
/// reads it: a message received wakes one of its two workers, not first the opener's thread, which then woke a
/// receive worker (on a machine whose idle CPUs halt, each such hand-off is a wake-up of tens of µs; BENCHMARKS.md,
/// "Where the hop's time goes: wake-ups" and "Zenoh's runtimes handed over"). And two transmit workers instead of
/// one, so a sample for two peers (the robot's feedback goes to the edge and to the recorder) is written to both
/// links at once, not one after the other in an order Zenoh does not fix ("The 1 kHz tail"). Handing the transmit
/// runtime over too lowered the p50s further but gave 2–3× the p99 in a third of the rounds.
pub const ZENOH_RUNTIME_AGENTS: &str = "(tx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx))";

/// A free TCP port on 127.0.0.1 for a process to listen on, for launchers and tests that pick their agents'
/// endpoints before starting them. It is below the system's ephemeral range (`ip_local_port_range`, 32768 and up by
/// default), so no listener on port 0 (Zenoh's default peers listen so) can be handed it between the pick and the
/// bind: a port picked by binding port 0 could be, and the agent then fails with "address already in use".
/// A process is never handed the same port twice: a launcher picks all its agents' ports before any of them binds,
/// and two picks that met (a stress run's demo gave its own session and the edge the same port) would fail the
/// second agent.
pub fn free_local_port() -> std::io::Result<u16> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static CALLS: AtomicU64 = AtomicU64::new(0);
    static HANDED_OUT: std::sync::Mutex<std::collections::BTreeSet<u16>> =
        std::sync::Mutex::new(std::collections::BTreeSet::new());
    let mut handed_out = HANDED_OUT.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let low = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()
        .and_then(|s| s.split_whitespace().next()?.parse::<u16>().ok())
        .unwrap_or(32768)
        .clamp(12_000, 65_000);
    let (first, span) = (10_000u64, u64::from(low) - 10_000);
    // Spread over the range by process, time and call, so that processes picking at once rarely try the same one.
    let seed = u64::from(std::process::id()).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64)
        ^ CALLS.fetch_add(1, Ordering::Relaxed).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    for k in 0..span {
        let port = (first + (seed.wrapping_add(k.wrapping_mul(7919)) % span)) as u16;
        if !handed_out.contains(&port) && bindable_without_reuse(port) {
            handed_out.insert(port);
            return Ok(port);
        }
    }
    std::net::TcpListener::bind("127.0.0.1:0")?.local_addr().map(|a| a.port())
}

/// Whether a listener that does not set `SO_REUSEADDR` could bind `port` on 127.0.0.1 now. The standard library's
/// `TcpListener` sets it, and so binds a port whose earlier connections still wait in TIME_WAIT, which a listener
/// without it then cannot: a port used moments ago by another test's agent would pass the probe and fail the agent.
fn bindable_without_reuse(port: u16) -> bool {
    use socket2::{Domain, Socket, Type};
    let Ok(socket) = Socket::new(Domain::IPV4, Type::STREAM, None) else { return false };
    let addr = std::net::SocketAddr::from(([127, 0, 0, 1], port));
    socket.set_reuse_address(false).is_ok() && socket.bind(&addr.into()).is_ok() && socket.listen(1).is_ok()
}

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_land_in_the_config() {
        let args = ZenohArgs {
            mode: Some(ZenohMode::Client),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            listen: vec!["tcp/127.0.0.1:0".into()],
            no_multicast_scouting: true,
            ..Default::default()
        };
        let c = args.to_config().unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(c.get_json("connect/endpoints").unwrap(), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(args.to_args().len(), 7);
    }

    #[test]
    fn the_tuning_applies_without_a_file_and_a_file_wins() {
        let c = ZenohArgs::default().to_config().unwrap();
        for (key, value) in TUNING {
            assert_eq!(c.get_json(key).unwrap(), *value, "{key}");
        }
        let path = std::env::temp_dir().join(format!("dexmouse-session-{}.json5", std::process::id()));
        std::fs::write(&path, "{ transport: { link: { tx: { queue: { size: { real_time: 3 } } } } } }").unwrap();
        let from_file = ZenohArgs { zenoh_config: Some(path.clone()), ..Default::default() }.to_config().unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(from_file.get_json("transport/link/tx/queue/size/real_time").unwrap(), "3");
        // Nothing of the tuning is added to a file's settings: its other keys keep Zenoh's defaults.
        assert_eq!(
            from_file.get_json("transport/link/tx/queue/congestion_control/drop/wait_before_drop").unwrap(),
            "1000"
        );
    }

    #[test]
    fn bad_flags_and_files_are_clear_errors() {
        use clap::Parser;
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            zenoh: ZenohArgs,
        }
        let bad_mode = Cli::try_parse_from(["x", "--mode", "server"]).err().unwrap().to_string();
        assert!(bad_mode.contains("server") && bad_mode.contains("peer, client, router"), "{bad_mode}");
        let router = Cli::try_parse_from(["x", "--mode", "router"]).unwrap();
        assert_eq!(router.zenoh.to_config().unwrap().get_json("mode").unwrap(), "\"router\"");
        let bad_endpoint = ZenohArgs { connect: vec!["nonsense".into()], ..Default::default() };
        assert!(bad_endpoint.to_config().is_err());
        let missing = ZenohArgs { zenoh_config: Some("/nonexistent/z.json5".into()), ..Default::default() };
        assert!(missing.to_config().unwrap_err().to_string().contains("/nonexistent/z.json5"));
    }

    #[test]
    fn a_free_local_port_is_below_the_ephemeral_range_bindable_and_never_handed_out_twice() {
        let low: u16 = std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
            .ok()
            .and_then(|s| s.split_whitespace().next()?.parse().ok())
            .unwrap_or(32768);
        let ports: Vec<u16> = (0..20).map(|_| free_local_port().unwrap()).collect();
        for &p in &ports {
            assert!((10_000..low.max(12_000)).contains(&p), "{p}");
            std::net::TcpListener::bind(("127.0.0.1", p)).unwrap();
        }
        // 2,000 random picks of ~22,000 ports would meet about 90 times; handed out once each, they never do.
        let mut unique: Vec<u16> = (0..2000).map(|_| free_local_port().unwrap()).chain(ports).collect();
        let picked = unique.len();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(unique.len(), picked, "never the same port twice in one process");
    }

    #[test]
    fn a_port_whose_connections_wait_in_time_wait_is_not_offered() {
        use std::io::Read;
        // A listener whose accepted connection it closes first: that side's port waits in TIME_WAIT.
        let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = listener.local_addr().unwrap().port();
        let mut client = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        let (server_side, _) = listener.accept().unwrap();
        drop(server_side);
        let _ = client.read(&mut [0u8; 1]); // sees the close
        drop(client);
        drop(listener);
        assert!(std::net::TcpListener::bind(("127.0.0.1", port)).is_ok(), "std's SO_REUSEADDR probe would offer it");
        assert!(!bindable_without_reuse(port), "a listener without SO_REUSEADDR cannot bind it yet");
    }
}
