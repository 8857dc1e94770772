//! Inverse kinematics: damped least squares with joint limits, weighted position and orientation, a posture
//! term in the null space of redundant arms, warm start and restarts.
//!
//! Each iteration solves `Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e` on the weighted 6-D error `e` (position in metres,
//! orientation as a rotation vector times [`IkConfig::orientation_weight_m`]), with the Levenberg–Marquardt
//! damping `λ² = ½‖e‖² + λ₀²` of Sugihara (2011): large far from the target, vanishing at it, so the last
//! iterations are Gauss–Newton. Joints that would leave their limits are fixed at the limit and the step is
//! solved again without them (an active set), so the solver slides along a limit instead of stalling against it.
//! For arms with more than six joints a posture term `k (q_posture − q)` is projected into the null space of the
//! damped Jacobian. An attempt that has not converged within [`IkConfig::max_iterations`], or that stalls, is
//! restarted from a new seed, up to a total iteration budget; the solver reports failure rather than return a
//! configuration that misses the target.
//!
//! Nothing here allocates: all state is in fixed-size arrays of [`MAX_DOF`] entries.

use nalgebra::{Isometry3, Matrix3, Matrix6, Vector3, Vector6};

use crate::fk::{Jacobian, rotation_log};
use crate::model::ArmModel;
use crate::{KinematicsError, MAX_DOF};

/// The most the posture term moves a joint in one iteration.
const POSTURE_STEP_RAD: f64 = 0.02;

/// How the solver works; [`IkConfig::default`] suits teleoperation.
#[derive(Debug, Clone, PartialEq)]
pub struct IkConfig {
    /// A solution is within this distance of the target position.
    pub position_tolerance_m: f64,
    /// A solution is within this angle of the target orientation.
    pub orientation_tolerance_rad: f64,
    /// One radian of orientation error weighs as much as this many metres of position error.
    pub orientation_weight_m: f64,
    /// Iterations of one attempt before it is restarted.
    pub max_iterations: u32,
    /// Iterations of all attempts together: the solver's budget.
    pub max_total_iterations: u32,
    /// The damping that remains at the target (λ₀).
    pub min_damping: f64,
    /// No joint moves more than this in one iteration.
    pub max_step_rad: f64,
    /// Gain of the posture term (per iteration, 0 disables it); used only by arms with more than six joints.
    pub posture_gain: f64,
    /// Reject solutions with any joint further than this from the seed (a jump the arm could not make smoothly).
    pub max_joint_jump_rad: Option<f64>,
}

impl Default for IkConfig {
    fn default() -> Self {
        Self {
            position_tolerance_m: 1e-4,
            orientation_tolerance_rad: 1e-3,
            orientation_weight_m: 0.2,
            max_iterations: 40,
            max_total_iterations: 2000,
            min_damping: 1e-4,
            max_step_rad: 0.4,
            posture_gain: 0.05,
            max_joint_jump_rad: None,
        }
    }
}

/// A solution's figures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkReport {
    /// Iterations over all attempts.
    pub iterations: u32,
    /// Attempts after the first.
    pub restarts: u32,
    /// Distance from the target position.
    pub position_error_m: f64,
    /// Angle from the target orientation.
    pub orientation_error_rad: f64,
}

/// Why the solver found no solution.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IkFailureReason {
    /// No attempt reached the target within the budget (unreachable, or outside the joint limits).
    NotConverged,
    /// Solutions were found, but only ones too far from the seed ([`IkConfig::max_joint_jump_rad`]).
    TooFarFromSeed,
}

/// No solution: the best attempt's figures.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error(
    "no IK solution ({reason:?}): best attempt {position_error_m:.6} m and {orientation_error_rad:.6} rad from the \
     target after {iterations} iterations and {restarts} restarts"
)]
pub struct IkFailure {
    /// Why.
    pub reason: IkFailureReason,
    /// The best attempt's distance from the target position.
    pub position_error_m: f64,
    /// The best attempt's angle from the target orientation.
    pub orientation_error_rad: f64,
    /// Iterations over all attempts.
    pub iterations: u32,
    /// Attempts after the first.
    pub restarts: u32,
}

