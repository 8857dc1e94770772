//! The Inspire RH56's Modbus register map and the hand's configuration: which register of each block drives
//! which joint, in which direction, over which range. Pure: values in, values out.
//!
//! The map is the one several independent public drivers use (`../shared/reference/devices.md` §3): blocks of six
//! holding registers, one per actuator, values 0..=1000. The manual's numbers are byte addresses; over Modbus,
//! actuator k of a block is register `block + k`. ERROR, STATUS and TEMP hold one byte per actuator, two actuators
//! per register (actuator 2j in the low byte of register `block + j`). Not yet observed on a real hand: taken from
//! the sources.

use serde::Deserialize;

/// Actuators (degrees of freedom) of the hand.
pub const ACTUATORS: usize = 6;
/// The largest register value of a position, force or speed.
pub const FULL_SCALE: u16 = 1000;

/// Holding-register blocks (first register; six actuators each, or three registers of byte pairs).
pub mod reg {
    /// The hand's Modbus id.
    pub const ID: u16 = 1000;
    /// Clear errors: write 1.
    pub const CLEAR_ERROR: u16 = 1004;
    /// Target angle per actuator, 0..=1000 (−1 leaves it as it is).
    pub const ANGLE_SET: u16 = 1486;
    /// Force limit per actuator, 0..=1000.
    pub const FORCE_SET: u16 = 1498;
    /// Speed per actuator, 0..=1000.
    pub const SPEED_SET: u16 = 1522;
    /// Measured angle per actuator, 0..=1000.
    pub const ANGLE_ACT: u16 = 1546;
    /// Measured force per actuator (signed).
    pub const FORCE_ACT: u16 = 1582;
    /// Measured current per actuator.
    pub const CURRENT: u16 = 1594;
    /// Error bits per actuator, one byte each.
    pub const ERROR: u16 = 1606;
    /// Status per actuator, one byte each.
    pub const STATUS: u16 = 1612;
    /// Temperature per actuator, one byte each (°C).
    pub const TEMP: u16 = 1618;
}

/// The error bits of one actuator's ERROR byte.
pub mod error_bit {
    /// The actuator stalled.
    pub const STALL: u8 = 1 << 0;
    /// Over temperature.
    pub const OVER_TEMPERATURE: u8 = 1 << 1;
    /// Over current.
    pub const OVER_CURRENT: u8 = 1 << 2;
    /// The motor failed.
    pub const MOTOR: u8 = 1 << 3;
    /// Communication failed.
    pub const COMMUNICATION: u8 = 1 << 4;
}

/// What an actuator's ERROR byte says, in words.
pub fn describe_error(bits: u8) -> String {
    let names = [
        (error_bit::STALL, "stalled"),
        (error_bit::OVER_TEMPERATURE, "over temperature"),
        (error_bit::OVER_CURRENT, "over current"),
        (error_bit::MOTOR, "motor fault"),
        (error_bit::COMMUNICATION, "communication fault"),
    ];
    let mut out: Vec<String> = names.iter().filter(|(b, _)| bits & b != 0).map(|(_, n)| (*n).to_owned()).collect();
    let unknown = bits & !names.iter().fold(0, |m, (b, _)| m | b);
    if unknown != 0 {
        out.push(format!("unknown bits {unknown:#04x}"));
    }
    out.join(", ")
}

/// Byte `k` of a block of bytes packed two to a register (low byte first).
pub fn byte_of(registers: &[u16], k: usize) -> u8 {
    let word = registers.get(k / 2).copied().unwrap_or(0);
    if k.is_multiple_of(2) { (word & 0xff) as u8 } else { (word >> 8) as u8 }
}

/// Six bytes packed two to a register, low byte first.
pub fn pack_bytes(bytes: [u8; ACTUATORS]) -> [u16; ACTUATORS / 2] {
    std::array::from_fn(|j| u16::from(bytes[2 * j]) | (u16::from(bytes[2 * j + 1]) << 8))
}

/// One actuator as the hand's configuration file describes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Actuator {
    /// The profile's joint it drives (its name in the retargeting profile).
    pub joint: String,
    /// Its place in each register block, 0..=5.
    pub register: usize,
    /// The joint's angle at register value 0, rad.
    pub at_0_rad: f32,
    /// The joint's angle at register value 1000, rad (smaller than `at_0_rad` where 0 is closed).
    pub at_1000_rad: f32,
}

