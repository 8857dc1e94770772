//! The arm loop's decisions with simulated time: modes and the clutch, following, a stale or corrupt pose,
//! driver failures, the state rate.

use std::time::Duration;

use dexmouse_arm::{ArmCommand, ArmDriver, ArmError, ArmReading, SimArm, TeleopConfig};
use dexmouse_protocol::net::{ArmState, Header, Mode, WristPose};

use crate::arm::{ArmSection, ArmSetup};
use crate::arm_loop::*;

#[derive(Default)]
struct Collected {
    reports: Vec<ArmState>,
    notices: Vec<Notice>,
}

impl ArmOutputs for Collected {
    fn arm_state(&mut self, report: ArmState) {
        self.reports.push(report);
    }
    fn notice(&mut self, notice: Notice) {
        self.notices.push(notice);
    }
}

fn setup() -> ArmSetup {
    let section = ArmSection { model: "gen3".into(), start_rad: None, state_rate_hz: 100, kortex: None };
    ArmSetup::new(&section, TeleopConfig::default()).unwrap()
}

fn pose(seq: u64, x_m: f64) -> WristPose {
    WristPose {
        header: Header { seq, stamp_ns: 0 },
        frame_id: "world".into(),
        source_id: "test".into(),
        position_m: [x_m, 0.0, 1.0],
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        tracked: true,
    }
}

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// Runs `cycles` 1 ms cycles from `from`, with a tracker at 100 Hz moving +x at `speed_m_s` from `x0` (none if
/// `tracker` is false). Returns the time after the last cycle and the tracker's position.
fn run<D: ArmDriver>(
    l: &mut ArmLoop<D>,
    out: &mut Collected,
    from: Duration,
    cycles: u64,
    tracker: Option<(f64, f64)>,
    latest: &mut Option<(Duration, WristPose)>,
) -> Duration {
    let mut now = from;
    for _ in 0..cycles {
        if let Some((x0, speed)) = tracker
            && now.as_millis().is_multiple_of(10)
        {
            let seq = now.as_millis() as u64 / 10;
            *latest = Some((now, pose(seq, x0 + speed * now.as_secs_f64())));
        }
        l.step(now, latest.as_ref().map(|(at, p)| (*at, p)), out);
        now += ms(1);
    }
    now
}

