use super::*;
use crate::control_table::{XC330_M288, XL330_M077, hardware_error};
use std::boxed::Box;
use std::time::Duration;

fn ms(x: u64) -> Duration {
    Duration::from_millis(x)
}

fn put(s: &mut VirtualServo, now: Duration, item: &Item, value: i32) -> Result<(), u8> {
    s.write(now, item.address, &item.encode(value)[..usize::from(item.size)])
}

fn get(s: &VirtualServo, item: &Item) -> i32 {
    let bytes = s.read(item.address, u16::from(item.size)).expect("readable");
    item.decode(&bytes).expect("sized")
}

/// A servo in `mode` with the torque on, at t = 0.
fn running(model: &'static Model, m: u8) -> VirtualServo {
    let mut s = VirtualServo::new(model, 1);
    put(&mut s, ms(0), &items::OPERATING_MODE, i32::from(m)).unwrap();
    put(&mut s, ms(0), &items::TORQUE_ENABLE, 1).unwrap();
    s
}

#[test]
fn factory_defaults_follow_each_models_table() {
    for model in [&XL330_M077, &XC330_M288] {
        let s = VirtualServo::new(model, 7);
        for item in model.items.iter().filter(|i| i.address != items::ID.address) {
            if let Some(init) = item.initial {
                assert_eq!(get(&s, item), init, "{} {}", model.name, item.name);
            }
        }
        assert_eq!(s.ping(), (model.model_number, 52));
        assert_eq!((s.id(), get(&s, &items::ID)), (7, 7));
        assert_eq!((s.baud_bps(), s.return_delay_us(), s.status_return_level()), (57_600, 500, 2));
        assert_eq!((s.operating_mode(), s.torque_enabled(), s.hardware_error()), (3, false, 0));
        assert_eq!(get(&s, &items::CURRENT_LIMIT), i32::from(model.current_limit_ma));
        assert_eq!(get(&s, &items::GOAL_CURRENT), i32::from(model.current_limit_ma));
        assert_eq!(get(&s, &items::GOAL_PWM), 885);
        assert_eq!((get(&s, &items::MAX_POSITION_LIMIT), get(&s, &items::MIN_POSITION_LIMIT)), (4095, 0));
        assert_eq!((get(&s, &items::PRESENT_POSITION), get(&s, &items::GOAL_POSITION)), (2048, 2048));
        assert_eq!((get(&s, &items::PRESENT_INPUT_VOLTAGE), get(&s, &items::PRESENT_TEMPERATURE)), (50, 30));
        assert_eq!((get(&s, &items::PRESENT_CURRENT), get(&s, &items::MOVING)), (0, 0));
    }
    let (xl, xc) = (VirtualServo::new(&XL330_M077, 1), VirtualServo::new(&XC330_M288, 1));
    assert_eq!((get(&xl, &items::POSITION_P_GAIN), get(&xc, &items::POSITION_P_GAIN)), (400, 1100));
    assert_eq!((get(&xl, &items::POSITION_D_GAIN), get(&xc, &items::POSITION_D_GAIN)), (0, 500));
    assert_eq!(xl.ping(), (1190, 52));
    assert_eq!(xc.ping(), (1240, 52));
    assert_eq!(VirtualServo::new(&XL330_M077, 254).id(), 252);
}

#[test]
fn eeprom_is_writable_only_with_the_torque_off() {
    let mut s = running(&XL330_M077, mode::POSITION);
    assert_eq!(put(&mut s, ms(1), &items::ID, 9), Err(status_error::ACCESS));
    assert_eq!(put(&mut s, ms(1), &items::RETURN_DELAY_TIME, 0), Err(status_error::ACCESS));
    assert_eq!((s.id(), s.return_delay_us()), (1, 500));
    put(&mut s, ms(2), &items::TORQUE_ENABLE, 0).unwrap();
    put(&mut s, ms(2), &items::ID, 9).unwrap();
    put(&mut s, ms(2), &items::RETURN_DELAY_TIME, 0).unwrap();
    put(&mut s, ms(2), &items::BAUD_RATE, 6).unwrap();
    assert_eq!((s.id(), s.return_delay_us(), s.baud_bps()), (9, 0, 4_000_000));
}

