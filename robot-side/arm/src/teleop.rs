//! Teleoperation: from the wrist pose to the arm's joint commands.
//!
//! - **Clutch.** When teleoperation engages, the hand's pose in the tracker's world and the arm tip's pose are
//!   latched; from then on the tip moves by the hand's motion since that moment (rotated into the arm's base frame
//!   and scaled), so engaging never moves the arm. If the pose goes stale the clutch releases and the arm
//!   decelerates to a stop; it re-engages at the pose where tracking resumes.
//! - **Workspace.** The tip's target position is clamped to a box in the base frame.
//! - **IK** runs at [`TeleopConfig::ik_rate_hz`] (20 Hz as in the paper, up to 1 kHz), warm-started from the
//!   previous solution, rejecting solutions that jump.
//! - **Interpolation.** Between IK solutions the joint reference moves linearly from the previous solution to the
//!   new one over one IK period; a [`Follower`] turns it into a command at the arm's rate within velocity and
//!   acceleration limits.

use std::time::{Duration, Instant};

use dexmouse_kinematics::{ArmModel, IkConfig, IkError, IkSolver, Isometry3, UnitQuaternion, Vector3};
use serde::Deserialize;

use crate::driver::{ArmCommand, ArmReading};
use crate::follower::Follower;
use crate::limits::JointLimits;

/// A fixed transform in a config file: translation and roll, pitch, yaw (URDF's convention).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Frame {
    /// Translation, m.
    #[serde(default)]
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw (fixed axes x, y, z), rad.
    #[serde(default)]
    pub rpy: [f64; 3],
}

impl Frame {
    /// As an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.xyz;
        let [r, p, yaw] = self.rpy;
        Isometry3::from_parts(Vector3::new(x, y, z).into(), UnitQuaternion::from_euler_angles(r, p, yaw))
    }
}

/// How teleoperation maps the wrist to the arm (the `[teleop]` table of a rig config).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TeleopConfig {
    /// IK solves per second (1 to 1000).
    pub ik_rate_hz: f64,
    /// The arm driver's command rate.
    pub control_rate_hz: f64,
    /// The robot hand's frame in the tracker's body frame (the tracker's mount on the operator's hand).
    pub tracker_to_hand: Frame,
    /// The rotation from the tracker's world frame to the arm's base frame (only `rpy` is used).
    pub base_from_tracker_world: Frame,
    /// Hand motion is scaled by this before it moves the tip.
    pub motion_scale: f64,
    /// Lower corner of the workspace box in the base frame.
    pub workspace_min_m: [f64; 3],
    /// Upper corner of the workspace box.
    pub workspace_max_m: [f64; 3],
    /// A pose older than this releases the clutch.
    pub pose_stale_after_ms: u64,
    /// The fraction of each joint's velocity and acceleration limit teleoperation may use.
    pub speed_scale: f64,
    /// How fast the follower corrects a position error, 1/s.
    pub follow_gain_per_s: f64,
    /// IK solutions moving any joint further than this from the previous one are rejected.
    pub max_ik_jump_rad: f64,
}

impl Default for TeleopConfig {
    fn default() -> Self {
        Self {
            ik_rate_hz: 20.0,
            control_rate_hz: 1000.0,
            tracker_to_hand: Frame::default(),
            base_from_tracker_world: Frame::default(),
            motion_scale: 1.0,
            workspace_min_m: [-0.9, -0.9, 0.0],
            workspace_max_m: [0.9, 0.9, 1.2],
            pose_stale_after_ms: 100,
            speed_scale: 0.5,
            follow_gain_per_s: 20.0,
            max_ik_jump_rad: 0.5,
        }
    }
}

