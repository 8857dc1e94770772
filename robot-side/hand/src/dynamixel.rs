//! A hand of Dynamixel servos on one Protocol 2.0 bus, such as the LEAP Hand (16 XC330-M288-T, ids 0-15, 4 Mbps).
//!
//! [`DynamixelHandConfig`] comes from TOML (`configs/leap.toml` is built in as `"leap"`): one `[[joint]]` table per
//! joint, in the joint order of the retargeting profile, each naming its servo id, gains, Goal Current and how its
//! ticks map to the profile's radians (`ticks = zero_ticks + direction · rad · 4096 / 2π`).
//!
//! [`DynamixelHand::open`] configures every servo once; after that a control cycle is exactly one Fast Sync Read
//! of the 10-byte block at 126 (Present Current, Velocity, Position) and one Sync Write of Goal Position, so its
//! time is bounded by [`DynamixelHand::cycle_budget`]. A servo that does not answer costs no retry: its joint is
//! listed in [`HandReading::faults`], holds its last good position and reads 0 mA (no measurement, no force
//! feedback from it), while the other joints are read as usual. A servo that raises its alert bit is still read;
//! its Hardware Error Status is fetched for the fault's reason at most once a second per servo and at most one
//! servo per cycle.

use std::fmt;
use std::time::Duration;

use dexmouse_dynamixel::bus::{Bus, BusError, BusTiming, Port, ReadStatus, describe_error};
use dexmouse_dynamixel::control_table::{self, Item, Model, RAD_PER_PULSE, hardware_error, items, mode};
use dexmouse_dynamixel::packet::MAX_ID;
use serde::Deserialize;

use crate::{HandDriver, HandError, HandReading, JointFault};

/// Names of the built-in configurations, accepted by [`DynamixelHandConfig::builtin`] and
/// [`DynamixelHandConfig::load`].
pub const BUILTIN_CONFIGS: &[&str] = &["leap"];

fn builtin_text(name: &str) -> Option<&'static str> {
    match name {
        "leap" => Some(include_str!("../configs/leap.toml")),
        _ => None,
    }
}

/// First address of the block read every cycle: Present Current (2 B), Present Velocity (4 B), Present Position
/// (4 B).
const BLOCK_ADDRESS: u16 = items::PRESENT_CURRENT.address;
/// Bytes of the block read every cycle.
const BLOCK_LEN: usize = 10;
/// Offset of Present Position in the block.
const POSITION_OFFSET: usize = (items::PRESENT_POSITION.address - BLOCK_ADDRESS) as usize;
/// The alert bit of a status packet's error byte.
const STATUS_ALERT: u8 = 0x80;
/// How often one servo's Hardware Error Status may be read while it keeps raising its alert bit.
pub const HARDWARE_ERROR_READ_PERIOD: Duration = Duration::from_secs(1);
/// The largest Return Delay Time (254 × 2 µs), assumed by start-up until it has written the configured one.
const MAX_RETURN_DELAY_US: u32 = 254 * control_table::US_PER_RETURN_DELAY_UNIT;
/// The baud rates the XL330/XC330 support (Baud Rate codes 0-6).
const BAUD_RATES_BPS: [u32; 7] = [9_600, 57_600, 115_200, 1_000_000, 2_000_000, 3_000_000, 4_000_000];

/// Bytes of a Sync Read / Fast Sync Read instruction for `n` servos.
const fn group_read_request_len(n: usize) -> usize {
    14 + n
}

/// Bytes of the combined Fast Sync Read status for `n` servos of `len` bytes each.
const fn fast_reply_len(n: usize, len: usize) -> usize {
    8 + n * (len + 4)
}

/// Bytes of a Sync Write of `len` bytes to `n` servos (no stuffing: ids ≤ 252 and goal positions within ±2²⁰ never
/// form the `FF FF FD` pattern).
const fn sync_write_len(n: usize, len: usize) -> usize {
    14 + n * (1 + len)
}

