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
//! - [`RobotConfig`] and [`run`]: the hand loop, event-driven on glove frames with a periodic tick; the arm loop
//!   runs beside it on its own thread.
//! - [`mode`]: the shared mode, its queryable and its client.
//! - [`arm`]: rig configs, the arm setup and the arm loop.
//! - [`sim_hand_for`]: the simulated hand for a profile, holding an object.

pub mod arm;
pub mod mode;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{RecvTimeoutError, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_arm::ArmDriver;
use dexmouse_hand::{HandDriver, JointLimit, SafetyLimits, SimHand, SimHandConfig, SimJoint};
use dexmouse_net::telemetry::{AgentStats, HealthReporter, LatencyHistogram};
use dexmouse_net::typed::Received;
use dexmouse_net::{NetError, Qos, RigKeys, Shutdown, TypedPublisher, subscribe, unix_now_ns};
use dexmouse_protocol::glove::GloveChannel;
use dexmouse_protocol::net::{
    FeedbackCommand, GloveSample, HandCommand, HandState, JointFault, LinkState, Mode, RobotMode,
};
use dexmouse_retarget::Profile;

/// The agent's name in health reports.
pub const AGENT: &str = "robot";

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
            max_velocity_rad_s: 10.0,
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

#[derive(Debug, Default)]
struct Counters {
    glove_samples: u64,
    glove_seq_gaps: u64,
    hand_errors: u64,
    holds: u64,
    joint_faults: u64,
    queue_drops: Arc<AtomicU64>,
}

/// Runs the robot agent with `devices` until `shutdown`; returns its stats.
pub fn run<H: HandDriver>(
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
    mode.set(config.start_mode, "start").map_err(RobotError::Config)?;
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

fn run_hand<H: HandDriver>(
    config: &RobotConfig,
    session: &dexmouse_net::Session,
    hand: H,
    mode_cell: &Arc<mode::ModeCell>,
    shutdown: &Shutdown,
    out: &Mutex<AgentStats>,
) -> Result<(), RobotError> {
    let profile = &config.profile;
    let n = profile.joint_count();
    if hand.joint_count() != n {
        return Err(RobotError::Config(format!(
            "profile {:?} has {n} joints but the hand has {}",
            profile.name,
            hand.joint_count()
        )));
    }
    if config.rate_hz == 0 || config.rate_hz > 10_000 {
        return Err(RobotError::Config(format!("rate_hz {} is not in 1..=10000", config.rate_hz)));
    }
    let limits = profile.joints.iter().map(|j| JointLimit { min_rad: j.min_rad, max_rad: j.max_rad }).collect();
    let mut hand = SafetyLimits::new(hand, limits, config.max_velocity_rad_s)?;
    let keys = &config.keys;
    let mut command_pub = TypedPublisher::<HandCommand>::declare(session, &keys.hand_command(), Qos::Control)?;
    let mut state_pub = TypedPublisher::<HandState>::declare(session, &keys.hand_state(), Qos::State)?;
    let mut feedback_pub = TypedPublisher::<FeedbackCommand>::declare(session, &keys.glove_feedback(), Qos::Control)?;
    let mut mode_pub = TypedPublisher::<RobotMode>::declare(session, &keys.robot_mode(), Qos::State)?;
    let _mode_control = mode::serve(session, keys, mode_cell.clone())?;
    let mut health = HealthReporter::new(session, keys, AGENT)?;
    let _clock = dexmouse_net::clock::serve_clock(session, keys, AGENT)?;
    let described = serde_json::json!({
        "agent": AGENT,
        "rig": keys.rig(),
        "hand": profile.name,
        "joints": n,
        "rate_hz": config.rate_hz,
        "stale_after_ms": config.stale_after.as_millis() as u64,
        "feedback": config.feedback,
        "max_velocity_rad_s": config.max_velocity_rad_s,
        "start_mode": config.start_mode.name(),
        "blend_ms": config.blend.as_millis() as u64,
        "arm": config.arm.as_ref().map(|a| serde_json::json!({
            "model": a.model.name,
            "joints": a.model.joints.iter().map(|j| j.name.clone()).collect::<Vec<_>>(),
            "ik_rate_hz": a.teleop.ik_rate_hz,
            "control_rate_hz": a.teleop.control_rate_hz,
            "workspace_min_m": a.teleop.workspace_min_m,
            "workspace_max_m": a.teleop.workspace_max_m,
            "tracker_to_hand": { "xyz": a.teleop.tracker_to_hand.xyz, "rpy": a.teleop.tracker_to_hand.rpy },
            "motion_scale": a.teleop.motion_scale,
        })),
        "version": env!("CARGO_PKG_VERSION"),
    });
    let _config = dexmouse_net::clock::serve_static(session, &keys.config(AGENT), described.to_string().into_bytes())?;
    let info = serde_json::json!({ "profile": profile.name, "joint_names": profile.joint_names() });
    let _info = dexmouse_net::clock::serve_static(session, &keys.hand_info(), info.to_string().into_bytes())?;

    let mut c = Counters::default();
    let (tx, rx) = sync_channel::<Received<GloveSample>>(256);
    let drops = c.queue_drops.clone();
    let (_glove_sub, glove_decode_errors) = subscribe::<GloveSample, _>(session, &keys.glove_state(), move |rx| {
        if let Err(TrySendError::Full(_)) = tx.try_send(rx) {
            drops.fetch_add(1, Ordering::Relaxed);
        }
    })?;
    tracing::info!("robot agent for rig {:?} driving a {:?} hand ({n} joints)", keys.rig(), profile.name);

    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / f64::from(config.rate_hz));
    let mut next_tick = start;
    let mut targets = vec![0.0f32; n];
    let mut last_glove: Option<Instant> = None;
    let mut last_glove_seq: Option<u32> = None;
    let mut holding = true;
    let mut hand_error_logged = false;
    let mut fault_logged = false;
    let mut fresh: Option<(Instant, dexmouse_hand::HandReading)> = None;
    let mut glove_to_hand = LatencyHistogram::default();
    let mut max_penetration_ticks = 0i32;
    // The targets last sent, and a blend from them toward the glove's when following resumes.
    let mut commanded: Option<Vec<f32>> = hand.read(Duration::ZERO).ok().map(|r| r.positions_rad);
    let mut blend_from: Option<(Instant, Vec<f32>)> = None;
    let (mut mode_now, mut mode_version) = mode_cell.get();
    let mut next_mode_report = start;

    while !shutdown.is_triggered() {
        if mode_cell.version() != mode_version {
            let (m, v) = mode_cell.get();
            let resumed = mode_now == Mode::Hold && m != Mode::Hold;
            (mode_now, mode_version) = (m, v);
            if resumed {
                blend_from = commanded.clone().map(|from| (Instant::now(), from));
            }
            next_mode_report = Instant::now();
        }
        if Instant::now() >= next_mode_report {
            next_mode_report += Duration::from_secs(1);
            let (mode, reason, _) = mode_cell.describe();
            let report = RobotMode { header: mode_pub.next_header(unix_now_ns()), mode, reason };
            let _ = mode_pub.put(&report);
        }
        let wait = next_tick.saturating_duration_since(Instant::now());
        match rx.recv_timeout(wait) {
            Ok(rx) => {
                let sample = rx.msg;
                c.glove_samples += 1;
                if let Some(prev) = last_glove_seq {
                    let gap = sample.state.seq.wrapping_sub(prev).wrapping_sub(1);
                    if gap != 0 && gap < u32::MAX / 2 {
                        c.glove_seq_gaps += u64::from(gap);
                    }
                }
                last_glove_seq = Some(sample.state.seq);
                last_glove = Some(Instant::now());
                if holding {
                    if c.glove_samples > 1 {
                        tracing::info!("glove state is back: following the glove again");
                    }
                    if commanded.is_none() {
                        // Nothing sent yet and no reading at start: where the hand is now is where to blend from.
                        commanded = hand.read(start.elapsed()).ok().map(|r| r.positions_rad);
                    }
                    blend_from = commanded.clone().map(|from| (Instant::now(), from));
                }
                holding = false;
                if mode_now == Mode::Hold {
                    continue;
                }

                profile.retarget(&sample.state, &mut targets);
                if let Some((since, from)) = &blend_from {
                    let alpha = since.elapsed().as_secs_f32() / config.blend.as_secs_f32().max(1e-6);
                    if alpha >= 1.0 {
                        blend_from = None;
                    } else {
                        for (t, f) in targets.iter_mut().zip(from) {
                            *t = f + alpha * (*t - f);
                        }
                    }
                }
                let now = start.elapsed();
                if let Err(e) = hand.command(now, &targets) {
                    c.hand_errors += 1;
                    if !hand_error_logged {
                        tracing::warn!("hand command failed: {e} (further failures are only counted)");
                        hand_error_logged = true;
                    }
                    continue;
                }
                let written_ns = unix_now_ns();
                glove_to_hand.record_span_ns(sample.header.stamp_ns, written_ns);
                let cmd = HandCommand {
                    header: command_pub.next_header(written_ns),
                    glove_seq: sample.state.seq,
                    glove_stamp_ns: sample.header.stamp_ns,
                    targets_rad: targets.clone(),
                };
                let _ = command_pub.put(&cmd);
                // What the safety limits let through, which may lag the target: blends start from there.
                let sent = hand.last_command_rad().unwrap_or(&cmd.targets_rad);
                match &mut commanded {
                    Some(c) if c.len() == sent.len() => c.copy_from_slice(sent),
                    c => *c = Some(sent.to_vec()),
                }

                // Where the fingers are now, in the glove's ticks: the glove renders the difference.
                let reading = match hand.read(start.elapsed()) {
                    Ok(r) => r,
                    Err(e) => {
                        c.hand_errors += 1;
                        if !hand_error_logged {
                            tracing::warn!("hand read failed: {e} (further failures are only counted)");
                            hand_error_logged = true;
                        }
                        continue;
                    }
                };
                let robot_ticks = profile.feedback_ticks(&reading.positions_rad);
                for (q_robot, q_operator) in robot_ticks.iter().zip(sample.state.position_ticks) {
                    if let Some(q_robot) = q_robot {
                        max_penetration_ticks = max_penetration_ticks.max(q_robot - q_operator);
                    }
                }
                if config.feedback {
                    let fb = FeedbackCommand {
                        header: feedback_pub.next_header(unix_now_ns()),
                        glove_seq: sample.state.seq,
                        glove_stamp_ns: sample.header.stamp_ns,
                        robot_position_ticks: robot_ticks,
                    };
                    let _ = feedback_pub.put(&fb);
                }
                fresh = Some((Instant::now(), reading));
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => break,
        }

        let now = Instant::now();
        if now < next_tick {
            continue;
        }
        next_tick += period;
        if now > next_tick + period * 10 {
            next_tick = now + period;
        }
        if !holding && last_glove.is_none_or(|t| now.duration_since(t) > config.stale_after) {
            holding = true;
            c.holds += 1;
            tracing::warn!("no glove state for {} ms: holding the hand where it is", config.stale_after.as_millis());
        }
        // A reading taken for a glove frame within the last half period is published as is: the bus is not read
        // twice for one period.
        let reading = match fresh.take().filter(|(t, _)| now.duration_since(*t) < period / 2) {
            Some((_, r)) => Ok(r),
            None => hand.read(start.elapsed()),
        };
        let hand_fault = match reading {
            Ok(r) => {
                let faulted = !r.faults.is_empty();
                if faulted && !fault_logged {
                    let list: Vec<String> =
                        r.faults.iter().map(|f| format!("joint {} ({})", f.joint, f.reason)).collect();
                    tracing::warn!(
                        "hand faults: {}; the other joints keep working (further faults only counted)",
                        list.join(", ")
                    );
                    fault_logged = true;
                }
                c.joint_faults += r.faults.len() as u64;
                let state = HandState {
                    header: state_pub.next_header(unix_now_ns()),
                    positions_rad: r.positions_rad,
                    currents_ma: r.currents_ma,
                    holding: holding || mode_now == Mode::Hold,
                    faults: r
                        .faults
                        .into_iter()
                        .map(|f| JointFault { joint: f.joint as u16, servo_id: f.id, reason: f.reason })
                        .collect(),
                };
                let _ = state_pub.put(&state);
                faulted
            }
            Err(e) => {
                c.hand_errors += 1;
                if !hand_error_logged {
                    tracing::warn!("hand read failed: {e} (further failures are only counted)");
                    hand_error_logged = true;
                }
                true
            }
        };
        let link = if hand_fault {
            LinkState::Down
        } else if holding {
            LinkState::Stale
        } else {
            LinkState::Up
        };
        health.tick(now, link, || {
            counters_list(&c, command_pub.sequenced(), feedback_pub.sequenced(), state_pub.sequenced())
        });
    }

    let mut stats = out.lock().unwrap_or_else(|p| p.into_inner());
    stats.counters.extend(counters_list(&c, command_pub.sequenced(), feedback_pub.sequenced(), state_pub.sequenced()));
    stats.counters.insert("glove_decode_errors".into(), glove_decode_errors.count());
    let safety = hand.counters();
    stats.counters.insert("targets_clamped".into(), safety.clamped);
    stats.counters.insert("targets_rate_limited".into(), safety.rate_limited);
    stats.counters.insert("targets_non_finite".into(), safety.non_finite);
    stats.latency.insert("glove_to_hand".into(), glove_to_hand.summary());
    stats.values.insert("max_penetration_ticks".into(), f64::from(max_penetration_ticks.max(0)));
    for p in [command_pub.key(), state_pub.key(), feedback_pub.key()].into_iter().zip([
        command_pub.sequenced(),
        state_pub.sequenced(),
        feedback_pub.sequenced(),
    ]) {
        stats.published.insert(p.0, p.1);
    }
    let (health_key, health_count) = health.published();
    stats.published.insert(health_key, health_count);
    stats.published.insert(mode_pub.key(), mode_pub.sequenced());
    Ok(())
}

fn counters_list(c: &Counters, commands: u64, feedback: u64, states: u64) -> Vec<(String, u64)> {
    [
        ("glove_samples", c.glove_samples),
        ("glove_seq_gaps", c.glove_seq_gaps),
        ("glove_queue_drops", c.queue_drops.load(Ordering::Relaxed)),
        ("hand_commands", commands),
        ("feedback_published", feedback),
        ("hand_states", states),
        ("hand_errors", c.hand_errors),
        ("holds", c.holds),
        ("joint_faults", c.joint_faults),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect()
}
