//! The simulated RH56's register bank and fingers: what `dexmouse sim-inspire` serves over Modbus. Pure: time is
//! an input ([`SimInspire::step`]), requests are register reads and writes.
//!
//! Each actuator slews its measured angle toward ANGLE_SET at SPEED_SET (1000 = the whole range in
//! [`FULL_TRAVEL_S`] s, ASSUMED). Closing is toward 0. An object may stand in an actuator's way at a register
//! value: closing past it, the actuator stops there and pushes with a force that grows with how far the target
//! lies beyond the object, capped at FORCE_SET (the hand's own force limit): so force feedback works through it.

use std::time::Duration;

use crate::registers::{ACTUATORS, FULL_SCALE, pack_bytes, reg};

/// Seconds for the whole range at SPEED_SET 1000 (ASSUMED).
pub const FULL_TRAVEL_S: f32 = 0.5;
/// FORCE_ACT units per register unit of target beyond the object.
pub const STIFFNESS: f32 = 4.0;

/// A request the hand refuses, as Modbus says it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// A register outside the map (Modbus exception 2).
    #[error("illegal data address")]
    Address,
    /// A value out of range (Modbus exception 3).
    #[error("illegal data value")]
    Value,
}

/// The simulated hand.
#[derive(Debug, Clone, PartialEq)]
pub struct SimInspire {
    id: u16,
    angle_set: [u16; ACTUATORS],
    force_set: [u16; ACTUATORS],
    speed_set: [u16; ACTUATORS],
    /// Measured angles, register units (fractional while moving).
    angle: [f32; ACTUATORS],
    force: [i16; ACTUATORS],
    error: [u8; ACTUATORS],
    /// Where an object blocks each actuator's closing, register units.
    object_at: [Option<f32>; ACTUATORS],
    last: Option<Duration>,
}

impl SimInspire {
    /// A hand at Modbus id `id`, open (1000), with objects at `object_at` (register units; `None`: free).
    pub fn new(id: u8, object_at: [Option<u16>; ACTUATORS]) -> Self {
        Self {
            id: u16::from(id),
            angle_set: [FULL_SCALE; ACTUATORS],
            force_set: [FULL_SCALE; ACTUATORS],
            speed_set: [FULL_SCALE; ACTUATORS],
            angle: [f32::from(FULL_SCALE); ACTUATORS],
            force: [0; ACTUATORS],
            error: [0; ACTUATORS],
            object_at: object_at.map(|o| o.map(f32::from)),
            last: None,
        }
    }

    /// Raises error bits on one actuator (a fault to test with).
    pub fn inject_error(&mut self, actuator: usize, bits: u8) {
        if let Some(e) = self.error.get_mut(actuator) {
            *e |= bits;
        }
    }

    /// The measured angles now, register units.
    pub fn angles(&self) -> [u16; ACTUATORS] {
        self.angle.map(|a| a.round() as u16)
    }

    /// The measured forces now.
    pub fn forces(&self) -> [i16; ACTUATORS] {
        self.force
    }

    /// Moves the fingers to time `now` (time since the simulation started).
    pub fn step(&mut self, now: Duration) {
        let dt = self.last.map_or(0.0, |l| now.saturating_sub(l).as_secs_f32());
        self.last = Some(self.last.map_or(now, |l| l.max(now)));
        for k in 0..ACTUATORS {
            let target = f32::from(self.angle_set[k]);
            // The object: closing (toward 0) stops at it, from above.
            let stop = match self.object_at[k] {
                Some(o) if self.angle[k] >= o && target < o => o,
                _ => target,
            };
            let rate = f32::from(self.speed_set[k]) / FULL_TRAVEL_S; // units per second
            let step = rate * dt;
            let d = stop - self.angle[k];
            self.angle[k] += d.clamp(-step, step);
            let at_object = self.object_at[k].is_some_and(|o| (self.angle[k] - o).abs() < 0.5 && target < o);
            self.force[k] = if at_object {
                let o = self.object_at[k].unwrap_or(0.0);
                (STIFFNESS * (o - target)).min(f32::from(self.force_set[k])) as i16
            } else {
                0
            };
        }
    }

    /// Registers `addr..addr + count`, as a Modbus read of holding registers.
    pub fn read(&self, addr: u16, count: u16) -> Result<Vec<u16>, Refusal> {
        (0..count).map(|i| self.register(addr.checked_add(i).ok_or(Refusal::Address)?)).collect()
    }

    fn register(&self, addr: u16) -> Result<u16, Refusal> {
        let block = |start: u16, values: &[u16]| -> Option<u16> {
            addr.checked_sub(start).and_then(|i| values.get(usize::from(i)).copied())
        };
        let angles = self.angles();
        let forces = self.force.map(|f| f as u16);
        let temps = [30u8; ACTUATORS];
        let status = self.status();
        let found = if addr == reg::ID {
            Some(self.id)
        } else if addr == reg::CLEAR_ERROR {
            Some(0)
        } else {
            block(reg::ANGLE_SET, &self.angle_set)
                .or_else(|| block(reg::FORCE_SET, &self.force_set))
                .or_else(|| block(reg::SPEED_SET, &self.speed_set))
                .or_else(|| block(reg::ANGLE_ACT, &angles))
                .or_else(|| block(reg::FORCE_ACT, &forces))
                .or_else(|| block(reg::CURRENT, &forces.map(|f| (f as i16).unsigned_abs() / 2)))
                .or_else(|| block(reg::ERROR, &pack_bytes(self.error)))
                .or_else(|| block(reg::STATUS, &pack_bytes(status)))
                .or_else(|| block(reg::TEMP, &pack_bytes(temps)))
        };
        found.ok_or(Refusal::Address)
    }