#[test]
fn read_only_reserved_and_partial_writes_are_refused_whole() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    for item in [items::MODEL_NUMBER, items::PRESENT_POSITION, items::HARDWARE_ERROR_STATUS, items::MOVING] {
        assert_eq!(put(&mut s, ms(0), &item, 1), Err(status_error::ACCESS), "{}", item.name);
    }
    assert_eq!(s.write(ms(0), 14, &[0]), Err(status_error::ACCESS), "reserved");
    assert_eq!(s.write(ms(0), 64, &[1, 0, 0]), Err(status_error::ACCESS), "66 is reserved");
    assert!(!s.torque_enabled());
    assert_eq!(s.write(ms(0), 116, &[0, 8]), Err(status_error::DATA_LENGTH));
    assert_eq!(s.write(ms(0), 118, &[0, 0, 0, 0]), Err(status_error::DATA_LENGTH));
    assert_eq!(s.write(ms(0), 0, &[]), Err(status_error::DATA_LENGTH));
    assert_eq!(s.write(ms(0), 226, &[0, 0, 0]), Err(status_error::ACCESS));
    // 100..=119 = Goal PWM, Current, Velocity, Profile Acc, Vel, Goal Position: one bad value spoils all.
    let block = |current: i16| {
        let mut b = std::vec::Vec::new();
        b.extend_from_slice(&500i16.to_le_bytes());
        b.extend_from_slice(&current.to_le_bytes());
        b.extend_from_slice(&[0; 12]);
        b.extend_from_slice(&3000i32.to_le_bytes());
        b
    };
    let before = s.read(0, 228).unwrap();
    assert_eq!(s.write(ms(0), 100, &block(1751)), Err(status_error::DATA_LIMIT));
    assert_eq!(s.read(0, 228).unwrap(), before);
    s.write(ms(0), 100, &block(300)).unwrap();
    assert_eq!((get(&s, &items::GOAL_PWM), get(&s, &items::GOAL_CURRENT)), (500, 300));
    assert_eq!(get(&s, &items::GOAL_POSITION), 3000);
}

#[test]
fn reads_beyond_the_table_are_errors_and_no_input_panics() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    assert_eq!(s.read(0, 0), Err(status_error::DATA_LENGTH));
    assert_eq!(s.read(227, 2), Err(status_error::ACCESS));
    assert_eq!(s.read(u16::MAX, u16::MAX), Err(status_error::ACCESS));
    assert_eq!(s.read(0, 229), Err(status_error::ACCESS));
    assert_eq!(s.read(227, 1).map(|b| b.len()), Ok(1));
    assert_eq!(s.read(14, 6), Ok(std::vec![0; 6]), "reserved bytes read 0");
    let mut rng = fastrand::Rng::with_seed(0x2545_F491_4F6C_DD1D);
    for i in 0..20_000u64 {
        let addr = rng.u16(..240);
        let data: std::vec::Vec<u8> = (0..rng.usize(..12)).map(|_| rng.u8(..)).collect();
        let now = ms(i / 4);
        let _ = s.write(now, addr, &data);
        let _ = s.reg_write(now, addr, &data);
        if i % 7 == 0 {
            let _ = s.action(now);
        }
        let _ = s.read(addr, rng.u16(..300));
        if i % 1000 == 0 {
            let _ = s.factory_reset(rng.u8(..4));
            s.set_position_ticks(f64::from(rng.i32(..)));
        }
    }
    s.set_position_ticks(f64::NAN);
    s.set_load(Some(Box::new(|_: Duration, _: f64, _: f64| f64::NAN)));
    s.advance(ms(10_000));
    assert!(s.position_ticks().is_finite() && s.velocity_ticks_per_s().is_finite());
}

