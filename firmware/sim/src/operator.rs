//! The simulated operator's hand and the glove's actuators: scripted finger motion that yields to the force the
//! actuators render.
//!
//! Each actuated finger is the load on a virtual XL330 ([`dexmouse_dynamixel::virtual_servo`]): forces in
//! mA-equivalent units along the tick axis (ticks grow toward extension). The operator's muscle is a spring of
//! stiffness [`MUSCLE_MA_PER_TICK`] pulling toward the scripted target, with the finger's damping; the servo, in
//! current-based position mode, adds its position loop's demand clipped to ±Goal Current. With feedback the
//! operator is stopped by the rendered wall; without it the fingers reach the script's target.

use std::time::Duration;

use dexmouse_dynamixel::virtual_servo::Load;
use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};

/// The operator's muscle stiffness, mA-equivalent per tick of distance to the target.
pub const MUSCLE_MA_PER_TICK: f64 = 2.0;
/// The largest force the operator's muscle produces, mA-equivalent.
pub const MUSCLE_MAX_MA: f64 = 2500.0;
/// Damping of the finger, mA-equivalent per (tick/s).
pub const DAMPING_MA_PER_TICK_PER_S: f64 = 0.5;
/// Physics step.
pub const PHYSICS_DT_US: u64 = 500;

/// The scripted motion: rest open, close (grasp), hold, open (release), repeated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Script {
    /// Time resting open, s.
    pub rest_s: f64,
    /// Time closing, s.
    pub close_s: f64,
    /// Time holding closed, s.
    pub hold_s: f64,
    /// Time opening, s.
    pub open_s: f64,
    /// How far the fingers try to close, as a fraction of the glove's travel (past any object).
    pub grasp_fraction: f64,
    /// Thumb abduction at rest and while grasping, as fractions of its travel.
    pub abduction_fraction: (f64, f64),
}

impl Default for Script {
    fn default() -> Self {
        Self {
            rest_s: 0.5,
            close_s: 0.8,
            hold_s: 1.5,
            open_s: 0.8,
            grasp_fraction: 0.95,
            abduction_fraction: (0.2, 0.8),
        }
    }
}

impl Script {
    /// One full cycle, s.
    pub fn period_s(&self) -> f64 {
        self.rest_s + self.close_s + self.hold_s + self.open_s
    }

    /// How closed the hand is meant to be at `t_s`, 0 (open) to 1 (grasp), with smooth transitions.
    pub fn closure(&self, t_s: f64) -> f64 {
        let t = t_s.rem_euclid(self.period_s());
        let smooth = |x: f64| 0.5 - 0.5 * (std::f64::consts::PI * x.clamp(0.0, 1.0)).cos();
        if t < self.rest_s {
            0.0
        } else if t < self.rest_s + self.close_s {
            smooth((t - self.rest_s) / self.close_s)
        } else if t < self.rest_s + self.close_s + self.hold_s {
            1.0
        } else {
            1.0 - smooth((t - self.rest_s - self.close_s - self.hold_s) / self.open_s)
        }
    }

    /// The target of every channel at `t_s`, in ticks.
    pub fn targets_ticks(&self, t_s: f64) -> [f64; ACTUATOR_COUNT + 1] {
        let c = self.closure(t_s);
        let mut out = [0.0; ACTUATOR_COUNT + 1];
        for ch in GloveChannel::ALL {
            let fraction = match ch {
                GloveChannel::ThumbAbduction => {
                    self.abduction_fraction.0 + c * (self.abduction_fraction.1 - self.abduction_fraction.0)
                }
                _ => c * self.grasp_fraction,
            };
            out[ch.index()] = f64::from(ch.range().ticks_at(fraction as f32));
        }
        out
    }
}

/// One operator finger on its actuator, as the virtual servo's load: the muscle pulls toward the script's
/// target (a spring of [`MUSCLE_MA_PER_TICK`], saturating at [`MUSCLE_MAX_MA`]) and the finger's own damping
/// ([`DAMPING_MA_PER_TICK_PER_S`]) resists motion. The actuator's force comes from the servo model itself.
#[derive(Debug, Clone, Copy)]
pub struct OperatorFinger {
    script: Script,
    channel: GloveChannel,
}

impl OperatorFinger {
    /// The operator's finger on `channel`'s actuator, following `script`.
    pub fn new(script: Script, channel: GloveChannel) -> Self {
        Self { script, channel }
    }

    fn muscle(&self, t: Duration, q: f64) -> f64 {
        let target = self.script.targets_ticks(t.as_secs_f64())[self.channel.index()];
        MUSCLE_MA_PER_TICK * (target - q)
    }
}

impl Load for OperatorFinger {
    fn external_ma(&mut self, t: Duration, q: f64, v: f64) -> f64 {
        self.muscle(t, q).clamp(-MUSCLE_MAX_MA, MUSCLE_MAX_MA) - DAMPING_MA_PER_TICK_PER_S * v
    }
    fn stiffness_ma_per_tick(&self, _q: f64) -> f64 {
        MUSCLE_MA_PER_TICK
    }
    fn damping_ma_s_per_tick(&self, _q: f64) -> f64 {
        DAMPING_MA_PER_TICK_PER_S
    }
}

/// The thumb's abduction: passive (no actuator), it follows the script with a 50 ms lag.
#[derive(Debug, Clone)]
pub struct ThumbAbduction {
    script: Script,
    ticks: f64,
    time_us: u64,
}

impl ThumbAbduction {
    /// At rest at time 0.
    pub fn new(script: Script) -> Self {
        Self { ticks: script.targets_ticks(0.0)[GloveChannel::ThumbAbduction.index()], script, time_us: 0 }
    }

    /// Advances to `now_us` and returns the angle in unwrapped ticks.
    pub fn advance_to(&mut self, now_us: u64) -> f64 {
        while self.time_us + PHYSICS_DT_US <= now_us {
            self.time_us += PHYSICS_DT_US;
            let target = self.script.targets_ticks(self.time_us as f64 * 1e-6)[GloveChannel::ThumbAbduction.index()];
            self.ticks += (target - self.ticks) * (PHYSICS_DT_US as f64 * 1e-6 / 0.05).min(1.0);
        }
        self.ticks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_cycles_through_grasp_hold_release() {
        let s = Script::default();
        assert_eq!(s.closure(0.0), 0.0);
        assert!((s.closure(0.5 + 0.4) - 0.5).abs() < 1e-9);
        assert_eq!(s.closure(2.0), 1.0);
        assert!(s.closure(3.3) < 0.5);
        assert_eq!(s.closure(s.period_s() + 2.0), 1.0);
    }

    #[test]
    fn the_abduction_follows_the_script() {
        let s = Script::default();
        let mut aa = ThumbAbduction::new(s);
        let rest = aa.advance_to(0);
        let grasp = aa.advance_to(2_500_000);
        let range = GloveChannel::ThumbAbduction.range();
        assert!((rest - f64::from(range.ticks_at(0.2))).abs() < 1.0);
        assert!((grasp - f64::from(range.ticks_at(0.8))).abs() < 1.0);
    }
}
