//! `sim-inspire`: the simulated Inspire RH56 on Modbus TCP or on a pseudo-terminal (Modbus RTU).

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Context;
use clap::Args;
use dexmouse_inspire::model::SimInspire;
use dexmouse_inspire::registers::FULL_SCALE;
use dexmouse_inspire::server::{Shared, serve_rtu, serve_tcp};
use dexmouse_net::Shutdown;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_pty::Pty;

/// Flags of `sim-inspire`.
#[derive(Args)]
pub struct SimInspireArgs {
    /// Serve Modbus TCP here, e.g. 127.0.0.1:6000 (port 0: any free port, printed at start).
    #[arg(long, value_name = "HOST:PORT", conflicts_with = "link", required_unless_present = "link")]
    modbus_tcp: Option<String>,
    /// Serve Modbus RTU on a pseudo-terminal, with a symlink to it here (the hand's RS-485 adapter).
    #[arg(long, value_name = "PATH")]
    link: Option<PathBuf>,
    /// The hand's Modbus id.
    #[arg(long, default_value_t = 1)]
    id: u8,
    /// Where an object stops the four fingers, as a fraction of their travel from open (0 = no object).
    #[arg(long, default_value_t = 0.5)]
    object_at: f32,
    /// RTU: answer at once instead of after the request's and the answer's wire time at 115200 bit/s.
    #[arg(long)]
    unpaced: bool,
    /// Raise the process's priority (nice −10), as the demo does: the simulator stands for hardware, which answers
    /// on time whatever the laptop is doing.
    #[arg(long)]
    realtime: bool,
    /// Write the hand's counters as JSON here when it stops.
    #[arg(long, value_name = "FILE")]
    stats: Option<PathBuf>,
}

/// Runs the simulated hand until shutdown.
pub fn sim_inspire(args: SimInspireArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    if !(0.0..1.0).contains(&args.object_at) {
        anyhow::bail!("--object-at {} is not a fraction of the travel in 0..1", args.object_at);
    }
    // Registers 0..=3 are the four fingers (little, ring, middle, index); closing goes from 1000 toward 0.
    let object = (args.object_at > 0.0).then(|| (f32::from(FULL_SCALE) * (1.0 - args.object_at)).round() as u16);
    let hand = SimInspire::new(args.id, [object, object, object, object, None, None]);
    let shared = Shared::new(hand);
    if args.realtime {
        dexmouse_rt::sched::raise_process_priority("the simulated Inspire hand");
    }
    if let Some(addr) = &args.modbus_tcp {
        let listener = std::net::TcpListener::bind(addr).with_context(|| format!("listening on {addr}"))?;
        println!("inspire modbus-tcp: {}", listener.local_addr()?);
        serve_tcp(listener, shared.clone(), shutdown.clone()).context("serving Modbus TCP")?;
    } else {
        let mut pty = Pty::open(args.link.as_deref()).context("exposing the hand's line")?;
        pty.set_timeout(Duration::from_millis(2))?;
        println!("inspire modbus-rtu: {}", pty.host_path().display());
        let pace = (!args.unpaced).then_some(115_200);
        serve_rtu(&mut pty.master, args.id, pace, &shared, shutdown).context("serving Modbus RTU")?;
    }
    let mut stats = AgentStats::new("sim-inspire");
    for (name, counter) in [("requests", &shared.requests), ("refused", &shared.refused), ("dropped", &shared.dropped)]
    {
        stats.counters.insert(name.into(), counter.load(Ordering::Relaxed));
    }
    tracing::info!("sim-inspire: {:?}", stats.counters);
    if let Some(path) = &args.stats {
        stats.write(path).context("writing the stats file")?;
    }
    Ok(())
}