#[test]
fn a_mode_switch_resets_gains_profile_and_goal_limits() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    for (item, v) in [
        (items::POSITION_P_GAIN, 800),
        (items::POSITION_D_GAIN, 100),
        (items::POSITION_I_GAIN, 0),
        (items::VELOCITY_P_GAIN, 99),
        (items::GOAL_CURRENT, 300),
        (items::GOAL_PWM, 500),
        (items::PROFILE_VELOCITY, 50),
        (items::PROFILE_ACCELERATION, 20),
    ] {
        put(&mut s, ms(0), &item, v).unwrap();
    }
    put(&mut s, ms(0), &items::OPERATING_MODE, 5).unwrap();
    assert_eq!(s.operating_mode(), 5);
    let read = |s: &VirtualServo, item| get(s, &item);
    assert_eq!([read(&s, items::POSITION_P_GAIN), read(&s, items::POSITION_D_GAIN)], [400, 0]);
    assert_eq!([read(&s, items::POSITION_I_GAIN), read(&s, items::VELOCITY_P_GAIN)], [400, 40]);
    assert_eq!([read(&s, items::GOAL_CURRENT), read(&s, items::GOAL_PWM)], [1750, 885]);
    assert_eq!([read(&s, items::PROFILE_VELOCITY), read(&s, items::PROFILE_ACCELERATION)], [0, 0]);
    put(&mut s, ms(0), &items::POSITION_P_GAIN, 600).unwrap();
    put(&mut s, ms(0), &items::OPERATING_MODE, 5).unwrap();
    assert_eq!(read(&s, items::POSITION_P_GAIN), 400, "even rewriting the same mode resets");
    let mut xc = VirtualServo::new(&XC330_M288, 1);
    put(&mut xc, ms(0), &items::POSITION_P_GAIN, 10).unwrap();
    put(&mut xc, ms(0), &items::OPERATING_MODE, 5).unwrap();
    assert_eq!((get(&xc, &items::POSITION_P_GAIN), get(&xc, &items::GOAL_CURRENT)), (1100, 2352));
}

#[test]
fn out_of_range_values_are_refused() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    assert_eq!(put(&mut s, ms(0), &items::GOAL_CURRENT, 1751), Err(status_error::DATA_LIMIT));
    assert_eq!(put(&mut s, ms(0), &items::GOAL_CURRENT, -1751), Err(status_error::DATA_LIMIT));
    put(&mut s, ms(0), &items::CURRENT_LIMIT, 500).unwrap();
    assert_eq!(put(&mut s, ms(0), &items::GOAL_CURRENT, 600), Err(status_error::DATA_LIMIT));
    put(&mut s, ms(0), &items::GOAL_CURRENT, -500).unwrap();
    assert_eq!(put(&mut s, ms(0), &items::CURRENT_LIMIT, 1751), Err(status_error::DATA_RANGE));
    assert_eq!(put(&mut s, ms(0), &items::GOAL_PWM, 886), Err(status_error::DATA_LIMIT));
    assert_eq!(put(&mut s, ms(0), &items::GOAL_POSITION, 1_048_576), Err(status_error::DATA_LIMIT), "mode 3");
    assert_eq!(put(&mut s, ms(0), &items::GOAL_VELOCITY, 1621), Err(status_error::DATA_LIMIT));
    assert_eq!(put(&mut s, ms(0), &items::ID, 253), Err(status_error::DATA_RANGE));
    assert_eq!(put(&mut s, ms(0), &items::BAUD_RATE, 7), Err(status_error::DATA_RANGE));
    assert_eq!(put(&mut s, ms(0), &items::BUS_WATCHDOG, -1), Err(status_error::DATA_RANGE));
    assert_eq!(put(&mut s, ms(0), &items::SECONDARY_ID, 254), Err(status_error::DATA_RANGE));
    for m in [2, 6, 15, 17, 255] {
        assert_eq!(put(&mut s, ms(0), &items::OPERATING_MODE, m), Err(status_error::DATA_RANGE), "{m}");
    }
    assert_eq!(s.operating_mode(), 3);
    assert_eq!(get(&s, &items::GOAL_CURRENT), -500);
}

#[test]
fn mode_5_settles_against_a_wall_at_the_goal_current() {
    let mut s = running(&XL330_M077, mode::CURRENT_BASED_POSITION);
    s.set_load(Some(Box::new(Wall { position_ticks: 2548.0, stiffness_ma_per_tick: 400.0, blocks_increasing: true })));
    put(&mut s, ms(0), &items::GOAL_CURRENT, 100).unwrap();
    put(&mut s, ms(0), &items::GOAL_POSITION, 3048).unwrap();
    s.advance(ms(50));
    assert_eq!(get(&s, &items::MOVING), 1);
    assert!(get(&s, &items::PRESENT_VELOCITY) > 0);
    s.advance(ms(1000));
    assert_eq!(get(&s, &items::PRESENT_CURRENT), 100);
    assert!((get(&s, &items::PRESENT_POSITION) - 2548).abs() <= 1, "{}", get(&s, &items::PRESENT_POSITION));
    assert!((s.position_ticks() - 2548.25).abs() < 0.01, "100 mA / 400 mA/tick into the wall");
    assert_eq!((get(&s, &items::MOVING), get(&s, &items::PRESENT_VELOCITY)), (0, 0));
    assert_eq!(get(&s, &items::MOVING_STATUS) & 1, 0, "not at the goal");
    // Goal Current 0: back-drivable, the wall pushes the output out of contact.
    put(&mut s, ms(1000), &items::GOAL_CURRENT, 0).unwrap();
    s.advance(ms(1100));
    assert_eq!(get(&s, &items::PRESENT_CURRENT), 0);
    assert!(s.position_ticks() <= 2548.0 + 1e-6);
}

