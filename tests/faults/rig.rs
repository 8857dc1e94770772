//! The fault tests' rig: the processes, this test's observer session, the network between them, and the figures
//! read from them over a window.

use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dexmouse_net::contracts::RECORDING_NOTE;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{RigKeys, ZenohArgs};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample, HandCommand, Health};

use crate::common::netns::{Counts, Direction, FaultNet, Unavailable, count_label};
use crate::common::{Proc, TempDir, Watch, dexmouse, free_port, now_ns, s, wait_for};
use crate::figures::{Recording, Stream, Window, counter, counter_at, ms};

/// The longest any awaited event may take on a busy machine before the test fails.
pub const WAIT: Duration = Duration::from_secs(20);
/// The agents' timeouts, passed explicitly: the edge releases the glove's force when no feedback arrived for this
/// long, the robot holds the hand when no glove frame arrived for this long.
pub const FEEDBACK_TIMEOUT_MS: u64 = 100;
pub const STALE_MS: u64 = 100;

/// How the robot reaches the edge.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// `tcp/IP:P,udp/IP:P`: the real-time streams on the datagram link, control on the stream.
    Datagram,
    /// `tcp/IP:P` alone, to compare.
    Tcp,
    /// A paired rig (`dexmouse pair`, every agent with its bundle): `tls/IP:P,quic/IP:P?rel=0`, TLS 1.3 with mutual
    /// authentication and the roles' access policy on both, the real-time streams on QUIC's datagrams.
    Secured,
}

impl Link {
    pub fn endpoints(self, ip: Ipv4Addr, port: u16) -> Vec<String> {
        match self {
            Link::Datagram => vec![format!("tcp/{ip}:{port}"), format!("udp/{ip}:{port}")],
            Link::Tcp => vec![format!("tcp/{ip}:{port}")],
            Link::Secured => vec![format!("tls/{ip}:{port}"), format!("quic/{ip}:{port}?rel=0")],
        }
    }

    /// The stream endpoint alone (the observer dials it; everything else comes by gossip).
    pub fn stream(self, ip: Ipv4Addr, port: u16) -> String {
        self.endpoints(ip, port).swap_remove(0)
    }

    /// Whether the real-time streams travel as datagrams.
    pub fn datagram(self) -> bool {
        self != Link::Tcp
    }

    pub fn name(self) -> &'static str {
        match self {
            Link::Datagram => "tcp+udp",
            Link::Tcp => "tcp only",
            Link::Secured => "tls+quic, paired",
        }
    }
}

