//! Which peripheral is on which pin and DMA stream, and the chip's options to choose from.
//!
//! The option tables are transcribed from `stm32-metapac` 18.0.0 (`src/chips/metadata_0182.rs`, the STM32F410
//! family's metadata, the same data embassy-stm32 0.4 checks its pin and DMA traits against at compile time) and
//! agree with RM0401 (the DMA request mapping) and the STM32F410 datasheet (the alternate functions). The tests
//! check that every assignment is one of the chip's options, that no pin is used twice (nor the SWD pins), and that
//! no DMA stream is shared.

/// A GPIO port.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Port {
    /// GPIOA.
    A,
    /// GPIOB.
    B,
    /// GPIOC.
    C,
    /// GPIOH.
    H,
}

/// A pin: port and number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pin {
    /// The port.
    pub port: Port,
    /// The pin number, 0..=15.
    pub number: u8,
}

impl Pin {
    /// `P<port><number>`.
    pub const fn new(port: Port, number: u8) -> Self {
        Self { port, number }
    }

    /// Equality usable in `const` assertions (the board crate ties its pin choices to these tables with them).
    pub const fn is(self, other: Pin) -> bool {
        self.port as u8 == other.port as u8 && self.number == other.number
    }
}

impl core::fmt::Display for Pin {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "P{:?}{}", self.port, self.number)
    }
}

/// The pins named in this crate.
#[allow(missing_docs)]
pub mod pin {
    use super::{Pin, Port};
    pub const PA2: Pin = Pin::new(Port::A, 2);
    pub const PA3: Pin = Pin::new(Port::A, 3);
    pub const PA9: Pin = Pin::new(Port::A, 9);
    pub const PA10: Pin = Pin::new(Port::A, 10);
    pub const PA11: Pin = Pin::new(Port::A, 11);
    pub const PA12: Pin = Pin::new(Port::A, 12);
    pub const PA13: Pin = Pin::new(Port::A, 13);
    pub const PA14: Pin = Pin::new(Port::A, 14);
    pub const PA15: Pin = Pin::new(Port::A, 15);
    pub const PB3: Pin = Pin::new(Port::B, 3);
    pub const PB6: Pin = Pin::new(Port::B, 6);
    pub const PB7: Pin = Pin::new(Port::B, 7);
    pub const PB8: Pin = Pin::new(Port::B, 8);
    pub const PB9: Pin = Pin::new(Port::B, 9);
    pub const PB10: Pin = Pin::new(Port::B, 10);
}
use pin::*;

/// A peripheral the board can use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peripheral {
    /// USART1, on APB2.
    Usart1,
    /// USART2, on APB1.
    Usart2,
    /// USART6, on APB2.
    Usart6,
    /// I2C1, on APB1.
    I2c1,
    /// I2C2, on APB1.
    I2c2,
}

/// The peripheral bus a peripheral's kernel clock comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bus {
    /// APB1 (PCLK1, at most 50 MHz).
    Apb1,
    /// APB2 (PCLK2, at most 100 MHz).
    Apb2,
}

impl Peripheral {
    /// The bus its kernel clock comes from (metapac `bus_clock`).
    pub const fn bus(self) -> Bus {
        match self {
            Peripheral::Usart1 | Peripheral::Usart6 => Bus::Apb2,
            Peripheral::Usart2 | Peripheral::I2c1 | Peripheral::I2c2 => Bus::Apb1,
        }
    }
}

/// A peripheral's signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// USART transmit (and, single-wire, the bus itself).
    Tx,
    /// USART receive.
    Rx,
    /// I²C clock.
    Scl,
    /// I²C data.
    Sda,
}

/// A DMA stream and the channel (request) selected on it. embassy names stream `n` of DMA`c` `DMAc_CHn`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DmaStream {
    /// DMA1 or DMA2.
    pub controller: u8,
    /// The stream, 0..=7.
    pub stream: u8,
    /// The channel selected on the stream (CHSEL), 0..=7.
    pub channel: u8,
}

const fn dma(controller: u8, stream: u8, channel: u8) -> DmaStream {
    DmaStream { controller, stream, channel }
}

/// One of the chip's pin options: `signal` of `peripheral` on `pin` with alternate function `af`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PinOption {
    /// The peripheral.
    pub peripheral: Peripheral,
    /// Its signal.
    pub signal: Signal,
    /// The pin.
    pub pin: Pin,
    /// The alternate function number.
    pub af: u8,
}

const fn po(peripheral: Peripheral, signal: Signal, pin: Pin, af: u8) -> PinOption {
    PinOption { peripheral, signal, pin, af }
}