/// The first bad value of a [`TeleopConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeleopConfigError {
    /// A value outside its range (or not finite).
    #[error("{name} = {value} is not in {min}..={max}")]
    OutOfRange {
        /// The field.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The smallest allowed.
        min: f64,
        /// The largest allowed.
        max: f64,
    },
    /// IK would run faster than the commands it feeds.
    #[error("ik_rate_hz {ik_rate_hz} is above control_rate_hz {control_rate_hz}")]
    IkFasterThanControl {
        /// IK solves per second.
        ik_rate_hz: f64,
        /// Arm commands per second.
        control_rate_hz: f64,
    },
    /// `base_from_tracker_world` has a translation.
    #[error("base_from_tracker_world is a rotation: its xyz must be 0 (only rpy is used)")]
    BaseTranslation,
    /// A workspace box that is empty (or not finite) along `axis`.
    #[error("workspace_min_m[{axis}] must be below workspace_max_m[{axis}]")]
    EmptyWorkspace {
        /// 0, 1 or 2 (x, y, z).
        axis: usize,
    },
    /// A frame with a non-finite number.
    #[error("tracker_to_hand and base_from_tracker_world must be finite")]
    NonFiniteFrame,
}

impl TeleopConfig {
    /// Checks the values, naming the first bad one.
    pub fn validate(&self) -> Result<(), TeleopConfigError> {
        let in_range = |name: &'static str, value: f64, min: f64, max: f64| {
            if value.is_finite() && value >= min && value <= max {
                Ok(())
            } else {
                Err(TeleopConfigError::OutOfRange { name, value, min, max })
            }
        };
        in_range("ik_rate_hz", self.ik_rate_hz, 1.0, 1000.0)?;
        in_range("control_rate_hz", self.control_rate_hz, 10.0, 4000.0)?;
        if self.ik_rate_hz > self.control_rate_hz {
            return Err(TeleopConfigError::IkFasterThanControl {
                ik_rate_hz: self.ik_rate_hz,
                control_rate_hz: self.control_rate_hz,
            });
        }
        in_range("motion_scale", self.motion_scale, 0.01, 10.0)?;
        in_range("speed_scale", self.speed_scale, 0.01, 1.0)?;
        in_range("follow_gain_per_s", self.follow_gain_per_s, 0.1, 1000.0)?;
        in_range("max_ik_jump_rad", self.max_ik_jump_rad, 0.01, 6.3)?;
        in_range("pose_stale_after_ms", self.pose_stale_after_ms as f64, 10.0, 1000.0)?;
        if self.base_from_tracker_world.xyz != [0.0; 3] {
            return Err(TeleopConfigError::BaseTranslation);
        }
        for k in 0..3 {
            let (lo, hi) = (self.workspace_min_m[k], self.workspace_max_m[k]);
            if !lo.is_finite() || !hi.is_finite() || lo >= hi {
                return Err(TeleopConfigError::EmptyWorkspace { axis: k });
            }
        }
        let all =
            self.tracker_to_hand.xyz.iter().chain(&self.tracker_to_hand.rpy).chain(&self.base_from_tracker_world.rpy);
        if all.clone().any(|v| !v.is_finite()) {
            return Err(TeleopConfigError::NonFiniteFrame);
        }
        Ok(())
    }

    /// The IK period.
    pub fn ik_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.ik_rate_hz)
    }

    /// The arm's command period.
    pub fn control_period(&self) -> Duration {
        Duration::from_secs_f64(1.0 / self.control_rate_hz)
    }
}

/// The wrist pose as teleoperation sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseInput {
    /// The tracker's pose in the tracker's world frame.
    pub tracker_in_world: Isometry3<f64>,
    /// How long ago it was received.
    pub age: Duration,
    /// The tracker reports it as tracked.
    pub tracked: bool,
    /// The tracker's sequence number: a new one is a new measurement. IK does not solve the same measurement twice.
    pub seq: u64,
}

/// The most periods one late cycle catches up: a cycle a few milliseconds late (a busy machine) keeps the arm on its
/// reference, and one after a long stall still moves it by at most this many periods of velocity-limited motion
/// (5 ms at 1 kHz: under 4 mrad on a Gen3 joint at half speed). Longer stalls make the arm lag, never jump.
pub const MAX_CATCH_UP_PERIODS: f64 = 5.0;

