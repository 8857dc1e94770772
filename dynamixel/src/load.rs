//! Loads on a virtual servo's output: what the servo pushes against (a simulated operator's finger, an object).

use std::time::Duration;

/// An external load on the servo's output, evaluated every physics step (e.g. a simulated operator's finger or an
/// object the finger closes on).
pub trait Load: Send {
    /// Force on the output, in mA-equivalent (the current that would produce the same torque), positive toward
    /// increasing position, at time `t` with the output at `position_ticks` (encoder ticks, no Homing Offset).
    fn external_ma(&mut self, t: Duration, position_ticks: f64, velocity_ticks_per_s: f64) -> f64;
    /// How fast the force falls as the position grows here (−∂force/∂position), mA per tick; 0 by default.
    /// Report it for stiff loads (walls) so that the integration stays stable.
    fn stiffness_ma_per_tick(&self, _position_ticks: f64) -> f64 {
        0.0
    }
    /// How fast the force falls as the velocity grows here (−∂force/∂velocity), mA per tick/s; 0 by default.
    fn damping_ma_s_per_tick(&self, _position_ticks: f64) -> f64 {
        0.0
    }
}

impl<F: FnMut(Duration, f64, f64) -> f64 + Send> Load for F {
    fn external_ma(&mut self, t: Duration, position_ticks: f64, velocity_ticks_per_s: f64) -> f64 {
        self(t, position_ticks, velocity_ticks_per_s)
    }
}

/// A one-sided spring wall: past `position_ticks` it pushes back with `stiffness_ma_per_tick` × penetration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Wall {
    /// Where contact begins, encoder ticks.
    pub position_ticks: f64,
    /// Contact stiffness, mA per tick.
    pub stiffness_ma_per_tick: f64,
    /// Whether it blocks increasing positions (else decreasing).
    pub blocks_increasing: bool,
}

impl Load for Wall {
    fn external_ma(&mut self, _t: Duration, q: f64, _v: f64) -> f64 {
        let sign = if self.blocks_increasing { -1.0 } else { 1.0 };
        sign * self.stiffness_ma_per_tick * (sign * (self.position_ticks - q)).max(0.0)
    }
    fn stiffness_ma_per_tick(&self, q: f64) -> f64 {
        let into = if self.blocks_increasing { q > self.position_ticks } else { q < self.position_ticks };
        if into { self.stiffness_ma_per_tick } else { 0.0 }
    }
}
