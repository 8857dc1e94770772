//! `dexmouse console`.

use std::io::IsTerminal;
use std::net::SocketAddr;

use clap::Args;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs};

/// Flags of `console`.
#[derive(Args)]
pub struct ConsoleArgs {
    /// The rig to watch (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// Also serve the console as a web page here (loopback by default; from another machine through
    /// `ssh -L PORT:127.0.0.1:PORT`). It has no authentication: bind to a public address only on a trusted network.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8080")]
    http: Option<SocketAddr>,
    /// Also serve the live rig to the Foxglove app here (WebSocket; loopback by default; no authentication), with
    /// the recordings' topics and schemas, and the episode and mode controls as services.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "127.0.0.1:8765")]
    foxglove: Option<SocketAddr>,
    /// Messages the Foxglove server holds for each client before it drops that client's oldest (a slow client
    /// never slows the rig; it loses its oldest messages).
    #[arg(long, value_name = "N", default_value_t = dexmouse_console::foxglove_server::MESSAGE_BACKLOG)]
    foxglove_backlog: usize,
    /// No terminal view (with --http or --foxglove: serve until stopped, e.g. as a service).
    #[arg(long)]
    no_terminal: bool,
    /// Write the console's stats as JSON here when it stops (samples received and dropped, CPU time, memory).
    #[arg(long, value_name = "FILE")]
    stats: Option<std::path::PathBuf>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

impl ConsoleArgs {
    /// Whether the console draws its terminal view: asked for, and a terminal to draw in.
    pub fn draws_terminal(&self) -> bool {
        !self.no_terminal && std::io::stdout().is_terminal() && std::io::stdin().is_terminal()
    }
}

/// Where the console's log goes while its terminal view owns the screen: `dexmouse-console.log` in the temporary
/// folder (said on stderr before the view starts).
pub fn log_file() -> Option<std::fs::File> {
    let path = std::env::temp_dir().join("dexmouse-console.log");
    let file = std::fs::OpenOptions::new().create(true).append(true).open(&path).ok()?;
    eprintln!("dexmouse console: logging to {}", path.display());
    Some(file)
}

pub fn console(args: ConsoleArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    let terminal = args.draws_terminal();
    anyhow::ensure!(
        terminal || args.http.is_some() || args.foxglove.is_some(),
        "no terminal to draw the console in: run it in one, or serve it with --http ADDR or --foxglove ADDR"
    );
    let session = args.zenoh.open()?;
    let config = dexmouse_console::ConsoleConfig {
        keys,
        http: args.http,
        foxglove: args.foxglove,
        foxglove_backlog: args.foxglove_backlog,
        terminal,
    };
    let result = dexmouse_console::run(config, &session, shutdown);
    let _ = session.close().wait();
    let stats = result?;
    if let Some(path) = &args.stats {
        stats.write(path)?;
    }
    Ok(())
}
