//! The contracts between processes that are not DEX-Mouse messages: the small JSON replies of queryables
//! (`hand/info`, `config/<agent>`, `robot/set-mode`, `recorder/episode`) and the names in the agents' stats files.
//!
//! Each is one serde type here, used by the side that produces it and the side that reads it, so the two cannot
//! drift apart. The replies stay JSON on the wire, so `z_get` shows them as text.
//!
//! The stats are [`AgentStats`](crate::telemetry::AgentStats) maps in the file (the format every agent writes); the
//! structs of stats names (`contracts/stats.rs`, re-exported here, e.g. [`EdgeCounters`]) name every counter, value
//! and latency an agent writes, once: a producer fills the struct and calls `write_into`, a reader calls
//! `from_stats`, which fails with a [`MissingStat`](crate::telemetry::MissingStat) naming the agent and the entry
//! instead of reading a missing one as 0.

use dexmouse_protocol::net::Mode;
use serde::{Deserialize, Serialize};

mod stats;
pub use self::stats::*;

/// The robot agent's answer on `dexmouse/<rig>/hand/info`: which hand it drives.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct HandInfo {
    /// The hand profile's name (e.g. `blue-robin`).
    pub profile: String,
    /// The hand's joints, in the order of every hand command and state.
    pub joint_names: Vec<String>,
}

/// The edge agent's answer on `dexmouse/<rig>/config/edge`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct EdgeDescription {
    /// The agent's name: `edge`.
    pub agent: String,
    /// The rig.
    pub rig: String,
    /// The glove's serial port.
    pub port: String,
    /// The port's baud rate, bit/s.
    pub baud: u32,
    /// Feedback older than this releases the glove's force, ms.
    pub feedback_timeout_ms: u64,
    /// The glove link's protocol version (`dexmouse_protocol::PROTOCOL_VERSION`).
    pub protocol_version: u16,
    /// The software's version.
    pub version: String,
}

/// The robot agent's answer on `dexmouse/<rig>/config/robot`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotDescription {
    /// The agent's name: `robot`.
    pub agent: String,
    /// The rig.
    pub rig: String,
    /// The hand profile's name.
    pub hand: String,
    /// The hand's joint count.
    pub joints: usize,
    /// The hand loop's rate, Hz.
    pub rate_hz: u32,
    /// A glove older than this is stale (the hand holds), ms.
    pub stale_after_ms: u64,
    /// Whether force feedback is published.
    pub feedback: bool,
    /// The hand's joint speed limit, rad/s.
    pub max_velocity_rad_s: f32,
    /// The mode the agent started in (`attached`, `teleop`, `hold`).
    #[serde(with = "mode_name")]
    pub start_mode: Mode,
    /// How long the hand blends from held targets to the glove's, ms.
    pub blend_ms: u64,
    /// The arm, for teleoperation; `null` without one.
    #[serde(default)]
    pub arm: Option<ArmDescription>,
    /// The software's version.
    pub version: String,
}

/// The arm in a [`RobotDescription`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmDescription {
    /// The arm model's name (e.g. `gen3`).
    pub model: String,
    /// The arm's joints, base to tip.
    pub joints: Vec<String>,
    /// IK solves per second, Hz.
    pub ik_rate_hz: f64,
    /// Arm commands per second, Hz.
    pub control_rate_hz: f64,
    /// Lower corner of the workspace box in the arm's base frame, m.
    pub workspace_min_m: [f64; 3],
    /// Upper corner of the workspace box, m.
    pub workspace_max_m: [f64; 3],
    /// The robot hand's frame in the tracker's body frame.
    pub tracker_to_hand: FrameDescription,
    /// Hand motion is scaled by this before it moves the tip.
    pub motion_scale: f64,
}

/// A fixed transform: translation and roll, pitch, yaw (URDF's convention).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FrameDescription {
    /// Translation, m.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (fixed axes x, y, z), rad.
    pub rpy: [f64; 3],
}

/// The simulated tracker's answer on `dexmouse/<rig>/config/tracker` (the VIVE bridge answers on the same key
/// with its own fields).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimTrackerDescription {
    /// The agent's name: `tracker`.
    pub agent: String,
    /// Where the poses come from: `sim`.
    pub source: String,
    /// Poses per second, Hz.
    pub rate_hz: f64,
    /// The figure eight's centre in the tracker's world frame, m.
    pub center_m: [f64; 3],
    /// Half the figure eight's width, m.
    pub amplitude_m: f64,
    /// Seconds per figure eight.
    pub period_s: f64,
    /// The software's version.
    pub version: String,
}

/// The recorder's answer on `dexmouse/<rig>/config/recorder`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RecorderDescription {
    /// The agent's name: `recorder`.
    pub agent: String,
    /// The rig.
    pub rig: String,
    /// The dataset folder.
    pub out_dir: String,
    /// The task label of episodes started without one.
    pub task: String,
    /// Whether the first episode starts at once (else on a start command).
    pub start_at_once: bool,
    /// The collection mode recorded until the robot reports its live mode.
    pub mode: String,
    /// The software's version.
    pub version: String,
}

