//! Messages published over Zenoh.
//!
//! Every network message begins with a [`Header`]: the source's sequence number and the capture time on the
//! source's clock. A recorder can therefore read the header of any of them with
//! [`crate::codec::decode_prefix`] without knowing the type. On the wire the sample's encoding is
//! `application/postcard;<type name>` (see [`NetMessage::ENCODING`]), which tells a subscriber the type.

use alloc::string::String;
use alloc::vec::Vec;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::glove::ACTUATOR_COUNT;
use crate::link::GloveState;

/// The prefix of the Zenoh encoding of every DEX-Mouse message; the type name follows after a `;`.
pub const ENCODING_PREFIX: &str = "application/postcard";

/// A message type published over Zenoh.
pub trait NetMessage: Serialize + DeserializeOwned {
    /// The type's name, as it appears in the sample's encoding and in recordings.
    const TYPE_NAME: &'static str;
    /// The sample encoding: [`ENCODING_PREFIX`], `;`, [`NetMessage::TYPE_NAME`].
    const ENCODING: &'static str;
    /// The message's header.
    fn header(&self) -> &Header;
}

macro_rules! net_message {
    ($ty:ident, $name:literal) => {
        impl NetMessage for $ty {
            const TYPE_NAME: &'static str = $name;
            const ENCODING: &'static str = concat!("application/postcard;", $name);
            fn header(&self) -> &Header {
                &self.header
            }
        }
    };
}

/// The start of every network message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    /// The publisher's sequence number for this stream, starting at 0; a gap means lost samples.
    pub seq: u64,
    /// When the data was captured, in nanoseconds since the Unix epoch on the source's clock.
    pub stamp_ns: u64,
}

/// A glove state frame as the edge agent received it. `header.stamp_ns` is the receive time at the edge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GloveSample {
    /// Sequence and receive time.
    pub header: Header,
    /// The glove that sent it.
    pub device_id: u32,
    /// The frame, as the glove sent it.
    pub state: GloveState,
}
net_message!(GloveSample, "dexmouse.GloveSample");

/// Force feedback for the glove: the robot's fingers in glove ticks. Published by the robot agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeedbackCommand {
    /// Sequence and the time the robot computed it.
    pub header: Header,
    /// The glove frame ([`GloveState::seq`]) this answers.
    pub glove_seq: u32,
    /// The edge's receive stamp of that glove frame ([`GloveSample`]'s `header.stamp_ns`).
    pub glove_stamp_ns: u64,
    /// Where each robot finger is in the glove's ticks; `None`: no finger maps to that actuator.
    pub robot_position_ticks: [Option<i32>; ACTUATOR_COUNT],
}
net_message!(FeedbackCommand, "dexmouse.FeedbackCommand");

/// The joint targets the robot agent sent to its hand for one glove frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandCommand {
    /// Sequence and the time the command was written to the hand.
    pub header: Header,
    /// The glove frame this was retargeted from.
    pub glove_seq: u32,
    /// The edge's receive stamp of that glove frame.
    pub glove_stamp_ns: u64,
    /// Joint targets in the profile's joint order, in radians, after safety limits.
    pub targets_rad: Vec<f32>,
}
net_message!(HandCommand, "dexmouse.HandCommand");

/// The measured state of the robot hand.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandState {
    /// Sequence and the time the hand was read.
    pub header: Header,
    /// Joint positions in the profile's joint order, in radians.
    pub positions_rad: Vec<f32>,
    /// Joint currents (the proprioceptive stand-in for torque), in mA.
    pub currents_ma: Vec<f32>,
    /// Measured contact forces in the profile's joint order, in N, where the hand senses force (the Inspire RH56);
    /// empty otherwise.
    pub forces_n: Vec<f32>,
    /// True while the agent holds the hand because the glove's stream went stale.
    pub holding: bool,
    /// Joints whose servo did not answer or reported an error in this reading; their positions are the last good
    /// ones.
    pub faults: Vec<JointFault>,
}

