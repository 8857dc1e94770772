//! The arm loop: at the arm's command rate (1 kHz by default) it reads the arm, runs [`Teleop`] on the newest
//! wrist pose while the mode is teleoperation (holding otherwise), commands the arm through [`ArmLimits`] and
//! publishes the arm's state.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_arm::{ArmDriver, ArmLimits, JointLimits, PoseInput, SimArm, Teleop, TeleopConfig};
use dexmouse_kinematics::{ArmModel, Isometry3, UnitQuaternion, Vector3, pose_parts};
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::net::{ArmState, Mode, WristPose};
use serde::Deserialize;

use crate::RobotError;
use crate::mode::ModeCell;

/// The `[arm]` table of a rig config.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    /// A built-in arm (`gen3`, `fr5`) or the path of a URDF file.
    pub model: String,
    /// Where the simulated arm starts (default: the arm's home posture).
    #[serde(default)]
    pub start_rad: Option<Vec<f64>>,
    /// Arm state publications per second.
    #[serde(default = "default_state_rate")]
    pub state_rate_hz: u32,
}

fn default_state_rate() -> u32 {
    100
}

/// A rig's configuration file: the arm and how teleoperation maps the wrist onto it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    /// The arm, if the rig has one.
    pub arm: Option<ArmSection>,
    /// Teleoperation.
    #[serde(default)]
    pub teleop: TeleopConfig,
}

impl RigConfig {
    /// Reads and checks a rig config file.
    pub fn load(path: &Path) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RobotError::Config(format!("reading the rig config {}: {e}", path.display())))?;
        let config: RigConfig =
            toml::from_str(&text).map_err(|e| RobotError::Config(format!("rig config {}: {e}", path.display())))?;
        config
            .teleop
            .validate()
            .map_err(|e| RobotError::Config(format!("rig config {}: [teleop] {e}", path.display())))?;
        Ok(config)
    }
}

/// The arm as the agent runs it.
#[derive(Debug, Clone)]
pub struct ArmSetup {
    /// The arm's kinematics.
    pub model: ArmModel,
    /// Teleoperation.
    pub teleop: TeleopConfig,
    /// Where the arm is at start (the simulated arm starts there).
    pub start_rad: Vec<f64>,
    /// Arm state publications per second.
    pub state_rate_hz: u32,
}

/// The home posture of a built-in arm: elbow up, tool pointing down, away from singularities.
pub fn home_rad(model: &ArmModel) -> Vec<f64> {
    match model.name.as_str() {
        // Kinova's "Home" (0, 15, 180, 230, 0, 55, 90 degrees).
        "gen3" => [0.0f64, 15.0, 180.0, -130.0, 0.0, 55.0, 90.0].iter().map(|d| d.to_radians()).collect(),
        "fr5" => [0.0f64, -90.0, 90.0, -90.0, -90.0, 0.0].iter().map(|d| d.to_radians()).collect(),
        _ => model.mid_range(),
    }
}

impl ArmSetup {
    /// The setup of a rig config's `[arm]` and `[teleop]`, or of a built-in arm with default teleoperation.
    pub fn new(section: &ArmSection, teleop: TeleopConfig) -> Result<Self, RobotError> {
        let model = ArmModel::load(&section.model).map_err(|e| RobotError::Config(format!("[arm] model: {e}")))?;
        let start_rad = section.start_rad.clone().unwrap_or_else(|| home_rad(&model));
        model.check_joints(&start_rad).map_err(|e| RobotError::Config(format!("[arm] start_rad: {e}")))?;
        if let Some((j, q)) = model.joints.iter().zip(&start_rad).find(|(j, q)| !j.contains(**q)) {
            return Err(RobotError::Config(format!("[arm] start_rad: {q} is outside joint {}'s limits", j.name)));
        }
        if section.state_rate_hz == 0 || f64::from(section.state_rate_hz) > teleop.control_rate_hz {
            return Err(RobotError::Config(format!(
                "[arm] state_rate_hz {} is not in 1..={}",
                section.state_rate_hz, teleop.control_rate_hz
            )));
        }
        teleop.validate().map_err(|e| RobotError::Config(format!("[teleop] {e}")))?;
        Ok(Self { model, teleop, start_rad, state_rate_hz: section.state_rate_hz })
    }

    /// A simulated arm for this setup, at its start posture.
    pub fn sim_arm(&self) -> SimArm {
        SimArm::new(self.start_rad.clone(), self.model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0)
    }
}

/// Quantiles of a stream of values, from a bounded uniform sample (reservoir sampling).
#[derive(Debug, Clone, Default)]
pub(crate) struct Quantiles {
    samples: Vec<f64>,
    seen: u64,
    rng: u64,
}

impl Quantiles {
    const CAPACITY: usize = 100_000;

