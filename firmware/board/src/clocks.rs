//! The clock tree: HSI 16 MHz → PLL → 100 MHz SYSCLK, APB2 (USART1, USART6) at 100 MHz, APB1 at 50 MHz.
//!
//! The HSI needs no crystal on the glove's board; it is factory-trimmed to ±1 % at 25 °C, inside the tolerance of
//! both UART links (the receivers sample mid-bit; ROBOTIS allows up to 3 % on the Dynamixel bus), and its error is
//! common to the baud rate of every link, so it never adds to the dividers' error computed in [`crate::baud`].

use crate::pins::Bus;

/// The limits of the STM32F410 (datasheet; embassy-stm32 0.4 `rcc/f247.rs` checks the same).
pub mod limits {
    /// SYSCLK and HCLK, at most.
    pub const SYSCLK_MAX_HZ: u32 = 100_000_000;
    /// PCLK1, at most.
    pub const PCLK1_MAX_HZ: u32 = 50_000_000;
    /// PCLK2, at most.
    pub const PCLK2_MAX_HZ: u32 = 100_000_000;
    /// The PLL's input (after M), inclusive range.
    pub const PLL_INPUT_HZ: (u32, u32) = (1_000_000, 2_000_000);
    /// The PLL's VCO output, inclusive range.
    pub const VCO_HZ: (u32, u32) = (100_000_000, 432_000_000);
}

/// A clock tree: the PLL's source and factors and the bus prescalers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockTree {
    /// The PLL's source frequency (HSI 16 MHz, or an HSE crystal).
    pub source_hz: u32,
    /// PLLM, the input divider (2..=63).
    pub pllm: u32,
    /// PLLN, the VCO multiplier (50..=432).
    pub plln: u32,
    /// PLLP, the system clock divider (2, 4, 6 or 8).
    pub pllp: u32,
    /// The AHB prescaler (1, 2, 4, … 512).
    pub ahb_div: u32,
    /// The APB1 prescaler (1, 2, 4, 8, 16).
    pub apb1_div: u32,
    /// The APB2 prescaler (1, 2, 4, 8, 16).
    pub apb2_div: u32,
}