/// A failed solve: invalid input, or no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The seed or target is invalid.
    #[error(transparent)]
    Input(#[from] KinematicsError),
    /// No solution.
    #[error(transparent)]
    Failed(#[from] IkFailure),
}

/// The solver for one arm. Deterministic: restarts draw from its own seeded generator.
#[derive(Debug, Clone)]
pub struct IkSolver {
    model: ArmModel,
    config: IkConfig,
    posture: [f64; MAX_DOF],
    rng: u64,
}

struct Attempt {
    converged: bool,
    pos_err: f64,
    rot_err: f64,
    iterations: u32,
}

impl IkSolver {
    /// A solver for `model` with `config`; the posture is the middle of the joint ranges.
    pub fn new(model: ArmModel, config: IkConfig) -> Self {
        let mut posture = [0.0; MAX_DOF];
        posture[..model.dof()].copy_from_slice(&model.mid_range());
        Self { model, config, posture, rng: 0x9E37_79B9_7F4A_7C15 }
    }

    /// The arm.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &IkConfig {
        &self.config
    }

    /// The configuration, to change.
    pub fn config_mut(&mut self) -> &mut IkConfig {
        &mut self.config
    }

    /// Sets the posture the null-space term pulls toward (clamped to the limits).
    pub fn set_posture(&mut self, q_rad: &[f64]) -> Result<(), KinematicsError> {
        self.model.check_joints(q_rad)?;
        for (i, (p, &q)) in self.posture.iter_mut().zip(q_rad).enumerate() {
            *p = self.model.joints[i].clamp(q);
        }
        Ok(())
    }

    /// Reseeds the restart generator.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = seed | 1;
    }

    /// Joints reaching `target` (the tip's pose in the base frame), starting from `seed_rad`; written to
    /// `out_rad` on success. On failure `out_rad` is left as it was.
    pub fn solve(
        &mut self,
        target: &Isometry3<f64>,
        seed_rad: &[f64],
        out_rad: &mut [f64],
    ) -> Result<IkReport, IkError> {
        let n = self.model.dof();
        self.model.check_joints(seed_rad)?;
        if out_rad.len() != n {
            return Err(KinematicsError::JointCount { expected: n, got: out_rad.len() }.into());
        }
        let t = target.translation.vector;
        if !t.iter().chain(target.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err(KinematicsError::NonFinite("IK target".into()).into());
        }
        let target_r = *target.rotation.to_rotation_matrix().matrix();
        let mut q = [0.0; MAX_DOF];
        let mut best = (f64::INFINITY, f64::INFINITY);
        let mut total = 0u32;
        let mut restarts = 0u32;
        let mut too_far = false;
        loop {
            // Attempt 0 from the seed; then near the seed, then anywhere in the joint ranges.
            for i in 0..n {
                let r = self.uniform() * 2.0 - 1.0;
                let j = &self.model.joints[i];
                q[i] = match restarts {
                    0 => j.clamp(seed_rad[i]),
                    1..=3 => j.clamp(seed_rad[i] + 0.3 * f64::from(restarts) * r),
                    _ if j.is_limited() => j.lower_rad + 0.5 * (r + 1.0) * (j.upper_rad - j.lower_rad),
                    _ => seed_rad[i] + std::f64::consts::PI * r,
                };
            }
            let budget = self.config.max_iterations.min(self.config.max_total_iterations.saturating_sub(total));
            let a = self.attempt(&t, &target_r, &mut q[..n], budget);
            // At least one per attempt, so a zero per-attempt budget cannot loop forever.
            total += a.iterations.max(1);
            if a.pos_err + self.config.orientation_weight_m * a.rot_err
                < best.0 + self.config.orientation_weight_m * best.1
            {
                best = (a.pos_err, a.rot_err);
            }
            if a.converged {
                let jump_ok = self
                    .config
                    .max_joint_jump_rad
                    .is_none_or(|max| q[..n].iter().zip(seed_rad).all(|(a, b)| (a - b).abs() <= max));
                if jump_ok {
                    out_rad.copy_from_slice(&q[..n]);
                    return Ok(IkReport {
                        iterations: total,
                        restarts,
                        position_error_m: a.pos_err,
                        orientation_error_rad: a.rot_err,
                    });
                }
                too_far = true;
            }
            if total >= self.config.max_total_iterations {
                return Err(IkFailure {
                    reason: if too_far { IkFailureReason::TooFarFromSeed } else { IkFailureReason::NotConverged },
                    position_error_m: best.0,
                    orientation_error_rad: best.1,
                    iterations: total,
                    restarts,
                }
                .into());
            }
            restarts += 1;
        }
    }

    fn uniform(&mut self) -> f64 {
        // xorshift64*
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// One attempt from `q` (updated in place).
    fn attempt(&self, target_p: &Vector3<f64>, target_r: &Matrix3<f64>, q: &mut [f64], budget: u32) -> Attempt {
        let n = q.len();
        let cfg = &self.config;
        let w = cfg.orientation_weight_m;
        let redundant = n > 6 && cfg.posture_gain > 0.0;
        let mut jac = Jacobian::default();
        let mut prev_norm = f64::INFINITY;
        let mut stalls = 0;
        let mut iterations = 0;
        loop {
            let (r, p) = self.model.fk_raw(q, Some(&mut jac));
            let e_p = target_p - p;
            let e_r = rotation_log(&(target_r * r.transpose()));
            let (pos_err, rot_err) = (e_p.norm(), e_r.norm());
            if pos_err <= cfg.position_tolerance_m && rot_err <= cfg.orientation_tolerance_rad {
                return Attempt { converged: true, pos_err, rot_err, iterations };
            }
            if iterations >= budget {
                return Attempt { converged: false, pos_err, rot_err, iterations };
            }
            iterations += 1;
            let e = Vector6::new(e_p.x, e_p.y, e_p.z, w * e_r.x, w * e_r.y, w * e_r.z);
            let norm = e.norm();
            // Stalled: three iterations without a 1 % gain (a limit or a singularity holds it): restart.
            stalls = if norm > 0.99 * prev_norm { stalls + 1 } else { 0 };
            if stalls >= 3 {
                return Attempt { converged: false, pos_err, rot_err, iterations };
            }
            prev_norm = norm;
            for c in &mut jac.cols[..n] {
                c.fixed_rows_mut::<3>(3).scale_mut(w);
            }
            let damping = 0.5 * norm * norm + cfg.min_damping * cfg.min_damping;
            // The posture pulls only while far from the target, and by at most POSTURE_STEP_RAD a joint: its
            // second-order effect on the task then stays below what the last, pure Gauss–Newton steps remove.
            let use_posture = redundant
                && (pos_err > 10.0 * cfg.position_tolerance_m || rot_err > 10.0 * cfg.orientation_tolerance_rad);
            let mut free = [true; MAX_DOF];
            let mut dq = [0.0; MAX_DOF];
            let mut e_free = e;
            for _ in 0..=n {
                let mut a = Matrix6::from_diagonal_element(damping);
                for (c, _) in jac.cols[..n].iter().zip(&free).filter(|(_, f)| **f) {
                    a.syger(1.0, c, c, 1.0);
                }
                let Some(chol) = a.cholesky() else { break };
                let y = chol.solve(&e_free);
                for i in (0..n).filter(|&i| free[i]) {
                    dq[i] = jac.cols[i].dot(&y);
                }
                if use_posture {
                    // z − J⁺ J z: the posture pull with its effect on the task removed.
                    let mut jz = Vector6::zeros();
                    let mut z = [0.0; MAX_DOF];
                    for i in (0..n).filter(|&i| free[i]) {
                        z[i] = (cfg.posture_gain * (self.posture[i] - q[i])).clamp(-POSTURE_STEP_RAD, POSTURE_STEP_RAD);
                        jz += jac.cols[i] * z[i];
                    }
                    let y = chol.solve(&jz);
                    for i in (0..n).filter(|&i| free[i]) {
                        dq[i] += z[i] - jac.cols[i].dot(&y);
                    }
                }
                let largest = dq[..n].iter().fold(0.0f64, |m, d| m.max(d.abs()));
                if largest > cfg.max_step_rad {
                    let s = cfg.max_step_rad / largest;
                    dq[..n].iter_mut().for_each(|d| *d *= s);
                }
                // A joint pushed past its limit moves to the limit and stays there; the others are solved
                // again for what is left of the error.
                let mut hit = false;
                for i in 0..n {
                    let j = &self.model.joints[i];
                    if free[i] && !j.contains(q[i] + dq[i]) {
                        free[i] = false;
                        hit = true;
                        dq[i] = j.clamp(q[i] + dq[i]) - q[i];
                        e_free -= jac.cols[i] * dq[i];
                    }
                }
                if !hit {
                    break;
                }
            }
            for i in 0..n {
                q[i] = self.model.joints[i].clamp(q[i] + dq[i]);
            }
        }
    }
}

/// Distance and angle between two poses.
pub fn pose_error(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
    let d = (a.translation.vector - b.translation.vector).norm();
    (d, a.rotation.angle_to(&b.rotation))
}
