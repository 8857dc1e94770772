//! Messages of the glove ⇄ laptop serial link.
//!
//! # Handshake
//! The host sends [`HostMessage::Hello`] with its protocol version. The glove answers [`GloveMessage::Hello`] with
//! its [`DeviceInfo`] and starts streaming [`GloveMessage::State`] at its loop rate, or, if the versions differ,
//! answers [`GloveMessage::Refused`] naming both and streams nothing. The host checks the version in the reply as
//! well. Either side may repeat the handshake at any time (the host does after every reconnect).
//!
//! # Feedback
//! The host sends [`HostMessage::Feedback`] with the robot's finger positions in glove ticks. If none arrives for
//! the glove's feedback timeout, or the host sends [`HostMessage::Release`], the glove renders no force.

use serde::{Deserialize, Serialize};

use crate::glove::ACTUATOR_COUNT;

/// Who the glove is, reported in the handshake.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeviceInfo {
    /// The glove's unique id (the STM32's UID folded to 32 bits; chosen freely by the simulator).
    pub device_id: u32,
    /// Firmware version as major, minor, patch.
    pub firmware_version: [u8; 3],
    /// The protocol version the firmware speaks.
    pub protocol_version: u16,
    /// The control loop rate.
    pub loop_rate_hz: u16,
}

/// A message from the glove to the host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum GloveMessage {
    /// Handshake accepted: who the glove is. Layout frozen across protocol versions.
    Hello(DeviceInfo),
    /// Handshake refused because the protocol versions differ. Layout frozen across protocol versions.
    Refused {
        /// The glove's protocol version.
        glove_protocol_version: u16,
        /// The version the host announced.
        host_protocol_version: u16,
    },
    /// One control cycle's state.
    State(GloveState),
}

/// A message from the host to the glove.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum HostMessage {
    /// Start (or restart) the session. Layout frozen across protocol versions.
    Hello {
        /// The host's protocol version.
        protocol_version: u16,
    },
    /// Where the robot's fingers are, so the glove can render contact.
    Feedback(ForceFeedback),
    /// Render no force until the next feedback.
    Release,
}

/// The state of the glove after one control cycle.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GloveState {
    /// Cycle counter, incremented every state frame; gaps mean lost frames.
    pub seq: u32,
    /// The glove's clock at the start of the cycle, in microseconds since it booted.
    pub glove_time_us: u64,
    /// Operator finger positions (actuator present position), in ticks, index order of
    /// [`crate::glove::GloveChannel`].
    pub position_ticks: [i32; ACTUATOR_COUNT],
    /// Operator finger velocities from successive positions, in ticks per second.
    pub velocity_ticks_per_s: [i32; ACTUATOR_COUNT],
    /// Actuator present current, in mA (XL330 units of ~1 mA, measured at the supply).
    pub current_ma: [i16; ACTUATOR_COUNT],
    /// The feedback current commanded this cycle (the Goal Current written), in mA; zero when no force.
    pub goal_current_ma: [u16; ACTUATOR_COUNT],
    /// How far the operator's finger is past the robot's, `q_robot − q_operator`, in ticks; zero without feedback.
    pub penetration_ticks: [i32; ACTUATOR_COUNT],
    /// The thumb abduction encoder's raw 12-bit reading.
    pub thumb_abduction_raw_ticks: u16,
    /// The thumb abduction angle, unwrapped and EMA-filtered, in ticks.
    pub thumb_abduction_ticks: f32,
    /// Sequence number of the last feedback applied (0 before any).
    pub feedback_seq: u32,
    /// Feedback state: see [`FeedbackFlags`].
    pub feedback: FeedbackFlags,
    /// The thumb abduction encoder's health this cycle: see [`EncoderStatus`].
    pub encoder: EncoderStatus,
    /// The control loop's own timing: see [`LoopTiming`].
    pub timing: LoopTiming,
}

/// What the glove's feedback is doing.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FeedbackFlags {
    /// Bit `i` set: actuator `i` rendered force this cycle.
    pub engaged_mask: u8,
    /// The host's feedback timed out (or was released): no force is rendered.
    pub stale: bool,
}

/// The thumb abduction encoder's health (the AS5600's STATUS register and the read itself). All `false` is a
/// healthy encoder. While [`EncoderStatus::magnet_missing`] or [`EncoderStatus::read_failed`] is set, the glove holds
/// the last good angle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EncoderStatus {
    /// No magnet detected (STATUS bit MD clear): the raw angle is meaningless.
    pub magnet_missing: bool,
    /// The magnet is too weak, too far from the chip (STATUS bit ML: the AGC is at its maximum gain).
    pub magnet_too_weak: bool,
    /// The magnet is too strong, too close to the chip (STATUS bit MH: the AGC is at its minimum gain).
    pub magnet_too_strong: bool,
    /// The encoder did not answer on its bus this cycle.
    pub read_failed: bool,
}

impl EncoderStatus {
    /// True when the magnet is detected within range and the read succeeded.
    pub const fn is_healthy(&self) -> bool {
        !(self.magnet_missing || self.magnet_too_weak || self.magnet_too_strong || self.read_failed)
    }

