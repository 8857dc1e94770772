//! The control table of the X-series "330" servos: the XL330-M077-T (DEX-Mouse's actuators) and the XC330-M288-T
//! (the full LEAP Hand), plus unit conversions and the baud-rate and operating-mode codes.
//!
//! Both models share one layout (ROBOTIS e-manual `xl330-m077.md` / `xc330-m288.md`, firmware 52+, where Indirect
//! Data 1 is at 208). They differ in the model number, the Current Limit (1750 vs 2352 mA), the Velocity Limit, the
//! factory gains and the Shutdown mask; [`items`] holds the XL330-M077 values and [`Model::item`] each model's own.
//!
//! Every [`Item`] carries its factory value and the static range a write must respect. Ranges that depend on other
//! registers (Goal Current within ±Current Limit, Goal Position within the position limits in mode 3, …) are the
//! servo's business, see `virtual_servo`.
//!
//! `no_std`, no allocation.

use core::f32::consts::PI;

/// Bytes of control-table memory, addresses `0..CONTROL_TABLE_SIZE` (0..=227).
pub const CONTROL_TABLE_SIZE: usize = 228;
/// First RAM address; `0..RAM_START` is EEPROM, writable only with Torque Enable = 0.
pub const RAM_START: u16 = 64;
/// Address of Indirect Address 1 (2 bytes each, 20 of them).
pub const INDIRECT_ADDRESS_START: u16 = 168;
/// Address of Indirect Data 1 (1 byte each, 20 of them); firmware 52+ (earlier firmware put it at 224).
pub const INDIRECT_DATA_START: u16 = 208;
/// Number of indirect address/data pairs.
pub const INDIRECT_COUNT: u16 = 20;

/// Where an item lives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Area {
    /// Non-volatile, addresses 0..=63; writable only while Torque Enable = 0.
    Eeprom,
    /// Volatile, addresses 64..=227; back to the factory values on reboot.
    Ram,
}

/// Who may write an item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// Read-only: a write is refused with an Access error.
    R,
    /// Readable and writable.
    RW,
}

/// One control-table item.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Item {
    /// The e-manual's name, e.g. "Goal Position".
    pub name: &'static str,
    /// First byte's address.
    pub address: u16,
    /// Size in bytes (1, 2 or 4), little-endian on the wire.
    pub size: u8,
    /// EEPROM or RAM.
    pub area: Area,
    /// Read-only or read-write.
    pub access: Access,
    /// Unit of one LSB, e.g. "mA", "0.229 rpm", "pulse", "2 us", "20 ms"; empty when unitless.
    pub unit: &'static str,
    /// Whether the raw value is two's-complement signed.
    pub signed: bool,
    /// Factory value; `None` when the servo computes it (present values, or Goal PWM/Current = their limits).
    pub initial: Option<i32>,
    /// Smallest value a write may store (static range; violations are Data Range errors).
    pub min: i32,
    /// Largest value a write may store.
    pub max: i32,
}

impl Item {
    /// One past the last byte's address.
    pub const fn end(&self) -> u16 {
        self.address + self.size as u16
    }

    /// Whether `address` is one of this item's bytes.
    pub const fn contains(&self, address: u16) -> bool {
        address >= self.address && address < self.end()
    }

    /// Decodes this item's little-endian bytes (sign-extended when signed); `None` unless `bytes.len() == size`.
    pub fn decode(&self, bytes: &[u8]) -> Option<i32> {
        if bytes.len() != usize::from(self.size) || self.size > 4 {
            return None;
        }
        let raw = bytes.iter().rev().fold(0u32, |acc, b| (acc << 8) | u32::from(*b));
        Some(match (self.signed, self.size) {
            (true, 1) => i32::from(raw as u8 as i8),
            (true, 2) => i32::from(raw as u16 as i16),
            _ => raw as i32,
        })
    }

    /// Little-endian bytes of `value`; the first `size` of them are the item's.
    pub const fn encode(&self, value: i32) -> [u8; 4] {
        value.to_le_bytes()
    }
}

const fn area_of(address: u16) -> Area {
    if address < RAM_START { Area::Eeprom } else { Area::Ram }
}

