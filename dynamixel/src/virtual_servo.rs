//! A simulated XL330/XC330: its control table with the real write rules, and a motor-and-load model.
//!
//! # Register rules
//! Writes are all-or-nothing and follow the e-manual / Protocol 2.0 error numbers ([`status_error`]):
//! a write that touches a reserved address, a read-only item, or EEPROM while Torque Enable = 1 is an Access error;
//! one that covers only part of an item is a Data Length error; a value outside the item's static range (ID > 252,
//! baud code > 6, an Operating Mode not in {0,1,3,4,5,16}, …) is a Data Range error; a goal beyond its limit
//! register (Goal PWM/Current/Velocity beyond ±PWM/Current/Velocity Limit, Goal Position outside the position limits
//! in mode 3) is a Data Limit error. Writing Operating Mode (any value, even the same) resets the gains and
//! feed-forward gains to the model's factory values, Profile Velocity/Acceleration to 0, Goal PWM to PWM Limit and
//! Goal Current to Current Limit. Turning the torque on sets Goal Position to Present Position. In mode 3, changing
//! to it or turning the torque on folds the position into one turn (0..=4095), as does a reboot. Indirect Data n
//! reads and writes the byte at Indirect Address n. After a hardware error, Torque Enable = 1 is refused with
//! Result Fail until a reboot.
//!
//! # Motor model (one [`PHYSICS_STEP`] at a time)
//! The output has no inertia; it moves at `v = (I + external_ma) / b` ticks/s, where the damping `b` (mA per tick/s)
//! is the model's Current Limit over its no-load speed (`no_load_rpm` × 4096 / 60 ticks/s), so the full current runs
//! it at the no-load speed; `v` is clipped to that speed. The drive current `I` (mA) by mode, with torque on:
//! * position modes 3/4/5: `I = Kp·(p − q) − Kd·v`, `Kp = P/128 ×` [`POSITION_P_MA_PER_TICK`] (P = 400 gives
//!   20 mA/tick), `Kd = D/16 ×` [`POSITION_D_MA_S_PER_TICK`], `p` the profile's position (Goal Position itself when
//!   Profile Velocity and Acceleration are 0). Clipped to ±Current Limit, and in mode 5 also to ±Goal Current.
//!   Position I gain and the feed-forward gains are stored but not modelled. In mode 3 the output is held inside the
//!   position limits (one that starts outside them can only move toward them).
//! * velocity mode 1: `I = Kv·(w − v)`, `Kv = VelocityP/128 ×` [`VELOCITY_P_MA_S_PER_TICK`], `w` the Goal Velocity
//!   (ramped by Profile Acceleration); clipped to ±Current Limit. No integral term, so it settles a few % short.
//! * current mode 0: `I = Goal Current`. PWM mode 16: `I = Goal PWM / 885 × the model's Current Limit`.
//! * every mode but 16 is also clipped to ±|Goal PWM| / 885 × the model's Current Limit.
//! * torque off: `I = 0`; only the load moves the output, against the same damping.
//!
//! The step is linearly implicit: the position loop is evaluated at the step's end position, and the load at its
//! start, corrected by the stiffness and damping the [`Load`] reports, so stiff walls and high gains stay stable.
//!
//! Present Current = `I`, Present Velocity = `v` in 0.229 rpm, Present Position = `q` + Homing Offset (positions
//! given to [`Load`] and [`VirtualServo::set_position_ticks`] are the encoder's, without the offset), Present PWM =
//! `I` as a share of the model's Current Limit × 885, Moving = |v| above Moving Threshold(24), Moving Status bit 0 =
//! within [`IN_POSITION_TICKS`] of the goal, bit 1 = profile ongoing, Realtime Tick = ms mod 32,768, Present Input
//! Voltage 5.0 V, Present Temperature 30 °C. Drive Mode (reverse, time-based profile) is stored but not modelled.
//!
//! # Bus Watchdog
//! With Bus Watchdog(98) = n > 0 and torque on, if no instruction arrives for n × 20 ms the servo stops: Bus
//! Watchdog reads -1, and the goal registers are overwritten with a stop (position modes: Goal Position = Present
//! Position, a hold that mode 5 limits to Goal Current; velocity: Goal Velocity = 0; current: Goal Current = 0; PWM:
//! Goal PWM = 0). Goal writes are then refused with a Data Range error (as the e-manual says) until Bus Watchdog is
//! written 0.
//!
//! Everything is a function of the calls and their `now`: the same calls give the same state.

