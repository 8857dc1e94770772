//! The AS5600 magnetic encoder on the thumb's abduction: its registers, and what its readings mean for the glove.
//!
//! Each cycle the board reads two registers over I²C: STATUS (0x0B: MD magnet detected, ML too weak, MH too strong)
//! and RAW ANGLE (0x0C high nibble, 0x0D low byte: 12 bits, 0–4095 for one turn). [`reading`] turns the two
//! results, each present or failed, into the angle and the [`EncoderStatus`] reported in the state frame.
//! [`crate::GloveCore`] filters the angle only while it is valid (a magnet is there and the read succeeded) and
//! holds the last good value otherwise.
//!
//! The two registers are read with two transactions rather than one burst from 0x0B: the AS5600 treats its angle
//! registers specially when the address pointer reaches them, and two short reads take ~0.2 ms at 400 kHz.

use dexmouse_protocol::link::EncoderStatus;

/// The AS5600's 7-bit I²C address.
pub const I2C_ADDRESS: u8 = 0x36;
/// The STATUS register.
pub const REG_STATUS: u8 = 0x0B;
/// The RAW ANGLE register's high byte (its low byte follows at 0x0D).
pub const REG_RAW_ANGLE: u8 = 0x0C;
/// STATUS bit MH: AGC minimum gain overflow, the magnet is too strong.
pub const STATUS_MH: u8 = 0x08;
/// STATUS bit ML: AGC maximum gain overflow, the magnet is too weak.
pub const STATUS_ML: u8 = 0x10;
/// STATUS bit MD: a magnet is detected.
pub const STATUS_MD: u8 = 0x20;
/// The I²C bus rate the board runs the encoder at.
pub const I2C_FREQUENCY_HZ: u32 = 400_000;

/// The magnet's state from the STATUS register (bits outside MD, ML, MH are ignored).
pub const fn status_from_register(status: u8) -> EncoderStatus {
    EncoderStatus {
        magnet_missing: status & STATUS_MD == 0,
        magnet_too_weak: status & STATUS_ML != 0,
        magnet_too_strong: status & STATUS_MH != 0,
        read_failed: false,
    }
}

/// The 12-bit angle from the RAW ANGLE register pair `[0x0C, 0x0D]` (the high byte's upper nibble is ignored).
pub const fn raw_angle_ticks(bytes: [u8; 2]) -> u16 {
    (((bytes[0] & 0x0F) as u16) << 8) | bytes[1] as u16
}

/// One cycle's encoder reading: the status register and the raw angle, each `None` if its read failed.
///
/// Returns the status to report and the angle to use, if any. A failed read of either register sets
/// [`EncoderStatus::read_failed`] (the magnet flags then come from the status register if it was read, else they
/// are clear: unknown is not reported as a fault of the magnet).
pub const fn reading(status: Option<u8>, raw_angle: Option<[u8; 2]>) -> (EncoderStatus, Option<u16>) {
    let mut s = match status {
        Some(reg) => status_from_register(reg),
        None => {
            EncoderStatus { magnet_missing: false, magnet_too_weak: false, magnet_too_strong: false, read_failed: true }
        }
    };
    let angle = match raw_angle {
        Some(bytes) => Some(raw_angle_ticks(bytes)),
        None => {
            s.read_failed = true;
            None
        }
    };
    (s, angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_bits_map_onto_the_flags() {
        // A magnet in range: MD only.
        assert!(status_from_register(STATUS_MD).is_healthy());
        assert_eq!(status_from_register(0), EncoderStatus { magnet_missing: true, ..Default::default() });
        let weak = status_from_register(STATUS_MD | STATUS_ML);
        assert_eq!((weak.magnet_too_weak, weak.magnet_too_strong, weak.magnet_missing), (true, false, false));
        assert!(weak.angle_valid() && !weak.is_healthy());
        let strong = status_from_register(STATUS_MD | STATUS_MH);
        assert_eq!((strong.magnet_too_weak, strong.magnet_too_strong), (false, true));
        // The other bits are reserved.
        assert_eq!(status_from_register(0xC7 | STATUS_MD), status_from_register(STATUS_MD));
    }

    #[test]
    fn raw_angle_is_twelve_bits() {
        assert_eq!(raw_angle_ticks([0x0F, 0xFF]), 4095);
        assert_eq!(raw_angle_ticks([0x08, 0x00]), 2048);
        assert_eq!(raw_angle_ticks([0xF1, 0x02]), 0x102, "the high nibble of 0x0C is not part of the angle");
    }

    #[test]
    fn failed_reads_are_reported_and_give_no_angle() {
        assert_eq!(reading(Some(STATUS_MD), Some([0x01, 0x00])), (EncoderStatus::default(), Some(256)));
        let (s, angle) = reading(None, Some([0x01, 0x00]));
        assert_eq!((s.read_failed, s.magnet_missing, angle), (true, false, Some(256)));
        assert!(!s.angle_valid());
        let (s, angle) = reading(Some(0), None);
        assert_eq!((s.read_failed, s.magnet_missing, angle), (true, true, None));
    }
}
