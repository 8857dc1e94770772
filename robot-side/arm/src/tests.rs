use std::time::Duration;

use dexmouse_kinematics::{ArmModel, Isometry3, UnitQuaternion, Vector3};

use super::*;

const MS: Duration = Duration::from_millis(1);
const START: [f64; 7] = [0.0, 0.4, 0.0, 1.6, 0.0, 1.0, 0.0];

fn gen3() -> ArmModel {
    ArmModel::builtin("gen3").unwrap()
}

fn reading(q: &[f64]) -> ArmReading {
    ArmReading { positions_rad: q.to_vec(), velocities_rad_s: vec![0.0; q.len()], fault: None }
}

fn pose_at(p: [f64; 3], rot: Vector3<f64>) -> PoseInput {
    PoseInput {
        tracker_in_world: Isometry3::from_parts(p.into(), UnitQuaternion::from_scaled_axis(rot)),
        age: Duration::from_millis(2),
        tracked: true,
        seq: 0,
    }
}

/// Runs `teleop` for `ms` cycles of 1 ms with the pose given by `pose(t_s)`, checking every command against the
/// follower's limits; returns the commands.
struct Run {
    teleop: Teleop,
    now: Duration,
    commands: Vec<ArmCommand>,
    ticks: Vec<IkTick>,
}

impl Run {
    fn new(config: TeleopConfig) -> Self {
        Self {
            teleop: Teleop::new(gen3(), config, &START).unwrap(),
            now: Duration::ZERO,
            commands: vec![],
            ticks: vec![],
        }
    }
    fn run(&mut self, ms: u32, mut pose: impl FnMut(f64) -> Option<PoseInput>) {
        for _ in 0..ms {
            self.now += MS;
            let measured = reading(self.teleop.command().positions_rad.as_slice());
            // Every cycle a new measurement (as from a tracker as fast as the arm).
            let p = pose(self.now.as_secs_f64()).map(|p| PoseInput { seq: self.now.as_nanos() as u64, ..p });
            if let Some(t) = self.teleop.step(self.now, &measured, p.as_ref()) {
                self.ticks.push(t);
            }
            self.commands.push(self.teleop.command().clone());
        }
    }
    fn tip(&self) -> Isometry3<f64> {
        gen3().fk(&self.teleop.command().positions_rad).unwrap()
    }
}

fn assert_within_limits(commands: &[ArmCommand], scale: f64) {
    let model = gen3();
    for w in commands.windows(2) {
        for (i, j) in model.joints.iter().enumerate() {
            let v = (w[1].positions_rad[i] - w[0].positions_rad[i]) / 1e-3;
            assert!(v.abs() <= j.max_velocity_rad_s * scale * 1.0001 + 1e-9, "joint {i} at {v} rad/s");
            let a = (w[1].velocities_rad_s[i] - w[0].velocities_rad_s[i]) / 1e-3;
            assert!(a.abs() <= j.max_acceleration_rad_s2 * scale * 1.0001 + 1e-6, "joint {i} at {a} rad/s²");
            assert!(j.contains(w[1].positions_rad[i]));
        }
    }
}

#[test]
fn the_sim_arm_follows_its_commands_within_its_velocity_limit() {
    let mut arm = SimArm::new(vec![0.0; 2], vec![1.0, 1.0], 60.0);
    arm.read(Duration::ZERO).unwrap();
    let cmd = ArmCommand { positions_rad: vec![0.5, -0.2], velocities_rad_s: vec![0.0; 2] };
    let mut t = Duration::ZERO;
    let mut last = 0.0;
    for _ in 0..1000 {
        t += MS;
        arm.command(t, &cmd).unwrap();
        let r = arm.read(t).unwrap();
        assert!((r.positions_rad[0] - last).abs() <= 1e-3 + 1e-12, "faster than 1 rad/s");
        last = r.positions_rad[0];
    }
    let r = arm.read(t).unwrap();
    assert!((r.positions_rad[0] - 0.5).abs() < 1e-6 && (r.positions_rad[1] + 0.2).abs() < 1e-6, "{r:?}");
    assert!(arm.command(t, &ArmCommand::default()).is_err());
}

