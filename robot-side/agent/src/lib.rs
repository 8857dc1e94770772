//! The robot-side agent: glove state in, hand commands out, and the hand's fingers back to the glove as force
//! feedback.
//!
//! For every glove frame it retargets the glove's channels to the hand's joints ([`dexmouse_retarget`]), writes
//! the targets to the hand through the safety limits ([`dexmouse_hand::SafetyLimits`]), reads where the hand's
//! fingers are, maps them back into the glove's ticks and publishes that as force feedback, so the glove renders
//! the contact. Between glove frames it reads the hand at its loop rate and publishes its state. If the glove's
//! stream goes stale the hand holds its last position.
//!
//! The agent has a [`Mode`]: **attached** (the hand follows the glove), **teleop** (the hand follows the glove and
//! an arm follows the wrist pose, see [`arm`]) and **hold** (nothing follows). The mode is switched at runtime
//! through a queryable ([`mode`]) and published, so recordings carry it. No switch jumps anything: the hand blends
//! from where it is held to the glove's targets over [`RobotConfig::blend`], and the arm engages its clutch at its
//! current pose or decelerates to a stop.
//!
//! # Layout
//! - [`hand_loop`]: the hand loop as a state machine (glove frames, modes and ticks with `now` in; hand commands,
//!   feedback, hand states and notices out), unit-tested with simulated time.
//! - [`arm_loop`]: the arm loop as a state machine, one step per arm cycle.
//! - [`RobotConfig`] and [`run`]: the thin runner. Glove frames are handled in Zenoh's receive callback when the
//!   hand answers at once ([`HandDriver::is_immediate`]: no hand-off to another thread), else on the hand thread;
//!   that thread also runs the hand loop's tick. The arm loop runs beside it on its own thread, paced at the arm's
//!   rate.
//! - [`devices`]: the configuration and the devices (simulated or Dynamixel hand, simulated arm) assembled from
//!   the command line's options.
//! - [`mode`]: the shared mode, its queryable and its client.
//! - [`arm`]: rig configs, the arm setup and the arm loop's runner.
//! - [`sim_hand_for`]: the simulated hand for a profile, holding an object.

pub mod arm;
pub mod arm_loop;
pub mod devices;
pub mod hand_loop;
pub mod mode;

#[cfg(test)]
#[path = "arm_loop_tests.rs"]
mod arm_loop_tests;
#[cfg(test)]
#[path = "hand_loop_tests.rs"]
mod hand_loop_tests;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_arm::ArmDriver;
use dexmouse_hand::{HandDriver, HandReading, JointLimit, SimHand, SimHandConfig, SimJoint};
use dexmouse_net::contracts::{
    ArmDescription, FrameDescription, HandInfo, RobotCounters, RobotDescription, RobotLatency, RobotValues,
};
use dexmouse_net::telemetry::{AgentStats, LatencyHistogram, PeriodLatency};
use dexmouse_net::typed::Received;
use dexmouse_net::{AgentScaffold, NetError, Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};
use dexmouse_protocol::net::{
    FeedbackCommand, GloveSample, HandCommand, HandState, Header, JointFault, Mode, ReplayCommand, RobotMode,
};
use dexmouse_retarget::Profile;
use hand_loop::{CommandSource, HandLoop, HandLoopConfig, HandOutputs, Notice};

/// The agent's name in health reports.
pub const AGENT: &str = dexmouse_net::keys::agents::ROBOT;

/// The hand's joint velocity limit unless configured otherwise: the safety limits never step a joint faster.
pub const DEFAULT_MAX_VELOCITY_RAD_S: f32 = 10.0;

/// How the robot agent runs.
#[derive(Debug, Clone)]
pub struct RobotConfig {
    /// The rig's keys.
    pub keys: RigKeys,
    /// The hand's retargeting profile.
    pub profile: Profile,
    /// Rate of the periodic hand read and state publication.
    pub rate_hz: u32,
    /// Hold the hand when the newest glove frame is older than this.
    pub stale_after: Duration,
    /// Publish force feedback.
    pub feedback: bool,
    /// The fastest any joint may be commanded to move.
    pub max_velocity_rad_s: f32,
    /// The mode at start.
    pub start_mode: Mode,
    /// When the hand starts following the glove again (leaving hold, or the glove back after going stale), it
    /// moves from where it was held to the glove's targets over this time.
    pub blend: Duration,
    /// The arm, for teleoperation.
    pub arm: Option<arm::ArmSetup>,
}

