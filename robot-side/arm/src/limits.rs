//! Limits on every arm command: position, velocity and acceleration, checked against the previous command.

use std::time::Duration;

use dexmouse_kinematics::ArmModel;

use crate::driver::{ArmCommand, ArmDriver, ArmError, ArmReading};

/// One joint's limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position (`-inf` for a continuous joint).
    pub lower_rad: f64,
    /// Highest position.
    pub upper_rad: f64,
    /// Fastest motion.
    pub max_velocity_rad_s: f64,
    /// Fastest change of velocity.
    pub max_acceleration_rad_s2: f64,
}

impl JointLimits {
    /// The limits of every joint of `model`, velocity and acceleration scaled by `scale` (0, 1].
    pub fn of(model: &ArmModel, scale: f64) -> Vec<JointLimits> {
        model
            .joints
            .iter()
            .map(|j| JointLimits {
                lower_rad: j.lower_rad,
                upper_rad: j.upper_rad,
                max_velocity_rad_s: j.max_velocity_rad_s * scale,
                max_acceleration_rad_s2: j.max_acceleration_rad_s2 * scale,
            })
            .collect()
    }
}

/// How often the limits acted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LimitCounters {
    /// Commands with a joint moved back inside its position limits.
    pub position_clamped: u64,
    /// Commands with a joint slowed to its velocity limit.
    pub velocity_limited: u64,
    /// Commands with a joint's change of velocity cut to its acceleration limit.
    pub acceleration_limited: u64,
    /// Commands refused (wrong length, NaN).
    pub refused: u64,
}

/// Wraps an [`ArmDriver`] so that no command it forwards leaves the joint limits or moves a joint faster, or
/// accelerates it harder, than its limits allow, measured from the previous command. The first command is
/// measured from the arm's position when the wrapper first read it.
pub struct ArmLimits<D> {
    inner: D,
    limits: Vec<JointLimits>,
    period: Duration,
    last: Option<(Duration, Vec<f64>, Vec<f64>)>,
    out: ArmCommand,
    counters: LimitCounters,
}

impl<D: ArmDriver> ArmLimits<D> {
    /// Wraps `inner`; `period` is the command period the arm expects (1 ms for Kortex low-level servoing): the
    /// velocity and acceleration bounds are taken over at most two periods, however late a command comes.
    pub fn new(inner: D, limits: Vec<JointLimits>, period: Duration) -> Result<Self, ArmError> {
        if limits.len() != inner.joint_count() {
            return Err(ArmError::JointCount { expected: inner.joint_count(), got: limits.len() });
        }
        Ok(Self { inner, limits, period, last: None, out: ArmCommand::default(), counters: LimitCounters::default() })
    }

    /// How often the limits acted.
    pub fn counters(&self) -> LimitCounters {
        self.counters
    }

    /// The wrapped driver.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// What was last sent to the arm: positions and velocities (before the first command: the first reading, at
    /// rest).
    pub fn last_sent(&self) -> Option<(&[f64], &[f64])> {
        self.last.as_ref().map(|(_, q, v)| (q.as_slice(), v.as_slice()))
    }
}

impl<D: ArmDriver> ArmDriver for ArmLimits<D> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }

    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError> {
        let r = self.inner.read(now)?;
        if self.last.is_none() && r.positions_rad.len() == self.limits.len() {
            self.last = Some((now, r.positions_rad.clone(), vec![0.0; r.positions_rad.len()]));
        }
        Ok(r)
    }

    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        let n = self.limits.len();
        if command.positions_rad.len() != n || command.velocities_rad_s.len() != n {
            self.counters.refused += 1;
            return Err(ArmError::JointCount { expected: n, got: command.positions_rad.len() });
        }
        if let Some(i) = command.positions_rad.iter().chain(&command.velocities_rad_s).position(|v| !v.is_finite()) {
            self.counters.refused += 1;
            return Err(ArmError::NonFinite(i % n));
        }
        if self.last.is_none() {
            self.read(now)?;
        }
        let Some((t0, q0, v0)) = self.last.as_mut() else {
            return Err(ArmError::Device("no reading to start the limits from".into()));
        };
        // The real time since the last command (commands sent in a burst may move only as far as that time
        // allows), but at most two periods however late this one is.
        let dt = now.saturating_sub(*t0).min(self.period * 2).as_secs_f64().max(1e-6);
        let (mut clamped, mut vel, mut acc) = (false, false, false);
        self.out.positions_rad.resize(n, 0.0);
        self.out.velocities_rad_s.resize(n, 0.0);
        for i in 0..n {
            let l = &self.limits[i];
            let mut q = command.positions_rad[i];
            // Only motion outward is clamped: an arm that starts past a limit is not snapped onto it.
            let (lo, hi) = (l.lower_rad.min(q0[i]), l.upper_rad.max(q0[i]));
            if q < lo || q > hi {
                q = q.clamp(lo, hi);
                clamped = true;
            }
            let e = q - q0[i];
            let mut v = e / dt;
            let mut limited = false;
            // Never faster than can still stop at the commanded position (plus the command's own velocity): a
            // command the limits hold back is approached and settled on, not swung past and around at the
            // acceleration limit.
            // (The speed from which braking at `a` after this cycle's step stops at it: v·dt + v²/2a = |e|.)
            let a = l.max_acceleration_rad_s2;
            let stop_cap = ((a * dt).powi(2) + 2.0 * a * e.abs()).sqrt() - a * dt + command.velocities_rad_s[i].abs();
            let cap = l.max_velocity_rad_s.min(stop_cap);
            if v.abs() > cap {
                v = v.clamp(-cap, cap);
                vel = true;
                limited = true;
            }
            let dv = l.max_acceleration_rad_s2 * dt;
            // A small tolerance: the follower upstream plans at the same bounds, rounding must not trip this.
            if (v - v0[i]).abs() > dv * 1.000_001 + 1e-9 {
                v = v.clamp(v0[i] - dv, v0[i] + dv);
                acc = true;
                limited = true;
            }
            let q = (q0[i] + v * dt).clamp(lo, hi);
            self.out.positions_rad[i] = q;
            // The feed-forward matches the position sent: the limited velocity when the limits acted.
            self.out.velocities_rad_s[i] = if limited {
                v
            } else {
                command.velocities_rad_s[i].clamp(-l.max_velocity_rad_s, l.max_velocity_rad_s)
            };
            v0[i] = (q - q0[i]) / dt;
            q0[i] = q;
        }
        *t0 = now;
        self.counters.position_clamped += u64::from(clamped);
        self.counters.velocity_limited += u64::from(vel);
        self.counters.acceleration_limited += u64::from(acc);
        self.inner.command(now, &self.out)
    }
}
