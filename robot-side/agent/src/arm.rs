//! The arm loop: at the arm's command rate (1 kHz by default) it reads the arm, runs
//! [`Teleop`](dexmouse_arm::Teleop) on the newest wrist pose while the mode is teleoperation (in replay it follows the
//! newest replayed arm target; holding otherwise), commands the arm through [`ArmLimits`](dexmouse_arm::ArmLimits)
//! and publishes the arm's state.

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_arm::{ArmDriver, SimArm, TeleopConfig};
use dexmouse_kinematics::ArmModel;
use dexmouse_net::contracts::ArmCounters;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::net::{ArmState, ReplayCommand, WristPose};
use serde::Deserialize;

use crate::RobotError;
use crate::arm_loop::{ArmLoop, ArmOutputs, Notice};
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
    /// The arm's Kortex address (`HOST`, or `HOST:TCP_PORT:UDP_PORT`): drive the real Gen3 in low-level
    /// servoing instead of the simulated arm.
    #[serde(default)]
    pub kortex: Option<String>,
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
    /// The Kortex address of the real arm; `None`: the simulated arm.
    pub kortex: Option<String>,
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
        Ok(Self { model, teleop, start_rad, state_rate_hz: section.state_rate_hz, kortex: section.kortex.clone() })
    }

    /// A simulated arm for this setup, at its start posture.
    pub fn sim_arm(&self) -> SimArm {
        SimArm::new(self.start_rad.clone(), self.model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0)
    }
}

/// Quantiles of a stream of non-negative values (µs, mm) in fixed memory: a
/// [`ValueHistogram`](dexmouse_net::telemetry::ValueHistogram) resolving 0.001 (ns of a µs, µm of a mm) up to
/// 10⁷, to 3 significant digits; `quantile(1.0)` is the largest value. Non-finite values are skipped.
#[derive(Debug, Clone)]
pub(crate) struct Quantiles(dexmouse_net::telemetry::ValueHistogram);

impl Default for Quantiles {
    fn default() -> Self {
        Self(dexmouse_net::telemetry::ValueHistogram::new(0.001, 1e7))
    }
}

impl Quantiles {
    pub(crate) fn record(&mut self, v: f64) {
        self.0.record(v);
    }

    pub(crate) fn quantile(&self, q: f64) -> Option<f64> {
        self.0.quantile(q)
    }
}

/// The arm loop's I/O: the state publisher and the log.
struct ArmIo {
    state_pub: TypedPublisher<ArmState>,
}

impl ArmOutputs for ArmIo {
    fn arm_state(&mut self, mut state: ArmState) {
        state.header = self.state_pub.next_header(unix_now_ns());
        let _ = self.state_pub.put(&state);
    }

    fn notice(&mut self, notice: Notice) {
        tracing::warn!("{notice}");
    }
}

/// Runs the arm loop until `shutdown`, paced at the arm's rate on this thread; adds its figures to `stats`.
pub(crate) fn run(
    setup: &ArmSetup,
    driver: Box<dyn ArmDriver>,
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    mode: &ModeCell,
    shutdown: &Shutdown,
    stats: &Mutex<AgentStats>,
) -> Result<(), RobotError> {
    let start = Instant::now();
    let (mode_now, mut seen_version) = mode.get();
    let mut arm_loop = ArmLoop::new(setup, driver, mode_now, Duration::ZERO)?;
    // The newest pose and when it arrived (time since `start`, the loop's clock).
    let latest: Arc<Mutex<Option<(Duration, WristPose)>>> = Arc::new(Mutex::new(None));
    let sink = latest.clone();
    let (_pose_sub, pose_decode_errors) = subscribe::<WristPose, _>(session, &keys.wrist_pose(), move |rx| {
        *sink.lock().unwrap_or_else(|p| p.into_inner()) = Some((start.elapsed(), rx.msg));
    })?;
    // Replayed arm targets (`dexmouse replay`): the newest one and when it arrived; hand-only commands are not ours.
    let replayed: Arc<Mutex<Option<(Duration, ReplayCommand)>>> = Arc::new(Mutex::new(None));
    let sink = replayed.clone();
    let (_replay_sub, _) = subscribe::<ReplayCommand, _>(session, &keys.replay_command(), move |rx| {
        if !rx.msg.arm_targets_rad.is_empty() {
            *sink.lock().unwrap_or_else(|p| p.into_inner()) = Some((start.elapsed(), rx.msg));
        }
    })?;
    let mut io = ArmIo { state_pub: TypedPublisher::declare(session, &keys.arm_state(), Qos::State)? };
    tracing::info!(
        "arm {:?} ({} joints): commands at {} Hz, IK at {} Hz",
        setup.model.name,
        setup.model.dof(),
        setup.teleop.control_rate_hz,
        setup.teleop.ik_rate_hz
    );

    let period = setup.teleop.control_period();
    let mut late_cycles = 0u64;
    let mut next = start;
    let mut pose: Option<(Duration, WristPose)> = None;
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
        if mode.version() != seen_version {
            let (m, version) = mode.get();
            seen_version = version;
            arm_loop.on_mode(m);
        }
        // Copy the newest pose out only when it is new (its sequence number changed).
        let newer = match latest.lock().unwrap_or_else(|p| p.into_inner()).as_ref() {
            Some((at, p)) if pose.as_ref().is_none_or(|(_, have)| have.header.seq != p.header.seq) => {
                Some((*at, p.clone()))
            }
            _ => None,
        };
        if newer.is_some() {
            pose = newer;
        }
        // Taken out (the lock released) before the loop acts on it.
        let newest = replayed.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some((at, r)) = newest {
            arm_loop.on_replay(at, r.recorded_ns, &r.arm_targets_rad, &mut io);
        }
        arm_loop.step(start.elapsed(), pose.as_ref().map(|(at, p)| (*at, p)), &mut io);
    }

    let c = arm_loop.teleop_counters();
    let l = arm_loop.limit_counters();
    let a = arm_loop.counters();
    let mut s = stats.lock().unwrap_or_else(|p| p.into_inner());
    ArmCounters {
        arm_cycles: a.cycles,
        arm_late_cycles: late_cycles,
        arm_errors: a.arm_errors,
        ik_solves: c.ik_solves,
        ik_failures: c.ik_failures,
        clutch_engagements: c.engagements,
        pose_losses: c.pose_losses,
        workspace_clamped: c.workspace_clamped,
        arm_position_clamped: l.position_clamped,
        arm_velocity_limited: l.velocity_limited,
        arm_acceleration_limited: l.acceleration_limited,
        arm_commands_refused: l.refused,
        wrist_pose_decode_errors: pose_decode_errors.count(),
        wrist_poses_rejected: a.wrist_poses_rejected,
        arm_replay_targets: a.replay_targets,
        arm_replay_ignored: a.replay_ignored,
        arm_faults: a.faults,
    }
    .write_into(&mut s);
    for (name, count) in arm_loop.arm().link_counters() {
        s.counters.insert(format!("arm_link_{name}"), count);
    }
    for (k, q) in [("ik_solve_us", &arm_loop.ik_us), ("arm_tracking_error_mm", &arm_loop.tracking_mm)] {
        for (suffix, p) in [("p50", 0.5), ("p99", 0.99), ("max", 1.0)] {
            if let Some(v) = q.quantile(p) {
                s.values.insert(format!("{k}_{suffix}"), v);
            }
        }
    }
    s.published.insert(io.state_pub.key(), io.state_pub.sequenced());
    Ok(())
}
