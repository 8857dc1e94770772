//! Arm models: a serial chain of revolute joints from a base link to a tip link.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::{KinematicsError, MAX_DOF};

/// How a joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotates between its lower and upper limit.
    Revolute,
    /// Rotates without a position limit.
    Continuous,
}

/// One joint of the chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name in the URDF.
    pub name: String,
    /// Revolute or continuous.
    pub kind: JointKind,
    /// The joint frame in its parent joint's frame (fixed joints before it folded in).
    pub origin: Isometry3<f64>,
    /// The rotation axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit; `-inf` for a continuous joint.
    pub lower_rad: f64,
    /// Upper position limit; `+inf` for a continuous joint.
    pub upper_rad: f64,
    /// The fastest the joint may move.
    pub max_velocity_rad_s: f64,
    /// The fastest the joint may accelerate (URDF does not carry it: from the arm's documentation or a default).
    pub max_acceleration_rad_s2: f64,
}

impl Joint {
    /// True when `q_rad` is within the joint's limits (always, for a continuous joint).
    pub fn contains(&self, q_rad: f64) -> bool {
        q_rad >= self.lower_rad && q_rad <= self.upper_rad
    }

    /// `q_rad` clamped to the joint's limits.
    pub fn clamp(&self, q_rad: f64) -> f64 {
        q_rad.clamp(self.lower_rad, self.upper_rad)
    }

    /// True for a joint with finite limits.
    pub fn is_limited(&self) -> bool {
        self.kind == JointKind::Revolute
    }
}

/// A serial arm: joints from the base link to the tip link, and the fixed transform from the last joint to the tip.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    /// The model's name (`gen3`, `fr5`, or the URDF's robot name).
    pub name: String,
    /// The base link the poses are expressed in.
    pub base_link: String,
    /// The link whose pose is the end effector's.
    pub tip_link: String,
    /// The joints, base to tip.
    pub joints: Vec<Joint>,
    /// The tip in the last joint's frame (after its rotation).
    pub tip: Isometry3<f64>,
    /// Per joint: the origin's rotation as a matrix and its translation, precomputed for the hot path.
    pub(crate) flat: Vec<FlatJoint>,
    pub(crate) tip_flat: (Matrix3<f64>, Vector3<f64>),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct FlatJoint {
    pub rot: Matrix3<f64>,
    pub trans: Vector3<f64>,
    pub axis: Vector3<f64>,
    /// The axis is the joint frame's z: the rotation is a cheap column mix.
    pub axis_is_z: bool,
}

/// The Kinova Gen3 7-DoF URDF (kinematics only), as shipped.
pub const GEN3_URDF: &str = include_str!("../arms/gen3.urdf");
/// The Fairino FR5 URDF (kinematics only), as shipped.
pub const FR5_URDF: &str = include_str!("../arms/fr5.urdf");

/// The arms built in: name, URDF, tip link, acceleration limit for every joint.
const BUILTIN: &[(&str, &str, &str, f64)] = &[
    // Acceleration: MoveIt's `max_acceleration: 8.6` for every joint of the Gen3
    // (kortex_moveit_config joint_limits.yaml).
    ("gen3", GEN3_URDF, "end_effector_link", 8.6),
    // The FR5's documentation gives no joint acceleration; 5 rad/s² is a conservative choice for teleoperation.
    ("fr5", FR5_URDF, "wrist3_link", 5.0),
];

/// The acceleration limit given to joints of a URDF that names none.
pub const DEFAULT_MAX_ACCELERATION_RAD_S2: f64 = 5.0;

