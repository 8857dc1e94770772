use super::*;
use dexmouse_dynamixel::control_table::XC330_M288;
use dexmouse_dynamixel::virtual_bus::{MemoryPort, VirtualBus};
use dexmouse_dynamixel::virtual_servo::VirtualServo;
use std::time::Instant;

const BAUD_4M_CODE: u8 = 6;

/// A factory XC330-M288 with id `id`, set to 4 Mbps (its factory rate is 57,600).
fn servo(id: u8) -> VirtualServo {
    let mut s = VirtualServo::new(&XC330_M288, id);
    s.write(Duration::ZERO, items::BAUD_RATE.address, &[BAUD_4M_CODE]).unwrap();
    s
}

/// The LEAP bus: servos `ids` at 4 Mbps, behind an in-memory port.
fn port(ids: impl IntoIterator<Item = u8>) -> MemoryPort {
    MemoryPort::new(VirtualBus::new(ids.into_iter().map(servo).collect(), 4_000_000))
}

fn leap() -> DynamixelHandConfig {
    DynamixelHandConfig::builtin("leap").expect("the built-in leap config parses")
}

fn open_leap() -> DynamixelHand<MemoryPort> {
    DynamixelHand::open(port(0..16), leap()).unwrap()
}

fn virtual_bus(hand: &mut DynamixelHand<MemoryPort>) -> &mut VirtualBus {
    hand.bus_mut().port_mut().bus_mut()
}

/// Register `item` of servo `id`, straight from the virtual servo.
fn register(hand: &mut DynamixelHand<MemoryPort>, id: u8, item: &Item) -> i32 {
    let s = virtual_bus(hand).servo_mut(id).expect("servo hears the bus");
    item.decode(&s.read(item.address, u16::from(item.size)).unwrap()).unwrap()
}

#[test]
fn the_builtin_leap_config_has_16_joints_in_id_order() {
    let config = leap();
    assert_eq!(config.name, "leap");
    assert_eq!(config.model, "xc330-m288");
    assert_eq!((config.baud_bps, config.operating_mode, config.return_delay_us), (4_000_000, 5, 0));
    assert_eq!(config.joints.len(), 16);
    for (index, j) in config.joints.iter().enumerate() {
        let side = [0, 4, 8].contains(&index);
        assert_eq!(j.id as usize, index);
        assert_eq!(j.position_p_gain, if side { 450 } else { 600 }, "joint {index}");
        assert_eq!(j.position_d_gain, if side { 150 } else { 200 }, "joint {index}");
        assert_eq!((j.position_i_gain, j.goal_current_ma, j.zero_ticks, j.direction), (0, 550, 2048, 1));
    }
    assert_eq!(DynamixelHandConfig::load("leap").unwrap(), config);
    assert!(DynamixelHandConfig::builtin("allegro").is_none());
    let err = DynamixelHandConfig::load("/no/such/hand.toml").unwrap_err().to_string();
    assert!(err.contains("/no/such/hand.toml") && err.contains("not a built-in hand"), "{err}");
}

