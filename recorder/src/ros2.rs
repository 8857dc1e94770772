//! ROS 2 encodings of DEX-Mouse messages, for recordings that ROS 2 tools and Foxglove read natively.
//!
//! Sans-io: every function returns the bytes of one message (CDR, with its 4-byte encapsulation header), ready
//! to write to an MCAP channel whose message encoding is [`MESSAGE_ENCODING`] (`cdr`), with a schema of encoding
//! [`SCHEMA_ENCODING`] (`ros2msg`) named [`Ros2Schema::name`] with data [`Ros2Schema::text`].
//!
//! # Schemas
//! Each [`Ros2Schema::text`] is the type's `.msg` text followed by the texts of its dependencies, exactly as
//! rosbag2 concatenates them: depth first, each dependency's dependencies in sorted order, each type once, every
//! dependency introduced by a line of 80 `=`, a line `MSG: pkg/Type`, then its text. The standard types' texts
//! are those of ROS 2 Jazzy. [`GLOVE_STATE`] and [`FORCE_FEEDBACK`] are our own types, `dexmouse_msgs/msg/*`.
//!
//! # Headers
//! A `std_msgs/Header` has no sequence number: its stamp is our [`Header::stamp_ns`] split into seconds and
//! nanoseconds (see [`ros_time`]); our own types carry [`Header::seq`] as `stream_seq`, the standard types rely on
//! the MCAP message's sequence for it.

use dexmouse_protocol::glove::{ACTUATOR_COUNT, CHANNEL_COUNT, GloveChannel, RAD_PER_TICK};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample, HandCommand, HandState, Header};

/// The MCAP message encoding of every message this module writes.
pub const MESSAGE_ENCODING: &str = "cdr";
/// The MCAP schema encoding of every [`Ros2Schema`].
pub const SCHEMA_ENCODING: &str = "ros2msg";

/// A ROS 2 message type with its schema, as MCAP needs it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ros2Schema {
    /// The type's full name, e.g. `sensor_msgs/msg/JointState` (the MCAP schema name).
    pub name: &'static str,
    /// The `.msg` text of the type followed by its dependencies (the MCAP schema data, encoding `ros2msg`).
    pub text: &'static str,
}

// The separator rosbag2 writes before every dependency (80 `=`), then `MSG: pkg/Type`.
macro_rules! dep {
    ($name:literal) => {
        concat!(
            "\n",
            "================================================================================\n",
            "MSG: ",
            $name,
            "\n"
        )
    };
}

macro_rules! time_msg {
    () => {
        "# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9).
uint32 nanosec
"
    };
}

macro_rules! header_msg {
    () => {
        "# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
"
    };
}

// `std_msgs/Header` and its dependency, as they follow a type whose only other dependencies sort before it.
macro_rules! header_deps {
    () => {
        concat!(dep!("std_msgs/Header"), header_msg!(), dep!("builtin_interfaces/Time"), time_msg!())
    };
}

/// `sensor_msgs/msg/JointState`: joint names with positions, velocities and efforts.
pub const JOINT_STATE: Ros2Schema = Ros2Schema {
    name: "sensor_msgs/msg/JointState",
    text: concat!(
        "# This is a message that holds data to describe the state of a set of torque controlled joints.
#
# The state of each joint (revolute or prismatic) is defined by:
#  * the position of the joint (rad or m),
#  * the velocity of the joint (rad/s or m/s) and
#  * the effort that is applied in the joint (Nm or N).
#
# Each joint is uniquely identified by its name
# The header specifies the time at which the joint states were recorded. All the joint states
# in one message have to be recorded at the same time.
#
# This message consists of a multiple arrays, one for each part of the joint state.
# The goal is to make each of the fields optional. When e.g. your joints have no
# effort associated with them, you can leave the effort array empty.
#
# All arrays in this message should have the same size, or be empty.
# This is the only way to uniquely associate the joint name with the correct
# states.

std_msgs/Header header

string[] name
float64[] position
float64[] velocity
float64[] effort
",
        header_deps!()
    ),
};