#[test]
fn with_the_torque_off_a_load_moves_the_output_freely() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    s.set_load(Some(Box::new(|_: Duration, _: f64, _: f64| 175.0)));
    s.advance(ms(100));
    let b = s.damping_ma_s_per_tick();
    let expected_v = 175.0 / b;
    assert!((expected_v - 2614.6).abs() < 1.0, "{expected_v}");
    assert!((s.position_ticks() - (2048.0 + 0.1 * expected_v)).abs() < 1.0, "{}", s.position_ticks());
    assert_eq!(get(&s, &items::PRESENT_CURRENT), 0);
    assert_eq!(get(&s, &items::PRESENT_VELOCITY), (expected_v / 15.633_067).round() as i32);
    assert_eq!(get(&s, &items::MOVING), 1);
    s.set_load(Some(Box::new(|_: Duration, _: f64, _: f64| -1e6)));
    s.advance(ms(200));
    assert!((s.velocity_ticks_per_s() + XL330_M077.no_load_ticks_per_s() as f64).abs() < 1e-3, "clipped");
}

#[test]
fn position_mode_reaches_the_goal_stops_and_respects_the_limits() {
    let mut s = running(&XL330_M077, mode::POSITION);
    put(&mut s, ms(0), &items::GOAL_POSITION, 3000).unwrap();
    s.advance(ms(20));
    assert_eq!(get(&s, &items::MOVING), 1);
    assert_eq!(get(&s, &items::PRESENT_VELOCITY), 1672, "full speed: 383 rpm / 0.229");
    assert_eq!(get(&s, &items::PRESENT_CURRENT), 1750);
    s.advance(ms(300));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 3000);
    assert_eq!((get(&s, &items::MOVING), get(&s, &items::MOVING_STATUS) & 1), (0, 1));
    assert_eq!(put(&mut s, ms(300), &items::GOAL_POSITION, 4096), Err(status_error::DATA_LIMIT));
    put(&mut s, ms(300), &items::TORQUE_ENABLE, 0).unwrap();
    put(&mut s, ms(300), &items::MAX_POSITION_LIMIT, 3100).unwrap();
    put(&mut s, ms(300), &items::TORQUE_ENABLE, 1).unwrap();
    assert_eq!(put(&mut s, ms(300), &items::GOAL_POSITION, 3101), Err(status_error::DATA_LIMIT));
    put(&mut s, ms(300), &items::GOAL_POSITION, 3100).unwrap();
    s.set_load(Some(Box::new(|_: Duration, _: f64, _: f64| 5000.0)));
    s.advance(ms(600));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 3100, "held at Max Position Limit against the push");
    assert_eq!((get(&s, &items::PRESENT_VELOCITY), get(&s, &items::MOVING)), (0, 0));
}

#[test]
fn profile_velocity_limits_the_speed_to_the_goal() {
    let mut s = running(&XL330_M077, mode::POSITION);
    put(&mut s, ms(0), &items::PROFILE_VELOCITY, 100).unwrap();
    put(&mut s, ms(0), &items::GOAL_POSITION, 4000).unwrap();
    s.advance(ms(500));
    let v = get(&s, &items::PRESENT_VELOCITY);
    assert!((98..=100).contains(&v), "{v}");
    assert_eq!(get(&s, &items::VELOCITY_TRAJECTORY), 100);
    assert!((get(&s, &items::POSITION_TRAJECTORY) - (2048 + 782)).abs() <= 2);
    assert_eq!(get(&s, &items::MOVING_STATUS) & 2, 2, "profile ongoing");
    s.advance(ms(2000));
    assert_eq!((get(&s, &items::PRESENT_POSITION), get(&s, &items::MOVING_STATUS)), (4000, 1));
}