#[test]
fn validation_errors_name_the_field() {
    let text = include_str!("../configs/leap.toml");
    let cases = [
        ("baud_bps = 4000000", "baud_bps = 4500000", "baud_bps"),
        ("operating_mode = 5", "operating_mode = 1", "operating_mode"),
        ("return_delay_us = 0", "return_delay_us = 3", "return_delay_us"),
        ("model = \"xc330-m288\"", "model = \"mx-28\"", "model"),
        ("id = 7\n", "id = 253\n", "joint 7 (id 253): id"),
        ("id = 7\n", "id = 3\n", "joint 7 (id 3): id: 3 is also joint 3's"),
        ("position_p_gain = 450", "position_p_gain = 16384", "joint 0 (id 0): position_p_gain"),
        ("position_d_gain = 150", "position_d_gain = 20000", "position_d_gain"),
        ("goal_current_ma = 550", "goal_current_ma = 2400", "joint 0 (id 0): goal_current_ma"),
        ("direction = 1", "direction = 0", "joint 0 (id 0): direction"),
        ("\nzero_ticks = 2048", "\nzero_ticks = 2000000", "joint 0 (id 0): zero_ticks"),
        ("direction = 1", "direction = 1\nsign = 1", "sign"),
        ("name = \"leap\"", "name = \" \"", "name"),
    ];
    for (from, to, expected) in cases {
        let bad = text.replacen(from, to, 1);
        assert_ne!(bad, text, "{from} not found");
        let Err(err) = DynamixelHandConfig::from_toml(&bad, "bad.toml") else { panic!("{to} was accepted") };
        let message = err.to_string();
        assert!(matches!(err, HandError::Config(_)), "{message}");
        assert!(message.contains("bad.toml") && message.contains(expected), "{to}: {message}");
    }
    // Mode 3 bounds zero_ticks to one turn; the XL330's Current Limit is lower than the XC330's.
    let mode3 = text.replacen("operating_mode = 5", "operating_mode = 3", 1).replacen(
        "\nzero_ticks = 2048",
        "\nzero_ticks = 4096",
        1,
    );
    assert!(DynamixelHandConfig::from_toml(&mode3, "x").unwrap_err().to_string().contains("zero_ticks"));
    let xl = text.replacen("model = \"xc330-m288\"", "model = \"xl330-m077\"", 1).replacen(
        "goal_current_ma = 550",
        "goal_current_ma = 2000",
        1,
    );
    assert!(DynamixelHandConfig::from_toml(&xl, "x").unwrap_err().to_string().contains("goal_current_ma"));
    let mut config = leap();
    config.joints.clear();
    assert!(config.validate().unwrap_err().to_string().contains("[[joint]]"));
}

