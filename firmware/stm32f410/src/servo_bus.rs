//! The XL330s' TTL bus: USART6 single-wire half-duplex (HDSEL) at 4 Mbit/s, both directions by DMA.
//!
//! The receiver stays on while transmitting (`HalfDuplexReadback::Readback`) and a circular DMA buffer runs all the
//! time, so no byte of a reply can be lost between the end of a request and the start of the reply, however fast
//! the servo answers. [`ServoBus::send`] therefore reads its own request back and checks it: a mismatch means
//! something else drove the wire.

use dexmouse_firmware_core::actuators::ServoLink;
use embassy_futures::poll_once;
use embassy_stm32::mode::Async;
use embassy_stm32::usart::{self, RingBufferedUartRx, UartTx};
use embassy_time::{Duration, Instant, with_deadline};

/// How long the echo of a request may take to appear once it is on the wire.
const ECHO_TIMEOUT: Duration = Duration::from_micros(200);

/// Why a bus transaction failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusError {
    /// The USART reported an error (framing, noise, overrun).
    Uart(usart::Error),
    /// The request did not read back as sent (a collision), or not in time.
    Echo,
}

/// The servo bus, for [`dexmouse_firmware_core::actuators::Actuators`].
pub struct ServoBus<'d> {
    tx: UartTx<'d, Async>,
    rx: RingBufferedUartRx<'d>,
    scratch: [u8; 64],
}

impl<'d> ServoBus<'d> {
    /// The bus on the transmit half and the (running) ring-buffered receive half of a half-duplex USART.
    pub fn new(tx: UartTx<'d, Async>, mut rx: RingBufferedUartRx<'d>) -> Self {
        rx.start_uart();
        Self { tx, rx, scratch: [0; 64] }
    }

    /// Drops whatever arrived since the last transaction (a late reply, line noise).
    fn drain(&mut self) {
        while let core::task::Poll::Ready(Ok(n)) = poll_once(self.rx.read(&mut self.scratch)) {
            if n == 0 {
                break;
            }
        }
    }
}

impl ServoLink for ServoBus<'_> {
    type Error = BusError;

    async fn send(&mut self, bytes: &[u8]) -> Result<(), BusError> {
        self.drain();
        self.tx.write(bytes).await.map_err(BusError::Uart)?;
        // Transmission complete: the last stop bit is on the wire.
        self.tx.flush().await.map_err(BusError::Uart)?;
        let deadline = Instant::now() + ECHO_TIMEOUT;
        let mut echoed = 0;
        while echoed < bytes.len() {
            // Never read past the echo: the reply may already follow it.
            let want = (bytes.len() - echoed).min(self.scratch.len());
            let n = match with_deadline(deadline, self.rx.read(&mut self.scratch[..want])).await {
                Ok(Ok(n)) => n,
                Ok(Err(e)) => return Err(BusError::Uart(e)),
                Err(_) => return Err(BusError::Echo),
            };
            if self.scratch[..n] != bytes[echoed..echoed + n] {
                return Err(BusError::Echo);
            }
            echoed += n;
        }
        Ok(())
    }

    async fn receive(&mut self, buf: &mut [u8], timeout_us: u32) -> Result<usize, BusError> {
        let deadline = Instant::now() + Duration::from_micros(u64::from(timeout_us));
        let mut got = 0;
        while got < buf.len() {
            match with_deadline(deadline, self.rx.read(&mut buf[got..])).await {
                Ok(Ok(n)) => got += n,
                Ok(Err(e)) => return Err(BusError::Uart(e)),
                Err(_) => break,
            }
        }
        Ok(got)
    }
}
