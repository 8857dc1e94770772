//! The RS-485 link to the host: USART1, both directions by DMA, the transceiver's DE driven from a GPIO.
//!
//! Two tasks own the link so the control loop never waits on it:
//! - [`rx_task`] reads a circular DMA buffer, decodes frames (COBS, CRC, postcard) and queues each host message
//!   with its receive time for the loop ([`RECEIVED`]);
//! - [`tx_task`] sends the frames the loop queues ([`send`]): DE high, DMA write, wait for the USART's
//!   transmission-complete flag (TC: the last stop bit is on the wire, which DMA-complete is not), DE low.
//!
//! A full queue drops (and counts) rather than blocks: a lost state frame shows as a gap in `seq`, a lost reply to
//! a handshake is repeated by the host.

use core::sync::atomic::{AtomicU32, Ordering};

use dexmouse_protocol::codec::decode;
use dexmouse_protocol::frame::{FrameDecoder, MAX_FRAME, encode_message};
use dexmouse_protocol::link::{GloveMessage, HostMessage};
use embassy_stm32::gpio::Output;
use embassy_stm32::mode::Async;
use embassy_stm32::usart::{RingBufferedUartRx, UartTx};
use embassy_sync::blocking_mutex::raw::CriticalSectionRawMutex;
use embassy_sync::channel::Channel;
use embassy_time::Instant;

/// Host messages with their receive time in µs, for the control loop.
pub static RECEIVED: Channel<CriticalSectionRawMutex, (u64, HostMessage), 4> = Channel::new();
/// Frames for the transmit task.
static OUTGOING: Channel<CriticalSectionRawMutex, Frame, 2> = Channel::new();

/// Host frames that failed framing, checksum or decoding.
pub static RX_ERRORS: AtomicU32 = AtomicU32::new(0);
/// Host messages dropped because the loop had not taken the previous ones.
pub static RX_DROPS: AtomicU32 = AtomicU32::new(0);
/// Frames dropped because the link was still busy with the previous ones.
pub static TX_DROPS: AtomicU32 = AtomicU32::new(0);

/// The DE line's setup time before the first start bit, in core clocks (1 µs at 100 MHz; RS-485 transceivers
/// enable their driver within a few hundred ns).
const DE_SETUP_CYCLES: u32 = 100;

/// One encoded frame.
struct Frame {
    len: usize,
    bytes: [u8; MAX_FRAME],
}

/// Queues `msg` for the host; returns false if the link is saturated and it was dropped.
pub fn send(msg: &GloveMessage) -> bool {
    let mut frame = Frame { len: 0, bytes: [0; MAX_FRAME] };
    let Some(len) = encode_message(msg, &mut frame.bytes) else {
        // Cannot happen: every message fits a frame (a protocol test checks it).
        TX_DROPS.fetch_add(1, Ordering::Relaxed);
        return false;
    };
    frame.len = len;
    let queued = OUTGOING.try_send(frame).is_ok();
    if !queued {
        TX_DROPS.fetch_add(1, Ordering::Relaxed);
    }
    queued
}

/// Receives host frames forever.
#[embassy_executor::task]
pub async fn rx_task(mut rx: RingBufferedUartRx<'static>) {
    rx.start_uart();
    let mut decoder = FrameDecoder::new();
    let mut buf = [0u8; 64];
    loop {
        let n = match rx.read(&mut buf).await {
            Ok(n) => n,
            Err(e) => {
                // The ring buffer stops on an error; the next read restarts it. The frame in progress is lost and
                // the decoder resynchronises at the next delimiter.
                warn!("host link: {}", dbg_fmt!(e));
                RX_ERRORS.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        };
        let at_us = Instant::now().as_micros();
        let mut input = &buf[..n];
        while !input.is_empty() {
            let (used, frame) = decoder.push(input);
            input = &input[used..];
            let msg = match frame {
                None => continue,
                Some(Ok(payload)) => match decode::<HostMessage>(payload) {
                    Ok(msg) => msg,
                    Err(_) => {
                        RX_ERRORS.fetch_add(1, Ordering::Relaxed);
                        continue;
                    }
                },
                Some(Err(_)) => {
                    RX_ERRORS.fetch_add(1, Ordering::Relaxed);
                    continue;
                }
            };
            if RECEIVED.try_send((at_us, msg)).is_err() {
                RX_DROPS.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

/// Sends queued frames forever, driving the transceiver's DE around each.
#[embassy_executor::task]
pub async fn tx_task(mut tx: UartTx<'static, Async>, mut de: Output<'static>) {
    loop {
        let frame = OUTGOING.receive().await;
        de.set_high();
        cortex_m::asm::delay(DE_SETUP_CYCLES);
        if tx.write(&frame.bytes[..frame.len]).await.is_err() {
            TX_DROPS.fetch_add(1, Ordering::Relaxed);
        }
        // Release only once the last stop bit has left the shift register.
        let _ = tx.flush().await;
        de.set_low();
    }
}