/// A read-only item; its range is the whole type.
const fn ro(name: &'static str, address: u16, size: u8, unit: &'static str, signed: bool) -> Item {
    let area = area_of(address);
    Item { name, address, size, area, access: Access::R, unit, signed, initial: None, min: i32::MIN, max: i32::MAX }
}

/// A read-write item with its factory value and static range; signed when the range reaches below zero.
const fn rw(name: &'static str, address: u16, size: u8, unit: &'static str, init: i32, min: i32, max: i32) -> Item {
    let area = area_of(address);
    Item { name, address, size, area, access: Access::RW, unit, signed: min < 0, initial: Some(init), min, max }
}

const fn with_initial(item: Item, initial: i32) -> Item {
    Item { initial: Some(initial), ..item }
}

/// The items of the XL330-M077-T, by name (address and size are the same on the XC330-M288-T; the factory values
/// and ranges here are the XL330's: use [`Model::item`] for another model's).
pub mod items {
    use super::{Item, ro, rw};

    /// Model Number (0, 2 B, R): 1190 for the XL330-M077, 1240 for the XC330-M288.
    pub const MODEL_NUMBER: Item = super::with_initial(ro("Model Number", 0, 2, "", false), 1190);
    /// Model Information (2, 4 B, R).
    pub const MODEL_INFORMATION: Item = super::with_initial(ro("Model Information", 2, 4, "", false), 0);
    /// Firmware Version (6, 1 B, R).
    pub const FIRMWARE_VERSION: Item = super::with_initial(ro("Firmware Version", 6, 1, "", false), 52);
    /// ID (7, 1 B): 0..=252, factory 1.
    pub const ID: Item = rw("ID", 7, 1, "", 1, 0, 252);
    /// Baud Rate (8, 1 B): code 0..=6, factory 1 (57,600 bps); see [`super::baud_rate_bps`].
    pub const BAUD_RATE: Item = rw("Baud Rate", 8, 1, "", 1, 0, 6);
    /// Return Delay Time (9, 1 B): 0..=254 × 2 µs, factory 250 (500 µs).
    pub const RETURN_DELAY_TIME: Item = rw("Return Delay Time", 9, 1, "2 us", 250, 0, 254);
    /// Drive Mode (10, 1 B): bit 0 reverse, bit 2 time-based profile.
    pub const DRIVE_MODE: Item = rw("Drive Mode", 10, 1, "", 0, 0, 5);
    /// Operating Mode (11, 1 B): one of [`super::mode`], factory 3 (position).
    pub const OPERATING_MODE: Item = rw("Operating Mode", 11, 1, "", 3, 0, 16);
    /// Secondary (Shadow) ID (12, 1 B): 255 = off.
    pub const SECONDARY_ID: Item = rw("Secondary ID", 12, 1, "", 255, 0, 255);
    /// Protocol Type (13, 1 B): 1 = Protocol 1.0, 2 = Protocol 2.0 (factory).
    pub const PROTOCOL_TYPE: Item = rw("Protocol Type", 13, 1, "", 2, 1, 2);
    /// Homing Offset (20, 4 B): added to the encoder position to give Present Position.
    pub const HOMING_OFFSET: Item = rw("Homing Offset", 20, 4, "pulse", 0, -1_044_479, 1_044_479);
    /// Moving Threshold (24, 4 B): Moving = 1 above this speed.
    pub const MOVING_THRESHOLD: Item = rw("Moving Threshold", 24, 4, "0.229 rpm", 10, 0, 1023);
    /// Temperature Limit (31, 1 B).
    pub const TEMPERATURE_LIMIT: Item = rw("Temperature Limit", 31, 1, "degC", 70, 0, 100);
    /// Max Voltage Limit (32, 2 B).
    pub const MAX_VOLTAGE_LIMIT: Item = rw("Max Voltage Limit", 32, 2, "0.1 V", 70, 31, 70);
    /// Min Voltage Limit (34, 2 B).
    pub const MIN_VOLTAGE_LIMIT: Item = rw("Min Voltage Limit", 34, 2, "0.1 V", 35, 31, 70);
    /// PWM Limit (36, 2 B): bound of Goal PWM.
    pub const PWM_LIMIT: Item = rw("PWM Limit", 36, 2, "0.113 %", 885, 0, 885);
    /// Current Limit (38, 2 B): bound of Goal Current and of every mode's current.
    pub const CURRENT_LIMIT: Item = rw("Current Limit", 38, 2, "mA", 1750, 0, 1750);
    /// Velocity Limit (44, 4 B): bound of Goal Velocity.
    pub const VELOCITY_LIMIT: Item = rw("Velocity Limit", 44, 4, "0.229 rpm", 1620, 0, 2047);
    /// Max Position Limit (48, 4 B): bound of Goal Position in position mode (3).
    pub const MAX_POSITION_LIMIT: Item = rw("Max Position Limit", 48, 4, "pulse", 4095, 0, 4095);
    /// Min Position Limit (52, 4 B).
    pub const MIN_POSITION_LIMIT: Item = rw("Min Position Limit", 52, 4, "pulse", 0, 0, 4095);
    /// Startup Configuration (60, 1 B).
    pub const STARTUP_CONFIGURATION: Item = rw("Startup Configuration", 60, 1, "", 0, 0, 3);
    /// PWM Slope (62, 1 B).
    pub const PWM_SLOPE: Item = rw("PWM Slope", 62, 1, "1.977 mV/ms", 140, 1, 255);
    /// Shutdown (63, 1 B): which [`super::hardware_error`] bits turn the torque off.
    pub const SHUTDOWN: Item = rw("Shutdown", 63, 1, "", 53, 0, 255);
    /// Torque Enable (64, 1 B): 1 locks the EEPROM.
    pub const TORQUE_ENABLE: Item = rw("Torque Enable", 64, 1, "", 0, 0, 1);
    /// LED (65, 1 B).
    pub const LED: Item = rw("LED", 65, 1, "", 0, 0, 1);
    /// Status Return Level (68, 1 B): 0 ping only, 1 ping and read, 2 all (factory).
    pub const STATUS_RETURN_LEVEL: Item = rw("Status Return Level", 68, 1, "", 2, 0, 2);
    /// Registered Instruction (69, 1 B, R): 1 while a Reg Write waits for Action.
    pub const REGISTERED_INSTRUCTION: Item = super::with_initial(ro("Registered Instruction", 69, 1, "", false), 0);
    /// Hardware Error Status (70, 1 B, R): [`super::hardware_error`] bits.
    pub const HARDWARE_ERROR_STATUS: Item = super::with_initial(ro("Hardware Error Status", 70, 1, "", false), 0);
    /// Velocity I Gain (76, 2 B): K = value / 65,536.
    pub const VELOCITY_I_GAIN: Item = rw("Velocity I Gain", 76, 2, "", 400, 0, 16_383);
    /// Velocity P Gain (78, 2 B): K = value / 128.
    pub const VELOCITY_P_GAIN: Item = rw("Velocity P Gain", 78, 2, "", 40, 0, 16_383);
    /// Position D Gain (80, 2 B): K = value / 16.
    pub const POSITION_D_GAIN: Item = rw("Position D Gain", 80, 2, "", 0, 0, 16_383);
    /// Position I Gain (82, 2 B): K = value / 65,536.
    pub const POSITION_I_GAIN: Item = rw("Position I Gain", 82, 2, "", 400, 0, 16_383);
    /// Position P Gain (84, 2 B): K = value / 128.
    pub const POSITION_P_GAIN: Item = rw("Position P Gain", 84, 2, "", 400, 0, 16_383);
    /// Feedforward 2nd Gain (88, 2 B).
    pub const FEEDFORWARD_2ND_GAIN: Item = rw("Feedforward 2nd Gain", 88, 2, "", 0, 0, 16_383);
    /// Feedforward 1st Gain (90, 2 B).
    pub const FEEDFORWARD_1ST_GAIN: Item = rw("Feedforward 1st Gain", 90, 2, "", 0, 0, 16_383);
    /// Bus Watchdog (98, 1 B, signed): 0 off, 1..=127 × 20 ms, reads -1 after it expired.
    pub const BUS_WATCHDOG: Item = Item { signed: true, ..rw("Bus Watchdog", 98, 1, "20 ms", 0, 0, 127) };
    /// Goal PWM (100, 2 B): within ±PWM Limit; reset to PWM Limit by a mode change.
    pub const GOAL_PWM: Item = Item { initial: None, ..rw("Goal PWM", 100, 2, "0.113 %", 0, -885, 885) };
    /// Goal Current (102, 2 B): within ±Current Limit; in mode 5 the clip of the position loop's current.
    pub const GOAL_CURRENT: Item = Item { initial: None, ..rw("Goal Current", 102, 2, "mA", 0, -1750, 1750) };
    /// Goal Velocity (104, 4 B): within ±Velocity Limit.
    pub const GOAL_VELOCITY: Item = rw("Goal Velocity", 104, 4, "0.229 rpm", 0, -2047, 2047);
    /// Profile Acceleration (108, 4 B): 0 = infinite.
    pub const PROFILE_ACCELERATION: Item = rw("Profile Acceleration", 108, 4, "214.577 rev/min^2", 0, 0, 32_767);
    /// Profile Velocity (112, 4 B): 0 = infinite.
    pub const PROFILE_VELOCITY: Item = rw("Profile Velocity", 112, 4, "0.229 rpm", 0, 0, 32_767);
    /// Goal Position (116, 4 B): within the position limits in mode 3, ±1,048,575 (±256 rev) in modes 4 and 5.
    pub const GOAL_POSITION: Item =
        Item { initial: None, ..rw("Goal Position", 116, 4, "pulse", 0, -1_048_575, 1_048_575) };
    /// Realtime Tick (120, 2 B, R): milliseconds, wraps at 32,767.
    pub const REALTIME_TICK: Item = ro("Realtime Tick", 120, 2, "ms", false);
    /// Moving (122, 1 B, R): 1 while the speed exceeds the Moving Threshold.
    pub const MOVING: Item = ro("Moving", 122, 1, "", false);
    /// Moving Status (123, 1 B, R): bit 0 in position, bit 1 profile ongoing.
    pub const MOVING_STATUS: Item = ro("Moving Status", 123, 1, "", false);
    /// Present PWM (124, 2 B, R, signed).
    pub const PRESENT_PWM: Item = ro("Present PWM", 124, 2, "0.113 %", true);
    /// Present Current (126, 2 B, R, signed).
    pub const PRESENT_CURRENT: Item = ro("Present Current", 126, 2, "mA", true);
    /// Present Velocity (128, 4 B, R, signed).
    pub const PRESENT_VELOCITY: Item = ro("Present Velocity", 128, 4, "0.229 rpm", true);
    /// Present Position (132, 4 B, R, signed).
    pub const PRESENT_POSITION: Item = ro("Present Position", 132, 4, "pulse", true);
    /// Velocity Trajectory (136, 4 B, R, signed): the profile's velocity.
    pub const VELOCITY_TRAJECTORY: Item = ro("Velocity Trajectory", 136, 4, "0.229 rpm", true);
    /// Position Trajectory (140, 4 B, R, signed): the profile's position.
    pub const POSITION_TRAJECTORY: Item = ro("Position Trajectory", 140, 4, "pulse", true);
    /// Present Input Voltage (144, 2 B, R).
    pub const PRESENT_INPUT_VOLTAGE: Item = ro("Present Input Voltage", 144, 2, "0.1 V", false);
    /// Present Temperature (146, 1 B, R).
    pub const PRESENT_TEMPERATURE: Item = ro("Present Temperature", 146, 1, "degC", false);
    /// Backup Ready (147, 1 B, R).
    pub const BACKUP_READY: Item = super::with_initial(ro("Backup Ready", 147, 1, "", false), 0);
}

