//! The DEX-Mouse glove board, an STM32F410C8 (64 KB flash, 32 KB RAM, LQFP48): every number the board crate
//! (`firmware/stm32f410/`) configures the chip with, as data, with the arithmetic that checks it.
//!
//! The board crate is thin: it wires embassy-stm32's drivers to the pins and DMA streams named here, with the
//! clock tree, baud rates, watchdog timeout and loop rate computed here, and `const` assertions tie its choices to
//! these tables. Everything here is plain `no_std` data and `const fn`s, tested on the host.
//!
//! # Layout
//! - [`pins`]: which peripheral is on which pin and DMA stream, and the chip's options to choose from.
//! - [`clocks`]: the clock tree (HSI, PLL to 100 MHz, APB2 at 100 MHz for both UARTs).
//! - [`baud`]: the USART's baud-rate divider and its error.
//! - [`watchdog`]: the independent watchdog's prescaler, reload and timeout spread.
//! - [`config`]: the build-time configuration (loop rate, host link rate), the time driver's tick, the link's
//!   capacity.
#![no_std]

pub mod baud;
pub mod clocks;
pub mod config;
pub mod pins;
pub mod watchdog;