/// `geometry_msgs/msg/PoseStamped`: a position and orientation in a frame.
pub const POSE_STAMPED: Ros2Schema = Ros2Schema {
    name: "geometry_msgs/msg/PoseStamped",
    text: concat!(
        "# A Pose with reference coordinate frame and timestamp

std_msgs/Header header
Pose pose
",
        dep!("geometry_msgs/Pose"),
        "# A representation of pose in free space, composed of position and orientation.

Point position
Quaternion orientation
",
        dep!("geometry_msgs/Point"),
        "# This contains the position of a point in free space
float64 x
float64 y
float64 z
",
        dep!("geometry_msgs/Quaternion"),
        "# This represents an orientation in free space in quaternion form.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
",
        header_deps!()
    ),
};

/// `sensor_msgs/msg/CompressedImage`: an encoded image (JPEG, PNG, ...) with its format.
pub const COMPRESSED_IMAGE: Ros2Schema = Ros2Schema {
    name: "sensor_msgs/msg/CompressedImage",
    text: concat!(
        "# This message contains a compressed image.

std_msgs/Header header # Header timestamp should be acquisition time of image
                             # Header frame_id should be optical frame of camera
                             # origin of frame should be optical center of cameara
                             # +x should point to the right in the image
                             # +y should point down in the image
                             # +z should point into to plane of the image

string format                # Specifies the format of the data
                             # Acceptable values differ by the image transport used:
                             # - compressed_image_transport:
                             #     ORIG_PIXFMT; CODEC compressed [COMPRESSED_PIXFMT]
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #   - CODEC is one of [jpeg, png, tiff]
                             #   - COMPRESSED_PIXFMT is only appended for color images
                             #     and is the pixel format used by the compression
                             #     algorithm. Valid values for jpeg encoding are:
                             #     [bgr8, rgb8]. Valid values for png encoding are:
                             #     [bgr8, rgb8, bgr16, rgb16].
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as bgr8 or mono8
                             #   jpeg image (depending on the number of channels).
                             # - compressed_depth_image_transport:
                             #     ORIG_PIXFMT; compressedDepth CODEC
                             #   where:
                             #   - ORIG_PIXFMT is pixel format of the raw image, i.e.
                             #     the content of sensor_msgs/Image/encoding with
                             #     values from include/sensor_msgs/image_encodings.h
                             #     It is usually one of [16UC1, 32FC1].
                             #   - CODEC is one of [png, rvl]
                             #   If the field is empty or does not correspond to the
                             #   above pattern, the image is treated as png image.
                             # - Other image transports can store whatever values they
                             #   need for successful decoding of the image. Refer to
                             #   documentation of the other transports for details.

uint8[] data                 # Compressed image buffer
",
        header_deps!()
    ),
};