fn max_step(reports: &[ArmState]) -> f64 {
    reports
        .windows(2)
        .flat_map(|w| w[0].commanded_rad.iter().zip(&w[1].commanded_rad).map(|(a, b)| (a - b).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn attached_and_hold_keep_the_arm_still_whatever_the_tracker_does() {
    let s = setup();
    let mut l = ArmLoop::new(&s, s.sim_arm(), Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut latest = None;
    let now = run(&mut l, &mut out, Duration::ZERO, 500, Some((0.0, 0.2)), &mut latest);
    l.on_mode(Mode::Hold);
    run(&mut l, &mut out, now, 500, Some((0.0, 0.2)), &mut latest);
    for r in &out.reports {
        assert!(!r.engaged);
        for (q, q0) in r.commanded_rad.iter().zip(&s.start_rad) {
            assert!((q - q0).abs() < 1e-9, "the arm moved: {q} from {q0}");
        }
    }
    assert_eq!(out.reports.len(), 100, "one report every 10 cycles at 100 Hz of 1 kHz");
    assert_eq!(l.counters().cycles, 1000);
}

#[test]
fn teleop_engages_where_the_arm_is_then_follows_the_wrist() {
    let s = setup();
    let mut l = ArmLoop::new(&s, s.sim_arm(), Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut latest = None;
    let now = run(&mut l, &mut out, Duration::ZERO, 100, Some((0.3, 0.05)), &mut latest);
    let before = out.reports.len();
    l.on_mode(Mode::Teleop);
    run(&mut l, &mut out, now, 2000, Some((0.3, 0.05)), &mut latest);
    let teleop = &out.reports[before..];
    assert!(teleop[5..].iter().all(|r| r.engaged), "the clutch engaged");
    for (q, q0) in teleop[0].commanded_rad.iter().zip(&s.start_rad) {
        assert!((q - q0).abs() < 1e-3, "engaging does not move the arm");
    }
    // The wrist moved +5 cm/s in x for 2 s; the tip follows it (relative to the clutch).
    let moved_x = teleop.last().unwrap().tip_position_m[0] - teleop[0].tip_position_m[0];
    assert!((0.07..0.11).contains(&moved_x), "tip moved {moved_x} m in x");
    // 10 ms between reports; the Gen3's joints at half speed: no step above ~0.01 rad.
    assert!(max_step(teleop) < 0.02, "{}", max_step(teleop));
    assert!(l.teleop_counters().ik_solves > 30, "{:?}", l.teleop_counters());
    assert!(out.notices.is_empty(), "{:?}", out.notices);
}

#[test]
fn a_stale_pose_stops_the_arm_within_its_limits() {
    let s = setup();
    let mut l = ArmLoop::new(&s, s.sim_arm(), Mode::Teleop, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut latest = None;
    let now = run(&mut l, &mut out, Duration::ZERO, 1000, Some((0.3, 0.1)), &mut latest);
    assert!(out.reports.last().unwrap().engaged);
    // The tracker stops sending: the newest pose ages past 100 ms, the clutch releases, the arm comes to rest.
    let before = out.reports.len();
    run(&mut l, &mut out, now, 1000, None, &mut latest);
    let after = &out.reports[before..];
    assert!(!after.last().unwrap().engaged);
    assert_eq!(l.teleop_counters().pose_losses, 1);
    let last = &after[after.len() - 2..];
    assert!(max_step(last) < 1e-9, "at rest: {}", max_step(last));
    assert!(max_step(after) < 0.02);
}

#[test]
fn corrupt_poses_are_counted_once_each_and_reported_once() {
    let s = setup();
    let mut l = ArmLoop::new(&s, s.sim_arm(), Mode::Teleop, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut bad = pose(7, f64::NAN);
    for t in 0..50 {
        l.step(ms(t), Some((ms(t), &bad)), &mut out);
    }
    bad.header.seq = 8;
    bad.orientation_xyzw = [0.0; 4];
    bad.position_m = [0.0; 3];
    l.step(ms(50), Some((ms(50), &bad)), &mut out);
    assert_eq!(l.counters().wrist_poses_rejected, 2);
    assert_eq!(out.notices, vec![Notice::BadPose]);
    assert!(out.reports.iter().all(|r| !r.engaged), "no pose, no clutch");
}

/// A simulated arm whose reads fail after `good` of them (the loop takes one when it starts).
struct Flaky {
    arm: SimArm,
    good: u32,
}

impl ArmDriver for Flaky {
    fn joint_count(&self) -> usize {
        self.arm.joint_count()
    }
    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError> {
        if self.good == 0 {
            return Err(ArmError::Device("no reply".into()));
        }
        self.good -= 1;
        self.arm.read(now)
    }
    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        self.arm.command(now, command)
    }
}

#[test]
fn failed_reads_keep_the_last_reading_and_are_reported_once() {
    let s = setup();
    let mut l = ArmLoop::new(&s, Flaky { arm: s.sim_arm(), good: 21 }, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut latest = None;
    run(&mut l, &mut out, Duration::ZERO, 200, None, &mut latest);
    assert_eq!(l.counters().arm_errors, 180);
    assert_eq!(out.notices.len(), 1, "{:?}", out.notices);
    assert!(matches!(&out.notices[0], Notice::ArmFailed { during: "read", .. }));
    assert_eq!(out.reports.len(), 20, "the cycle still runs and reports");
    assert!(out.reports.iter().all(|r| r.positions_rad.iter().all(|q| q.is_finite())));
}

#[test]
fn a_driver_of_the_wrong_size_is_refused() {
    let s = setup();
    let arm = SimArm::new(vec![0.0; 3], vec![1.0; 3], 60.0);
    let e = ArmLoop::new(&s, arm, Mode::Attached, Duration::ZERO).err().unwrap();
    assert!(e.to_string().contains("joints"), "{e}");
}

#[test]
fn replay_follows_recorded_arm_targets_from_where_the_arm_is_and_stops_when_they_do() {
    let s = setup();
    let start = crate::arm::home_rad(&s.model);
    let sim = SimArm::new(start.clone(), s.model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0);
    let mut l = ArmLoop::new(&s, sim, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    // Outside replay a target is ignored, once reported.
    l.on_replay(ms(0), 0, &start, &mut out);
    assert_eq!(l.counters().replay_ignored, 1);
    assert!(matches!(&out.notices[..], [Notice::ReplayIgnored(why)] if why.contains("attached")));
    l.on_mode(Mode::Replay);
    // A recording that moved joint 0 by 0.3 rad over 1.5 s (easing in and out, as a recorded arm does), at 100 Hz,
    // starting 0.1 rad away from the arm.
    let recorded = |k: u64| {
        let u = (k as f64 / 150.0).min(1.0);
        let mut q = start.clone();
        q[0] += 0.1 + 0.3 * u * u * (3.0 - 2.0 * u);
        q
    };
    let mut now = ms(0);
    let mut commanded = Vec::new();
    for cycle in 0..2500u64 {
        if cycle % 10 == 0 && cycle / 10 <= 150 {
            l.on_replay(now, 1_000_000_000 + cycle * 1_000_000, &recorded(cycle / 10), &mut out);
        }
        l.step(now, None, &mut out);
        commanded.push(l.arm().clone().read(now).unwrap().positions_rad[0]);
        now += ms(1);
    }
    assert_eq!(l.counters().replay_targets, 151);
    let reports: Vec<&ArmState> = out.reports.iter().collect();
    let sent: Vec<f64> = reports.iter().map(|r| r.commanded_rad[0]).collect();
    // Continuous from where the arm was: the first command is the start, no step larger than the velocity limit.
    assert!((sent[0] - start[0]).abs() < 0.01, "{} vs {}", sent[0], start[0]);
    let v_max = s.model.joints[0].max_velocity_rad_s;
    assert!(sent.windows(2).all(|w| (w[1] - w[0]).abs() <= v_max * 0.01 + 1e-9), "a step past the velocity limit");
    // It reaches the recording's end and comes to rest there once the targets stop, within 1 mrad.
    let end = recorded(150)[0];
    let last = *sent.last().unwrap();
    assert!((last - end).abs() < 1e-3, "ended at {last}, the recording at {end}");
    let peak = sent.iter().copied().fold(f64::MIN, f64::max);
    assert!(peak <= end + 1e-3, "overshot the recording's end: {peak} vs {end}");
    let tail = &commanded[commanded.len() - 300..];
    assert!(tail.windows(2).all(|w| (w[1] - w[0]).abs() < 1e-6), "the arm is at rest at the end");
}

/// A simulated arm whose readings carry a fault while `faulted` is set.
struct Faulting {
    arm: SimArm,
    faulted: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl ArmDriver for Faulting {
    fn joint_count(&self) -> usize {
        self.arm.joint_count()
    }
    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError> {
        let mut r = self.arm.read(now)?;
        if self.faulted.load(std::sync::atomic::Ordering::Relaxed) {
            r.fault = Some("the arm is in fault".into());
        }
        Ok(r)
    }
    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        self.arm.command(now, command)
    }
}

#[test]
fn an_arm_in_fault_holds_teleoperation_reports_it_and_resumes_only_when_the_mode_is_set_again() {
    let s = setup();
    let faulted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let driver = Faulting { arm: s.sim_arm(), faulted: faulted.clone() };
    let mut l = ArmLoop::new(&s, driver, Mode::Teleop, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let mut latest = None;
    let now = run(&mut l, &mut out, Duration::ZERO, 500, Some((0.3, 0.05)), &mut latest);
    assert!(out.reports.last().unwrap().engaged && out.reports.last().unwrap().fault.is_empty());

    // The arm faults: the clutch lets go at once, arm/state says why, the log says it once.
    faulted.store(true, std::sync::atomic::Ordering::Relaxed);
    let before = out.reports.len();
    let now = run(&mut l, &mut out, now, 1000, Some((0.3, 0.05)), &mut latest);
    let held = &out.reports[before..];
    assert!(held.iter().all(|r| !r.engaged && r.fault == "the arm is in fault"), "{:?}", held[0]);
    // The command comes to a stop within its limits (no jump), and stays.
    assert!(max_step(held) < 0.02);
    let (a, b) = (&held[held.len() - 2].commanded_rad, &held[held.len() - 1].commanded_rad);
    assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9), "stopped");
    assert_eq!(l.counters().faults, 1);
    assert_eq!(out.notices, [Notice::ArmFault("the arm is in fault".into())]);
    // The mode set again while still in fault does not engage.
    l.on_mode(Mode::Teleop);
    let now = run(&mut l, &mut out, now, 100, Some((0.3, 0.05)), &mut latest);
    assert!(!out.reports.last().unwrap().engaged);

    // The fault goes: said once; still held until the operator sets the mode again, then it follows.
    faulted.store(false, std::sync::atomic::Ordering::Relaxed);
    let now = run(&mut l, &mut out, now, 200, Some((0.3, 0.05)), &mut latest);
    assert_eq!(out.notices.last(), Some(&Notice::ArmFaultCleared));
    assert!(!out.reports.last().unwrap().engaged, "no resumption by itself");
    l.on_mode(Mode::Teleop);
    run(&mut l, &mut out, now, 200, Some((0.3, 0.05)), &mut latest);
    assert!(out.reports.last().unwrap().engaged && out.reports.last().unwrap().fault.is_empty());
}
