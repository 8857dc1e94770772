//! `robot`: the robot-side agent's flags, turned into the library's options.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs};

use crate::arm_cli::ModeArg;
use crate::{raise_agent_priority, write_stats};

/// Flags of the robot-side agent.
#[derive(Args)]
pub struct RobotArgs {
    /// The rig's name: all keys live under dexmouse/<rig>/ (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// The hand's retargeting profile: blue-robin, leap, adroit, inspire, or the path of a profile file.
    #[arg(long, default_value = "blue-robin")]
    hand: String,
    /// Drive a hand on this serial port (else a simulated hand): a Dynamixel bus described by the driver
    /// configuration of the same name as --hand (built in: leap), or by --driver-config; with --hand inspire, the
    /// Inspire RH56 over Modbus RTU.
    #[arg(long, value_name = "PATH", conflicts_with = "modbus_tcp")]
    port: Option<PathBuf>,
    /// Drive the Inspire RH56 over Modbus TCP at HOST:PORT, or HOST on port 6000 (its default is 192.168.11.210:6000).
    #[arg(long, value_name = "HOST:PORT")]
    modbus_tcp: Option<String>,
    /// The hand's driver configuration: a built-in name or the path of a TOML file.
    #[arg(long, value_name = "NAME|FILE")]
    driver_config: Option<String>,
    /// The hand bus adapter's latency: how long a reply may sit in the USB adapter or the OS before it is read
    /// (1 ms for an FTDI/U2D2 with its latency timer at 1 ms; more for a pseudo-terminal on a busy machine).
    #[arg(long, default_value_t = 1.0, value_name = "MS")]
    bus_latency_ms: f64,
    /// The hand loop's rate (default: 500 Hz for a Dynamixel hand, 200 Hz for the simulated one).
    #[arg(long)]
    rate_hz: Option<u32>,
    /// Hold the hand when the glove's state is older than this.
    #[arg(long, default_value_t = 100)]
    stale_ms: u64,
    /// Do not publish force feedback (to compare with and without it).
    #[arg(long)]
    no_feedback: bool,
    /// Where the simulated hand's object stops the fingers, as a fraction of each finger's travel (0 = no object).
    #[arg(long, default_value_t = 0.5)]
    object_at: f32,
    /// The mode at start.
    #[arg(long, value_enum, default_value_t = ModeArg::Attached)]
    start_mode: ModeArg,
    /// Drive a simulated arm for teleoperation: gen3, fr5 or a URDF file (overrides the rig config's [arm] model).
    #[arg(long, value_name = "NAME|URDF")]
    arm: Option<String>,
    /// The rig config (TOML): [arm] and [teleop], e.g. deploy/rigs/gen3-teleop.toml.
    #[arg(long, value_name = "FILE")]
    rig_config: Option<PathBuf>,
    /// Drive the real Kinova Gen3 at this address over Kortex, in low-level servoing (default ports 10000 TCP and
    /// 10001 UDP), instead of the simulated arm; needs --arm gen3 (or a rig config's [arm]).
    #[arg(long, value_name = "HOST[:TCP_PORT:UDP_PORT]")]
    kortex: Option<String>,
    /// IK solves per second in teleoperation (overrides the rig config; 20 as in the paper, up to 1000).
    #[arg(long)]
    ik_rate_hz: Option<f64>,
    /// Run the agent at real-time priority: SCHED_FIFO at priority 5 for every thread it starts, Zenoh's too (needs
    /// CAP_SYS_NICE or an RLIMIT_RTPRIO of 5), else nice −10 (CAP_SYS_NICE or an RLIMIT_NICE), so that the hand and
    /// the arm follow on time while other processes hold the cores.
    #[arg(long)]
    realtime: bool,
    /// Write the agent's stats as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

pub fn robot(args: RobotArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let options = dexmouse_robot::devices::RobotOptions {
        rig: args.zenoh.rig_name(args.rig.as_deref())?,
        hand: args.hand,
        port: args.port,
        modbus_tcp: args.modbus_tcp,
        driver_config: args.driver_config,
        bus_latency_ms: args.bus_latency_ms,
        rate_hz: args.rate_hz,
        stale_after: Duration::from_millis(args.stale_ms),
        feedback: !args.no_feedback,
        object_at: args.object_at,
        start_mode: args.start_mode.into(),
        arm: args.arm,
        kortex: args.kortex,
        rig_config: args.rig_config,
        ik_rate_hz: args.ik_rate_hz,
    };
    raise_agent_priority(args.realtime, "the robot agent");
    let (config, devices) = dexmouse_robot::devices::assemble(&options)?;
    let session = args.zenoh.open()?;
    let stats = dexmouse_robot::run(config, &session, devices, shutdown)?;
    let _ = session.close().wait();
    write_stats(stats, args.stats.as_ref())
}