/// `dexmouse_msgs/msg/GloveState`: every field of a [`GloveSample`] and its [`GloveState`].
///
/// [`GloveState`]: dexmouse_protocol::link::GloveState
pub const GLOVE_STATE: Ros2Schema = Ros2Schema {
    name: "dexmouse_msgs/msg/GloveState",
    text: concat!(
        "# One control cycle of a DEX-Mouse glove, as the edge agent received it.
# Arrays of 5 are per actuator, in the order index, middle, ring, little, thumb_flexion.

# stamp: when the edge received the frame; frame_id: empty.
std_msgs/Header header
# The edge's sequence number for this stream, from 0; a gap means lost samples.
uint64 stream_seq
# The glove that sent the frame.
uint32 device_id
# The glove's cycle counter; a gap means lost frames.
uint32 seq
# The glove's clock at the start of the cycle, in microseconds since it booted.
uint64 glove_time_us
# Operator finger positions (actuator present position), 4096 ticks per turn, growing toward extension.
int32[5] position_ticks
# Operator finger velocities, in ticks per second.
int32[5] velocity_ticks_per_s
# Actuator present current, in mA.
int16[5] current_ma
# The feedback current commanded this cycle (the Goal Current written), in mA; zero when no force.
uint16[5] goal_current_ma
# How far the operator's finger is past the robot's (q_robot - q_operator), in ticks; zero without feedback.
int32[5] penetration_ticks
# The thumb abduction encoder's raw 12-bit reading, in ticks.
uint16 thumb_abduction_raw_ticks
# The thumb abduction angle, unwrapped and EMA-filtered, in ticks.
float32 thumb_abduction_ticks
# Sequence number of the last feedback applied (0 before any).
uint32 feedback_seq
# Bit i set: actuator i rendered force this cycle.
uint8 feedback_engaged_mask
# True when the host's feedback timed out or was released: no force is rendered.
bool feedback_stale
# The thumb abduction encoder (AS5600): no magnet detected; magnet too weak (too far); too strong (too close); the
# encoder did not answer this cycle. While the magnet is missing or the read failed, the angle holds its last value.
bool encoder_magnet_missing
bool encoder_magnet_too_weak
bool encoder_magnet_too_strong
bool encoder_read_failed
# The control loop's timing over its last complete window (one second): the largest and the RMS deviation of a
# period from the nominal period, and the longest cycle (start to end of its work), in microseconds.
uint32 loop_period_jitter_max_us
uint32 loop_period_jitter_rms_us
uint32 loop_busy_max_us
# Deadlines the loop missed since the glove booted (wraps around).
uint32 loop_overruns
",
        header_deps!()
    ),
};

/// `dexmouse_msgs/msg/ForceFeedback`: every field of a [`FeedbackCommand`].
pub const FORCE_FEEDBACK: Ros2Schema = Ros2Schema {
    name: "dexmouse_msgs/msg/ForceFeedback",
    text: concat!(
        "# Force feedback for a DEX-Mouse glove: the robot's fingers in glove ticks, published by the robot agent.
# Arrays of 5 are per actuator, in the order index, middle, ring, little, thumb_flexion.

# stamp: when the robot computed the feedback; frame_id: empty.
std_msgs/Header header
# The robot agent's sequence number for this stream, from 0; a gap means lost samples.
uint64 stream_seq
# The glove frame (GloveState seq) this answers.
uint32 glove_seq
# The edge's receive stamp of that glove frame, in nanoseconds since the Unix epoch.
uint64 glove_stamp_ns
# False: no robot finger maps to that actuator, which renders no force (its robot_position_ticks is 0).
bool[5] has_robot_position
# Where each robot finger is, in the glove's ticks; meaningful where has_robot_position is true.
int32[5] robot_position_ticks
",
        header_deps!()
    ),
};

/// Every schema of this module.
pub const SCHEMAS: [Ros2Schema; 5] = [JOINT_STATE, POSE_STAMPED, COMPRESSED_IMAGE, GLOVE_STATE, FORCE_FEEDBACK];

/// A little-endian CDR writer (encapsulation header 00 01 00 00; primitives aligned to their size relative to the
/// start of the payload after the 4-byte header; strings: uint32 length including the NUL terminator, bytes, NUL;
/// sequences: uint32 count then elements; fixed arrays: elements only).
///
/// Nothing here panics: a sequence longer than `u32::MAX` elements (or a string of more bytes) is cut to what its
/// count can say, so the bytes always decode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