impl ArmModel {
    /// The names of the built-in arms.
    pub fn builtin_names() -> impl Iterator<Item = &'static str> {
        BUILTIN.iter().map(|b| b.0)
    }

    /// A built-in arm by name (`gen3`, `fr5`).
    pub fn builtin(name: &str) -> Result<Self, KinematicsError> {
        let (_, urdf, tip, accel) = BUILTIN.iter().find(|b| b.0 == name).ok_or_else(|| {
            KinematicsError::UnknownArm(name.to_owned(), Self::builtin_names().collect::<Vec<_>>().join(", "))
        })?;
        let mut model = Self::from_urdf(urdf, None, Some(tip))?;
        model.name = name.to_owned();
        for j in &mut model.joints {
            j.max_acceleration_rad_s2 = *accel;
        }
        Ok(model)
    }

    /// A built-in arm by name, or else the URDF file at that path (its chain from the root link to its only leaf).
    pub fn load(name_or_path: &str) -> Result<Self, KinematicsError> {
        if BUILTIN.iter().any(|b| b.0 == name_or_path) {
            return Self::builtin(name_or_path);
        }
        let path = std::path::Path::new(name_or_path);
        if path.extension().is_some_and(|e| e == "urdf") || path.exists() {
            let text =
                std::fs::read_to_string(path).map_err(|e| KinematicsError::Io(format!("{}: {e}", path.display())))?;
            return Self::from_urdf(&text, None, None);
        }
        Self::builtin(name_or_path)
    }

    /// The chain of `urdf` from `base` (default: the root link) to `tip` (default: the only leaf link).
    pub fn from_urdf(urdf: &str, base: Option<&str>, tip: Option<&str>) -> Result<Self, KinematicsError> {
        crate::urdf::chain(urdf, base, tip)
    }

    /// Builds a model from its parts (precomputing the hot-path form).
    pub fn new(
        name: String,
        base_link: String,
        tip_link: String,
        joints: Vec<Joint>,
        tip: Isometry3<f64>,
    ) -> Result<Self, KinematicsError> {
        if joints.is_empty() {
            return Err(KinematicsError::Model(format!("{name}: no movable joint between {base_link} and {tip_link}")));
        }
        if joints.len() > MAX_DOF {
            return Err(KinematicsError::Model(format!(
                "{name}: {} joints; at most {MAX_DOF} are supported",
                joints.len()
            )));
        }
        for j in &joints {
            let finite = j.origin.translation.vector.iter().all(|v| v.is_finite())
                && j.origin.rotation.coords.iter().all(|v| v.is_finite());
            if !finite || j.lower_rad.is_nan() || j.upper_rad.is_nan() || j.lower_rad > j.upper_rad {
                return Err(KinematicsError::Model(format!("{name}: joint {} has invalid origin or limits", j.name)));
            }
            if !(j.max_velocity_rad_s > 0.0 && j.max_acceleration_rad_s2 > 0.0) {
                return Err(KinematicsError::Model(format!(
                    "{name}: joint {} needs positive velocity and acceleration limits",
                    j.name
                )));
            }
        }
        let flat = joints
            .iter()
            .map(|j| FlatJoint {
                rot: *j.origin.rotation.to_rotation_matrix().matrix(),
                trans: j.origin.translation.vector,
                axis: j.axis.into_inner(),
                axis_is_z: (j.axis.into_inner() - Vector3::z()).norm() < 1e-15,
            })
            .collect();
        let tip_flat = (*tip.rotation.to_rotation_matrix().matrix(), tip.translation.vector);
        Ok(Self { name, base_link, tip_link, joints, tip, flat, tip_flat })
    }

    /// The number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The middle of every joint's range (0 for continuous joints).
    pub fn mid_range(&self) -> Vec<f64> {
        self.joints.iter().map(|j| if j.is_limited() { 0.5 * (j.lower_rad + j.upper_rad) } else { 0.0 }).collect()
    }

    /// Checks that `q_rad` has one finite value per joint.
    pub fn check_joints(&self, q_rad: &[f64]) -> Result<(), KinematicsError> {
        if q_rad.len() != self.dof() {
            return Err(KinematicsError::JointCount { expected: self.dof(), got: q_rad.len() });
        }
        if let Some(i) = q_rad.iter().position(|q| !q.is_finite()) {
            return Err(KinematicsError::NonFinite(format!("joint {} ({})", i, self.joints[i].name)));
        }
        Ok(())
    }
}

/// A pose from position and a w, x, y, z quaternion (normalised).
pub fn pose_from_parts(position_m: [f64; 3], quat_wxyz: [f64; 4]) -> Result<Isometry3<f64>, KinematicsError> {
    let [w, x, y, z] = quat_wxyz;
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if !(norm.is_finite() && norm > 1e-9) || position_m.iter().any(|p| !p.is_finite()) {
        return Err(KinematicsError::NonFinite("pose".into()));
    }
    Ok(Isometry3::from_parts(Translation3::from(Vector3::from(position_m)), UnitQuaternion::from_quaternion(q)))
}

/// The position and the w, x, y, z quaternion of `pose` (w ≥ 0).
pub fn pose_parts(pose: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    ([t.x, t.y, t.z], [s * q.w, s * q.i, s * q.j, s * q.k])
}
