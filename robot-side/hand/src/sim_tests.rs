use super::*;

const FINGER: JointLimit = JointLimit::new(0.0, 1.6);

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

/// Joint 0 closes onto an object at 0.8 rad, joints 1 and 2 are free.
fn grasp_hand() -> SimHand {
    SimHand::new(SimHandConfig::with_defaults(vec![
        SimJoint::blocked(FINGER, 0.0, 0.8),
        SimJoint::free(FINGER, 0.0),
        SimJoint::free(FINGER, 0.0),
    ]))
}

#[test]
fn a_joint_stops_at_the_object_and_its_current_rises_while_free_joints_reach_their_targets() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[1.5, 1.5, 1.0]).unwrap();
    let mut last = HandReading::default();
    for t in (10..=500).step_by(10) {
        last = hand.read(ms(t)).unwrap();
        assert!(last.positions_rad[0] <= 0.8, "joint 0 passed the object at {t} ms");
        let moving = last.positions_rad[1] < 1.5;
        if moving {
            assert!(last.currents_ma[1] > 0.0 && last.currents_ma[1] < 50.0, "{t} ms: {:?}", last.currents_ma);
        }
    }
    assert_eq!(last.positions_rad, vec![0.8, 1.5, 1.0]);
    assert_eq!(last.currents_ma[0], 550.0, "pushed 0.7 rad past the object: k·0.7 = 1050 mA, capped at the limit");
    assert_eq!(&last.currents_ma[1..], &[0.0, 0.0]);

    // The current grows with how far past the object the target is, up to the limit.
    let mut previous = 0.0;
    for (i, target) in [0.82, 0.85, 0.9, 1.0, 1.2].into_iter().enumerate() {
        hand.command(ms(600 + 100 * i as u64), &[target, 1.5, 1.0]).unwrap();
        let current = hand.read(ms(650 + 100 * i as u64)).unwrap().currents_ma[0];
        let want = (1500.0 * (target - 0.8)).min(550.0);
        assert!((current - want).abs() < 0.1, "target {target}: {current} mA, expected {want}");
        assert!(current >= previous);
        previous = current;
    }
    // At the object with the target exactly there: no push.
    hand.command(ms(1200), &[0.8, 1.5, 1.0]).unwrap();
    assert_eq!(hand.read(ms(1250)).unwrap().currents_ma[0], 0.0);
}

#[test]
fn opening_is_unobstructed() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[1.5, 1.5, 1.5]).unwrap();
    hand.read(ms(500)).unwrap();
    hand.command(ms(500), &[0.0, 0.0, 0.3]).unwrap();
    let during = hand.read(ms(550)).unwrap();
    assert!(during.currents_ma.iter().all(|c| *c < 0.0 && *c > -50.0), "{:?}", during.currents_ma);
    assert!((during.positions_rad[0] - 0.4).abs() < 1e-5, "{:?}", during.positions_rad);
    let open = hand.read(ms(1000)).unwrap();
    assert_eq!(open.positions_rad, vec![0.0, 0.0, 0.3]);
    assert_eq!(open.currents_ma, vec![0.0; 3]);
}

#[test]
fn an_object_can_block_motion_toward_smaller_angles() {
    let limit = JointLimit::new(-1.571, 0.0);
    let mut hand = SimHand::new(SimHandConfig::with_defaults(vec![SimJoint::blocked(limit, 0.0, -0.5)]));
    hand.command(ms(0), &[-1.2]).unwrap();
    let r = hand.read(ms(1000)).unwrap();
    assert_eq!(r.positions_rad, vec![-0.5]);
    assert_eq!(r.currents_ma, vec![-550.0]);
    hand.command(ms(1000), &[-0.6]).unwrap();
    assert!((hand.read(ms(1100)).unwrap().currents_ma[0] + 150.0).abs() < 0.1);
    hand.command(ms(1100), &[0.0]).unwrap();
    assert_eq!(hand.read(ms(2000)).unwrap().positions_rad, vec![0.0]);
}

#[test]
fn speeds_respect_the_servo_limit() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[1.6, 1.6, 0.0]).unwrap();
    let mut previous = hand.read(ms(0)).unwrap().positions_rad;
    for t in (7..=300).step_by(7) {
        let now = hand.read(ms(t)).unwrap().positions_rad;
        for (a, b) in previous.iter().zip(&now) {
            assert!((b - a).abs() <= 8.0 * 0.007 + 1e-5, "{t} ms: {a} -> {b}");
        }
        previous = now;
    }
    // 1.6 rad at 8 rad/s takes 200 ms; at 100 ms the free joint is half way.
    let mut hand = grasp_hand();
    hand.command(ms(0), &[0.0, 1.6, 0.0]).unwrap();
    assert!((hand.read(ms(100)).unwrap().positions_rad[1] - 0.8).abs() < 1e-5);
    assert_eq!(hand.read(ms(200)).unwrap().positions_rad[1], 1.6);
}