/// One joint's servo.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoJoint {
    /// The servo's bus id (0..=252).
    pub id: u8,
    /// Position P Gain (84), written at start-up: K_P = value / 128.
    pub position_p_gain: u16,
    /// Position I Gain (82), written at start-up (explicitly, usually 0): K_I = value / 65,536.
    pub position_i_gain: u16,
    /// Position D Gain (80), written at start-up: K_D = value / 16.
    pub position_d_gain: u16,
    /// Goal Current (102) in mA, written at start-up: in mode 5 the clip of the position loop's current (the grip
    /// force). Not written in modes 3 and 4, where the servo ignores it.
    pub goal_current_ma: u16,
    /// Servo ticks at 0 rad of the profile (LEAP: 2048, the flat hand).
    pub zero_ticks: i32,
    /// +1 or -1: whether larger profile angles are larger (+1) or smaller (-1) servo ticks.
    pub direction: i8,
}

impl ServoJoint {
    /// A servo position in ticks as the profile's angle, in radians.
    pub fn ticks_to_rad(&self, ticks: i32) -> f32 {
        ((i64::from(ticks) - i64::from(self.zero_ticks)) * i64::from(self.direction)) as f32 * RAD_PER_PULSE
    }

    /// A profile angle (finite, in radians) as servo ticks, rounded to the nearest tick and clamped to
    /// `range_ticks`.
    pub fn rad_to_ticks(&self, rad: f32, range_ticks: (i32, i32)) -> i32 {
        let offset = f64::from(rad) / f64::from(RAD_PER_PULSE) * f64::from(self.direction);
        let ticks = (f64::from(self.zero_ticks) + offset).round();
        ticks.clamp(f64::from(range_ticks.0), f64::from(range_ticks.1)) as i32
    }
}

/// A hand's Dynamixel bus, from TOML (see `configs/leap.toml`, built in as `"leap"`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamixelHandConfig {
    /// The configuration's name (e.g. `"leap"`).
    pub name: String,
    /// The servo model whose control table bounds the gains and the current (a name accepted by
    /// [`control_table::model_by_name`]); default `"xc330-m288"`. Start-up refuses a servo that pings as another
    /// known model.
    #[serde(default = "default_model")]
    pub model: String,
    /// The bus's baud rate (one of the XL/XC330 rates: 9600, 57600, 115200, 1M, 2M, 3M, 4M). The servos must
    /// already be set to it.
    pub baud_bps: u32,
    /// Operating Mode written at start-up: 3 (position), 4 (extended position) or 5 (current-based position).
    pub operating_mode: u8,
    /// Return Delay Time written at start-up, in µs (0..=508, even); default 0, recommended (it is paid per servo
    /// in every group read).
    #[serde(default)]
    pub return_delay_us: u32,
    /// The servos, from the `[[joint]]` tables, in joint order (the retargeting profile's joint order).
    #[serde(rename = "joint", default)]
    pub joints: Vec<ServoJoint>,
}

fn default_model() -> String {
    control_table::XC330_M288.name.to_owned()
}

/// `item` as the control table of `model` has it (its own ranges), or as given if the model lacks it.
fn model_item(model: &Model, item: &Item) -> Item {
    model.item_at(item.address).copied().unwrap_or(*item)
}

impl DynamixelHandConfig {
    /// A built-in configuration by name (see [`BUILTIN_CONFIGS`]).
    pub fn builtin(name: &str) -> Option<Self> {
        Self::from_toml(builtin_text(name)?, &format!("{name}.toml")).ok()
    }

    /// A built-in configuration by name or, if `name_or_path` is not a built-in name, the TOML file at that path.
    pub fn load(name_or_path: &str) -> Result<Self, HandError> {
        if let Some(text) = builtin_text(name_or_path) {
            return Self::from_toml(text, &format!("{name_or_path}.toml"));
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| {
            let builtins = BUILTIN_CONFIGS.join(", ");
            HandError::Config(format!("{name_or_path}: not a built-in hand ({builtins}) and not readable: {e}"))
        })?;
        Self::from_toml(&text, name_or_path)
    }