/// One IK solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTick {
    /// The tip target (after the workspace box).
    pub target: Isometry3<f64>,
    /// Whether IK found a solution.
    pub solved: bool,
    /// Wall time of the solve (a measurement, not an input to the control).
    pub solve_ns: u64,
    /// Distance from the target to the tip's measured position.
    pub tracking_error_m: f64,
}

/// Counters of teleoperation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TeleopCounters {
    /// Times the clutch engaged.
    pub engagements: u64,
    /// Times the pose went stale (or untracked) while engaged.
    pub pose_losses: u64,
    /// IK solves.
    pub ik_solves: u64,
    /// IK solves without a solution.
    pub ik_failures: u64,
    /// Targets moved into the workspace box.
    pub workspace_clamped: u64,
}

#[derive(Debug, Clone, Copy)]
struct Clutch {
    hand0: Isometry3<f64>,
    tip0: Isometry3<f64>,
    /// The workspace box for this engagement: the configured one, grown to include where the tip was when the
    /// clutch engaged (so engaging outside the box does not pull the arm into it).
    box_min_m: [f64; 3],
    box_max_m: [f64; 3],
}

/// Why teleoperation cannot start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeleopError {
    /// The configuration is invalid.
    #[error("teleop config: {0}")]
    Config(#[from] TeleopConfigError),
    /// The start configuration does not fit the arm.
    #[error(transparent)]
    Kinematics(#[from] dexmouse_kinematics::KinematicsError),
}

/// The controller from wrist pose to arm commands. Time is an input: call [`Teleop::step`] once per control
/// cycle with the time since start.
pub struct Teleop {
    model: ArmModel,
    config: TeleopConfig,
    ik: IkSolver,
    follower: Follower,
    base_from_world: UnitQuaternion<f64>,
    tracker_to_hand: Isometry3<f64>,
    want_engaged: bool,
    clutch: Option<Clutch>,
    goal_prev: Vec<f64>,
    goal: Vec<f64>,
    goal_at: Option<Duration>,
    /// How long the current segment from `goal_prev` to `goal` takes: the time since the solve before, at least one
    /// IK period (more when the pose comes slower than IK runs).
    segment_s: f64,
    last_seq: Option<u64>,
    next_ik: Duration,
    last_now: Option<Duration>,
    reference: (Vec<f64>, Vec<f64>),
    command: ArmCommand,
    counters: TeleopCounters,
}

impl Teleop {
    /// A controller for `model`, with the arm at rest at `start_rad`, not engaged.
    pub fn new(model: ArmModel, config: TeleopConfig, start_rad: &[f64]) -> Result<Self, TeleopError> {
        config.validate()?;
        model.check_joints(start_rad)?;
        let limits = JointLimits::of(&model, config.speed_scale);
        let ik_config = IkConfig {
            max_joint_jump_rad: Some(config.max_ik_jump_rad),
            // IK runs on the arm's command thread: even a failing solve (the whole budget, ~0.1-0.3 ms in a release
            // build) must stay well inside one 1 ms command period.
            max_total_iterations: 200,
            ..IkConfig::default()
        };
        let mut ik = IkSolver::new(model.clone(), ik_config);
        ik.set_posture(start_rad)?;
        let n = model.dof();
        Ok(Self {
            base_from_world: config.base_from_tracker_world.isometry().rotation,
            tracker_to_hand: config.tracker_to_hand.isometry(),
            follower: Follower::new(start_rad, limits, config.follow_gain_per_s),
            ik,
            want_engaged: false,
            clutch: None,
            goal_prev: start_rad.to_vec(),
            goal: start_rad.to_vec(),
            goal_at: None,
            segment_s: config.ik_period().as_secs_f64(),
            last_seq: None,
            next_ik: Duration::ZERO,
            last_now: None,
            reference: (vec![0.0; n], vec![0.0; n]),
            command: ArmCommand { positions_rad: start_rad.to_vec(), velocities_rad_s: vec![0.0; n] },
            counters: TeleopCounters::default(),
            model,
            config,
        })
    }

    /// The arm.
    pub fn model(&self) -> &ArmModel {
        &self.model
    }

    /// The configuration.
    pub fn config(&self) -> &TeleopConfig {
        &self.config
    }

    /// Follow the wrist from the next fresh pose on, relative to the pose held then.
    pub fn engage(&mut self) {
        self.want_engaged = true;
    }

    /// Stop following: the arm decelerates to a stop and holds.
    pub fn release(&mut self) {
        self.want_engaged = false;
        self.clutch = None;
        self.goal_at = None;
    }

    /// True while the arm follows the wrist.
    pub fn is_engaged(&self) -> bool {
        self.clutch.is_some()
    }

    /// True when the command is at rest.
    pub fn is_stopped(&self) -> bool {
        self.follower.is_stopped()
    }

    /// Counters.
    pub fn counters(&self) -> TeleopCounters {
        self.counters
    }

    /// The last command.
    pub fn command(&self) -> &ArmCommand {
        &self.command
    }

    /// Restarts the command from what was last sent to the arm (after a driver error, for example), so the next
    /// command continues it; the current IK segment is dropped and the clutch re-engages. Ignored unless both have
    /// one finite value per joint.
    pub fn resync(&mut self, sent_rad: &[f64], sent_rad_s: &[f64]) {
        let n = self.model.dof();
        let ok = |v: &[f64]| v.len() == n && v.iter().all(|x| x.is_finite());
        if ok(sent_rad) && ok(sent_rad_s) {
            self.follower.reset_moving(sent_rad, sent_rad_s);
            self.goal.copy_from_slice(sent_rad);
            self.goal_prev.copy_from_slice(sent_rad);
            self.goal_at = None;
            self.clutch = None;
        }
    }

    /// One control cycle at `now` that follows joint targets instead of the wrist (a replayed recording): toward
    /// `target` (positions, and the velocity they move at) within the follower's limits, from wherever the command
    /// is; with `None` (no fresh target) the command decelerates to a stop and holds. The clutch is released.
    pub fn follow_joints(&mut self, now: Duration, target: Option<(&[f64], &[f64])>) {
        let period = self.config.control_period().as_secs_f64();
        let dt = match self.last_now.replace(now) {
            Some(last) => now.saturating_sub(last).as_secs_f64().min(MAX_CATCH_UP_PERIODS * period),
            None => period,
        };
        self.clutch = None;
        self.goal_at = None;
        let n = self.model.dof();
        match target.filter(|(q, v)| q.len() == n && v.len() == n && q.iter().chain(v.iter()).all(|x| x.is_finite())) {
            Some(reference) => self.follower.step(dt, Some(reference)),
            None => self.follower.step(dt, None),
        }
        self.command.positions_rad.copy_from_slice(self.follower.position());
        self.command.velocities_rad_s.copy_from_slice(self.follower.velocity());
    }

    /// One control cycle at `now`: the command to send, and the IK solve if one ran.
    pub fn step(&mut self, now: Duration, measured: &ArmReading, pose: Option<&PoseInput>) -> Option<IkTick> {
        let period = self.config.control_period().as_secs_f64();
        // However late a cycle comes, the command moves at most MAX_CATCH_UP_PERIODS periods' worth: never a jump.
        let dt = match self.last_now.replace(now) {
            Some(last) => now.saturating_sub(last).as_secs_f64().min(MAX_CATCH_UP_PERIODS * period),
            None => period,
        };
        let stale_after = Duration::from_millis(self.config.pose_stale_after_ms);
        let fresh = pose.filter(|p| p.tracked && p.age <= stale_after);
        let mut tick = None;
        match (self.want_engaged, self.clutch.is_some(), fresh) {
            // Engage only at rest (an arm still braking from a lost pose would overshoot the latch point), where the
            // arm is being driven: the target starts equal to the command.
            (true, false, Some(p)) if self.follower.is_stopped() => {
                let tip0 = self.fk_or_identity(self.follower.position());
                let t = tip0.translation.vector;
                let (mut box_min_m, mut box_max_m) = (self.config.workspace_min_m, self.config.workspace_max_m);
                for k in 0..3 {
                    box_min_m[k] = box_min_m[k].min(t[k]);
                    box_max_m[k] = box_max_m[k].max(t[k]);
                }
                if box_min_m != self.config.workspace_min_m || box_max_m != self.config.workspace_max_m {
                    tracing::warn!("the tip {t:?} is outside the workspace box: it may come in, not go further out");
                }
                let hand0 = p.tracker_in_world * self.tracker_to_hand;
                self.clutch = Some(Clutch { hand0, tip0, box_min_m, box_max_m });
                self.goal.copy_from_slice(self.follower.position());
                self.goal_prev.copy_from_slice(self.follower.position());
                self.goal_at = None;
                self.last_seq = None;
                self.next_ik = now;
                self.counters.engagements += 1;
                tracing::info!("teleoperation clutch engaged at the arm's current pose");
            }
            (_, true, None) => {
                self.clutch = None;
                self.goal_at = None;
                self.counters.pose_losses += 1;
                if self.counters.pose_losses == 1 {
                    tracing::warn!(
                        "wrist pose stale or untracked: the arm stops and holds; the clutch re-engages when it is back \
                         (further losses are only counted)"
                    );
                }
            }
            _ => {}
        }
        if let (Some(clutch), Some(p)) = (self.clutch, fresh) {
            // An IK slot is used only by a new measurement: one arriving just after a slot is solved at once.
            if now >= self.next_ik && self.last_seq != Some(p.seq) {
                self.next_ik += self.config.ik_period();
                if self.next_ik <= now {
                    self.next_ik = now + self.config.ik_period();
                }
                self.last_seq = Some(p.seq);
                tick = Some(self.solve(now, &clutch, p, measured));
            }
        }
        let segment = self.segment_s;
        match self.goal_at {
            Some(at) if self.clutch.is_some() => {
                let alpha = (now.saturating_sub(at).as_secs_f64() / segment).min(1.0);
                let (r, rv) = &mut self.reference;
                for i in 0..self.goal.len() {
                    let span = self.goal[i] - self.goal_prev[i];
                    r[i] = self.goal_prev[i] + alpha * span;
                    rv[i] = if alpha < 1.0 { span / segment } else { 0.0 };
                }
                self.follower.step(dt, Some((&self.reference.0, &self.reference.1)));
            }
            _ if self.clutch.is_some() => {
                // Engaged, no solution yet: hold the command where it is.
                let (r, rv) = &mut self.reference;
                r.copy_from_slice(self.follower.position());
                rv.fill(0.0);
                self.follower.step(dt, Some((&self.reference.0, &self.reference.1)));
            }
            _ => self.follower.step(dt, None),
        }
        self.command.positions_rad.copy_from_slice(self.follower.position());
        self.command.velocities_rad_s.copy_from_slice(self.follower.velocity());
        tick
    }

    fn fk_or_identity(&self, q: &[f64]) -> Isometry3<f64> {
        self.model.fk(q).unwrap_or_else(|_| Isometry3::identity())
    }

    /// The tip target for the hand's pose now.
    fn target(&mut self, clutch: &Clutch, pose: &PoseInput) -> Isometry3<f64> {
        let hand = pose.tracker_in_world * self.tracker_to_hand;
        let dp = self.base_from_world * (hand.translation.vector - clutch.hand0.translation.vector);
        let mut p = clutch.tip0.translation.vector + dp * self.config.motion_scale;
        let dr =
            self.base_from_world * (hand.rotation * clutch.hand0.rotation.inverse()) * self.base_from_world.inverse();
        let mut clamped = false;
        for k in 0..3 {
            let c = p[k].max(clutch.box_min_m[k]).min(clutch.box_max_m[k]);
            clamped |= c != p[k];
            p[k] = c;
        }
        self.counters.workspace_clamped += u64::from(clamped);
        Isometry3::from_parts(p.into(), dr * clutch.tip0.rotation)
    }

    fn solve(&mut self, now: Duration, clutch: &Clutch, pose: &PoseInput, measured: &ArmReading) -> IkTick {
        let target = self.target(clutch, pose);
        let mut solution = self.goal.clone();
        let started = Instant::now();
        let result = self.ik.solve(&target, &self.goal, &mut solution);
        let solve_ns = started.elapsed().as_nanos() as u64;
        self.counters.ik_solves += 1;
        let solved = match result {
            Ok(_) => {
                // The new segment starts where the reference is now, so an unfinished one never jumps.
                let ik_period = self.config.ik_period().as_secs_f64();
                match self.goal_at {
                    Some(at) => {
                        let since = now.saturating_sub(at).as_secs_f64();
                        let alpha = (since / self.segment_s).min(1.0);
                        for (p, g) in self.goal_prev.iter_mut().zip(&self.goal) {
                            *p += alpha * (g - *p);
                        }
                        // Measurements come at least every `pose_stale_after_ms` while engaged.
                        let longest = (self.config.pose_stale_after_ms as f64 / 1000.0).max(ik_period);
                        self.segment_s = since.clamp(ik_period, 2.0 * longest);
                    }
                    None => {
                        self.goal_prev.copy_from_slice(self.follower.position());
                        self.segment_s = ik_period;
                    }
                }
                self.goal = solution;
                self.goal_at = Some(now);
                true
            }
            Err(IkError::Failed(f)) => {
                self.counters.ik_failures += 1;
                if self.counters.ik_failures == 1 {
                    tracing::warn!("IK: {f}; the arm keeps its last target (further failures are only counted)");
                }
                false
            }
            Err(IkError::Input(e)) => {
                self.counters.ik_failures += 1;
                if self.counters.ik_failures == 1 {
                    tracing::warn!("IK input: {e} (further failures are only counted)");
                }
                false
            }
        };
        let tracking_error_m = match measured.positions_rad.len() == self.model.dof() {
            true => self
                .model
                .fk(&measured.positions_rad)
                .map_or(f64::NAN, |tip| (tip.translation.vector - target.translation.vector).norm()),
            false => f64::NAN,
        };
        IkTick { target, solved, solve_ns, tracking_error_m }
    }
}

#[cfg(test)]
mod config_tests {
    use super::*;

    #[test]
    fn validate_names_the_first_bad_value() {
        assert_eq!(TeleopConfig::default().validate(), Ok(()));
        let e = TeleopConfig { ik_rate_hz: 0.5, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e, TeleopConfigError::OutOfRange { name: "ik_rate_hz", value: 0.5, min: 1.0, max: 1000.0 });
        assert_eq!(e.to_string(), "ik_rate_hz = 0.5 is not in 1..=1000");
        let c = TeleopConfig { ik_rate_hz: 500.0, control_rate_hz: 100.0, ..Default::default() };
        assert!(matches!(c.validate(), Err(TeleopConfigError::IkFasterThanControl { .. })));
        let mut c = TeleopConfig::default();
        c.workspace_min_m[1] = c.workspace_max_m[1];
        assert_eq!(c.validate(), Err(TeleopConfigError::EmptyWorkspace { axis: 1 }));
        let mut c = TeleopConfig::default();
        c.base_from_tracker_world.xyz = [0.1, 0.0, 0.0];
        assert_eq!(c.validate(), Err(TeleopConfigError::BaseTranslation));
        let mut c = TeleopConfig::default();
        c.tracker_to_hand.rpy[2] = f64::NAN;
        assert_eq!(c.validate(), Err(TeleopConfigError::NonFiniteFrame));
        let model = ArmModel::builtin("gen3").unwrap();
        let start = vec![0.0; model.joints.len()];
        let bad = TeleopConfig { motion_scale: 0.0, ..Default::default() };
        let e = Teleop::new(model, bad, &start).err().unwrap();
        assert_eq!(e.to_string(), "teleop config: motion_scale = 0 is not in 0.01..=10");
    }
}
