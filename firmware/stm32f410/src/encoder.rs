//! The AS5600 on I2C1 at 400 kHz, by DMA: its status and raw angle every cycle.

use dexmouse_firmware_core::encoder::{I2C_ADDRESS, REG_RAW_ANGLE, REG_STATUS, reading};
use dexmouse_protocol::link::EncoderStatus;
use embassy_stm32::i2c::{I2c, Master};
use embassy_stm32::mode::Async;
use embassy_time::{Duration, with_timeout};

/// The longest one register read may take (the async driver has no timeout of its own; a read of 1–2 bytes at
/// 400 kHz takes ~100 µs).
const READ_TIMEOUT: Duration = Duration::from_micros(1_000);

/// The thumb abduction encoder.
pub struct Encoder<'d> {
    i2c: I2c<'d, Async, Master>,
}

impl<'d> Encoder<'d> {
    /// The encoder on `i2c`.
    pub fn new(i2c: I2c<'d, Async, Master>) -> Self {
        Self { i2c }
    }

    async fn register<const N: usize>(&mut self, register: u8) -> Option<[u8; N]> {
        let mut buf = [0u8; N];
        match with_timeout(READ_TIMEOUT, self.i2c.write_read(I2C_ADDRESS, &[register], &mut buf)).await {
            Ok(Ok(())) => Some(buf),
            _ => None,
        }
    }

    /// This cycle's status and raw angle (`None` if its read failed).
    pub async fn read(&mut self) -> (EncoderStatus, Option<u16>) {
        let status = self.register::<1>(REG_STATUS).await.map(|[s]| s);
        let angle = self.register::<2>(REG_RAW_ANGLE).await;
        reading(status, angle)
    }
}
