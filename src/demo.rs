//! `dexmouse demo`: the whole loop on one machine, each agent its own process, then a summary.
//!
//! The demo is only a launcher: it starts the recorder, the robot agent (with a simulated hand holding an
//! object), the simulated glove and the edge agent as separate processes of this same binary, wired over
//! loopback with multicast scouting off, exactly as they would run on separate machines. It watches their health
//! reports over Zenoh to know when each is up, runs the scripted grasp, stops them in order (the glove, then, once
//! the pipeline has drained, the edge and the robot, then the recorder, so the recorder sees everything), and reads their stats files and the recording.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use clap::Args;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{RigKeys, Shutdown, ZenohArgs, subscribe};
use dexmouse_protocol::net::{Health, Mode};

/// Flags of the demo.
#[derive(Args)]
pub struct DemoArgs {
    /// How long to run the scripted grasp, in seconds.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Where the recording goes.
    #[arg(long, value_name = "DIR", default_value = "recordings")]
    out: PathBuf,
    /// Also write the summary as JSON here.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Run with force feedback off, to see the difference it makes.
    #[arg(long)]
    no_feedback: bool,
    /// The robot hand's profile.
    #[arg(long, default_value = "blue-robin")]
    hand: String,
    /// The rig's name.
    #[arg(long, default_value = "demo")]
    rig: String,
    /// Inject garbage on the glove's serial link after every N frames.
    #[arg(long, value_name = "N")]
    garbage_every: Option<u32>,
    /// Firmware loop rate of the simulated glove.
    #[arg(long, default_value_t = 100)]
    glove_rate_hz: u16,
    /// Drive the hand through its Dynamixel driver, on virtual servos (`dexmouse sim-servos`) holding the object,
    /// instead of the simulated hand (needs a hand with a driver configuration: leap).
    #[arg(long)]
    dynamixel_hand: bool,
    /// Drive the hand through the Inspire RH56 driver over Modbus RTU, on the simulated Inspire hand (`dexmouse
    /// sim-inspire` on a pseudo-terminal, paced at 115200 bit/s) holding the object (needs --hand inspire).
    #[arg(long, conflicts_with = "dynamixel_hand")]
    inspire_sim: bool,
    /// Teleoperation through the Kinova Gen3's Kortex API: the robot agent drives `dexmouse sim-kortex` (a
    /// simulated Gen3 on loopback TCP and UDP, low-level servoing at 1 kHz) instead of its built-in simulated arm
    /// (needs --mode teleop and --arm gen3).
    #[arg(long)]
    kortex_sim: bool,
    /// attached: the hand on the operator's forearm; teleop: the hand on a simulated arm following the simulated
    /// wrist tracker (the robot agent starts attached and is switched to teleop through its mode queryable).
    #[arg(long, value_enum, default_value_t = DemoMode::Attached)]
    mode: DemoMode,
    /// Pair a throwaway rig first (`dexmouse pair`, in the demo's work folder) and run every agent with its bundle:
    /// TLS only, mutual authentication, the roles' access policy, as a real rig on a shared network runs.
    #[arg(long)]
    tls: bool,
    /// Give every link a datagram twin on the same port (`udp/`, or with `--tls` an encrypted, mutually
    /// authenticated `quic/...?rel=0`): the best-effort real-time streams take it, the rest the stream link, as a
    /// rig on Wi-Fi should run (README, "Over Wi-Fi").
    #[arg(long)]
    datagram: bool,
    /// The arm in teleop mode: gen3, fr5 or a URDF file.
    #[arg(long, default_value = "gen3")]
    arm: String,
    /// IK solves per second in teleop mode (20 as in the paper, up to 1000).
    #[arg(long, default_value_t = 20.0)]
    ik_rate_hz: f64,
    /// Leave out the simulated camera (by default `dexmouse sim-camera --name wrist` draws the hand at 30 Hz,
    /// 320x240, and the recording holds its frames).
    #[arg(long)]
    no_camera: bool,
    /// The simulated cameras' size.
    #[arg(long, value_name = "WxH", default_value = "320x240")]
    camera_size: String,
    /// Another simulated camera by this name (repeatable), recorded beside the first: for multi-camera datasets.
    #[arg(long, value_name = "NAME")]
    extra_camera: Vec<String>,
    /// Also run the operator's console (`dexmouse console --no-terminal --http ADDR`) on the demo's rig, watching
    /// it the whole time: its page is at http://ADDR/, and the summary says what it cost.
    #[arg(long, value_name = "ADDR")]
    console_http: Option<std::net::SocketAddr>,
    /// Also run the console with its Foxglove server (`dexmouse console --no-terminal --foxglove ADDR`), for the
    /// Foxglove app at ws://ADDR (with `--console-http`, one console serves both).
    #[arg(long, value_name = "ADDR")]
    console_foxglove: Option<std::net::SocketAddr>,
}

