//! The arm loop as a state machine: one [`ArmLoop::step`] per arm cycle with `now` and the newest wrist pose, and
//! the mode and replayed targets as they come; the arm is commanded through its limits, and state reports and
//! log-once notices come out through [`ArmOutputs`]. The runner in `arm.rs` paces the cycles, receives poses and
//! replayed commands, and publishes.

use std::time::Duration;

use dexmouse_arm::{ArmDriver, ArmLimits, ArmReading, JointLimits, LimitCounters, PoseInput, Teleop, TeleopCounters};
use dexmouse_kinematics::{Isometry3, UnitQuaternion, Vector3, pose_parts};
use dexmouse_protocol::net::{ArmState, Header, Mode, WristPose};

use crate::RobotError;
use crate::arm::{ArmSetup, Quantiles};

/// A wrist pose further than this from the tracker's origin is taken as corrupt.
pub const MAX_POSE_DISTANCE_M: f64 = 100.0;

/// Something worth a line in the log; each is reported once, later ones only counted.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The first failed arm read or command.
    ArmFailed {
        /// "read" or "command".
        during: &'static str,
        /// Why.
        error: String,
    },
    /// The first wrist pose that cannot be one (non-finite, absurdly far, a zero quaternion).
    BadPose,
    /// The arm reports a fault (each time it starts): teleoperation holds until the mode is set again.
    ArmFault(String),
    /// The arm's fault went.
    ArmFaultCleared,
    /// The first replayed arm command that cannot be followed (outside replay mode, or not one finite target per
    /// joint): ignored, later ones only counted.
    ReplayIgnored(String),
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::ArmFailed { during: "read", error } => {
                write!(f, "arm read failed: {error}; keeping the last reading (further failures are only counted)")
            }
            Notice::ArmFailed { during, error } => write!(
                f,
                "arm {during} failed: {error}; continuing from what was last sent (further failures are only counted)"
            ),
            Notice::ReplayIgnored(why) => {
                write!(f, "a replayed arm command {why}: ignored (further ones are only counted)")
            }
            Notice::ArmFault(why) => write!(
                f,
                "{why}: holding the arm (teleoperation resumes when the mode is set again, e.g. `dexmouse mode teleop`)"
            ),
            Notice::ArmFaultCleared => {
                f.write_str("the arm's fault cleared; the arm holds until the mode is set again")
            }
            Notice::BadPose => write!(
                f,
                "a wrist pose is not finite or over {MAX_POSE_DISTANCE_M} m away: ignored (further ones are only counted)"
            ),
        }
    }
}

/// Where the arm loop's results go.
pub trait ArmOutputs {
    /// The arm's state, at the state rate; the runner numbers and stamps its header when it publishes it.
    fn arm_state(&mut self, state: ArmState);
    /// Something to log.
    fn notice(&mut self, notice: Notice);
}

/// The arm loop's counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ArmCounters {
    /// Cycles run.
    pub cycles: u64,
    /// Failed reads and commands.
    pub arm_errors: u64,
    /// Wrist poses rejected as corrupt (each measurement counted once).
    pub wrist_poses_rejected: u64,
    /// Replayed arm targets taken (replay mode).
    pub replay_targets: u64,
    /// Replayed arm targets ignored (outside replay mode, or malformed).
    pub replay_ignored: u64,
    /// Times the arm went into fault.
    pub faults: u64,
}

/// The newest replayed arm target: when it arrived, the positions, and the velocity the recording moved at.
#[derive(Debug, Clone, PartialEq)]
struct ReplayTarget {
    at: Duration,
    recorded_ns: u64,
    q: Vec<f64>,
    v: Vec<f64>,
    /// The recorded time to the previous target: how far ahead it is carried at most.
    period: Duration,
}

/// The arm loop.
pub struct ArmLoop<D: ArmDriver> {
    setup: ArmSetup,
    arm: ArmLimits<D>,
    teleop: Teleop,
    reading: ArmReading,
    state_every: u64,
    joint_names: Vec<String>,
    counters: ArmCounters,
    last_bad_pose: Option<u64>,
    error_logged: bool,
    mode: Mode,
    replay: Option<ReplayTarget>,
    /// The reference a replayed target gives this cycle (kept: the cycle allocates nothing).
    replay_reference: (Vec<f64>, Vec<f64>),
    replay_ignored_logged: bool,
    /// The arm is in fault (as of the last reading): teleoperation and replay hold.
    in_fault: bool,
    /// IK solve times, µs.
    pub(crate) ik_us: Quantiles,
    /// Tracking error at each solve, mm.
    pub(crate) tracking_mm: Quantiles,
}

