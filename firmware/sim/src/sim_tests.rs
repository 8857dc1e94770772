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
        if let Some(Ok(p)) = frame {
            if let Ok(GloveMessage::State(s)) = decode::<GloveMessage>(p) {
                out.push(s);
            }
        }
    }
    out
}

fn item(s: &VirtualServo, item: &dexmouse_dynamixel::control_table::Item) -> i64 {
    let bytes = s.read(item.address, u16::from(item.size)).unwrap();
    dexmouse_dynamixel::bus::item_value(item, &bytes)
}

#[test]
fn the_firmware_configures_every_actuator() {
    let glove = SimGlove::new(SimGloveConfig::default()).unwrap();
    assert_eq!(glove.servos().len(), 5);
    for s in glove.servos() {
        assert_eq!(item(s, &items::OPERATING_MODE), i64::from(mode::CURRENT_BASED_POSITION));
        assert_eq!(item(s, &items::RETURN_DELAY_TIME), 0);
        assert_eq!(item(s, &items::POSITION_P_GAIN), 400, "gains written after the mode switch");
        assert_eq!(item(s, &items::POSITION_I_GAIN), 0);
        assert_eq!(item(s, &items::GOAL_CURRENT), 0, "no force at start");
        assert_eq!(item(s, &items::BUS_WATCHDOG), 5);
        assert_eq!(item(s, &items::TORQUE_ENABLE), 1);
    }
}

/// Runs `seconds` of the glove at 100 Hz; with `robot` it feeds back a robot finger stuck there (an object).
fn run(seconds: f64, robot: Option<i32>) -> Vec<GloveState> {
    let mut glove = SimGlove::new(SimGloveConfig::default()).unwrap();
    let mut out = Vec::new();
    glove.receive(0, &host(&HostMessage::Hello { protocol_version: PROTOCOL_VERSION }), &mut out);
    let mut dec = FrameDecoder::new();
    let mut all = Vec::new();
    let mut seq = 0;
    for k in 0..(seconds * 100.0) as u64 {
        let now_us = k * 10_000;
        out.clear();
        if let Some(q) = robot {
            seq += 1;
            let fb = ForceFeedback { seq, glove_seq: 0, robot_position_ticks: [Some(q); 5] };
            glove.receive(now_us, &host(&HostMessage::Feedback(fb)), &mut out);
        }
        glove.cycle(now_us, &mut out);
        all.extend(states(&out, &mut dec));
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