#[test]
fn reg_write_waits_for_action() {
    let mut s = running(&XL330_M077, mode::POSITION);
    s.reg_write(ms(1), items::GOAL_POSITION.address, &2500i32.to_le_bytes()).unwrap();
    assert_eq!(get(&s, &items::REGISTERED_INSTRUCTION), 1);
    s.advance(ms(100));
    assert_eq!((get(&s, &items::GOAL_POSITION), get(&s, &items::PRESENT_POSITION)), (2048, 2048));
    s.action(ms(100)).unwrap();
    assert_eq!((get(&s, &items::GOAL_POSITION), get(&s, &items::REGISTERED_INSTRUCTION)), (2500, 0));
    s.advance(ms(300));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 2500);
    assert_eq!(s.action(ms(300)), Err(status_error::INSTRUCTION));
    assert_eq!(s.reg_write(ms(300), items::ID.address, &[3]), Err(status_error::ACCESS));
    assert_eq!(get(&s, &items::REGISTERED_INSTRUCTION), 0);
}

#[test]
fn factory_reset_keeps_what_its_mode_says() {
    let configure = |s: &mut VirtualServo| {
        put(s, ms(0), &items::ID, 5).unwrap();
        put(s, ms(0), &items::BAUD_RATE, 3).unwrap();
        put(s, ms(0), &items::RETURN_DELAY_TIME, 0).unwrap();
        put(s, ms(0), &items::OPERATING_MODE, 5).unwrap();
    };
    let mut s = VirtualServo::new(&XL330_M077, 1);
    for (m, id, baud) in [(0x02, 5, 1_000_000), (0x01, 5, 57_600), (0xFF, 1, 57_600)] {
        configure(&mut s);
        s.factory_reset(m).unwrap();
        assert_eq!((s.id(), s.baud_bps(), s.return_delay_us(), s.operating_mode()), (id, baud, 500, 3), "{m:#x}");
    }
    assert_eq!(s.factory_reset(0x03), Err(status_error::DATA_RANGE));
    put(&mut s, ms(0), &items::TORQUE_ENABLE, 1).unwrap();
    assert_eq!(s.factory_reset(0xFF), Err(status_error::ACCESS));
}

#[test]
fn reboot_resets_ram_and_keeps_eeprom() {
    let mut s = running(&XL330_M077, mode::EXTENDED_POSITION);
    put(&mut s, ms(0), &items::TORQUE_ENABLE, 0).unwrap();
    put(&mut s, ms(0), &items::RETURN_DELAY_TIME, 0).unwrap();
    put(&mut s, ms(0), &items::CURRENT_LIMIT, 1000).unwrap();
    put(&mut s, ms(0), &items::TORQUE_ENABLE, 1).unwrap();
    put(&mut s, ms(0), &items::LED, 1).unwrap();
    put(&mut s, ms(0), &items::GOAL_CURRENT, 100).unwrap();
    s.set_position_ticks(5000.0);
    s.reboot();
    assert_eq!((s.return_delay_us(), s.operating_mode(), get(&s, &items::CURRENT_LIMIT)), (0, 4, 1000));
    assert_eq!((s.torque_enabled(), get(&s, &items::LED), get(&s, &items::GOAL_CURRENT)), (false, 0, 1000));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 5000 - 4096, "one turn after a reboot");
    assert_eq!(get(&s, &items::GOAL_POSITION), 904);
}