/// A joint the hand driver could not read.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct JointFault {
    /// The joint's index in the profile.
    pub joint: u16,
    /// The servo's bus id, where the hand has one.
    pub servo_id: Option<u8>,
    /// What went wrong.
    pub reason: String,
}
net_message!(HandState, "dexmouse.HandState");

/// The pose of the operator's wrist: a tracker (the VIVE Ultimate Tracker through `deploy/vive-bridge`, or the
/// simulated tracker of `dexmouse sim-tracker`), published by the `tracker` agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WristPose {
    /// Sequence and capture time on the tracker's clock.
    pub header: Header,
    /// The frame the pose is in (e.g. `vive_world`).
    pub frame_id: String,
    /// Which device measured it (e.g. `vive:LHR-1A2B3C4D`, `sim:circle`).
    pub source_id: String,
    /// Position, m.
    pub position_m: [f64; 3],
    /// Orientation as a unit quaternion x, y, z, w.
    pub orientation_xyzw: [f64; 4],
    /// False when the device reports the pose as not tracked (occluded, lost); consumers must not act on it.
    pub tracked: bool,
}
net_message!(WristPose, "dexmouse.WristPose");

/// One compressed camera frame, published by a `camera` agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// The agent's sequence (a gap: frames lost after the agent) and the capture time on the agent's clock. For a
    /// V4L2 camera that is the driver's timestamp (for UVC: when the driver began receiving the frame), brought from
    /// `CLOCK_MONOTONIC` to the Unix clock; no latency correction is applied (the agent's configuration carries one,
    /// which the recording keeps).
    pub header: Header,
    /// The camera's name (its frame id).
    pub camera: String,
    /// The compression (`jpeg`, `png`).
    pub format: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// When the agent received the frame from the device (dequeued it), ns since the Unix epoch on its clock.
    pub received_ns: u64,
    /// The device's own frame counter (V4L2's `sequence`): a gap is frames the device or its driver dropped.
    pub device_sequence: u64,
    /// The compressed image.
    pub data: Vec<u8>,
}
net_message!(CameraFrame, "dexmouse.CameraFrame");

/// The state of a link an agent depends on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum LinkState {
    /// Working.
    Up,
    /// Not connected; the agent is retrying.
    Down,
    /// Connected, but its data is stale (for example no feedback within the timeout).
    Stale,
}

/// What the robot-side agent drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Mode {
    /// The hand is strapped to the operator's forearm: the hand follows the glove, an arm (if any) holds.
    Attached,
    /// The hand is on the arm: the hand follows the glove and the arm follows the wrist pose, relative to the
    /// pose held when the mode was entered (the clutch).
    Teleop,
    /// Nothing follows: the hand holds its last targets, the arm decelerates to a stop and holds.
    Hold,
    /// The hand and the arm follow recorded commands ([`ReplayCommand`], from `dexmouse replay`) through their
    /// limits instead of the glove and the wrist, from where they are; each holds when its commands stop. The glove
    /// renders no force.
    Replay,
}

impl Mode {
    /// Every mode.
    pub const ALL: [Mode; 4] = [Mode::Attached, Mode::Teleop, Mode::Hold, Mode::Replay];

    /// The mode's name on the command line and in replies (`attached`, `teleop`, `hold`, `replay`).
    pub fn name(self) -> &'static str {
        match self {
            Mode::Attached => "attached",
            Mode::Teleop => "teleop",
            Mode::Hold => "hold",
            Mode::Replay => "replay",
        }
    }

    /// The mode named `name` (also accepts `teleoperation`).
    pub fn from_name(name: &str) -> Option<Mode> {
        match name {
            "attached" => Some(Mode::Attached),
            "teleop" | "teleoperation" => Some(Mode::Teleop),
            "hold" => Some(Mode::Hold),
            "replay" => Some(Mode::Replay),
            _ => None,
        }
    }
}

