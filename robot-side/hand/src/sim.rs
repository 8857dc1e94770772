//! A simulated hand that holds an object.
//!
//! Each joint is a speed-limited position servo: it moves toward its target at up to
//! [`SimHandConfig::max_velocity_rad_s`], never leaves its limits, and, if it has an object contact, cannot pass
//! the contact in the direction from its start toward the contact. The model integrates from the previous `now`
//! to the current one in every [`HandDriver::read`] and [`HandDriver::command`] call, in closed form, so the
//! result depends only on the sequence of calls (and never on wall-clock time).
//!
//! Measured current (mA, signed by the direction of the push):
//! - blocked by the object with the target beyond it: `min(stiffness · |target − contact|, current_limit)`, so it
//!   rises with how far the operator closes past the object;
//! - moving: `friction + 2 mA per rad/s` of the last step's speed (capped at the current limit);
//! - at rest at the target (including a target beyond a joint limit, where the servo stops at the limit): 0.

use std::time::Duration;

use crate::{HandDriver, HandError, HandReading, JointFault, JointLimit};

/// Current per unit of joint speed while moving freely, in mA per rad/s.
const DAMPING_MA_PER_RAD_S: f32 = 2.0;
/// Position tolerance for "at the target" and "at the contact", in radians.
const AT_RAD: f32 = 1e-6;

/// One simulated joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimJoint {
    /// The joint's range of motion.
    pub limit: JointLimit,
    /// Position and target at start, in radians (clamped into the limit).
    pub start_rad: f32,
    /// Object contact: moving from start toward `contact_rad` the joint stops there (the object blocks further
    /// closing in that direction). None = free. A contact equal to the start blocks nothing.
    pub contact_rad: Option<f32>,
}

impl SimJoint {
    /// A joint without an object, starting at `start_rad`.
    pub const fn free(limit: JointLimit, start_rad: f32) -> Self {
        Self { limit, start_rad, contact_rad: None }
    }

    /// A joint starting at `start_rad` whose motion toward `contact_rad` is blocked there by an object.
    pub const fn blocked(limit: JointLimit, start_rad: f32, contact_rad: f32) -> Self {
        Self { limit, start_rad, contact_rad: Some(contact_rad) }
    }
}

/// The simulated hand's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct SimHandConfig {
    /// The joints, in joint order.
    pub joints: Vec<SimJoint>,
    /// Servo speed limit, in rad/s (e.g. 8).
    pub max_velocity_rad_s: f32,
    /// The servo's current limit, in mA (e.g. 550, the LEAP full hand's Goal Current).
    pub current_limit_ma: f32,
    /// Position loop gain: current = k · (target − q) when blocked, in mA per rad (e.g. 1500).
    pub stiffness_ma_per_rad: f32,
    /// Current needed to move at all, in mA (e.g. 15).
    pub friction_ma: f32,
}

impl SimHandConfig {
    /// Default servo speed, in rad/s.
    pub const DEFAULT_MAX_VELOCITY_RAD_S: f32 = 8.0;
    /// Default current limit, in mA.
    pub const DEFAULT_CURRENT_LIMIT_MA: f32 = 550.0;
    /// Default position-loop stiffness, in mA per rad.
    pub const DEFAULT_STIFFNESS_MA_PER_RAD: f32 = 1500.0;
    /// Default friction current, in mA.
    pub const DEFAULT_FRICTION_MA: f32 = 15.0;

    /// A configuration with the given joints and the default servo parameters.
    pub fn with_defaults(joints: Vec<SimJoint>) -> Self {
        Self {
            joints,
            max_velocity_rad_s: Self::DEFAULT_MAX_VELOCITY_RAD_S,
            current_limit_ma: Self::DEFAULT_CURRENT_LIMIT_MA,
            stiffness_ma_per_rad: Self::DEFAULT_STIFFNESS_MA_PER_RAD,
            friction_ma: Self::DEFAULT_FRICTION_MA,
        }
    }