use crate::control_table::{self as ct, CONTROL_TABLE_SIZE, Item, Model, items, mode};
use std::time::Duration;

/// Protocol-level error numbers for the status packet's ERR byte (bits 0..6) and the alert bit 7.
pub mod status_error {
    /// The instruction could not be processed.
    pub const RESULT_FAIL: u8 = 1;
    /// Undefined instruction, or Action without a Reg Write.
    pub const INSTRUCTION: u8 = 2;
    /// The packet's CRC does not match.
    pub const CRC: u8 = 3;
    /// A value outside the item's range.
    pub const DATA_RANGE: u8 = 4;
    /// A write shorter than the item it touches.
    pub const DATA_LENGTH: u8 = 5;
    /// A value beyond its limit register.
    pub const DATA_LIMIT: u8 = 6;
    /// Read-only or undefined address, or EEPROM while the torque is on.
    pub const ACCESS: u8 = 7;
    /// Bit 7: Hardware Error Status is nonzero.
    pub const ALERT: u8 = 0x80;
}
use status_error::*;

/// The fixed physics step.
pub const PHYSICS_STEP: Duration = Duration::from_micros(500);
/// Position loop stiffness per unit of Position P Gain / 128, mA per tick.
pub const POSITION_P_MA_PER_TICK: f64 = 6.4;
/// Position loop damping per unit of Position D Gain / 16, mA per tick/s (6.4 mA/tick over a 1 ms period).
pub const POSITION_D_MA_S_PER_TICK: f64 = 0.0064;
/// Velocity loop gain per unit of Velocity P Gain / 128, mA per tick/s.
pub const VELOCITY_P_MA_S_PER_TICK: f64 = 16.0;
/// Moving Status bit 0 (in position) within this distance of Goal Position, ticks.
pub const IN_POSITION_TICKS: f64 = 10.0;
/// Present Input Voltage, 0.1 V.
pub const INPUT_VOLTAGE_DV: i32 = 50;
/// Present Temperature, °C.
pub const TEMPERATURE_C: i32 = 30;
const BOUND: f64 = 1e9;

pub use crate::load::{Load, Wall};

mod motor;

/// A simulated servo: a control table plus the motor-and-load model of the module docs.
pub struct VirtualServo {
    model: &'static Model,
    mem: [u8; CONTROL_TABLE_SIZE],
    load: Option<std::boxed::Box<dyn Load>>,
    sim_time: Duration,
    q_ticks: f64,
    v_ticks_per_s: f64,
    current_ma: f64,
    traj_ticks: f64,
    traj_ticks_per_s: f64,
    last_instruction: Duration,
    registered: Option<(u16, std::vec::Vec<u8>)>,
}

impl core::fmt::Debug for VirtualServo {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let (model, id, t, q) = (self.model.name, self.id(), self.sim_time, self.q_ticks);
        write!(f, "VirtualServo {{ model: {model}, id: {id}, sim_time: {t:?}, q_ticks: {q}, .. }}")
    }
}

fn factory_memory(model: &Model) -> [u8; CONTROL_TABLE_SIZE] {
    let mut mem = [0; CONTROL_TABLE_SIZE];
    for item in model.items {
        if let (Some(v), Some(dst)) = (item.initial, mem.get_mut(usize::from(item.address)..usize::from(item.end()))) {
            dst.copy_from_slice(&item.encode(v)[..dst.len()]);
        }
    }
    mem
}

fn round_i32(x: f64) -> i32 {
    x.round() as i32
}

fn finite_or_zero(x: f64, lo: f64) -> f64 {
    if x.is_finite() { x.clamp(lo, BOUND) } else { 0.0 }
}