#[test]
fn ticks_and_radians_follow_the_profile_convention() {
    let j = leap().joints[1];
    assert_eq!(j.ticks_to_rad(2048), 0.0);
    assert!((j.ticks_to_rad(3072) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(j.rad_to_ticks(std::f32::consts::FRAC_PI_2, (0, 4095)), 3072);
    assert_eq!(j.rad_to_ticks(-10.0, (0, 4095)), 0, "clamped to the goal range");
    let reversed = ServoJoint { direction: -1, ..j };
    assert_eq!(reversed.rad_to_ticks(std::f32::consts::FRAC_PI_2, (0, 4095)), 1024);
    assert!((reversed.ticks_to_rad(1024) - std::f32::consts::FRAC_PI_2).abs() < 1e-6);
}

#[test]
fn open_configures_every_servo() {
    let mut hand = open_leap();
    let config = leap();
    assert_eq!(hand.joint_count(), 16);
    for j in &config.joints {
        let id = j.id;
        assert_eq!(register(&mut hand, id, &items::OPERATING_MODE), 5, "id {id}");
        assert_eq!(register(&mut hand, id, &items::RETURN_DELAY_TIME), 0, "id {id}");
        // Not the XC330's factory gains (P 1100, D 500) that a mode write after the gains would have restored.
        assert_eq!(register(&mut hand, id, &items::POSITION_P_GAIN), i32::from(j.position_p_gain), "id {id}");
        assert_eq!(register(&mut hand, id, &items::POSITION_I_GAIN), 0, "id {id}");
        assert_eq!(register(&mut hand, id, &items::POSITION_D_GAIN), i32::from(j.position_d_gain), "id {id}");
        // Not the Current Limit (2352) that a mode switch resets Goal Current to.
        assert_eq!(register(&mut hand, id, &items::GOAL_CURRENT), 550, "id {id}");
        assert_eq!(register(&mut hand, id, &items::TORQUE_ENABLE), 1, "id {id}");
        let present = register(&mut hand, id, &items::PRESENT_POSITION);
        assert_eq!(register(&mut hand, id, &items::GOAL_POSITION), present, "id {id} holds where it is");
    }
    assert_eq!(hand.bus_mut().timing().return_delay, Duration::ZERO, "the bus now times with RDT 0");
    let reading = hand.read(Duration::ZERO).unwrap();
    assert!(reading.faults.is_empty(), "{:?}", reading.faults);
    assert!(reading.positions_rad.iter().all(|q| q.abs() < 1e-3), "{:?}", reading.positions_rad);
}

#[test]
fn open_fails_naming_a_servo_that_does_not_answer() {
    let err = DynamixelHand::open(port((0..16).filter(|&id| id != 5)), leap()).unwrap_err();
    assert!(matches!(err, HandError::Joint { joint: 5, .. }), "{err}");
    assert!(err.to_string().contains("servo id 5"), "{err}");
    // A servo at its factory 57,600 bps does not hear a 4 Mbps bus either.
    let mut servos: Vec<VirtualServo> = (0..16).map(servo).collect();
    servos[9] = VirtualServo::new(&XC330_M288, 9);
    let err = DynamixelHand::open(MemoryPort::new(VirtualBus::new(servos, 4_000_000)), leap()).unwrap_err();
    assert!(err.to_string().contains("servo id 9"), "{err}");
}

#[test]
fn open_refuses_a_servo_of_another_model_or_with_a_latched_hardware_error() {
    let mut servos: Vec<VirtualServo> = (0..16).map(servo).collect();
    servos[2] = VirtualServo::new(&control_table::XL330_M077, 2);
    servos[2].write(Duration::ZERO, items::BAUD_RATE.address, &[BAUD_4M_CODE]).unwrap();
    let err = DynamixelHand::open(MemoryPort::new(VirtualBus::new(servos, 4_000_000)), leap()).unwrap_err();
    assert!(matches!(err, HandError::Joint { joint: 2, .. }), "{err}");
    assert!(err.to_string().contains("servo id 2: pings as model xl330-m077"), "{err}");

    let mut servos: Vec<VirtualServo> = (0..16).map(servo).collect();
    servos[11].set_hardware_error(hardware_error::OVERHEATING);
    let err = DynamixelHand::open(MemoryPort::new(VirtualBus::new(servos, 4_000_000)), leap()).unwrap_err();
    assert!(matches!(err, HandError::Joint { joint: 11, .. }), "{err}");
    assert!(err.to_string().contains("servo id 11: writing Torque Enable = 1 failed"), "{err}");
}

#[test]
fn in_position_mode_goals_are_clamped_to_each_servos_limits() {
    let mut config = leap();
    config.operating_mode = mode::POSITION;
    let mut servos: Vec<VirtualServo> = (0..16).map(servo).collect();
    servos[1].write(Duration::ZERO, items::MAX_POSITION_LIMIT.address, &2500i32.to_le_bytes()).unwrap();
    let mut hand = DynamixelHand::open(MemoryPort::new(VirtualBus::new(servos, 4_000_000)), config).unwrap();
    assert_eq!(register(&mut hand, 1, &items::OPERATING_MODE), 3);
    assert_eq!(register(&mut hand, 1, &items::GOAL_CURRENT), 2352, "Goal Current is left alone outside mode 5");
    hand.command(Duration::ZERO, &[1.0; 16]).unwrap();
    assert_eq!(register(&mut hand, 1, &items::GOAL_POSITION), 2500);
    assert_eq!(register(&mut hand, 2, &items::GOAL_POSITION), 2048 + 652);
}

#[test]
fn commands_move_the_joints_toward_their_targets() {
    let mut hand = open_leap();
    let targets: Vec<f32> = (0..16).map(|k| if k % 4 == 0 { -0.1 } else { 0.3 }).collect();
    hand.command(Duration::ZERO, &targets).unwrap();
    let expected_ticks = 2048 + (0.3f32 * 4096.0 / std::f32::consts::TAU).round() as i32;
    assert_eq!(register(&mut hand, 1, &items::GOAL_POSITION), expected_ticks);
    std::thread::sleep(Duration::from_millis(30));
    let early = hand.read(Duration::from_millis(30)).unwrap();
    assert!(early.positions_rad[1] > 0.01, "moving toward the target: {:?}", early.positions_rad);
    if early.positions_rad[1] < 0.29 {
        assert!(early.currents_ma[1] > 100.0, "moving against the damping draws current: {:?}", early.currents_ma);
    }
    let started = Instant::now();
    let reading = loop {
        let r = hand.read(started.elapsed()).unwrap();
        let done = r.positions_rad.iter().zip(&targets).all(|(q, t)| (q - t).abs() < 0.01);
        if done || started.elapsed() > Duration::from_secs(3) {
            break r;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    for (k, (q, t)) in reading.positions_rad.iter().zip(&targets).enumerate() {
        assert!((q - t).abs() < 0.01, "joint {k} at {q}, target {t}");
    }
    assert!(reading.faults.is_empty());
    assert_eq!(hand.command(Duration::ZERO, &[0.0; 3]), Err(HandError::WrongLength { expected: 16, got: 3 }));
    let mut bad = targets.clone();
    bad[2] = f32::NAN;
    assert!(matches!(hand.command(Duration::ZERO, &bad), Err(HandError::Joint { joint: 2, .. })));
}

#[test]
fn a_servo_lost_after_open_is_a_fault_while_the_others_keep_reading() {
    let mut hand = open_leap();
    let held = hand.read(Duration::ZERO).unwrap().positions_rad[5];
    let s = virtual_bus(&mut hand).servo_mut(5).unwrap();
    s.write(Duration::ZERO, items::TORQUE_ENABLE.address, &[0]).unwrap();
    s.write(Duration::ZERO, items::BAUD_RATE.address, &[1]).unwrap(); // now deaf to the 4 Mbps bus
    hand.command(Duration::ZERO, &[0.2; 16]).unwrap();
    std::thread::sleep(Duration::from_millis(30));
    let before = virtual_bus(&mut hand).counters().instructions;
    let r = hand.read(Duration::from_millis(30)).unwrap();
    assert_eq!(virtual_bus(&mut hand).counters().instructions - before, 1, "one fast sync read, no retries");
    assert_eq!(r.faults, vec![JointFault { joint: 5, id: Some(5), reason: "no reply to the fast sync read".into() }]);
    assert_eq!(r.positions_rad[5], held, "the last good position is held");
    assert_eq!(r.currents_ma[5], 0.0);
    for k in (0..16).filter(|&k| k != 5) {
        assert!(r.positions_rad[k] > 0.01, "joint {k} still moves: {:?}", r.positions_rad);
    }
    // With every servo gone the read waits one computed timeout, no more.
    for id in 0..16 {
        if let Some(s) = virtual_bus(&mut hand).servo_mut(id) {
            s.write(Duration::ZERO, items::TORQUE_ENABLE.address, &[0]).unwrap();
            s.write(Duration::ZERO, items::BAUD_RATE.address, &[1]).unwrap();
        }
    }
    let before = virtual_bus(&mut hand).counters().instructions;
    let started = Instant::now();
    let r = hand.read(Duration::from_millis(40)).unwrap();
    let waited = started.elapsed();
    assert_eq!(virtual_bus(&mut hand).counters().instructions - before, 1, "one fast sync read, no retries");
    assert!(waited >= hand.cycle_budget() - t_write(&hand), "waited the computed timeout: {waited:?}");
    // And not a fixed pad beyond it (the bus's own test checks that no read waits past the deadline; this bound
    // only has to hold through a loaded machine's stalls).
    assert!(waited < hand.cycle_budget() + Duration::from_secs(2), "and not much more: {waited:?}");
    assert_eq!(r.faults.len(), 16);
    assert!(r.currents_ma.iter().all(|c| *c == 0.0));
}

/// The Sync Write's share of the cycle budget.
fn t_write(hand: &DynamixelHand<MemoryPort>) -> Duration {
    let n = hand.joint_count();
    hand.cycle_budget() - BusTiming::new(4_000_000).fast_read_timeout(14 + n, n, 8 + n * 14)
}

#[test]
fn a_hardware_error_is_reported_and_its_status_read_at_most_once_a_second() {
    let mut hand = open_leap();
    virtual_bus(&mut hand).servo_mut(3).unwrap().set_hardware_error(hardware_error::OVERLOAD);
    let instructions = |hand: &mut DynamixelHand<MemoryPort>| virtual_bus(hand).counters().instructions;
    let before = instructions(&mut hand);
    let r = hand.read(Duration::from_secs(10)).unwrap();
    assert_eq!(instructions(&mut hand) - before, 2, "the fast sync read and one Hardware Error Status read");
    let fault = JointFault { joint: 3, id: Some(3), reason: "hardware error status 0x20 (overload)".into() };
    assert_eq!(r.faults, vec![fault.clone()]);
    assert_eq!(r.faults[0].to_string(), "joint 3 (servo id 3): hardware error status 0x20 (overload)");
    assert_eq!(r.positions_rad.len(), 16);
    for t_ms in [10_010, 10_500, 10_999] {
        let before = instructions(&mut hand);
        let r = hand.read(Duration::from_millis(t_ms)).unwrap();
        assert_eq!(instructions(&mut hand) - before, 1, "at {t_ms} ms: only the fast sync read");
        assert_eq!(r.faults, vec![fault.clone()], "the last status read is reported");
    }
    let before = instructions(&mut hand);
    hand.read(Duration::from_millis(11_000)).unwrap();
    assert_eq!(instructions(&mut hand) - before, 2, "a second later the status is read again");
    // The alerting servo's data is still used: its position follows the servo.
    virtual_bus(&mut hand).servo_mut(3).unwrap().set_position_ticks(2048.0 + 512.0);
    let r = hand.read(Duration::from_millis(11_010)).unwrap();
    assert!((r.positions_rad[3] - std::f32::consts::FRAC_PI_4).abs() < 1e-3, "{:?}", r.positions_rad);
    virtual_bus(&mut hand).servo_mut(3).unwrap().set_hardware_error(0);
    assert!(hand.read(Duration::from_millis(11_020)).unwrap().faults.is_empty());
}

#[test]
fn several_alerting_servos_share_one_status_read_per_cycle() {
    let mut hand = open_leap();
    for id in [2, 7] {
        virtual_bus(&mut hand).servo_mut(id).unwrap().set_hardware_error(hardware_error::OVERHEATING);
    }
    let first = hand.read(Duration::from_secs(1)).unwrap();
    assert_eq!(first.faults.len(), 2);
    assert_eq!(first.faults[0].reason, "hardware error status 0x04 (overheating)");
    assert_eq!(first.faults[1].reason, "hardware alert (Hardware Error Status not read yet)");
    let second = hand.read(Duration::from_millis(1_010)).unwrap();
    assert_eq!(second.faults[1].reason, "hardware error status 0x04 (overheating)");
    assert_eq!(hardware_error_names(0x21), "input voltage, overload");
    assert_eq!(hardware_error_names(0x42), "unknown bits 0x42");
}

#[test]
fn the_cycle_fits_the_bus_timing() {
    let hand = open_leap();
    let t = BusTiming::new(4_000_000);
    assert_eq!(hand.timing(), t);
    // Fast Sync Read of 16 × 10 B (30 B out, 232 B back in one chain: one turnaround, host margin) + Sync Write
    // of 16 × 4 B (94 B, no reply).
    assert_eq!(hand.cycle_budget(), t.fast_read_timeout(30, 16, 232) + t.wire(94));
    let bytes = t.wire(30 + 232 + 94);
    assert_eq!(bytes, Duration::from_micros(890), "the bytes on the wire at 4 Mbps");
    assert_eq!(hand.cycle_budget(), bytes + t.turnaround + t.latency_margin);
    // Even with a servo missing (the read waits its whole timeout) a cycle fits a 500 Hz period, with the 1 ms
    // host margin of an FTDI adapter whose latency timer is 1 ms.
    assert!(hand.cycle_budget() < Duration::from_millis(2), "{:?}", hand.cycle_budget());
    assert_eq!(hand.hardware_error_read_budget(), t.timeout(14, 1, 12));
}