/// The robot agent's mode, published when it changes and once a second.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotMode {
    /// Sequence and the time of the report (for a change: the time it took effect).
    pub header: Header,
    /// The mode.
    pub mode: Mode,
    /// Why the agent is in it (`start`, `requested`, `pose lost`, ...).
    pub reason: String,
}
net_message!(RobotMode, "dexmouse.RobotMode");

/// One recorded command sent back to the robot by `dexmouse replay`: the hand's, or the arm's (the other empty).
/// The robot agent follows it in [`Mode::Replay`] only, through the hand's safety limits and the arm's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayCommand {
    /// Sequence and the time it was sent.
    pub header: Header,
    /// The recorded command's time, ns since the Unix epoch (the recording's publish time).
    pub recorded_ns: u64,
    /// Hand joint targets in the hand profile's joint order, in radians; empty in an arm command.
    pub targets_rad: Vec<f32>,
    /// Arm joint targets, base to tip, in radians; empty in a hand command.
    pub arm_targets_rad: Vec<f64>,
}
net_message!(ReplayCommand, "dexmouse.ReplayCommand");

/// The arm's state at the agent's state rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmState {
    /// Sequence and the time the arm was read.
    pub header: Header,
    /// The arm model (`gen3`, `fr5`, or the URDF's robot name).
    pub arm: String,
    /// The joints' names, base to tip (from the URDF).
    pub joint_names: Vec<String>,
    /// Measured joint positions, base to tip.
    pub positions_rad: Vec<f64>,
    /// Measured joint velocities.
    pub velocities_rad_s: Vec<f64>,
    /// The joint positions last commanded (after the interpolation and the limits): the action.
    pub commanded_rad: Vec<f64>,
    /// The tip's measured pose in the arm's base frame: position.
    pub tip_position_m: [f64; 3],
    /// The tip's measured orientation, x, y, z, w.
    pub tip_orientation_xyzw: [f64; 4],
    /// True while the teleoperation clutch is engaged (the arm follows the wrist pose).
    pub engaged: bool,
    /// Why the arm does not follow, if it does not (in fault, out of its servoing mode, its feedback missing);
    /// empty when all is well. Teleoperation holds while it is set.
    pub fault: String,
}
net_message!(ArmState, "dexmouse.ArmState");

/// An agent's health, published once a second on its own key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Health {
    /// Sequence and the time of the report.
    pub header: Header,
    /// The agent's role (`edge`, `robot`, `recorder`, ...).
    pub agent: String,
    /// The state of the agent's main link (serial port, hand, disk, ...).
    pub link: LinkState,
    /// Seconds since the agent started.
    pub uptime_s: f64,
    /// Monotonic counters: frames, errors, drops, by name.
    pub counters: Vec<(String, u64)>,
}
net_message!(Health, "dexmouse.Health");

/// A clock probe: sent as the payload of a query to an agent's clock key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockRequest {
    /// When the prober sent it, on the prober's clock (NTP's t1), ns since the Unix epoch.
    pub t1_ns: u64,
}

/// An agent's answer to a [`ClockRequest`]: NTP's four timestamps but the last, which the prober takes on receipt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClockReply {
    /// The request's t1, echoed.
    pub t1_ns: u64,
    /// When the agent received the request, on the agent's clock.
    pub t2_ns: u64,
    /// When the agent sent this reply, on the agent's clock.
    pub t3_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{decode, decode_prefix, encode_to_vec};

    #[test]
    fn the_header_of_any_message_reads_without_its_type() {
        let header = Header { seq: 41, stamp_ns: 1_700_000_000_123_456_789 };
        let msg = HandCommand { header, glove_seq: 9, glove_stamp_ns: 5, targets_rad: alloc::vec![0.5; 16] };
        let bytes = encode_to_vec(&msg);
        let (h, _) = decode_prefix::<Header>(&bytes).unwrap();
        assert_eq!(h, header);
        assert_eq!(decode::<HandCommand>(&bytes).unwrap(), msg);
        assert!(decode::<HandCommand>(&bytes[..bytes.len() - 1]).is_err());
        assert_eq!(HandCommand::ENCODING, "application/postcard;dexmouse.HandCommand");
    }
}