#[test]
fn arm_limits_bound_position_velocity_and_acceleration() {
    let model = gen3();
    let limits = JointLimits::of(&model, 1.0);
    let sim = SimArm::new(START.to_vec(), model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0);
    let mut arm = ArmLimits::new(sim, limits.clone(), MS).unwrap();
    arm.read(Duration::ZERO).unwrap();
    // A target far away, and one beyond joint 2's limit: each command moves at most a·dt² more than the last.
    let mut far = START.to_vec();
    far[0] += 2.0;
    far[1] = 5.0;
    let cmd = ArmCommand { positions_rad: far, velocities_rad_s: vec![0.0; 7] };
    let mut t = Duration::ZERO;
    let mut seen = Vec::new();
    for _ in 0..3000 {
        t += MS;
        arm.command(t, &cmd).unwrap();
        seen.push(arm.inner().clone().read(t).unwrap());
    }
    let c = arm.counters();
    assert!(c.position_clamped > 0 && c.velocity_limited > 0 && c.acceleration_limited > 0, "{c:?}");
    let q = arm.inner().clone().read(t).unwrap().positions_rad;
    assert!(q[1] <= 2.24 + 1e-9, "joint 2 past its limit: {}", q[1]);
    let bad = ArmCommand { positions_rad: vec![f64::NAN; 7], velocities_rad_s: vec![0.0; 7] };
    assert_eq!(arm.command(t, &bad), Err(ArmError::NonFinite(0)));
    assert_eq!(arm.counters().refused, 1);
}

#[test]
fn the_follower_stops_within_its_limits_and_holds() {
    let model = gen3();
    let limits = JointLimits::of(&model, 0.5);
    let mut f = Follower::new(&START, limits.clone(), 20.0);
    // Accelerate toward a far reference for 0.5 s, then stop.
    let mut target = START.to_vec();
    target[0] += 3.0;
    let zeros = vec![0.0; 7];
    for _ in 0..500 {
        f.step(1e-3, Some((&target, &zeros)));
    }
    let v0 = f.velocity()[0];
    assert!(v0 > 0.3, "{v0}");
    let mut steps = 0;
    let mut prev = f.velocity().to_vec();
    while !f.is_stopped() {
        f.step(1e-3, None);
        for (i, l) in limits.iter().enumerate() {
            assert!((f.velocity()[i] - prev[i]).abs() <= l.max_acceleration_rad_s2 * 1e-3 * 1.000001);
        }
        prev = f.velocity().to_vec();
        steps += 1;
        assert!(steps < 10_000);
    }
    // v / a, to the cycle.
    let expected = (v0 / limits[0].max_acceleration_rad_s2 / 1e-3).ceil() as i32;
    assert!((steps - expected).abs() <= 1, "{steps} vs {expected}");
    let held = f.position().to_vec();
    for _ in 0..100 {
        f.step(1e-3, None);
    }
    assert_eq!(f.position(), held.as_slice());
}