impl RobotConfig {
    /// Defaults: 200 Hz, stale after 100 ms, feedback on, joints at most 10 rad/s, attached, a 0.5 s blend, no
    /// arm.
    pub fn new(keys: RigKeys, profile: Profile) -> Self {
        Self {
            keys,
            profile,
            rate_hz: 200,
            stale_after: Duration::from_millis(100),
            feedback: true,
            max_velocity_rad_s: DEFAULT_MAX_VELOCITY_RAD_S,
            start_mode: Mode::Attached,
            blend: Duration::from_millis(500),
            arm: None,
        }
    }
}

/// Why the robot agent stopped.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// Zenoh failed.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The hand driver and the profile disagree, or the driver refused to start.
    #[error("hand: {0}")]
    Hand(#[from] dexmouse_hand::HandError),
    /// The configuration is invalid.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// The arm driver failed to start.
    #[error("arm: {0}")]
    Arm(String),
}

/// What the agent drives: a hand, and an arm for teleoperation.
pub struct Devices<H> {
    /// The hand.
    pub hand: H,
    /// The arm (its kinematics and teleoperation are in [`RobotConfig::arm`]).
    pub arm: Option<Box<dyn ArmDriver>>,
}

impl<H> Devices<H> {
    /// A hand alone.
    pub fn hand(hand: H) -> Self {
        Self { hand, arm: None }
    }
}

/// Where an object placed at `object_at` of each finger's travel (a fraction of the glove channel; 0 or less:
/// no object) stops each joint of `profile`: `Some(angle)` for the flexion joints it blocks.
pub fn object_contacts_rad(profile: &Profile, object_at: f32) -> Vec<Option<f32>> {
    profile
        .joints
        .iter()
        .map(|j| {
            let flexion = matches!(j.source, Some(ch) if ch != GloveChannel::ThumbAbduction);
            let contact_rad = (flexion && object_at > 0.0).then(|| {
                let u = ((object_at - j.from) / (j.to - j.from)).clamp(0.0, 1.0);
                j.open_rad + u * (j.closed_rad - j.open_rad)
            });
            contact_rad.filter(|c| (c - j.open_rad).abs() > 1e-6)
        })
        .collect()
}

/// A simulated hand for `profile`, holding an object that stops every flexion joint at `object_at` of its
/// finger's travel (see [`object_contacts_rad`]).
pub fn sim_hand_for(profile: &Profile, object_at: f32) -> SimHand {
    let joints = profile
        .joints
        .iter()
        .zip(object_contacts_rad(profile, object_at))
        .map(|(j, contact_rad)| SimJoint {
            limit: JointLimit { min_rad: j.min_rad, max_rad: j.max_rad },
            start_rad: j.open_rad,
            contact_rad,
        })
        .collect();
    SimHand::new(SimHandConfig {
        joints,
        max_velocity_rad_s: 8.0,
        current_limit_ma: 550.0,
        stiffness_ma_per_rad: 1500.0,
        friction_ma: 15.0,
    })
}

