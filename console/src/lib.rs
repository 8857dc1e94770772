//! The operator's console: the live rig at a glance, and episode and mode control, from the laptop, over SSH or
//! in a browser, or in the Foxglove app.
//!
//! A Zenoh peer that only observes `dexmouse/<rig>/**` and acts only through the agents' own queryables: the
//! recorder still owns the episodes (it publishes their state on `recorder/status`), the robot its mode.
//!
//! - [`model`]: [`RigModel`], pure: each `on_*` takes a sample and the time it arrived, and
//!   [`RigModel::snapshot`] says which agents are up or stale, how fast every stream runs against its nominal
//!   rate, the gaps, the latencies the agents measure, feedback, mode, the hand's faults, the arm, the episode,
//!   and warnings that name their cause.
//! - [`live`]: the Zenoh side: callbacks hand samples to a bounded queue, one thread owns the model and refreshes
//!   the shared snapshot; [`live::Control`] carries out actions.
//! - [`tui`]: the terminal view (ratatui) and the recorder's keys, with letter aliases for the arrows.
//! - [`http`]: one embedded page with live updates (Server-Sent Events) and buttons for the same actions.
//! - [`foxglove_server`]: the live rig for the Foxglove app, with the MCAP files' topics, schemas and bytes, and
//!   the same actions as services.

pub mod foxglove_server;
pub mod http;
pub mod live;
pub mod model;
pub mod tui;

use std::net::SocketAddr;

use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{RigKeys, Shutdown};

pub use model::{AgentRow, ArmRow, RigModel, Snapshot, StreamRow, Warning};

/// What `dexmouse console` runs.
#[derive(Debug, Clone)]
pub struct ConsoleConfig {
    /// The rig.
    pub keys: RigKeys,
    /// Serve the web page here.
    pub http: Option<SocketAddr>,
    /// Serve the rig to the Foxglove app here.
    pub foxglove: Option<SocketAddr>,
    /// Messages the Foxglove server holds for each client before it drops that client's oldest.
    pub foxglove_backlog: usize,
    /// Draw the terminal view (else run until shutdown without one, e.g. as a service with `--http`).
    pub terminal: bool,
}

/// The console's errors.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] dexmouse_net::NetError),
    /// The web page's server failed.
    #[error(transparent)]
    Http(#[from] http::HttpError),
    /// The Foxglove server failed.
    #[error(transparent)]
    Foxglove(#[from] foxglove_server::FoxgloveError),
    /// The terminal failed.
    #[error("the terminal view failed: {0}")]
    Terminal(std::io::Error),
}

/// Runs the console on `session` until `shutdown`, `q` in the terminal view, or Ctrl-C; returns what it counted
/// (samples received, dropped because its queue was full, undecodable; with `--foxglove`, messages forwarded to
/// subscribed channels and samples dropped or left untranslated on the way; its CPU time).
pub fn run(
    config: ConsoleConfig,
    session: &dexmouse_net::Session,
    shutdown: &Shutdown,
) -> Result<AgentStats, ConsoleError> {
    let live = live::Live::start(session, &config.keys, shutdown)?;
    let control = live::Control::new(session, &config.keys);
    let rig = config.keys.rig().to_owned();
    let foxglove = match config.foxglove {
        Some(addr) => Some(foxglove_server::FoxgloveServer::start(
            session,
            &config.keys,
            addr,
            config.foxglove_backlog,
            &control,
            shutdown,
        )?),
        None => None,
    };
    let web = match config.http {
        Some(addr) => {
            let bound = http::bind(addr)?;
            let local = bound.local_addr().map_err(http::HttpError::Serve)?;
            let ssh = if local.ip().is_loopback() {
                format!(" (loopback only; from another machine: ssh -L {0}:127.0.0.1:{0} <this machine>)", local.port())
            } else {
                " (no authentication: anyone who reaches this address can start episodes and switch modes)".to_owned()
            };
            tracing::info!("console page at http://{local}/{ssh}");
            let (rig, cell, control, stop) = (rig.clone(), live.cell(), control.clone(), shutdown.clone());
            Some(std::thread::spawn(move || http::serve(bound, &rig, cell, control, &stop)))
        }
        None => None,
    };
    let result = if config.terminal {
        let r = tui::run(&rig, &live.cell(), &control, shutdown).map_err(ConsoleError::Terminal);
        shutdown.trigger();
        r
    } else {
        while !shutdown.sleep(std::time::Duration::from_secs(1)) {}
        Ok(())
    };
    let served = web.map(|t| t.join().unwrap_or(Ok(()))).transpose();
    let mut stats = AgentStats::new("console");
    let c = live.counters();
    for (name, n) in [("received", &c.received), ("dropped", &c.dropped), ("undecodable", &c.undecodable)] {
        stats.counters.insert(name.to_owned(), n.load(std::sync::atomic::Ordering::Relaxed));
    }
    if let Some(f) = &foxglove {
        let c = f.counters();
        for (name, n) in [
            ("foxglove_forwarded", &c.forwarded),
            ("foxglove_dropped", &c.dropped),
            ("foxglove_unwatched", &c.unwatched),
            ("foxglove_channel_errors", &c.channel_errors),
        ] {
            stats.counters.insert(name.to_owned(), n.load(std::sync::atomic::Ordering::Relaxed));
        }
    }
    drop(foxglove);
    drop(live);
    stats.values.insert("cpu_s".to_owned(), dexmouse_net::telemetry::cpu_time_s().unwrap_or(0.0));
    result?;
    served?;
    Ok(stats)
}