/// The demo's camera: its name, and so its agent's.
pub const CAMERA: &str = "wrist";
/// The camera agent's name, as its health reports and stats carry it.
pub const CAMERA_AGENT: &str = "camera-wrist";

/// The demo's two configurations (the paper's two).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DemoMode {
    /// The hand on the operator's forearm.
    Attached,
    /// The hand on a simulated arm that follows the simulated wrist tracker.
    #[value(alias = "teleoperation")]
    Teleop,
}

impl DemoMode {
    /// The name in the summary: `attached` or `teleop`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Attached => "attached",
            Self::Teleop => "teleop",
        }
    }
}

/// The `sim-servos` arguments of a virtual Dynamixel hand for `hand`, with the object as walls.
fn virtual_hand_args(hand: &str, link: &Path) -> anyhow::Result<Vec<String>> {
    let profile = dexmouse_retarget::Profile::load(hand)?;
    let driver = dexmouse_hand::DynamixelHandConfig::load(hand)
        .with_context(|| format!("--dynamixel-hand: the hand {hand:?} has no Dynamixel driver configuration"))?;
    anyhow::ensure!(driver.joints.len() == profile.joint_count(), "the profile and the driver disagree on the joints");
    let ids: Vec<String> = driver.joints.iter().map(|j| j.id.to_string()).collect();
    let mut args = vec![
        "sim-servos".into(),
        "--model".into(),
        driver.model.clone(),
        "--ids".into(),
        ids.join(","),
        "--baud".into(),
        driver.baud_bps.to_string(),
        "--link".into(),
        link.display().to_string(),
        "--realtime".into(),
    ];
    for (joint, contact) in driver.joints.iter().zip(dexmouse_robot::object_contacts_rad(&profile, 0.5)) {
        if let Some(rad) = contact {
            args.extend([
                "--wall".into(),
                format!("{}:{}", joint.id, joint.rad_to_ticks(rad, driver.goal_range_ticks())),
            ]);
        }
    }
    Ok(args)
}

struct Agent {
    name: &'static str,
    child: Child,
    stats: PathBuf,
}