    pub(crate) fn record(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        self.seen += 1;
        if self.samples.len() < Self::CAPACITY {
            self.samples.push(v);
            return;
        }
        self.rng = self.rng.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let k = (self.rng >> 33) % self.seen;
        if (k as usize) < Self::CAPACITY {
            self.samples[k as usize] = v;
        }
    }

    pub(crate) fn quantile(&self, q: f64) -> Option<f64> {
        let mut s = self.samples.clone();
        if s.is_empty() {
            return None;
        }
        s.sort_by(f64::total_cmp);
        Some(s[((s.len() - 1) as f64 * q).round() as usize])
    }
}

/// A wrist pose further than this from the tracker's origin is taken as corrupt.
const MAX_POSE_DISTANCE_M: f64 = 100.0;

/// The newest pose as teleoperation takes it; `Err(seq)` for a pose that cannot be one (non-finite, absurdly far,
/// a zero quaternion): the caller counts it, and teleoperation sees no pose.
fn pose_input(latest: &Mutex<Option<(Instant, WristPose)>>, now: Instant) -> Option<Result<PoseInput, u64>> {
    let guard = latest.lock().unwrap_or_else(|p| p.into_inner());
    let (at, pose) = guard.as_ref()?;
    let [x, y, z, w] = pose.orientation_xyzw;
    let p = pose.position_m;
    let far = p.iter().any(|v| !v.is_finite() || v.abs() > MAX_POSE_DISTANCE_M);
    let Some(q) = nalgebra_quat(w, x, y, z).filter(|_| !far) else { return Some(Err(pose.header.seq)) };
    Some(Ok(PoseInput {
        tracker_in_world: Isometry3::from_parts(Vector3::new(p[0], p[1], p[2]).into(), q),
        age: now.saturating_duration_since(*at),
        tracked: pose.tracked,
        seq: pose.header.seq,
    }))
}

fn nalgebra_quat(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    let q = dexmouse_kinematics::nalgebra::Quaternion::new(w, x, y, z);
    let n = q.norm();
    (n.is_finite() && n > 1e-6).then(|| UnitQuaternion::from_quaternion(q))
}

