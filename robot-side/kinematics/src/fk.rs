//! Forward kinematics and the geometric Jacobian.

use nalgebra::{Isometry3, Matrix3, Matrix6xX, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::model::ArmModel;
use crate::{KinematicsError, MAX_DOF};

/// The end effector's geometric Jacobian at one configuration: column `i` is the end effector's twist per unit
/// velocity of joint `i`, as `[v; ω]` with `v` the linear velocity of the tip's origin and both expressed in the
/// base frame (Pinocchio's `LOCAL_WORLD_ALIGNED`).
#[derive(Debug, Clone, Copy)]
pub struct Jacobian {
    pub(crate) cols: [Vector6<f64>; MAX_DOF],
    pub(crate) n: usize,
}

impl Default for Jacobian {
    fn default() -> Self {
        Self { cols: [Vector6::zeros(); MAX_DOF], n: 0 }
    }
}

impl Jacobian {
    /// The number of columns (joints).
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when there are no columns.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Column `i`: `[v; ω]` for joint `i`.
    pub fn column(&self, i: usize) -> Vector6<f64> {
        self.cols[..self.n][i]
    }

    /// The Jacobian as a 6 × n matrix.
    pub fn to_matrix(&self) -> Matrix6xX<f64> {
        Matrix6xX::from_columns(&self.cols[..self.n])
    }
}

/// Rotation about the unit `axis` by an angle of cosine `c` and sine `s` (Rodrigues).
fn axis_rotation(axis: &Vector3<f64>, c: f64, s: f64) -> Matrix3<f64> {
    let (x, y, z) = (axis.x, axis.y, axis.z);
    let t = 1.0 - c;
    Matrix3::new(
        t * x * x + c,
        t * x * y - s * z,
        t * x * z + s * y,
        t * x * y + s * z,
        t * y * y + c,
        t * y * z - s * x,
        t * x * z - s * y,
        t * y * z + s * x,
        t * z * z + c,
    )
}

impl ArmModel {
    /// The tip's pose in the base frame at joints `q_rad`.
    pub fn fk(&self, q_rad: &[f64]) -> Result<Isometry3<f64>, KinematicsError> {
        self.check_joints(q_rad)?;
        let (r, p) = self.fk_raw(q_rad, None);
        Ok(isometry(&r, &p))
    }

    /// The tip's pose and the Jacobian at joints `q_rad`.
    pub fn fk_jacobian(&self, q_rad: &[f64]) -> Result<(Isometry3<f64>, Jacobian), KinematicsError> {
        self.check_joints(q_rad)?;
        let mut jac = Jacobian::default();
        let (r, p) = self.fk_raw(q_rad, Some(&mut jac));
        Ok((isometry(&r, &p), jac))
    }

    /// The hot path: rotation and position of the tip, and the Jacobian when asked. `q_rad` has `dof()` entries.
    pub(crate) fn fk_raw(&self, q_rad: &[f64], jac: Option<&mut Jacobian>) -> (Matrix3<f64>, Vector3<f64>) {
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        let mut axes = [(Vector3::zeros(), Vector3::zeros()); MAX_DOF];
        for ((fj, &q), axis_at) in self.flat.iter().zip(q_rad).zip(axes.iter_mut()) {
            p += r * fj.trans;
            r *= fj.rot;
            let (s, c) = q.sin_cos();
            if fj.axis_is_z {
                *axis_at = (r.column(2).into_owned(), p);
                let c0 = r.column(0).into_owned();
                let c1 = r.column(1).into_owned();
                r.set_column(0, &(c0 * c + c1 * s));
                r.set_column(1, &(c1 * c - c0 * s));
            } else {
                *axis_at = (r * fj.axis, p);
                r *= axis_rotation(&fj.axis, c, s);
            }
        }
        let (tip_r, tip_t) = &self.tip_flat;
        p += r * tip_t;
        r *= tip_r;
        if let Some(jac) = jac {
            jac.n = self.flat.len();
            for (col, (z, at)) in jac.cols.iter_mut().zip(&axes[..self.flat.len()]) {
                let v = z.cross(&(p - at));
                *col = Vector6::new(v.x, v.y, v.z, z.x, z.y, z.z);
            }
        }
        (r, p)
    }
}

pub(crate) fn isometry(r: &Matrix3<f64>, p: &Vector3<f64>) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    Isometry3::from_parts(Translation3::from(*p), rot)
}

/// The rotation vector (axis × angle, angle in [0, π]) of the rotation matrix `r`: the matrix logarithm, accurate
/// near 0 and near π.
pub fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5 * Vector3::new(r[(2, 1)] - r[(1, 2)], r[(0, 2)] - r[(2, 0)], r[(1, 0)] - r[(0, 1)]);
    let cos = (0.5 * (r.trace() - 1.0)).clamp(-1.0, 1.0);
    let sin = v.norm();
    let angle = sin.atan2(cos);
    if sin > 1e-7 {
        return v * (angle / sin);
    }
    if cos > 0.0 {
        // Near the identity angle ≈ sin: first order is exact to 1e-21.
        return v;
    }
    // Near π: the axis from the symmetric part, R + I = 2 a aᵀ (sign taken from the largest component).
    let b = (r + Matrix3::identity()) * 0.5;
    let k = (0..3).max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)])).unwrap_or(0);
    let mut axis = b.column(k).into_owned() / b[(k, k)].max(1e-300).sqrt();
    axis.normalize_mut();
    if axis.dot(&v) < 0.0 {
        axis = -axis;
    }
    axis * angle
}
