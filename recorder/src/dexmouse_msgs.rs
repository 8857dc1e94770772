//! The recorder's own ROS 2 types beyond [`crate::ros2`]: agent health, the clock estimates it makes, the robot's
//! mode, and each camera frame's timing.

use std::sync::LazyLock;

use dexmouse_net::clock::ClockEstimate;
use dexmouse_protocol::net::{CameraFrame, Header, Health, LinkState, RobotMode};

use crate::ros2::{CdrWriter, FORCE_FEEDBACK, write_header};

/// A schema whose text is built once at start-up (its dependencies are those of every type with a header).
pub struct OwnedSchema {
    /// The type's name.
    pub name: &'static str,
    /// The ros2msg text with its dependencies.
    pub text: LazyLock<String>,
}

/// `type` text followed by the `std_msgs/Header` dependencies, as in every schema of [`crate::ros2`].
fn with_header_deps(own: &str) -> String {
    let deps = FORCE_FEEDBACK.text.find("\n=====").map_or("", |i| &FORCE_FEEDBACK.text[i..]);
    format!("{own}{deps}")
}

/// `dexmouse_msgs/msg/Health`: an agent's once-a-second report.
pub static HEALTH: OwnedSchema = OwnedSchema {
    name: "dexmouse_msgs/msg/Health",
    text: LazyLock::new(|| {
        with_header_deps(
            "# An agent's health, published once a second on dexmouse/<rig>/health/<agent>.
std_msgs/Header header
uint64 stream_seq
string agent
# 0 up, 1 down (retrying), 2 connected but stale.
uint8 link
float64 uptime_s
# Monotonic counters, by name.
string[] counter_names
uint64[] counter_values
",
        )
    }),
};

/// `dexmouse_msgs/msg/ClockEstimate`: one estimate of an agent's clock against the recorder's.
pub static CLOCK_ESTIMATE: OwnedSchema = OwnedSchema {
    name: "dexmouse_msgs/msg/ClockEstimate",
    text: LazyLock::new(|| {
        with_header_deps(
            "# The recorder's estimate of an agent's clock (NTP's four timestamps, best round trip of several).
# stamp: when the estimate was made, on the recorder's clock.
std_msgs/Header header
string agent
# The agent's clock minus the recorder's, ns. Publish times of the agent's streams are corrected by it.
int64 offset_ns
# The probe's round trip, ns: the estimate's error is at most half of it.
uint64 rtt_ns
",
        )
    }),
};

/// `dexmouse_msgs/msg/RobotMode`: the robot agent's mode (attached, teleop, hold).
pub static ROBOT_MODE: OwnedSchema = OwnedSchema {
    name: "dexmouse_msgs/msg/RobotMode",
    text: LazyLock::new(|| {
        with_header_deps(
            "# The robot agent's mode, published on change and once a second on dexmouse/<rig>/robot/mode.
std_msgs/Header header
# attached (the hand follows the glove), teleop (and the arm follows the wrist), hold (nothing follows).
string mode
# Why: start, requested, ...
string reason
",
        )
    }),
};

/// `dexmouse_msgs/msg/CameraFrameTiming`: what a camera frame's `CompressedImage` has no field for, on the
/// image's topic plus `/timing`.
pub static CAMERA_FRAME_TIMING: OwnedSchema = OwnedSchema {
    name: "dexmouse_msgs/msg/CameraFrameTiming",
    text: LazyLock::new(|| {
        with_header_deps(
            "# A camera frame's times and counters, beside its sensor_msgs/CompressedImage on <topic>/timing.
# stamp: the capture time, as the image's (for a V4L2 camera: the driver's timestamp; no latency correction).
std_msgs/Header header
# The camera agent's sequence number (a gap: frames lost after the agent).
uint64 seq
# When the camera agent received the frame from the device, ns since the Unix epoch on the agent's clock.
uint64 received_ns
# The device's own frame counter (V4L2 sequence): a gap is frames the device or its driver dropped.
uint64 device_sequence
uint32 width
uint32 height
",
        )
    }),
};

/// Encodes a camera frame's timing as [`CAMERA_FRAME_TIMING`].
pub fn camera_frame_timing(f: &CameraFrame) -> Vec<u8> {
    let mut w = CdrWriter::new();
    write_header(&mut w, &f.header, &f.camera);
    w.u64(f.header.seq);
    w.u64(f.received_ns);
    w.u64(f.device_sequence);
    w.u32(f.width);
    w.u32(f.height);
    w.finish()
}

/// Encodes a [`RobotMode`] as [`ROBOT_MODE`].
pub fn robot_mode(m: &RobotMode) -> Vec<u8> {
    let mut w = CdrWriter::new();
    write_header(&mut w, &m.header, "");
    w.string(m.mode.name());
    w.string(&m.reason);
    w.finish()
}

/// Encodes a [`Health`] as [`HEALTH`].
pub fn health(h: &Health) -> Vec<u8> {
    let mut w = CdrWriter::new();
    write_header(&mut w, &h.header, "");
    w.u64(h.header.seq);
    w.string(&h.agent);
    w.u8(match h.link {
        LinkState::Up => 0,
        LinkState::Down => 1,
        LinkState::Stale => 2,
    });
    w.f64(h.uptime_s);
    let names: Vec<&str> = h.counters.iter().map(|(k, _)| k.as_str()).collect();
    w.string_sequence(&names);
    w.sequence(&h.counters, |w, (_, v)| w.u64(*v));
    w.finish()
}

/// Encodes a clock estimate of `agent` as [`CLOCK_ESTIMATE`].
pub fn clock_estimate(agent: &str, e: &ClockEstimate) -> Vec<u8> {
    let mut w = CdrWriter::new();
    write_header(&mut w, &Header { seq: 0, stamp_ns: e.at_ns }, "");
    w.string(agent);
    w.i64(e.offset_ns);
    w.u64(e.rtt_ns);
    w.finish()
}
