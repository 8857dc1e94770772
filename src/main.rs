//! `dexmouse`: the one command-line program of the DEX-Mouse stack.
//!
//! Each subcommand is a thin shell around a library's `run`: it parses flags, sets up logging and the shutdown
//! signal, opens the devices and the Zenoh session, and maps the result to an exit code.

mod arm_cli;
mod camera_cli;
mod console_cli;
mod demo;
mod export_cli;
mod inspire_cli;
mod kortex_cli;
mod logging;
mod pair_cli;
mod plot_cli;
mod replay_cli;
mod rig_cli;
mod robot_cli;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs};
use dexmouse_pty::Pty;

#[derive(Parser)]
#[command(name = "dexmouse", version, about = "DEX-Mouse teleoperation: glove, edge, robot, recorder and demo")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the simulated glove on a pseudo-terminal.
    SimGlove(SimGloveArgs),
    /// Run virtual Dynamixel servos (XL330-M077, or the LEAP Hand's XC330-M288) on a pseudo-terminal.
    SimServos(SimServosArgs),
    /// Run the edge agent: the glove's serial port to and from Zenoh.
    Edge(EdgeArgs),
    /// Run the robot-side agent: glove state to the hand, hand state to force feedback.
    Robot(robot_cli::RobotArgs),
    /// Record every stream of a rig into MCAP.
    Record(RecordArgs),
    /// Report on a recording or a dataset folder: channels, rates, gaps, clock offsets; episodes, tasks, outcomes.
    Inspect(InspectArgs),
    /// Control the recorder's episodes from any machine of the rig.
    Episode(EpisodeArgs),
    /// Recover a recording whose recorder died: a complete, indexed copy of everything readable.
    Recover(RecoverArgs),
    /// Export a dataset for training: every stream resampled onto one timeline from its recorded times.
    Export(export_cli::ExportArgs),
    /// Plot an episode: each finger's operator and robot positions, force feedback, latency, camera frame times.
    Plot(plot_cli::PlotArgs),
    /// Send an episode's recorded hand commands back to a robot (replay mode: limits apply, from where it is; holds
    /// at the end).
    Replay(replay_cli::ReplayArgs),
    /// Run the whole loop on this machine (simulated glove and hand) and print a summary.
    Demo(demo::DemoArgs),
    /// Switch the robot agent between attached, teleop and hold (or print its mode).
    Mode(arm_cli::ModeArgs),
    /// List the agents of a rig that are up, with version, health, rates and clock offset, from any machine.
    Status(rig_cli::StatusArgs),
    /// The operator's console: every agent, stream rate, latency and the episode at a glance, with the recorder's
    /// keys (`--http`: the same in a browser; `--foxglove`: the live rig in the Foxglove app).
    Console(console_cli::ConsoleArgs),
    /// Emergency stop: the robot holds (arm stopped, hand held, glove force released) until a mode is asked again.
    Stop(rig_cli::StopArgs),
    /// A rig of our own: create its authority, issue a machine's bundle, list or revoke machines.
    Pair(pair_cli::PairArgs),
    /// Run a Zenoh router, for rigs (or labs of several rigs) that route through one instead of meshing.
    Router(rig_cli::RouterArgs),
    /// Run the simulated wrist tracker (the rig's `tracker` agent without a VIVE tracker).
    SimTracker(arm_cli::SimTrackerArgs),
    /// Run a camera agent on a V4L2 device (MJPEG): frames with their capture and receive times.
    Camera(camera_cli::CameraArgs),
    /// Run a simulated camera that draws the rig's robot hand (from its published state) and the object.
    SimCamera(camera_cli::SimCameraArgs),
    /// Run a simulated Inspire RH56 hand on Modbus TCP or RTU (a pseudo-terminal), fingers that stop on an object.
    SimInspire(inspire_cli::SimInspireArgs),
    /// A simulated Kinova Gen3 on the Kortex API's TCP and UDP ports: sessions, servoing mode, Refresh answered
    /// from the simulated arm, error answers, and a fault when the low-level stream stops.
    SimKortex(kortex_cli::SimKortexArgs),
    /// Print an arm's end-effector pose for given joints.
    Fk(arm_cli::FkArgs),
    /// Solve an arm's joints for an end-effector pose.
    Ik(arm_cli::IkArgs),
}

