//! Everything DEX-Mouse does with Zenoh, plus the small process plumbing every agent shares.
//!
//! # Layout
//! - [`keys`]: every key expression, defined once (`dexmouse/<rig>/...`).
//! - [`session`]: the common network flags (`--connect`, `--listen`, `--no-multicast-scouting`,
//!   `--zenoh-config`) and opening a session from them.
//! - [`typed`]: typed publishers and subscribers with postcard payloads; a payload that fails to decode is counted
//!   and logged once, never fatal.
//! - [`telemetry`]: counters, latency histograms, the once-a-second health report, and the stats file an agent
//!   writes when it stops.
//! - [`Shutdown`]: the shutdown signal every `run` function takes (from `dexmouse-rt`, re-exported).
//! - [`agent`]: the scaffold every agent declares: health, clock and configuration under its name.
//! - [`clock`]: clock probes: every agent answers on its own key; a peer estimates offset and round trip. Also
//!   static replies and [`clock::ask`], one typed JSON query.
//! - [`presence`]: liveliness tokens: which agents are up; clients wait for an agent before asking it.
//! - [`status`]: the rig as one machine sees it (presence, health, rates, clocks), a pure model.
//! - [`recorder_status`]: what the recorder publishes about its episodes, once a second and on every change.
//! - [`contracts`]: the JSON replies of queryables (`hand/info`, `config/<agent>`, modes, episodes) and the names
//!   in every agent's stats, as serde types shared by producer and reader.

pub mod agent;
pub mod clock;
pub mod contracts;
pub mod keys;
pub mod presence;
pub mod recorder_status;
pub mod refusals;
pub mod session;
pub mod status;
pub mod telemetry;
pub mod typed;

pub use agent::AgentScaffold;
pub use dexmouse_rt::Shutdown;
pub use keys::RigKeys;
pub use session::ZenohArgs;
pub use typed::{Qos, TypedPublisher, subscribe};
pub use zenoh;
pub use zenoh::Session;

/// Errors of the network layer.
#[derive(Debug, thiserror::Error)]
pub enum NetError {
    /// The Zenoh configuration is invalid.
    #[error("invalid Zenoh configuration: {0}")]
    Config(String),
    /// A rig name that cannot be part of a key expression.
    #[error("invalid rig name {0:?}: use letters, digits, '-' and '_'")]
    RigName(String),
    /// Zenoh refused an operation.
    #[error("zenoh: {context}: {source}")]
    Zenoh {
        /// What was being done.
        context: String,
        /// Zenoh's error.
        #[source]
        source: zenoh::Error,
    },
    /// The machine's bundle (`--rig-dir`) is missing, incomplete or unreadable.
    #[error("the rig bundle: {0}")]
    Rig(#[from] dexmouse_rig::RigError),
    /// No rig named, or two different ones.
    #[error("{0}")]
    WhichRig(String),
    /// Writing a stats file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

impl NetError {
    pub(crate) fn zenoh(context: impl Into<String>) -> impl FnOnce(zenoh::Error) -> NetError {
        let context = context.into();
        move |source| NetError::Zenoh { context, source }
    }
}

/// Now, in nanoseconds since the Unix epoch: the clock every message's `stamp_ns` is on.
///
/// For tests, [`clock::CLOCK_OFFSET_ENV`] shifts this process's clock by a fixed number of nanoseconds, as a
/// machine whose clock is off would be.
pub fn unix_now_ns() -> u64 {
    let ns =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    ns.saturating_add_signed(clock::injected_offset_ns())
}