/// Why a clock tree is not valid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockError {
    /// A factor outside what the register can hold.
    Factor(&'static str),
    /// A frequency outside the chip's limits.
    Limit(&'static str),
}

/// The glove's clock tree: HSI / 8 = 2 MHz, × 100 = 200 MHz VCO, / 2 = 100 MHz; APB1 / 2, APB2 / 1.
pub const CLOCKS: ClockTree =
    ClockTree { source_hz: 16_000_000, pllm: 8, plln: 100, pllp: 2, ahb_div: 1, apb1_div: 2, apb2_div: 1 };

impl ClockTree {
    /// The PLL's VCO frequency.
    pub const fn vco_hz(&self) -> u32 {
        self.source_hz / self.pllm * self.plln
    }

    /// SYSCLK (the PLL's P output).
    pub const fn sysclk_hz(&self) -> u32 {
        self.vco_hz() / self.pllp
    }

    /// HCLK (AHB, the core and DMA).
    pub const fn hclk_hz(&self) -> u32 {
        self.sysclk_hz() / self.ahb_div
    }

    /// A bus's peripheral clock.
    pub const fn pclk_hz(&self, bus: Bus) -> u32 {
        match bus {
            Bus::Apb1 => self.hclk_hz() / self.apb1_div,
            Bus::Apb2 => self.hclk_hz() / self.apb2_div,
        }
    }

    /// The clock of the timers on a bus: twice the bus clock when its prescaler is not 1 (RM0401 §6.2).
    pub const fn timer_clock_hz(&self, bus: Bus) -> u32 {
        let (pclk, div) = match bus {
            Bus::Apb1 => (self.pclk_hz(Bus::Apb1), self.apb1_div),
            Bus::Apb2 => (self.pclk_hz(Bus::Apb2), self.apb2_div),
        };
        if div == 1 { pclk } else { pclk * 2 }
    }

    /// Checks the factors' ranges and every frequency against the chip's limits.
    pub const fn validate(&self) -> Result<(), ClockError> {
        if self.pllm < 2 || self.pllm > 63 || !self.source_hz.is_multiple_of(self.pllm) {
            return Err(ClockError::Factor("PLLM"));
        }
        if self.plln < 50 || self.plln > 432 {
            return Err(ClockError::Factor("PLLN"));
        }
        if !matches!(self.pllp, 2 | 4 | 6 | 8) {
            return Err(ClockError::Factor("PLLP"));
        }
        if !matches!(self.ahb_div, 1 | 2 | 4 | 8 | 16 | 64 | 128 | 256 | 512) {
            return Err(ClockError::Factor("AHB prescaler"));
        }
        if !matches!(self.apb1_div, 1 | 2 | 4 | 8 | 16) || !matches!(self.apb2_div, 1 | 2 | 4 | 8 | 16) {
            return Err(ClockError::Factor("APB prescaler"));
        }
        let input = self.source_hz / self.pllm;
        if input < limits::PLL_INPUT_HZ.0 || input > limits::PLL_INPUT_HZ.1 {
            return Err(ClockError::Limit("PLL input"));
        }
        if self.vco_hz() < limits::VCO_HZ.0 || self.vco_hz() > limits::VCO_HZ.1 {
            return Err(ClockError::Limit("VCO"));
        }
        if self.sysclk_hz() > limits::SYSCLK_MAX_HZ {
            return Err(ClockError::Limit("SYSCLK"));
        }
        if self.pclk_hz(Bus::Apb1) > limits::PCLK1_MAX_HZ {
            return Err(ClockError::Limit("PCLK1"));
        }
        if self.pclk_hz(Bus::Apb2) > limits::PCLK2_MAX_HZ {
            return Err(ClockError::Limit("PCLK2"));
        }
        Ok(())
    }
}

const _: () = assert!(CLOCKS.validate().is_ok(), "the glove's clock tree breaks a limit of the STM32F410");

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_glove_runs_at_100_mhz_with_both_uarts_at_100_mhz() {
        assert_eq!(CLOCKS.validate(), Ok(()));
        assert_eq!((CLOCKS.vco_hz(), CLOCKS.sysclk_hz(), CLOCKS.hclk_hz()), (200_000_000, 100_000_000, 100_000_000));
        assert_eq!(CLOCKS.pclk_hz(Bus::Apb2), 100_000_000);
        assert_eq!(CLOCKS.pclk_hz(Bus::Apb1), 50_000_000);
        // APB1's prescaler is 2, so its timers (the time driver's TIM5) run at 100 MHz.
        assert_eq!(CLOCKS.timer_clock_hz(Bus::Apb1), 100_000_000);
        assert_eq!(CLOCKS.timer_clock_hz(Bus::Apb2), 100_000_000);
    }

    #[test]
    fn trees_beyond_the_limits_are_refused() {
        let bad = [
            (ClockTree { apb1_div: 1, ..CLOCKS }, ClockError::Limit("PCLK1")),
            (ClockTree { plln: 104, ..CLOCKS }, ClockError::Limit("SYSCLK")),
            (ClockTree { pllm: 4, ..CLOCKS }, ClockError::Limit("PLL input")),
            (ClockTree { pllm: 16, plln: 90, pllp: 2, ..CLOCKS }, ClockError::Limit("VCO")),
            (ClockTree { pllp: 3, ..CLOCKS }, ClockError::Factor("PLLP")),
            (ClockTree { apb2_div: 3, ..CLOCKS }, ClockError::Factor("APB prescaler")),
        ];
        for (tree, err) in bad {
            assert_eq!(tree.validate(), Err(err), "{tree:?}");
        }
        // An 8 MHz crystal works with M = 4.
        let hse = ClockTree { source_hz: 8_000_000, pllm: 4, ..CLOCKS };
        assert_eq!((hse.validate(), hse.sysclk_hz()), (Ok(()), 100_000_000));
    }
}
