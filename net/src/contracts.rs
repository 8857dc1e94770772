//! The contracts between processes that are not DEX-Mouse messages: the small JSON replies of queryables
//! (`hand/info`, `config/<agent>`, `robot/set-mode`, `recorder/episode`) and the names in the agents' stats files.
//!
//! Each is one serde type here, used by the side that produces it and the side that reads it, so the two cannot
//! drift apart. The replies stay JSON on the wire, so `z_get` shows them as text.
//!
//! The stats are [`AgentStats`] maps in the file (the format every agent writes); the structs of [stats
//! names](#stats) name every counter, value and latency an agent writes, once: a producer fills the struct and
//! calls `write_into`, a reader calls `from_stats`, which fails with a [`MissingStat`] naming the agent and the
//! entry instead of reading a missing one as 0.

use dexmouse_protocol::net::Mode;
use serde::{Deserialize, Serialize};

use crate::telemetry::{AgentStats, LatencySummary, MissingStat};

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

/// Declares a struct of stats entries of one kind (`$map` in [`AgentStats`], read with `$get`), each field named
/// exactly as in the stats file.
macro_rules! stat_names {
    (
        $map:ident, $get:ident, $ty:ty,
        $(#[$doc:meta])* $name:ident { $($(#[$field_doc:meta])* $field:ident),* $(,)? }
    ) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, Default, PartialEq)]
        pub struct $name {
            $($(#[$field_doc])* pub $field: $ty,)*
        }

        impl $name {
            /// Every entry's name, as in the stats file, in declaration order.
            pub const NAMES: &'static [&'static str] = &[$(stringify!($field)),*];

            /// The entries as (name, value) pairs, in declaration order (e.g. a health report's counters).
            pub fn to_pairs(&self) -> Vec<(String, $ty)> {
                vec![$((stringify!($field).to_owned(), self.$field)),*]
            }

            /// Writes every entry into `stats`.
            pub fn write_into(&self, stats: &mut AgentStats) {
                $(stats.$map.insert(stringify!($field).to_owned(), self.$field);)*
            }

            /// Reads every entry from `stats`; a missing one is an error naming the agent and the entry.
            pub fn from_stats(stats: &AgentStats) -> Result<Self, MissingStat> {
                Ok(Self { $($field: stats.$get(stringify!($field))?,)* })
            }
        }
    };
}

stat_names! { counters, counter, u64,
    /// The edge agent's counters (stats file and health report).
    EdgeCounters {
        /// Glove frames read from the port.
        glove_frames,
        /// Glove frames published.
        glove_published,
        /// Frames skipped as corrupt (framing or CRC).
        frame_errors,
        /// Frames that did not decode.
        decode_errors,
        /// Gaps in the glove's sequence numbers.
        seq_gaps,
        /// Times the port was opened.
        connects,
        /// Failed attempts to open the port.
        open_failures,
        /// Handshakes completed.
        handshakes,
        /// Times the port vanished.
        port_losses,
        /// Glove frames reporting an encoder fault.
        glove_encoder_fault_frames,
        /// Loop overruns the glove reported.
        glove_loop_overruns,
        /// Feedback messages received.
        feedback_received,
        /// Feedback messages written to the port.
        feedback_written,
        /// Failed writes to the port.
        write_errors,
        /// Times the glove's force was released because feedback stopped.
        releases,
        /// Of those, the ones while the glove kept streaming (the feedback went missing, not the glove).
        releases_while_streaming,
        /// Times the robot agent left the rig (its presence went; the glove was released at once).
        robot_departures,
        /// Feedback samples that did not decode.
        feedback_decode_errors,
        /// Feedback not written because it arrived older than the feedback timeout.
        feedback_stale,
    }
}

stat_names! { latency, latency_summary, LatencySummary,
    /// The edge agent's latencies.
    EdgeLatency {
        /// Edge receive of a glove frame → the glove reports the force applied.
        force_loop,
        /// Edge receive of a glove frame → its feedback written to the glove's port.
        feedback_to_port,
        /// Of that, the robot's stamp of the feedback (just before its put) → written to the glove's port (the
        /// Zenoh hop back and the edge's work; two clocks, meaningful where both agents share one).
        robot_to_port,
        /// Of that, the robot's stamp of the feedback → the edge's receive callback: the Zenoh hop back alone.
        robot_to_edge,
        /// Edge receive of a glove frame → its put to Zenoh returned (the edge's own work on the way out).
        receive_to_put,
    }
}

stat_names! { counters, counter, u64,
    /// The robot agent's hand-loop counters (stats file and health report).
    RobotCounters {
        /// Glove samples taken from the queue.
        glove_samples,
        /// Gaps in the glove's sequence numbers.
        glove_seq_gaps,
        /// Glove samples dropped because the queue was full.
        glove_queue_drops,
        /// Glove samples that a newer one in the same backlog replaced before they were commanded (a hand whose
        /// bus cycle is longer than the glove's period: the Inspire RH56 over Modbus).
        glove_superseded,
        /// Hand commands published.
        hand_commands,
        /// Feedback messages published.
        feedback_published,
        /// Hand states published.
        hand_states,
        /// Hand driver errors.
        hand_errors,
        /// Times the hand held because the glove was stale.
        holds,
        /// Joint faults the hand reported.
        joint_faults,
        /// Replayed commands sent to the hand (replay mode).
        replay_commands,
        /// Replayed commands ignored (outside replay mode, or of the wrong length).
        replay_ignored,
        /// Glove samples (and replayed commands) that did not decode.
        glove_decode_errors,
        /// Targets clamped to the joint limits.
        targets_clamped,
        /// Targets slowed to the speed limit.
        targets_rate_limited,
        /// Non-finite targets replaced.
        targets_non_finite,
    }
}