#[test]
fn targets_beyond_the_limits_stop_at_the_limits_with_no_current() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[0.0, 5.0, -5.0]).unwrap();
    let r = hand.read(ms(1000)).unwrap();
    assert_eq!(r.positions_rad, vec![0.0, 1.6, 0.0]);
    assert_eq!(r.currents_ma, vec![0.0; 3]);
}

#[test]
fn commands_of_the_wrong_length_or_non_finite_are_rejected_unchanged() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[0.5, 0.5, 0.5]).unwrap();
    assert_eq!(hand.command(ms(10), &[1.0, 1.0]), Err(HandError::WrongLength { expected: 3, got: 2 }));
    let err = hand.command(ms(10), &[1.0, f32::NAN, 1.0]).unwrap_err();
    assert!(matches!(err, HandError::Joint { joint: 1, .. }), "{err}");
    assert_eq!(hand.targets_rad(), vec![0.5; 3]);
}

#[test]
fn time_going_backwards_moves_nothing() {
    let mut hand = grasp_hand();
    hand.command(ms(100), &[1.0, 1.0, 1.0]).unwrap();
    let at_150 = hand.read(ms(150)).unwrap();
    assert_eq!(hand.read(ms(120)).unwrap().positions_rad, at_150.positions_rad);
    assert_eq!(hand.read(ms(150)).unwrap().positions_rad, at_150.positions_rad);
    assert_eq!(hand.now(), ms(150));
}

#[test]
fn injected_faults_are_reported_per_joint_until_cleared() {
    let mut hand = grasp_hand();
    hand.command(ms(0), &[0.0, 1.0, 1.0]).unwrap();
    hand.set_fault(2, Some("overload error".to_owned()));
    hand.set_fault(1, Some("overheating".to_owned()));
    hand.set_fault(9, Some("ignored".to_owned()));
    assert_eq!(hand.fault(2), Some("overload error"));
    let r = hand.read(ms(100)).unwrap();
    assert_eq!(
        r.faults,
        vec![
            JointFault { joint: 1, id: None, reason: "overheating".to_owned() },
            JointFault { joint: 2, id: None, reason: "overload error".to_owned() },
        ]
    );
    assert!(r.is_faulted(1) && !r.is_faulted(0));
    assert_eq!(r.faults[0].to_string(), "joint 1: overheating");
    assert_eq!(r.positions_rad.len(), 3, "the other joints are still read");
    assert!((r.positions_rad[1] - 0.8).abs() < 1e-5, "the physics keeps running: {:?}", r.positions_rad);
    hand.set_fault(1, None);
    hand.set_fault(2, None);
    assert!(hand.read(ms(200)).unwrap().faults.is_empty());
}

#[test]
fn the_same_calls_give_the_same_readings() {
    let run = || {
        let mut hand = grasp_hand();
        let mut readings = Vec::new();
        for step in 0..200u64 {
            let f = (step as f32 * 0.05).sin().abs();
            hand.command(ms(step * 3), &[1.5 * f, 1.2 * f, 0.7]).unwrap();
            readings.push(hand.read(ms(step * 3 + 1)).unwrap());
        }
        readings
    };
    assert_eq!(run(), run());
}

#[test]
fn validation_catches_bad_configurations() {
    let ok = SimHandConfig::with_defaults(vec![SimJoint::free(FINGER, 0.0)]);
    assert!(SimHand::try_new(ok.clone()).is_ok());
    let mut bad = ok.clone();
    bad.joints[0].limit = JointLimit::new(1.0, 0.0);
    assert!(matches!(SimHand::try_new(bad), Err(HandError::Joint { joint: 0, .. })));
    let mut bad = ok.clone();
    bad.joints[0].contact_rad = Some(f32::NAN);
    assert!(SimHand::try_new(bad).is_err());
    let mut bad = ok;
    bad.max_velocity_rad_s = 0.0;
    assert!(matches!(SimHand::try_new(bad), Err(HandError::Config(_))));
    // `new` never panics: out-of-range starts are clamped.
    let hand = SimHand::new(SimHandConfig::with_defaults(vec![SimJoint::free(FINGER, 9.0)]));
    assert_eq!(hand.positions_rad(), vec![1.6]);
}