/// Runs the robot agent with `devices` until `shutdown`; returns its stats.
pub fn run<H: HandDriver + 'static>(
    config: RobotConfig,
    session: &dexmouse_net::Session,
    devices: Devices<H>,
    shutdown: &Shutdown,
) -> Result<AgentStats, RobotError> {
    let Devices { hand, arm: arm_driver } = devices;
    let arm_setup = match (&config.arm, arm_driver) {
        (Some(setup), Some(driver)) => Some((setup.clone(), driver)),
        (None, None) => None,
        (Some(_), None) => return Err(RobotError::Config("an arm is configured but no arm driver was given".into())),
        (None, Some(_)) => return Err(RobotError::Config("an arm driver was given without its configuration".into())),
    };
    let mode = mode::ModeCell::new(Mode::Hold, arm_setup.is_some());
    mode.set(config.start_mode, "start").map_err(|e| RobotError::Config(e.to_string()))?;
    let stats = Mutex::new(AgentStats::new(AGENT));
    let arm_shutdown = shutdown.clone();
    std::thread::scope(|scope| {
        let arm_thread = arm_setup.map(|(setup, driver)| {
            let (mode, stats, keys, stop) = (&mode, &stats, &config.keys, &arm_shutdown);
            std::thread::Builder::new()
                .name("arm".into())
                .spawn_scoped(scope, move || {
                    // However the arm loop ends (shutdown, an error, a panic), the hand loop stops too: an agent
                    // without its configured arm is not running.
                    struct StopOnExit<'a>(&'a Shutdown);
                    impl Drop for StopOnExit<'_> {
                        fn drop(&mut self) {
                            self.0.trigger();
                        }
                    }
                    let _guard = StopOnExit(stop);
                    arm::run(&setup, driver, session, keys, mode, stop, stats)
                })
                .map_err(|e| RobotError::Arm(format!("starting the arm thread: {e}")))
        });
        let arm_thread = arm_thread.transpose()?;
        let hand_result = run_hand(&config, session, hand, &mode, shutdown, &stats);
        arm_shutdown.trigger();
        if let Some(t) = arm_thread {
            t.join().map_err(|_| RobotError::Arm("the arm thread panicked".into()))??;
        }
        hand_result
    })?;
    Ok(stats.into_inner().unwrap_or_else(|p| p.into_inner()))
}

/// The hand loop's I/O: the control publishers (hand commands and feedback go out at once, from whichever thread
/// handled the glove frame), hand states kept for the agent's thread to publish once it released the lock, the
/// latency it measures, the log.
struct HandIo {
    command_pub: TypedPublisher<HandCommand>,
    /// The hand command of the frame at hand: published after the feedback, which the glove is waiting for (the
    /// command's stamp is taken when the hand accepted it, before either put).
    pending_command: Option<HandCommand>,
    feedback_pub: TypedPublisher<FeedbackCommand>,
    states: Vec<HandState>,
    /// When the glove frame at hand arrived here (Zenoh's receive callback), ns since the Unix epoch.
    received_ns: u64,
    glove_to_hand: LatencyHistogram,
    /// The same over the current health period (its p50 and p99 go into the health report).
    glove_to_hand_period: PeriodLatency,
    glove_to_robot: LatencyHistogram,
    robot_to_hand: LatencyHistogram,
}

impl HandOutputs for HandIo {
    fn hand_command(&mut self, source: CommandSource<'_>, targets_rad: &[f32]) {
        let written_ns = unix_now_ns();
        // A replayed command answers no glove frame: glove seq and stamp 0, no latency measured.
        let (glove_seq, glove_stamp_ns) = match source {
            CommandSource::Glove(glove) => {
                self.glove_to_hand.record_span_ns(glove.header.stamp_ns, written_ns);
                self.glove_to_hand_period.record_span_ns(glove.header.stamp_ns, written_ns);
                self.glove_to_robot.record_span_ns(glove.header.stamp_ns, self.received_ns);
                self.robot_to_hand.record_span_ns(self.received_ns, written_ns);
                (glove.state.seq, glove.header.stamp_ns)
            }
            CommandSource::Replay { .. } => (0, 0),
        };
        let cmd = HandCommand {
            header: self.command_pub.next_header(written_ns),
            glove_seq,
            glove_stamp_ns,
            targets_rad: targets_rad.to_vec(),
        };
        self.pending_command = Some(cmd);
    }

    fn feedback(&mut self, glove: &GloveSample, robot_position_ticks: [Option<i32>; ACTUATOR_COUNT]) {
        let fb = FeedbackCommand {
            header: self.feedback_pub.next_header(unix_now_ns()),
            glove_seq: glove.state.seq,
            glove_stamp_ns: glove.header.stamp_ns,
            robot_position_ticks,
        };
        let _ = self.feedback_pub.put(&fb);
    }

    fn hand_state(&mut self, r: &HandReading, holding: bool) {
        let state = HandState {
            // Stamped and numbered when published.
            header: Header::default(),
            positions_rad: r.positions_rad.clone(),
            currents_ma: r.currents_ma.clone(),
            forces_n: r.forces_n.clone(),
            holding,
            faults: r
                .faults
                .iter()
                .map(|f| JointFault { joint: f.joint as u16, servo_id: f.id, reason: f.reason.clone() })
                .collect(),
        };
        self.states.push(state);
    }

