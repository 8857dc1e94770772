//! Teleoperation through real processes: `dexmouse demo --mode teleop` end to end, live mode switches with
//! `dexmouse mode` while the glove moves, and the arm stopping and holding when the wrist pose goes stale or its
//! tracker dies.

mod common;

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::{Proc, TempDir, Watch, dexmouse, free_port, net_args, python_json, run_demo, s, wait_for, zenoh_args};
use dexmouse_kinematics::ArmModel;
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::{ArmState, GloveSample, HandCommand, Mode, RobotMode, WristPose};
use dexmouse_rt::stalls::StallWitness;
use nix::sys::signal::Signal;
use serde_json::Value;

const START: Duration = Duration::from_secs(20);
/// The longest any awaited event may take on a busy machine before the test fails.
const WAIT: Duration = Duration::from_secs(20);

#[test]
fn demo_in_teleop_mode_drives_the_arm_and_records_it() {
    let _alone = common::rig_alone();
    let dir = TempDir::new("demo-teleop");
    let summary = run_demo(dir.path(), "teleop", &["--mode", "teleop", "--seconds", "6"]);
    let f = |k: &str| summary[k].as_f64().unwrap_or_else(|| panic!("{k} missing in {summary}"));
    assert_eq!(summary["mode"], "teleop");
    let solves = f("ik_solves");
    // IK at 20 Hz for (a little more than) the 6 s of the run.
    // A stall of the machine itself (seen by the demo's witness) costs the solves it lasted.
    let stalled_s = summary["machine_stalls"]["total_ms"].as_f64().unwrap() / 1e3;
    let least = 110.0 - 20.0 * stalled_s;
    assert!((least..=160.0).contains(&solves), "{solves} IK solves in 6 s at 20 Hz ({stalled_s:.2} s of stalls)");
    assert_eq!(f("ik_failures"), 0.0, "{summary}");
    assert!(f("ik_solve_us_p50") > 0.0 && f("ik_solve_us_p50") <= f("ik_solve_us_p99"));
    // The arm keeps within a few millimetres of the moving target (one IK period of interpolation at ~5 cm/s):
    // about 1.8 mm at the median and 3.3 mm at p99 on a quiet machine (the debug build). The median is the quality
    // bound. The p99 moves with scheduling: CI saw 15.06 mm while the mode-switch test's rig ran beside this one,
    // the arm lagging behind the target (never past it: the limits' tests). So the p99 bound catches only a gross
    // failure, such as IK diverging or the arm not following.
    let (p50, p99) = (f("arm_tracking_error_mm_p50"), f("arm_tracking_error_mm_p99"));
    assert!(p50 > 0.0 && p50 < 8.0, "tracking error p50 {p50} mm: {summary}");
    assert!(p99 < 40.0, "tracking error p99 {p99} mm: {summary}");
    assert!(f("arm_cycles") > 5000.0, "the arm loop ran at 1 kHz: {summary}");
    // The hand still follows every glove frame (the glove stops first: its last frame may still be on its way when
    // the robot stops, as in tests/demo.rs), but for what a stall of the machine its witness saw loses (100 ms of
    // the stream each, as the other demo tests allow).
    let (commands, gloves) = (f("hand_commands"), f("glove_frames"));
    let allowed = common::recording_loss_allowed(&summary, 100.0) as f64;
    assert!(
        commands <= gloves && commands + 1.0 + allowed >= gloves,
        "{commands} hand commands for {gloves} glove frames (1 in flight and {allowed} for stalls allowed): {}",
        summary["machine_stalls"]
    );

    let path = summary["recording"].as_str().unwrap();
    let py = python_json("read_mcap.py", [path, "--decode"]);
    assert_eq!(py["metadata"]["episode"]["mode"], "teleoperation", "the episode carries the live mode");
    let decoded = &py["decoded"];
    let states = decoded["/dexmouse/demo/arm/state"].as_array().unwrap();
    let commands = decoded["/dexmouse/demo/arm/command"].as_array().unwrap();
    let tips = decoded["/dexmouse/demo/arm/tip"].as_array().unwrap();
    assert!(states.len() > 400 && states.len() == commands.len() && states.len() == tips.len());
    let gen3 = ArmModel::builtin("gen3").unwrap();
    let names: Vec<String> = gen3.joints.iter().map(|j| j.name.clone()).collect();
    assert_eq!(states[0]["name"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect::<Vec<_>>(), names);
    // The recorded tip is the FK of the recorded joints, and the tip moved with the tracker.
    let (mut lo, mut hi) = ([f64::MAX; 3], [f64::MIN; 3]);
    for (st, tip) in states.iter().zip(tips) {
        let q: Vec<f64> = st["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let p: Vec<f64> = tip["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let fk = gen3.fk(&q).unwrap().translation.vector;
        assert!((fk - dexmouse_kinematics::Vector3::new(p[0], p[1], p[2])).norm() < 1e-9);
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    assert!(hi[1] - lo[1] > 0.03, "the tip swept the figure eight's width: {lo:?} .. {hi:?}");
    let modes: Vec<&str> =
        decoded["/dexmouse/demo/robot/mode"].as_array().unwrap().iter().map(|m| m["mode"].as_str().unwrap()).collect();
    assert!(modes.contains(&"attached") && modes.last() == Some(&"teleop"), "{modes:?}");
}

struct Rig {
    _dir: TempDir,
    robot: Proc,
    _glove: Proc,
    _edge: Proc,
    tracker: Proc,
    rig: String,
    robot_port: u16,
    _session: dexmouse_net::Session,
    arm: Arc<Mutex<Vec<(Instant, ArmState)>>>,
    hand: Arc<Mutex<Vec<(Instant, HandCommand)>>>,
    modes: Arc<Mutex<Vec<RobotMode>>>,
    /// The wrist poses as they arrive here: whether each was tracked.
    poses: Arc<Mutex<Vec<(Instant, bool)>>>,
    /// The edge's glove samples as this test receives them: the glove's clock for the waits.
    gloves: Watch<GloveSample>,
    _subs: Vec<Box<dyn std::any::Any>>,
}

fn rig(name: &str, tracker_extra: &[&str]) -> Rig {
    let dir = TempDir::new(name);
    let (p_robot, p_edge, p_tracker, p_test) = (free_port(), free_port(), free_port(), free_port());
    // As on a busy laptop (the suite runs beside other work): the agents with --realtime (README), the glove with
    // the real-time loop of the microcontroller it stands in for.
    let mut args = s(&["robot", "--rig", name, "--hand", "blue-robin", "--arm", "gen3", "--realtime"]);
    args.extend(net_args(p_robot, &[]));
    let robot = Proc::spawn("robot", dir.path(), &args);
    let link = dir.path().join("glove").display().to_string();
    let glove = Proc::spawn("sim-glove", dir.path(), &s(&["sim-glove", "--link", &link, "--realtime"]));
    wait_for(START, "the glove's link", || std::fs::read_link(dir.path().join("glove")).ok());
    let mut args = s(&["edge", "--rig", name, "--port", &link, "--realtime"]);
    args.extend(net_args(p_edge, &[p_robot]));
    let edge = Proc::spawn("edge", dir.path(), &args);
    let mut args = s(&["sim-tracker", "--rig", name, "--realtime"]);
    args.extend(s(tracker_extra));
    args.extend(net_args(p_tracker, &[p_robot]));
    let tracker = Proc::spawn("tracker", dir.path(), &args);
    let session = common::open_observer(zenoh_args(p_test, &[p_robot, p_edge]));
    let keys = RigKeys::new(name).unwrap();
    let arm = Arc::new(Mutex::new(Vec::new()));
    let hand = Arc::new(Mutex::new(Vec::new()));
    let modes = Arc::new(Mutex::new(Vec::new()));
    let (a, h, m) = (arm.clone(), hand.clone(), modes.clone());
    let s1 = subscribe::<ArmState, _>(&session, &keys.arm_state(), move |rx| {
        a.lock().unwrap().push((Instant::now(), rx.msg))
    })
    .unwrap();
    let s2 = subscribe::<HandCommand, _>(&session, &keys.hand_command(), move |rx| {
        h.lock().unwrap().push((Instant::now(), rx.msg))
    })
    .unwrap();
    let s3 = subscribe::<RobotMode, _>(&session, &keys.robot_mode(), move |rx| m.lock().unwrap().push(rx.msg)).unwrap();
    let gloves = Watch::new(&session, &keys.glove_state());
    let poses = Arc::new(Mutex::new(Vec::new()));
    let p = poses.clone();
    let s4 = subscribe::<WristPose, _>(&session, &keys.wrist_pose(), move |rx| {
        p.lock().unwrap().push((Instant::now(), rx.msg.tracked))
    })
    .unwrap();
    let r = Rig {
        _dir: dir,
        robot,
        _glove: glove,
        _edge: edge,
        tracker,
        rig: name.to_owned(),
        robot_port: p_robot,
        _session: session,
        arm,
        hand,
        modes,
        poses,
        gloves,
        _subs: vec![Box::new(s1), Box::new(s2), Box::new(s3), Box::new(s4)],
    };
    wait_for(START, "arm states and hand commands", || {
        (r.arm.lock().unwrap().len() > 10 && r.hand.lock().unwrap().len() > 10).then_some(())
    });
    r
}

impl Rig {
    /// `dexmouse mode` as an operator runs it; returns its stdout, or its stderr on failure.
    fn mode(&self, mode: Option<&str>) -> Result<Value, String> {
        let mut cmd = dexmouse();
        cmd.args(["mode", "--rig", &self.rig]);
        if let Some(m) = mode {
            cmd.arg(m);
        }
        let out = cmd.args(net_args(free_port(), &[self.robot_port])).output().unwrap();
        if out.status.success() {
            Ok(serde_json::from_slice(&out.stdout).unwrap())
        } else {
            Err(String::from_utf8_lossy(&out.stderr).into_owned())
        }
    }

    fn arm_since(&self, t: Instant) -> Vec<ArmState> {
        self.arm.lock().unwrap().iter().filter(|(at, _)| *at >= t).map(|(_, s)| s.clone()).collect()
    }

    fn hand_commands(&self) -> usize {
        self.hand.lock().unwrap().len()
    }

    /// Waits until `n` more glove samples than `from` have arrived here (the glove runs at 100 Hz); returns the
    /// count then.
    fn wait_gloves(&self, from: usize, n: usize, what: &str) -> usize {
        wait_for(WAIT, &format!("{n} glove samples ({what})"), || {
            let now = self.gloves.len();
            (now >= from + n).then_some(now)
        })
    }

    /// Waits until the arm states received since `t` contain `n` consecutive states that hold still (disengaged,
    /// one commanded position: a later re-engagement does not hide a hold that happened); returns those states.
    fn wait_arm_held(&self, t: Instant, n: usize, what: &str) -> Vec<ArmState> {
        wait_for(WAIT, what, || {
            let states = self.arm_since(t);
            (longest_hold(&states) >= n).then_some(states)
        })
    }
}

/// The longest run of consecutive `states` that hold still: disengaged, each commanding the previous one's position.
fn longest_hold(states: &[ArmState]) -> usize {
    let (mut best, mut run) = (0, 0);
    for (k, st) in states.iter().enumerate() {
        let still = !st.engaged && k > 0 && st.commanded_rad == states[k - 1].commanded_rad;
        run = if still { run + 1 } else { usize::from(!st.engaged) };
        best = best.max(run);
    }
    best
}

/// No two consecutive commanded arm positions (100 Hz state samples) are further apart than the joints' velocity
/// limits allow, and none are missing.
fn assert_arm_never_jumps(states: &[ArmState]) {
    let gen3 = ArmModel::builtin("gen3").unwrap();
    for w in states.windows(2) {
        let dt = (w[1].header.stamp_ns - w[0].header.stamp_ns) as f64 / 1e9;
        for (j, (a, b)) in gen3.joints.iter().zip(w[0].commanded_rad.iter().zip(&w[1].commanded_rad)) {
            assert!(
                (b - a).abs() <= j.max_velocity_rad_s * (dt + 0.002) + 1e-9,
                "{} jumped {} rad in {dt} s",
                j.name,
                b - a
            );
        }
    }
}

#[test]
fn modes_switch_live_while_the_glove_moves_without_jumps() {
    let _alone = common::rig_alone();
    let witness = StallWitness::start();
    let r = rig("modes", &[]);
    assert_eq!(r.mode(None).unwrap()["mode"], "attached");
    // From before the request: `dexmouse mode` returns some time after the switch took effect (a process that
    // starts, opens a session and exits: long on a busy machine), so the engagement is found in the arm's states.
    let t_teleop = Instant::now();
    let reply = r.mode(Some("teleop")).unwrap();
    assert_eq!((reply["mode"].as_str(), reply["previous"].as_str()), (Some("teleop"), Some("attached")));
    // 2.5 s of teleoperation from the clutch's engagement (the arm's state at 100 Hz).
    let all = wait_for(WAIT, "250 arm states in teleop", || {
        let states = r.arm_since(t_teleop);
        let engaged = states.iter().position(|s| s.engaged)?;
        (states.len() >= engaged + 250).then_some(states)
    });
    let engaged = all.iter().position(|s| s.engaged).unwrap();
    let teleop = &all[engaged..];
    // Engaged it stays, but for a stale wrist pose (the safety behaviour: tracking lost holds the arm), which a
    // stall of the machine itself causes (a vCPU its host withholds for ~100 ms beside two CPU-bound processes,
    // counted by the witness, a real-time thread on each CPU): at most one let-go per such stall, from the
    // engagement on (in a stress run the robot let go 183 ms after engaging, for a stale pose, and engaged 29 ms
    // later).
    let let_go = teleop.windows(2).filter(|w| w[0].engaged && !w[1].engaged).count() as u64;
    let stalls = witness.stalls().at_least(common::STALL);
    assert!(let_go <= stalls, "the clutch let go {let_go} times in teleoperation, with {stalls} stalls of the machine");
    // Engaging does not move the arm (from where it stood before); then the arm follows the moving tracker.
    let first = &all[engaged.saturating_sub(1)].commanded_rad;
    assert!(
        teleop[..5].iter().all(|s| s.commanded_rad.iter().zip(first).all(|(a, b)| (a - b).abs() < 1e-3)),
        "the arm moved as the clutch engaged: {:?} -> {:?}",
        first,
        teleop[..5].iter().map(|s| &s.commanded_rad).collect::<Vec<_>>()
    );
    let tip = |s: &ArmState| s.tip_position_m;
    let moved = teleop.iter().map(|s| (tip(s)[1] - tip(&teleop[0])[1]).abs()).fold(0.0, f64::max);
    assert!(moved > 0.005, "the tip follows the tracker: moved {moved} m");

    // Hold: the hand stops taking glove frames, the arm decelerates and stays.
    assert_eq!(r.mode(Some("hold")).unwrap()["previous"], "teleop");
    let t_hold = Instant::now();
    let hand_at_switch = r.hand_commands();
    // Commands already in flight when the switch took effect still arrive (a few of the glove's 10 ms frames);
    // none after. 30 glove frames later (300 ms at 100 Hz) they are all in.
    let gloves = r.wait_gloves(r.gloves.len(), 30, "after the switch to hold");
    let hand_before = r.hand_commands();
    // (And those a stall of the machine held up on their way here: 100 ms of the stream per stall.)
    let in_flight = 10 + common::stall_loss_allowed(witness.stalls().at_least(common::STALL), 100.0);
    let after_hold = (hand_before - hand_at_switch) as u64;
    assert!(after_hold <= in_flight, "{after_hold} hand commands after hold (at most {in_flight})");
    // The hold is watched for 100 glove frames (1 s at 100 Hz, longer on a busy machine), and until the arm has
    // stood still for 50 of its states.
    r.wait_gloves(gloves, 100, "while holding");
    let held = r.wait_arm_held(t_hold, 50, "the arm to stop and hold");
    let hand_during = r.hand_commands();
    assert_eq!(hand_during, hand_before, "no hand commands while holding");
    let held_cmd = held.last().unwrap().commanded_rad.clone();
    let last_held_cmd = r.hand.lock().unwrap().last().unwrap().1.targets_rad.clone();

    // Attached: the hand blends back to the glove from where it was held, the arm stays put.
    assert_eq!(r.mode(Some("attached")).unwrap()["previous"], "hold");
    let t_att = Instant::now();
    // Every command after the hold (the `dexmouse mode` process returns a little after the switch took effect):
    // the 0.5 s blend (50 glove frames) and 50 frames of following.
    wait_for(WAIT, "100 hand commands after the hold", || (r.hand_commands() >= hand_during + 100).then_some(()));
    let resumed: Vec<HandCommand> = r.hand.lock().unwrap()[hand_during..].iter().map(|(_, c)| c.clone()).collect();
    let step = resumed[0].targets_rad.iter().zip(&last_held_cmd).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(step < 0.01, "the first command after hold is where the hand was held ({step} rad away)");
    // No jump: between two commands the hand moves by at most the glove's own step (its targets, retargeted here
    // from the glove frames the commands answer) plus one frame's advance of the blend (at most
    // MAX_BLEND_STEP / blend = 10 ms / 500 ms of the way from the held targets), whatever the glove's stream did.
    let profile = dexmouse_retarget::Profile::builtin("blue-robin").unwrap();
    let glove_targets = |seq: u32| {
        let gloves = r.gloves.seen();
        let g = gloves.iter().find(|(_, g)| g.state.seq == seq).map(|(_, g)| g.state.clone())?;
        let mut t = vec![0.0f32; profile.joint_count()];
        profile.retarget(&g, &mut t);
        Some(t)
    };
    // Pairs of commands whose glove frames this test did not receive (its own subscription lost them to a stall of
    // the machine) cannot be bounded; counted, and allowed as the suite allows lost samples: 100 ms per stall.
    let mut unseen = Vec::new();
    let per_frame = dexmouse_robot::hand_loop::MAX_BLEND_STEP.as_secs_f32() / 0.5;
    let v_max = dexmouse_robot::DEFAULT_MAX_VELOCITY_RAD_S;
    let dt_robot_s = |a: &HandCommand, b: &HandCommand| (b.header.stamp_ns as f32 - a.header.stamp_ns as f32) / 1e9;
    let step = |a: &HandCommand, b: &HandCommand| {
        b.targets_rad.iter().zip(&a.targets_rad).map(|(x, y)| (x - y).abs()).fold(0.0f32, f32::max)
    };
    for (k, w) in resumed.windows(2).enumerate() {
        let d = step(&w[0], &w[1]);
        let (Some(t0), Some(t1)) = (glove_targets(w[0].glove_seq), glove_targets(w[1].glove_seq)) else {
            unseen.push((w[0].glove_seq, w[1].glove_seq));
            continue;
        };
        let glove_step = t1.iter().zip(&t0).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let from_held = t0.iter().zip(&last_held_cmd).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let mut bound = glove_step + per_frame * from_held + 1e-4;
        // The commands are what the safety limits let through: frames the robot handled close together (the edge
        // read them in one go, or the robot was descheduled) are held back to the velocity limit, and the next
        // command catches up, at that limit. So a larger step is allowed only right after a command that itself
        // ran at the limit, and only up to the limit. The limiter measures time with the loop's `now`, the stamps
        // are taken after it: on a busy machine the two gaps differ by milliseconds (a thread descheduled between
        // them), so a command counts as at the limit within 3 ms of slack on its gap, and the next may use as much.
        let at_limit = |a, b| step(a, b) >= 0.95 * v_max * (dt_robot_s(a, b) - 3e-3).max(0.0);
        if k > 0 && at_limit(&resumed[k - 1], &w[0]) {
            bound = bound.max(v_max * (dt_robot_s(&w[0], &w[1]) + 3e-3));
        }
        // What separated the two commands says why a step is large: lost glove frames, a pause of the glove's
        // stream (far apart at the edge), or the robot lagging (far apart at the robot only).
        let dt_s = (w[1].header.stamp_ns as f64 - w[0].header.stamp_ns as f64) / 1e9;
        let before = (k > 0).then(|| (step(&resumed[k - 1], &w[0]), dt_robot_s(&resumed[k - 1], &w[0]) * 1e3));
        assert!(
            d <= bound,
            "hand command jumped {d} rad (bound {bound}: the glove's own step {glove_step} + the blend's) between \
             commands {k} and {} after the hold: glove seq {} -> {}, {:.1} ms apart at the edge, {:.1} ms apart at \
             the robot; the step before (rad, ms apart at the robot): {before:?}",
            k + 1,
            w[0].glove_seq,
            w[1].glove_seq,
            (w[1].glove_stamp_ns as f64 - w[0].glove_stamp_ns as f64) / 1e6,
            dt_s * 1e3,
        );
    }
    let allowed = common::stall_loss_allowed(witness.stalls().at_least(common::STALL), 100.0);
    assert!(
        unseen.len() as u64 <= allowed,
        "{} pairs of commands answer glove frames this test did not receive (at most {allowed}): {unseen:?}",
        unseen.len()
    );
    let attached = r.arm_since(t_att);
    assert!(attached.iter().all(|s| s.commanded_rad == held_cmd), "the arm holds in attached mode");

    // Teleop again: the clutch re-engages at the held pose, without a jump.
    r.mode(Some("teleop")).unwrap();
    let t_again = Instant::now();
    wait_for(WAIT, "150 arm states in teleop again, engaged", || {
        let states = r.arm_since(t_again);
        (states.len() >= 150 && states.iter().any(|s| s.engaged)).then_some(())
    });
    assert_arm_never_jumps(&r.arm_since(t_teleop));
    let modes: Vec<Mode> = r.modes.lock().unwrap().iter().map(|m| m.mode).collect();
    for m in [Mode::Attached, Mode::Teleop, Mode::Hold] {
        assert!(modes.contains(&m), "{m:?} published: {modes:?}");
    }
    // Bad requests are refused with the reason, and change nothing.
    assert!(r.mode(Some("flying")).unwrap_err().contains("possible values: attached, teleop, hold"));
    assert_eq!(r.mode(None).unwrap()["mode"], "teleop");
}

#[test]
fn a_stale_or_lost_pose_stops_the_arm_and_it_resumes_without_a_jump() {
    let _alone = common::rig_alone();
    // The tracker loses tracking from 4 s to 5.5 s after it starts.
    let mut r = rig("stale", &["--lose-tracking-at", "4", "--lose-tracking-for", "1.5"]);
    r.mode(Some("teleop")).unwrap();
    let t0 = Instant::now();
    wait_for(WAIT, "the clutch to engage", || r.arm_since(t0).iter().any(|s| s.engaged).then_some(()));
    // The tracker's own poses say when tracking was lost and when it came back (a pose late on a busy machine is
    // a stale pose, which also stops the arm, but briefly: the arm re-engages as soon as it stands still).
    let (lost, back) = wait_for(Duration::from_secs(20), "tracking to be lost and come back", || {
        let poses = r.poses.lock().unwrap();
        let lost = poses.iter().position(|(_, tracked)| !tracked)?;
        let back = lost + poses[lost..].iter().position(|(_, tracked)| *tracked)?;
        Some((poses[lost].0, poses[back].0))
    });
    // While tracking is lost (1.5 s) the arm comes to a stop and holds there for at least 20 states (200 ms at
    // 100 Hz): judged on the states that arrived while the untracked poses did, however late this test looked.
    let lost_run: Vec<ArmState> =
        r.arm.lock().unwrap().iter().filter(|(at, _)| *at >= lost && *at <= back).map(|(_, s)| s.clone()).collect();
    let held = longest_hold(&lost_run);
    // If not: whether the clutch stayed engaged, or the command kept moving, says which part failed.
    let engaged = lost_run.iter().filter(|s| s.engaged).count();
    let moving = lost_run.windows(2).filter(|w| w[1].commanded_rad != w[0].commanded_rad).count();
    assert!(
        held >= 20,
        "the arm held still for only {held} of the {} states while tracking was lost ({engaged} of them engaged, \
         the command moved between {moving} pairs; untracked poses arrived over {:?})",
        lost_run.len(),
        back - lost
    );
    let back = Instant::now();
    wait_for(WAIT, "100 arm states after tracking came back", || (r.arm_since(back).len() >= 100).then_some(()));
    assert_arm_never_jumps(&r.arm_since(t0));

    // The tracker dies: its poses stop, the arm decelerates to a stop and holds; the agents keep running.
    r.tracker.signal(Signal::SIGKILL);
    let killed = Instant::now();
    r.wait_arm_held(killed, 40, "the arm to stop and hold after the tracker died");
    assert_arm_never_jumps(&r.arm_since(t0));
    assert!(r.robot.is_running());
    let log = r.robot.log_text();
    assert_eq!(log.matches("wrist pose stale").count(), 1, "logged once:\n{log}");
}

#[test]
fn teleop_needs_an_arm_and_says_so() {
    let dir = TempDir::new("no-arm");
    let p_robot = free_port();
    let mut args = s(&["robot", "--rig", "noarm", "--hand", "blue-robin"]);
    args.extend(net_args(p_robot, &[]));
    let _robot = Proc::spawn("robot", dir.path(), &args);
    let ask = |m: &str| {
        dexmouse().args(["mode", "--rig", "noarm", m]).args(net_args(free_port(), &[p_robot])).output().unwrap()
    };
    let out = wait_for(START, "the robot to answer", || {
        let out = ask("teleop");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (!err.contains("no robot agent answered")).then_some(out)
    });
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("drives no arm"), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(ask("hold").status.success());
}