/// Flags of the simulated glove.
#[derive(Args)]
struct SimGloveArgs {
    /// Place a symlink to the glove's pseudo-terminal here.
    #[arg(long, value_name = "PATH")]
    link: Option<PathBuf>,
    /// Firmware loop rate (the paper's is 100 Hz; up to 1000).
    #[arg(long, default_value_t = 100)]
    rate_hz: u16,
    /// The device id reported in the handshake.
    #[arg(long, default_value_t = 0xD3_0001)]
    device_id: u32,
    /// Release force when the laptop's feedback is older than this.
    #[arg(long, default_value_t = 100)]
    feedback_timeout_ms: u64,
    /// Inject garbage on the link after every N state frames (to exercise resynchronisation).
    #[arg(long, value_name = "N")]
    garbage_every: Option<u32>,
    /// Run the loop at real-time priority (SCHED_FIFO where allowed, else a raised nice value): what a 1 kHz loop
    /// needs to keep its deadlines on a busy machine.
    #[arg(long)]
    realtime: bool,
    /// Write the simulator's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
}

/// Flags of the virtual servo bus.
#[derive(Args)]
struct SimServosArgs {
    /// The servo model: xl330-m077, xc330-m288 (or leap).
    #[arg(long, default_value = "xl330-m077")]
    model: String,
    /// Servo ids, comma-separated or as ranges (1,2,3 or 0-15).
    #[arg(long, default_value = "1-5")]
    ids: String,
    /// The bus's baud rate; every servo is set to it.
    #[arg(long, default_value_t = 4_000_000)]
    baud: u32,
    /// Place a symlink to the bus's pseudo-terminal here.
    #[arg(long, value_name = "PATH")]
    link: Option<PathBuf>,
    /// Answer at once instead of after each servo's Return Delay Time and the replies' wire time.
    #[arg(long)]
    unpaced: bool,
    /// An object stops servo ID at TICKS (moving from its start toward TICKS), e.g. 5:2600 (repeatable).
    #[arg(long = "wall", value_name = "ID:TICKS")]
    walls: Vec<String>,
    /// Raise the process's priority (nice −10), as the demo does: the simulator stands for servos, which answer on
    /// time whatever the laptop is doing.
    #[arg(long)]
    realtime: bool,
    /// Write the bus's counters as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
}