    /// True when this cycle's raw angle can be used (the read succeeded and a magnet is there, even if out of its
    /// ideal range).
    pub const fn angle_valid(&self) -> bool {
        !(self.magnet_missing || self.read_failed)
    }
}

/// The control loop's own timing, measured by the glove on its clock.
///
/// The period statistics cover the last complete window (one second of cycles at the loop rate; the current window
/// until the first one completes): the deviation of each period, start to start, from the nominal period.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LoopTiming {
    /// The largest deviation of a period from the nominal period in the window, in µs.
    pub period_jitter_max_us: u32,
    /// The RMS deviation of the periods from the nominal period in the window, in µs.
    pub period_jitter_rms_us: u32,
    /// The longest cycle in the window, start to end of its work, in µs (the budget is the nominal period).
    pub busy_max_us: u32,
    /// Deadlines missed since boot: a cycle whose work ran past the next cycle's start time skips that start (and
    /// any after it) and counts each one here. Wraps around.
    pub overruns: u32,
}

/// The robot's finger positions in glove coordinates, for force rendering.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ForceFeedback {
    /// The host's feedback counter.
    pub seq: u32,
    /// The glove state the robot answered (its [`GloveState::seq`]), to measure the force loop.
    pub glove_seq: u32,
    /// Where each robot finger is, in the glove's ticks; `None` renders no force on that actuator.
    pub robot_position_ticks: [Option<i32>; ACTUATOR_COUNT],
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::{decode, encode};
    use crate::frame::MAX_PAYLOAD;

    fn full_state() -> GloveState {
        GloveState {
            seq: u32::MAX,
            glove_time_us: u64::MAX,
            position_ticks: [i32::MIN; ACTUATOR_COUNT],
            velocity_ticks_per_s: [i32::MAX; ACTUATOR_COUNT],
            current_ma: [i16::MIN; ACTUATOR_COUNT],
            goal_current_ma: [u16::MAX; ACTUATOR_COUNT],
            penetration_ticks: [i32::MIN; ACTUATOR_COUNT],
            thumb_abduction_raw_ticks: 4095,
            thumb_abduction_ticks: -1.5e9,
            feedback_seq: u32::MAX,
            feedback: FeedbackFlags { engaged_mask: 0x1F, stale: true },
            encoder: EncoderStatus {
                magnet_missing: true,
                magnet_too_weak: true,
                magnet_too_strong: true,
                read_failed: true,
            },
            timing: LoopTiming {
                period_jitter_max_us: u32::MAX,
                period_jitter_rms_us: u32::MAX,
                busy_max_us: u32::MAX,
                overruns: u32::MAX,
            },
        }
    }

    #[test]
    fn the_largest_messages_fit_one_frame() {
        let mut buf = [0u8; 512];
        let n = encode(&GloveMessage::State(full_state()), &mut buf).unwrap().len();
        assert!(n <= MAX_PAYLOAD, "state is {n} bytes");
        let fb = HostMessage::Feedback(ForceFeedback {
            seq: u32::MAX,
            glove_seq: u32::MAX,
            robot_position_ticks: [Some(i32::MIN); ACTUATOR_COUNT],
        });
        assert!(encode(&fb, &mut buf).unwrap().len() <= MAX_PAYLOAD);
    }

    #[test]
    fn encoder_status_validity() {
        let healthy = EncoderStatus::default();
        assert!(healthy.is_healthy() && healthy.angle_valid());
        let weak = EncoderStatus { magnet_too_weak: true, ..healthy };
        assert!(!weak.is_healthy() && weak.angle_valid(), "a weak magnet still gives an angle");
        assert!(!EncoderStatus { magnet_missing: true, ..healthy }.angle_valid());
        assert!(!EncoderStatus { read_failed: true, ..healthy }.angle_valid());
    }

    #[test]
    fn round_trip() {
        let mut buf = [0u8; 512];
        let msg = GloveMessage::State(full_state());
        let bytes = encode(&msg, &mut buf).unwrap();
        assert_eq!(decode::<GloveMessage>(bytes).unwrap(), msg);
    }

    #[test]
    fn handshake_bytes_are_pinned() {
        // These bytes must never change: an old glove and a new host (or the reverse) must still be able to
        // tell each other their versions.
        let mut buf = [0u8; 64];
        assert_eq!(encode(&HostMessage::Hello { protocol_version: 1 }, &mut buf).unwrap(), &[0, 1]);
        let refused = GloveMessage::Refused { glove_protocol_version: 2, host_protocol_version: 300 };
        assert_eq!(encode(&refused, &mut buf).unwrap(), &[1, 2, 0xAC, 0x02]);
        let hello = GloveMessage::Hello(DeviceInfo {
            device_id: 7,
            firmware_version: [1, 2, 3],
            protocol_version: 1,
            loop_rate_hz: 100,
        });
        assert_eq!(encode(&hello, &mut buf).unwrap(), &[0, 7, 1, 2, 3, 1, 100]);
    }
}
