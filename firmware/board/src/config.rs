//! The board's build-time configuration and the timing it implies: loop rate, link rates, the time driver's tick,
//! and whether the host link can carry the loop's frames.
//!
//! Two environment variables, read when the firmware is built, configure it (a bad value fails the build):
//!
//! | variable | default | range |
//! |---|---|---|
//! | `DEXMOUSE_LOOP_RATE_HZ` | 100 | 100–1000; the host link must carry it (see [`link_fits`]) |
//! | `DEXMOUSE_HOST_BAUD` | 1000000 | a rate that divides 100 MHz: 1000000, 2000000, 2500000, 4000000, … |
//!
//! The edge agent's `--baud` must match `DEXMOUSE_HOST_BAUD`.

use crate::baud::UsartDivider;
use crate::clocks::CLOCKS;
use crate::pins::{Bus, HOST_LINK, SERVO_BUS};

/// The servo bus's rate: 4 Mbit/s (XL330 Baud Rate value 6).
pub const SERVO_BUS_BAUD_HZ: u32 = 4_000_000;
/// The slowest loop rate the board runs at: its watchdogs (IWDG, the servos' Bus Watchdog) are set for it.
pub const MIN_LOOP_RATE_HZ: u16 = 100;
/// The fastest loop rate (the firmware core's limit).
pub const MAX_LOOP_RATE_HZ: u16 = 1000;
/// The time driver's tick (embassy-time `tick-hz-1_000_000`): the loop's clock counts microseconds.
pub const TICK_HZ: u32 = 1_000_000;

/// The longest state frame on the wire in operation, in bytes (COBS and CRC included): postcard's varints grow with
/// the values, and this holds while counters and the clock stay within 2^28 cycles and 2^42 µs (three days at
/// 1 kHz), positions within the actuators' ±256 turns, and currents within the XL330's. A test checks it.
pub const STATE_FRAME_BYTES: u32 = 112;
/// The longest feedback frame from the host in operation, in bytes, with the same bounds.
pub const FEEDBACK_FRAME_BYTES: u32 = 36;
/// The share of the host link's capacity the loop may use, in percent: the link is half-duplex, the host's
/// feedback needs the rest, and a frame must never wait for the previous one.
pub const LINK_BUDGET_PERCENT: u32 = 80;

/// Parses a decimal number for the build configuration; `None` unless it is all digits and fits a `u32`.
pub const fn parse_u32(text: &str) -> Option<u32> {
    let bytes = text.as_bytes();
    if bytes.is_empty() {
        return None;
    }
    let mut value: u64 = 0;
    let mut i = 0;
    while i < bytes.len() {
        if !bytes[i].is_ascii_digit() {
            return None;
        }
        value = value * 10 + (bytes[i] - b'0') as u64;
        if value > u32::MAX as u64 {
            return None;
        }
        i += 1;
    }
    Some(value as u32)
}

/// The loop rate from the value of `DEXMOUSE_LOOP_RATE_HZ` (`None`: the default, 100 Hz); `None` if out of range.
pub const fn loop_rate_hz(env: Option<&str>) -> Option<u16> {
    let rate = match env {
        None => return Some(100),
        Some(text) => match parse_u32(text) {
            Some(r) => r,
            None => return None,
        },
    };
    if rate < MIN_LOOP_RATE_HZ as u32 || rate > MAX_LOOP_RATE_HZ as u32 {
        return None;
    }
    Some(rate as u16)
}

/// The host link's rate from the value of `DEXMOUSE_HOST_BAUD` (`None`: the default, 1 Mbit/s, the edge agent's
/// default); `None` unless USART1 makes it exactly.
pub const fn host_baud_hz(env: Option<&str>) -> Option<u32> {
    let baud = match env {
        None => return Some(1_000_000),
        Some(text) => match parse_u32(text) {
            Some(b) => b,
            None => return None,
        },
    };
    match UsartDivider::new(CLOCKS.pclk_hz(HOST_LINK.usart.bus()), baud) {
        Ok(d) if d.error_ppm(baud) == 0 => Some(baud),
        _ => None,
    }
}

/// Whether a loop at `rate_hz` fits the host link at `baud_hz`: one state frame and one feedback frame per cycle
/// (10 bits a byte) within [`LINK_BUDGET_PERCENT`] of the link.
pub const fn link_fits(rate_hz: u16, baud_hz: u32) -> bool {
    let bits_per_s = rate_hz as u64 * (STATE_FRAME_BYTES + FEEDBACK_FRAME_BYTES) as u64 * 10;
    bits_per_s * 100 <= baud_hz as u64 * LINK_BUDGET_PERCENT as u64
}

/// The time driver's prescaler for [`TICK_HZ`] from a timer clock, if it divides exactly (embassy-stm32 0.4's
/// time driver writes `timer_clock / tick − 1` into PSC and would run slow or fast otherwise).
pub const fn tick_prescaler(timer_clock_hz: u32) -> Option<u16> {
    if !timer_clock_hz.is_multiple_of(TICK_HZ) || timer_clock_hz / TICK_HZ == 0 || timer_clock_hz / TICK_HZ > 0x1_0000 {
        return None;
    }
    Some((timer_clock_hz / TICK_HZ - 1) as u16)
}

/// The loop rate this firmware is built for.
pub const LOOP_RATE_HZ: u16 = match loop_rate_hz(option_env!("DEXMOUSE_LOOP_RATE_HZ")) {
    Some(r) => r,
    None => panic!("DEXMOUSE_LOOP_RATE_HZ must be a whole number from 100 to 1000"),
};