/// Flags of the edge agent.
#[derive(Args)]
struct EdgeArgs {
    /// The glove's serial port (or the simulator's link).
    #[arg(long, value_name = "PATH")]
    port: PathBuf,
    /// The rig's name: all keys live under dexmouse/<rig>/ (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// The serial baud rate.
    #[arg(long, default_value_t = 1_000_000)]
    baud: u32,
    /// Release the glove's force when feedback is older than this.
    #[arg(long, default_value_t = 100)]
    feedback_timeout_ms: u64,
    /// Run the agent at real-time priority: SCHED_FIFO at priority 5 for every thread it starts, Zenoh's too (needs
    /// CAP_SYS_NICE or an RLIMIT_RTPRIO of 5), else nice −10 (CAP_SYS_NICE or an RLIMIT_NICE), so that force
    /// feedback stays on time while other processes hold the cores.
    #[arg(long)]
    realtime: bool,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `inspect`.
#[derive(Args)]
struct InspectArgs {
    /// An MCAP file or a dataset folder.
    path: PathBuf,
}

/// Flags of `episode`.
#[derive(Args)]
struct EpisodeArgs {
    /// What to do.
    #[arg(value_enum)]
    action: EpisodeAction,
    /// The rig whose recorder to talk to (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// The task label (start).
    #[arg(long)]
    task: Option<String>,
    /// The outcome (mark; with stop, marks the episode before finishing it).
    #[arg(long, value_enum)]
    outcome: Option<OutcomeArg>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `recover`.
#[derive(Args)]
struct RecoverArgs {
    /// The cut-off recording.
    file: PathBuf,
    /// Where the recovered copy goes (default: beside FILE, NAME.recovered.mcap).
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    output: Option<PathBuf>,
}

/// Flags of the recorder.
#[derive(Args)]
struct RecordArgs {
    /// The rig to record (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// The dataset folder: one MCAP file per episode and index.jsonl (numbering continues after what is there).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The task label of episodes started without one.
    #[arg(long, default_value = "unlabelled")]
    task: String,
    /// Wait for a start command (keys, `dexmouse episode start`) instead of starting the first episode at once.
    #[arg(long)]
    wait: bool,
    /// The collection mode recorded with each episode (the robot's live mode replaces it once it reports one).
    #[arg(long, value_enum, default_value_t = CollectionModeArg::Attached)]
    collection_mode: CollectionModeArg,
    /// Raise the agent's priority (nice −10, inherited by every thread it starts, Zenoh's too) so that its loops
    /// keep their rates while other processes hold the cores; needs CAP_SYS_NICE (root) or an RLIMIT_NICE.
    #[arg(long)]
    realtime: bool,
    /// Write the recorder's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// What `dexmouse episode` asks the recorder to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum EpisodeAction {
    /// Start an episode (with --task).
    Start,
    /// Finish the episode (with --outcome, mark it first).
    Stop,
    /// Throw away the current episode, or else the last finished one.
    Discard,
    /// Mark the outcome of the current episode, or else of the last finished one (needs --outcome).
    Mark,
    /// Throw away the current (or last) episode and start it again with the same task.
    Rerecord,
}

/// An episode's outcome on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum OutcomeArg {
    /// The task succeeded.
    Success,
    /// The task failed.
    Failure,
}

/// How a recorder labels its episodes' collection mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum CollectionModeArg {
    /// The robot hand on the operator's forearm.
    Attached,
    /// The robot hand on a remote arm.
    #[value(alias = "teleop")]
    Teleoperation,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    {
        use tracing_subscriber::fmt::writer::BoxMakeWriter;
        // The console's terminal view owns the screen: its log goes to a file instead.
        let log_file = match &cli.command {
            Command::Console(args) if args.draws_terminal() => console_cli::log_file(),
            _ => None,
        };
        let writer = match log_file {
            Some(file) => BoxMakeWriter::new(std::sync::Mutex::new(file)),
            None => BoxMakeWriter::new(std::io::stderr),
        };
        logging::init(writer);
    }
    let shutdown = Shutdown::new();
    let on_signal = shutdown.clone();
    if let Err(e) = ctrlc::set_handler(move || on_signal.trigger()) {
        tracing::warn!("cannot install the Ctrl-C handler: {e}");
    }
    let result = match cli.command {
        Command::SimGlove(args) => sim_glove(args, &shutdown),
        Command::SimServos(args) => sim_servos(args, &shutdown),
        Command::Edge(args) => edge(args, &shutdown),
        Command::Robot(args) => robot_cli::robot(args, &shutdown),
        Command::Record(args) => record(args, &shutdown),
        Command::Recover(args) => recover(args),
        Command::Export(args) => export_cli::export(args),
        Command::Plot(args) => plot_cli::plot(args),
        Command::Replay(args) => replay_cli::replay(args, &shutdown),
        Command::Episode(args) => episode(args),
        Command::Mode(args) => arm_cli::mode(args),
        Command::Status(args) => rig_cli::status(args),
        Command::Stop(args) => rig_cli::stop(args),
        Command::Console(args) => console_cli::console(args, &shutdown),
        Command::Router(args) => rig_cli::router(args, &shutdown),
        Command::Pair(args) => pair_cli::pair(args),
        Command::SimTracker(args) => arm_cli::sim_tracker(args, &shutdown),
        Command::Camera(args) => camera_cli::camera(args, &shutdown),
        Command::SimCamera(args) => camera_cli::sim_camera(args, &shutdown),
        Command::SimInspire(args) => inspire_cli::sim_inspire(args, &shutdown),
        Command::SimKortex(args) => kortex_cli::sim_kortex(args, &shutdown),
        Command::Fk(args) => arm_cli::fk(args),
        Command::Ik(args) => arm_cli::ik(args),
        Command::Inspect(args) => dexmouse_recorder::inspect::inspect(&args.path)
            .map(|r| print!("{r}"))
            .map_err(anyhow::Error::from)
            .map(|()| {
                if args.path.is_file() {
                    let png = args.path.with_extension("png");
                    println!("plot it: dexmouse plot {} -o {}", args.path.display(), png.display());
                }
            }),
        Command::Demo(args) => demo::run(args, &shutdown),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("dexmouse: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// With `--realtime`, raises the whole process's priority before anything starts a thread (see
/// [`dexmouse_rt::sched::raise_process_priority`]): call it before opening the Zenoh session.
fn raise_priority(realtime: bool, what: &str) {
    if realtime {
        dexmouse_rt::sched::raise_process_priority(what);
    }
}

/// With `--realtime`, puts the whole agent (the edge, the robot) under `SCHED_FIFO` where allowed, else a raised
/// nice value (see [`dexmouse_rt::sched::raise_agent_priority`]): call it before opening the Zenoh session.
fn raise_agent_priority(realtime: bool, what: &str) {
    if realtime {
        dexmouse_rt::sched::raise_agent_priority(what);
    }
}

fn write_stats(stats: AgentStats, path: Option<&PathBuf>) -> anyhow::Result<()> {
    if let Some(path) = path {
        stats.write(path).context("writing the stats file")?;
    }
    Ok(())
}

fn sim_glove(args: SimGloveArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    use dexmouse_glove_sim::{SimGlove, SimGloveConfig};
    let mut cfg = SimGloveConfig {
        device_id: args.device_id,
        garbage_every_frames: args.garbage_every,
        realtime: args.realtime,
        ..Default::default()
    };
    cfg.control.loop_rate_hz = args.rate_hz;
    cfg.control.feedback_timeout_us = args.feedback_timeout_ms * 1000;
    let mut glove = SimGlove::new(cfg).context("configuring the simulated glove")?;
    let mut pty = Pty::open(args.link.as_deref()).context("exposing the glove's link")?;
    println!("glove link: {}", pty.host_path().display());
    tracing::info!("simulated glove at {} Hz on {}", args.rate_hz, pty.slave_path().display());
    let s = dexmouse_glove_sim::run(&mut glove, &mut pty.master, shutdown);
    let mut stats = AgentStats::new("sim-glove");
    for (k, v) in [
        ("state_frames", s.state_frames),
        ("engaged_frames", s.engaged_frames),
        ("garbage_bursts", s.garbage_bursts),
        ("host_messages", s.host_messages),
        ("feedback_messages", s.feedback_messages),
        ("host_errors", s.host_errors),
        ("unread_drops", s.unread_drops),
        ("loop_overruns", s.loop_overruns),
        ("sched_fifo", s.sched_fifo),
    ] {
        stats.counters.insert(k.into(), v);
    }
    write_stats(stats, args.stats.as_ref())
}

fn parse_ids(text: &str) -> anyhow::Result<Vec<u8>> {
    let mut ids = Vec::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let bad = || anyhow::anyhow!("--ids: {part:?} is not an id (0..=252) or a range like 0-15");
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b): (u8, u8) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
                anyhow::ensure!(a <= b, "--ids: the range {part:?} is empty");
                ids.extend(a..=b);
            }
            None => ids.push(part.parse().map_err(|_| bad())?),
        }
    }
    anyhow::ensure!(!ids.is_empty(), "--ids: no ids given");
    anyhow::ensure!(ids.iter().all(|&id| id <= 252), "--ids: ids must be 0..=252");
    let mut sorted = ids.clone();
    sorted.sort_unstable();
    sorted.dedup();
    anyhow::ensure!(sorted.len() == ids.len(), "--ids: an id is listed twice");
    Ok(ids)
}