    /// Parses and validates a configuration; `origin` (a file name or path) prefixes every error message.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, HandError> {
        let config: Self =
            toml::from_str(text).map_err(|e| HandError::Config(format!("{origin}: {}", e.to_string().trim_end())))?;
        config.check(origin)?;
        Ok(config)
    }

    /// Checks every field (the messages name the field, and the joint index and id where it applies).
    pub fn validate(&self) -> Result<(), HandError> {
        self.check(&self.name)
    }

    /// The servo model named by [`DynamixelHandConfig::model`].
    pub fn servo_model(&self) -> Result<&'static Model, HandError> {
        self.known_model().map_err(|e| HandError::Config(e.to_string()))
    }

    fn known_model(&self) -> Result<&'static Model, UnknownModel> {
        control_table::model_by_name(&self.model).ok_or_else(|| UnknownModel(self.model.clone()))
    }

    /// The Goal Position range, in ticks, of the configured operating mode (in mode 3 the servos' own position
    /// limits, read at start-up, may narrow it further).
    pub fn goal_range_ticks(&self) -> (i32, i32) {
        if self.operating_mode == mode::POSITION {
            (items::MIN_POSITION_LIMIT.min, items::MAX_POSITION_LIMIT.max)
        } else {
            (items::GOAL_POSITION.min, items::GOAL_POSITION.max)
        }
    }

    fn check(&self, origin: &str) -> Result<(), HandError> {
        let fail = |message: String| Err(HandError::Config(format!("{origin}: {message}")));
        if self.name.trim().is_empty() {
            return fail("name: must not be empty".to_owned());
        }
        let model = match self.known_model() {
            Ok(model) => model,
            Err(e) => return fail(e.to_string()),
        };
        if !BAUD_RATES_BPS.contains(&self.baud_bps) {
            return fail(format!(
                "baud_bps: {} is not an XL/XC330 baud rate (one of {BAUD_RATES_BPS:?})",
                self.baud_bps
            ));
        }
        if !mode::is_position(self.operating_mode) {
            return fail(format!("operating_mode: {} is not a position mode (3, 4 or 5)", self.operating_mode));
        }
        if self.return_delay_us > MAX_RETURN_DELAY_US || !self.return_delay_us.is_multiple_of(2) {
            let problem = format!("{} µs is not an even number in 0..={MAX_RETURN_DELAY_US}", self.return_delay_us);
            return fail(format!("return_delay_us: {problem}"));
        }
        if self.joints.is_empty() {
            return fail("joint: at least one [[joint]] table is needed".to_owned());
        }
        let (min_ticks, max_ticks) = self.goal_range_ticks();
        for (index, j) in self.joints.iter().enumerate() {
            let joint_fail =
                |field: &str, problem: String| fail(format!("joint {index} (id {}): {field}: {problem}", j.id));
            if j.id > MAX_ID {
                return joint_fail("id", format!("{} is above {MAX_ID}", j.id));
            }
            if let Some(first) = self.joints[..index].iter().position(|o| o.id == j.id) {
                return joint_fail("id", format!("{} is also joint {first}'s", j.id));
            }
            let ranged = [
                ("position_p_gain", j.position_p_gain, &items::POSITION_P_GAIN),
                ("position_i_gain", j.position_i_gain, &items::POSITION_I_GAIN),
                ("position_d_gain", j.position_d_gain, &items::POSITION_D_GAIN),
                ("goal_current_ma", j.goal_current_ma, &items::GOAL_CURRENT),
            ];
            for (field, value, item) in ranged {
                let item = model_item(model, item);
                let max = item.max;
                if !(0..=max).contains(&i32::from(value)) {
                    return joint_fail(
                        field,
                        format!("{value} is outside 0..={max} ({} of the {})", item.name, model.name),
                    );
                }
            }
            if !(min_ticks..=max_ticks).contains(&j.zero_ticks) {
                let problem = format!("{} is outside the mode's goal range {min_ticks}..={max_ticks}", j.zero_ticks);
                return joint_fail("zero_ticks", problem);
            }
            if j.direction != 1 && j.direction != -1 {
                return joint_fail("direction", format!("{} is neither 1 nor -1", j.direction));
            }
        }
        Ok(())
    }
}