impl<D: ArmDriver> ArmLoop<D> {
    /// The loop for `setup` driving `driver`, in `mode`; reads the arm once (at `now`) to start from where it is.
    pub fn new(setup: &ArmSetup, driver: D, mode: Mode, now: Duration) -> Result<Self, RobotError> {
        let n = setup.model.dof();
        if driver.joint_count() != n {
            return Err(RobotError::Config(format!(
                "the arm driver has {} joints, the model {n}",
                driver.joint_count()
            )));
        }
        let period = setup.teleop.control_period();
        let mut arm = ArmLimits::new(driver, JointLimits::of(&setup.model, 1.0), period)
            .map_err(|e| RobotError::Arm(e.to_string()))?;
        let first = arm.read(now).map_err(|e| RobotError::Arm(format!("first reading: {e}")))?;
        if first.positions_rad.len() != n {
            return Err(RobotError::Arm(format!(
                "the arm reported {} joints, the model has {n}",
                first.positions_rad.len()
            )));
        }
        let teleop = Teleop::new(setup.model.clone(), setup.teleop.clone(), &first.positions_rad)
            .map_err(|e| RobotError::Config(e.to_string()))?;
        let state_every = (setup.teleop.control_rate_hz / f64::from(setup.state_rate_hz)).round().max(1.0) as u64;
        let mut arm_loop = Self {
            setup: setup.clone(),
            arm,
            teleop,
            reading: first,
            state_every,
            joint_names: setup.model.joints.iter().map(|j| j.name.clone()).collect(),
            counters: ArmCounters::default(),
            last_bad_pose: None,
            error_logged: false,
            mode,
            replay: None,
            replay_reference: (vec![0.0; n], vec![0.0; n]),
            replay_ignored_logged: false,
            in_fault: false,
            ik_us: Quantiles::default(),
            tracking_mm: Quantiles::default(),
        };
        arm_loop.on_mode(mode);
        Ok(arm_loop)
    }

    /// The mode changed (or was re-entered): any switch releases the clutch; into teleop it re-engages (at rest)
    /// at the pose held then; into replay it waits for the first replayed target.
    pub fn on_mode(&mut self, mode: Mode) {
        self.teleop.release();
        if mode == Mode::Teleop && !self.in_fault {
            self.teleop.engage();
        }
        if mode != self.mode {
            self.replay = None;
        }
        self.mode = mode;
    }

    /// A replayed arm target (recorded at `recorded_ns`) arrived at `now`: followed in replay mode, from wherever
    /// the command is and within the limits; ignored (and reported once) otherwise.
    pub fn on_replay(&mut self, now: Duration, recorded_ns: u64, q: &[f64], out: &mut impl ArmOutputs) {
        let n = self.setup.model.dof();
        let why = if self.mode != Mode::Replay {
            Some(format!("in {} mode", self.mode.name()))
        } else if q.len() != n || q.iter().any(|v| !v.is_finite()) {
            Some(format!("of {} targets (or a non-finite one) for an arm of {n} joints", q.len()))
        } else {
            None
        };
        if let Some(why) = why {
            self.counters.replay_ignored += 1;
            if !self.replay_ignored_logged {
                self.replay_ignored_logged = true;
                out.notice(Notice::ReplayIgnored(why));
            }
            return;
        }
        // The velocity the recording moved at, from the previous target (none across a gap or a restart).
        let (v, period) = match &self.replay {
            Some(prev) if recorded_ns > prev.recorded_ns && recorded_ns - prev.recorded_ns < 500_000_000 => {
                let dt_s = (recorded_ns - prev.recorded_ns) as f64 / 1e9;
                (q.iter().zip(&prev.q).map(|(a, b)| (a - b) / dt_s).collect(), Duration::from_secs_f64(dt_s))
            }
            _ => (vec![0.0; n], Duration::ZERO),
        };
        self.counters.replay_targets += 1;
        self.replay = Some(ReplayTarget { at: now, recorded_ns, q: q.to_vec(), v, period });
    }