/// Every pin option of the peripherals above (metapac `pins`).
pub const PIN_OPTIONS: &[PinOption] = {
    use Peripheral::*;
    use Signal::*;
    &[
        po(Usart1, Tx, PA9, 7),
        po(Usart1, Tx, PA15, 7),
        po(Usart1, Tx, PB6, 7),
        po(Usart1, Rx, PA10, 7),
        po(Usart1, Rx, PB3, 7),
        po(Usart1, Rx, PB7, 7),
        po(Usart2, Tx, PA2, 7),
        po(Usart2, Rx, PA3, 7),
        po(Usart6, Tx, PA11, 8),
        po(Usart6, Rx, PA12, 8),
        po(I2c1, Scl, PB6, 4),
        po(I2c1, Scl, PB8, 4),
        po(I2c1, Sda, PB7, 4),
        po(I2c1, Sda, PB9, 4),
        po(I2c2, Scl, PB10, 4),
        po(I2c2, Sda, PB3, 9),
        po(I2c2, Sda, PB9, 9),
    ]
};

/// One of the chip's DMA request options: `signal` of `peripheral` on `stream` (metapac `dma_channels`; RM0401
/// tables 27 and 28).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DmaOption {
    /// The peripheral.
    pub peripheral: Peripheral,
    /// Its signal.
    pub signal: Signal,
    /// The stream and channel.
    pub stream: DmaStream,
}

const fn dmo(peripheral: Peripheral, signal: Signal, stream: DmaStream) -> DmaOption {
    DmaOption { peripheral, signal, stream }
}

/// Every DMA request option of the peripherals above.
pub const DMA_OPTIONS: &[DmaOption] = {
    use Peripheral::*;
    use Signal::*;
    &[
        dmo(Usart1, Rx, dma(2, 2, 4)),
        dmo(Usart1, Rx, dma(2, 5, 4)),
        dmo(Usart1, Tx, dma(2, 7, 4)),
        dmo(Usart2, Rx, dma(1, 5, 4)),
        dmo(Usart2, Rx, dma(1, 7, 6)),
        dmo(Usart2, Tx, dma(1, 6, 4)),
        dmo(Usart6, Rx, dma(2, 1, 5)),
        dmo(Usart6, Rx, dma(2, 2, 5)),
        dmo(Usart6, Tx, dma(2, 6, 5)),
        dmo(Usart6, Tx, dma(2, 7, 5)),
        // I²C's DMA requests are named after the direction of the data: RX reads the encoder.
        dmo(I2c1, Rx, dma(1, 0, 1)),
        dmo(I2c1, Rx, dma(1, 5, 1)),
        dmo(I2c1, Tx, dma(1, 1, 0)),
        dmo(I2c1, Tx, dma(1, 6, 1)),
        dmo(I2c1, Tx, dma(1, 7, 1)),
        dmo(I2c2, Rx, dma(1, 2, 7)),
        dmo(I2c2, Rx, dma(1, 3, 7)),
        dmo(I2c2, Tx, dma(1, 7, 7)),
    ]
};

/// A UART's assignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UartAssignment {
    /// The USART.
    pub usart: Peripheral,
    /// The TX pin (single-wire: the bus).
    pub tx: Pin,
    /// The RX pin, `None` for a single-wire half-duplex bus.
    pub rx: Option<Pin>,
    /// The alternate function of both pins.
    pub af: u8,
    /// The transmit DMA stream.
    pub tx_dma: DmaStream,
    /// The receive DMA stream (a circular buffer that always runs).
    pub rx_dma: DmaStream,
}

/// An I²C bus's assignment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct I2cAssignment {
    /// The I²C peripheral.
    pub i2c: Peripheral,
    /// The clock pin.
    pub scl: Pin,
    /// The data pin.
    pub sda: Pin,
    /// The alternate function of both pins.
    pub af: u8,
    /// The write DMA stream.
    pub tx_dma: DmaStream,
    /// The read DMA stream.
    pub rx_dma: DmaStream,
}

/// The five XL330s' TTL bus: USART6 single-wire half-duplex (HDSEL) on PA11, on APB2 so 4 Mbit/s is exact.
pub const SERVO_BUS: UartAssignment =
    UartAssignment { usart: Peripheral::Usart6, tx: PA11, rx: None, af: 8, tx_dma: dma(2, 6, 5), rx_dma: dma(2, 1, 5) };

/// The RS-485 link to the host: USART1 on PA9 (to the transceiver's DI) and PA10 (from RO), on APB2.
pub const HOST_LINK: UartAssignment = UartAssignment {
    usart: Peripheral::Usart1,
    tx: PA9,
    rx: Some(PA10),
    af: 7,
    tx_dma: dma(2, 7, 4),
    rx_dma: dma(2, 5, 4),
};

/// The RS-485 transceiver's driver enable (DE, tied to /RE): a GPIO, high while transmitting, released on the
/// USART's transmission-complete flag (the F410's USART has no hardware DE). PA12 is USART1's RTS pin, where a
/// USART with hardware DE would drive it.
pub const HOST_DE: Pin = PA12;

/// The AS5600 on I2C1: PB6 (SCL), PB7 (SDA).
pub const ENCODER_I2C: I2cAssignment =
    I2cAssignment { i2c: Peripheral::I2c1, scl: PB6, sda: PB7, af: 4, tx_dma: dma(1, 1, 0), rx_dma: dma(1, 0, 1) };