/// What is known about a servo that raises its alert bit.
#[derive(Debug, Clone, Copy, Default)]
struct Alert {
    /// When (the `now` of [`HandDriver::read`]) its Hardware Error Status was last asked for.
    asked_at: Option<Duration>,
    /// The Hardware Error Status last read.
    status: Option<u8>,
}

/// A hand of Dynamixel servos on one bus (see the [module documentation](self)).
pub struct DynamixelHand<P: Port> {
    bus: Bus<P>,
    config: DynamixelHandConfig,
    ids: Vec<u8>,
    /// The last Fast Sync Read's data, [`BLOCK_LEN`] bytes per servo.
    block: Vec<u8>,
    status: Vec<ReadStatus>,
    /// Goal Positions of the next Sync Write, 4 bytes per servo.
    goals: Vec<u8>,
    /// The Goal Position range of each servo, in ticks.
    goal_ranges_ticks: Vec<(i32, i32)>,
    /// The last good position of each joint.
    positions_rad: Vec<f32>,
    alerts: Vec<Alert>,
    /// Where the search for the next Hardware Error Status to read starts (round robin).
    next_alert: usize,
}

impl<P: Port> fmt::Debug for DynamixelHand<P> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DynamixelHand")
            .field("name", &self.config.name)
            .field("ids", &self.ids)
            .field("timing", &self.bus.timing())
            .field("positions_rad", &self.positions_rad)
            .finish_non_exhaustive()
    }
}

/// A per-joint error naming the joint and the servo id.
fn servo_error(joint: usize, id: u8, reason: impl fmt::Display) -> HandError {
    HandError::Joint { joint, reason: format!("servo id {id}: {reason}") }
}

fn io_error(e: impl fmt::Display) -> HandError {
    HandError::Io(e.to_string())
}

/// A servo model name that is not in the control tables.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("model: unknown servo model {0:?} (known: {known})", known = known_models())]
struct UnknownModel(String);

fn known_models() -> String {
    control_table::MODELS.iter().map(|m| m.name).collect::<Vec<_>>().join(", ")
}

/// Why one servo could not be configured at start-up (reported with its joint and id).
#[derive(Debug, thiserror::Error)]
enum SetupError {
    /// A write was not acknowledged.
    #[error("writing {item} = {value} failed: {source}")]
    Write {
        /// The control-table item.
        item: &'static str,
        /// The value written.
        value: i64,
        /// The bus's error.
        source: BusError,
    },
    /// A read failed.
    #[error("reading {item} failed: {source}")]
    Read {
        /// The control-table item.
        item: &'static str,
        /// The bus's error.
        source: BusError,
    },
    /// A value read does not fit the position range.
    #[error("{item} {value} is out of range")]
    OutOfRange {
        /// The control-table item.
        item: &'static str,
        /// The value read.
        value: i64,
    },
    /// The servo's own position limits are the wrong way round.
    #[error("its position limits are inverted ({min} > {max})")]
    InvertedLimits {
        /// Min Position Limit, ticks.
        min: i32,
        /// Max Position Limit, ticks.
        max: i32,
    },
    /// Torque on was refused.
    #[error("{0} (a servo with a latched hardware error needs a reboot)")]
    TorqueOn(Box<SetupError>),
}

/// Writes `value` to `item` of servo `id`, waiting for its status.
fn write_item<P: Port>(bus: &mut Bus<P>, id: u8, item: &Item, value: i64) -> Result<(), SetupError> {
    bus.write_item(id, item, value).map_err(|source| SetupError::Write { item: item.name, value, source })
}