/// Builds a table: the named items, then Indirect Address n (168 + 2(n-1), factory 208 + n-1, range 64..=227) and
/// Indirect Data n (208 + n-1).
macro_rules! table {
    ($($item:expr),* ; $($n:literal),*) => {
        [
            $($item,)*
            $(rw(concat!("Indirect Address ", $n), 166 + 2 * $n, 2, "", 207 + $n, 64, 227),)*
            $(rw(concat!("Indirect Data ", $n), 207 + $n, 1, "", 0, 0, 255),)*
        ]
    };
}

const N_ITEMS: usize = 54 + 2 * INDIRECT_COUNT as usize;

const XL330_ITEMS: [Item; N_ITEMS] = {
    use items::*;
    table!(MODEL_NUMBER, MODEL_INFORMATION, FIRMWARE_VERSION, ID, BAUD_RATE, RETURN_DELAY_TIME, DRIVE_MODE,
        OPERATING_MODE, SECONDARY_ID, PROTOCOL_TYPE, HOMING_OFFSET, MOVING_THRESHOLD, TEMPERATURE_LIMIT,
        MAX_VOLTAGE_LIMIT, MIN_VOLTAGE_LIMIT, PWM_LIMIT, CURRENT_LIMIT, VELOCITY_LIMIT, MAX_POSITION_LIMIT,
        MIN_POSITION_LIMIT, STARTUP_CONFIGURATION, PWM_SLOPE, SHUTDOWN, TORQUE_ENABLE, LED, STATUS_RETURN_LEVEL,
        REGISTERED_INSTRUCTION, HARDWARE_ERROR_STATUS, VELOCITY_I_GAIN, VELOCITY_P_GAIN, POSITION_D_GAIN,
        POSITION_I_GAIN, POSITION_P_GAIN, FEEDFORWARD_2ND_GAIN, FEEDFORWARD_1ST_GAIN, BUS_WATCHDOG, GOAL_PWM,
        GOAL_CURRENT, GOAL_VELOCITY, PROFILE_ACCELERATION, PROFILE_VELOCITY, GOAL_POSITION, REALTIME_TICK, MOVING,
        MOVING_STATUS, PRESENT_PWM, PRESENT_CURRENT, PRESENT_VELOCITY, PRESENT_POSITION, VELOCITY_TRAJECTORY,
        POSITION_TRAJECTORY, PRESENT_INPUT_VOLTAGE, PRESENT_TEMPERATURE, BACKUP_READY;
        1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20)
};

