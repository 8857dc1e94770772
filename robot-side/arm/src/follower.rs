//! The joint-space follower: turns a reference (a position moving at a velocity) into the command of one cycle,
//! within velocity and acceleration limits, braking before position limits; with no reference it decelerates to
//! a stop and holds.

use crate::limits::JointLimits;

/// Tracks a joint reference within limits. Deterministic: the caller passes each cycle's `dt`.
#[derive(Debug, Clone)]
pub struct Follower {
    q: Vec<f64>,
    v: Vec<f64>,
    limits: Vec<JointLimits>,
    gain_per_s: f64,
}

impl Follower {
    /// A follower at rest at `start_rad`; `gain_per_s` is how fast a position error is corrected (1/τ).
    pub fn new(start_rad: &[f64], limits: Vec<JointLimits>, gain_per_s: f64) -> Self {
        Self { q: start_rad.to_vec(), v: vec![0.0; start_rad.len()], limits, gain_per_s }
    }

    /// The commanded positions.
    pub fn position(&self) -> &[f64] {
        &self.q
    }

    /// The commanded velocities.
    pub fn velocity(&self) -> &[f64] {
        &self.v
    }

    /// True when every joint is at rest.
    pub fn is_stopped(&self) -> bool {
        self.v.iter().all(|v| *v == 0.0)
    }

    /// Restarts at rest at `q_rad`.
    pub fn reset(&mut self, q_rad: &[f64]) {
        self.q.copy_from_slice(q_rad);
        self.v.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Restarts at `q_rad` moving at `v_rad_s` (where the arm was last sent), so the next command continues it.
    pub fn reset_moving(&mut self, q_rad: &[f64], v_rad_s: &[f64]) {
        self.q.copy_from_slice(q_rad);
        self.v.copy_from_slice(v_rad_s);
    }

    /// Advances one cycle of `dt_s`: toward `reference` (positions and their velocities), or, with `None`, to a
    /// stop.
    pub fn step(&mut self, dt_s: f64, reference: Option<(&[f64], &[f64])>) {
        if dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        for i in 0..self.q.len() {
            let l = &self.limits[i];
            let (a, vmax) = (l.max_acceleration_rad_s2, l.max_velocity_rad_s);
            let mut v_des = match reference {
                Some((r, rv)) => {
                    let e = r[i] - self.q[i];
                    // Never faster than can still stop at the reference (plus the reference's own motion).
                    let cap = (2.0 * a * e.abs()).sqrt() + rv[i].abs();
                    // max/min rather than clamp: a NaN reference must not panic (it yields a NaN the limits
                    // below and the ArmLimits wrapper refuse).
                    (rv[i] + self.gain_per_s * e).max(-cap).min(cap)
                }
                None => 0.0,
            };
            v_des = v_des.max(-vmax).min(vmax);
            // Brake before the position limits.
            if l.upper_rad.is_finite() {
                v_des = v_des.min((2.0 * a * (l.upper_rad - self.q[i]).max(0.0)).sqrt());
            }
            if l.lower_rad.is_finite() {
                v_des = v_des.max(-(2.0 * a * (self.q[i] - l.lower_rad).max(0.0)).sqrt());
            }
            let dv = (v_des - self.v[i]).clamp(-a * dt_s, a * dt_s);
            let v = self.v[i] + dv;
            // Settle exactly: a velocity below one cycle's acceleration with nothing to do is zero.
            self.v[i] = if reference.is_none() && v.abs() < 1e-12 { 0.0 } else { v };
            // Only motion outward is clamped: a joint that starts past a limit is not snapped onto it.
            let (lo, hi) = (l.lower_rad.min(self.q[i]), l.upper_rad.max(self.q[i]));
            let q = self.q[i] + self.v[i] * dt_s;
            self.q[i] = if q.is_finite() { q.max(lo).min(hi) } else { self.q[i] };
            if !self.v[i].is_finite() {
                self.v[i] = 0.0;
            }
        }
    }
}