fn sim_servos(args: SimServosArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    use dexmouse_dynamixel::control_table::{self, baud_rate_code, model_by_name};
    use dexmouse_dynamixel::virtual_bus::{VirtualBus, serve};
    use dexmouse_dynamixel::virtual_servo::{VirtualServo, Wall};
    let model = model_by_name(&args.model).with_context(|| {
        let names: Vec<&str> = control_table::MODELS.iter().map(|m| m.name).collect();
        format!("unknown servo model {:?}; known: {}", args.model, names.join(", "))
    })?;
    let code = baud_rate_code(args.baud)
        .with_context(|| format!("{} bps is not a baud rate the servos support", args.baud))?;
    let ids = parse_ids(&args.ids)?;
    let mut servos = Vec::new();
    for &id in &ids {
        let mut s = VirtualServo::new(model, id);
        s.write(Duration::ZERO, control_table::items::BAUD_RATE.address, &[code])
            .map_err(|e| anyhow::anyhow!("setting servo {id}'s baud rate: error {e}"))?;
        servos.push(s);
    }
    for wall in &args.walls {
        let parsed = wall.split_once(':').and_then(|(id, t)| Some((id.parse::<u8>().ok()?, t.parse::<f64>().ok()?)));
        let (id, ticks) = parsed.with_context(|| format!("--wall {wall:?}: expected ID:TICKS, e.g. 5:2600"))?;
        let servo = servos.iter_mut().find(|s| s.id() == id).with_context(|| format!("--wall: no servo {id}"))?;
        // The object stops the servo moving from where it starts toward TICKS: a stiff one-sided spring.
        let blocks_increasing = ticks > servo.position_ticks();
        servo.set_load(Some(Box::new(Wall { position_ticks: ticks, stiffness_ma_per_tick: 200.0, blocks_increasing })));
    }
    let mut bus = VirtualBus::new(servos, args.baud);
    raise_priority(args.realtime, "the virtual servo bus");
    let mut pty = Pty::open(args.link.as_deref()).context("exposing the bus")?;
    pty.set_timeout(Duration::from_millis(1))?;
    println!("servo bus: {}", pty.host_path().display());
    tracing::info!(
        "{} virtual {} servos (ids {}) at {} bps on {}",
        ids.len(),
        model.name,
        args.ids,
        args.baud,
        pty.slave_path().display()
    );
    serve(&mut bus, &mut pty.master, !args.unpaced, shutdown);
    let c = bus.counters();
    let mut stats = AgentStats::new("sim-servos");
    stats.counters.insert("instructions".into(), c.instructions);
    stats.counters.insert("bad_packets".into(), c.bad_packets);
    stats.counters.insert("replies".into(), c.replies);
    write_stats(stats, args.stats.as_ref())
}

