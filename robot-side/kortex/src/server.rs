//! The sockets around [`SimGen3`]: the TCP server (port 10000: magic-and-length records, a thread per connection)
//! and the UDP server (port 10001: one frame per datagram, which also runs the arm's watchdog).

use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream, UdpSocket};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use dexmouse_rt::Shutdown;

use crate::frame::{Frame, parse_tcp};
use crate::sim::{SimGen3, Transport};

/// The simulated arm and what its servers count, shared by their threads.
pub struct Shared {
    sim: Mutex<SimGen3>,
    start: Instant,
    /// Datagrams and TCP records that were no frame (dropped; a TCP connection out of step is closed).
    pub malformed: AtomicU64,
}

impl Shared {
    /// `sim`, its time counted from now.
    pub fn new(sim: SimGen3) -> Arc<Self> {
        Arc::new(Self { sim: Mutex::new(sim), start: Instant::now(), malformed: AtomicU64::new(0) })
    }

    /// The simulator, locked.
    pub fn sim(&self) -> MutexGuard<'_, SimGen3> {
        self.sim.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The simulator's time now.
    pub fn now(&self) -> Duration {
        self.start.elapsed()
    }

    fn answer(&self, transport: Transport, bytes: &[u8]) -> Option<Frame> {
        match Frame::decode(bytes) {
            Ok(frame) => {
                let now = self.now();
                self.sim().handle(now, transport, &frame)
            }
            Err(_) => {
                self.malformed.fetch_add(1, Ordering::Relaxed);
                None
            }
        }
    }
}

/// Serves `udp` and `tcp` until `shutdown`: the UDP socket on this thread (it also runs the arm's watchdog every
/// few milliseconds), TCP connections each on a thread of its own.
pub fn serve(tcp: TcpListener, udp: UdpSocket, shared: Arc<Shared>, shutdown: Shutdown) -> std::io::Result<()> {
    tcp.set_nonblocking(true)?;
    let acceptor = {
        let (shared, shutdown) = (shared.clone(), shutdown.clone());
        std::thread::Builder::new().name("kortex-tcp".into()).spawn(move || {
            while !shutdown.is_triggered() {
                match tcp.accept() {
                    Ok((stream, _)) => {
                        let (shared, shutdown) = (shared.clone(), shutdown.clone());
                        std::thread::spawn(move || serve_connection(stream, &shared, &shutdown));
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                        shutdown.sleep(Duration::from_millis(5));
                    }
                    Err(_) => {
                        shutdown.sleep(Duration::from_millis(50));
                    }
                }
            }
        })?
    };
    udp.set_read_timeout(Some(Duration::from_millis(2)))?;
    let mut buf = vec![0u8; 65_536];
    while !shutdown.is_triggered() {
        match udp.recv_from(&mut buf) {
            Ok((n, from)) => {
                if let Some(answer) = shared.answer(Transport::Udp, &buf[..n]) {
                    let _ = udp.send_to(&answer.encode(), from);
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                ) => {}
            // A datagram refused by the client's port (it went away): nothing to answer.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(e),
        }
        let now = shared.now();
        shared.sim().tick(now);
    }
    let _ = acceptor.join();
    Ok(())
}

fn serve_connection(mut stream: TcpStream, shared: &Shared, shutdown: &Shutdown) {
    let _ = stream.set_nodelay(true);
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let (mut buf, mut chunk) = (Vec::new(), [0u8; 4096]);
    while !shutdown.is_triggered() {
        match parse_tcp(&buf) {
            Ok(Some((frame, used))) => {
                buf.drain(..used);
                let now = shared.now();
                let answer = shared.sim().handle(now, Transport::Tcp, &frame);
                if let Some(answer) = answer
                    && stream.write_all(&answer.to_tcp()).is_err()
                {
                    return;
                }
                continue;
            }
            Ok(None) => {}
            Err(_) => {
                // Out of step: the stream cannot be resynchronised, as on the arm the connection closes.
                shared.malformed.fetch_add(1, Ordering::Relaxed);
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