impl VirtualServo {
    /// A servo with factory settings and ID `id` (clamped to 252), at rest at position 2048, torque off.
    pub fn new(model: &'static Model, id: u8) -> Self {
        let mut s = Self {
            model,
            mem: factory_memory(model),
            load: None,
            sim_time: Duration::ZERO,
            q_ticks: 2048.0,
            v_ticks_per_s: 0.0,
            current_ma: 0.0,
            traj_ticks: 2048.0,
            traj_ticks_per_s: 0.0,
            last_instruction: Duration::ZERO,
            registered: None,
        };
        s.set(&items::ID, i32::from(id.min(252)));
        s.boot_ram();
        s
    }

    /// The servo's model.
    pub fn model(&self) -> &'static Model {
        self.model
    }

    /// ID(7).
    pub fn id(&self) -> u8 {
        self.get(&items::ID) as u8
    }

    /// Attaches (or with `None` removes) the external load.
    pub fn set_load(&mut self, load: Option<std::boxed::Box<dyn Load>>) {
        self.load = load;
    }

    /// Places the output at `p` encoder ticks (test/sim setup), at rest; non-finite values are ignored.
    pub fn set_position_ticks(&mut self, p: f64) {
        if p.is_finite() {
            self.q_ticks = p.clamp(-BOUND, BOUND);
            self.v_ticks_per_s = 0.0;
            if !self.torque_enabled() {
                self.traj_ticks = self.present_ticks();
            }
            self.refresh();
        }
    }

    /// The output's position, encoder ticks (no Homing Offset).
    pub fn position_ticks(&self) -> f64 {
        self.q_ticks
    }

    /// The output's velocity, ticks/s.
    pub fn velocity_ticks_per_s(&self) -> f64 {
        self.v_ticks_per_s
    }

    /// The drive current of the last step, mA.
    pub fn current_ma(&self) -> f64 {
        self.current_ma
    }

    /// The output's damping, mA per tick/s: the model's Current Limit over its no-load speed.
    pub fn damping_ma_s_per_tick(&self) -> f64 {
        f64::from(self.model.current_limit_ma) / f64::from(self.model.no_load_ticks_per_s()).max(1.0)
    }

    /// The time the physics has reached (a multiple of [`PHYSICS_STEP`]).
    pub fn sim_time(&self) -> Duration {
        self.sim_time
    }

    /// Advances the motor-and-load model to `now` (monotonic time since the bus started) in [`PHYSICS_STEP`]s;
    /// an earlier `now` does nothing. Stretches without a load in which a step changes nothing are skipped.
    pub fn advance(&mut self, now: Duration) {
        while let Some(next) = self.sim_time.checked_add(PHYSICS_STEP).filter(|next| *next <= now) {
            let before = self.state_bits();
            self.step();
            self.sim_time = next;
            let armed = self.torque_enabled() && self.get(&items::BUS_WATCHDOG) > 0;
            if self.load.is_none() && !armed && before == self.state_bits() {
                let steps = (now - self.sim_time).as_nanos() / PHYSICS_STEP.as_nanos();
                let per_s = 1_000_000_000 / PHYSICS_STEP.as_nanos();
                let skip = Duration::new((steps / per_s) as u64, ((steps % per_s) * PHYSICS_STEP.as_nanos()) as u32);
                self.sim_time = self.sim_time.saturating_add(skip);
                break;
            }
        }
        self.refresh();
    }

    /// Model Number and Firmware Version, as a Ping status reports them.
    pub fn ping(&self) -> (u16, u8) {
        (self.get(&items::MODEL_NUMBER) as u16, self.get(&items::FIRMWARE_VERSION) as u8)
    }

    /// Reads `len` bytes from `addr` (as of the last [`advance`](Self::advance)). Reserved bytes read 0.
    /// `Err(DATA_LENGTH)` for `len` 0, `Err(ACCESS)` beyond the table.
    pub fn read(&self, addr: u16, len: u16) -> Result<std::vec::Vec<u8>, u8> {
        let mut out = [0u8; CONTROL_TABLE_SIZE];
        let out = out.get_mut(..usize::from(len)).ok_or(ACCESS)?;
        self.read_into(addr, out)?;
        Ok(out.to_vec())
    }

    /// Reads `out.len()` bytes from `addr` into `out`; errors as [`read`](Self::read).
    pub fn read_into(&self, addr: u16, out: &mut [u8]) -> Result<(), u8> {
        if out.is_empty() {
            return Err(DATA_LENGTH);
        }
        let start = usize::from(addr);
        if start + out.len() > CONTROL_TABLE_SIZE {
            return Err(ACCESS);
        }
        for (i, byte) in out.iter_mut().enumerate() {
            *byte = self.mem.get(self.resolve(start + i)).copied().unwrap_or(0);
        }
        Ok(())
    }

    /// Writes `data` at `addr` at time `now` (an instruction: it advances to `now` and feeds the Bus Watchdog),
    /// with the rules of the module docs; on error nothing is written.
    pub fn write(&mut self, now: Duration, addr: u16, data: &[u8]) -> Result<(), u8> {
        self.on_instruction(now);
        let (mem, touched) = self.plan_write(addr, data)?;
        self.commit(mem, &touched);
        Ok(())
    }

    /// Checks a write like [`write`](Self::write) and keeps it for [`action`](Self::action) (replacing any pending
    /// one); Registered Instruction(69) reads 1 meanwhile.
    pub fn reg_write(&mut self, now: Duration, addr: u16, data: &[u8]) -> Result<(), u8> {
        self.on_instruction(now);
        self.plan_write(addr, data)?;
        self.registered = Some((addr, data.to_vec()));
        self.set(&items::REGISTERED_INSTRUCTION, 1);
        Ok(())
    }

    /// Performs the pending Reg Write (checked again now); `Err(INSTRUCTION)` when none is pending.
    pub fn action(&mut self, now: Duration) -> Result<(), u8> {
        self.on_instruction(now);
        let (addr, data) = self.registered.take().ok_or(INSTRUCTION)?;
        self.set(&items::REGISTERED_INSTRUCTION, 0);
        let (mem, touched) = self.plan_write(addr, &data)?;
        self.commit(mem, &touched);
        Ok(())
    }

    /// Reboot: RAM back to its factory values (torque off, hardware error and watchdog cleared, nothing
    /// registered), EEPROM kept, position folded into one turn, output at rest.
    pub fn reboot(&mut self) {
        let mut mem = factory_memory(self.model);
        let eeprom = usize::from(ct::RAM_START);
        mem[..eeprom].copy_from_slice(&self.mem[..eeprom]);
        self.mem = mem;
        self.q_ticks = self.q_ticks.rem_euclid(4096.0);
        self.registered = None;
        self.last_instruction = self.sim_time;
        self.boot_ram();
    }

    /// Factory Reset, then a reboot: `0xFF` resets everything (ID 1, 57,600 bps), `0x01` keeps the ID, `0x02` the
    /// ID and baud rate. `Err(ACCESS)` with the torque on, `Err(DATA_RANGE)` for another `mode`.
    pub fn factory_reset(&mut self, mode: u8) -> Result<(), u8> {
        if self.torque_enabled() {
            return Err(ACCESS);
        }
        let kept: &[Item] = match mode {
            0xFF => &[],
            0x01 => &[items::ID],
            0x02 => &[items::ID, items::BAUD_RATE],
            _ => return Err(DATA_RANGE),
        };
        let values = kept.iter().map(|item| self.get(item)).collect::<std::vec::Vec<_>>();
        self.mem = factory_memory(self.model);
        kept.iter().zip(values).for_each(|(item, value)| self.set(item, value));
        self.reboot();
        Ok(())
    }

    /// Status Return Level(68): 0 answers Ping only, 1 also Read, 2 everything.
    pub fn status_return_level(&self) -> u8 {
        self.get(&items::STATUS_RETURN_LEVEL) as u8
    }

    /// Return Delay Time(9) in µs (2 µs per unit).
    pub fn return_delay_us(&self) -> u32 {
        self.get(&items::RETURN_DELAY_TIME) as u32 * ct::US_PER_RETURN_DELAY_UNIT
    }

    /// Baud rate from Baud Rate(8), bit/s.
    pub fn baud_bps(&self) -> u32 {
        ct::baud_rate_bps(self.get(&items::BAUD_RATE) as u8).unwrap_or(57_600)
    }

    /// Hardware Error Status(70); the status ERR byte gets [`status_error::ALERT`] while it is nonzero.
    pub fn hardware_error(&self) -> u8 {
        self.get(&items::HARDWARE_ERROR_STATUS) as u8
    }

    /// The status packet's ERR byte for `error` (0 for success): `error` | ALERT when a hardware error is latched.
    pub fn status_byte(&self, error: u8) -> u8 {
        (error & 0x7F) | if self.hardware_error() != 0 { ALERT } else { 0 }
    }

    /// Fault injection (e.g. [`ct::hardware_error::OVERLOAD`] 0x20): latches `bits` in Hardware Error Status and,
    /// when nonzero, turns the torque off as the real shutdown does (until a reboot). 0 clears it.
    pub fn set_hardware_error(&mut self, bits: u8) {
        self.set(&items::HARDWARE_ERROR_STATUS, i32::from(bits));
        if bits != 0 {
            self.set(&items::TORQUE_ENABLE, 0);
            self.current_ma = 0.0;
        }
        self.refresh();
    }

    /// Called by the bus on every instruction addressed to this servo (or broadcast) at `now`: advances to `now`,
    /// then restarts the Bus Watchdog's interval.
    pub fn on_instruction(&mut self, now: Duration) {
        self.advance(now);
        self.last_instruction = self.last_instruction.max(now);
    }

    /// Torque Enable(64) = 1.
    pub fn torque_enabled(&self) -> bool {
        self.get(&items::TORQUE_ENABLE) != 0
    }

    /// Operating Mode(11).
    pub fn operating_mode(&self) -> u8 {
        self.get(&items::OPERATING_MODE) as u8
    }

    fn get(&self, item: &Item) -> i32 {
        let range = usize::from(item.address)..usize::from(item.end());
        self.mem.get(range).and_then(|b| item.decode(b)).unwrap_or(0)
    }

    fn set(&mut self, item: &Item, value: i32) {
        if let Some(dst) = self.mem.get_mut(usize::from(item.address)..usize::from(item.end())) {
            dst.copy_from_slice(&item.encode(value)[..dst.len()]);
        }
    }

    fn getf(&self, item: &Item) -> f64 {
        f64::from(self.get(item))
    }

    fn present_ticks(&self) -> f64 {
        self.q_ticks + f64::from(self.get(&items::HOMING_OFFSET))
    }

    fn state_bits(&self) -> [u64; 5] {
        [self.q_ticks, self.v_ticks_per_s, self.current_ma, self.traj_ticks, self.traj_ticks_per_s].map(f64::to_bits)
    }

    /// The derived RAM values after power-on / reboot, and the output at rest.
    fn boot_ram(&mut self) {
        self.set(&items::GOAL_PWM, self.get(&items::PWM_LIMIT));
        self.set(&items::GOAL_CURRENT, self.get(&items::CURRENT_LIMIT));
        self.v_ticks_per_s = 0.0;
        self.current_ma = 0.0;
        self.sync_goal_to_present();
        self.refresh();
    }

    fn sync_goal_to_present(&mut self) {
        self.traj_ticks = self.present_ticks();
        self.traj_ticks_per_s = 0.0;
        self.set(&items::GOAL_POSITION, round_i32(self.traj_ticks));
    }

    /// The address a byte access really touches: Indirect Data n goes to Indirect Address n.
    fn resolve(&self, address: usize) -> usize {
        let data = usize::from(ct::INDIRECT_DATA_START);
        if !(data..CONTROL_TABLE_SIZE).contains(&address) {
            return address;
        }
        let pointer = usize::from(ct::INDIRECT_ADDRESS_START) + 2 * (address - data);
        let target = match self.mem.get(pointer..pointer + 2) {
            Some(b) => usize::from(u16::from_le_bytes([b[0], b[1]])),
            None => address,
        };
        if (usize::from(ct::RAM_START)..data).contains(&target) { target } else { address }
    }

    fn plan_write(&self, addr: u16, data: &[u8]) -> Result<([u8; CONTROL_TABLE_SIZE], [bool; CONTROL_TABLE_SIZE]), u8> {
        if data.is_empty() {
            return Err(DATA_LENGTH);
        }
        let start = usize::from(addr);
        if start + data.len() > CONTROL_TABLE_SIZE {
            return Err(ACCESS);
        }
        let (mut mem, mut touched) = (self.mem, [false; CONTROL_TABLE_SIZE]);
        for (i, byte) in data.iter().enumerate() {
            let target = self.resolve(start + i);
            if self.model.item_at(target as u16).is_none() {
                return Err(ACCESS);
            }
            mem[target] = *byte;
            touched[target] = true;
        }
        for item in self.model.items {
            let range = usize::from(item.address)..usize::from(item.end());
            let covered = touched[range.clone()].iter().filter(|t| **t).count();
            if covered == 0 {
                continue;
            }
            if item.access == ct::Access::R || (item.area == ct::Area::Eeprom && self.torque_enabled()) {
                return Err(ACCESS);
            }
            if covered < usize::from(item.size) {
                return Err(DATA_LENGTH);
            }
            self.check(item, item.decode(&mem[range]).unwrap_or(0))?;
        }
        Ok((mem, touched))
    }

    fn check(&self, item: &Item, value: i32) -> Result<(), u8> {
        let address = item.address;
        let is_goal = [100, 102, 104, 116].contains(&address);
        if is_goal && self.get(&items::BUS_WATCHDOG) < 0 {
            return Err(DATA_RANGE);
        }
        let beyond = |limit: &Item| value.abs() > self.get(limit);
        let bad = match address {
            11 if !mode::is_valid(value as u8) => DATA_RANGE,
            12 if value == 253 || value == 254 => DATA_RANGE,
            64 if value == 1 && self.hardware_error() != 0 => RESULT_FAIL,
            100 if beyond(&items::PWM_LIMIT) => DATA_LIMIT,
            102 if beyond(&items::CURRENT_LIMIT) => DATA_LIMIT,
            104 if beyond(&items::VELOCITY_LIMIT) => DATA_LIMIT,
            116 if self.operating_mode() == mode::POSITION
                && (value < self.get(&items::MIN_POSITION_LIMIT) || value > self.get(&items::MAX_POSITION_LIMIT)) =>
            {
                DATA_LIMIT
            }
            _ if value < item.min || value > item.max => DATA_RANGE,
            _ => return Ok(()),
        };
        Err(bad)
    }

    fn commit(&mut self, mem: [u8; CONTROL_TABLE_SIZE], touched: &[bool; CONTROL_TABLE_SIZE]) {
        let torque_was_on = self.torque_enabled();
        self.mem = mem;
        if touched[usize::from(items::OPERATING_MODE.address)] {
            for gain in [76, 78, 80, 82, 84, 88, 90] {
                if let Some(item) = self.model.item_at(gain) {
                    self.set(item, item.initial.unwrap_or(0));
                }
            }
            self.set(&items::PROFILE_ACCELERATION, 0);
            self.set(&items::PROFILE_VELOCITY, 0);
            self.set(&items::GOAL_PWM, self.get(&items::PWM_LIMIT));
            self.set(&items::GOAL_CURRENT, self.get(&items::CURRENT_LIMIT));
            self.fold_if_position_mode();
            self.traj_ticks = self.present_ticks();
            self.traj_ticks_per_s = 0.0;
        }
        if !torque_was_on && self.torque_enabled() {
            self.fold_if_position_mode();
            self.sync_goal_to_present();
        }
        self.refresh();
    }

    fn fold_if_position_mode(&mut self) {
        if self.operating_mode() == mode::POSITION {
            self.q_ticks = self.q_ticks.rem_euclid(4096.0);
        }
    }

    /// Stops on Bus Watchdog expiry (see the module docs).
    fn expire_watchdog(&mut self) {
        self.set(&items::BUS_WATCHDOG, -1);
        match self.operating_mode() {
            mode::VELOCITY => self.set(&items::GOAL_VELOCITY, 0),
            mode::CURRENT => self.set(&items::GOAL_CURRENT, 0),
            mode::PWM => self.set(&items::GOAL_PWM, 0),
            _ => {}
        }
        self.sync_goal_to_present();
    }
}

#[cfg(test)]
#[path = "virtual_servo_tests.rs"]
mod tests;