impl Actuator {
    /// A joint angle as a register value, clamped into 0..=1000.
    pub fn to_register(&self, rad: f32) -> u16 {
        let span = self.at_1000_rad - self.at_0_rad;
        if span == 0.0 || !rad.is_finite() {
            return 0;
        }
        let v = (rad - self.at_0_rad) / span * f32::from(FULL_SCALE);
        v.round().clamp(0.0, f32::from(FULL_SCALE)) as u16
    }

    /// A register value as a joint angle.
    pub fn to_rad(&self, value: u16) -> f32 {
        let v = f32::from(value.min(FULL_SCALE)) / f32::from(FULL_SCALE);
        self.at_0_rad + v * (self.at_1000_rad - self.at_0_rad)
    }
}

/// The hand's configuration (`configs/rh56.toml` is built in as `"inspire"`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InspireConfig {
    /// Free text: the unit, where its numbers come from.
    #[serde(default)]
    pub description: String,
    /// The hand's Modbus id on an RS-485 bus (1 by default).
    #[serde(default = "default_slave")]
    pub slave: u8,
    /// The bus's rate, bit/s (115200 by default).
    #[serde(default = "default_baud")]
    pub baud_bps: u32,
    /// SPEED_SET written at start, 0..=1000, for every actuator.
    pub speed: u16,
    /// FORCE_SET written at start, 0..=1000, for every actuator: where a finger stops pushing.
    pub force_limit: u16,
    /// Newtons per unit of FORCE_ACT (the RH56DFX: about 0.01 N per unit, ASSUMED).
    pub newton_per_unit: f32,
    /// The actuators, in the profile's joint order.
    #[serde(rename = "actuator")]
    pub actuators: Vec<Actuator>,
}

fn default_slave() -> u8 {
    1
}

fn default_baud() -> u32 {
    115_200
}

/// Why a configuration is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The TOML did not parse.
    #[error("{0}")]
    Parse(String),
    /// The file could not be read.
    #[error("cannot read {path}: {reason}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// The values do not make a hand.
    #[error("{0}")]
    Invalid(String),
}

/// The built-in configurations: name → TOML.
pub const BUILTIN: [(&str, &str); 1] = [("inspire", include_str!("../configs/rh56.toml"))];

impl InspireConfig {
    /// Parses and checks a configuration.
    pub fn parse(text: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?;
        c.validate()?;
        Ok(c)
    }