#[test]
fn the_bus_watchdog_stops_the_servo_and_locks_the_goals() {
    let mut s = running(&XL330_M077, mode::CURRENT_BASED_POSITION);
    put(&mut s, ms(0), &items::GOAL_CURRENT, 200).unwrap();
    put(&mut s, ms(0), &items::BUS_WATCHDOG, 5).unwrap(); // 100 ms
    put(&mut s, ms(0), &items::GOAL_POSITION, 2048 + 4000).unwrap();
    s.on_instruction(ms(60));
    s.advance(ms(159));
    assert_eq!(get(&s, &items::BUS_WATCHDOG), 5, "fed at 60 ms");
    s.advance(ms(161));
    assert_eq!(s.read(98, 1), Ok(std::vec![0xFF]), "-1 after 100 ms of silence");
    let held = get(&s, &items::GOAL_POSITION);
    assert!(held > 2048 && held < 6048, "{held}");
    assert_eq!(put(&mut s, ms(170), &items::GOAL_POSITION, 2048), Err(status_error::DATA_RANGE));
    assert_eq!(put(&mut s, ms(170), &items::GOAL_CURRENT, 10), Err(status_error::DATA_RANGE));
    s.advance(ms(1000));
    assert_eq!(get(&s, &items::MOVING), 0);
    assert!((get(&s, &items::PRESENT_POSITION) - held).abs() <= 2, "held where it stopped");
    put(&mut s, ms(1000), &items::BUS_WATCHDOG, 0).unwrap();
    put(&mut s, ms(1000), &items::GOAL_POSITION, 2048).unwrap();
    s.advance(ms(5000));
    assert_eq!((get(&s, &items::PRESENT_POSITION), get(&s, &items::BUS_WATCHDOG)), (2048, 0));

    let mut v = running(&XL330_M077, mode::VELOCITY);
    put(&mut v, ms(0), &items::GOAL_VELOCITY, 100).unwrap();
    put(&mut v, ms(0), &items::BUS_WATCHDOG, 1).unwrap();
    v.advance(ms(19));
    assert!(get(&v, &items::PRESENT_VELOCITY) > 90);
    v.advance(ms(100));
    assert_eq!((get(&v, &items::GOAL_VELOCITY), get(&v, &items::PRESENT_VELOCITY)), (0, 0));
}

#[test]
fn a_hardware_error_turns_the_torque_off_until_reboot() {
    let mut s = running(&XL330_M077, mode::POSITION);
    assert_eq!(s.status_byte(0), 0);
    s.set_hardware_error(hardware_error::OVERLOAD);
    assert_eq!((s.torque_enabled(), s.hardware_error()), (false, 0x20));
    assert_eq!(get(&s, &items::HARDWARE_ERROR_STATUS), 0x20);
    assert_eq!(s.status_byte(0), status_error::ALERT);
    assert_eq!(s.status_byte(status_error::DATA_LIMIT), 0x86);
    assert_eq!(put(&mut s, ms(1), &items::TORQUE_ENABLE, 1), Err(status_error::RESULT_FAIL));
    s.reboot();
    assert_eq!((s.hardware_error(), s.status_byte(0)), (0, 0));
    put(&mut s, ms(2), &items::TORQUE_ENABLE, 1).unwrap();
}

#[test]
fn present_values_are_little_endian_signed() {
    let mut s = running(&XL330_M077, mode::VELOCITY);
    put(&mut s, ms(0), &items::GOAL_VELOCITY, -100).unwrap();
    s.advance(ms(200));
    let block = s.read(126, 10).unwrap();
    let current = i16::from_le_bytes([block[0], block[1]]);
    let velocity = i32::from_le_bytes([block[2], block[3], block[4], block[5]]);
    let position = i32::from_le_bytes([block[6], block[7], block[8], block[9]]);
    assert!((-100..=-95).contains(&velocity), "{velocity}");
    assert!(current < 0 && block[3] == 0xFF, "{current}");
    assert!((f64::from(position) - s.position_ticks()).abs() <= 0.5);
    let mut m = running(&XL330_M077, mode::EXTENDED_POSITION);
    m.set_position_ticks(-5000.0);
    assert_eq!(m.read(132, 4), Ok((-5000i32).to_le_bytes().to_vec()));
    put(&mut m, ms(0), &items::TORQUE_ENABLE, 0).unwrap();
    put(&mut m, ms(0), &items::HOMING_OFFSET, 1000).unwrap();
    assert_eq!(get(&m, &items::PRESENT_POSITION), -4000, "plus Homing Offset");
}

#[test]
fn indirect_data_reads_and_writes_through_indirect_addresses() {
    let mut s = running(&XL330_M077, mode::POSITION);
    let pointers: std::vec::Vec<u8> = (116u16..120).chain(132..136).flat_map(u16::to_le_bytes).collect();
    s.write(ms(0), 168, &pointers).unwrap();
    s.write(ms(0), 208, &3000i32.to_le_bytes()).unwrap();
    assert_eq!(get(&s, &items::GOAL_POSITION), 3000);
    assert_eq!(s.write(ms(0), 208, &[1, 2]), Err(status_error::DATA_LENGTH));
    s.advance(ms(300));
    assert_eq!(s.read(212, 4), Ok(3000i32.to_le_bytes().to_vec()));
    assert_eq!(s.write(ms(300), 212, &[0, 0, 0, 0]), Err(status_error::ACCESS), "Present Position is read-only");
}

