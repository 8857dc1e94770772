use super::*;

#[test]
fn named_items_have_the_e_manual_addresses_and_sizes() {
    let expected: &[(Item, u16, u8)] = &[
        (items::MODEL_NUMBER, 0, 2),
        (items::FIRMWARE_VERSION, 6, 1),
        (items::ID, 7, 1),
        (items::BAUD_RATE, 8, 1),
        (items::RETURN_DELAY_TIME, 9, 1),
        (items::DRIVE_MODE, 10, 1),
        (items::OPERATING_MODE, 11, 1),
        (items::HOMING_OFFSET, 20, 4),
        (items::TEMPERATURE_LIMIT, 31, 1),
        (items::MAX_VOLTAGE_LIMIT, 32, 2),
        (items::MIN_VOLTAGE_LIMIT, 34, 2),
        (items::PWM_LIMIT, 36, 2),
        (items::CURRENT_LIMIT, 38, 2),
        (items::VELOCITY_LIMIT, 44, 4),
        (items::MAX_POSITION_LIMIT, 48, 4),
        (items::MIN_POSITION_LIMIT, 52, 4),
        (items::SHUTDOWN, 63, 1),
        (items::TORQUE_ENABLE, 64, 1),
        (items::LED, 65, 1),
        (items::STATUS_RETURN_LEVEL, 68, 1),
        (items::REGISTERED_INSTRUCTION, 69, 1),
        (items::HARDWARE_ERROR_STATUS, 70, 1),
        (items::VELOCITY_I_GAIN, 76, 2),
        (items::VELOCITY_P_GAIN, 78, 2),
        (items::POSITION_D_GAIN, 80, 2),
        (items::POSITION_I_GAIN, 82, 2),
        (items::POSITION_P_GAIN, 84, 2),
        (items::BUS_WATCHDOG, 98, 1),
        (items::GOAL_PWM, 100, 2),
        (items::GOAL_CURRENT, 102, 2),
        (items::GOAL_VELOCITY, 104, 4),
        (items::PROFILE_ACCELERATION, 108, 4),
        (items::PROFILE_VELOCITY, 112, 4),
        (items::GOAL_POSITION, 116, 4),
        (items::REALTIME_TICK, 120, 2),
        (items::MOVING, 122, 1),
        (items::MOVING_STATUS, 123, 1),
        (items::PRESENT_PWM, 124, 2),
        (items::PRESENT_CURRENT, 126, 2),
        (items::PRESENT_VELOCITY, 128, 4),
        (items::PRESENT_POSITION, 132, 4),
        (items::VELOCITY_TRAJECTORY, 136, 4),
        (items::POSITION_TRAJECTORY, 140, 4),
        (items::PRESENT_INPUT_VOLTAGE, 144, 2),
        (items::PRESENT_TEMPERATURE, 146, 1),
    ];
    for (item, address, size) in expected {
        assert_eq!((item.address, item.size), (*address, *size), "{}", item.name);
        assert_eq!(item.area == Area::Eeprom, *address < 64, "{}", item.name);
    }
    // The LEAP block: Present Current + Velocity + Position are contiguous, 10 bytes from 126.
    assert_eq!(items::PRESENT_CURRENT.end(), items::PRESENT_VELOCITY.address);
    assert_eq!(items::PRESENT_VELOCITY.end(), items::PRESENT_POSITION.address);
    assert_eq!(items::PRESENT_POSITION.end() - items::PRESENT_CURRENT.address, 10);
}

#[test]
fn tables_are_sorted_disjoint_and_inside_the_memory() {
    for model in MODELS {
        let mut end = 0u16;
        for item in model.items {
            assert!(item.address >= end, "{} overlaps its predecessor", item.name);
            assert!((1..=4).contains(&item.size));
            end = item.end();
            if let Some(init) = item.initial {
                assert!(item.access == Access::R || (item.min..=item.max).contains(&init), "{}", item.name);
            }
        }
        assert_eq!(usize::from(end), CONTROL_TABLE_SIZE);
        assert_eq!(model.items.len(), 94);
        assert_eq!(model.item("Indirect Address 20").map(|i| (i.address, i.initial)), Some((206, Some(227))));
        assert_eq!(model.item("Indirect Data 1").map(|i| i.address), Some(INDIRECT_DATA_START));
    }
}

#[test]
fn the_two_models_differ_only_where_the_e_manual_says() {
    let xl = &XL330_M077;
    let xc = &XC330_M288;
    let init = |m: &Model, name: &str| m.item(name).and_then(|i| i.initial);
    assert_eq!(init(xl, "Model Number"), Some(1190));
    assert_eq!(init(xc, "Model Number"), Some(1240));
    assert_eq!((xl.model_number, xc.model_number), (1190, 1240));
    assert_eq!((init(xl, "Current Limit"), init(xc, "Current Limit")), (Some(1750), Some(2352)));
    assert_eq!(xc.item("Goal Current").map(|i| (i.min, i.max)), Some((-2352, 2352)));
    assert_eq!((init(xl, "Position P Gain"), init(xc, "Position P Gain")), (Some(400), Some(1100)));
    assert_eq!((init(xl, "Position D Gain"), init(xc, "Position D Gain")), (Some(0), Some(500)));
    let mut differing = 0;
    for (a, b) in xl.items.iter().zip(xc.items) {
        assert_eq!((a.name, a.address, a.size, a.access, a.signed), (b.name, b.address, b.size, b.access, b.signed));
        differing += usize::from(a != b);
    }
    assert_eq!(differing, 10);
    assert_eq!(xl.current_limit_ma, 1750);
    assert!((xc.stall_torque_nm - 0.93).abs() < 1e-6 && (xl.no_load_rpm - 383.0).abs() < 1e-6);
}