stat_names! { latency, latency_summary, LatencySummary,
    /// The robot agent's latencies.
    RobotLatency {
        /// Edge receive of a glove frame → the hand command written.
        glove_to_hand,
        /// Of that, edge receive → the frame in the robot's receive callback (the edge's work and the Zenoh hop;
        /// two clocks, meaningful where both agents share one, as in the demo).
        glove_to_robot,
        /// And the robot's receive callback → the hand command written (the robot's own work).
        robot_to_hand,
    }
}

stat_names! { values, value, f64,
    /// The robot agent's values.
    RobotValues {
        /// The largest penetration of an operator finger past the robot's (blocked) finger, ticks.
        max_penetration_ticks,
    }
}

stat_names! { counters, counter, u64,
    /// The robot agent's arm-loop counters (only with an arm).
    ArmCounters {
        /// Arm cycles run.
        arm_cycles,
        /// Cycles that started after their time.
        arm_late_cycles,
        /// Arm driver errors.
        arm_errors,
        /// IK solves.
        ik_solves,
        /// IK solves without a solution.
        ik_failures,
        /// Times the clutch engaged.
        clutch_engagements,
        /// Times the wrist pose was lost while engaged.
        pose_losses,
        /// Targets clamped to the workspace box.
        workspace_clamped,
        /// Arm commands clamped to the position limits.
        arm_position_clamped,
        /// Arm commands slowed to the velocity limits.
        arm_velocity_limited,
        /// Arm commands slowed to the acceleration limits.
        arm_acceleration_limited,
        /// Arm commands refused.
        arm_commands_refused,
        /// Wrist poses that did not decode.
        wrist_pose_decode_errors,
        /// Wrist poses rejected as impossible.
        wrist_poses_rejected,
        /// Replayed arm targets taken (replay mode).
        arm_replay_targets,
        /// Replayed arm targets ignored (outside replay mode, or malformed).
        arm_replay_ignored,
        /// Times the arm went into fault (teleoperation held).
        arm_faults,
    }
}

stat_names! { values, value, f64,
    /// The robot agent's arm-loop values (only with an arm, after at least one IK solve).
    ArmValues {
        /// IK solve time, median, µs.
        ik_solve_us_p50,
        /// IK solve time, 99th percentile, µs.
        ik_solve_us_p99,
        /// IK solve time, largest, µs.
        ik_solve_us_max,
        /// Distance between the tip's target and its measured position at each IK solve, median, mm.
        arm_tracking_error_mm_p50,
        /// The same, 99th percentile, mm.
        arm_tracking_error_mm_p99,
        /// The same, largest, mm.
        arm_tracking_error_mm_max,
    }
}

stat_names! { counters, counter, u64,
    /// A camera agent's counters (its health reports and stats).
    CameraCounters {
        /// Frames published.
        frames,
        /// Frames the device or its driver dropped (gaps in its frame counter, less the corrupted frames).
        device_drops,
        /// Frames the device marked as corrupted (not published).
        corrupted,
        /// Puts that failed.
        publish_errors,
    }
}

stat_names! { counters, counter, u64,
    /// The simulated glove's counters.
    SimGloveCounters {
        /// State frames sent.
        state_frames,
        /// Frames during which an actuator rendered force.
        engaged_frames,
        /// Bursts of garbage injected on the link.
        garbage_bursts,
        /// Host messages received.
        host_messages,
        /// Feedback messages received.
        feedback_messages,
        /// Host messages that did not decode.
        host_errors,
        /// Bytes dropped because the host did not read them.
        unread_drops,
        /// Loop deadlines missed.
        loop_overruns,
        /// 1 if the glove's loop ran under `SCHED_FIFO`, else 0.
        sched_fifo,
    }
}

stat_names! { counters, counter, u64,
    /// The recorder's counters.
    RecorderCounters {
        /// Messages written.
        recorded,
        /// Samples dropped because the queue was full.
        dropped,
        /// Samples received outside any episode.
        outside_episodes,
        /// Episodes finished.
        episodes,
        /// Sequence gaps over every finished episode's streams (samples lost before they reached the recorder).
        gaps,
    }
}

/// The recorder's note naming its last episode's file (or the dataset folder).
pub const RECORDING_NOTE: &str = "recording";

stat_names! { counters, counter, u64,
    /// The simulated tracker's counters.
    TrackerCounters {
        /// Poses published.
        poses,
        /// Poses published as not tracked.
        untracked,
    }
}

stat_names! { counters, counter, u64,
    /// The virtual servos' counters.
    SimServosCounters {
        /// Instructions received.
        instructions,
        /// Packets that did not decode.
        bad_packets,
        /// Status packets sent.
        replies,
    }
}

#[cfg(test)]
#[path = "contracts_tests.rs"]
mod tests;