#[test]
fn engaging_the_clutch_never_moves_the_arm() {
    let mut run = Run::new(TeleopConfig::default());
    let tip_before = run.tip();
    // The hand is somewhere arbitrary in the tracker's world, turned: the arm must not care.
    run.teleop.engage();
    run.run(500, |_| Some(pose_at([3.0, -1.0, 0.7], Vector3::new(0.4, 1.0, -2.0))));
    assert!(run.teleop.is_engaged());
    let moved = run
        .commands
        .iter()
        .map(|c| c.positions_rad.iter().zip(&START).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(moved < 1e-6, "the arm moved {moved} rad on engaging");
    assert!((run.tip().translation.vector - tip_before.translation.vector).norm() < 1e-6);
    assert_eq!(run.ticks.len(), 10, "IK at 20 Hz for 0.5 s");
    assert!(run.ticks.iter().all(|t| t.solved));
}

#[test]
fn the_tip_follows_the_hand_relative_to_the_clutch() {
    let config = TeleopConfig {
        // The tracker's world is turned 90° about z from the base: hand +x is tip +y.
        base_from_tracker_world: Frame { xyz: [0.0; 3], rpy: [0.0, 0.0, std::f64::consts::FRAC_PI_2] },
        ..TeleopConfig::default()
    };
    let mut run = Run::new(config);
    let tip0 = run.tip();
    run.teleop.engage();
    let base = [1.0, 2.0, 1.0];
    run.run(100, |_| Some(pose_at(base, Vector3::zeros())));
    // Move the hand 5 cm along the world's x over 1 s, then hold it there.
    run.run(2000, |t| {
        let s = ((t - 0.1) / 1.0).clamp(0.0, 1.0);
        Some(pose_at([base[0] + 0.05 * s, base[1], base[2]], Vector3::new(0.0, 0.0, 0.2 * s)))
    });
    let tip = run.tip();
    let d = tip.translation.vector - tip0.translation.vector;
    assert!((d - Vector3::new(0.0, 0.05, 0.0)).norm() < 2e-4, "tip moved {d:?}");
    let turned = tip.rotation * tip0.rotation.inverse();
    assert!((turned.scaled_axis() - Vector3::new(0.0, 0.0, 0.2)).norm() < 2e-3, "{:?}", turned.scaled_axis());
    assert_within_limits(&run.commands, 0.5);
    assert_eq!(run.teleop.counters().ik_failures, 0);
    // Tracking error once the hand holds still: the arm has arrived.
    assert!(run.ticks.last().unwrap().tracking_error_m < 2e-4);
}

#[test]
fn a_stale_pose_stops_the_arm_within_its_limits_and_reengages_without_a_jump() {
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.engage();
    // Moving fast along y.
    let moving = |t: f64| Some(pose_at([0.0, 0.15 * t, 0.0], Vector3::zeros()));
    run.run(1000, moving);
    let speed: f64 = run.teleop.command().velocities_rad_s.iter().map(|v| v.abs()).sum();
    assert!(speed > 0.05, "not moving: {speed}");
    // The pose freezes (its age grows past 100 ms), then stops coming at all.
    let frozen_at = run.now.as_secs_f64();
    run.run(1500, |t| {
        let mut p = pose_at([0.0, 0.15 * frozen_at, 0.0], Vector3::zeros());
        p.age = Duration::from_secs_f64(t - frozen_at);
        (t - frozen_at < 0.5).then_some(p)
    });
    assert!(!run.teleop.is_engaged());
    assert!(run.teleop.is_stopped(), "still moving {:?}", run.teleop.command().velocities_rad_s);
    assert_eq!(run.teleop.counters().pose_losses, 1);
    assert_within_limits(&run.commands, 0.5);
    // Tracking resumes with the hand elsewhere: the clutch re-engages there and the arm does not jump.
    let held = run.teleop.command().positions_rad.clone();
    run.commands.clear();
    run.run(300, |_| Some(pose_at([0.5, -0.3, 0.2], Vector3::new(0.0, 0.3, 0.0))));
    assert!(run.teleop.is_engaged());
    assert_eq!(run.teleop.counters().engagements, 2);
    let moved = run
        .commands
        .iter()
        .map(|c| c.positions_rad.iter().zip(&held).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(moved < 1e-6, "re-engaging moved the arm {moved} rad");
}

#[test]
fn an_untracked_pose_counts_as_lost() {
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.engage();
    run.run(100, |_| Some(pose_at([0.0; 3], Vector3::zeros())));
    assert!(run.teleop.is_engaged());
    run.run(10, |_| Some(PoseInput { tracked: false, ..pose_at([0.0; 3], Vector3::zeros()) }));
    assert!(!run.teleop.is_engaged());
}

#[test]
fn the_workspace_box_bounds_the_target() {
    let config = TeleopConfig {
        workspace_min_m: [-0.2, -0.2, 0.3],
        workspace_max_m: [0.6, 0.2, 0.9],
        ..TeleopConfig::default()
    };
    let mut run = Run::new(config);
    run.teleop.engage();
    run.run(50, |_| Some(pose_at([0.0; 3], Vector3::zeros())));
    // The hand goes 1 m sideways: the tip stops at y = 0.2.
    run.run(4000, |t| Some(pose_at([0.0, (t - 0.05).clamp(0.0, 1.0), 0.0], Vector3::zeros())));
    assert!(run.teleop.counters().workspace_clamped > 0);
    assert!(run.ticks.iter().all(|t| t.target.translation.y <= 0.2 + 1e-12));
    assert!((run.tip().translation.y - 0.2).abs() < 1e-3, "{}", run.tip().translation.y);
}

#[test]
fn ik_runs_at_the_configured_rate() {
    for (rate, expected) in [(20.0, 20), (100.0, 100), (1000.0, 1000)] {
        let mut run = Run::new(TeleopConfig { ik_rate_hz: rate, ..TeleopConfig::default() });
        run.teleop.engage();
        run.run(1000, |t| Some(pose_at([0.02 * t, 0.0, 0.0], Vector3::zeros())));
        assert!((run.ticks.len() as i32 - expected).abs() <= 1, "{rate} Hz: {} solves", run.ticks.len());
        assert!(run.ticks.iter().all(|t| t.solved));
        // At every rate the arm keeps up with 2 cm/s: behind by at most about one IK period and the follower's lag.
        let lag_m = 0.02 * (1.0 / rate + 2.0 / 20.0);
        let worst = run.ticks.iter().skip(run.ticks.len() / 2).map(|t| t.tracking_error_m).fold(0.0, f64::max);
        assert!(worst < lag_m, "{rate} Hz: tracking error {worst} m");
    }
}

#[test]
fn releasing_stops_the_arm_and_holds_it() {
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.engage();
    run.run(600, |t| Some(pose_at([0.0, 0.0, 0.1 * t], Vector3::zeros())));
    run.teleop.release();
    run.run(1500, |t| Some(pose_at([0.0, 0.0, 0.1 * t], Vector3::zeros())));
    assert!(run.teleop.is_stopped() && !run.teleop.is_engaged());
    let held = run.teleop.command().clone();
    run.run(100, |t| Some(pose_at([0.0, 0.0, 0.1 * t], Vector3::zeros())));
    assert_eq!(run.teleop.command(), &held);
    assert_within_limits(&run.commands, 0.5);
}

#[test]
fn bad_configs_are_named() {
    let model = gen3();
    for (config, what) in [
        (TeleopConfig { ik_rate_hz: 0.0, ..TeleopConfig::default() }, "ik_rate_hz"),
        (TeleopConfig { ik_rate_hz: 2000.0, ..TeleopConfig::default() }, "ik_rate_hz"),
        (TeleopConfig { speed_scale: 1.5, ..TeleopConfig::default() }, "speed_scale"),
        (TeleopConfig { workspace_min_m: [1.0, 0.0, 0.0], ..TeleopConfig::default() }, "workspace_min_m[0]"),
        (TeleopConfig { pose_stale_after_ms: 0, ..TeleopConfig::default() }, "pose_stale_after_ms"),
        (
            TeleopConfig {
                base_from_tracker_world: Frame { xyz: [0.1, 0.0, 0.0], rpy: [0.0; 3] },
                ..TeleopConfig::default()
            },
            "base_from_tracker_world",
        ),
    ] {
        let e = Teleop::new(model.clone(), config, &START).err().expect("refused").to_string();
        assert!(e.contains(what), "{e}");
    }
    assert!(Teleop::new(model, TeleopConfig::default(), &[0.0; 6]).is_err());
}

#[test]
fn ik_faster_than_the_tracker_solves_each_measurement_once_and_tracks_smoothly() {
    // A 100 Hz tracker moving at 5 cm/s, IK configured at 1 kHz: one solve per measurement, and each segment spans
    // the 10 ms between measurements instead of jumping within 1 ms.
    let mut errors = Vec::new();
    for ik_rate_hz in [100.0, 1000.0] {
        let mut teleop = Teleop::new(gen3(), TeleopConfig { ik_rate_hz, ..TeleopConfig::default() }, &START).unwrap();
        teleop.engage();
        let (mut now, mut solves, mut worst) = (Duration::ZERO, 0, 0.0f64);
        for k in 0..2000u64 {
            now += MS;
            let sample = k / 10;
            let pose = PoseInput { seq: sample, ..pose_at([0.05 * sample as f64 / 100.0, 0.0, 0.0], Vector3::zeros()) };
            let measured = reading(teleop.command().positions_rad.as_slice());
            if let Some(t) = teleop.step(now, &measured, Some(&pose)) {
                solves += 1;
                if k > 1000 {
                    worst = worst.max(t.tracking_error_m);
                }
            }
        }
        assert!((195..=205).contains(&solves), "{ik_rate_hz} Hz: {solves} solves for 200 measurements");
        errors.push(worst);
    }
    // At 1 kHz the arm tracks as well as at the tracker's own rate (within 0.2 mm).
    assert!(errors[1] < errors[0] + 2e-4, "100 Hz: {} m, 1 kHz: {} m", errors[0], errors[1]);
    assert!(errors[1] < 2e-3, "{errors:?}");
}

#[test]
fn a_late_cycle_never_makes_the_command_jump() {
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.engage();
    run.run(800, |t| Some(pose_at([0.0, 0.15 * t, 0.0], Vector3::zeros())));
    let before = run.teleop.command().clone();
    // The next cycle comes 50 ms late: the command moves at most MAX_CATCH_UP_PERIODS periods' worth.
    run.now += Duration::from_millis(50);
    run.run(1, |t| Some(pose_at([0.0, 0.15 * t, 0.0], Vector3::zeros())));
    let model = gen3();
    let most_s = crate::teleop::MAX_CATCH_UP_PERIODS * 1e-3;
    for (i, j) in model.joints.iter().enumerate() {
        let step = (run.teleop.command().positions_rad[i] - before.positions_rad[i]).abs();
        assert!(step <= j.max_velocity_rad_s * 0.5 * most_s + 1e-12, "joint {i} stepped {step} rad");
    }
}

#[test]
fn an_arm_starting_past_a_limit_is_not_snapped_onto_it() {
    let model = gen3();
    let mut start = START.to_vec();
    start[1] = 2.24 + 0.05; // joint 2 past its upper limit
    let mut f = Follower::new(&start, JointLimits::of(&model, 0.5), 20.0);
    f.step(1e-3, None);
    assert_eq!(f.position()[1], start[1], "no snap while holding");
    let sim = SimArm::new(start.clone(), model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0);
    let mut arm = ArmLimits::new(sim, JointLimits::of(&model, 1.0), MS).unwrap();
    arm.read(Duration::ZERO).unwrap();
    arm.command(MS, &ArmCommand { positions_rad: start.clone(), velocities_rad_s: vec![0.0; 7] }).unwrap();
    assert_eq!(arm.last_sent().unwrap().0[1], start[1], "holding past the limit is allowed");
    // Moving further out is not; moving back in is.
    let mut out = start.clone();
    out[1] += 0.01;
    arm.command(2 * MS, &ArmCommand { positions_rad: out, velocities_rad_s: vec![0.0; 7] }).unwrap();
    assert!(arm.last_sent().unwrap().0[1] <= start[1] + 1e-12);
    assert!(arm.counters().position_clamped > 0);
}

#[test]
fn nan_never_panics_the_follower_and_resync_ignores_it() {
    let model = gen3();
    let mut f = Follower::new(&START, JointLimits::of(&model, 0.5), 20.0);
    let nan = vec![f64::NAN; 7];
    f.step(1e-3, Some((&nan, &nan)));
    assert!(f.position().iter().all(|q| q.is_finite()), "{:?}", f.position());
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.resync(&nan, &[0.0; 7]);
    assert_eq!(run.teleop.command().positions_rad, START.to_vec());
}

#[test]
fn engaging_outside_the_workspace_box_does_not_pull_the_arm_in() {
    // Gen3's tip at START is well above z = 0.3.
    let config = TeleopConfig { workspace_max_m: [0.9, 0.9, 0.3], ..TeleopConfig::default() };
    let mut run = Run::new(config);
    let z0 = run.tip().translation.z;
    assert!(z0 > 0.3);
    run.teleop.engage();
    run.run(500, |_| Some(pose_at([0.0; 3], Vector3::zeros())));
    let moved = run
        .commands
        .iter()
        .map(|c| c.positions_rad.iter().zip(&START).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max))
        .fold(0.0, f64::max);
    assert!(moved < 1e-6, "engaging outside the box moved the arm {moved} rad");
    // Up is further out: refused. Down comes in: allowed.
    run.run(1000, |t| Some(pose_at([0.0, 0.0, 0.05 * (t - 0.5).max(0.0)], Vector3::zeros())));
    assert!(run.tip().translation.z <= z0 + 1e-6);
    run.run(1500, |t| Some(pose_at([0.0, 0.0, -0.05 * (t - 1.5).max(0.0)], Vector3::zeros())));
    assert!(run.tip().translation.z < z0 - 0.02, "{} vs {z0}", run.tip().translation.z);
}

#[test]
fn after_a_short_dropout_the_clutch_reengages_only_at_rest() {
    let mut run = Run::new(TeleopConfig::default());
    run.teleop.engage();
    run.run(1000, |t| Some(pose_at([0.0, 0.15 * t, 0.0], Vector3::zeros())));
    // 120 ms without a fresh pose (stale after 100 ms), then tracking is back at once.
    let lost_at = run.now.as_secs_f64();
    run.run(120, |t| {
        Some(PoseInput {
            age: Duration::from_secs_f64(t - lost_at),
            ..pose_at([0.0, 0.15 * lost_at, 0.0], Vector3::zeros())
        })
    });
    let mut engaged_moving = false;
    for _ in 0..500 {
        let was = run.teleop.is_engaged();
        let moving = !run.teleop.is_stopped();
        run.run(1, |t| Some(pose_at([0.0, 0.15 * t, 0.0], Vector3::zeros())));
        engaged_moving |= !was && run.teleop.is_engaged() && moving;
    }
    assert!(run.teleop.is_engaged());
    assert!(!engaged_moving, "the clutch latched while the arm was still braking");
    assert_eq!(run.teleop.counters().engagements, 2);
}

#[test]
fn commands_sent_in_a_burst_move_only_as_far_as_their_time_allows() {
    let model = gen3();
    let sim = SimArm::new(START.to_vec(), model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0);
    let mut arm = ArmLimits::new(sim, JointLimits::of(&model, 1.0), MS).unwrap();
    arm.read(Duration::ZERO).unwrap();
    let mut far = START.to_vec();
    far[0] += 1.0;
    let cmd = ArmCommand { positions_rad: far, velocities_rad_s: vec![0.0; 7] };
    let mut t = Duration::ZERO;
    for _ in 0..500 {
        t += MS;
        arm.command(t, &cmd).unwrap();
    }
    let (q0, _) = arm.last_sent().map(|(q, v)| (q.to_vec(), v.to_vec())).unwrap();
    // Ten commands 10 µs apart.
    for _ in 0..10 {
        t += Duration::from_micros(10);
        arm.command(t, &cmd).unwrap();
    }
    let q1 = arm.last_sent().unwrap().0[0];
    assert!(q1 - q0[0] <= model.joints[0].max_velocity_rad_s * 100e-6 * 1.001, "moved {} rad in 100 µs", q1 - q0[0]);
}

#[test]
fn a_command_the_limits_hold_back_is_approached_without_overshoot_and_settles() {
    // An upstream that jumps (a late cycle, another planner): the limits slow the arm down, and it comes to rest at
    // the commanded position rather than swinging around it at the acceleration limit.
    let model = gen3();
    let limits = JointLimits::of(&model, 0.5);
    let sim = SimArm::new(START.to_vec(), model.joints.iter().map(|j| j.max_velocity_rad_s).collect(), 60.0);
    let mut arm = ArmLimits::new(sim, limits.clone(), MS).unwrap();
    arm.read(Duration::ZERO).unwrap();
    let mut target = START.to_vec();
    target[0] += 0.3;
    let cmd = ArmCommand { positions_rad: target.clone(), velocities_rad_s: vec![0.0; 7] };
    let mut t = Duration::ZERO;
    let mut sent = Vec::new();
    for _ in 0..4000 {
        t += MS;
        arm.command(t, &cmd).unwrap();
        sent.push(arm.last_sent().unwrap().0[0]);
    }
    let overshoot = sent.iter().map(|q| q - target[0]).fold(f64::NEG_INFINITY, f64::max);
    assert!(overshoot <= 1e-4, "past the commanded position by {overshoot} rad");
    let settled = sent.iter().rposition(|q| (q - target[0]).abs() > 1e-9).map_or(0, |k| k + 1);
    // 0.3 rad at 0.35 rad/s and 4.3 rad/s²: under a second and a half.
    assert!(settled < 1500, "still moving after {settled} ms");
    assert!(sent[settled..].windows(2).all(|w| (w[1] - w[0]).abs() < 1e-9), "at rest on the command");
}