    /// Per actuator, as the hand reports it: 0 moving, 1 at its target, 2 stopped by force (ASSUMED codes).
    fn status(&self) -> [u8; ACTUATORS] {
        std::array::from_fn(|k| {
            if self.force[k] != 0 {
                2
            } else if (self.angle[k] - f32::from(self.angle_set[k])).abs() < 0.5 {
                1
            } else {
                0
            }
        })
    }

    /// Writes `values` from `addr`, as a Modbus write of multiple registers (all or nothing).
    pub fn write(&mut self, addr: u16, values: &[u16]) -> Result<(), Refusal> {
        let n = values.len() as u16;
        if addr == reg::CLEAR_ERROR && n == 1 {
            if values[0] == 1 {
                self.error = [0; ACTUATORS];
            }
            return Ok(());
        }
        let target = [reg::ANGLE_SET, reg::FORCE_SET, reg::SPEED_SET]
            .into_iter()
            .find(|&b| addr >= b && addr + n <= b + ACTUATORS as u16)
            .ok_or(Refusal::Address)?;
        // 0..=1000, or −1 (0xffff): leave the actuator's value as it is.
        if values.iter().any(|&v| v > FULL_SCALE && v != u16::MAX) {
            return Err(Refusal::Value);
        }
        let block = match target {
            reg::ANGLE_SET => &mut self.angle_set,
            reg::FORCE_SET => &mut self.force_set,
            _ => &mut self.speed_set,
        };
        for (i, &v) in values.iter().enumerate() {
            if v != u16::MAX {
                block[usize::from(addr - target) + i] = v;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn fingers_slew_at_their_speed_and_stop_on_the_object_pushing_up_to_the_force_limit() {
        let mut h = SimInspire::new(1, [None, None, None, Some(600), None, None]);
        h.step(Duration::ZERO);
        // Close everything at half speed: 1000 units a second (the whole range in 0.5 s at full speed).
        h.write(reg::SPEED_SET, &[500; 6]).unwrap();
        h.write(reg::ANGLE_SET, &[0; 6]).unwrap();
        h.step(100 * MS);
        assert_eq!(h.angles(), [900; 6]);
        h.step(550 * MS);
        assert_eq!(h.angles(), [450, 450, 450, 600, 450, 450]);
        // The index (actuator 3) stands on its object, pushing 4 units of force per unit of target beyond it,
        // capped at FORCE_SET (1000 at start).
        assert_eq!(h.forces(), [0, 0, 0, 1000, 0, 0]);
        h.write(reg::FORCE_SET + 3, &[300]).unwrap();
        h.step(551 * MS);
        assert_eq!(h.forces()[3], 300);
        // A target just past the object pushes a little; opening leaves it.
        h.write(reg::ANGLE_SET + 3, &[550]).unwrap();
        h.step(552 * MS);
        assert_eq!(h.forces()[3], 200);
        h.write(reg::ANGLE_SET + 3, &[900]).unwrap();
        h.step(602 * MS);
        assert_eq!((h.angles()[3], h.forces()[3]), (650, 0));
        // Time that goes backwards moves nothing.
        h.step(500 * MS);
        assert_eq!(h.angles()[3], 650);
    }

    #[test]
    fn registers_read_and_write_as_the_map_says_and_bad_requests_are_refused() {
        let mut h = SimInspire::new(7, [None; 6]);
        h.step(Duration::ZERO);
        assert_eq!(h.read(reg::ID, 1), Ok(vec![7]));
        assert_eq!(h.read(reg::ANGLE_ACT, 6), Ok(vec![1000; 6]));
        // −1 leaves an actuator as it is.
        h.write(reg::ANGLE_SET, &[100, u16::MAX, 300, 400, 500, 600]).unwrap();
        assert_eq!(h.read(reg::ANGLE_SET, 6), Ok(vec![100, 1000, 300, 400, 500, 600]));
        assert_eq!(h.write(reg::ANGLE_SET, &[1001]), Err(Refusal::Value));
        assert_eq!(h.write(reg::ANGLE_SET + 4, &[0, 0, 0]), Err(Refusal::Address), "past the block's end");
        assert_eq!(h.write(reg::ANGLE_ACT, &[0]), Err(Refusal::Address), "measured values are read-only");
        assert_eq!(h.read(reg::ANGLE_ACT + 5, 2), Err(Refusal::Address), "a read that leaves the block");
        assert_eq!(h.read(u16::MAX, 2), Err(Refusal::Address));
        // Error bytes, two to a register, and clearing them.
        h.inject_error(3, 0x04);
        assert_eq!(h.read(reg::ERROR, 3), Ok(vec![0, 0x0400, 0]));
        h.write(reg::CLEAR_ERROR, &[1]).unwrap();
        assert_eq!(h.read(reg::ERROR, 3), Ok(vec![0, 0, 0]));
    }
}