impl Drop for Agent {
    /// The demo never leaves an agent behind: one still running when the demo ends (an error, Ctrl-C during
    /// start-up) is killed.
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn free_port() -> anyhow::Result<u16> {
    Ok(dexmouse_net::session::free_local_port()?)
}

/// The endpoints of a link on `port`: the stream one, and with `datagram` its datagram twin.
fn endpoints(port: u16, tls: bool, datagram: bool) -> Vec<String> {
    let mut e = vec![format!("{}/127.0.0.1:{port}", if tls { "tls" } else { "tcp" })];
    if datagram {
        e.push(if tls { format!("quic/127.0.0.1:{port}?rel=0") } else { format!("udp/127.0.0.1:{port}") });
    }
    e
}

/// With `--tls`: a rig of the demo's own in `work/rig`, and a bundle per agent (and one for the demo itself, as a
/// console), `work/<role>`.
fn pair_rig(work: &Path, rig: &str) -> anyhow::Result<()> {
    use dexmouse_rig::{RigDir, Role};
    let mut r = RigDir::init(&work.join("rig"), rig)?;
    for role in [Role::Recorder, Role::Robot, Role::Edge, Role::Tracker, Role::Camera, Role::Console] {
        r.add(role, None, &["127.0.0.1".to_owned()], &work.join(role.name()))?;
    }
    Ok(())
}

fn spawn(name: &'static str, args: &[String], work: &Path) -> anyhow::Result<Agent> {
    let exe = std::env::current_exe().context("finding this program")?;
    let stats = work.join(format!("{name}.json"));
    let _ = std::fs::remove_file(&stats);
    let mut command = Command::new(exe);
    if std::env::var_os(dexmouse_net::session::ZENOH_RUNTIME_ENV).is_none() {
        command.env(dexmouse_net::session::ZENOH_RUNTIME_ENV, dexmouse_net::session::ZENOH_RUNTIME_AGENTS);
    }
    let child = command
        .args(args)
        .arg("--stats")
        .arg(&stats)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .spawn()
        .with_context(|| format!("starting the {name}"))?;
    Ok(Agent { name, child, stats })
}

/// Polls `ready` until it holds, for up to `within`: a simulated device's link or port appearing.
fn wait_device(within: Duration, mut ready: impl FnMut() -> bool) -> anyhow::Result<()> {
    let deadline = Instant::now() + within;
    while !ready() {
        anyhow::ensure!(Instant::now() < deadline, "not ready after {within:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

fn interrupt(agent: &mut Agent, wait: Duration) -> anyhow::Result<()> {
    let pid = nix::unistd::Pid::from_raw(agent.child.id() as i32);
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT);
    let deadline = Instant::now() + wait;
    loop {
        if let Some(status) = agent.child.try_wait()? {
            if !status.success() {
                bail!("the {} exited with {status}", agent.name);
            }
            return Ok(());
        }
        if Instant::now() > deadline {
            let _ = agent.child.kill();
            bail!("the {} did not stop within {wait:?}", agent.name);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until `agent`'s health report is seen, or it exits, or `timeout`.
fn wait_healthy(
    agent: &mut Agent,
    seen: &Mutex<Vec<String>>,
    timeout: Duration,
    shutdown: &Shutdown,
) -> anyhow::Result<()> {
    let deadline = Instant::now() + timeout;
    loop {
        if seen.lock().map(|s| s.iter().any(|a| a == agent.name)).unwrap_or(false) {
            return Ok(());
        }
        if let Some(status) = agent.child.try_wait()? {
            bail!("the {} exited during start-up with {status} (its log is above)", agent.name);
        }
        if Instant::now() > deadline || shutdown.is_triggered() {
            bail!("the {} did not report healthy within {timeout:?}", agent.name);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Runs the demo.
pub fn run(args: DemoArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let keys = RigKeys::new(&args.rig)?;
    // What the machine itself withheld while the demo ran (a CPU that did not run): reported beside the latencies.
    let witness = dexmouse_rt::stalls::StallWitness::start();
    let work = std::env::temp_dir().join(format!("dexmouse-demo-{}", std::process::id()));
    std::fs::create_dir_all(&work).context("creating the demo's work folder")?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let link = work.join("glove");
    let (p_rec, p_robot, p_edge, p_demo) = (free_port()?, free_port()?, free_port()?, free_port()?);
    let p_tracker = free_port()?;
    let teleop = args.mode == DemoMode::Teleop;
    let tls = args.tls;
    if tls {
        pair_rig(&work, &args.rig).context("pairing the demo's rig")?;
    }
    let bundle = |role: &str| tls.then(|| work.join(role));
    let datagram = args.datagram;
    let net = |role: &str, listen: u16, connect: &[u16]| ZenohArgs {
        listen: endpoints(listen, tls, datagram),
        connect: connect.iter().flat_map(|&p| endpoints(p, tls, datagram)).collect(),
        no_multicast_scouting: true,
        rig_dir: bundle(role),
        ..Default::default()
    };
    let common = |role: &str, listen: u16, connect: &[u16]| net(role, listen, connect).to_args();

    let rig = args.rig.clone();
    let startup = Duration::from_secs(20);
    let mut agents = Vec::new();
    let out = args.out.display().to_string();
    let collection_mode = if teleop { "teleoperation" } else { "attached" };
    let record_args = [
        "record".into(),
        "--rig".into(),
        rig.clone(),
        "--out".into(),
        out,
        "--task".into(),
        "demo".into(),
        "--collection-mode".into(),
        collection_mode.into(),
        "--realtime".into(),
    ];
    let mut recorder = spawn("recorder", &[&record_args[..], &common("recorder", p_rec, &[])].concat(), &work)?;

    // The demo watches the rig's health like any other peer would.
    let session = net("console", p_demo, &[p_rec]).open()?;
    let seen = Arc::new(Mutex::new(Vec::<String>::new()));
    // Every agent's latest health report: (reports so far, its counters, when it was taken in ns since the epoch).
    let latest = Arc::new(Mutex::new(BTreeMap::<String, (u64, Vec<(String, u64)>, u64)>::new()));
    let (seen_cb, latest_cb) = (seen.clone(), latest.clone());
    let (_health_sub, _) = subscribe::<Health, _>(&session, &keys.health("*"), move |rx| {
        if let Ok(mut l) = latest_cb.lock() {
            let entry = l.entry(rx.msg.agent.clone()).or_default();
            *entry = (entry.0 + 1, rx.msg.counters.clone(), rx.msg.header.stamp_ns);
        }
        if let Ok(mut s) = seen_cb.lock()
            && !s.contains(&rx.msg.agent)
        {
            s.push(rx.msg.agent);
        }
    })?;
    let counter = |agent: &str, name: &str| {
        latest
            .lock()
            .ok()
            .and_then(|l| l.get(agent).and_then(|(_, c, _)| c.iter().find(|(k, _)| k == name).map(|(_, v)| *v)))
    };
    let reports = |agent: &str| latest.lock().ok().and_then(|l| l.get(agent).map(|(n, _, _)| *n)).unwrap_or(0);
    let reported_at_ns = |agent: &str| latest.lock().ok().and_then(|l| l.get(agent).map(|(_, _, t)| *t)).unwrap_or(0);

    wait_healthy(&mut recorder, &seen, startup, shutdown)?;
    let mut robot_args =
        vec!["robot".into(), "--rig".into(), rig.clone(), "--hand".into(), args.hand.clone(), "--realtime".into()];
    if args.no_feedback {
        robot_args.push("--no-feedback".into());
    }
    if teleop {
        robot_args.extend(["--arm".into(), args.arm.clone(), "--ik-rate-hz".into(), args.ik_rate_hz.to_string()]);
    }
    let mut arm_sim = None;
    if args.kortex_sim {
        anyhow::ensure!(
            teleop && args.arm == "gen3",
            "--kortex-sim drives a Gen3 in teleoperation: give --mode teleop"
        );
        let (tcp, udp) = (free_port()?, free_port()?);
        let sim_args: Vec<String> = ["sim-kortex", "--tcp-port", &tcp.to_string(), "--udp-port", &udp.to_string()]
            .iter()
            .map(|s| (*s).to_owned())
            .chain(["--realtime".to_owned()])
            .collect();
        arm_sim = Some(spawn("sim-kortex", &sim_args, &work)?);
        wait_device(startup, || std::net::TcpStream::connect(("127.0.0.1", tcp)).is_ok())
            .with_context(|| format!("the simulated Gen3 did not listen on TCP {tcp}"))?;
        robot_args.extend(["--kortex".into(), format!("127.0.0.1:{tcp}:{udp}")]);
    }
    let mut servos = None;
    if args.inspire_sim {
        anyhow::ensure!(args.hand == "inspire", "--inspire-sim drives the Inspire hand: give --hand inspire");
        let hand_link = work.join("hand");
        let sim_args = ["sim-inspire".into(), "--link".into(), hand_link.display().to_string(), "--realtime".into()];
        servos = Some(spawn("sim-inspire", &sim_args, &work)?);
        wait_device(startup, || hand_link.exists())
            .with_context(|| format!("the simulated Inspire hand did not create {}", hand_link.display()))?;
        robot_args.extend(["--port".into(), hand_link.display().to_string()]);
    }
    if args.dynamixel_hand {
        let hand_link = work.join("hand");
        let servo_args = virtual_hand_args(&args.hand, &hand_link)?;
        servos = Some(spawn("sim-servos", &servo_args, &work)?);
        wait_device(startup, || hand_link.exists())
            .with_context(|| format!("the virtual hand did not create {}", hand_link.display()))?;
        // A pseudo-terminal on a shared machine is no USB adapter: allow it a few milliseconds.
        // The virtual servos answer through a pseudo-terminal from a process that a busy machine deschedules for
        // milliseconds at a time: allow a reply that long before it counts as a joint fault.
        robot_args.extend(["--port".into(), hand_link.display().to_string(), "--bus-latency-ms".into(), "20".into()]);
    }
    let mut robot = spawn("robot", &[&robot_args[..], &common("robot", p_robot, &[p_rec])].concat(), &work)?;
    wait_healthy(&mut robot, &seen, startup, shutdown)?;
    // The camera watches the hand (its state, from the robot) before the glove starts moving it.
    let mut cameras = Vec::new();
    let names = if args.no_camera {
        Vec::new()
    } else {
        [CAMERA.to_owned()].into_iter().chain(args.extra_camera.clone()).collect()
    };
    for name in names {
        let camera_args = [
            "sim-camera".into(),
            "--rig".into(),
            rig.clone(),
            "--name".into(),
            name.clone(),
            "--size".into(),
            args.camera_size.clone(),
            "--fps".into(),
            "30".into(),
        ];
        // An agent's name lives as long as the demo; the extra cameras' are few.
        let agent: &'static str =
            if name == CAMERA { CAMERA_AGENT } else { Box::leak(format!("camera-{name}").into_boxed_str()) };
        let p_camera = free_port()?;
        let mut camera =
            spawn(agent, &[&camera_args[..], &common("camera", p_camera, &[p_rec, p_robot])].concat(), &work)?;
        wait_healthy(&mut camera, &seen, startup, shutdown)?;
        cameras.push(camera);
    }
    let mut glove_args = vec![
        "sim-glove".into(),
        "--link".into(),
        link.display().to_string(),
        "--rate-hz".into(),
        args.glove_rate_hz.to_string(),
    ];
    if let Some(n) = args.garbage_every {
        glove_args.extend(["--garbage-every".into(), n.to_string()]);
    }
    // The simulated glove stands in for the glove's microcontroller, whose loop no other program delays: it runs at
    // real-time priority (its operator and actuators are simulated in its cycle, so a descheduled cycle would be a
    // glove that stalls, not a slow network).
    glove_args.push("--realtime".into());
    let glove = spawn("sim-glove", &glove_args, &work)?;
    let deadline = Instant::now() + startup;
    while !link.exists() {
        if Instant::now() > deadline {
            bail!("the simulated glove did not create {}", link.display());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let edge_args =
        ["edge".into(), "--rig".into(), rig.clone(), "--port".into(), link.display().to_string(), "--realtime".into()];
    let mut edge = spawn("edge", &[&edge_args[..], &common("edge", p_edge, &[p_rec, p_robot])].concat(), &work)?;
    wait_healthy(&mut edge, &seen, startup, shutdown)?;
    let console = if args.console_http.is_some() || args.console_foxglove.is_some() {
        let mut console_args = vec!["console".into(), "--rig".into(), rig.clone(), "--no-terminal".into()];
        for (flag, addr) in [("--http", args.console_http), ("--foxglove", args.console_foxglove)] {
            if let Some(addr) = addr {
                console_args.extend([flag.to_owned(), addr.to_string()]);
            }
        }
        let console_net = common("console", free_port()?, &[p_rec, p_robot, p_edge]);
        let console = spawn("console", &[&console_args[..], &console_net].concat(), &work)?;
        for (what, addr) in
            [("page at http://", args.console_http), ("Foxglove server at ws://", args.console_foxglove)]
        {
            if let Some(addr) = addr {
                wait_device(startup, || std::net::TcpStream::connect(addr).is_ok())
                    .with_context(|| format!("the console did not serve its {what}{addr}"))?;
                eprintln!("dexmouse demo: the console's {what}{addr}");
            }
        }
        Some(console)
    } else {
        None
    };
    let tracker = if teleop {
        let tracker_args = ["sim-tracker".into(), "--rig".into(), rig.clone()];
        let mut tracker =
            spawn("tracker", &[&tracker_args[..], &common("tracker", p_tracker, &[p_rec, p_robot])].concat(), &work)?;
        wait_healthy(&mut tracker, &seen, startup, shutdown)?;
        // Switch the running robot agent, as `dexmouse mode --rig <rig> teleop` does.
        let reply = dexmouse_robot::mode::request(&session, &keys, Some(Mode::Teleop), Duration::from_secs(5))
            .context("switching the robot agent to teleop")?;
        eprintln!("dexmouse demo: robot mode {} (was {})", reply.mode.name(), reply.previous.name());
        Some(tracker)
    } else {
        None
    };

    eprintln!("dexmouse demo: running the scripted grasp for {} s ...", args.seconds);
    shutdown.sleep(Duration::from_secs_f64(args.seconds));

    // Stop in the data's direction, the recorder last so it sees everything the others sent.
    let stop = Duration::from_secs(10);
    for mut agent in console.into_iter().chain(tracker).chain(cameras) {
        interrupt(&mut agent, stop)?;
        agents.push(agent);
    }
    // The glove first: the source of the loop. Then the pipeline drains before any agent stops: the robot has taken
    // every glove frame the edge published and the edge every feedback message the robot published, as their
    // health reports (once a second) say; what never arrives shows in the summary after this bounded wait.
    let mut glove = glove;
    interrupt(&mut glove, stop)?;
    agents.push(glove);
    // Agents on this machine stamp their reports on this clock: a report stamped after this was taken after.
    let glove_stopped_ns = dexmouse_net::unix_now_ns();
    let drained = || {
        let after_stop = |agent| reported_at_ns(agent) > glove_stopped_ns;
        let at_least = |(a, x), (b, y)| matches!((counter(a, x), counter(b, y)), (Some(m), Some(n)) if m >= n);
        after_stop("edge")
            && after_stop("robot")
            && at_least(("robot", "glove_samples"), ("edge", "glove_published"))
            && at_least(("edge", "feedback_received"), ("robot", "feedback_published"))
    };
    let until = Instant::now() + Duration::from_secs(5);
    while !drained() && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    interrupt(&mut edge, stop)?;
    agents.push(edge);
    interrupt(&mut robot, stop)?;
    agents.push(robot);
    for mut device in [servos, arm_sim].into_iter().flatten() {
        interrupt(&mut device, stop)?;
        agents.push(device);
    }
    // The recorder has had a health period after everything else stopped: what reached it is in its queue's past.
    let after = reports("recorder");
    let until = Instant::now() + Duration::from_secs(3);
    while reports("recorder") <= after && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    interrupt(&mut recorder, stop)?;
    agents.push(recorder);

    let mut stats = BTreeMap::new();
    for a in &agents {
        let s = AgentStats::read(&a.stats).with_context(|| format!("reading the {}'s stats", a.name))?;
        stats.insert(a.name, s);
    }
    let summary = summarise(&args, &stats, &witness.finish())?;
    print_summary(&summary);
    if let Some(path) = &args.summary {
        std::fs::write(path, serde_json::to_vec_pretty(&summary)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let _ = std::fs::remove_dir_all(&work);
    Ok(())
}

#[path = "demo_summary.rs"]
mod summary;
#[cfg(test)]
use summary::summary_from_stats;
use summary::{print_summary, summarise};

#[cfg(test)]
#[path = "demo_tests.rs"]
mod tests;
