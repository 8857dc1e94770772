//! `dexmouse`: the one command-line program of the DEX-Mouse stack.
//!
//! Each subcommand is a thin shell around a library's `run`: it parses flags, sets up logging and the shutdown
//! signal, opens the devices and the Zenoh session, and maps the result to an exit code.

mod demo;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{RigKeys, Shutdown, ZenohArgs};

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
    /// Run the edge agent: the glove's serial port to and from Zenoh.
    Edge(EdgeArgs),
    /// Run the robot-side agent: glove state to the hand, hand state to force feedback.
    Robot(RobotArgs),
    /// Record every stream of a rig into MCAP.
    Record(RecordArgs),
    /// Run the whole loop on this machine (simulated glove and hand) and print a summary.
    Demo(demo::DemoArgs),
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
    /// Write the simulator's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
}

/// Flags of the edge agent.
#[derive(Args)]
struct EdgeArgs {
    /// The glove's serial port (or the simulator's link).
    #[arg(long, value_name = "PATH")]
    port: PathBuf,
    /// The rig's name: all keys live under dexmouse/<rig>/.
    #[arg(long)]
    rig: String,
    /// The serial baud rate.
    #[arg(long, default_value_t = 1_000_000)]
    baud: u32,
    /// Release the glove's force when feedback is older than this.
    #[arg(long, default_value_t = 100)]
    feedback_timeout_ms: u64,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of the recorder.
#[derive(Args)]
struct RecordArgs {
    /// The rig to record.
    #[arg(long)]
    rig: String,
    /// The folder recordings go to.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Write the recorder's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of the robot-side agent.
#[derive(Args)]
struct RobotArgs {
    /// The rig's name: all keys live under dexmouse/<rig>/.
    #[arg(long)]
    rig: String,
    /// The hand's retargeting profile: blue-robin, leap, adroit, or the path of a profile file.
    #[arg(long, default_value = "blue-robin")]
    hand: String,
    /// The hand loop's rate.
    #[arg(long, default_value_t = 200)]
    rate_hz: u32,
    /// Hold the hand when the glove's state is older than this.
    #[arg(long, default_value_t = 100)]
    stale_ms: u64,
    /// Do not publish force feedback (to compare with and without it).
    #[arg(long)]
    no_feedback: bool,
    /// Where the simulated hand's object stops the fingers, as a fraction of each finger's travel (0 = no object).
    #[arg(long, default_value_t = 0.5)]
    object_at: f32,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

fn main() -> ExitCode {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh_transport=warn"));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let cli = Cli::parse();
    let shutdown = Shutdown::new();
    let on_signal = shutdown.clone();
    if let Err(e) = ctrlc::set_handler(move || on_signal.trigger()) {
        tracing::warn!("cannot install the Ctrl-C handler: {e}");
    }
    let result = match cli.command {
        Command::SimGlove(args) => sim_glove(args, &shutdown),
        Command::Edge(args) => edge(args, &shutdown),
        Command::Robot(args) => robot(args, &shutdown),
        Command::Record(args) => record(args, &shutdown),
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

fn write_stats(stats: AgentStats, path: Option<&PathBuf>) -> anyhow::Result<()> {
    if let Some(path) = path {
        stats.write(path).context("writing the stats file")?;
    }
    Ok(())
}

fn sim_glove(args: SimGloveArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    use dexmouse_glove_sim::{SimGlove, SimGloveConfig, pty::Pty};
    let mut cfg =
        SimGloveConfig { device_id: args.device_id, garbage_every_frames: args.garbage_every, ..Default::default() };
    cfg.control.loop_rate_hz = args.rate_hz;
    cfg.control.feedback_timeout_us = args.feedback_timeout_ms * 1000;
    let mut glove = SimGlove::new(cfg).context("configuring the simulated glove")?;
    let mut pty = Pty::open(args.link.as_deref()).context("exposing the glove's link")?;
    println!("glove link: {}", pty.host_path().display());
    tracing::info!("simulated glove at {} Hz on {}", args.rate_hz, pty.slave_path().display());
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = {
        let (stop, shutdown) = (stop.clone(), shutdown.clone());
        std::thread::spawn(move || {
            while !shutdown.sleep(Duration::from_millis(20)) {}
            stop.store(true, std::sync::atomic::Ordering::Relaxed);
        })
    };
    let s = dexmouse_glove_sim::run(&mut glove, &mut pty.master, &stop);
    let _ = watcher.join();
    let mut stats = AgentStats::new("sim-glove");
    for (k, v) in [
        ("state_frames", s.state_frames),
        ("engaged_frames", s.engaged_frames),
        ("garbage_bursts", s.garbage_bursts),
        ("host_messages", s.host_messages),
        ("feedback_messages", s.feedback_messages),
        ("host_errors", s.host_errors),
        ("unread_drops", s.unread_drops),
    ] {
        stats.counters.insert(k.into(), v);
    }
    write_stats(stats, args.stats.as_ref())
}

fn edge(args: EdgeArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let mut config = dexmouse_edge::EdgeConfig::new(RigKeys::new(&args.rig)?, args.port);
    config.baud = args.baud;
    config.feedback_timeout = Duration::from_millis(args.feedback_timeout_ms);
    let session = args.zenoh.open()?;
    let stats = dexmouse_edge::run(config, &session, &mut dexmouse_edge::port::SerialOpener, shutdown)?;
    let _ = session.close().wait();
    write_stats(stats, args.stats.as_ref())
}

fn robot(args: RobotArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let profile = dexmouse_retarget::Profile::load(&args.hand)?;
    let mut config = dexmouse_robot::RobotConfig::new(RigKeys::new(&args.rig)?, profile);
    config.rate_hz = args.rate_hz;
    config.stale_after = Duration::from_millis(args.stale_ms);
    config.feedback = !args.no_feedback;
    let hand = dexmouse_robot::sim_hand_for(&config.profile, args.object_at);
    let session = args.zenoh.open()?;
    let stats = dexmouse_robot::run(config, &session, hand, shutdown)?;
    let _ = session.close().wait();
    write_stats(stats, args.stats.as_ref())
}

fn record(args: RecordArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let config = dexmouse_recorder::RecorderConfig::new(RigKeys::new(&args.rig)?, args.out);
    let session = args.zenoh.open()?;
    let (path, mut stats) = dexmouse_recorder::run(config, &session, shutdown)?;
    let _ = session.close().wait();
    println!("recording: {}", path.display());
    stats.notes.insert("recording".into(), path.display().to_string());
    stats.values.insert("recording_bytes".into(), std::fs::metadata(&path).map(|m| m.len() as f64).unwrap_or(0.0));
    write_stats(stats, args.stats.as_ref())
}