/// Configures one servo; returns its present position (now its goal) and its Goal Position range, in ticks.
fn configure<P: Port>(
    bus: &mut Bus<P>,
    config: &DynamixelHandConfig,
    j: &ServoJoint,
) -> Result<(i32, (i32, i32)), SetupError> {
    let id = j.id;
    write_item(bus, id, &items::TORQUE_ENABLE, 0)?; // EEPROM (mode, RDT) is writable only with the torque off
    write_item(bus, id, &items::RETURN_DELAY_TIME, i64::from(config.return_delay_us / 2))?;
    // The mode before the gains and the current: switching the mode resets them to the factory values.
    write_item(bus, id, &items::OPERATING_MODE, i64::from(config.operating_mode))?;
    write_item(bus, id, &items::POSITION_P_GAIN, i64::from(j.position_p_gain))?;
    write_item(bus, id, &items::POSITION_I_GAIN, i64::from(j.position_i_gain))?;
    write_item(bus, id, &items::POSITION_D_GAIN, i64::from(j.position_d_gain))?;
    if config.operating_mode == mode::CURRENT_BASED_POSITION {
        write_item(bus, id, &items::GOAL_CURRENT, i64::from(j.goal_current_ma))?;
    }
    // An expired watchdog from an earlier session would refuse every Goal Position write.
    write_item(bus, id, &items::BUS_WATCHDOG, 0)?;
    let read = |bus: &mut Bus<P>, item: &Item| -> Result<i32, SetupError> {
        let value = bus.read_item(id, item).map_err(|source| SetupError::Read { item: item.name, source })?;
        i32::try_from(value).map_err(|_| SetupError::OutOfRange { item: item.name, value })
    };
    let (mut min, mut max) = config.goal_range_ticks();
    if config.operating_mode == mode::POSITION {
        // Mode 3 refuses a Goal Position outside the servo's own limits (the whole Sync Write entry is dropped).
        min = min.max(read(bus, &items::MIN_POSITION_LIMIT)?);
        max = max.min(read(bus, &items::MAX_POSITION_LIMIT)?);
        if min > max {
            return Err(SetupError::InvertedLimits { min, max });
        }
    }
    let hold = read(bus, &items::PRESENT_POSITION)?.clamp(min, max);
    write_item(bus, id, &items::GOAL_POSITION, i64::from(hold))?;
    write_item(bus, id, &items::TORQUE_ENABLE, 1).map_err(|e| SetupError::TorqueOn(Box::new(e)))?;
    Ok((hold, (min, max)))
}

impl<P: Port> DynamixelHand<P> {
    /// Configures every servo and returns the driver. First every servo must answer a ping (a servo that does not
    /// is an error naming its joint and id: the hand is not there, unpowered or mis-wired, or the servo has another
    /// id or baud rate); then each servo gets, in this order: torque off, Return Delay Time, Operating Mode (before
    /// the gains and the current, which a mode switch resets), Position P, I and D Gains, Goal Current (mode 5),
    /// Bus Watchdog off, Goal Position = its present position, torque on (holding where it is).
    pub fn open(port: P, config: DynamixelHandConfig) -> Result<Self, HandError> {
        let margin = BusTiming::new(config.baud_bps).latency_margin;
        Self::open_with_latency_margin(port, config, margin)
    }

    /// [`DynamixelHand::open`] with the bus adapter's latency (how long a reply may sit in the adapter or the OS
    /// before it is read) used from the first ping on.
    pub fn open_with_latency_margin(
        port: P,
        config: DynamixelHandConfig,
        latency_margin: Duration,
    ) -> Result<Self, HandError> {
        config.validate()?;
        let model = config.servo_model()?;
        let mut timing = BusTiming::new(config.baud_bps);
        timing.latency_margin = latency_margin;
        // Until start-up has written it, a servo may still have the factory (or any) Return Delay Time.
        timing.return_delay = Duration::from_micros(u64::from(MAX_RETURN_DELAY_US));
        let mut bus = Bus::new(port, timing);
        for (joint, j) in config.joints.iter().enumerate() {
            let baud = config.baud_bps;
            let no_answer = |e| format!("no answer to a ping at {baud} bps ({e}): is the hand powered and connected?");
            let info = bus.ping(j.id).map_err(|e| servo_error(joint, j.id, no_answer(e)))?;
            if let Some(other) = control_table::model_by_number(info.model_number).filter(|m| m.name != model.name) {
                let reason =
                    format!("pings as model {} (model number {}), not {}", other.name, other.model_number, model.name);
                return Err(servo_error(joint, j.id, reason));
            }
        }
        let mut positions_rad = Vec::with_capacity(config.joints.len());
        let mut goal_ranges_ticks = Vec::with_capacity(config.joints.len());
        for (joint, j) in config.joints.iter().enumerate() {
            let (hold, range) = configure(&mut bus, &config, j).map_err(|reason| servo_error(joint, j.id, reason))?;
            positions_rad.push(j.ticks_to_rad(hold));
            goal_ranges_ticks.push(range);
        }
        timing.return_delay = Duration::from_micros(u64::from(config.return_delay_us));
        bus.set_timing(timing);
        let n = config.joints.len();
        Ok(Self {
            bus,
            ids: config.joints.iter().map(|j| j.id).collect(),
            block: vec![0; n * BLOCK_LEN],
            status: vec![ReadStatus::Missing; n],
            goals: vec![0; n * 4],
            goal_ranges_ticks,
            positions_rad,
            alerts: vec![Alert::default(); n],
            next_alert: 0,
            config,
        })
    }