/// A paired rig named `rig` in `dir/authority`, with a bundle for each agent's role and the observer's (the
/// console's) in `dir/bundles/<role>`; returns that folder.
pub fn pair(dir: &Path, rig: &str, ip: Ipv4Addr) -> PathBuf {
    let (authority, bundles) = (dir.join("authority"), dir.join("bundles"));
    let run = |args: &[&str]| {
        let out = dexmouse().arg("pair").args(args).output().unwrap();
        assert!(out.status.success(), "pair {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    run(&["init", "--rig", rig, "--dir", authority.to_str().unwrap()]);
    for role in ["edge", "robot", "recorder", "console"] {
        let out = bundles.join(role);
        let host = ip.to_string();
        run(&[
            "add",
            "--dir",
            authority.to_str().unwrap(),
            "--role",
            role,
            "--host",
            &host,
            "-o",
            out.to_str().unwrap(),
        ]);
    }
    bundles
}

/// How an agent of role `role` names its rig: by its bundle on a paired rig, by name otherwise.
fn identity(bundles: Option<&Path>, rig: &str, role: &str) -> Vec<String> {
    match bundles {
        Some(b) => vec!["--rig-dir".to_owned(), b.join(role).display().to_string()],
        None => vec!["--rig".to_owned(), rig.to_owned()],
    }
}

/// Held by each test for its whole run: one rig at a time.
pub fn alone() -> MutexGuard<'static, ()> {
    static RIG: Mutex<()> = Mutex::new(());
    RIG.lock().unwrap_or_else(|p| p.into_inner())
}

/// Starts `cmd` as the agent `name`, its stderr (without colours: the tests read its timestamps) in `dir/name.log`.
pub fn spawn(name: &str, dir: &Path, mut cmd: Command) -> Proc {
    let log = dir.join(format!("{name}.log"));
    let file = std::fs::File::create(&log).unwrap();
    let child = cmd
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(file)
        .spawn()
        .unwrap_or_else(|e| panic!("starting the {name}: {e}"));
    Proc { name: name.to_owned(), child, log }
}

/// `dexmouse ARGS` in the root namespace.
pub fn root_cmd<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Command {
    let mut c = dexmouse();
    c.args(args);
    c
}

/// `dexmouse` in the robot's namespace of `net`, with the environment [`dexmouse`] gives it.
pub fn robot_ns_cmd(net: &FaultNet) -> Command {
    let base = dexmouse();
    let mut cmd = net.command(base.get_program());
    for (k, v) in base.get_envs() {
        if let Some(v) = v {
            cmd.env(k, v);
        }
    }
    cmd
}

/// What a rig left when it stopped.
pub struct Finished {
    pub edge: AgentStats,
    pub glove: AgentStats,
    pub recording: Recording,
    /// The dataset's index.
    pub index: String,
}

/// The rig: processes first (dropped, i.e. killed, before the network goes), then the observer, the network.
pub struct Rig {
    pub robot: Option<Proc>,
    pub old_robots: Vec<Proc>,
    pub edge: Proc,
    pub glove: Proc,
    pub recorder: Proc,
    /// Glove frames as the edge publishes them (root namespace: never behind the faults).
    pub gloves: Watch<GloveSample>,
    /// Hand commands as this test's session receives them from the robot (across the network).
    pub commands: Watch<HandCommand>,
    /// The robot's force feedback as this test's session receives it (across the network, as the edge does).
    pub feedback: Watch<FeedbackCommand>,
    pub edge_health: Watch<Health>,
    pub robot_health: Watch<Health>,
    pub recorder_health: Watch<Health>,
    pub _session: dexmouse_net::Session,
    pub net: FaultNet,
    pub dir: TempDir,
    pub link: Link,
    pub rig: String,
    pub keys: RigKeys,
    pub edge_port: u16,
    /// The recorder's and this test's listening ports (the robot dials both: [`Rig::start_robot`]).
    pub recorder_port: u16,
    pub test_port: u16,
    pub robot_stats: PathBuf,
    /// The paired rig's bundles, one folder per role ([`Link::Secured`]).
    pub bundles: Option<PathBuf>,
}

impl Rig {
    /// The glove, the edge, the recorder and the observer, without the robot; `None` where namespaces cannot be
    /// made (said on one line).
    pub fn start(name: &str, link: Link) -> Option<Self> {
        let net = match FaultNet::create(name) {
            Ok(net) => net,
            Err(Unavailable::Skip(why)) => {
                println!("faults::{name}: skipped: {why}");
                return None;
            }
            Err(Unavailable::Broken(why)) => panic!("{why}"),
        };
        let dir = TempDir::new(&format!("faults-{name}"));
        let rig = format!("faults-{}", name.replace('_', "-"));
        let ip = net.root_ip;
        let (edge_port, recorder_port, test_port) = (free_port(), free_port(), free_port());
        for (who, port) in [("edge", edge_port), ("recorder", recorder_port), ("test", test_port)] {
            net.count_port(who, port);
        }
        let file = |f: &str| dir.path().join(f).display().to_string();
        let bundles = (link == Link::Secured).then(|| pair(dir.path(), &rig, ip));
        let id = |role: &str| identity(bundles.as_deref(), &rig, role);
        let glove_link = file("glove");
        let glove = root_cmd(&["sim-glove", "--link", &glove_link, "--realtime", "--stats", &file("sim-glove.json")]);
        let glove = spawn("sim-glove", dir.path(), glove);
        wait_for(WAIT, "the glove's link", || std::fs::read_link(&glove_link).ok());
        let (edge_eps, recorder_eps) = (link.endpoints(ip, edge_port).join(","), link.endpoints(ip, recorder_port));
        let timeout = FEEDBACK_TIMEOUT_MS.to_string();
        let edge = root_cmd(
            &[
                &["edge".to_owned()][..],
                &id("edge"),
                &s(&[
                    "--port",
                    &glove_link,
                    "--realtime",
                    "--feedback-timeout-ms",
                    &timeout,
                    "--stats",
                    &file("edge.json"),
                    "--listen",
                    &edge_eps,
                    "--no-multicast-scouting",
                ]),
            ]
            .concat(),
        );
        let edge = spawn("edge", dir.path(), edge);
        let recorder = root_cmd(
            &[
                &["record".to_owned()][..],
                &id("recorder"),
                &s(&[
                    "--out",
                    &file("data"),
                    "--task",
                    "faults",
                    "--realtime",
                    "--stats",
                    &file("recorder.json"),
                    "--listen",
                    &recorder_eps.join(","),
                    "--connect",
                    &edge_eps,
                    "--no-multicast-scouting",
                ]),
            ]
            .concat(),
        );
        let recorder = spawn("recorder", dir.path(), recorder);
        // This test's threads (its session's, Zenoh's runtime, the relay's) at the agents' priority: a subscriber
        // that falls behind makes the edge's glove publisher wait (`wait_before_drop`, net/src/session.rs), so an
        // observer starved by a busy machine would stall the loop it measures.
        dexmouse_rt::sched::raise_process_priority("the fault tests' observer");
        let session = ZenohArgs {
            listen: link.endpoints(ip, test_port),
            connect: vec![link.stream(ip, edge_port), link.stream(ip, recorder_port)],
            no_multicast_scouting: true,
            rig_dir: bundles.as_ref().map(|b| b.join("console")),
            ..Default::default()
        }
        .open()
        .unwrap();
        let keys = RigKeys::new(&rig).unwrap();
        let r = Rig {
            robot: None,
            old_robots: Vec::new(),
            edge,
            glove,
            recorder,
            gloves: Watch::new(&session, &keys.glove_state()),
            commands: Watch::new(&session, &keys.hand_command()),
            feedback: Watch::new(&session, &keys.glove_feedback()),
            edge_health: Watch::new(&session, &keys.health("edge")),
            robot_health: Watch::new(&session, &keys.health("robot")),
            recorder_health: Watch::new(&session, &keys.health("recorder")),
            _session: session,
            net,
            dir,
            link,
            rig,
            keys,
            edge_port,
            recorder_port,
            test_port,
            robot_stats: PathBuf::new(),
            bundles,
        };
        r.gloves.wait_until(WAIT, "glove state from the edge", |g| g.len() > 10);
        r.recorder_health.wait_until(WAIT, "the recorder's health", |h| !h.is_empty());
        Some(r)
    }

    pub fn edge_endpoints(&self) -> Vec<String> {
        self.link.endpoints(self.net.root_ip, self.edge_port)
    }

    /// Starts a robot agent in the robot's namespace, dialling `edge` (the edge's endpoints, or a relay's), the
    /// recorder's and this test's: every link across the network is one the robot is given, so Zenoh dials it again
    /// when it closes (a link that gossip made is made once: when one closes at its lease while the rest of the mesh
    /// stays up, nothing dials it again; `recovery::a_link_lost_alone_past_its_lease_is_dialled_again`). Zenoh does
    /// not dial by gossip a locator it is given, so each link keeps one dialling side.
    pub fn start_robot(&mut self, edge: &[String]) {
        self.start_robot_with_env(edge, &[])
    }

    /// [`Rig::start_robot`] with more environment variables for the robot (`ZENOH_RUNTIME`, say).
    pub fn start_robot_with_env(&mut self, edge: &[String], env: &[(&str, &str)]) {
        let ip = self.net.root_ip;
        let connect: Vec<String> =
            [edge.to_vec(), self.link.endpoints(ip, self.recorder_port), self.link.endpoints(ip, self.test_port)]
                .concat();
        let name = format!("robot-{}", self.old_robots.len() + 1 + usize::from(self.robot.is_some()));
        self.robot_stats = self.dir.path().join(format!("{name}.json"));
        let mut cmd = robot_ns_cmd(&self.net);
        let stale = STALE_MS.to_string();
        // Listening on its own loopback only: nothing across the network dials the robot (see the module's text).
        let listen = self.link.stream(Ipv4Addr::LOCALHOST, free_port());
        cmd.arg("robot")
            .args(identity(self.bundles.as_deref(), &self.rig, "robot"))
            .args(["--hand", "blue-robin", "--realtime", "--stale-ms", stale.as_str()])
            .arg("--stats")
            .arg(&self.robot_stats)
            .args(["--connect", connect.join(",").as_str(), "--listen", listen.as_str(), "--no-multicast-scouting"])
            .envs(env.iter().copied());
        if let Some(old) = self.robot.replace(spawn(&name, self.dir.path(), cmd)) {
            self.old_robots.push(old);
        }
    }

    /// Waits until the loop runs across the network: the edge writes 50 more feedback messages to the glove, and
    /// this test's session receives 50 more hand commands from the robot.
    pub fn wait_loop(&self, when: &str) {
        self.wait_loop_within(when, WAIT)
    }

    /// [`Rig::wait_loop`] with a deadline of its own: after a fault on TCP alone, a link whose retransmission timer
    /// backed off, or one Zenoh closes at its lease and dials again, may take longer than [`WAIT`] to carry the
    /// streams again. It is a wait for an event, so a longer deadline costs nothing when the loop comes back sooner.
    pub fn wait_loop_within(&self, when: &str, wait: Duration) {
        let written = self.edge_health.counter("feedback_written").unwrap_or(0);
        let n = self.commands.len();
        let started = Instant::now();
        let deadline = started + wait;
        let (mut fed, mut commanded) = (false, false);
        while !(fed && commanded) && Instant::now() < deadline {
            fed = fed || self.edge_health.counter("feedback_written").unwrap_or(0) >= written + 50;
            commanded = commanded || self.commands.len() >= n + 50;
            std::thread::sleep(Duration::from_millis(10));
        }
        if fed && commanded && started.elapsed() > WAIT {
            println!("  {when}: the loop ran again after {:.1} s", started.elapsed().as_secs_f64());
        }
        if !(fed && commanded) {
            // Each process's links coming and going (all of them), then its last lines.
            let tail = |p: &Proc| {
                let log = p.log_text();
                let links: Vec<&str> =
                    log.lines().filter(|l| l.contains(" link up ") || l.contains(" link down ")).collect();
                let lines: Vec<&str> = log.lines().collect();
                format!(
                    "{} links:\n{}\n{} log (last lines):\n{}",
                    p.name,
                    links.join("\n"),
                    p.name,
                    lines[lines.len().saturating_sub(15)..].join("\n")
                )
            };
            let robot = self.robot.as_ref().map(tail).unwrap_or_default();
            panic!(
                "{when}: within {wait:?} the edge {} 50 more feedback messages and this test {} 50 more hand \
                 commands\n{robot}\n{}\n{}",
                if fed { "wrote" } else { "did not write" },
                if commanded { "received" } else { "did not receive" },
                tail(&self.edge),
                tail(&self.recorder)
            );
        }
    }

    /// Waits until the recorder records the robot's streams (in reports taken after `after_ns`): more than 300
    /// messages a second between two of its reports, against about 200 (the edge's glove state and its
    /// JointState) without them and 600 with (hand state at 200 Hz, hand commands and feedback at 100 Hz).
    pub fn wait_recorder_takes_robot(&self, after_ns: u64) {
        // Three times [`WAIT`]: after a fault, QUIC's connections to the recorder recover on their own schedule
        // (later than the edge's in some runs); a wait for an event costs nothing more when it comes sooner.
        self.recorder_health.wait_until(3 * WAIT, "the recorder to record the robot's streams (300 messages/s)", |s| {
            s.windows(2).any(|w| {
                let (a, b) = (&w[0].1, &w[1].1);
                let dt_s = b.header.stamp_ns.saturating_sub(a.header.stamp_ns) as f64 / 1e9;
                let recorded = counter(b, "recorded").unwrap_or(0).saturating_sub(counter(a, "recorded").unwrap_or(0));
                a.header.stamp_ns >= after_ns && dt_s > 0.0 && recorded as f64 / dt_s > 300.0
            })
        });
    }

    /// Interrupts the robot and reads its stats and its log.
    pub fn stop_robot(&mut self) -> (AgentStats, String) {
        let mut robot = self.robot.take().expect("a robot runs");
        robot.stop();
        let stats = AgentStats::read(&self.robot_stats).unwrap();
        let log = robot.log_text();
        self.old_robots.push(robot);
        (stats, log)
    }

    /// Stops the glove, then the edge, then (once it reported after them) the recorder, and reads what they left.
    pub fn finish(&mut self) -> Finished {
        self.glove.stop();
        self.edge.stop();
        let stopped_ns = now_ns();
        self.recorder_health.wait_until(WAIT, "a recorder report after the edge stopped", |h| {
            h.iter().any(|(_, r)| r.header.stamp_ns > stopped_ns)
        });
        self.recorder.stop();
        let edge = AgentStats::read(&self.dir.path().join("edge.json")).unwrap();
        let glove = AgentStats::read(&self.dir.path().join("sim-glove.json")).unwrap();
        let recorder = AgentStats::read(&self.dir.path().join("recorder.json")).unwrap();
        let file = PathBuf::from(recorder.note(RECORDING_NOTE).unwrap());
        let index = std::fs::read_to_string(self.dir.path().join("data/index.jsonl")).unwrap_or_default();
        Finished { edge, glove, recording: Recording::read(&file), index }
    }

    pub fn topic(&self, key: &str) -> String {
        format!("/{key}")
    }
}

/// The first and last reports of `watch` taken within `[from_ns, to_ns]`, once one taken after `to_ns` arrived
/// (reports are reliable and in order, so none of the window is still on its way).
pub fn window(watch: &Watch<Health>, from_ns: u64, to_ns: u64, who: &str) -> Window {
    watch.wait_until(WAIT, &format!("a {who} health report after the window"), |s| {
        s.iter().any(|(_, h)| h.header.stamp_ns > to_ns)
    });
    let seen = watch.seen();
    let inside: Vec<&Health> =
        seen.iter().map(|(_, h)| h).filter(|h| (from_ns..=to_ns).contains(&h.header.stamp_ns)).collect();
    assert!(inside.len() >= 2, "{who}: {} health reports within the window", inside.len());
    Window::new(inside[0].clone(), inside[inside.len() - 1].clone())
}

/// The glove-to-hand latencies (ms) of the hand commands this test received that the robot wrote within
/// `[from_ns, to_ns]`, and (received, expected by their sequence numbers).
pub fn glove_to_hand_ms(commands: &Watch<HandCommand>, from_ns: u64, to_ns: u64) -> (Vec<f64>, u64, u64) {
    let seen = commands.seen();
    let inside: Vec<&HandCommand> =
        seen.iter().map(|(_, c)| c).filter(|c| (from_ns..=to_ns).contains(&c.header.stamp_ns)).collect();
    let latencies = inside.iter().map(|c| ms(c.header.stamp_ns.saturating_sub(c.glove_stamp_ns))).collect();
    let span = match (inside.iter().map(|c| c.header.seq).min(), inside.iter().map(|c| c.header.seq).max()) {
        (Some(a), Some(b)) => b - a + 1,
        _ => 0,
    };
    (latencies, inside.len() as u64, span)
}

/// The pauses of the glove's own stream, before any network: the glove frames the edge published within
/// `[from_ns, to_ns]` (its receive stamps), how many gaps between them reached `at_least_ms`, and the longest gap.
pub fn source_pauses(gloves: &Watch<GloveSample>, from_ns: u64, to_ns: u64, at_least_ms: f64) -> (u64, f64) {
    let seen = gloves.seen();
    let stamps: Vec<u64> =
        seen.iter().map(|(_, g)| g.header.stamp_ns).filter(|t| (from_ns..=to_ns).contains(t)).collect();
    let gaps: Vec<f64> = stamps.windows(2).map(|w| ms(w[1].saturating_sub(w[0]))).collect();
    (gaps.iter().filter(|&&g| g >= at_least_ms).count() as u64, gaps.iter().copied().fold(0.0, f64::max))
}

/// The simulated glove's own figures: frames sent, deadlines missed, whether its loop ran under SCHED_FIFO.
pub fn glove_line(glove: &AgentStats) -> String {
    let c = |n: &str| glove.counter(n).unwrap_or(0);
    format!(
        "the glove sent {} frames, missed {} deadlines (SCHED_FIFO {})",
        c("state_frames"),
        c("loop_overruns"),
        if c("sched_fifo") == 1 { "yes" } else { "no" }
    )
}

/// `counts` as "tcp N, udp M" per listener and direction.
pub fn traffic(counts: &Counts, names: &[&str]) -> String {
    let mut parts = Vec::new();
    for (direction, way) in [(Direction::ToRobot, "to the robot"), (Direction::FromRobot, "from the robot")] {
        let per: Vec<String> = names
            .iter()
            .map(|n| {
                let (t, u) =
                    (counts.get(&count_label(direction, "tcp", n)), counts.get(&count_label(direction, "udp", n)));
                format!("{n} tcp {t} udp {u}")
            })
            .collect();
        parts.push(format!("{way}: {}", per.join(", ")));
    }
    parts.join("; ")
}

/// The share of UDP in the packets between the robot and the listener `name`, each way.
pub fn udp_share(counts: &Counts, name: &str) -> (f64, f64) {
    let share = |d| {
        let (t, u) = (counts.get(&count_label(d, "tcp", name)), counts.get(&count_label(d, "udp", name)));
        if t + u == 0 { 0.0 } else { u as f64 / (t + u) as f64 }
    };
    (share(Direction::ToRobot), share(Direction::FromRobot))
}
/// One line per stream of the loop for the window `(from_ns, to_ns)`.
pub fn loop_streams(
    rig: &Rig,
    robot: &Window,
    edge: &Window,
    recording: &Recording,
    (from_ns, to_ns): (u64, u64),
    (commands_got, commands_sent): (u64, u64),
) -> Vec<Stream> {
    let window_s = ms(to_ns - from_ns) / 1e3;
    let glove = robot.delta("glove_samples");
    let gaps = robot.delta("glove_seq_gaps");
    // The feedback's two ends report at their own times: what the robot published over the edge's window, from its
    // counter interpolated between its reports at the window's ends.
    let received = edge.delta("feedback_received");
    let (from, to) = edge.stamps_ns();
    let sent = {
        let reports = rig.robot_health.seen();
        let at = |t| counter_at(&reports, "feedback_published", t);
        match (at(from), at(to)) {
            (Some(a), Some(b)) => (b - a).round() as u64,
            _ => (robot.delta("feedback_published") as f64 * edge.seconds() / robot.seconds()).round() as u64,
        }
    };
    let mut streams = vec![
        Stream::new("glove/state   edge -> robot", glove, glove + gaps, robot.seconds()),
        Stream::new("glove/feedback robot -> edge", received, sent.max(received), edge.seconds()),
    ];
    for (what, key) in [
        ("hand/state    robot -> recorder", rig.keys.hand_state()),
        ("hand/command  robot -> recorder", rig.keys.hand_command()),
    ] {
        streams.push(recording.stream_in(what, &rig.topic(&key), from_ns, to_ns));
    }
    streams.push(Stream::new("hand/command  robot -> test", commands_got, commands_sent, window_s));
    streams
}

pub fn us(v: u64) -> f64 {
    v as f64 / 1e3
}