#[test]
fn current_and_pwm_modes_drive_open_loop() {
    let mut s = running(&XL330_M077, mode::CURRENT);
    put(&mut s, ms(0), &items::GOAL_CURRENT, -175).unwrap();
    s.advance(ms(100));
    assert_eq!(get(&s, &items::PRESENT_CURRENT), -175);
    assert!((s.velocity_ticks_per_s() + 175.0 / s.damping_ma_s_per_tick()).abs() < 1e-6);
    let mut p = running(&XL330_M077, mode::PWM);
    put(&mut p, ms(0), &items::GOAL_PWM, 885).unwrap();
    p.advance(ms(10));
    assert_eq!((get(&p, &items::PRESENT_PWM), get(&p, &items::PRESENT_CURRENT)), (885, 1750));
}

#[test]
fn time_is_deterministic_and_long_advances_are_cheap() {
    let script = |s: &mut VirtualServo| {
        put(s, ms(0), &items::OPERATING_MODE, 5).unwrap();
        put(s, ms(0), &items::TORQUE_ENABLE, 1).unwrap();
        put(s, ms(3), &items::GOAL_POSITION, 2600).unwrap();
        s.set_load(Some(Box::new(|t: Duration, q: f64, _: f64| (t.as_secs_f64() * 7.0).sin() * 300.0 - (q - 2300.0))));
        s.advance(ms(777));
        s.read(0, 228).unwrap()
    };
    let (mut a, mut b) = (VirtualServo::new(&XC330_M288, 3), VirtualServo::new(&XC330_M288, 3));
    assert_eq!(script(&mut a), script(&mut b));
    assert_eq!(a.position_ticks().to_bits(), b.position_ticks().to_bits());
    let mut s = running(&XL330_M077, mode::POSITION);
    s.advance(Duration::from_secs(40));
    assert_eq!(get(&s, &items::REALTIME_TICK), 40_000 - 32_768);
    s.advance(Duration::from_secs(10 * 365 * 86_400));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 2048);
    s.advance(Duration::MAX);
    assert!(s.sim_time() > Duration::from_secs(1 << 60));
}

struct Viscous {
    push_ma: f64,
    damping: f64,
}

impl Load for Viscous {
    fn external_ma(&mut self, _t: Duration, _q: f64, v: f64) -> f64 {
        self.push_ma - self.damping * v
    }
    fn damping_ma_s_per_tick(&self, _q: f64) -> f64 {
        self.damping
    }
}

#[test]
fn loads_that_report_their_stiffness_and_damping_stay_stable() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    let b = s.damping_ma_s_per_tick();
    s.set_load(Some(Box::new(Viscous { push_ma: 175.0, damping: 15.0 * b })));
    s.advance(ms(50));
    assert!((s.velocity_ticks_per_s() - 175.0 / (16.0 * b)).abs() < 1e-6, "{}", s.velocity_ticks_per_s());
    let wall = Wall { position_ticks: 1500.0, stiffness_ma_per_tick: 1e4, blocks_increasing: false };
    let mut w = running(&XC330_M288, mode::CURRENT_BASED_POSITION);
    w.set_load(Some(Box::new(wall)));
    put(&mut w, ms(0), &items::GOAL_CURRENT, -300).unwrap();
    put(&mut w, ms(0), &items::GOAL_POSITION, 0).unwrap();
    w.advance(ms(2000));
    assert_eq!((get(&w, &items::PRESENT_CURRENT), get(&w, &items::MOVING)), (-300, 0));
    assert!((w.position_ticks() - (1500.0 - 0.03)).abs() < 1e-6, "{}", w.position_ticks());
}

#[test]
fn torque_on_outside_the_position_limits_does_not_teleport() {
    let mut s = VirtualServo::new(&XL330_M077, 1);
    put(&mut s, ms(0), &items::MIN_POSITION_LIMIT, 3000).unwrap();
    put(&mut s, ms(0), &items::TORQUE_ENABLE, 1).unwrap();
    s.advance(ms(100));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 2048);
    put(&mut s, ms(100), &items::GOAL_POSITION, 3500).unwrap();
    s.advance(ms(101));
    assert!(s.position_ticks() < 2100.0, "{}", s.position_ticks());
    s.advance(ms(400));
    assert_eq!(get(&s, &items::PRESENT_POSITION), 3500);
}
