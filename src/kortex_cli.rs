//! `sim-kortex`: the simulated Kinova Gen3 on the Kortex API's TCP and UDP ports.

use std::net::{TcpListener, UdpSocket};
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use dexmouse_kortex::server::{Shared, serve};
use dexmouse_kortex::{SimConfig, SimGen3};
use dexmouse_net::Shutdown;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_robot::arm::{ArmSection, ArmSetup};

/// Flags of `sim-kortex`.
#[derive(Args)]
pub struct SimKortexArgs {
    /// The address to serve on.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// The session and configuration port (TCP; 0: any free port, printed at start).
    #[arg(long, default_value_t = 10_000)]
    tcp_port: u16,
    /// The cyclic port (UDP; 0: any free port, printed at start).
    #[arg(long, default_value_t = 10_001)]
    udp_port: u16,
    /// The arm simulated: its joints, limits and home posture (gen3, or a URDF file).
    #[arg(long, default_value = "gen3")]
    arm: String,
    /// In low-level servoing, no Refresh for this long faults the arm.
    #[arg(long, default_value_t = 500)]
    watchdog_ms: u64,
    /// Raise the process's priority (nice −10), as the demo does: the simulator stands for the arm's own computer.
    #[arg(long)]
    realtime: bool,
    /// Write the simulator's counters as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
}

/// Runs the simulated arm until shutdown.
pub fn sim_kortex(args: SimKortexArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    if args.realtime {
        dexmouse_rt::sched::raise_process_priority("the simulated Gen3");
    }
    let section = ArmSection { model: args.arm.clone(), start_rad: None, state_rate_hz: 100, kortex: None };
    let setup = ArmSetup::new(&section, Default::default()).context("the simulated arm")?;
    let config = SimConfig { watchdog: Duration::from_millis(args.watchdog_ms), ..SimConfig::default() };
    let shared = Shared::new(SimGen3::new(setup.sim_arm(), config));
    let tcp = TcpListener::bind((args.host.as_str(), args.tcp_port))
        .with_context(|| format!("listening on TCP {}:{}", args.host, args.tcp_port))?;
    let udp = UdpSocket::bind((args.host.as_str(), args.udp_port))
        .with_context(|| format!("binding UDP {}:{}", args.host, args.udp_port))?;
    println!("kortex tcp: {} udp: {}", tcp.local_addr()?, udp.local_addr()?);
    tracing::info!(
        "simulated {} ({} joints) on TCP {} and UDP {}",
        setup.model.name,
        setup.model.dof(),
        tcp.local_addr()?,
        udp.local_addr()?
    );
    serve(tcp, udp, shared.clone(), shutdown.clone()).context("serving Kortex")?;
    let c = shared.sim().counters();
    let mut stats = AgentStats::new("sim-kortex");
    for (name, v) in [
        ("requests", c.requests),
        ("errors", c.errors),
        ("refreshes", c.refreshes),
        ("watchdog_faults", c.watchdog_faults),
        ("sessions", c.sessions),
        ("malformed", shared.malformed.load(std::sync::atomic::Ordering::Relaxed)),
    ] {
        stats.counters.insert(name.into(), v);
    }
    tracing::info!("sim-kortex: {:?}", stats.counters);
    if let Some(path) = &args.stats {
        stats.write(path).context("writing the stats file")?;
    }
    Ok(())
}