/// The debug port (SWDIO, SWCLK): never used for anything else, so `probe-rs` can always attach.
pub const SWD: [Pin; 2] = [PA13, PA14];

/// Every pin the board drives or reads, with what it is for.
pub const USED_PINS: [(Pin, &str); 8] = [
    (SERVO_BUS.tx, "servo bus (USART6 TX, single wire)"),
    (HOST_LINK.tx, "RS-485 DI (USART1 TX)"),
    (PA10, "RS-485 RO (USART1 RX)"),
    (HOST_DE, "RS-485 DE and /RE"),
    (ENCODER_I2C.scl, "AS5600 SCL (I2C1)"),
    (ENCODER_I2C.sda, "AS5600 SDA (I2C1)"),
    (SWD[0], "SWDIO"),
    (SWD[1], "SWCLK"),
];

/// Every DMA stream the board uses.
pub const USED_DMA_STREAMS: [DmaStream; 6] =
    [SERVO_BUS.tx_dma, SERVO_BUS.rx_dma, HOST_LINK.tx_dma, HOST_LINK.rx_dma, ENCODER_I2C.tx_dma, ENCODER_I2C.rx_dma];

/// True if `signal` of `peripheral` may be on `pin` with alternate function `af`.
pub fn pin_allowed(peripheral: Peripheral, signal: Signal, pin: Pin, af: u8) -> bool {
    PIN_OPTIONS.iter().any(|o| *o == po(peripheral, signal, pin, af))
}

/// True if `signal` of `peripheral` may use `stream`.
pub fn dma_allowed(peripheral: Peripheral, signal: Signal, stream: DmaStream) -> bool {
    DMA_OPTIONS.iter().any(|o| *o == dmo(peripheral, signal, stream))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_assignment_is_one_of_the_chips_options() {
        for uart in [SERVO_BUS, HOST_LINK] {
            assert!(pin_allowed(uart.usart, Signal::Tx, uart.tx, uart.af), "{uart:?}");
            if let Some(rx) = uart.rx {
                assert!(pin_allowed(uart.usart, Signal::Rx, rx, uart.af), "{uart:?}");
            }
            assert!(dma_allowed(uart.usart, Signal::Tx, uart.tx_dma), "{uart:?}");
            assert!(dma_allowed(uart.usart, Signal::Rx, uart.rx_dma), "{uart:?}");
        }
        let i2c = ENCODER_I2C;
        assert!(pin_allowed(i2c.i2c, Signal::Scl, i2c.scl, i2c.af));
        assert!(pin_allowed(i2c.i2c, Signal::Sda, i2c.sda, i2c.af));
        assert!(dma_allowed(i2c.i2c, Signal::Tx, i2c.tx_dma));
        assert!(dma_allowed(i2c.i2c, Signal::Rx, i2c.rx_dma));
        // The checks have teeth: embassy refuses these too (USART6 TX is not on DMA2 stream 5).
        assert!(!dma_allowed(Peripheral::Usart6, Signal::Tx, dma(2, 5, 5)));
        assert!(!pin_allowed(Peripheral::Usart6, Signal::Tx, PA9, 8));
    }

    #[test]
    fn both_uarts_run_from_the_100_mhz_apb2() {
        assert_eq!((SERVO_BUS.usart.bus(), HOST_LINK.usart.bus()), (Bus::Apb2, Bus::Apb2));
        assert_ne!(SERVO_BUS.usart, HOST_LINK.usart);
        assert_eq!(SERVO_BUS.rx, None, "the Dynamixel TTL bus is one wire");
    }

    #[test]
    fn no_pin_is_used_twice_and_the_debug_port_stays_free() {
        for (i, (a, what)) in USED_PINS.iter().enumerate() {
            for (b, other) in &USED_PINS[i + 1..] {
                assert!(!a.is(*b), "{a} is used twice: {what}, {other}");
            }
        }
        let functional = [SERVO_BUS.tx, HOST_LINK.tx, PA10, HOST_DE, ENCODER_I2C.scl, ENCODER_I2C.sda];
        for p in functional {
            assert!(!SWD.iter().any(|s| s.is(p)), "{p} is a debug pin");
        }
        assert_eq!(HOST_LINK.rx, Some(PA10));
    }

    #[test]
    fn no_dma_stream_is_shared() {
        for (i, a) in USED_DMA_STREAMS.iter().enumerate() {
            for b in &USED_DMA_STREAMS[i + 1..] {
                assert!(
                    (a.controller, a.stream) != (b.controller, b.stream),
                    "DMA{} stream {} used twice",
                    a.controller,
                    a.stream
                );
            }
        }
    }

    #[test]
    fn pins_print_like_the_datasheet() {
        extern crate std;
        use std::string::ToString;
        assert_eq!(HOST_DE.to_string(), "PA12");
        assert_eq!(ENCODER_I2C.sda.to_string(), "PB7");
    }
}
