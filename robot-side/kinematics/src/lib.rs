//! Kinematics of serial arms for teleoperation: models from URDF, forward kinematics, the geometric Jacobian and
//! inverse kinematics. Synchronous, no I/O, and allocation-free on the hot path (fixed arrays of [`MAX_DOF`]).
//!
//! - [`ArmModel`]: a chain of revolute and continuous joints from a base link to a tip link, read from a URDF
//!   ([`ArmModel::from_urdf`]) or built in ([`ArmModel::builtin`]: the Kinova Gen3 7-DoF and the Fairino FR5).
//! - [`ArmModel::fk`], [`ArmModel::fk_jacobian`]: the tip's pose and its Jacobian in the base frame, checked
//!   against Pinocchio in the test suite.
//! - [`IkSolver`]: damped least squares with limits, weights, a null-space posture term and restarts.

mod fk;
mod ik;
mod model;
mod urdf;

pub use fk::{Jacobian, rotation_log};
pub use ik::{IkConfig, IkError, IkFailure, IkFailureReason, IkReport, IkSolver, pose_error};
pub use model::{
    ArmModel, DEFAULT_MAX_ACCELERATION_RAD_S2, FR5_URDF, GEN3_URDF, Joint, JointKind, pose_from_parts, pose_parts,
};
pub use nalgebra;
pub use nalgebra::{Isometry3, UnitQuaternion, Vector3};

/// The most joints a chain may have.
pub const MAX_DOF: usize = 12;

/// A model or input the kinematics cannot use.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum KinematicsError {
    /// The URDF is malformed or has no usable chain.
    #[error("URDF: {0}")]
    Urdf(String),
    /// The chain cannot be used.
    #[error("arm model: {0}")]
    Model(String),
    /// No built-in arm of that name.
    #[error("no built-in arm {0:?} (built in: {1}) and no URDF file of that name")]
    UnknownArm(String, String),
    /// A file could not be read.
    #[error("{0}")]
    Io(String),
    /// Wrong number of joint values.
    #[error("expected {expected} joint values, got {got}")]
    JointCount {
        /// The arm's joints.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A NaN or infinite input.
    #[error("{0} is not finite")]
    NonFinite(String),
}

#[cfg(test)]
mod tests;