/// The XC330-M288-T's table: the XL330's layout with its own model number, current limit and factory gains
/// (e-manual `xc330-m288.md`).
const XC330_ITEMS: [Item; N_ITEMS] = {
    let mut table = XL330_ITEMS;
    let mut i = 0;
    while i < N_ITEMS {
        let it = table[i];
        table[i] = match it.address {
            0 => with_initial(it, 1240),
            38 => Item { initial: Some(2352), max: 2352, ..it },
            44 => with_initial(it, 350),
            63 => with_initial(it, 52),
            76 => with_initial(it, 1600),
            78 => with_initial(it, 50),
            80 => with_initial(it, 500),
            82 => with_initial(it, 0),
            84 => with_initial(it, 1100),
            102 => Item { min: -2352, max: 2352, ..it },
            _ => it,
        };
        i += 1;
    }
    table
};

/// A servo model: identity, specs and control table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    /// Lower-case name, e.g. "xl330-m077".
    pub name: &'static str,
    /// Model Number(0) as reported by Ping.
    pub model_number: u16,
    /// Firmware Version(6) the virtual servo reports (52: the layout with Indirect Data at 208).
    pub firmware_version: u8,
    /// Every item, in address order.
    pub items: &'static [Item],
    /// Stall torque at 5.0 V, N·m.
    pub stall_torque_nm: f32,
    /// No-load speed at 5.0 V, rpm.
    pub no_load_rpm: f32,
    /// Factory (and maximum) Current Limit, mA.
    pub current_limit_ma: u16,
}