#[test]
fn models_are_found_by_loose_name_and_by_number() {
    assert_eq!(model_by_name("xl330-m077").map(|m| m.model_number), Some(1190));
    assert_eq!(model_by_name("XL330-M077-T").map(|m| m.model_number), Some(1190));
    assert_eq!(model_by_name("xc330_m288").map(|m| m.model_number), Some(1240));
    assert_eq!(model_by_name("LEAP").map(|m| m.name), Some("xc330-m288"));
    assert!(model_by_name("xl330-m288").is_none());
    assert!(model_by_name("").is_none());
    assert!(model_by_name("xl330-m077-tt").is_none());
    assert_eq!(model_by_number(1240).map(|m| m.name), Some("xc330-m288"));
    assert!(model_by_number(1200).is_none());
}

#[test]
fn items_are_found_by_loose_name_and_by_address() {
    let m = &XL330_M077;
    assert_eq!(m.item("goal_position"), Some(&items::GOAL_POSITION));
    assert_eq!(m.item("GOAL POSITION"), Some(&items::GOAL_POSITION));
    assert_eq!(m.item("Present-Current").map(|i| i.address), Some(126));
    assert!(m.item("Goal Positio").is_none());
    assert!(m.item("Indirect Data 21").is_none());
    assert_eq!(m.item_at(119).map(|i| i.name), Some("Goal Position"));
    assert!(m.item_at(14).is_none(), "14..=19 are reserved");
    assert!(m.item_at(228).is_none());
}

#[test]
fn decode_sign_extends_and_encode_is_little_endian() {
    assert_eq!(items::GOAL_POSITION.encode(512)[..4], [0x00, 0x02, 0x00, 0x00]);
    assert_eq!(items::PRESENT_VELOCITY.decode(&[0xFF, 0xFF, 0xFF, 0xFF]), Some(-1));
    assert_eq!(items::PRESENT_CURRENT.decode(&[0x9C, 0xFF]), Some(-100));
    assert_eq!(items::BUS_WATCHDOG.decode(&[0xFF]), Some(-1));
    assert_eq!(items::CURRENT_LIMIT.decode(&[0xD6, 0x06]), Some(1750));
    assert_eq!(items::REALTIME_TICK.decode(&[0xFF, 0xFF]), Some(65_535));
    assert_eq!(items::CURRENT_LIMIT.decode(&[0xD6]), None);
    assert_eq!(items::CURRENT_LIMIT.decode(&[0xD6, 0x06, 0x00]), None);
    for v in [-1_048_575, -1, 0, 1, 2048, 1_048_575] {
        assert_eq!(items::GOAL_POSITION.decode(&items::GOAL_POSITION.encode(v)), Some(v));
    }
}

#[test]
fn baud_codes_round_trip() {
    let table = [9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000];
    for (code, bps) in table.iter().enumerate() {
        assert_eq!(baud_rate_bps(code as u8), Some(*bps));
        assert_eq!(baud_rate_code(*bps), Some(code as u8));
    }
    assert_eq!(baud_rate_bps(7), None, "no 4.5 M on the 330s");
    assert_eq!(baud_rate_code(4_500_000), None);
    assert_eq!(baud_rate_code(0), None);
}

#[test]
fn modes() {
    let valid: [u8; 6] = [0, 1, 3, 4, 5, 16];
    for m in 0..=255u8 {
        assert_eq!(mode::is_valid(m), valid.contains(&m), "{m}");
    }
    assert!(mode::is_position(mode::CURRENT_BASED_POSITION) && !mode::is_position(mode::VELOCITY));
}

#[test]
fn unit_conversions() {
    let close = |a: f32, b: f32| (a - b).abs() < 1e-4;
    assert!(close(pulse_to_rad(2048), 0.0));
    assert!(close(pulse_to_rad(3072), core::f32::consts::FRAC_PI_2));
    assert!(close(pulse_to_rad(0), -core::f32::consts::PI));
    assert_eq!(rad_to_pulse(0.0), 2048);
    assert_eq!(rad_to_pulse(-core::f32::consts::PI), 0);
    for t in [-5000, 0, 1, 2047, 2048, 4095, 100_000] {
        assert_eq!(rad_to_pulse(pulse_to_rad(t)), t);
    }
    assert_eq!(rad_to_pulse(f32::NAN), 2048);
    assert!(close(RAD_S_PER_VELOCITY_UNIT, 0.023_981));
    assert!(close(velocity_to_rad_s(-100), -2.398_08));
    assert_eq!(rad_s_to_velocity(velocity_to_rad_s(1620)), 1620);
    assert!(close(TICKS_S_PER_VELOCITY_UNIT, 15.633_067));
    assert_eq!(ticks_per_s_to_velocity(velocity_to_ticks_per_s(-77)), -77);
    assert!((XL330_M077.no_load_ticks_per_s() - 26_146.13).abs() < 0.1);
    assert!(close(DEG_PER_PULSE, 0.087_890_625));
}
