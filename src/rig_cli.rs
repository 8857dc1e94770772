//! The rig-wide subcommands: `status` (which agents are up, from any machine), `stop` (the emergency stop) and
//! `router` (a Zenoh router for rigs that route instead of meshing).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use clap::Args;
use dexmouse_net::status::{AgentState, AgentStatus, RigView};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Shutdown, ZenohArgs, presence, subscribe};
use dexmouse_protocol::net::Health;

/// Flags of `status`.
#[derive(Args)]
pub struct StatusArgs {
    /// The rig to look at (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    /// Print JSON (one object: the rig and its agents) instead of a table.
    #[arg(long)]
    json: bool,
    /// Watch at most this long for agents and their second health report (which gives the rates).
    #[arg(long, default_value_t = 3.0, value_name = "SECONDS")]
    wait_s: f64,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `stop`.
#[derive(Args)]
pub struct StopArgs {
    /// The rig whose robot to stop (default: the bundle's, with --rig-dir).
    #[arg(long)]
    rig: Option<String>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// Flags of `router`.
#[derive(Args)]
pub struct RouterArgs {
    /// Serve a rig on an endpoint with that rig's router bundle (`pair add --role router`): BUNDLE_DIR=ENDPOINT,
    /// e.g. /etc/dexmouse/lab1=tls/0.0.0.0:7447 (repeatable, one per listener; a `quic/...?rel=0` twin on the same
    /// port gives the rig's datagram path). Each listener presents its rig's certificate and admits only that rig's
    /// machines; every rig's access policy is enforced. Instead of --rig-dir and --listen.
    #[arg(long, value_name = "BUNDLE_DIR=ENDPOINT", value_parser = dexmouse_rig::router::parse_rig_listen)]
    rig_listen: Vec<(std::path::PathBuf, String)>,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// `dexmouse status`.
pub fn status(args: StatusArgs) -> anyhow::Result<()> {
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    anyhow::ensure!(args.wait_s.is_finite() && args.wait_s > 0.0, "--wait-s must be a positive number of seconds");
    let session = args.zenoh.open()?;
    let start = Instant::now();
    let view = Arc::new(Mutex::new(RigView::new()));
    let _presence = {
        let view = view.clone();
        presence::watch(&session, &keys, None, move |e| {
            let up = matches!(e, presence::PresenceEvent::Up(_));
            view.lock().unwrap_or_else(|p| p.into_inner()).on_presence(e.agent(), up, start.elapsed());
        })?
    };
    let (_health, _) = {
        let view = view.clone();
        subscribe::<Health, _>(&session, &keys.health("*"), move |rx| {
            view.lock().unwrap_or_else(|p| p.into_inner()).on_health(rx.msg, start.elapsed());
        })?
    };
    // Until every agent that is up has reported twice (a second and a bit), or the wait is over.
    let deadline = start + Duration::from_secs_f64(args.wait_s);
    while Instant::now() < deadline {
        let done = {
            let v = view.lock().unwrap_or_else(|p| p.into_inner());
            start.elapsed() > Duration::from_millis(1200) && !v.agents().is_empty() && v.complete()
        };
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let agents = view.lock().unwrap_or_else(|p| p.into_inner()).agents();
    for agent in &agents {
        let config = dexmouse_net::clock::query_all(&session, &keys.config(agent), Duration::from_millis(500))?;
        let version = config.first().and_then(|(_, json)| {
            serde_json::from_slice::<serde_json::Value>(json).ok()?.get("version")?.as_str().map(str::to_owned)
        });
        let clock = dexmouse_net::clock::probe(&session, &keys.clock(agent), 3, Duration::from_millis(200))?;
        let mut v = view.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(version) = version {
            v.on_version(agent, version);
        }
        if let Some(clock) = clock {
            v.on_clock(agent, clock);
        }
    }
    let snapshot = view.lock().unwrap_or_else(|p| p.into_inner()).snapshot(start.elapsed());
    let _ = session.close().wait();
    let up = snapshot.iter().filter(|a| a.state != AgentState::Gone).count();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "rig": keys.rig(), "agents": snapshot }))?);
    } else {
        print!("{}", table(keys.rig(), &snapshot));
    }
    anyhow::ensure!(
        up > 0,
        "no agent of rig {:?} is up (watched {:.1} s); is this machine connected to the rig (--connect, --rig-dir)?",
        keys.rig(),
        args.wait_s
    );
    Ok(())
}