impl Model {
    /// The item called `name`, compared ignoring case, spaces, `-` and `_` ("Goal Position" = "goal_position").
    pub fn item(&self, name: &str) -> Option<&'static Item> {
        let items: &'static [Item] = self.items;
        items.iter().find(|item| loose_eq(item.name, name))
    }

    /// The item that has a byte at `address`, if any (reserved addresses have none).
    pub fn item_at(&self, address: u16) -> Option<&'static Item> {
        let items: &'static [Item] = self.items;
        items.iter().find(|item| item.contains(address))
    }

    /// No-load speed in encoder ticks per second.
    pub fn no_load_ticks_per_s(&self) -> f32 {
        self.no_load_rpm * TICKS_PER_REV as f32 / 60.0
    }
}

/// The XL330-M077-T: DEX-Mouse's actuator (0.215 N·m stall and 383 rpm no-load at 5.0 V).
pub const XL330_M077: Model = Model {
    name: "xl330-m077",
    model_number: 1190,
    firmware_version: 52,
    items: &XL330_ITEMS,
    stall_torque_nm: 0.215,
    no_load_rpm: 383.0,
    current_limit_ma: 1750,
};

/// The XC330-M288-T: the full LEAP Hand's servo (0.93 N·m stall and 81 rpm no-load at 5.0 V).
pub const XC330_M288: Model = Model {
    name: "xc330-m288",
    model_number: 1240,
    firmware_version: 52,
    items: &XC330_ITEMS,
    stall_torque_nm: 0.93,
    no_load_rpm: 81.0,
    current_limit_ma: 2352,
};

