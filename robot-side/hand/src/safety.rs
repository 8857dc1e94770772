//! Safety limits that wrap any driver.

use std::time::Duration;

use crate::{HandDriver, HandError, HandReading, JointLimit};

/// What [`SafetyLimits`] has done since it was created. The first three count joint values (one command can
/// count several); `rejected` counts whole commands.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SafetyCounters {
    /// Targets outside the joint limits, clamped to them.
    pub clamped: u64,
    /// Targets that would have moved a joint faster than the speed limit, shortened.
    pub rate_limited: u64,
    /// Non-finite targets, replaced by the last commanded (or measured) value.
    pub non_finite: u64,
    /// Commands rejected because of their length (not passed to the driver).
    pub rejected: u64,
}

/// Safety limits that wrap any driver: clamps every target to the joint limits, limits each joint's speed to
/// `max_velocity_rad_s` (based on the `now` difference between commands; the first command is clamped only),
/// replaces a non-finite target by the last commanded (or measured-at-start) value and counts it, and rejects a
/// wrong-length command. Counters readable (clamped, rate_limited, non_finite).
///
/// Order per joint: non-finite replacement, then clamping, then rate limiting. The "measured" value is the last
/// reading taken through this wrapper or, if there is none yet, a fresh read of the driver at the command's `now`.
/// State (the last command, the counters) only changes when the driver accepts the command.
#[derive(Debug)]
pub struct SafetyLimits<D: HandDriver> {
    inner: D,
    limits: Vec<JointLimit>,
    max_velocity_rad_s: f32,
    /// The time and the targets of the last command the driver accepted.
    last_command: Option<(Duration, Vec<f32>)>,
    /// The last complete, finite positions read through this wrapper.
    last_measured: Option<Vec<f32>>,
    counters: SafetyCounters,
}

impl<D: HandDriver> SafetyLimits<D> {
    /// Wraps `inner`. `limits` must have one valid entry per joint; `max_velocity_rad_s` must be positive
    /// (`f32::INFINITY` disables rate limiting).
    pub fn new(inner: D, limits: Vec<JointLimit>, max_velocity_rad_s: f32) -> Result<Self, HandError> {
        if limits.len() != inner.joint_count() {
            return Err(HandError::WrongLength { expected: inner.joint_count(), got: limits.len() });
        }
        if let Some((joint, l)) = limits.iter().enumerate().find(|(_, l)| !l.is_valid()) {
            return Err(HandError::Joint { joint, reason: format!("invalid limit [{}, {}]", l.min_rad, l.max_rad) });
        }
        if max_velocity_rad_s.is_nan() || max_velocity_rad_s <= 0.0 {
            return Err(HandError::Config(format!("max_velocity_rad_s {max_velocity_rad_s} must be positive")));
        }
        Ok(Self {
            inner,
            limits,
            max_velocity_rad_s,
            last_command: None,
            last_measured: None,
            counters: Default::default(),
        })
    }

    /// The wrapped driver.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// The wrapped driver, mutably (e.g. to inject a simulator fault). Commands sent through it bypass the limits.
    pub fn inner_mut(&mut self) -> &mut D {
        &mut self.inner
    }

    /// Unwraps the driver.
    pub fn into_inner(self) -> D {
        self.inner
    }

    /// The joint limits.
    pub fn limits(&self) -> &[JointLimit] {
        &self.limits
    }

    /// The speed limit, in rad/s.
    pub fn max_velocity_rad_s(&self) -> f32 {
        self.max_velocity_rad_s
    }

    /// The targets last sent to the driver (after the limits), if any.
    pub fn last_command_rad(&self) -> Option<&[f32]> {
        self.last_command.as_ref().map(|(_, t)| t.as_slice())
    }

    /// What the limits have done so far.
    pub fn counters(&self) -> SafetyCounters {
        self.counters
    }

    /// Remembers a complete, finite reading as the fallback for non-finite targets.
    fn remember(&mut self, reading: &HandReading) {
        if reading.positions_rad.len() == self.limits.len() && reading.positions_rad.iter().all(|q| q.is_finite()) {
            self.last_measured = Some(reading.positions_rad.clone());
        }
    }
}

impl<D: HandDriver> HandDriver for SafetyLimits<D> {
    fn joint_count(&self) -> usize {
        self.inner.joint_count()
    }

    fn is_immediate(&self) -> bool {
        self.inner.is_immediate()
    }

    fn coalesces_backlog(&self) -> bool {
        self.inner.coalesces_backlog()
    }

    fn read(&mut self, now: Duration) -> Result<HandReading, HandError> {
        let reading = self.inner.read(now)?;
        self.remember(&reading);
        Ok(reading)
    }

    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        let n = self.limits.len();
        if targets_rad.len() != n {
            self.counters.rejected += 1;
            return Err(HandError::WrongLength { expected: n, got: targets_rad.len() });
        }
        let needs_fallback = targets_rad.iter().any(|t| !t.is_finite());
        if needs_fallback && self.last_command.is_none() && self.last_measured.is_none() {
            let reading = self.inner.read(now)?;
            self.remember(&reading);
        }
        let hold: Option<&[f32]> = match (&self.last_command, &self.last_measured) {
            (Some((_, last)), _) => Some(last),
            (None, Some(measured)) => Some(measured),
            (None, None) => None,
        };
        // The largest step each joint may take since the last command (None: the first command, or no limit).
        let since = self.last_command.as_ref().map(|(t0, last)| (now.saturating_sub(*t0).as_secs_f32(), last));
        let mut counters = self.counters;
        let mut out = Vec::with_capacity(n);
        for (joint, (&target, limit)) in targets_rad.iter().zip(&self.limits).enumerate() {
            let mut t = target;
            if !t.is_finite() {
                counters.non_finite += 1;
                t = match hold.and_then(|h| h.get(joint)) {
                    Some(v) => *v,
                    None => {
                        let reason = format!("target {target} is not finite and there is no position to hold");
                        return Err(HandError::Joint { joint, reason });
                    }
                };
            }
            let clamped = limit.clamp(t);
            if clamped != t {
                counters.clamped += 1;
            }
            t = clamped;
            if let Some((dt_s, last)) = since.filter(|_| self.max_velocity_rad_s.is_finite()) {
                let prev = last.get(joint).copied().unwrap_or(t);
                let max_step = self.max_velocity_rad_s * dt_s;
                let limited = t.max(prev - max_step).min(prev + max_step);
                if limited != t {
                    counters.rate_limited += 1;
                }
                t = limited;
            }
            out.push(t);
        }
        self.inner.command(now, &out)?;
        // Time never runs backwards for the rate limit: a stale `now` must not widen the next step.
        let at = self.last_command.as_ref().map_or(now, |(t0, _)| now.max(*t0));
        self.last_command = Some((at, out));
        self.counters = counters;
        Ok(())
    }
}

#[cfg(test)]
#[path = "safety_tests.rs"]
mod tests;