/// The table `status` prints: one line per agent, then the rates of the counters that moved.
fn table(rig: &str, agents: &[AgentStatus]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let up = agents.iter().filter(|a| a.state == AgentState::Up).count();
    let _ = writeln!(out, "rig {rig:?}: {up} of {} agents up", agents.len());
    for a in agents {
        let state = match a.state {
            AgentState::Up => "up",
            AgentState::Stale => "stale",
            AgentState::Gone => "gone",
        };
        let opt = |v: Option<f64>, unit: &str| v.map_or("-".to_owned(), |v| format!("{v:.1} {unit}"));
        let clock = match (a.clock_offset_ms, a.clock_rtt_ms) {
            (Some(o), Some(r)) => format!("clock {o:+.3} ms (rtt {r:.2} ms)"),
            _ => "clock -".to_owned(),
        };
        let _ = writeln!(
            out,
            "  {:<10} {:<5}  v{:<8} uptime {:<9} last health {:<8} ago  link {:<5}  {}{}",
            a.agent,
            state,
            a.version.as_deref().unwrap_or("?"),
            opt(a.uptime_s, "s"),
            opt(a.health_age_s, "s"),
            a.link.as_deref().unwrap_or("-"),
            clock,
            if a.present { "" } else { "  (no presence token)" },
        );
        let moving: Vec<String> =
            a.rates_per_s.iter().filter(|(_, r)| **r > 0.0).map(|(k, r)| format!("{k} {r:.1}/s")).collect();
        if !moving.is_empty() {
            let _ = writeln!(out, "  {:<10} {}", "", moving.join(" · "));
        }
    }
    out
}

/// `dexmouse stop`.
pub fn stop(args: StopArgs) -> anyhow::Result<()> {
    let keys = args.zenoh.rig_keys(args.rig.as_deref())?;
    let session = args.zenoh.open()?;
    let reply = dexmouse_robot::mode::stop(&session, &keys, Duration::from_secs(5));
    let _ = session.close().wait();
    let reply = reply?;
    println!("{}", serde_json::to_string(&reply)?);
    eprintln!(
        "dexmouse stop: the robot of rig {:?} holds (was {}): arm stopped, hand held, glove force released; resume \
         with `dexmouse mode --rig {} attached` (or teleop)",
        keys.rig(),
        reply.previous.name(),
        keys.rig()
    );
    Ok(())
}

/// `dexmouse router`: a Zenoh router (Zenoh's router mode; the `zenohd` binary adds only plugin loading) that
/// routes for every peer and client connected to it, of any rig. Without `--listen` it listens on
/// tcp/0.0.0.0:7447, Zenoh's default port.
pub fn router(mut args: RouterArgs, shutdown: &Shutdown) -> anyhow::Result<()> {
    args.zenoh.mode = Some(dexmouse_net::session::ZenohMode::Router);
    let (session, serving) = if args.rig_listen.is_empty() {
        if args.zenoh.listen.is_empty() && args.zenoh.zenoh_config.is_none() {
            args.zenoh.listen = vec!["tcp/0.0.0.0:7447".into()];
        }
        (args.zenoh.open()?, args.zenoh.listen.join(", "))
    } else {
        anyhow::ensure!(
            args.zenoh.rig_dir.is_none() && args.zenoh.listen.is_empty(),
            "--rig-listen names each rig's bundle and endpoints: leave out --rig-dir and --listen"
        );
        let rigs = dexmouse_rig::router::rig_listeners(&args.rig_listen)?;
        let mut config = args.zenoh.to_config()?;
        for (key, value) in dexmouse_rig::router::router_settings(&rigs)? {
            config.insert_json5(&key, &value).map_err(|e| anyhow::anyhow!("{key} for the router of rigs: {e}"))?;
        }
        let session =
            dexmouse_net::zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("opening the router: {e}"))?;
        let serving: Vec<String> =
            rigs.iter().map(|r| format!("rig {} on {}", r.bundle.file.rig, r.endpoints.join(" and "))).collect();
        (session, serving.join("; "))
    };
    tracing::info!("zenoh router {} listening: {serving}", session.zid());
    println!("router listening: {serving}");
    // Handshakes refused at its listeners: each reason logged once, as the agents do.
    while !shutdown.sleep(Duration::from_secs(1)) {
        dexmouse_net::refusals::log_new("router");
    }
    let _ = session.close().wait();
    Ok(())
}