    fn notice(&mut self, notice: Notice) {
        match notice {
            Notice::GloveBack => tracing::info!("{notice}"),
            _ => tracing::warn!("{notice}"),
        }
    }
}

/// The hand loop and its I/O, behind one lock: taken by Zenoh's callback for each glove frame (or by the agent's
/// thread, see [`HandDriver::is_immediate`]) and by the agent's thread for each tick.
struct HandShared<H: HandDriver> {
    hand_loop: HandLoop<H>,
    io: HandIo,
    mode_version: u64,
}

impl<H: HandDriver> HandShared<H> {
    /// Applies a mode change the loop has not seen yet.
    fn sync_mode(&mut self, cell: &mode::ModeCell, now: Duration) {
        if cell.version() != self.mode_version {
            let (m, v) = cell.get();
            self.mode_version = v;
            self.hand_loop.on_mode(now, m);
        }
    }

    fn on_input(&mut self, cell: &mode::ModeCell, now: Duration, input: &Input) {
        self.sync_mode(cell, now);
        let Self { hand_loop, io, .. } = self;
        match input {
            Input::Glove(rx) => {
                io.received_ns = rx.received_ns;
                hand_loop.on_glove(now, &rx.msg, io);
            }
            Input::Replay(rx) => {
                io.received_ns = rx.received_ns;
                hand_loop.on_replay(now, rx.msg.recorded_ns, &rx.msg.targets_rad, io);
            }
        }
        if let Some(cmd) = io.pending_command.take() {
            let _ = io.command_pub.put(&cmd);
        }
    }
}

