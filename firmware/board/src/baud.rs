//! The USART's baud-rate divider (RM0401 §19.3.4), computed as embassy-stm32 0.4 computes it.
//!
//! The STM32F410's USART (metapac "usart v2") divides its kernel clock by `USARTDIV`, in sixteenths with 16×
//! oversampling and in eighths with 8× (OVER8). Either way the bit time is a whole number `n` of kernel clocks:
//! `baud = f_ck / n`, with `n = round(f_ck / baud)`, `n ≥ 16` for 16× oversampling and `8 ≤ n < 16` for 8×.
//! embassy picks 16× whenever `n ≥ 16`. So a rate is exact if and only if it divides the kernel clock: 4 Mbit/s on
//! APB2 at 100 MHz is `n = 25`, exact; on APB1 at 50 MHz it would be `n = round(12.5) = 13` (8×), 3.85 Mbit/s,
//! 3.8 % off, beyond what the XL330s accept.

/// The USART's oversampling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Oversampling {
    /// 16 samples per bit (OVER8 = 0).
    By16,
    /// 8 samples per bit (OVER8 = 1): more speed, less tolerance to clock error.
    By8,
}

/// The divider for one baud rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UsartDivider {
    /// The oversampling used.
    pub oversampling: Oversampling,
    /// Kernel clocks per bit, `n`.
    pub clocks_per_bit: u32,
    /// The BRR register's value.
    pub brr: u16,
    /// The kernel clock.
    pub kernel_hz: u32,
}

/// A baud rate the USART cannot make from its kernel clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaudError {
    /// Fewer than 8 kernel clocks per bit.
    TooHigh,
    /// More than 65,535 kernel clocks per bit, or a rate of 0.
    TooLow,
}

impl UsartDivider {
    /// The divider for `baud_hz` from a kernel clock of `kernel_hz`.
    pub const fn new(kernel_hz: u32, baud_hz: u32) -> Result<Self, BaudError> {
        if baud_hz == 0 {
            return Err(BaudError::TooLow);
        }
        let n = (kernel_hz as u64 + baud_hz as u64 / 2) / baud_hz as u64;
        if n < 8 {
            return Err(BaudError::TooHigh);
        }
        if n > 0xFFFF {
            return Err(BaudError::TooLow);
        }
        let n = n as u32;
        let (oversampling, brr) = if n < 16 {
            // USARTDIV = n / 8: mantissa n >> 3 in BRR[15:4], fraction n & 7 in BRR[2:0] (BRR[3] stays 0).
            (Oversampling::By8, ((n << 1) & !0xF) | (n & 0x7))
        } else {
            (Oversampling::By16, n)
        };
        Ok(Self { oversampling, clocks_per_bit: n, brr: brr as u16, kernel_hz })
    }

    /// The rate it actually makes, in bit/s (rounded down).
    pub const fn actual_baud_hz(&self) -> u32 {
        self.kernel_hz / self.clocks_per_bit
    }

    /// How far the actual rate is from `baud_hz`, in parts per million (positive: faster).
    pub const fn error_ppm(&self, baud_hz: u32) -> i64 {
        let actual_micro = self.kernel_hz as i64 * 1_000_000 / self.clocks_per_bit as i64;
        (actual_micro - baud_hz as i64 * 1_000_000) / baud_hz as i64
    }
}

/// The largest divider error a link of the glove accepts, in ppm (1 %). The HSI's own error (±1 % at 25 °C) comes
/// on top, as does the other end's.
pub const MAX_ERROR_PPM: i64 = 10_000;

/// The error of `baud_hz` from `kernel_hz` in ppm, if the USART can make it at all.
pub const fn error_ppm(kernel_hz: u32, baud_hz: u32) -> Option<i64> {
    match UsartDivider::new(kernel_hz, baud_hz) {
        Ok(d) => Some(d.error_ppm(baud_hz)),
        Err(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clocks::CLOCKS;
    use crate::pins::Bus;

    const APB2: u32 = CLOCKS.pclk_hz(Bus::Apb2);
    const APB1: u32 = CLOCKS.pclk_hz(Bus::Apb1);

    #[test]
    fn four_mbps_is_exact_on_apb2() {
        let d = UsartDivider::new(APB2, 4_000_000).unwrap();
        assert_eq!((d.oversampling, d.clocks_per_bit, d.brr), (Oversampling::By16, 25, 25));
        assert_eq!((d.actual_baud_hz(), d.error_ppm(4_000_000)), (4_000_000, 0));
        // BRR = 25: USARTDIV 1 + 9/16.
        assert_eq!((d.brr >> 4, d.brr & 0xF), (1, 9));
    }

    #[test]
    fn the_host_link_rates_are_exact() {
        for baud in [1_000_000, 2_000_000, 2_500_000, 4_000_000, 5_000_000] {
            assert_eq!(error_ppm(APB2, baud), Some(0), "{baud}");
        }
    }

    #[test]
    fn the_factory_default_57600_is_close() {
        // 100 MHz / 57,600 = 1736.1 → 1736: 57,603.7 bit/s, +64 ppm.
        let d = UsartDivider::new(APB2, 57_600).unwrap();
        assert_eq!((d.clocks_per_bit, d.actual_baud_hz()), (1736, 57_603));
        assert_eq!(d.error_ppm(57_600), 64);
        assert!(d.error_ppm(57_600).abs() < MAX_ERROR_PPM);
    }

    #[test]
    fn four_mbps_on_apb1_would_be_off_by_four_percent_so_the_servo_bus_is_on_apb2() {
        // 50 MHz / 4 Mbit/s = 12.5 clocks per bit, rounded (as embassy rounds) to 13: 3.85 Mbit/s.
        let d = UsartDivider::new(APB1, 4_000_000).unwrap();
        assert_eq!((d.oversampling, d.clocks_per_bit), (Oversampling::By8, 13));
        // OVER8: USARTDIV = 13 / 8 = 1 + 5/8: mantissa 1, fraction 5 in BRR[2:0].
        assert_eq!(d.brr, 0x15);
        assert_eq!(d.error_ppm(4_000_000), -38_461);
        assert!(d.error_ppm(4_000_000).abs() > MAX_ERROR_PPM);
        // 3 Mbit/s is 1 % off even on APB2: 33 clocks per bit.
        assert_eq!(error_ppm(APB2, 3_000_000), Some(10_101));
    }

    #[test]
    fn impossible_rates_are_refused() {
        assert_eq!(UsartDivider::new(APB2, 20_000_000), Err(BaudError::TooHigh));
        assert_eq!(UsartDivider::new(APB2, 1_000), Err(BaudError::TooLow));
        assert_eq!(UsartDivider::new(APB2, 0), Err(BaudError::TooLow));
        assert_eq!(UsartDivider::new(APB2, 12_500_000).map(|d| d.oversampling), Ok(Oversampling::By8));
    }
}
