//! The network flags every agent takes, and opening a Zenoh session from them.
//!
//! Flags are applied on top of the configuration file in this order: `--mode`, `--listen`, `--connect`,
//! `--no-multicast-scouting`. With none of them an agent is a Zenoh peer with Zenoh's defaults (multicast
//! scouting on), which is what a single-machine lab wants; `deploy/zenoh/` has configurations for real rigs.

use std::path::PathBuf;

use zenoh::Wait;

use crate::NetError;

/// The common Zenoh flags, flattened into every agent's arguments.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// A Zenoh configuration file (JSON5); the flags below override it.
    #[arg(long = "zenoh-config", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh mode: peer, client or router.
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// Endpoints to connect to, e.g. tcp/192.168.1.10:7447 (repeatable or comma-separated).
    #[arg(long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub connect: Vec<String>,
    /// Endpoints to listen on, e.g. tcp/0.0.0.0:7447 (repeatable or comma-separated).
    #[arg(long, value_name = "ENDPOINT", value_delimiter = ',')]
    pub listen: Vec<String>,
    /// Turn off UDP multicast scouting (use explicit endpoints; multicast is unreliable on Wi-Fi).
    #[arg(long)]
    pub no_multicast_scouting: bool,
}

impl ZenohArgs {
    /// The Zenoh configuration these flags describe.
    pub fn to_config(&self) -> Result<zenoh::Config, NetError> {
        let mut config = match &self.zenoh_config {
            Some(path) => {
                zenoh::Config::from_file(path).map_err(|e| NetError::Config(format!("{}: {e}", path.display())))?
            }
            None => zenoh::Config::default(),
        };
        let mut set = |key: &str, value: String| {
            config.insert_json5(key, &value).map_err(|e| NetError::Config(format!("{key} = {value}: {e}")))
        };
        if let Some(mode) = &self.mode {
            if !["peer", "client", "router"].contains(&mode.as_str()) {
                return Err(NetError::Config(format!("--mode {mode:?}: expected peer, client or router")));
            }
            set("mode", format!("{mode:?}"))?;
        }
        if !self.listen.is_empty() {
            set("listen/endpoints", json_list(&self.listen))?;
        }
        if !self.connect.is_empty() {
            set("connect/endpoints", json_list(&self.connect))?;
        }
        if self.no_multicast_scouting {
            set("scouting/multicast/enabled", "false".into())?;
        }
        Ok(config)
    }

    /// Opens a session with these flags.
    pub fn open(&self) -> Result<zenoh::Session, NetError> {
        let config = self.to_config()?;
        zenoh::open(config).wait().map_err(NetError::zenoh("opening the session"))
    }

    /// The flags as command-line arguments, to pass the same network setup to a child process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(path) = &self.zenoh_config {
            args.extend(["--zenoh-config".to_owned(), path.display().to_string()]);
        }
        if let Some(mode) = &self.mode {
            args.extend(["--mode".to_owned(), mode.clone()]);
        }
        for e in &self.connect {
            args.extend(["--connect".to_owned(), e.clone()]);
        }
        for e in &self.listen {
            args.extend(["--listen".to_owned(), e.clone()]);
        }
        if self.no_multicast_scouting {
            args.push("--no-multicast-scouting".to_owned());
        }
        args
    }
}

/// What the agents change from Zenoh's defaults when no configuration file is given (the files in `deploy/zenoh/`
/// carry the same settings). The real-time and interactive-high queues (control and state streams) hold 8 batches
/// instead of 2, and a message waits up to 20 ms instead of 1 ms for a free batch before it is dropped: on a loaded
/// machine Zenoh's transmit task can be descheduled for longer than that, which otherwise drops samples although
/// nothing is congested (measured in BENCHMARKS.md: a 1 kHz load lost 7–13 of 135 600 samples a minute with smaller
/// settings, none with these). A put waits only while the transport is stalled, never in steady state.
pub const TUNING: &[(&str, &str)] = &[
    ("transport/link/tx/queue/size/real_time", "8"),
    ("transport/link/tx/queue/size/interactive_high", "8"),
    ("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "20000"),
];

fn json_list(items: &[String]) -> String {
    serde_json::to_string(items).unwrap_or_else(|_| "[]".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flags_land_in_the_config() {
        let args = ZenohArgs {
            mode: Some("client".into()),
            connect: vec!["tcp/127.0.0.1:7447".into()],
            listen: vec!["tcp/127.0.0.1:0".into()],
            no_multicast_scouting: true,
            ..Default::default()
        };
        let c = args.to_config().unwrap();
        assert_eq!(c.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(c.get_json("connect/endpoints").unwrap(), "[\"tcp/127.0.0.1:7447\"]");
        assert_eq!(c.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(args.to_args().len(), 7);
    }

    #[test]
    fn bad_flags_and_files_are_clear_errors() {
        let bad_mode = ZenohArgs { mode: Some("server".into()), ..Default::default() };
        assert!(bad_mode.to_config().unwrap_err().to_string().contains("server"));
        let bad_endpoint = ZenohArgs { connect: vec!["nonsense".into()], ..Default::default() };
        assert!(bad_endpoint.to_config().is_err());
        let missing = ZenohArgs { zenoh_config: Some("/nonexistent/z.json5".into()), ..Default::default() };
        assert!(missing.to_config().unwrap_err().to_string().contains("/nonexistent/z.json5"));
    }
}