/// The host link's rate this firmware is built for.
pub const HOST_BAUD_HZ: u32 = match host_baud_hz(option_env!("DEXMOUSE_HOST_BAUD")) {
    Some(b) => b,
    None => panic!("DEXMOUSE_HOST_BAUD must be a rate that divides 100 MHz exactly, e.g. 1000000 or 2000000"),
};

/// The time driver's timer (TIM5, 32-bit, on APB1) runs at 100 MHz: prescaler 99 for 1 MHz.
pub const TIME_DRIVER_PRESCALER: u16 = match tick_prescaler(CLOCKS.timer_clock_hz(Bus::Apb1)) {
    Some(p) => p,
    None => panic!("the time driver's timer clock is not a whole multiple of its tick"),
};

const _: () = assert!(
    link_fits(LOOP_RATE_HZ, HOST_BAUD_HZ),
    "the host link is too slow for this loop rate: raise DEXMOUSE_HOST_BAUD (and the edge's --baud)"
);
const _: () = assert!(
    match UsartDivider::new(CLOCKS.pclk_hz(SERVO_BUS.usart.bus()), SERVO_BUS_BAUD_HZ) {
        Ok(d) => d.error_ppm(SERVO_BUS_BAUD_HZ) == 0,
        Err(_) => false,
    },
    "the servo bus's USART cannot make 4 Mbit/s exactly"
);

#[cfg(test)]
mod tests {
    use dexmouse_protocol::frame::{MAX_FRAME, encode_message};
    use dexmouse_protocol::link::{
        EncoderStatus, FeedbackFlags, ForceFeedback, GloveMessage, GloveState, HostMessage, LoopTiming,
    };

    use super::*;

    #[test]
    fn defaults_are_100_hz_and_1_mbps() {
        assert_eq!((loop_rate_hz(None), host_baud_hz(None)), (Some(100), Some(1_000_000)));
        assert_eq!((LOOP_RATE_HZ, HOST_BAUD_HZ), (100, 1_000_000), "the build's configuration (none set in CI)");
    }

    #[test]
    fn the_build_configuration_is_checked() {
        assert_eq!(loop_rate_hz(Some("1000")), Some(1000));
        assert_eq!(loop_rate_hz(Some("250")), Some(250));
        for bad in ["", "99", "1001", "1e3", "-100", " 100", "99999999999"] {
            assert_eq!(loop_rate_hz(Some(bad)), None, "{bad:?}");
        }
        assert_eq!(host_baud_hz(Some("2000000")), Some(2_000_000));
        assert_eq!(host_baud_hz(Some("3000000")), None, "100 MHz / 3 Mbit/s is not whole");
        assert_eq!(host_baud_hz(Some("921600")), None);
        assert_eq!(host_baud_hz(Some("fast")), None);
    }

    #[test]
    fn the_host_link_carries_100_hz_at_1_mbps_and_1_khz_needs_2_mbps() {
        assert!(link_fits(100, 1_000_000));
        assert!(link_fits(500, 1_000_000));
        assert!(!link_fits(1000, 1_000_000));
        assert!(link_fits(1000, 2_000_000));
    }

    #[test]
    fn the_frame_size_bounds_hold_in_operation() {
        // The largest values within the bounds of STATE_FRAME_BYTES: 2^28 cycles, 2^42 µs, ±256 turns (±2^20
        // ticks), ±2^20 ticks/s, the XL330's current range.
        let turns = -(1 << 20);
        let state = GloveState {
            seq: (1 << 28) - 1,
            glove_time_us: (1 << 42) - 1,
            position_ticks: [turns; 5],
            velocity_ticks_per_s: [turns; 5],
            current_ma: [-1750; 5],
            goal_current_ma: [1750; 5],
            penetration_ticks: [turns; 5],
            thumb_abduction_raw_ticks: 4095,
            thumb_abduction_ticks: -1.0e6,
            feedback_seq: (1 << 28) - 1,
            feedback: FeedbackFlags { engaged_mask: 0x1F, stale: true },
            encoder: EncoderStatus {
                magnet_missing: true,
                magnet_too_weak: true,
                magnet_too_strong: true,
                read_failed: true,
            },
            timing: LoopTiming {
                period_jitter_max_us: 16_383,
                period_jitter_rms_us: 16_383,
                busy_max_us: (1 << 21) - 1,
                overruns: (1 << 28) - 1,
            },
        };
        let mut buf = [0u8; MAX_FRAME];
        let n = encode_message(&GloveMessage::State(state), &mut buf).unwrap();
        assert!(n as u32 <= STATE_FRAME_BYTES, "{n} bytes");
        let fb = ForceFeedback { seq: (1 << 28) - 1, glove_seq: (1 << 28) - 1, robot_position_ticks: [Some(turns); 5] };
        let n = encode_message(&HostMessage::Feedback(fb), &mut buf).unwrap();
        assert!(n as u32 <= FEEDBACK_FRAME_BYTES, "{n} bytes");
    }

    #[test]
    fn the_time_driver_ticks_microseconds_exactly() {
        assert_eq!(TIME_DRIVER_PRESCALER, 99);
        assert_eq!(tick_prescaler(16_000_000), Some(15));
        assert_eq!(tick_prescaler(16_500_000), None);
        assert_eq!(tick_prescaler(0), None);
        // Every loop rate the board accepts has its period within 1 µs of the exact one (the core's schedule
        // keeps the mean exact too).
        for rate in MIN_LOOP_RATE_HZ..=MAX_LOOP_RATE_HZ {
            let ticks = TICK_HZ / u32::from(rate);
            assert!(ticks >= 1_000 && TICK_HZ - ticks * u32::from(rate) < u32::from(rate));
        }
    }
}
