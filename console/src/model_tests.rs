//! The console's model with simulated time.

use dexmouse_protocol::net::{GloveSample, Header, JointFault};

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

fn health_with(agent: &str, counters: &[(&str, u64)]) -> Health {
    Health {
        header: Header::default(),
        agent: agent.into(),
        link: LinkState::Up,
        uptime_s: 1.0,
        counters: counters.iter().map(|(k, v)| ((*k).to_owned(), *v)).collect(),
    }
}

#[test]
fn a_latency_warns_when_it_triples_its_lowest_but_not_while_the_agents_start() {
    let mut m = RigModel::new();
    let report = |m: &mut RigModel, t: u64, p99: u64| {
        m.on_health(
            ms(t * 1000),
            &health_with("robot", &[("glove_to_hand_p50_us", 300), ("glove_to_hand_p99_us", p99)]),
        )
    };
    // Start-up's slow first seconds: no warning, and not the baseline.
    report(&mut m, 0, 90_000);
    report(&mut m, 1, 40_000);
    assert!(m.snapshot(ms(1500)).warnings.is_empty());
    for t in 2..8 {
        report(&mut m, t, 2_000);
    }
    let s = m.snapshot(ms(7500));
    assert_eq!(s.latencies[0].what, "glove to hand");
    assert_eq!((s.latencies[0].p50_us, s.latencies[0].p99_us, s.latencies[0].lowest_p99_us), (300, 2_000, 2_000));
    assert!(s.warnings.is_empty());
    // Three times its lowest, but under 5 ms: fine for a hand.
    report(&mut m, 8, 4_500);
    assert!(m.snapshot(ms(8500)).warnings.is_empty());
    report(&mut m, 9, 12_000);
    let w = m.snapshot(ms(9500)).warnings;
    assert_eq!(w, [Warning::RisingLatency { what: "glove to hand".into(), p99_us: 12_000, lowest_us: 2_000 }]);
    assert_eq!(w[0].to_string(), "glove to hand: p99 12.0 ms, 6x its lowest (2.0 ms)");
}

#[test]
fn a_stream_without_a_configured_rate_is_held_to_its_usual_one() {
    let mut m = RigModel::new();
    for k in 0..400u64 {
        m.on_stream(ms(k * 10), "hand/state", k);
    }
    let s = m.snapshot(ms(3990));
    assert!((s.streams[0].nominal_hz.unwrap() - 100.0).abs() < 1.0, "{:?}", s.streams[0]);
    assert!(s.warnings.is_empty());
    for k in 0..100u64 {
        m.on_stream(ms(4000 + k * 40), "hand/state", 400 + k);
    }
    assert!(
        matches!(&m.snapshot(ms(7990)).warnings[..], [Warning::BelowRate { stream, .. }] if stream == "hand/state")
    );
}

#[test]
fn feedback_versions_clocks_and_the_recorders_status_are_shown() {
    use dexmouse_net::recorder_status::{CurrentEpisode, RecorderStatus};
    let mut m = RigModel::new();
    let mut glove = GloveSample { header: Header::default(), device_id: 1, state: Default::default() };
    for k in 0..10u64 {
        glove.header.seq = k;
        glove.state.feedback.engaged_mask = if k < 4 { 0b1 } else { 0 };
        m.on_glove(ms(k * 10), &glove);
    }
    m.on_version("edge", "0.1.0");
    m.on_clock("edge", -16_000);
    // The recorder is idle: its stale link is no warning.
    m.on_health(ms(90), &Health { link: LinkState::Stale, ..health_with("recorder", &[]) });
    m.on_health(ms(90), &health_with("edge", &[]));
    let status = RecorderStatus {
        seq: 1,
        stamp_ns: 0,
        dataset: "d".into(),
        current: Some(CurrentEpisode {
            episode: 3,
            task: "pick".into(),
            elapsed_s: 1.5,
            messages: 10,
            gaps: 0,
            outcome: None,
            silent: vec![],
        }),
        episodes: 2,
        successes: 2,
        failures: 0,
        last: None,
        default_task: "pick".into(),
        hand: Some("blue-robin".into()),
    };
    m.on_recorder_status(ms(95), status.clone());
    let s = m.snapshot(ms(100));
    let fb = s.feedback.clone().unwrap();
    assert_eq!((fb.engaged_frames, fb.frames, fb.engaged_now, fb.released_now), (4, 10, false, false));
    let edge = s.agents.iter().find(|a| a.agent == "edge").unwrap();
    assert_eq!((edge.version.as_deref(), edge.clock_offset_ns), (Some("0.1.0"), Some(-16_000)));
    assert_eq!(s.recorder, Some(status));
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    // The recorder's status stops: said so.
    assert_eq!(m.snapshot(ms(3000)).warnings.last(), Some(&Warning::RecorderSilent { age: ms(2905) }));
    // The recorder says the glove stopped arriving there: said so, as long as that status is fresh.
    let mut without = s.recorder.clone().unwrap();
    without.current.as_mut().unwrap().silent = vec!["glove/state".into()];
    m.on_recorder_status(ms(3000), without);
    let warning = Warning::RecordingWithout { streams: vec!["glove/state".into()] };
    assert!(m.snapshot(ms(3100)).warnings.contains(&warning), "{:?}", m.snapshot(ms(3100)).warnings);
    assert_eq!(warning.to_string(), "recorder: glove/state stopped arriving; the episode records on without it");
    assert!(!m.snapshot(ms(6000)).warnings.contains(&warning), "a stale status says nothing of now");
    // The snapshot travels to the browser as JSON, warnings as their text.
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["agents"][0]["agent"], "edge");
    assert_eq!(json["recorder"]["current"]["episode"], 3);
}