/// What the hand loop takes from the network.
enum Input {
    Glove(Received<GloveSample>),
    Replay(Received<ReplayCommand>),
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

fn run_hand<H: HandDriver + 'static>(
    config: &RobotConfig,
    session: &dexmouse_net::Session,
    hand: H,
    mode_cell: &Arc<mode::ModeCell>,
    shutdown: &Shutdown,
    out: &Mutex<AgentStats>,
) -> Result<(), RobotError> {
    let profile = &config.profile;
    let n = profile.joint_count();
    if config.rate_hz == 0 || config.rate_hz > 10_000 {
        return Err(RobotError::Config(format!("rate_hz {} is not in 1..=10000", config.rate_hz)));
    }
    let period = Duration::from_secs_f64(1.0 / f64::from(config.rate_hz));
    let in_callback = hand.is_immediate();
    let coalesce = hand.coalesces_backlog();
    let start = Instant::now();
    let loop_config =
        HandLoopConfig { stale_after: config.stale_after, blend: config.blend, feedback: config.feedback, period };
    let (mode_now, mode_version) = mode_cell.get();
    let hand_loop =
        HandLoop::new(loop_config, profile.clone(), hand, config.max_velocity_rad_s, mode_now, Duration::ZERO)?;
    let keys = &config.keys;
    let io = HandIo {
        command_pub: TypedPublisher::declare(session, &keys.hand_command(), Qos::Control)?,
        pending_command: None,
        feedback_pub: TypedPublisher::declare(session, &keys.glove_feedback(), Qos::Control)?,
        states: Vec::with_capacity(1),
        received_ns: 0,
        glove_to_hand: LatencyHistogram::default(),
        glove_to_hand_period: PeriodLatency::default(),
        glove_to_robot: LatencyHistogram::default(),
        robot_to_hand: LatencyHistogram::default(),
    };
    let mut state_pub = TypedPublisher::<HandState>::declare(session, &keys.hand_state(), Qos::State)?;
    let mut states = Vec::with_capacity(1);
    let shared = Arc::new(Mutex::new(HandShared { hand_loop, io, mode_version }));
    let mut mode_pub = TypedPublisher::<RobotMode>::declare(session, &keys.robot_mode(), Qos::Event)?;
    let _mode_control = mode::serve(session, keys, mode_cell.clone())?;
    let description = RobotDescription {
        agent: AGENT.into(),
        rig: keys.rig().into(),
        hand: profile.name.clone(),
        joints: n,
        rate_hz: config.rate_hz,
        stale_after_ms: config.stale_after.as_millis() as u64,
        feedback: config.feedback,
        max_velocity_rad_s: config.max_velocity_rad_s,
        start_mode: config.start_mode,
        blend_ms: config.blend.as_millis() as u64,
        arm: config.arm.as_ref().map(|a| ArmDescription {
            model: a.model.name.clone(),
            joints: a.model.joints.iter().map(|j| j.name.clone()).collect(),
            ik_rate_hz: a.teleop.ik_rate_hz,
            control_rate_hz: a.teleop.control_rate_hz,
            workspace_min_m: a.teleop.workspace_min_m,
            workspace_max_m: a.teleop.workspace_max_m,
            tracker_to_hand: FrameDescription { xyz: a.teleop.tracker_to_hand.xyz, rpy: a.teleop.tracker_to_hand.rpy },
            motion_scale: a.teleop.motion_scale,
        }),
        version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut agent = AgentScaffold::start(session, keys, AGENT, &description)?;
    let info = HandInfo {
        profile: profile.name.clone(),
        joint_names: profile.joint_names().into_iter().map(str::to_owned).collect(),
    };
    let info = serde_json::to_vec(&info).map_err(|e| RobotError::Config(format!("describing the hand: {e}")))?;
    let _info = dexmouse_net::clock::serve_static(session, &keys.hand_info(), info)?;

    // Glove frames: decided in the callback for an immediate hand (no hand-off, no wake-up of another thread), or
    // handed to this thread through a bounded queue.
    let queue_drops = Arc::new(AtomicU64::new(0));
    let rx_capacity = if in_callback { 0 } else { 256 };
    let (tx, rx) = sync_channel::<Input>(rx_capacity);
    let mut backlog = Vec::with_capacity(rx_capacity + 1);
    let hand_off = {
        let (shared, cell, drops) = (shared.clone(), mode_cell.clone(), queue_drops.clone());
        move |input: Input| {
            if in_callback {
                lock(&shared).on_input(&cell, start.elapsed(), &input);
            } else if let Err(TrySendError::Full(_)) = tx.try_send(input) {
                drops.fetch_add(1, Ordering::Relaxed);
            }
        }
    };
    let (_glove_sub, glove_decode_errors) = {
        let hand_off = hand_off.clone();
        subscribe::<GloveSample, _>(session, &keys.glove_state(), move |rx| hand_off(Input::Glove(rx)))?
    };
    // Recorded commands from `dexmouse replay`: the loop follows them in replay mode only.
    let (_replay_sub, replay_decode_errors) =
        subscribe::<ReplayCommand, _>(session, &keys.replay_command(), move |rx| hand_off(Input::Replay(rx)))?;
    // The edge leaving (stopped, crashed, its connection closed) holds the hand before the stale timeout would: at
    // once for an immediate hand, whose lock is only ever held for a step without I/O; for a hand on a bus the
    // callback does not wait for the lock this thread holds through a bus cycle, but raises a flag this thread
    // applies on its next pass (within a tick period).
    let edge_gone = Arc::new(AtomicBool::new(false));
    let _edge_presence = {
        let (shared, edge_gone) = (shared.clone(), edge_gone.clone());
        dexmouse_net::presence::watch(session, keys, Some(dexmouse_net::keys::agents::EDGE), move |event| {
            if let dexmouse_net::presence::PresenceEvent::Down(_) = event {
                if in_callback {
                    let mut s = lock(&shared);
                    let HandShared { hand_loop, io, .. } = &mut *s;
                    hand_loop.on_edge_gone(start.elapsed(), io);
                } else {
                    edge_gone.store(true, Ordering::Release);
                }
            }
        })?
    };
    agent.announce(session)?;
    tracing::info!(
        "robot agent for rig {:?} driving a {:?} hand ({n} joints; glove frames handled {})",
        keys.rig(),
        profile.name,
        if in_callback { "in the receive callback" } else { "on the hand thread" }
    );

    let counters = |s: &HandShared<H>| {
        let decode_errors = glove_decode_errors.count() + replay_decode_errors.count();
        stat_counters(&s.hand_loop, queue_drops.load(Ordering::Relaxed), decode_errors)
    };
    let mut next_mode_report = Instant::now();
    let mut reported_version = u64::MAX;
    while !shutdown.is_triggered() {
        let now = start.elapsed();
        let (next_tick, link) = {
            let mut s = lock(&shared);
            s.sync_mode(mode_cell, now);
            let HandShared { hand_loop, io, .. } = &mut *s;
            if edge_gone.swap(false, Ordering::AcqRel) {
                hand_loop.on_edge_gone(now, io);
            }
            let next = hand_loop.on_tick(now, io);
            std::mem::swap(&mut states, &mut io.states);
            (next, hand_loop.link_state())
        };
        for mut state in states.drain(..) {
            state.header = state_pub.next_header(unix_now_ns());
            let _ = state_pub.put(&state);
        }
        // The mode, on every change and once a second.
        let version = mode_cell.version();
        if version != reported_version || Instant::now() >= next_mode_report {
            reported_version = version;
            next_mode_report = Instant::now() + Duration::from_secs(1);
            let (mode, reason, _) = mode_cell.describe();
            let report = RobotMode { header: mode_pub.next_header(unix_now_ns()), mode, reason };
            let _ = mode_pub.put(&report);
        }
        agent.health(Instant::now(), link, || {
            let mut s = lock(&shared);
            let mut c = counters(&s).to_pairs();
            s.io.glove_to_hand_period.report_into("glove_to_hand", &mut c);
            c
        });

        let wait = (start + next_tick).saturating_duration_since(Instant::now()).min(Duration::from_millis(20));
        if in_callback {
            shutdown.sleep(wait);
            continue;
        }
        match rx.recv_timeout(wait) {
            Ok(first) => {
                // What is waiting now, and no more: frames that arrive meanwhile wait for the next pass, so a hand
                // slower than the glove cannot keep this loop from its ticks.
                backlog.push(first);
                backlog.extend(rx.try_iter().take(rx_capacity));
                let newest_glove = backlog.iter().rposition(|i| matches!(i, Input::Glove(_)));
                let mut s = lock(&shared);
                for (k, input) in backlog.drain(..).enumerate() {
                    match input {
                        Input::Glove(rx) if coalesce && Some(k) != newest_glove => {
                            s.hand_loop.on_glove_superseded(&rx.msg);
                        }
                        input => s.on_input(mode_cell, start.elapsed(), &input),
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }
    }

    let s = lock(&shared);
    let mut stats = lock(out);
    counters(&s).write_into(&mut stats);
    RobotLatency {
        glove_to_hand: s.io.glove_to_hand.summary(),
        glove_to_robot: s.io.glove_to_robot.summary(),
        robot_to_hand: s.io.robot_to_hand.summary(),
    }
    .write_into(&mut stats);
    RobotValues { max_penetration_ticks: f64::from(s.hand_loop.max_penetration_ticks()) }.write_into(&mut stats);
    for (key, count) in [
        (s.io.command_pub.key(), s.io.command_pub.sequenced()),
        (state_pub.key(), state_pub.sequenced()),
        (s.io.feedback_pub.key(), s.io.feedback_pub.sequenced()),
    ] {
        stats.published.insert(key, count);
    }
    stats.published.insert(mode_pub.key(), mode_pub.sequenced());
    agent.finish(&mut stats);
    Ok(())
}

/// The counters as the stats file and the health report name them.
fn stat_counters<H: HandDriver>(l: &HandLoop<H>, queue_drops: u64, glove_decode_errors: u64) -> RobotCounters {
    let (c, safety) = (l.counters(), l.safety_counters());
    RobotCounters {
        glove_samples: c.glove_samples,
        glove_seq_gaps: c.glove_seq_gaps,
        glove_queue_drops: queue_drops,
        glove_superseded: c.glove_superseded,
        hand_commands: c.hand_commands,
        feedback_published: c.feedback,
        hand_states: c.hand_states,
        hand_errors: c.hand_errors,
        holds: c.holds,
        joint_faults: c.joint_faults,
        replay_commands: c.replay_commands,
        replay_ignored: c.replay_ignored,
        glove_decode_errors,
        targets_clamped: safety.clamped,
        targets_rate_limited: safety.rate_limited,
        targets_non_finite: safety.non_finite,
    }
}