    /// The bus (for tests and benchmarks; traffic sent through it is not seen by the driver).
    pub fn bus_mut(&mut self) -> &mut Bus<P> {
        &mut self.bus
    }

    /// The bus timing in use (the configured baud rate and Return Delay Time).
    pub fn timing(&self) -> BusTiming {
        self.bus.timing()
    }

    /// The configuration the hand was opened with.
    pub fn config(&self) -> &DynamixelHandConfig {
        &self.config
    }

    /// The computed worst-case time of one control cycle, [`HandDriver::read`] then [`HandDriver::command`]: the
    /// Fast Sync Read's timeout (from [`BusTiming`]: instruction and reply wire time, each servo's Return Delay
    /// Time and turnaround, the host latency margin) plus the Sync Write's wire time. Check it against the loop
    /// period. A cycle in which a servo raises its alert may add one [`DynamixelHand::hardware_error_read_budget`],
    /// at most once a second per alerting servo.
    pub fn cycle_budget(&self) -> Duration {
        let timing = self.bus.timing();
        let n = self.ids.len();
        timing.fast_read_timeout(group_read_request_len(n), n, fast_reply_len(n, BLOCK_LEN))
            + timing.wire(sync_write_len(n, 4))
    }

    /// The computed worst-case time of one Hardware Error Status read (a Read of 1 byte from one servo).
    pub fn hardware_error_read_budget(&self) -> Duration {
        self.bus.timing().timeout(14, 1, 12)
    }

    /// Reads the Hardware Error Status of at most one alerting servo whose last read is at least
    /// [`HARDWARE_ERROR_READ_PERIOD`] old (round robin, so every alerting servo gets its turn).
    fn read_one_hardware_error(&mut self, now: Duration) {
        let n = self.ids.len();
        let due = (0..n).map(|i| (self.next_alert + i) % n).find(|&k| {
            let alerting = matches!(self.status[k], ReadStatus::Error(e) if e & STATUS_ALERT != 0);
            let asked = self.alerts[k].asked_at;
            alerting && asked.is_none_or(|at| now.saturating_sub(at) >= HARDWARE_ERROR_READ_PERIOD || now < at)
        });
        let Some(k) = due else { return };
        self.next_alert = (k + 1) % n;
        self.alerts[k].asked_at = Some(now);
        if let Ok(value) = self.bus.read_item(self.ids[k], &items::HARDWARE_ERROR_STATUS) {
            self.alerts[k].status = Some(value as u8);
        }
    }

    fn alert_reason(&self, k: usize) -> String {
        match self.alerts[k].status {
            Some(bits) => format!("hardware error status 0x{bits:02X} ({})", hardware_error_names(bits)),
            None => "hardware alert (Hardware Error Status not read yet)".to_owned(),
        }
    }
}

