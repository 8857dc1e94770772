//! The simulated glove in memory: the firmware configures the virtual XL330s as DEX-Mouse needs, and its force
//! feedback, rendered by the servos' current-based position mode, stops the operator's fingers.

use dexmouse_dynamixel::control_table::{items, mode};
use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::frame::{FrameDecoder, MAX_FRAME, encode_message};
use dexmouse_protocol::link::{ForceFeedback, GloveState, HostMessage};

use super::*;

fn host(msg: &HostMessage) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_message(msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn states(bytes: &[u8], dec: &mut FrameDecoder) -> Vec<GloveState> {
    let mut out = Vec::new();
    let mut rest = bytes;
    while !rest.is_empty() {
        let (used, frame) = dec.push(rest);
        rest = &rest[used..];
        if let Some(Ok(p)) = frame
            && let Ok(GloveMessage::State(s)) = decode::<GloveMessage>(p)
        {
            out.push(s);
        }
    }
    out
}

fn item(s: &VirtualServo, item: &dexmouse_dynamixel::control_table::Item) -> i64 {
    let bytes = s.read(item.address, u16::from(item.size)).unwrap();
    dexmouse_dynamixel::bus::item_value(item, &bytes)
}

#[test]
fn the_firmware_configures_every_actuator_and_enables_torque_only_after_the_handshake() {
    let mut glove = SimGlove::new(SimGloveConfig::default()).unwrap();
    assert_eq!(glove.servos().len(), 5);
    for s in glove.servos() {
        assert_eq!(item(s, &items::OPERATING_MODE), i64::from(mode::CURRENT_BASED_POSITION));
        assert_eq!(item(s, &items::RETURN_DELAY_TIME), 0);
        assert_eq!(item(s, &items::POSITION_P_GAIN), 400, "gains written after the mode switch");
        assert_eq!(item(s, &items::POSITION_I_GAIN), 0);
        assert_eq!(item(s, &items::GOAL_CURRENT), 0, "no force at start");
        assert_eq!(item(s, &items::TORQUE_ENABLE), 0, "no torque before a host");
        assert_eq!(item(s, &items::BUS_WATCHDOG), 0);
    }
    let mut out = Vec::new();
    glove.cycle(0, &mut out);
    glove.receive(5_000, &host(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION + 1 }), &mut out);
    glove.cycle(10_000, &mut out);
    assert!(glove.servos().iter().all(|s| item(s, &items::TORQUE_ENABLE) == 0), "not after a refused handshake");
    glove.receive(15_000, &host(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION }), &mut out);
    glove.cycle(20_000, &mut out);
    for s in glove.servos() {
        assert_eq!(item(s, &items::TORQUE_ENABLE), 1);
        assert_eq!(item(s, &items::BUS_WATCHDOG), 5, "armed with the torque");
    }
    assert_eq!(glove.stats().actuator_errors, 0);
}

#[test]
fn after_a_stall_longer_than_the_bus_watchdog_the_firmware_rearms_it() {
    let mut glove = SimGlove::new(SimGloveConfig::default()).unwrap();
    let mut out = Vec::new();
    glove.receive(0, &host(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION }), &mut out);
    glove.cycle(0, &mut out);
    glove.cycle(10_000, &mut out);
    // The loop stalls for 150 ms, longer than the 100 ms watchdog: the servos stop and refuse Goal writes until
    // the watchdog is cleared. The next cycle re-arms it, so feedback renders force again at once.
    let fb = ForceFeedback { seq: 1, glove_seq: 0, robot_position_ticks: [Some(4000); 5] };
    glove.receive(159_000, &host(&HostMessage::Feedback(fb)), &mut out);
    glove.cycle(160_000, &mut out);
    for s in glove.servos() {
        assert_eq!(item(s, &items::BUS_WATCHDOG), 5, "armed again");
        assert!(item(s, &items::GOAL_CURRENT) > 0, "the Goal Current write was accepted");
    }
    assert_eq!(glove.stats().actuator_errors, 0);
}

/// Runs `seconds` of the glove at 100 Hz; with `robot` it feeds back a robot finger stuck there (an object).
fn run(seconds: f64, robot: Option<i32>) -> Vec<GloveState> {
    let mut glove = SimGlove::new(SimGloveConfig::default()).unwrap();
    let mut out = Vec::new();
    glove.receive(0, &host(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION }), &mut out);
    let mut dec = FrameDecoder::new();
    let mut all = Vec::new();
    let mut seq = 0;
    let mut now_us = 0;
    for _ in 0..(seconds * 100.0) as u64 {
        out.clear();
        if let Some(q) = robot {
            seq += 1;
            let fb = ForceFeedback { seq, glove_seq: 0, robot_position_ticks: [Some(q); 5] };
            glove.receive(now_us, &host(&HostMessage::Feedback(fb)), &mut out);
        }
        glove.cycle(now_us, &mut out);
        all.extend(states(&out, &mut dec));
        now_us = glove.finish_cycle(now_us + 700);
    }
    assert_eq!(glove.stats().actuator_errors, 0);
    all
}

#[test]
fn rendered_force_stops_the_operator_at_the_object() {
    // The script closes to 95 % (1126 ticks); an object stops the robot at the middle (2048 ticks).
    let free = run(2.5, None);
    let walled = run(2.5, Some(2048));
    let deepest = |s: &[GloveState]| s.iter().map(|g| 2048 - g.position_ticks[0]).max().unwrap();
    let (p_free, p_walled) = (deepest(&free), deepest(&walled));
    assert!(p_free > 850, "without force the finger closes past the object: {p_free}");
    assert!(p_walled < p_free / 2, "the rendered wall holds the finger: {p_walled} vs {p_free}");
    let held = walled.last().unwrap();
    assert_eq!(held.feedback.engaged_mask, 0x1F);
    assert!(held.current_ma[0] > 300, "the actuator pushes back: {} mA", held.current_ma[0]);
    assert!(free.iter().all(|g| g.goal_current_ma == [0; 5]));
}

#[test]
fn state_frames_report_a_healthy_encoder_and_the_loops_timing() {
    let states = run(2.5, None);
    let last = states.last().unwrap();
    assert!(last.encoder.is_healthy());
    // The in-memory loop wakes exactly on its deadlines and works 700 µs per cycle.
    assert_eq!(
        last.timing,
        dexmouse_protocol::link::LoopTiming {
            period_jitter_max_us: 0,
            period_jitter_rms_us: 0,
            busy_max_us: 700,
            overruns: 0
        }
    );
    let periods: Vec<u64> = states.windows(2).map(|w| w[1].glove_time_us - w[0].glove_time_us).collect();
    assert!(periods.iter().all(|&p| p == 10_000), "the schedule is the firmware's 100 Hz grid");
}

#[test]
fn the_loop_never_wakes_before_its_deadline() {
    // A deadline in the past returns at once; a future one is never early.
    super::sleep_until(0);
    for offset_us in [20u64, 300, 2_000] {
        let deadline_ns = super::monotonic_ns() + offset_us * 1000;
        super::sleep_until(deadline_ns);
        assert!(super::monotonic_ns() >= deadline_ns, "woke before a deadline {offset_us} us ahead");
    }
}