/// Every model this crate knows.
pub const MODELS: &[&Model] = &[&XL330_M077, &XC330_M288];

/// The model called `name` ("xl330-m077", "XC330-M288-T", …; case, `-`/`_`/space and a trailing "-t" don't matter),
/// or "leap" for the XC330-M288.
pub fn model_by_name(name: &str) -> Option<&'static Model> {
    if loose_eq(name, "leap") {
        return Some(&XC330_M288);
    }
    MODELS.iter().copied().find(|m| loose_eq(m.name, name) || loose_eq_t(m.name, name))
}

/// The model whose Model Number is `model_number`.
pub fn model_by_number(model_number: u16) -> Option<&'static Model> {
    MODELS.iter().copied().find(|m| m.model_number == model_number)
}

fn significant(s: &str) -> impl Iterator<Item = u8> + '_ {
    s.bytes().filter(|b| !matches!(b, b' ' | b'-' | b'_')).map(|b| b.to_ascii_lowercase())
}

fn loose_eq(a: &str, b: &str) -> bool {
    significant(a).eq(significant(b))
}

/// `b` equals `a` followed by a "t" suffix (the "-T" of "XL330-M077-T").
fn loose_eq_t(a: &str, b: &str) -> bool {
    significant(a).chain(core::iter::once(b't')).eq(significant(b))
}

/// Baud rate in bit/s for Baud Rate(8) `code`: 0 = 9,600, 1 = 57,600, 2 = 115,200, 3 = 1 M, 4 = 2 M, 5 = 3 M,
/// 6 = 4 M (the 330s have no 4.5 M code).
pub const fn baud_rate_bps(code: u8) -> Option<u32> {
    match code {
        0 => Some(9_600),
        1 => Some(57_600),
        2 => Some(115_200),
        3 => Some(1_000_000),
        4 => Some(2_000_000),
        5 => Some(3_000_000),
        6 => Some(4_000_000),
        _ => None,
    }
}

/// Baud Rate(8) code for exactly `bps`.
pub fn baud_rate_code(bps: u32) -> Option<u8> {
    (0..=6u8).find(|code| baud_rate_bps(*code) == Some(bps))
}

/// Operating Mode(11) values.
pub mod mode {
    /// Current control: the current is Goal Current.
    pub const CURRENT: u8 = 0;
    /// Velocity control toward Goal Velocity.
    pub const VELOCITY: u8 = 1;
    /// Position control within the position limits (factory default).
    pub const POSITION: u8 = 3;
    /// Extended (multi-turn) position control, ±256 rev.
    pub const EXTENDED_POSITION: u8 = 4;
    /// Current-based position control: the position loop's current is clipped to ±Goal Current.
    pub const CURRENT_BASED_POSITION: u8 = 5;
    /// PWM (voltage) control from Goal PWM.
    pub const PWM: u8 = 16;

    /// Whether `mode` is one of the six modes.
    pub const fn is_valid(mode: u8) -> bool {
        matches!(mode, CURRENT | VELOCITY | POSITION | EXTENDED_POSITION | CURRENT_BASED_POSITION | PWM)
    }

    /// Whether `mode` controls position (3, 4 or 5).
    pub const fn is_position(mode: u8) -> bool {
        matches!(mode, POSITION | EXTENDED_POSITION | CURRENT_BASED_POSITION)
    }
}

/// Hardware Error Status(70) and Shutdown(63) bits.
pub mod hardware_error {
    /// Input voltage outside the voltage limits.
    pub const INPUT_VOLTAGE: u8 = 0x01;
    /// Internal temperature above the Temperature Limit.
    pub const OVERHEATING: u8 = 0x04;
    /// Motor encoder malfunction.
    pub const MOTOR_ENCODER: u8 = 0x08;
    /// Electrical shock or insufficient power.
    pub const ELECTRICAL_SHOCK: u8 = 0x10;
    /// Persistent load beyond the maximum output.
    pub const OVERLOAD: u8 = 0x20;
}