/// The names of the Hardware Error Status bits set in `bits`.
pub fn hardware_error_names(bits: u8) -> String {
    let names = [
        (hardware_error::INPUT_VOLTAGE, "input voltage"),
        (hardware_error::OVERHEATING, "overheating"),
        (hardware_error::MOTOR_ENCODER, "motor encoder"),
        (hardware_error::ELECTRICAL_SHOCK, "electrical shock"),
        (hardware_error::OVERLOAD, "overload"),
    ];
    let mut set: Vec<String> = names.iter().filter(|(bit, _)| bits & bit != 0).map(|(_, n)| (*n).to_owned()).collect();
    let unknown = bits & !names.iter().fold(0, |all, (bit, _)| all | bit);
    if unknown != 0 {
        set.push(format!("unknown bits 0x{unknown:02X}"));
    }
    if set.is_empty() { "none".to_owned() } else { set.join(", ") }
}

impl<P: Port + Send> HandDriver for DynamixelHand<P> {
    fn joint_count(&self) -> usize {
        self.ids.len()
    }

    /// One Fast Sync Read of the 10-byte block at 126 from every servo (see the [module documentation](self) for
    /// faults). Fails only if the port fails.
    fn read(&mut self, now: Duration) -> Result<HandReading, HandError> {
        let n = self.ids.len();
        let len = BLOCK_LEN as u16;
        self.bus.fast_sync_read(BLOCK_ADDRESS, len, &self.ids, &mut self.block, &mut self.status).map_err(io_error)?;
        self.read_one_hardware_error(now);
        let mut currents_ma = vec![0.0; n];
        let mut faults = Vec::new();
        for (k, j) in self.config.joints.iter().enumerate() {
            let data = &self.block[k * BLOCK_LEN..(k + 1) * BLOCK_LEN];
            let fault = |reason: String| JointFault { joint: k, id: Some(j.id), reason };
            let usable = match self.status[k] {
                ReadStatus::Ok => {
                    self.alerts[k] = Alert::default();
                    true
                }
                ReadStatus::Missing => {
                    faults.push(fault("no reply to the fast sync read".to_owned()));
                    false
                }
                ReadStatus::Error(e) if e & !STATUS_ALERT == 0 => {
                    faults.push(fault(self.alert_reason(k)));
                    true
                }
                ReadStatus::Error(e) => {
                    let mut reason = format!("status error 0x{e:02X}: {}", describe_error(e));
                    if e & STATUS_ALERT != 0 {
                        reason = format!("{reason}; {}", self.alert_reason(k));
                    }
                    faults.push(fault(reason));
                    false
                }
            };
            if usable {
                let current = i16::from_le_bytes([data[0], data[1]]);
                let p = &data[POSITION_OFFSET..POSITION_OFFSET + 4];
                let ticks = i32::from_le_bytes([p[0], p[1], p[2], p[3]]);
                self.positions_rad[k] = j.ticks_to_rad(ticks);
                currents_ma[k] = f32::from(current) * f32::from(j.direction);
            }
        }
        Ok(HandReading { positions_rad: self.positions_rad.clone(), currents_ma, forces_n: Vec::new(), faults })
    }

    /// One Sync Write of Goal Position to every servo (no reply, so it never waits). Rejects a wrong length or a
    /// non-finite target without sending anything; targets beyond a servo's Goal Position range are clamped to it.
    fn command(&mut self, _now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        let n = self.ids.len();
        if targets_rad.len() != n {
            return Err(HandError::WrongLength { expected: n, got: targets_rad.len() });
        }
        if let Some(joint) = targets_rad.iter().position(|t| !t.is_finite()) {
            return Err(HandError::Joint { joint, reason: format!("target {} is not finite", targets_rad[joint]) });
        }
        let joints = self.config.joints.iter().zip(&self.goal_ranges_ticks);
        for (((j, range), target), out) in joints.zip(targets_rad).zip(self.goals.chunks_exact_mut(4)) {
            out.copy_from_slice(&j.rad_to_ticks(*target, *range).to_le_bytes());
        }
        self.bus.sync_write(items::GOAL_POSITION.address, 4, &self.ids, &self.goals).map_err(io_error)
    }
}

#[cfg(test)]
#[path = "dynamixel_tests.rs"]
mod tests;
