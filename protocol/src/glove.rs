//! The glove's channels and their fixed mechanical ranges.
//!
//! DEX-Mouse measures six degrees of freedom: the flexion of four fingers and of the thumb (five XL330-M077-T
//! actuators, 4096 ticks per turn, 0.088° per tick) and the thumb's abduction (an AS5600 magnetic encoder, 12 bits).
//!
//! Positions are in **ticks, in the paper's orientation: the count grows toward extension** (opening). A robot
//! finger stopped by an object therefore sits at a larger tick count than the operator's finger that closes past
//! it, and the paper's force law `K_p(v)·(q_robot − q_operator)` is positive exactly when the operator penetrates.
//!
//! The ranges below are the glove's mechanical stops. They are the same for every operator: retargeting scales
//! them linearly to a robot hand's joint limits without per-operator calibration.

use serde::{Deserialize, Serialize};

/// Number of actuated channels (the five XL330 actuators).
pub const ACTUATOR_COUNT: usize = 5;
/// Number of channels the glove measures (five actuators and the thumb abduction encoder).
pub const CHANNEL_COUNT: usize = 6;
/// Actuator ticks per revolution (also the AS5600's resolution).
pub const TICKS_PER_REV: i32 = 4096;
/// Radians per tick.
pub const RAD_PER_TICK: f32 = core::f32::consts::TAU / TICKS_PER_REV as f32;

/// One of the glove's measured degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum GloveChannel {
    /// Index finger flexion (actuator 1).
    Index,
    /// Middle finger flexion (actuator 2).
    Middle,
    /// Ring finger flexion (actuator 3).
    Ring,
    /// Little finger flexion (actuator 4).
    Little,
    /// Thumb flexion/extension (actuator 5, direct drive).
    ThumbFlexion,
    /// Thumb abduction/adduction (AS5600 encoder, passive, no force feedback).
    ThumbAbduction,
}

impl GloveChannel {
    /// All channels, in wire order.
    pub const ALL: [GloveChannel; CHANNEL_COUNT] = [
        GloveChannel::Index,
        GloveChannel::Middle,
        GloveChannel::Ring,
        GloveChannel::Little,
        GloveChannel::ThumbFlexion,
        GloveChannel::ThumbAbduction,
    ];

    /// The channel's index in [`GloveChannel::ALL`]; actuated channels come first, so this is also the
    /// actuator index for the five flexion channels.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The snake-case name used in profiles and logs.
    pub const fn name(self) -> &'static str {
        match self {
            GloveChannel::Index => "index",
            GloveChannel::Middle => "middle",
            GloveChannel::Ring => "ring",
            GloveChannel::Little => "little",
            GloveChannel::ThumbFlexion => "thumb_flexion",
            GloveChannel::ThumbAbduction => "thumb_abduction",
        }
    }

    /// Looks a channel up by [`GloveChannel::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The channel's fixed mechanical range.
    pub const fn range(self) -> ChannelRange {
        CHANNEL_RANGES[self.index()]
    }
}

/// A channel's mechanical range: the tick count at the open (extended, or adducted) stop and at the closed
/// (flexed, or abducted) stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelRange {
    /// Ticks at the open stop (flexion fraction 0).
    pub open_ticks: i32,
    /// Ticks at the closed stop (flexion fraction 1).
    pub closed_ticks: i32,
}

impl ChannelRange {
    /// The fraction of travel from open (0) to closed (1) at `ticks`, clamped to `[0, 1]`.
    pub fn fraction(self, ticks: f32) -> f32 {
        let span = (self.closed_ticks - self.open_ticks) as f32;
        ((ticks - self.open_ticks as f32) / span).clamp(0.0, 1.0)
    }

    /// The tick count at `fraction` of the travel from open to closed (not clamped).
    pub fn ticks_at(self, fraction: f32) -> f32 {
        self.open_ticks as f32 + fraction * (self.closed_ticks - self.open_ticks) as f32
    }
}

/// The glove's mechanical ranges, indexed like [`GloveChannel::ALL`].
///
/// Fingers travel 180° (2048 ticks) around the actuator's centre; the thumb's direct drive travels 90°; the thumb
/// abduction encoder is mounted with its zero inside the range, so its raw 12-bit reading wraps from 4095 to 0
/// within the travel and must be unwrapped (the range here is in unwrapped ticks).
pub const CHANNEL_RANGES: [ChannelRange; CHANNEL_COUNT] = [
    ChannelRange { open_ticks: 3072, closed_ticks: 1024 },
    ChannelRange { open_ticks: 3072, closed_ticks: 1024 },
    ChannelRange { open_ticks: 3072, closed_ticks: 1024 },
    ChannelRange { open_ticks: 3072, closed_ticks: 1024 },
    ChannelRange { open_ticks: 2560, closed_ticks: 1536 },
    ChannelRange { open_ticks: 3900, closed_ticks: 4600 },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_indices_follow_wire_order() {
        for (i, c) in GloveChannel::ALL.into_iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(GloveChannel::from_name(c.name()), Some(c));
        }
        assert_eq!(GloveChannel::from_name("pinky"), None);
    }

    #[test]
    fn fraction_is_linear_and_clamped() {
        let r = GloveChannel::Index.range();
        assert_eq!(r.fraction(3072.0), 0.0);
        assert_eq!(r.fraction(1024.0), 1.0);
        assert_eq!(r.fraction(2048.0), 0.5);
        assert_eq!(r.fraction(5000.0), 0.0);
        assert_eq!(r.fraction(0.0), 1.0);
        assert_eq!(r.ticks_at(0.25), 2560.0);
        let aa = GloveChannel::ThumbAbduction.range();
        assert_eq!(aa.fraction(4250.0), 0.5);
    }
}