    /// A built-in configuration by name, or a TOML file by path.
    pub fn load(name_or_path: &str) -> Result<Self, ConfigError> {
        if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text);
        }
        let text = std::fs::read_to_string(name_or_path)
            .map_err(|e| ConfigError::Read { path: name_or_path.to_owned(), reason: e.to_string() })?;
        Self::parse(&text)
    }

    /// Checks the values: six actuators on six distinct registers, ranges that are not empty, settings in range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |m: String| Err(ConfigError::Invalid(m));
        if self.actuators.len() != ACTUATORS {
            return bad(format!("{} actuators: the RH56 has {ACTUATORS}", self.actuators.len()));
        }
        let mut seen = [false; ACTUATORS];
        for a in &self.actuators {
            if a.register >= ACTUATORS {
                return bad(format!("actuator {:?}: register {} is not 0..=5", a.joint, a.register));
            }
            if std::mem::replace(&mut seen[a.register], true) {
                return bad(format!("register {} is given twice", a.register));
            }
            if !(a.at_0_rad.is_finite() && a.at_1000_rad.is_finite()) || a.at_0_rad == a.at_1000_rad {
                return bad(format!("actuator {:?}: at_0_rad and at_1000_rad must differ", a.joint));
            }
        }
        if self.speed > FULL_SCALE || self.force_limit > FULL_SCALE {
            return bad(format!("speed {} and force_limit {} must be 0..=1000", self.speed, self.force_limit));
        }
        if !(self.newton_per_unit.is_finite() && self.newton_per_unit > 0.0) {
            return bad("newton_per_unit must be positive".into());
        }
        if self.slave == 0 || self.slave > 247 {
            return bad(format!("slave {} is not a Modbus device id (1..=247)", self.slave));
        }
        Ok(())
    }

    /// The ANGLE_SET block for joint targets in the profile's order (rad).
    pub fn angle_set(&self, targets_rad: &[f32]) -> [u16; ACTUATORS] {
        let mut block = [0u16; ACTUATORS];
        for (a, &t) in self.actuators.iter().zip(targets_rad) {
            block[a.register] = a.to_register(t);
        }
        block
    }

    /// Joint angles in the profile's order from an ANGLE_ACT block.
    pub fn angles_rad(&self, block: &[u16]) -> Vec<f32> {
        self.actuators.iter().map(|a| a.to_rad(block.get(a.register).copied().unwrap_or(0))).collect()
    }

    /// Forces in the profile's order from a FORCE_ACT block (signed registers), N.
    pub fn forces_n(&self, block: &[u16]) -> Vec<f32> {
        self.actuators
            .iter()
            .map(|a| f32::from(block.get(a.register).copied().unwrap_or(0) as i16) * self.newton_per_unit)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_configuration_maps_joints_to_registers_in_its_order_and_direction() {
        let c = InspireConfig::load("inspire").unwrap();
        let names: Vec<&str> = c.actuators.iter().map(|a| a.joint.as_str()).collect();
        assert_eq!(names, ["thumb_rotation", "thumb_bend", "index", "middle", "ring", "little"]);
        // 0 = closed: an open hand (0 rad) is 1000 in every register; the index closed (1.47 rad) is 0 in
        // register 3.
        assert_eq!(c.angle_set(&[0.0; 6]), [1000; 6]);
        assert_eq!(c.angle_set(&[0.0, 0.0, 1.47, 0.0, 0.0, 0.0]), [1000, 1000, 1000, 0, 1000, 1000]);
        // Out of range and NaN are clamped, never wrapped.
        assert_eq!(c.angle_set(&[9.0, -9.0, f32::NAN, 0.0, 0.0, 0.0])[5], 0);
        assert_eq!(c.angle_set(&[9.0, -9.0, f32::NAN, 0.0, 0.0, 0.0])[4], 1000);
        assert_eq!(c.angle_set(&[9.0, -9.0, f32::NAN, 0.0, 0.0, 0.0])[3], 0);
        // Back: register 3 at 500 is the index half closed.
        let angles = c.angles_rad(&[1000, 1000, 1000, 500, 1000, 0]);
        assert!((angles[2] - 0.735).abs() < 1e-6 && (angles[0] - 1.3).abs() < 1e-6, "{angles:?}");
        assert_eq!(c.forces_n(&[0, 0, 0, 300, 0, (-200i16) as u16])[2], 3.0);
        assert_eq!(c.forces_n(&[0, 0, 0, 300, 0, (-200i16) as u16])[0], -2.0);
    }

    #[test]
    fn a_configuration_that_is_no_rh56_is_refused_with_the_reason() {
        let base = include_str!("../configs/rh56.toml");
        let twice = base.replace("register = 0", "register = 1");
        assert_eq!(InspireConfig::parse(&twice).unwrap_err().to_string(), "register 1 is given twice");
        let flat = base.replace("at_0_rad = 0.6", "at_0_rad = 0.0");
        assert!(InspireConfig::parse(&flat).unwrap_err().to_string().contains("thumb_bend"));
        let fast = base.replace("speed = 1000", "speed = 1001");
        assert!(InspireConfig::parse(&fast).is_err());
        assert!(matches!(InspireConfig::parse("speed = 1"), Err(ConfigError::Parse(_))));
        assert!(matches!(InspireConfig::load("/nonexistent.toml"), Err(ConfigError::Read { .. })));
    }

    #[test]
    fn error_bytes_are_unpacked_low_byte_first_and_described() {
        let regs = pack_bytes([1, 2, 3, 4, 5, 0x24]);
        assert_eq!(regs, [0x0201, 0x0403, 0x2405]);
        assert_eq!((0..6).map(|k| byte_of(&regs, k)).collect::<Vec<_>>(), [1, 2, 3, 4, 5, 0x24]);
        assert_eq!(describe_error(error_bit::STALL | error_bit::OVER_CURRENT), "stalled, over current");
        assert_eq!(describe_error(0x24), "over current, unknown bits 0x20");
    }
}
