//! Shared helpers of the end-to-end tests: run the real `dexmouse` binary as separate processes on loopback.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dexmouse_net::ZenohArgs;
use dexmouse_protocol::net::{Health, NetMessage};

pub mod netns;
pub mod relay;

/// The binary under test, logging at `info` (Zenoh's own at `warn`), or as `DEXMOUSE_TEST_RUST_LOG` says (a
/// `RUST_LOG` filter, to look into a test: `info,zenoh=debug`).
pub fn dexmouse() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dexmouse"));
    let log = std::env::var("DEXMOUSE_TEST_RUST_LOG").unwrap_or_else(|_| "info,zenoh=warn".into());
    c.env("RUST_LOG", log).stdin(Stdio::null());
    c
}

/// A fresh folder under the system's temp dir, removed on drop (kept when the test fails).
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
        let p = std::env::temp_dir().join(format!("dexmouse-test-{name}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&p).unwrap();
        Self(p)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        // Kept when the test fails, for a look at its logs, files and stats.
        if std::thread::panicking() {
            eprintln!("kept the failing test's directory {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A running agent; killed on drop. Its stderr goes to a log file.
pub struct Proc {
    pub name: String,
    pub child: Child,
    pub log: PathBuf,
}

impl Proc {
    pub fn spawn(name: &str, dir: &Path, args: &[String]) -> Self {
        let log = dir.join(format!("{name}.log"));
        let file = std::fs::File::create(&log).unwrap();
        let child = dexmouse().args(args).stdout(Stdio::null()).stderr(file).spawn().unwrap();
        Self { name: name.to_owned(), child, log }
    }

    pub fn signal(&self, sig: nix::sys::signal::Signal) {
        nix::sys::signal::kill(nix::unistd::Pid::from_raw(self.child.id() as i32), sig).unwrap();
    }

    pub fn is_running(&mut self) -> bool {
        self.child.try_wait().unwrap().is_none()
    }

    /// Sends SIGINT and waits for a clean exit.
    pub fn stop(&mut self) {
        self.signal(nix::sys::signal::Signal::SIGINT);
        let status = wait_exit(&mut self.child, Duration::from_secs(30));
        assert!(status.success(), "{} exited with {status}; log:\n{}", self.name, self.log_text());
    }

    pub fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // A failing test shows what its processes said last (cargo prints it with the failure).
        if std::thread::panicking() {
            let text = self.log_text();
            let lines: Vec<&str> = text.lines().collect();
            let tail = &lines[lines.len().saturating_sub(LOG_TAIL_LINES)..];
            eprintln!("--- the last {} lines of {}'s log ---\n{}", tail.len(), self.name, tail.join("\n"));
        }
    }
}

/// How much of each process's log a failing test prints.
const LOG_TAIL_LINES: usize = 25;

pub fn wait_exit(child: &mut Child, timeout: Duration) -> std::process::ExitStatus {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(Instant::now() < deadline, "process did not exit within {timeout:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Polls `f` until it returns `Some` or `timeout` passes.
pub fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Every message of type `T` that a test's own Zenoh session receives on one key, with its arrival time here
/// (Unix ns), in arrival order. Tests wait on it for events: a count, a counter in a health report, a state.
pub struct Watch<T> {
    seen: Arc<Mutex<Vec<(u64, T)>>>,
    _sub: Box<dyn std::any::Any>,
}

impl<T: NetMessage + Send + 'static> Watch<T> {
    /// Subscribes `session` to `key`.
    pub fn new(session: &dexmouse_net::Session, key: &str) -> Self {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let sink = seen.clone();
        let sub = dexmouse_net::subscribe::<T, _>(session, key, move |rx| {
            sink.lock().unwrap().push((rx.received_ns, rx.msg));
        })
        .unwrap();
        Self { seen, _sub: Box::new(sub) }
    }

    /// What arrived so far (locked: do not hold it while waiting).
    pub fn seen(&self) -> MutexGuard<'_, Vec<(u64, T)>> {
        self.seen.lock().unwrap()
    }

    /// How many arrived so far.
    pub fn len(&self) -> usize {
        self.seen().len()
    }

    /// Waits until `f` holds for what arrived so far; fails the test after `timeout`.
    pub fn wait_until(&self, timeout: Duration, what: &str, mut f: impl FnMut(&[(u64, T)]) -> bool) {
        wait_for(timeout, what, || f(&self.seen()).then_some(()));
    }
}

impl Watch<Health> {
    /// The counter `name` in the newest health report that has it.
    pub fn counter(&self, name: &str) -> Option<u64> {
        self.seen().iter().rev().find_map(|(_, h)| h.counters.iter().find(|(k, _)| k == name).map(|&(_, v)| v))
    }

    /// Waits until the newest health report's counter `name` is at least `at_least`; returns it.
    pub fn wait_counter(&self, timeout: Duration, name: &str, at_least: u64) -> u64 {
        let agent = self.seen().last().map(|(_, h)| h.agent.clone()).unwrap_or_default();
        wait_for(timeout, &format!("{agent} health counter {name} >= {at_least}"), || {
            self.counter(name).filter(|&v| v >= at_least)
        })
    }
}

/// A free port below the ephemeral range (see `dexmouse_net::session::free_local_port`).
pub fn free_port() -> u16 {
    dexmouse_net::session::free_local_port().unwrap()
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// The network flags of an agent listening on `listen` and connecting to `connect`, multicast off.
pub fn net_args(listen: u16, connect: &[u16]) -> Vec<String> {
    zenoh_args(listen, connect).to_args()
}

/// Opens a test's own Zenoh session (its observer) from a thread of its own raised to nice −10 where allowed, so the
/// threads Zenoh starts for it (the test binary's first session starts its receive and transmit threads) inherit
/// that priority: at nice 0, beside agents under `SCHED_FIFO` and two CPU-bound processes, the teleop test's
/// observer missed a glove frame the robot had answered (a stress run, 2026-12-24). The test's thread stays as it
/// was, so the processes it starts do not inherit the raise.
pub fn open_observer(args: ZenohArgs) -> dexmouse_net::Session {
    std::thread::spawn(move || {
        dexmouse_rt::sched::raise_process_priority("the test's observer");
        args.open().expect("the test's Zenoh session")
    })
    .join()
    .expect("opening the test's Zenoh session")
}

pub fn zenoh_args(listen: u16, connect: &[u16]) -> ZenohArgs {
    ZenohArgs {
        listen: vec![endpoint(listen)],
        connect: connect.iter().map(|&p| endpoint(p)).collect(),
        no_multicast_scouting: true,
        ..Default::default()
    }
}

pub fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| (*x).to_owned()).collect()
}

pub fn now_ns() -> u64 {
    dexmouse_net::unix_now_ns()
}

/// Runs `dexmouse demo` with `extra` flags and returns its JSON summary.
/// Held by a test that asserts a whole rig's real-time behaviour (the force loop's penetration, an object's wall
/// through the virtual servos, every glove frame commanded): within one test binary no other such rig runs beside
/// it. Each demo is five processes with real-time priorities (the glove SCHED_FIFO, the agents at nice −10), which
/// keep it on time beside other programs, but not beside three more rigs of the same priority on two cores, which
/// no user runs. Tests of other kinds still run in parallel with it.
pub fn rig_alone() -> MutexGuard<'static, ()> {
    static RIG: Mutex<()> = Mutex::new(());
    RIG.lock().unwrap_or_else(|p| p.into_inner())
}

pub fn run_demo(dir: &Path, name: &str, extra: &[&str]) -> serde_json::Value {
    let summary = dir.join(format!("{name}.json"));
    let out = dir.join(name);
    let output =
        dexmouse().arg("demo").arg("--out").arg(&out).arg("--summary").arg(&summary).args(extra).output().unwrap();
    assert!(
        output.status.success(),
        "demo failed: {}\nstdout:\n{}\nstderr:\n{}",
        output.status,
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap()
}

/// How many samples a demo's recording may lack (`summary` is the demo's): none, but for each stall of the machine
/// itself of 50 ms or more that the demo's witness saw, 100 ms of the rig's streams (`samples_per_s` together).
/// A publisher whose transmit thread does not run for that long fills its queue toward the recorder and drops
/// after 20 ms (`dexmouse_net::session::TUNING`): a vCPU the host withholds for ~100 ms beside two CPU-bound
/// processes does that (BENCHMARKS.md, "The machine's own stalls"). Without a stall, the loss must be nothing.
pub fn recording_loss_allowed(summary: &serde_json::Value, samples_per_s: f64) -> u64 {
    stall_loss_allowed(demo_stalls(summary), samples_per_s)
}

/// The stalls of the machine itself of 50 ms or more that a demo's witness saw (`summary` is the demo's).
pub fn demo_stalls(summary: &serde_json::Value) -> u64 {
    summary["machine_stalls"]["at_least_50ms"].as_u64().expect("the demo's summary reports its stalls")
}

/// At least `floor` of a stream of `samples_per_s` that a demo's simulated device sends, less what it could not
/// send while the machine stalled (all the stalls the demo's witness saw, `summary`'s `machine_stalls.total_ms`).
pub fn floor_less_stalls(summary: &serde_json::Value, floor: u64, samples_per_s: f64) -> u64 {
    let stalled_s =
        summary["machine_stalls"]["total_ms"].as_f64().expect("the demo's summary reports its stalls") / 1e3;
    floor.saturating_sub((stalled_s * samples_per_s).ceil() as u64)
}

/// A stall of the machine itself this long or longer, as the tests count their witnesses' stalls.
pub const STALL: Duration = Duration::from_millis(50);

/// What a timing bound grows by for the stalls a witness saw in its window: the longest, if one was [`STALL`] or
/// longer (a release or a hold waits on a timer that a stalled CPU wakes late); nothing otherwise.
pub fn longest_stall_ms(stalls: &dexmouse_rt::stalls::Stalls) -> f64 {
    if stalls.at_least(STALL) > 0 { stalls.longest.as_secs_f64() * 1e3 } else { 0.0 }
}

/// Whether the demo whose summary is `on` holds the glove's wall to a bound: only if its witness saw no stall of the
/// machine. The simulated glove's firmware runs on this machine and stops when it stalls, which the real glove's own
/// microcontroller does not, while the simulated operator's scripted finger moves on by the time that passed: after
/// a stall it has moved unopposed, and after one that stopped the feedback for the glove's 100 ms timeout the force
/// is released (the safety behaviour) and the wall is off until the feedback is back. What is measured then is the
/// script against a stalled wall, which reached 874 of the 912 ticks without feedback (LEAP, 9 stalls, 0.88 s of a
/// 4.5 s run, no release) and 972 against 868 (Inspire, 7 releases in 10 stalls) in stress runs. Asserts that each
/// release while the glove streamed had its stall.
pub fn wall_is_bounded(on: &serde_json::Value) -> bool {
    let stalls = demo_stalls(on);
    let releases = on["feedback_releases_while_streaming"].as_u64().expect("the demo's summary reports its releases");
    assert!(releases <= stalls, "releases while the glove streamed without as many stalls of the machine: {on}");
    stalls == 0
}

/// What `stalls` stalls of 50 ms or more may lose of a stream of `samples_per_s`: 100 ms of it each.
pub fn stall_loss_allowed(stalls: u64, samples_per_s: f64) -> u64 {
    (stalls as f64 * 0.1 * samples_per_s).ceil() as u64
}

/// Asserts that the edge of the demo whose summary is `s` wrote the robot's feedback to the glove: each message the
/// robot published, but for those lost on the way (the summary's `drops.feedback_lost`, bounded by the caller with
/// the other drops) and those the edge dropped as older than the glove's 100 ms timeout, as made (it describes a
/// robot the operator's hand has moved on from). Those only after a stall of the loop that long, which a busy
/// machine causes (a stress run saw glove frames reach the robot 119 ms late, and 32 feedbacks dropped), and at
/// most a tenth. The glove stops first, so the feedback to its last frame or two may find its port gone.
pub fn assert_feedback_written(s: &serde_json::Value) {
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {s}"));
    let (stale, lost) = (n("feedback_stale"), s["drops"]["feedback_lost"].as_u64().expect("feedback_lost"));
    assert!(
        n("feedback_written") + stale + lost + 2 >= n("feedback_frames"),
        "the edge wrote every feedback to the glove, or dropped it as too old: {s}"
    );
    if stale > 0 {
        let stall_us = ["glove_to_robot_max", "robot_to_port_max", "feedback_to_port_max"]
            .iter()
            .map(|k| s["latency_us"][k].as_u64().unwrap_or(0))
            .max()
            .unwrap_or(0);
        assert!(stall_us >= 50_000, "{stale} feedbacks too old without a stall of the loop: {s}");
        assert!(stale * 10 <= n("feedback_frames"), "more than a tenth of the feedback too old: {s}");
    }
}

/// Asserts that the robot commanded the hand once per glove frame of the demo whose summary is `s`, and the glove
/// ran at `glove_hz`: exactly, but for what a stall of the machine itself that the demo's witness saw lost between
/// the edge and the robot (the same 100 ms of the stream per stall as [`recording_loss_allowed`]; the robot counts
/// them as sequence gaps). Without a stall a lost frame is a bug, not load. Returns the frames lost.
pub fn assert_glove_frames_commanded(s: &serde_json::Value, glove_hz: f64) -> u64 {
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {s}"));
    let (glove, commands) = (n("glove_frames"), n("hand_commands"));
    let allowed = recording_loss_allowed(s, glove_hz);
    let gaps = s["drops"]["robot_glove_seq_gaps"].as_u64().expect("the robot's glove gaps");
    assert!(commands <= glove, "more hand commands than glove frames: {s}");
    assert!(
        glove - commands <= allowed && gaps <= allowed,
        "the robot commanded the hand once per glove frame, but for {allowed} frames a stall may lose: {commands} \
         commands for {glove} frames, {gaps} gaps: {s}"
    );
    glove - commands
}

/// The interpreter with the Python `mcap` package: `DEXMOUSE_PYTHON` (set by scripts/test.sh), else `python3`.
pub fn python() -> String {
    std::env::var("DEXMOUSE_PYTHON").unwrap_or_else(|_| "python3".to_owned())
}

/// Runs the independent reader `tests/<script>` with `args` under [`python`], asserts that it succeeded (else fails
/// with its stderr) and returns the JSON it printed.
pub fn python_json<S: AsRef<std::ffi::OsStr>>(script: &str, args: impl IntoIterator<Item = S>) -> serde_json::Value {
    let out = Command::new(python())
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests").join(script))
        .args(args)
        .output()
        .unwrap();
    assert!(out.status.success(), "{script}: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The demo's agents on one rig, each its own process (the simulated glove on a pseudo-terminal, the edge, the
/// robot with its simulated hand, the recorder waiting for episode commands, task `pick`), meshed through the
/// edge's listener: what the console's tests watch.
pub struct Rig {
    _agents: Vec<Proc>,
    /// What a client of the rig passes (`--connect ... --no-multicast-scouting`).
    pub net: Vec<String>,
    /// The recorder's dataset.
    pub data: PathBuf,
}

/// Starts [`Rig`] `rig` in `dir`.
pub fn console_rig(dir: &Path, rig: &str) -> Rig {
    let mut r = console_rig_edge(dir, rig);
    r.start_robot_and_recorder(dir, rig);
    r
}

/// The first half of [`console_rig`]: the simulated glove and the edge (which the others connect to), for a client
/// that is to be there before the rest of the rig ([`Rig::start_robot_and_recorder`]).
pub fn console_rig_edge(dir: &Path, rig: &str) -> Rig {
    let entry = free_port();
    let off = "--no-multicast-scouting".to_owned();
    let link = dir.join("glove").display().to_string();
    let connect = vec!["--connect".to_owned(), endpoint(entry), off.clone()];
    let mut agents = vec![Proc::spawn("sim-glove", dir, &s(&["sim-glove", "--link", &link, "--realtime"]))];
    // The agents at the console's own priority (no --realtime): raised above it (nice −10), beside the other
    // test's rig and its camera, a service call's reply through the console (nice 0) took longer than its 3 s in
    // a stress run (2026-12-24), probably the console starved.
    let edge = s(&["edge", "--rig", rig, "--port", &link, "--listen", &endpoint(entry), &off]);
    agents.push(Proc::spawn("edge", dir, &edge));
    Rig { _agents: agents, net: connect, data: dir.join("data") }
}

impl Rig {
    /// The second half of [`console_rig`]: the robot and the recorder, connected to the edge.
    pub fn start_robot_and_recorder(&mut self, dir: &Path, rig: &str) {
        self._agents.push(Proc::spawn("robot", dir, &[s(&["robot", "--rig", rig]), self.net.clone()].concat()));
        let record = s(&["record", "--rig", rig, "--out", self.data.to_str().unwrap(), "--wait", "--task", "pick"]);
        self._agents.push(Proc::spawn("recorder", dir, &[record, self.net.clone()].concat()));
    }
}

/// The entries of a dataset's `index.jsonl`.
pub fn dataset_index(data: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(data.join("index.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}