    /// One arm cycle at `now`, with the newest wrist pose and when it was received (same clock as `now`).
    pub fn step(&mut self, now: Duration, pose: Option<(Duration, &WristPose)>, out: &mut impl ArmOutputs) {
        let n = self.setup.model.dof();
        self.counters.cycles += 1;
        // A failed or non-finite reading keeps the last good one: the cycle still runs, so the command stays
        // continuous.
        match self.arm.read(now) {
            Ok(r) if r.positions_rad.len() == n && r.positions_rad.iter().all(|v| v.is_finite()) => self.reading = r,
            other => {
                let why = other.err().map_or_else(|| "non-finite or wrong-length joints".into(), |e| e.to_string());
                self.failed("read", why, out);
            }
        }
        // An arm in fault (or out of its servoing mode, or silent) holds: the clutch lets go, a replay stops, and
        // neither resumes by itself when the fault goes: the operator sets the mode again.
        match (&self.reading.fault, self.in_fault) {
            (Some(why), false) => {
                self.in_fault = true;
                self.counters.faults += 1;
                self.teleop.release();
                self.replay = None;
                out.notice(Notice::ArmFault(why.clone()));
            }
            (None, true) => {
                self.in_fault = false;
                out.notice(Notice::ArmFaultCleared);
            }
            _ => {}
        }
        let pose = match pose.map(|(at, p)| pose_input(p, now.saturating_sub(at))) {
            Some(Ok(p)) => Some(p),
            Some(Err(seq)) => {
                if self.last_bad_pose != Some(seq) {
                    self.last_bad_pose = Some(seq);
                    self.counters.wrist_poses_rejected += 1;
                    if self.counters.wrist_poses_rejected == 1 {
                        out.notice(Notice::BadPose);
                    }
                }
                None
            }
            None => None,
        };
        if self.mode == Mode::Replay && !self.in_fault {
            // The newest target, carried forward at the recording's velocity until the next one is due (one
            // recorded period), then held; a stale one (the replay stopped) brings the arm to a stop.
            let stale_after = Duration::from_millis(self.setup.teleop.pose_stale_after_ms);
            let fresh = self.replay.as_ref().filter(|r| now.saturating_sub(r.at) <= stale_after);
            let (rq, rv) = &mut self.replay_reference;
            if let Some(r) = fresh {
                let age = now.saturating_sub(r.at);
                let (ahead_s, moving) = (age.min(r.period).as_secs_f64(), age < r.period);
                for i in 0..n {
                    rq[i] = r.q[i] + r.v[i] * ahead_s;
                    rv[i] = if moving { r.v[i] } else { 0.0 };
                }
            }
            self.teleop.follow_joints(now, fresh.is_some().then_some((&rq[..], &rv[..])));
        } else if self.mode == Mode::Replay {
            self.teleop.follow_joints(now, None);
        } else if let Some(tick) = self.teleop.step(now, &self.reading, pose.as_ref()) {
            self.ik_us.record(tick.solve_ns as f64 / 1000.0);
            self.tracking_mm.record(tick.tracking_error_m * 1000.0);
        }
        if let Err(e) = self.arm.command(now, self.teleop.command()) {
            self.failed("command", e.to_string(), out);
            if let Some((q, v)) = self.arm.last_sent() {
                let (q, v) = (q.to_vec(), v.to_vec());
                self.teleop.resync(&q, &v);
            }
        }
        if self.counters.cycles.is_multiple_of(self.state_every) {
            out.arm_state(self.report());
        }
    }

    fn report(&self) -> ArmState {
        let r = &self.reading;
        let tip = self.setup.model.fk(&r.positions_rad).unwrap_or_else(|_| Isometry3::identity());
        let (p, [w, x, y, z]) = pose_parts(&tip);
        ArmState {
            header: Header::default(),
            arm: self.setup.model.name.clone(),
            joint_names: self.joint_names.clone(),
            positions_rad: r.positions_rad.clone(),
            velocities_rad_s: r.velocities_rad_s.clone(),
            commanded_rad: self
                .arm
                .last_sent()
                .map_or_else(|| self.teleop.command().positions_rad.clone(), |(q, _)| q.to_vec()),
            tip_position_m: p,
            tip_orientation_xyzw: [x, y, z, w],
            engaged: self.teleop.is_engaged(),
            fault: r.fault.clone().unwrap_or_default(),
        }
    }

    fn failed(&mut self, during: &'static str, error: String, out: &mut impl ArmOutputs) {
        self.counters.arm_errors += 1;
        if !self.error_logged {
            self.error_logged = true;
            out.notice(Notice::ArmFailed { during, error });
        }
    }

    /// The loop's counters.
    pub fn counters(&self) -> ArmCounters {
        self.counters
    }

    /// Teleoperation's counters.
    pub fn teleop_counters(&self) -> TeleopCounters {
        self.teleop.counters()
    }

    /// The limits' counters.
    pub fn limit_counters(&self) -> LimitCounters {
        self.arm.counters()
    }

    /// The arm behind its limits.
    pub fn arm(&self) -> &D {
        self.arm.inner()
    }
}

/// The pose as teleoperation takes it; `Err(seq)` for a pose that cannot be one (non-finite, absurdly far, a zero
/// quaternion): the caller counts it, and teleoperation sees no pose.
fn pose_input(pose: &WristPose, age: Duration) -> Result<PoseInput, u64> {
    let [x, y, z, w] = pose.orientation_xyzw;
    let p = pose.position_m;
    let far = p.iter().any(|v| !v.is_finite() || v.abs() > MAX_POSE_DISTANCE_M);
    let Some(q) = unit_quat(w, x, y, z).filter(|_| !far) else { return Err(pose.header.seq) };
    Ok(PoseInput {
        tracker_in_world: Isometry3::from_parts(Vector3::new(p[0], p[1], p[2]).into(), q),
        age,
        tracked: pose.tracked,
        seq: pose.header.seq,
    })
}

fn unit_quat(w: f64, x: f64, y: f64, z: f64) -> Option<UnitQuaternion<f64>> {
    let q = dexmouse_kinematics::nalgebra::Quaternion::new(w, x, y, z);
    let n = q.norm();
    (n.is_finite() && n > 1e-6).then(|| UnitQuaternion::from_quaternion(q))
}
