//! The simulated operator's hand and the glove's actuators: scripted finger motion that yields to the force the
//! actuators render.
//!
//! Each actuated finger is an overdamped body driven by two forces, both in mA-equivalent units along the tick
//! axis (ticks grow toward extension): the operator's muscle, a spring of stiffness [`MUSCLE_MA_PER_TICK`] pulling
//! toward the scripted target, and the XL330 in current-based position mode, whose position loop demand
//! `KP·(goal − q)` is clipped to ±Goal Current. The finger moves at `(muscle + actuator) / DAMPING`. With feedback
//! the operator is stopped by the rendered wall; without it the fingers reach the script's target.

use dexmouse_firmware_core::ActuatorCommand;
use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};

/// The operator's muscle stiffness, mA-equivalent per tick of distance to the target.
pub const MUSCLE_MA_PER_TICK: f64 = 2.0;
/// The largest force the operator's muscle produces, mA-equivalent.
pub const MUSCLE_MAX_MA: f64 = 2500.0;
/// Damping of the finger, mA-equivalent per (tick/s).
pub const DAMPING_MA_PER_TICK_PER_S: f64 = 0.5;
/// The XL330's position loop gain in mode 5, mA per tick (Position P Gain 400 ≈ 3.1 PWM/tick, scaled).
pub const SERVO_KP_MA_PER_TICK: f64 = 20.0;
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

/// The operator's fingers coupled to the glove's actuators.
#[derive(Debug, Clone)]
pub struct OperatorHand {
    script: Script,
    position_ticks: [f64; ACTUATOR_COUNT],
    current_ma: [f64; ACTUATOR_COUNT],
    abduction_ticks: f64,
    commands: [ActuatorCommand; ACTUATOR_COUNT],
    time_us: u64,
}

impl OperatorHand {
    /// A hand at rest, open, at time 0.
    pub fn new(script: Script) -> Self {
        let start = script.targets_ticks(0.0);
        let mut position_ticks = [0.0; ACTUATOR_COUNT];
        position_ticks.copy_from_slice(&start[..ACTUATOR_COUNT]);
        let commands = core::array::from_fn(|i| ActuatorCommand {
            goal_position_ticks: position_ticks[i] as i32,
            goal_current_ma: 0,
        });
        Self {
            script,
            position_ticks,
            current_ma: [0.0; ACTUATOR_COUNT],
            abduction_ticks: start[GloveChannel::ThumbAbduction.index()],
            commands,
            time_us: 0,
        }
    }

    /// Sets what the actuators do from now on.
    pub fn apply(&mut self, commands: [ActuatorCommand; ACTUATOR_COUNT]) {
        self.commands = commands;
    }

    /// Advances the physics to `now_us` in fixed steps.
    pub fn advance_to(&mut self, now_us: u64) {
        while self.time_us + PHYSICS_DT_US <= now_us {
            self.time_us += PHYSICS_DT_US;
            self.step(PHYSICS_DT_US as f64 * 1e-6);
        }
    }

    fn step(&mut self, dt_s: f64) {
        let targets = self.script.targets_ticks(self.time_us as f64 * 1e-6);
        let fingers = self.position_ticks.iter_mut().zip(&mut self.current_ma).zip(&self.commands).zip(targets);
        for (((q, current), cmd), target) in fingers {
            let muscle = (MUSCLE_MA_PER_TICK * (target - *q)).clamp(-MUSCLE_MAX_MA, MUSCLE_MAX_MA);
            let limit = f64::from(cmd.goal_current_ma);
            let actuator = (SERVO_KP_MA_PER_TICK * (f64::from(cmd.goal_position_ticks) - *q)).clamp(-limit, limit);
            *current = actuator;
            *q += dt_s * (muscle + actuator) / DAMPING_MA_PER_TICK_PER_S;
        }
        // The thumb's abduction is passive: it follows the script with a 50 ms lag.
        let aa_target = targets[GloveChannel::ThumbAbduction.index()];
        self.abduction_ticks += (aa_target - self.abduction_ticks) * (dt_s / 0.05).min(1.0);
    }

    /// Actuator Present Position, ticks.
    pub fn position_ticks(&self) -> [i32; ACTUATOR_COUNT] {
        self.position_ticks.map(|q| q.round() as i32)
    }

    /// Actuator Present Current, mA.
    pub fn current_ma(&self) -> [i16; ACTUATOR_COUNT] {
        self.current_ma.map(|c| c.round() as i16)
    }

    /// The thumb abduction angle, unwrapped ticks.
    pub fn abduction_ticks(&self) -> f64 {
        self.abduction_ticks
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
    fn without_force_the_fingers_reach_the_target_and_with_a_wall_they_stop() {
        let s = Script::default();
        let mut free = OperatorHand::new(s);
        free.advance_to(2_500_000);
        let goal = s.targets_ticks(2.5)[0];
        assert!((f64::from(free.position_ticks()[0]) - goal).abs() < 5.0);

        // A wall rendered at 2000 ticks with the full current: the finger stays near it.
        let mut walled = OperatorHand::new(s);
        for t in (0..2_500_000).step_by(10_000) {
            walled.advance_to(t);
            let q = walled.position_ticks()[0];
            let cmd = if q < 2000 {
                ActuatorCommand { goal_position_ticks: q + 400, goal_current_ma: 1000 }
            } else {
                ActuatorCommand { goal_position_ticks: q, goal_current_ma: 0 }
            };
            walled.apply([cmd; ACTUATOR_COUNT]);
        }
        let q = walled.position_ticks()[0];
        assert!(q > 1400, "finger pushed through the wall to {q}");
        assert!(walled.current_ma()[0] > 500);
    }
}