/// Runs the arm loop until `shutdown`; adds its figures to `stats`.
pub(crate) fn run(
    setup: &ArmSetup,
    driver: Box<dyn ArmDriver>,
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    mode: &ModeCell,
    shutdown: &Shutdown,
    stats: &Mutex<AgentStats>,
) -> Result<(), RobotError> {
    let n = setup.model.dof();
    if driver.joint_count() != n {
        return Err(RobotError::Config(format!("the arm driver has {} joints, the model {n}", driver.joint_count())));
    }
    let period = setup.teleop.control_period();
    let mut arm = ArmLimits::new(driver, JointLimits::of(&setup.model, 1.0), period)
        .map_err(|e| RobotError::Arm(e.to_string()))?;
    let start = Instant::now();
    let first = arm.read(Duration::ZERO).map_err(|e| RobotError::Arm(format!("first reading: {e}")))?;
    if first.positions_rad.len() != n {
        return Err(RobotError::Arm(format!(
            "the arm reported {} joints, the model has {n}",
            first.positions_rad.len()
        )));
    }
    let mut teleop = Teleop::new(setup.model.clone(), setup.teleop.clone(), &first.positions_rad)
        .map_err(|e| RobotError::Config(e.to_string()))?;
    let latest: Arc<Mutex<Option<(Instant, WristPose)>>> = Arc::new(Mutex::new(None));
    let sink = latest.clone();
    let (_pose_sub, pose_decode_errors) = subscribe::<WristPose, _>(session, &keys.wrist_pose(), move |rx| {
        *sink.lock().unwrap_or_else(|p| p.into_inner()) = Some((Instant::now(), rx.msg));
    })?;
    let mut state_pub = TypedPublisher::<ArmState>::declare(session, &keys.arm_state(), Qos::State)?;
    let state_every = (setup.teleop.control_rate_hz / f64::from(setup.state_rate_hz)).round().max(1.0) as u64;
    tracing::info!(
        "arm {:?} ({n} joints): commands at {} Hz, IK at {} Hz",
        setup.model.name,
        setup.teleop.control_rate_hz,
        setup.teleop.ik_rate_hz
    );

    let joint_names: Vec<String> = setup.model.joints.iter().map(|j| j.name.clone()).collect();
    let mut ik_us = Quantiles::default();
    let mut tracking_mm = Quantiles::default();
    let mut seen_version = u64::MAX;
    let (mut cycles, mut late_cycles, mut arm_errors, mut bad_poses) = (0u64, 0u64, 0u64, 0u64);
    let mut last_bad_pose: Option<u64> = None;
    let mut error_logged = false;
    let mut reading = first;
    let mut next = start;
    while !shutdown.is_triggered() {
        next += period;
        let wait = next.saturating_duration_since(Instant::now());
        if wait.is_zero() {
            // Late: run now and schedule from here, never a burst of catch-up cycles.
            late_cycles += 1;
            next = Instant::now();
        } else {
            std::thread::sleep(wait);
        }
        let now = start.elapsed();
        cycles += 1;
        if mode.version() != seen_version {
            let (m, version) = mode.get();
            seen_version = version;
            // Any switch releases the clutch; into teleop it re-engages (at rest) at the pose held then.
            teleop.release();
            if m == Mode::Teleop {
                teleop.engage();
            }
        }
        // A failed or non-finite reading keeps the last good one: the cycle still runs, so the command stays
        // continuous.
        match arm.read(now) {
            Ok(r) if r.positions_rad.len() == n && r.positions_rad.iter().all(|v| v.is_finite()) => reading = r,
            other => {
                arm_errors += 1;
                if !error_logged {
                    let why = other.err().map_or_else(|| "non-finite or wrong-length joints".into(), |e| e.to_string());
                    tracing::warn!(
                        "arm read failed: {why}; keeping the last reading (further failures are only counted)"
                    );
                    error_logged = true;
                }
            }
        }
        let pose = match pose_input(&latest, Instant::now()) {
            Some(Ok(p)) => Some(p),
            Some(Err(seq)) => {
                if last_bad_pose != Some(seq) {
                    last_bad_pose = Some(seq);
                    bad_poses += 1;
                    if bad_poses == 1 {
                        tracing::warn!(
                            "a wrist pose is not finite or over {MAX_POSE_DISTANCE_M} m away: ignored (further ones are only counted)"
                        );
                    }
                }
                None
            }
            None => None,
        };
        if let Some(tick) = teleop.step(now, &reading, pose.as_ref()) {
            ik_us.record(tick.solve_ns as f64 / 1000.0);
            tracking_mm.record(tick.tracking_error_m * 1000.0);
        }
        if let Err(e) = arm.command(now, teleop.command()) {
            arm_errors += 1;
            if !error_logged {
                tracing::warn!(
                    "arm command failed: {e}; continuing from what was last sent (further failures are only counted)"
                );
                error_logged = true;
            }
            if let Some((q, v)) = arm.last_sent() {
                let (q, v) = (q.to_vec(), v.to_vec());
                teleop.resync(&q, &v);
            }
        }
        if cycles % state_every == 0 {
            let tip = setup.model.fk(&reading.positions_rad).unwrap_or_else(|_| Isometry3::identity());
            let (p, [w, x, y, z]) = pose_parts(&tip);
            let state = ArmState {
                header: state_pub.next_header(unix_now_ns()),
                arm: setup.model.name.clone(),
                joint_names: joint_names.clone(),
                positions_rad: reading.positions_rad.clone(),
                velocities_rad_s: reading.velocities_rad_s.clone(),
                commanded_rad: arm
                    .last_sent()
                    .map_or_else(|| teleop.command().positions_rad.clone(), |(q, _)| q.to_vec()),
                tip_position_m: p,
                tip_orientation_xyzw: [x, y, z, w],
                engaged: teleop.is_engaged(),
            };
            let _ = state_pub.put(&state);
        }
    }

    let c = teleop.counters();
    let l = arm.counters();
    let mut s = stats.lock().unwrap_or_else(|p| p.into_inner());
    for (k, v) in [
        ("arm_cycles", cycles),
        ("arm_late_cycles", late_cycles),
        ("arm_errors", arm_errors),
        ("ik_solves", c.ik_solves),
        ("ik_failures", c.ik_failures),
        ("clutch_engagements", c.engagements),
        ("pose_losses", c.pose_losses),
        ("workspace_clamped", c.workspace_clamped),
        ("arm_position_clamped", l.position_clamped),
        ("arm_velocity_limited", l.velocity_limited),
        ("arm_acceleration_limited", l.acceleration_limited),
        ("arm_commands_refused", l.refused),
        ("wrist_pose_decode_errors", pose_decode_errors.count()),
        ("wrist_poses_rejected", bad_poses),
    ] {
        s.counters.insert(k.into(), v);
    }
    for (k, q) in [("ik_solve_us", &ik_us), ("arm_tracking_error_mm", &tracking_mm)] {
        for (suffix, p) in [("p50", 0.5), ("p99", 0.99), ("max", 1.0)] {
            if let Some(v) = q.quantile(p) {
                s.values.insert(format!("{k}_{suffix}"), v);
            }
        }
    }
    s.published.insert(state_pub.key(), state_pub.sequenced());
    Ok(())
}