/// Encoder ticks ("pulses") per output revolution.
pub const TICKS_PER_REV: u32 = 4096;
/// Present Position of 0 rad in the SDK's (and LEAP's) convention.
pub const ZERO_RAD_TICKS: i32 = 2048;
/// Radians per tick: 2π / 4096.
pub const RAD_PER_PULSE: f32 = 2.0 * PI / 4096.0;
/// Degrees per tick: 360 / 4096 (≈ 0.088°).
pub const DEG_PER_PULSE: f32 = 360.0 / 4096.0;
/// rpm per velocity unit (Goal/Present Velocity, Velocity Limit, Profile Velocity).
pub const RPM_PER_VELOCITY_UNIT: f32 = 0.229;
/// rad/s per velocity unit: 0.229 × 2π / 60 ≈ 0.023981.
pub const RAD_S_PER_VELOCITY_UNIT: f32 = 0.229 * 2.0 * PI / 60.0;
/// Ticks/s per velocity unit: 0.229 × 4096 / 60 ≈ 15.633.
pub const TICKS_S_PER_VELOCITY_UNIT: f32 = 0.229 * 4096.0 / 60.0;
/// Ticks/s² per Profile Acceleration unit: 214.577 rev/min² × 4096 / 3600 ≈ 244.14.
pub const TICKS_S2_PER_ACCELERATION_UNIT: f32 = 214.577 * 4096.0 / 3600.0;
/// mA per current unit (Goal/Present Current, Current Limit).
pub const MA_PER_CURRENT_UNIT: f32 = 1.0;
/// Percent duty per PWM unit (Goal/Present PWM, PWM Limit); 885 = 100 %.
pub const PERCENT_PER_PWM_UNIT: f32 = 0.113;
/// Full-scale PWM value (100 % duty).
pub const PWM_FULL_SCALE: i32 = 885;
/// Volts per voltage unit (limits, Present Input Voltage).
pub const VOLTS_PER_VOLTAGE_UNIT: f32 = 0.1;
/// Microseconds per Return Delay Time unit.
pub const US_PER_RETURN_DELAY_UNIT: u32 = 2;
/// Milliseconds per Bus Watchdog unit.
pub const MS_PER_WATCHDOG_UNIT: u32 = 20;

/// Rounds half away from zero and saturates (NaN gives 0); `core` has no `f32::round`.
fn round_to_i32(x: f32) -> i32 {
    if x >= 0.0 { (x + 0.5) as i32 } else { (x - 0.5) as i32 }
}

/// Present/Goal Position ticks to radians, 0 rad at 2048 (the SDK's convention).
pub fn pulse_to_rad(ticks: i32) -> f32 {
    (ticks - ZERO_RAD_TICKS) as f32 * RAD_PER_PULSE
}

/// Radians to position ticks, 0 rad at 2048, rounded to the nearest tick.
pub fn rad_to_pulse(rad: f32) -> i32 {
    round_to_i32(rad / RAD_PER_PULSE).saturating_add(ZERO_RAD_TICKS)
}

/// Velocity units (0.229 rpm) to rad/s.
pub fn velocity_to_rad_s(units: i32) -> f32 {
    units as f32 * RAD_S_PER_VELOCITY_UNIT
}

/// rad/s to velocity units (0.229 rpm), rounded.
pub fn rad_s_to_velocity(rad_s: f32) -> i32 {
    round_to_i32(rad_s / RAD_S_PER_VELOCITY_UNIT)
}

/// Velocity units (0.229 rpm) to ticks/s.
pub fn velocity_to_ticks_per_s(units: i32) -> f32 {
    units as f32 * TICKS_S_PER_VELOCITY_UNIT
}

/// Ticks/s to velocity units (0.229 rpm), rounded.
pub fn ticks_per_s_to_velocity(ticks_per_s: f32) -> i32 {
    round_to_i32(ticks_per_s / TICKS_S_PER_VELOCITY_UNIT)
}

#[cfg(test)]
#[path = "control_table_tests.rs"]
mod tests;
