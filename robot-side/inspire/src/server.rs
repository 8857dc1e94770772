//! The simulated hand served over Modbus: TCP ([`serve_tcp`], one thread per connection) and RTU on a serial line
//! such as a pseudo-terminal ([`serve_rtu`]). [`answer`] turns one request PDU into the response PDU, sans-io;
//! the servers only move bytes. Bad input is answered the way a device answers it (an exception for a function or a
//! register the hand does not have), or dropped and counted (a corrupt RTU frame, another device's id), and the
//! server goes on.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_rt::Shutdown;

use crate::modbus::{
    FrameError, Request, Response, Side, exception, parse_rtu, parse_tcp, rtu_frame, rtu_transaction_time, tcp_frame,
};
use crate::model::{Refusal, SimInspire};

/// The simulated hand and its counters, shared by the server's threads.
pub struct Shared {
    hand: Mutex<SimInspire>,
    started: Instant,
    /// Requests answered (exceptions included).
    pub requests: AtomicU64,
    /// Requests refused with an exception.
    pub refused: AtomicU64,
    /// Frames dropped: corrupt, or for another device.
    pub dropped: AtomicU64,
}

impl Shared {
    /// Serves `hand`, whose time starts now.
    pub fn new(hand: SimInspire) -> Arc<Self> {
        Arc::new(Self {
            hand: Mutex::new(hand),
            started: Instant::now(),
            requests: AtomicU64::new(0),
            refused: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
        })
    }

    /// Runs `f` on the hand, moved to the present first.
    pub fn with_hand<T>(&self, f: impl FnOnce(&mut SimInspire) -> T) -> T {
        let mut hand = self.hand.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        hand.step(self.started.elapsed());
        f(&mut hand)
    }

    /// Answers one request PDU, counting it.
    pub fn answer(&self, pdu: &[u8]) -> Vec<u8> {
        let response = self.with_hand(|hand| answer(hand, pdu));
        self.requests.fetch_add(1, Ordering::Relaxed);
        if matches!(response, Response::Exception { .. }) {
            self.refused.fetch_add(1, Ordering::Relaxed);
        }
        let mut out = Vec::new();
        response.encode_pdu(&mut out);
        out
    }
}

/// The hand's answer to one request PDU.
pub fn answer(hand: &mut SimInspire, pdu: &[u8]) -> Response {
    let function = pdu.first().copied().unwrap_or(0);
    let refuse = |code| Response::Exception { function, code };
    let request = match Request::decode_pdu(pdu) {
        Ok(r) => r,
        Err(FrameError::Function(_)) => return refuse(exception::ILLEGAL_FUNCTION),
        Err(_) => return refuse(exception::ILLEGAL_VALUE),
    };
    let refused = |r: Refusal| match r {
        Refusal::Address => refuse(exception::ILLEGAL_ADDRESS),
        Refusal::Value => refuse(exception::ILLEGAL_VALUE),
    };
    match request {
        Request::ReadHolding { addr, count } => hand.read(addr, count).map_or_else(refused, Response::ReadHolding),
        Request::WriteSingle { addr, value } => {
            hand.write(addr, &[value]).map_or_else(refused, |()| Response::WriteSingle { addr, value })
        }
        Request::WriteMultiple { addr, values } => hand
            .write(addr, &values)
            .map_or_else(refused, |()| Response::WriteMultiple { addr, count: values.len() as u16 }),
    }
}

/// Serves Modbus TCP on `listener` until `shutdown`: one thread per connection.
pub fn serve_tcp(listener: TcpListener, shared: Arc<Shared>, shutdown: Shutdown) -> std::io::Result<()> {
    listener.set_nonblocking(true)?;
    while !shutdown.is_triggered() {
        match listener.accept() {
            Ok((stream, _)) => {
                let (shared, shutdown) = (shared.clone(), shutdown.clone());
                std::thread::spawn(move || {
                    let _ = stream.set_nonblocking(false);
                    let _ = stream.set_nodelay(true);
                    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
                    serve_tcp_connection(stream, &shared, &shutdown);
                });
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                shutdown.sleep(Duration::from_millis(5));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

fn serve_tcp_connection(mut stream: std::net::TcpStream, shared: &Shared, shutdown: &Shutdown) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 512];
    while !shutdown.is_triggered() {
        match parse_tcp(&buf) {
            Ok(Some(frame)) => {
                let reply = tcp_frame(frame.transaction, frame.id, &shared.answer(frame.pdu));
                let used = frame.len;
                buf.drain(..used);
                if stream.write_all(&reply).is_err() {
                    return;
                }
                continue;
            }
            Ok(None) => {}
            Err(_) => {
                // A stream out of step: a real device closes the connection.
                shared.dropped.fetch_add(1, Ordering::Relaxed);
                return;
            }
        }
        match stream.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(_) => return,
        }
    }
}

/// Serves Modbus RTU as device `id` on `port` (a read timeout of a few ms) until `shutdown`. With
/// `pace_baud`, each answer is sent no sooner than the request, the frame-ending silence and the answer would take
/// on a bus at that rate ([`rtu_transaction_time`]: 8N1, t3.5 = 1.75 ms), so cycle times are those of the real bus.
pub fn serve_rtu(
    mut port: impl Read + Write,
    id: u8,
    pace_baud: Option<u32>,
    shared: &Shared,
    shutdown: &Shutdown,
) -> std::io::Result<()> {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 512];
    while !shutdown.is_triggered() {
        match parse_rtu(&buf, Side::Requests) {
            Ok(Some(frame)) => {
                let reply = (frame.id == id).then(|| rtu_frame(id, &shared.answer(frame.pdu)));
                let used = frame.len;
                buf.drain(..used);
                match reply {
                    Some(reply) => {
                        if let Some(baud) = pace_baud {
                            std::thread::sleep(rtu_transaction_time(used, reply.len(), baud));
                        }
                        port.write_all(&reply)?;
                        port.flush()?;
                    }
                    // Another device's request: not answered (a broadcast, id 0, neither).
                    None => {
                        shared.dropped.fetch_add(1, Ordering::Relaxed);
                    }
                }
                continue;
            }
            Ok(None) => {}
            Err(_) => {
                buf.remove(0);
                shared.dropped.fetch_add(1, Ordering::Relaxed);
                continue;
            }
        }
        match port.read(&mut chunk) {
            Ok(0) => {
                shutdown.sleep(Duration::from_millis(1));
            }
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}