fn edge(args: EdgeArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let mut config = dexmouse_edge::EdgeConfig::new(args.zenoh.rig_keys(args.rig.as_deref())?, args.port);
    config.baud = args.baud;
    config.feedback_timeout = Duration::from_millis(args.feedback_timeout_ms);
    raise_agent_priority(args.realtime, "the edge agent");
    let session = args.zenoh.open()?;
    let stats = dexmouse_edge::run(config, &session, &mut dexmouse_edge::port::SerialOpener, shutdown)?;
    let _ = session.close().wait();
    write_stats(stats, args.stats.as_ref())
}

fn episode(args: EpisodeArgs) -> anyhow::Result<()> {
    use dexmouse_recorder::control::{Command as C, send};
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    use dexmouse_recorder::episode::Outcome;
    let outcome = args.outcome.map(|o| match o {
        OutcomeArg::Success => Outcome::Success,
        OutcomeArg::Failure => Outcome::Failure,
    });
    let mut commands = match args.action {
        EpisodeAction::Start => vec![C::Start { task: args.task.clone() }],
        EpisodeAction::Stop => vec![C::Stop],
        EpisodeAction::Discard => vec![C::Discard],
        EpisodeAction::Rerecord => vec![C::Rerecord],
        EpisodeAction::Mark => vec![C::Mark { outcome: outcome.context("mark needs --outcome success|failure")? }],
    };
    if let (Some(outcome), EpisodeAction::Stop) = (outcome, args.action) {
        commands.insert(0, C::Mark { outcome });
    }
    let session = args.zenoh.open()?;
    for command in &commands {
        let reply = send(&session, &keys, command, Duration::from_secs(5))?;
        println!("{}", serde_json::to_string(&reply)?);
    }
    let _ = session.close().wait();
    Ok(())
}

fn recover(args: RecoverArgs) -> anyhow::Result<()> {
    use dexmouse_recorder::recover;
    let output = args.output.unwrap_or_else(|| recover::default_output(&args.file));
    let r = recover::recover(&args.file, &output)?;
    println!("recovered {} messages ({} metadata records) into {}", r.messages, r.metadata, output.display());
    for (topic, n) in &r.per_topic {
        println!("  {topic}: {n}");
    }
    match &r.stopped_at {
        Some(why) => println!("the input was cut off; reading stopped at: {why}"),
        None => println!("the input was complete"),
    }
    Ok(())
}

fn record(args: RecordArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let mut config = dexmouse_recorder::RecorderConfig::new(args.zenoh.rig_keys(args.rig.as_deref())?, args.out);
    config.task = args.task;
    config.start_at_once = !args.wait;
    config.mode = match args.collection_mode {
        CollectionModeArg::Attached => "attached",
        CollectionModeArg::Teleoperation => "teleoperation",
    }
    .into();
    raise_priority(args.realtime, "the recorder");
    let session = args.zenoh.open()?;
    let (path, mut stats) = dexmouse_recorder::run(config, &session, shutdown)?;
    let _ = session.close().wait();
    println!("recording: {}", path.display());
    stats.notes.insert("recording".into(), path.display().to_string());
    stats.values.insert("recording_bytes".into(), std::fs::metadata(&path).map(|m| m.len() as f64).unwrap_or(0.0));
    write_stats(stats, args.stats.as_ref())
}