    /// Checks that every limit is valid, every start and contact finite, and the servo parameters finite and
    /// non-negative (the speed positive). [`SimHand::try_new`] calls this.
    pub fn validate(&self) -> Result<(), HandError> {
        for (joint, j) in self.joints.iter().enumerate() {
            let fail = |reason: String| Err(HandError::Joint { joint, reason });
            if !j.limit.is_valid() {
                return fail(format!("invalid limit [{}, {}]", j.limit.min_rad, j.limit.max_rad));
            }
            if !j.start_rad.is_finite() {
                return fail(format!("start_rad {} is not finite", j.start_rad));
            }
            if let Some(c) = j.contact_rad.filter(|c| !c.is_finite()) {
                return fail(format!("contact_rad {c} is not finite"));
            }
        }
        let params = [
            ("max_velocity_rad_s", self.max_velocity_rad_s),
            ("current_limit_ma", self.current_limit_ma),
            ("stiffness_ma_per_rad", self.stiffness_ma_per_rad),
            ("friction_ma", self.friction_ma),
        ];
        for (name, value) in params {
            if !value.is_finite() || value < 0.0 {
                return Err(HandError::Config(format!("{name} {value} must be finite and non-negative")));
            }
        }
        if self.max_velocity_rad_s <= 0.0 {
            return Err(HandError::Config("max_velocity_rad_s must be positive".to_owned()));
        }
        Ok(())
    }
}

/// The state of one simulated joint.
#[derive(Debug, Clone)]
struct JointState {
    limit: JointLimit,
    q_rad: f32,
    target_rad: f32,
    contact_rad: Option<f32>,
    /// +1 if the object blocks motion toward larger angles, -1 toward smaller, 0 if nothing is blocked.
    block_dir: f32,
    /// Speed during the last integration step, in rad/s.
    speed_rad_s: f32,
}

impl JointState {
    fn new(j: &SimJoint) -> Self {
        let start = if j.start_rad.is_finite() { j.limit.clamp(j.start_rad) } else { j.limit.min_rad };
        let contact_rad = j.contact_rad.filter(|c| c.is_finite()).map(|c| j.limit.clamp(c));
        let block_dir = contact_rad.map_or(0.0, |c| {
            if c > start {
                1.0
            } else if c < start {
                -1.0
            } else {
                0.0
            }
        });
        Self { limit: j.limit, q_rad: start, target_rad: start, contact_rad, block_dir, speed_rad_s: 0.0 }
    }

    /// The servo's target clamped to the limits.
    fn servo_target(&self) -> f32 {
        self.limit.clamp(self.target_rad)
    }

    /// Where the joint comes to rest: the servo target, or the contact if the object is in the way.
    fn goal(&self) -> f32 {
        let target = self.servo_target();
        match self.contact_rad {
            Some(c) if self.block_dir > 0.0 => target.min(c),
            Some(c) if self.block_dir < 0.0 => target.max(c),
            _ => target,
        }
    }

    /// How far the target is beyond the object, if the joint rests against it (rad, ≥ 0).
    fn push_rad(&self) -> Option<f32> {
        let c = self.contact_rad?;
        let beyond = (self.servo_target() - c) * self.block_dir;
        (beyond > 0.0 && (self.q_rad - c).abs() <= AT_RAD).then_some(beyond)
    }

    fn step(&mut self, dt_s: f32, max_velocity_rad_s: f32) {
        let goal = self.goal();
        let max_step = max_velocity_rad_s * dt_s;
        let delta = goal - self.q_rad;
        let moved = if delta.abs() <= max_step { delta } else { max_step.copysign(delta) };
        self.q_rad = if delta.abs() <= max_step { goal } else { self.q_rad + moved };
        self.speed_rad_s = moved.abs() / dt_s;
    }
}

/// A simulated hand (see the [module documentation](self)).
#[derive(Debug, Clone)]
pub struct SimHand {
    joints: Vec<JointState>,
    faults: Vec<Option<String>>,
    max_velocity_rad_s: f32,
    current_limit_ma: f32,
    stiffness_ma_per_rad: f32,
    friction_ma: f32,
    last_now: Duration,
}

impl SimHand {
    /// A hand at rest at each joint's start, at time zero. The configuration is not validated (use
    /// [`SimHand::try_new`] for configurations from users): starts and contacts are clamped into the limits, a
    /// non-finite start is taken as `min_rad`, a non-finite contact as none.
    pub fn new(cfg: SimHandConfig) -> Self {
        let joints: Vec<JointState> = cfg.joints.iter().map(JointState::new).collect();
        Self {
            faults: vec![None; joints.len()],
            joints,
            max_velocity_rad_s: cfg.max_velocity_rad_s,
            current_limit_ma: cfg.current_limit_ma,
            stiffness_ma_per_rad: cfg.stiffness_ma_per_rad,
            friction_ma: cfg.friction_ma,
            last_now: Duration::ZERO,
        }
    }

