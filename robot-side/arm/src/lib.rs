//! The arm side of teleoperation.
//!
//! - [`ArmDriver`]: the small trait every arm sits behind (a Kortex low-level driver, a Fairino `ServoJ` driver),
//!   with [`SimArm`] beside it.
//! - [`ArmLimits`]: wraps any driver so no command leaves the position, velocity and acceleration limits.
//! - [`Teleop`]: the clutch, the workspace box, IK at its own rate and the interpolation to the arm's rate,
//!   through a [`Follower`] that also brings the arm to a stop when the pose goes stale.

mod driver;
mod follower;
mod limits;
mod teleop;

pub use driver::{ArmCommand, ArmDriver, ArmError, ArmReading, SimArm};
pub use follower::Follower;
pub use limits::{ArmLimits, JointLimits, LimitCounters};
pub use teleop::{
    Frame, IkTick, MAX_CATCH_UP_PERIODS, PoseInput, Teleop, TeleopConfig, TeleopConfigError, TeleopCounters,
    TeleopError,
};

#[cfg(test)]
mod tests;
