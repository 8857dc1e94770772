//! Robot hand drivers behind one trait, a simulated hand that holds an object, and the safety limits that wrap
//! any driver.
//!
//! Everything here is synchronous and free of glove concepts: a hand is a vector of joints, commanded in radians,
//! read back as positions (rad) and currents (mA). Time is an input (`now`, the time since the driver started)
//! so that the simulator, and every test built on it, is deterministic.
//!
//! # Layout
//! - this module: the [`HandDriver`] trait, [`HandReading`], [`JointLimit`] and [`HandError`].
//! - [`sim`]: [`SimHand`], a first-order servo model per joint with an optional object contact that blocks closing
//!   and makes the current rise with how hard the joint is pushed into it; plus fault injection.
//! - [`safety`]: [`SafetyLimits`], a wrapper for any driver that clamps targets to the joint limits, limits joint
//!   speed, replaces non-finite targets and rejects wrong-length commands, counting what it did.
//! - [`dynamixel`]: [`DynamixelHand`], a hand of Dynamixel servos on one Protocol 2.0 bus (the LEAP Hand), set up
//!   from a TOML [`DynamixelHandConfig`].
//!
//! # Conventions
//! Currents are signed: positive while the joint is pushed toward larger angles, negative toward smaller ones (like
//! the Dynamixel *Present Current*). Use the magnitude to detect contact.
//!
//! A joint that cannot be measured (a servo that did not answer, or reports a hardware error) does not fail the
//! whole reading: it is listed in [`HandReading::faults`] and the other joints are still read. [`HandDriver::read`]
//! fails only when the hand as a whole cannot be read (e.g. the port is gone).

use std::time::Duration;

pub mod dynamixel;
pub mod safety;
pub mod sim;

pub use dynamixel::{DynamixelHand, DynamixelHandConfig, ServoJoint};
pub use safety::{SafetyCounters, SafetyLimits};
pub use sim::{SimHand, SimHandConfig, SimJoint};

/// A robot hand: a fixed number of position-controlled joints.
pub trait HandDriver: Send {
    /// The number of joints (the length of every command and reading).
    fn joint_count(&self) -> usize;
    /// Read measured positions (rad) and currents (mA) at time `now` (time since the driver started; time is an
    /// input so sims are deterministic).
    fn read(&mut self, now: Duration) -> Result<HandReading, HandError>;
    /// Command joint targets (rad).
    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError>;
    /// True if `read` and `command` return within microseconds without waiting on any I/O (a simulator). The robot
    /// agent then handles glove frames right in Zenoh's receive callback; a hand on a bus (a transaction takes about
    /// a millisecond) is driven from the agent's own thread instead.
    fn is_immediate(&self) -> bool {
        false
    }
    /// True for a hand whose bus cycle (command and read) is longer than the glove's period, such as the Inspire
    /// RH56 over Modbus RTU: the agent then commands only the newest of the glove frames waiting for it, rather
    /// than working through a backlog that only grows.
    fn coalesces_backlog(&self) -> bool {
        false
    }
}

impl<D: HandDriver + ?Sized> HandDriver for Box<D> {
    fn joint_count(&self) -> usize {
        (**self).joint_count()
    }

    fn read(&mut self, now: Duration) -> Result<HandReading, HandError> {
        (**self).read(now)
    }

    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        (**self).command(now, targets_rad)
    }

    fn is_immediate(&self) -> bool {
        (**self).is_immediate()
    }

    fn coalesces_backlog(&self) -> bool {
        (**self).coalesces_backlog()
    }
}

/// One reading of the hand's joints.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct HandReading {
    /// Measured joint positions, in radians, one per joint.
    pub positions_rad: Vec<f32>,
    /// Measured joint currents, in mA, one per joint (signed, see the [crate documentation](crate)).
    pub currents_ma: Vec<f32>,
    /// Measured contact forces, in N, one per joint, where the hand has force sensors (the Inspire RH56's
    /// FORCE_ACT); empty for a hand without them.
    pub forces_n: Vec<f32>,
    /// Joints that could not be measured properly in this reading (empty when all is well). A faulted joint's
    /// entries in `positions_rad` and `currents_ma` are the driver's best substitute (documented per driver, e.g.
    /// the last good position), not a measurement.
    pub faults: Vec<JointFault>,
}

impl HandReading {
    /// Whether `joint` is listed in [`HandReading::faults`].
    pub fn is_faulted(&self, joint: usize) -> bool {
        self.faults.iter().any(|f| f.joint == joint)
    }
}

/// One joint that could not be measured properly in a [`HandReading`].
#[derive(Debug, Clone, PartialEq)]
pub struct JointFault {
    /// The joint's index.
    pub joint: usize,
    /// The servo's bus id, for hands of bus servos (`None` for other hands, e.g. the simulator).
    pub id: Option<u8>,
    /// What went wrong, for humans (e.g. "no reply to the fast sync read", "hardware error status 0x20 (overload)").
    pub reason: String,
}

impl std::fmt::Display for JointFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.id {
            Some(id) => write!(f, "joint {} (servo id {id}): {}", self.joint, self.reason),
            None => write!(f, "joint {}: {}", self.joint, self.reason),
        }
    }
}

/// A joint's range of motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    /// Lower limit, in radians.
    pub min_rad: f32,
    /// Upper limit, in radians.
    pub max_rad: f32,
}

impl JointLimit {
    /// A limit from `min_rad` to `max_rad`.
    pub const fn new(min_rad: f32, max_rad: f32) -> Self {
        Self { min_rad, max_rad }
    }

    /// `value` clamped into the limit. Unlike [`f32::clamp`] this never panics (an inverted limit yields
    /// `max_rad`); NaN stays NaN.
    pub fn clamp(&self, value: f32) -> f32 {
        if value.is_nan() { value } else { value.max(self.min_rad).min(self.max_rad) }
    }

    /// Whether `value` lies within the limit (inclusive).
    pub fn contains(&self, value: f32) -> bool {
        value >= self.min_rad && value <= self.max_rad
    }

    /// Whether the limit is usable: both ends finite and `min_rad < max_rad`.
    pub fn is_valid(&self) -> bool {
        self.min_rad.is_finite() && self.max_rad.is_finite() && self.min_rad < self.max_rad
    }
}

/// Why a hand operation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HandError {
    /// A command or configuration had the wrong number of joints.
    #[error("wrong number of joints: expected {expected}, got {got}")]
    WrongLength {
        /// The hand's joint count.
        expected: usize,
        /// The length given.
        got: usize,
    },
    /// One joint failed (a servo fault, a bad limit, an unusable reading).
    #[error("joint {joint}: {reason}")]
    Joint {
        /// The joint's index.
        joint: usize,
        /// What went wrong.
        reason: String,
    },
    /// A setting that is not per joint is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// Talking to the hand failed (bus, port, network).
    #[error("hand I/O error: {0}")]
    Io(String),
}
