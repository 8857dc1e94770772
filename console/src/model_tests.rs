//! The console's model with simulated time.

use dexmouse_protocol::net::{Header, JointFault};

use super::*;

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn health(agent: &str, link: LinkState) -> Health {
    Health {
        header: Header::default(),
        agent: agent.into(),
        link,
        uptime_s: 12.0,
        counters: vec![("glove_frames".into(), 7)],
    }
}

fn arm(engaged: bool, fault: &str) -> ArmState {
    ArmState {
        header: Header::default(),
        arm: "gen3".into(),
        joint_names: vec![],
        positions_rad: vec![0.1, 0.2],
        velocities_rad_s: vec![0.0, 0.0],
        commanded_rad: vec![0.1, 0.25],
        tip_position_m: [0.0; 3],
        tip_orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        engaged,
        fault: fault.into(),
    }
}

#[test]
fn agents_are_up_while_their_health_is_fresh_and_their_presence_stands() {
    let mut m = RigModel::new();
    m.on_health(ms(0), &health("edge", LinkState::Up));
    m.on_health(ms(0), &health("robot", LinkState::Up));
    m.on_presence(ms(0), "robot", true);
    let s = m.snapshot(ms(1000));
    assert!(s.agents.iter().all(|a| a.up), "{:?}", s.agents);
    assert_eq!(s.agents[0].counters, [("glove_frames".to_owned(), 7)]);
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);

    // The edge's reports stop: stale after 2.5 s, with its age. The robot's presence goes: gone at once.
    m.on_health(ms(2000), &health("robot", LinkState::Up));
    m.on_presence(ms(2100), "robot", false);
    let s = m.snapshot(ms(3000));
    assert_eq!(
        s.agents.iter().map(|a| (a.agent.as_str(), a.up)).collect::<Vec<_>>(),
        [("edge", false), ("robot", false)]
    );
    assert_eq!(s.warnings[0], Warning::AgentGone { agent: "robot".into() }, "most serious first");
    assert_eq!(s.warnings[1], Warning::AgentStale { agent: "edge".into(), age: ms(3000) });
    assert_eq!(s.warnings[1].to_string(), "edge: no health report for 3.0 s");
    // Back: up again.
    m.on_presence(ms(3100), "robot", true);
    m.on_health(ms(3100), &health("edge", LinkState::Stale));
    let s = m.snapshot(ms(3200));
    assert!(s.agents.iter().all(|a| a.up));
    assert_eq!(s.warnings, [Warning::LinkNotUp { agent: "edge".into(), link: LinkState::Stale }]);
}

#[test]
fn rates_are_counted_over_the_window_and_gaps_from_sequence_numbers() {
    let mut m = RigModel::new();
    m.set_nominal("glove/state", 100.0);
    // 100 Hz for 3 s, but samples 20..=29 never arrive.
    for k in 0..300u64 {
        if !(20..30).contains(&k) {
            m.on_stream(ms(k * 10), "glove/state", k);
        }
    }
    let s = m.snapshot(ms(2990));
    let g = &s.streams[0];
    assert_eq!((g.stream.as_str(), g.gaps, g.received), ("glove/state", 10, 290));
    assert!((g.rate_hz - 100.0).abs() < 1.0, "{}", g.rate_hz);
    assert!(s.warnings.is_empty());
    // Then half the rate for 2 s: below 80 % of nominal, and said so.
    for k in 0..100u64 {
        m.on_stream(ms(3000 + k * 20), "glove/state", 300 + k);
    }
    let s = m.snapshot(ms(4990));
    assert!((s.streams[0].rate_hz - 50.0).abs() < 1.0);
    assert!(matches!(&s.warnings[..], [Warning::BelowRate { stream, .. }] if stream == "glove/state"));
    // A publisher that restarts its sequence is no gap; a stream with no nominal rate is never warned about.
    m.on_stream(ms(5000), "glove/state", 0);
    m.on_stream(ms(5000), "camera/wrist", 0);
    let s = m.snapshot(ms(5000));
    assert_eq!(s.streams.iter().find(|r| r.stream == "glove/state").unwrap().gaps, 10);
    assert_eq!(s.streams.iter().find(|r| r.stream == "camera/wrist").unwrap().nominal_hz, None);
    // Nothing for a while: the rate falls to 0.
    let s = m.snapshot(ms(9000));
    assert!(s.streams.iter().all(|r| r.rate_hz == 0.0));
}

#[test]
fn the_mode_hand_faults_and_the_arm_come_from_their_streams() {
    let mut m = RigModel::new();
    m.on_mode(ms(0), &RobotMode { header: Header::default(), mode: Mode::Teleop, reason: "requested".into() });
    m.on_arm_state(ms(0), &arm(true, ""));
    let s = m.snapshot(ms(10));
    assert_eq!(s.mode, Some((Mode::Teleop, "requested".into())));
    let a = s.arm.unwrap();
    assert!(a.engaged && (a.tracking_rad - 0.05).abs() < 1e-12);
    assert!(s.warnings.is_empty());

    let mut hand = HandState {
        header: Header::default(),
        positions_rad: vec![0.0; 2],
        currents_ma: vec![0.0; 2],
        forces_n: vec![],
        holding: false,
        faults: vec![JointFault { joint: 1, servo_id: Some(3), reason: "no answer".into() }],
    };
    m.on_hand_state(ms(20), &hand);
    m.on_arm_state(ms(20), &arm(false, "the arm is in fault"));
    let s = m.snapshot(ms(30));
    assert_eq!(s.warnings[0], Warning::ArmFault { reason: "the arm is in fault".into() });
    assert_eq!(s.warnings[1], Warning::HandFaults { faults: vec![(1, "no answer".into())] });
    assert_eq!(s.warnings[1].to_string(), "hand faults: joint 1: no answer");
    // The newest state decides: the faults went.
    hand.faults.clear();
    m.on_hand_state(ms(40), &hand);
    m.on_arm_state(ms(40), &arm(true, ""));
    assert!(m.snapshot(ms(50)).warnings.is_empty());
}