// Writers of the fixed-size primitives: aligned to their size, little-endian.
macro_rules! primitives {
    ($($(#[$doc:meta])* $name:ident: $ty:ty;)*) => {$(
        $(#[$doc])*
        pub fn $name(&mut self, value: $ty) {
            self.align(core::mem::size_of::<$ty>());
            self.buf.extend_from_slice(&value.to_le_bytes());
        }
    )*};
}

impl CdrWriter {
    /// The encapsulation header: representation CDR_LE, options 0.
    pub const ENCAPSULATION: [u8; 4] = [0x00, 0x01, 0x00, 0x00];
    const HEADER_LEN: usize = Self::ENCAPSULATION.len();

    /// A writer holding only the encapsulation header.
    pub fn new() -> Self {
        Self::with_capacity(0)
    }

    /// A writer with room for `payload_bytes` after the header (a hint, at most 64 MiB; the buffer grows as needed).
    pub fn with_capacity(payload_bytes: usize) -> Self {
        let mut buf = Vec::with_capacity(payload_bytes.min(64 << 20) + Self::HEADER_LEN);
        buf.extend_from_slice(&Self::ENCAPSULATION);
        Self { buf }
    }

    /// Bytes written after the encapsulation header (the offset alignment is relative to).
    pub fn payload_len(&self) -> usize {
        self.buf.len().saturating_sub(Self::HEADER_LEN)
    }

    /// Pads with zeros until the payload length is a multiple of `size_bytes` (1, 2, 4 or 8).
    pub fn align(&mut self, size_bytes: usize) {
        if size_bytes > 1 {
            let pad = (size_bytes - self.payload_len() % size_bytes) % size_bytes;
            self.buf.resize(self.buf.len() + pad, 0);
        }
    }

    primitives! {
        /// An `int8`.
        i8: i8;
        /// A `uint8` (also `byte` and `char`).
        u8: u8;
        /// An `int16`.
        i16: i16;
        /// A `uint16`.
        u16: u16;
        /// An `int32`.
        i32: i32;
        /// A `uint32`.
        u32: u32;
        /// An `int64`.
        i64: i64;
        /// A `uint64`.
        u64: u64;
        /// A `float32`.
        f32: f32;
        /// A `float64`.
        f64: f64;
    }

    /// A `bool`: one byte, 0 or 1.
    pub fn bool(&mut self, value: bool) {
        self.u8(u8::from(value));
    }

    /// A `string`: its length including the NUL terminator (uint32), its UTF-8 bytes, a NUL.
    pub fn string(&mut self, value: &str) {
        let bytes = value.as_bytes();
        let n = bytes.len().min(u32::MAX as usize - 1);
        self.u32(n as u32 + 1);
        self.buf.extend_from_slice(&bytes[..n]);
        self.buf.push(0);
    }

    /// A sequence's element count (uint32); returns how many elements that count says (`count`, or `u32::MAX`
    /// if `count` is larger): write exactly that many after it.
    pub fn sequence_len(&mut self, count: usize) -> usize {
        let n = count.min(u32::MAX as usize);
        self.u32(n as u32);
        n
    }

    /// A sequence (`T[]`): the count, then each element written by `write`.
    pub fn sequence<T>(&mut self, items: &[T], mut write: impl FnMut(&mut Self, &T)) {
        let n = self.sequence_len(items.len());
        for item in items.iter().take(n) {
            write(self, item);
        }
    }

    /// A `float64[]`.
    pub fn f64_sequence(&mut self, values: &[f64]) {
        self.sequence(values, |w, &v| w.f64(v));
    }

    /// A `string[]`.
    pub fn string_sequence(&mut self, values: &[&str]) {
        self.sequence(values, |w, v| w.string(v));
    }

    /// A `uint8[]` (or `byte[]`): the count, then the bytes as they are.
    pub fn byte_sequence(&mut self, bytes: &[u8]) {
        let n = self.sequence_len(bytes.len());
        self.buf.extend_from_slice(&bytes[..n]);
    }

    /// The message: header and payload.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// A `builtin_interfaces/Time` (seconds, nanoseconds) from ns since the Unix epoch. Its seconds are an int32:
/// stamps after 2038-01-19T03:14:07Z saturate to the last representable instant (`i32::MAX` s, 999 999 999 ns).
pub fn ros_time(stamp_ns: u64) -> (i32, u32) {
    let (sec, nanosec) = (stamp_ns / 1_000_000_000, (stamp_ns % 1_000_000_000) as u32);
    match i32::try_from(sec) {
        Ok(sec) => (sec, nanosec),
        Err(_) => (i32::MAX, 999_999_999),
    }
}

/// Writes a `std_msgs/Header` from our [`Header`]: stamp = [`Header::stamp_ns`] split by [`ros_time`], then
/// `frame_id`. ([`Header::seq`] has no place in it.)
pub fn write_header(w: &mut CdrWriter, header: &Header, frame_id: &str) {
    let (sec, nanosec) = ros_time(header.stamp_ns);
    w.i32(sec);
    w.u32(nanosec);
    w.string(frame_id);
}

/// A `sensor_msgs/msg/JointState` ([`JOINT_STATE`]); every array is written as given (ROS expects them to be as
/// long as `names`, or empty).
pub fn joint_state(
    header: &Header,
    frame_id: &str,
    names: &[&str],
    position_rad: &[f64],
    velocity: &[f64],
    effort: &[f64],
) -> Vec<u8> {
    let strings = names.iter().fold(frame_id.len(), |n, name| n.saturating_add(name.len() + 8));
    let floats = position_rad.len().saturating_add(velocity.len()).saturating_add(effort.len()).saturating_mul(8);
    let mut w = CdrWriter::with_capacity(strings.saturating_add(floats).saturating_add(32));
    write_header(&mut w, header, frame_id);
    w.string_sequence(names);
    w.f64_sequence(position_rad);
    w.f64_sequence(velocity);
    w.f64_sequence(effort);
    w.finish()
}

/// A `geometry_msgs/msg/PoseStamped` ([`POSE_STAMPED`]): position in m, orientation as a quaternion x, y, z, w.
pub fn pose_stamped(header: &Header, frame_id: &str, position_m: [f64; 3], orientation_xyzw: [f64; 4]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(frame_id.len() + 80);
    write_header(&mut w, header, frame_id);
    for v in position_m.into_iter().chain(orientation_xyzw) {
        w.f64(v);
    }
    w.finish()
}

/// A `sensor_msgs/msg/CompressedImage` ([`COMPRESSED_IMAGE`]): `format` (e.g. `jpeg`, `png`) and the encoded
/// image.
pub fn compressed_image(header: &Header, frame_id: &str, format: &str, data: &[u8]) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(
        frame_id.len().saturating_add(format.len()).saturating_add(data.len()).saturating_add(24),
    );
    write_header(&mut w, header, frame_id);
    w.string(format);
    w.byte_sequence(data);
    w.finish()
}

/// A `dexmouse_msgs/msg/GloveState` ([`GLOVE_STATE`]) with every field of `sample`; stamp = the edge's receive
/// time, frame_id empty.
pub fn glove_state(sample: &GloveSample) -> Vec<u8> {
    let s = &sample.state;
    let mut w = CdrWriter::with_capacity(128);
    write_header(&mut w, &sample.header, "");
    w.u64(sample.header.seq);
    w.u32(sample.device_id);
    w.u32(s.seq);
    w.u64(s.glove_time_us);
    s.position_ticks.iter().for_each(|&v| w.i32(v));
    s.velocity_ticks_per_s.iter().for_each(|&v| w.i32(v));
    s.current_ma.iter().for_each(|&v| w.i16(v));
    s.goal_current_ma.iter().for_each(|&v| w.u16(v));
    s.penetration_ticks.iter().for_each(|&v| w.i32(v));
    w.u16(s.thumb_abduction_raw_ticks);
    w.f32(s.thumb_abduction_ticks);
    w.u32(s.feedback_seq);
    w.u8(s.feedback.engaged_mask);
    w.bool(s.feedback.stale);
    w.bool(s.encoder.magnet_missing);
    w.bool(s.encoder.magnet_too_weak);
    w.bool(s.encoder.magnet_too_strong);
    w.bool(s.encoder.read_failed);
    w.u32(s.timing.period_jitter_max_us);
    w.u32(s.timing.period_jitter_rms_us);
    w.u32(s.timing.busy_max_us);
    w.u32(s.timing.overruns);
    w.finish()
}

/// A `dexmouse_msgs/msg/ForceFeedback` ([`FORCE_FEEDBACK`]) with every field of `cmd`; an actuator no robot finger
/// maps to has `has_robot_position` false and position 0. Stamp = when the robot computed it, frame_id empty.
pub fn force_feedback(cmd: &FeedbackCommand) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(64);
    write_header(&mut w, &cmd.header, "");
    w.u64(cmd.header.seq);
    w.u32(cmd.glove_seq);
    w.u64(cmd.glove_stamp_ns);
    cmd.robot_position_ticks.iter().for_each(|p| w.bool(p.is_some()));
    cmd.robot_position_ticks.iter().for_each(|p| w.i32(p.unwrap_or(0)));
    w.finish()
}

/// The glove's six channels as a JointState (names = channel names, positions in radians from ticks via
/// RAD_PER_TICK, effort = present current in mA for the 5 actuated channels and 0 for thumb abduction).
///
/// Positions are the actuators' `position_ticks` and the filtered, unwrapped `thumb_abduction_ticks`, in the
/// glove's orientation (growing toward extension). Velocity is left empty (the abduction channel has none; the
/// [`glove_state`] message carries the actuators'). Stamp = the edge's receive time, frame_id empty.
pub fn glove_joint_state(sample: &GloveSample) -> Vec<u8> {
    let rad_per_tick = f64::from(RAD_PER_TICK);
    let s = &sample.state;
    let names = GloveChannel::ALL.map(GloveChannel::name);
    let mut position_rad = [0.0; CHANNEL_COUNT];
    let mut effort_ma = [0.0; CHANNEL_COUNT];
    for i in 0..ACTUATOR_COUNT {
        position_rad[i] = f64::from(s.position_ticks[i]) * rad_per_tick;
        effort_ma[i] = f64::from(s.current_ma[i]);
    }
    position_rad[GloveChannel::ThumbAbduction.index()] = f64::from(s.thumb_abduction_ticks) * rad_per_tick;
    joint_state(&sample.header, "", &names, &position_rad, &[], &effort_ma)
}

/// A hand's state as a JointState with the profile's joint names (position rad, effort = current mA).
///
/// Velocity is empty; `holding` and `faults` have no place in a JointState. Stamp = when the hand was read,
/// frame_id empty.
pub fn hand_joint_state(state: &HandState, names: &[&str]) -> Vec<u8> {
    let position_rad: Vec<f64> = state.positions_rad.iter().map(|&v| f64::from(v)).collect();
    let effort_ma: Vec<f64> = state.currents_ma.iter().map(|&v| f64::from(v)).collect();
    joint_state(&state.header, "", names, &position_rad, &[], &effort_ma)
}

/// A hand's measured forces as a JointState with the profile's joint names: effort = force in N, position and
/// velocity empty. Stamp = when the hand was read. Only for a hand that senses force (a non-empty `forces_n`).
pub fn hand_force_joint_state(state: &HandState, names: &[&str]) -> Vec<u8> {
    let force_n: Vec<f64> = state.forces_n.iter().map(|&v| f64::from(v)).collect();
    joint_state(&state.header, "", names, &[], &[], &force_n)
}

/// A hand command as a JointState with the profile's joint names: position = the joint targets in rad, velocity
/// and effort empty. Stamp = when the command was written to the hand, frame_id empty.
pub fn hand_command_joint_state(cmd: &HandCommand, names: &[&str]) -> Vec<u8> {
    let target_rad: Vec<f64> = cmd.targets_rad.iter().map(|&v| f64::from(v)).collect();
    joint_state(&cmd.header, "", names, &target_rad, &[], &[])
}

#[cfg(test)]
#[path = "ros2_tests.rs"]
mod tests;
