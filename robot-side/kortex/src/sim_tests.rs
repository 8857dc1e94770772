//! The simulated arm's server logic with simulated time.

use super::*;
use crate::messages::{ActuatorCommand, Empty};

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn sim() -> SimGen3 {
    SimGen3::new(SimArm::new(vec![0.0; 7], vec![1.0; 7], 40.0), SimConfig::default())
}

fn call(s: &mut SimGen3, now: Duration, t: Transport, f: u32, session: u16, id: u16, m: &impl Message) -> Frame {
    s.handle(now, t, &Frame::new(Header::request(f, session, id), m)).expect("an answer")
}

fn login(s: &mut SimGen3, t: Transport, password: &str) -> Frame {
    let info = CreateSessionInfo {
        username: "admin".into(),
        password: password.into(),
        session_inactivity_timeout: 60_000,
        connection_inactivity_timeout: 2_000,
    };
    call(s, ms(0), t, function::CREATE_SESSION, 0, 1, &info)
}

fn refresh(deg: f32, frame_id: u32) -> Command {
    let a = ActuatorCommand { command_id: frame_id, flags: 1, position: deg, velocity: 0.0, ..Default::default() };
    Command { frame_id, actuators: vec![a; 7] }
}

#[test]
fn sessions_need_the_password_and_belong_to_their_transport() {
    let mut s = sim();
    let refused = login(&mut s, Transport::Tcp, "wrong");
    assert_eq!(refused.error().map(|e| (e.0, e.1)), Some((error::DEVICE, error::INVALID_PASSWORD)));
    let tcp = login(&mut s, Transport::Tcp, "admin").header.session_id;
    let udp = login(&mut s, Transport::Udp, "admin").header.session_id;
    assert!(tcp != 0 && udp != 0 && tcp != udp);
    // The answer echoes the message id and the function.
    let a = call(&mut s, ms(1), Transport::Tcp, function::KEEP_ALIVE, tcp, 42, &Empty {});
    assert_eq!((a.header.frame_type, a.header.message_id, a.header.function), (3, 42, function::KEEP_ALIVE));
    assert_eq!(a.error(), None);
    // A TCP session's id over UDP, or no session at all, is refused.
    for (t, session) in [(Transport::Udp, tcp), (Transport::Tcp, 999)] {
        let a = call(&mut s, ms(1), t, function::KEEP_ALIVE, session, 1, &Empty {});
        assert_eq!(a.error().map(|e| e.1), Some(error::INVALID_SESSION));
    }
    // An unknown function and a payload that does not decode are refused, never a panic.
    let a = call(&mut s, ms(1), Transport::Tcp, 0x0002_0fff, tcp, 2, &Empty {});
    assert_eq!(a.error().map(|e| e.1), Some(error::UNSUPPORTED_METHOD));
    let bad = Frame { header: Header::request(function::SET_SERVOING_MODE, tcp, 3), payload: vec![0xff, 0xff] };
    assert_eq!(s.handle(ms(1), Transport::Tcp, &bad).unwrap().error().map(|e| e.1), Some(error::PAYLOAD_DECODING_ERR));
    // Answers are never answered.
    assert!(s.handle(ms(1), Transport::Tcp, &a).is_none());
}