    /// Like [`SimHand::new`], after [`SimHandConfig::validate`].
    pub fn try_new(cfg: SimHandConfig) -> Result<Self, HandError> {
        cfg.validate()?;
        Ok(Self::new(cfg))
    }

    /// Injects (`Some(reason)`) or clears (`None`) a fault on `joint`: while set, every [`HandDriver::read`] lists
    /// it in [`HandReading::faults`] (with `id: None`), like a servo that stopped answering; the reading still has
    /// every joint (the faulted one at its simulated position, as if the last good value were held). The physics
    /// keeps running. Out-of-range joints are ignored.
    pub fn set_fault(&mut self, joint: usize, fault: Option<String>) {
        if let Some(slot) = self.faults.get_mut(joint) {
            *slot = fault;
        }
    }

    /// The fault injected on `joint`, if any.
    pub fn fault(&self, joint: usize) -> Option<&str> {
        self.faults.get(joint).and_then(|f| f.as_deref())
    }

    /// The joint positions as of the last call, in radians (no integration).
    pub fn positions_rad(&self) -> Vec<f32> {
        self.joints.iter().map(|j| j.q_rad).collect()
    }

    /// The targets last commanded (or the starts), in radians.
    pub fn targets_rad(&self) -> Vec<f32> {
        self.joints.iter().map(|j| j.target_rad).collect()
    }

    /// The simulation time reached (the latest `now` seen).
    pub fn now(&self) -> Duration {
        self.last_now
    }

    /// Advances the physics to `now`; a `now` earlier than the last one is treated as no time passing.
    fn advance(&mut self, now: Duration) {
        let dt = now.saturating_sub(self.last_now);
        if dt.is_zero() {
            return;
        }
        self.last_now = now;
        let dt_s = dt.as_secs_f32();
        for joint in &mut self.joints {
            joint.step(dt_s, self.max_velocity_rad_s);
        }
    }

    fn current_ma(&self, j: &JointState) -> f32 {
        if let Some(push) = j.push_rad() {
            return (self.stiffness_ma_per_rad * push).min(self.current_limit_ma) * j.block_dir;
        }
        let to_goal = j.goal() - j.q_rad;
        if to_goal.abs() <= AT_RAD {
            return 0.0;
        }
        (self.friction_ma + DAMPING_MA_PER_RAD_S * j.speed_rad_s).min(self.current_limit_ma).copysign(to_goal)
    }
}

impl HandDriver for SimHand {
    fn joint_count(&self) -> usize {
        self.joints.len()
    }

    fn is_immediate(&self) -> bool {
        true
    }

    fn read(&mut self, now: Duration) -> Result<HandReading, HandError> {
        self.advance(now);
        let faults = self
            .faults
            .iter()
            .enumerate()
            .filter_map(|(joint, f)| f.as_ref().map(|reason| JointFault { joint, id: None, reason: reason.clone() }))
            .collect();
        Ok(HandReading {
            positions_rad: self.joints.iter().map(|j| j.q_rad).collect(),
            currents_ma: self.joints.iter().map(|j| self.current_ma(j)).collect(),
            forces_n: Vec::new(),
            faults,
        })
    }

    /// Sets new targets after integrating the old ones up to `now`. Rejects a wrong length or a non-finite target
    /// without changing any target.
    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        if targets_rad.len() != self.joints.len() {
            return Err(HandError::WrongLength { expected: self.joints.len(), got: targets_rad.len() });
        }
        if let Some(joint) = targets_rad.iter().position(|t| !t.is_finite()) {
            return Err(HandError::Joint { joint, reason: format!("target {} is not finite", targets_rad[joint]) });
        }
        self.advance(now);
        for (joint, target) in self.joints.iter_mut().zip(targets_rad) {
            joint.target_rad = *target;
        }
        Ok(())
    }
}

#[cfg(test)]
#[path = "sim_tests.rs"]
mod tests;