/// A camera agent's answer on `dexmouse/<rig>/config/camera-<name>`: what the recording needs to interpret its
/// frames' stamps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraDescription {
    /// The agent's name: `camera-<name>`.
    pub agent: String,
    /// The camera's name (its key `camera/<name>`).
    pub camera: String,
    /// `v4l2` or `sim`.
    pub source: String,
    /// The device (`/dev/video0`, `sim:hand`).
    pub device: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames per second.
    pub fps: f64,
    /// The frames' compression: `jpeg`.
    pub format: String,
    /// What a frame's capture stamp means.
    pub stamp: String,
    /// The camera's calibrated latency, ns: how long before its capture stamp the exposure's middle was. Not
    /// applied to any stamp: it is recorded for whoever uses the frames (`dexmouse export` takes the stamps as
    /// recorded).
    pub latency_correction_ns: i64,
    /// The software's version.
    pub version: String,
}

/// An answer on `dexmouse/<rig>/config/<agent>`, decoded by the agent's name ([`AgentDescription::decode`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum AgentDescription {
    /// `config/edge`.
    Edge(EdgeDescription),
    /// `config/robot`.
    Robot(RobotDescription),
    /// `config/tracker` with `"source": "sim"`.
    SimTracker(SimTrackerDescription),
    /// `config/camera-<name>`.
    Camera(CameraDescription),
    /// Any other agent's description (the VIVE bridge, programs other than this one): a JSON object.
    Other(serde_json::Map<String, serde_json::Value>),
}

impl AgentDescription {
    /// Decodes `agent`'s description: `edge` and `robot` must be an [`EdgeDescription`] and a
    /// [`RobotDescription`], `tracker` with `"source": "sim"` a [`SimTrackerDescription`], `camera-<name>` a
    /// [`CameraDescription`]; anything else must be a JSON object.
    pub fn decode(agent: &str, json: &[u8]) -> Result<Self, serde_json::Error> {
        let object: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(json)?;
        let sim = object.get("source").and_then(|s| s.as_str()) == Some("sim");
        let typed = serde_json::Value::Object;
        Ok(match agent {
            "edge" => Self::Edge(serde_json::from_value(typed(object))?),
            "robot" => Self::Robot(serde_json::from_value(typed(object))?),
            "tracker" if sim => Self::SimTracker(serde_json::from_value(typed(object))?),
            a if a.starts_with("camera-") => Self::Camera(serde_json::from_value(typed(object))?),
            _ => Self::Other(object),
        })
    }
}

/// The robot agent's answer on `dexmouse/<rig>/robot/set-mode`: its mode after the request, and before it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ModeReply {
    /// The mode now (`attached`, `teleop`, `hold`).
    #[serde(with = "mode_name")]
    pub mode: Mode,
    /// The mode before the request (the same as `mode` for a request that only asks).
    #[serde(with = "mode_name")]
    pub previous: Mode,
}

/// [`Mode`] by its name (`attached`, `teleop`, `hold`; `teleoperation` is read as `teleop`), not by serde's
/// variant name.
mod mode_name {
    use dexmouse_protocol::net::Mode;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub(super) fn serialize<S: Serializer>(mode: &Mode, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(mode.name())
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mode, D::Error> {
        let name = String::deserialize(d)?;
        Mode::from_name(&name).ok_or_else(|| {
            D::Error::custom(format!("unknown mode {name:?}: one of {}", Mode::ALL.map(Mode::name).join(", ")))
        })
    }
}

/// How an episode went, as the operator marked it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The task succeeded.
    Success,
    /// The task failed.
    Failure,
}

/// A name that is no [`Outcome`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("outcome {0:?}: expected success or failure")]
pub struct UnknownOutcome(pub String);

impl std::str::FromStr for Outcome {
    type Err = UnknownOutcome;
    fn from_str(s: &str) -> Result<Self, UnknownOutcome> {
        match s {
            "success" => Ok(Outcome::Success),
            "failure" => Ok(Outcome::Failure),
            _ => Err(UnknownOutcome(s.to_owned())),
        }
    }
}

/// The recorder's answer on `dexmouse/<rig>/recorder/episode` once a command has been carried out (a command
/// that cannot be is answered with an error reply saying why).
///
/// On the wire each variant is a JSON object of its fields alone (`{"episode":1,"task":"pick","file":"..."}`);
/// the fields tell the variants apart, so they are read in the order declared here.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum EpisodeReply {
    /// An episode finished and was indexed.
    Stopped {
        /// The episode's number.
        episode: u64,
        /// Messages recorded.
        messages: u64,
        /// Sequence gaps, over all streams.
        gaps: u64,
        /// Times a stream stopped arriving during it, over all streams (0 from a recorder that predates them).
        #[serde(default)]
        silences: u64,
        /// Its duration, s.
        duration_s: f64,
        /// Its file.
        file: String,
    },
    /// An episode started.
    Started {
        /// The episode's number.
        episode: u64,
        /// Its task label.
        task: String,
        /// Its file.
        file: String,
    },
    /// The current (or else the last finished) episode was marked.
    Marked {
        /// The episode's number.
        episode: u64,
        /// The outcome.
        outcome: Outcome,
    },
    /// The current (or else the last finished) episode was thrown away, file and index line.
    Discarded {
        /// The episode's number.
        discarded: u64,
    },
    /// The recorder finishes and quits.
    Quitting {
        /// Always true.
        quitting: bool,
    },
}

#[cfg(test)]
#[path = "contracts_tests.rs"]
mod tests;