#[test]
fn refresh_needs_low_level_servoing_moves_the_arm_and_a_stopped_stream_faults_it() {
    let mut s = sim();
    let tcp = login(&mut s, Transport::Tcp, "admin").header.session_id;
    let udp = login(&mut s, Transport::Udp, "admin").header.session_id;
    let a = call(&mut s, ms(1), Transport::Udp, function::REFRESH, udp, 1, &refresh(10.0, 1));
    assert_eq!(a.error().map(|e| e.1), Some(error::WRONG_SERVOING_MODE), "single-level servoing refuses Refresh");
    let low = ServoingModeInformation { servoing_mode: servoing_mode::LOW_LEVEL };
    assert_eq!(call(&mut s, ms(2), Transport::Tcp, function::SET_SERVOING_MODE, tcp, 2, &low).error(), None);
    assert_eq!(s.arm_state(), arm_state::SERVOING_LOW_LEVEL);

    // 1 kHz for 0.5 s toward 10 degrees on every joint: the feedback echoes the frame id and follows.
    let mut last = None;
    for k in 0..500u32 {
        let now = ms(3 + u64::from(k));
        let a = call(&mut s, now, Transport::Udp, function::REFRESH, udp, k as u16, &refresh(10.0, k));
        let f: Feedback = a.message().unwrap();
        assert_eq!((f.frame_id, f.actuators[0].command_id), (k, k));
        last = Some(f);
    }
    let f = last.unwrap();
    assert!((f.actuators[3].position - 10.0).abs() < 0.5, "{f:?}");
    assert_eq!(f.base.unwrap().active_state, arm_state::SERVOING_LOW_LEVEL);
    // -10 degrees is sent as 350: the arm goes to -10, not round the long way.
    for k in 0..500u32 {
        call(&mut s, ms(503 + u64::from(k)), Transport::Udp, function::REFRESH, udp, 1, &refresh(350.0, k));
    }
    let q = s.positions_rad(ms(1003));
    assert!((q[0] + 10f64.to_radians()).abs() < 0.01, "{q:?}");
    // The wrong number of actuators is refused.
    let short = Command { frame_id: 1, actuators: vec![ActuatorCommand::default(); 3] };
    assert!(call(&mut s, ms(1004), Transport::Udp, function::REFRESH, udp, 1, &short).error().is_some());

    // The stream stops (the last Refresh taken was at 1002 ms) for longer than the watchdog: the arm faults and
    // holds where it was.
    s.tick(ms(1002 + 499));
    assert_eq!(s.arm_state(), arm_state::SERVOING_LOW_LEVEL, "not before the watchdog's time");
    s.tick(ms(1002 + 501));
    assert_eq!(s.arm_state(), arm_state::IN_FAULT);
    assert_eq!(s.counters().watchdog_faults, 1);
    let a = call(&mut s, ms(1600), Transport::Udp, function::REFRESH, udp, 1, &refresh(90.0, 1));
    assert_eq!(a.error().map(|e| e.1), Some(error::ROBOT_IN_FAULT));
    let still = s.positions_rad(ms(2000));
    assert!((still[0] + 10f64.to_radians()).abs() < 0.01, "held still in fault: {still:?}");
    // Servoing cannot resume in fault; cleared, it can.
    let a = call(&mut s, ms(2001), Transport::Tcp, function::SET_SERVOING_MODE, tcp, 3, &low);
    assert_eq!(a.error().map(|e| e.1), Some(error::ROBOT_IN_FAULT));
    call(&mut s, ms(2002), Transport::Tcp, function::CLEAR_FAULTS, tcp, 4, &Empty {});
    assert_eq!(s.arm_state(), arm_state::SERVOING_READY);
    call(&mut s, ms(2003), Transport::Tcp, function::SET_SERVOING_MODE, tcp, 5, &low);
    assert_eq!(s.arm_state(), arm_state::SERVOING_LOW_LEVEL);
}

#[test]
fn angles_unwrap_to_the_nearest_turn() {
    let tau = std::f64::consts::TAU;
    assert!((unwrap_near(0.1, tau) - (tau + 0.1)).abs() < 1e-12);
    assert!((unwrap_near(-3.1, 3.1) - (tau - 3.1)).abs() < 1e-12);
    assert!((unwrap_near(1.0, 1.2) - 1.0).abs() < 1e-12);
    for deg in [0.0f32, 90.0, 180.0, 270.0, 359.0] {
        let rad = from_kortex_deg(deg);
        assert!(rad > -std::f64::consts::PI - 1e-9 && rad <= std::f64::consts::PI + 1e-9);
        assert!((f64::from(to_kortex_deg(rad)) - f64::from(deg)).abs() < 1e-3, "{deg}");
    }
}
