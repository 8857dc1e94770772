//! The mapping: glove state → joint targets, and robot joint positions → glove ticks for force feedback.

use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};
use dexmouse_protocol::link::GloveState;

use crate::profile::{JointMap, Profile};

/// `value` clamped to `[lo, hi]`; NaN stays NaN, and unlike [`f32::clamp`] this never panics (on `lo > hi` the
/// result is `hi`), because profiles built in code need not be validated.
fn clamp(value: f32, lo: f32, hi: f32) -> f32 {
    if value.is_nan() { value } else { value.max(lo).min(hi) }
}

/// The fraction of `channel`'s travel from its open stop (0) to its closed stop (1) in `glove`, clamped to
/// `[0, 1]`. The five actuated channels read [`GloveState::position_ticks`]; thumb abduction reads
/// [`GloveState::thumb_abduction_ticks`]. A non-finite abduction reading gives NaN.
pub fn channel_fraction(glove: &GloveState, channel: GloveChannel) -> f32 {
    let ticks = match channel {
        GloveChannel::ThumbAbduction => glove.thumb_abduction_ticks,
        actuated => glove.position_ticks.get(actuated.index()).map_or(f32::NAN, |t| *t as f32),
    };
    channel.range().fraction(ticks)
}

impl JointMap {
    /// The joint's target (rad) at channel fraction `fraction`: `open_rad` up to `from`, `closed_rad` from `to`,
    /// linear in between, clamped to the joint limits. A joint without a source is at `open_rad` (clamped).
    /// A NaN fraction gives a NaN target.
    pub fn target_rad(&self, fraction: f32) -> f32 {
        let span = self.to - self.from;
        let u = match self.source {
            None => 0.0,
            Some(_) if span > 0.0 => clamp((fraction - self.from) / span, 0.0, 1.0),
            // An empty interval (only in profiles built in code): a step at `from`.
            Some(_) if fraction.is_nan() => f32::NAN,
            Some(_) => f32::from(u8::from(fraction >= self.from)),
        };
        clamp(self.open_rad + u * (self.closed_rad - self.open_rad), self.min_rad, self.max_rad)
    }

    /// The inverse of [`JointMap::target_rad`]: the channel fraction at which the joint's target is `q_rad`.
    /// Positions beyond `open_rad` or `closed_rad` map to `from` or `to`. `None` if `q_rad` is not finite or the
    /// joint does not move (`open_rad == closed_rad`).
    pub fn fraction_at(&self, q_rad: f32) -> Option<f32> {
        let span = self.closed_rad - self.open_rad;
        if !q_rad.is_finite() || span == 0.0 || !span.is_finite() {
            return None;
        }
        let u = clamp((q_rad - self.open_rad) / span, 0.0, 1.0);
        Some(self.from + u * (self.to - self.from))
    }
}

impl Profile {
    /// Writes the joint targets (rad) for `glove` into `targets_rad`, which must have [`Profile::joint_count`]
    /// entries (checked in debug builds; in release builds the shorter length is used).
    ///
    /// Targets are clamped to each joint's limits. The only non-finite glove value possible is the (f32) thumb
    /// abduction reading: it yields NaN targets for the joints it drives, which the hand's safety layer
    /// (`dexmouse_hand::SafetyLimits`) replaces by the last commanded value, rather than inventing a position here.
    pub fn retarget(&self, glove: &GloveState, targets_rad: &mut [f32]) {
        debug_assert_eq!(targets_rad.len(), self.joint_count(), "target slice length must equal joint_count");
        let mut fractions = [0.0f32; GloveChannel::ALL.len()];
        for channel in GloveChannel::ALL {
            fractions[channel.index()] = channel_fraction(glove, channel);
        }
        for (joint, target) in self.joints.iter().zip(targets_rad.iter_mut()) {
            let fraction = joint.source.map_or(0.0, |c| fractions[c.index()]);
            *target = joint.target_rad(fraction);
        }
    }

    /// Where each robot finger is, in glove ticks, for each of the five actuated channels, from the measured joint
    /// positions (rad, one per joint, in joint order): the inverse of [`Profile::retarget`] through each channel's
    /// feedback joint, rounded to whole ticks.
    ///
    /// `None` for a channel no feedback joint reports, or whose feedback joint's position is missing or not finite.
    /// Thumb abduction has no actuator and is never reported.
    pub fn feedback_ticks(&self, positions_rad: &[f32]) -> [Option<i32>; ACTUATOR_COUNT] {
        debug_assert_eq!(positions_rad.len(), self.joint_count(), "position slice length must equal joint_count");
        let mut ticks = [None; ACTUATOR_COUNT];
        let mut seen = [false; ACTUATOR_COUNT];
        for (joint, q) in self.joints.iter().zip(positions_rad) {
            let Some(channel) = joint.source.filter(|_| joint.feedback) else { continue };
            let Some(slot) = seen.get_mut(channel.index()) else { continue };
            if std::mem::replace(slot, true) {
                continue;
            }
            ticks[channel.index()] =
                joint.fraction_at(*q).map(|fraction| channel.range().ticks_at(fraction).round() as i32);
        }
        ticks
    }
}

#[cfg(test)]
#[path = "map_tests.rs"]
mod tests;
