//! A userspace relay that delays traffic, for the fault tests (this kernel has no netem): TCP and UDP forwarded from
//! one address to another, each direction of each connection (or UDP peer) through its own delay line.
//!
//! A delay line writes a chunk read at `t` at `max(t + delay ± jitter, the previous chunk's time)`: first in, first
//! out, as a radio queue whose service time varies. TCP's bytes keep their order, and datagrams are not reordered
//! either (a reordered best-effort sample would be dropped by the receiver as late, which is loss, not delay).
//! Threads and `std::net` only; everything stops within [`POLL`] of the [`Relay`]'s drop.
#![allow(dead_code)]

use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::time::{Duration, Instant};

/// How often blocked threads look at the stop flag.
pub const POLL: Duration = Duration::from_millis(50);

/// The delay a relay adds to each direction.
#[derive(Debug, Clone, Copy)]
pub struct RelayConfig {
    /// Added to every chunk and datagram, each direction.
    pub delay: Duration,
    /// Each chunk's delay is uniform in `delay ± jitter` (then kept in order).
    pub jitter: Duration,
    /// Seeds the jitter.
    pub seed: u64,
}

/// The delay every line of a relay applies now (changed with [`Relay::set_delay`]).
#[derive(Debug, Default)]
struct Delay {
    delay_ns: AtomicU64,
    jitter_ns: AtomicU64,
}

impl Delay {
    fn set(&self, delay: Duration, jitter: Duration) {
        self.delay_ns.store(delay.as_nanos() as u64, Ordering::Relaxed);
        self.jitter_ns.store(jitter.as_nanos() as u64, Ordering::Relaxed);
    }
}

/// What went through a relay.
#[derive(Debug, Default)]
pub struct RelayCounts {
    /// TCP connections accepted and connected through.
    pub tcp_connections: AtomicU64,
    /// TCP bytes relayed, both directions.
    pub tcp_bytes: AtomicU64,
    /// UDP peers seen.
    pub udp_peers: AtomicU64,
    /// Datagrams relayed, both directions.
    pub udp_datagrams: AtomicU64,
}

/// A running relay; stops when dropped.
pub struct Relay {
    /// Where it listens (TCP, and UDP on the same port).
    pub listen: SocketAddr,
    /// What it relays to.
    pub target: SocketAddr,
    /// What went through it.
    pub counts: Arc<RelayCounts>,
    delay: Arc<Delay>,
    stop: Arc<AtomicBool>,
}

impl Relay {
    /// Relays TCP from `listen` to `target`, and UDP on the same ports when `udp`.
    pub fn start(listen: SocketAddr, target: SocketAddr, udp: bool, config: RelayConfig) -> io::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(RelayCounts::default());
        let delay = Arc::new(Delay::default());
        delay.set(config.delay, config.jitter);
        let lines = Lines { delay: delay.clone(), seed: config.seed, stop: stop.clone(), counts: counts.clone() };
        let listener = TcpListener::bind(listen)?;
        listener.set_nonblocking(true)?;
        let socket = if udp {
            let s = UdpSocket::bind(listen)?;
            s.set_read_timeout(Some(POLL))?;
            Some(s)
        } else {
            None
        };
        {
            let lines = lines.clone();
            std::thread::spawn(move || {
                raise_priority();
                serve_tcp(listener, target, &lines)
            });
        }
        if let Some(socket) = socket {
            std::thread::spawn(move || {
                raise_priority();
                serve_udp(socket, target, &lines)
            });
        }
        Ok(Self { listen, target, counts, delay, stop })
    }

    /// Changes the delay of everything relayed from now on (each line stays first in, first out).
    pub fn set_delay(&self, delay: Duration, jitter: Duration) {
        self.delay.set(delay, jitter);
    }

    /// TCP connections so far.
    pub fn tcp_connections(&self) -> u64 {
        self.counts.tcp_connections.load(Ordering::Relaxed)
    }

    /// Datagrams relayed so far, both directions.
    pub fn udp_datagrams(&self) -> u64 {
        self.counts.udp_datagrams.load(Ordering::Relaxed)
    }

    /// TCP bytes relayed so far, both directions.
    pub fn tcp_bytes(&self) -> u64 {
        self.counts.tcp_bytes.load(Ordering::Relaxed)
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// What every delay line of a relay shares: the delay, the jitter's seed, the stop flag, the counts.
#[derive(Clone)]
struct Lines {
    delay: Arc<Delay>,
    seed: u64,
    stop: Arc<AtomicBool>,
    counts: Arc<RelayCounts>,
}

impl Lines {
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// The sending end of a delay line: chunks go in with their due time; a thread writes them when due.
struct DelayLine {
    tx: mpsc::Sender<(Instant, Vec<u8>)>,
    last_due: Instant,
    rng: fastrand::Rng,
    delay: Arc<Delay>,
}

impl DelayLine {
    /// Delay line number `k` of `lines`, writing to `sink`; `on_end` runs once it stops (its sender dropped and
    /// everything written, a failed write, or the relay stopping).
    fn spawn(
        lines: &Lines,
        k: u64,
        mut sink: impl FnMut(&[u8]) -> io::Result<()> + Send + 'static,
        on_end: impl FnOnce() + Send + 'static,
    ) -> Self {
        let stop = lines.stop.clone();
        let (tx, rx) = mpsc::channel::<(Instant, Vec<u8>)>();
        std::thread::spawn(move || {
            raise_priority();
            loop {
                match rx.recv_timeout(POLL) {
                    Ok((due, bytes)) => {
                        let now = Instant::now();
                        if due > now {
                            std::thread::sleep(due - now);
                        }
                        if stop.load(Ordering::Relaxed) || sink(&bytes).is_err() {
                            break;
                        }
                    }
                    Err(RecvTimeoutError::Timeout) if !stop.load(Ordering::Relaxed) => {}
                    Err(_) => break,
                }
            }
            on_end();
        });
        let seed = lines.seed ^ k.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        Self { tx, last_due: Instant::now(), rng: fastrand::Rng::with_seed(seed), delay: lines.delay.clone() }
    }

    /// Queues `bytes`, read now; false once the line has stopped.
    fn push(&mut self, bytes: Vec<u8>) -> bool {
        let delay_ns = self.delay.delay_ns.load(Ordering::Relaxed) as i64;
        let jitter_ns = self.delay.jitter_ns.load(Ordering::Relaxed) as i64;
        let offset_ns = if jitter_ns > 0 { self.rng.i64(-jitter_ns..=jitter_ns) } else { 0 };
        let due = Instant::now() + Duration::from_nanos((delay_ns + offset_ns).max(0) as u64);
        self.last_due = due.max(self.last_due);
        self.tx.send((self.last_due, bytes)).is_ok()
    }
}

fn serve_tcp(listener: TcpListener, target: SocketAddr, lines: &Lines) {
    let mut k = 0u64;
    while !lines.stopped() {
        match listener.accept() {
            Ok((client, _)) => {
                k += 2;
                if let Err(e) = connect_through(client, target, k, lines) {
                    eprintln!("relay {target}: a connection failed: {e}");
                }
            }
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// Connects `client` to `target` through two delay lines (numbers `k` and `k + 1`).
fn connect_through(client: TcpStream, target: SocketAddr, k: u64, lines: &Lines) -> io::Result<()> {
    client.set_nonblocking(false)?;
    let upstream = TcpStream::connect_timeout(&target, Duration::from_secs(2))?;
    for s in [&client, &upstream] {
        s.set_nodelay(true)?;
        s.set_read_timeout(Some(POLL))?;
    }
    lines.counts.tcp_connections.fetch_add(1, Ordering::Relaxed);
    pump(client.try_clone()?, upstream.try_clone()?, k, lines)?;
    pump(upstream, client, k + 1, lines)
}

/// Relays `from`'s bytes to `to` through delay line `k`; at `from`'s end, closes `to`'s writing half once everything
/// read was written.
fn pump(mut from: TcpStream, to: TcpStream, k: u64, lines: &Lines) -> io::Result<()> {
    let closer = to.try_clone()?;
    let mut writer = to;
    let mut line = DelayLine::spawn(
        lines,
        k,
        move |b| writer.write_all(b),
        move || {
            let _ = closer.shutdown(Shutdown::Write);
        },
    );
    let lines = lines.clone();
    std::thread::spawn(move || {
        raise_priority();
        let mut buf = vec![0u8; 64 * 1024];
        while !lines.stopped() {
            match from.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => {
                    lines.counts.tcp_bytes.fetch_add(n as u64, Ordering::Relaxed);
                    if !line.push(buf[..n].to_vec()) {
                        break;
                    }
                }
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
                Err(_) => break,
            }
        }
        let _ = from.shutdown(Shutdown::Read);
    });
    Ok(())
}

fn serve_udp(socket: UdpSocket, target: SocketAddr, lines: &Lines) {
    let socket = Arc::new(socket);
    // Per peer: the delay line toward the target (each peer has its own socket there, so the target tells peers
    // apart as it would without the relay).
    let mut peers: HashMap<SocketAddr, DelayLine> = HashMap::new();
    let mut buf = vec![0u8; 65_536];
    while !lines.stopped() {
        let Ok((n, peer)) = socket.recv_from(&mut buf) else { continue };
        lines.counts.udp_datagrams.fetch_add(1, Ordering::Relaxed);
        if !peers.contains_key(&peer) {
            let k = 1_000_000 + 2 * peers.len() as u64;
            match udp_peer(&socket, peer, target, k, lines) {
                Ok(line) => {
                    peers.insert(peer, line);
                }
                Err(e) => {
                    eprintln!("relay {target}: UDP peer {peer}: {e}");
                    continue;
                }
            }
        }
        if let Some(line) = peers.get_mut(&peer) {
            line.push(buf[..n].to_vec());
        }
    }
}

/// A new UDP peer: its socket toward the target, the delay line there (number `k`), and the way back through
/// another (`k + 1`).
fn udp_peer(
    socket: &Arc<UdpSocket>,
    peer: SocketAddr,
    target: SocketAddr,
    k: u64,
    lines: &Lines,
) -> io::Result<DelayLine> {
    lines.counts.udp_peers.fetch_add(1, Ordering::Relaxed);
    let local = socket.local_addr()?;
    let upstream = Arc::new(UdpSocket::bind(SocketAddr::new(local.ip(), 0))?);
    upstream.connect(target)?;
    upstream.set_read_timeout(Some(POLL))?;
    // A datagram that cannot be sent (the target not listening yet) is lost, as on a network: never fatal.
    let back_socket = socket.clone();
    let mut back = DelayLine::spawn(
        lines,
        k + 1,
        move |b| {
            let _ = back_socket.send_to(b, peer);
            Ok(())
        },
        || {},
    );
    let (reader, back_lines) = (upstream.clone(), lines.clone());
    std::thread::spawn(move || {
        raise_priority();
        let mut buf = vec![0u8; 65_536];
        while !back_lines.stopped() {
            if let Ok(n) = reader.recv(&mut buf) {
                back_lines.counts.udp_datagrams.fetch_add(1, Ordering::Relaxed);
                back.push(buf[..n].to_vec());
            }
        }
    });
    Ok(DelayLine::spawn(
        lines,
        k,
        move |b| {
            let _ = upstream.send(b);
            Ok(())
        },
        || {},
    ))
}

/// The relay stands in for the network, which a machine's CPU load does not slow: each of its threads runs at the
/// priority the agents' loops take (SCHED_FIFO where allowed), so a busy machine delays the agents, not the wire.
fn raise_priority() {
    dexmouse_rt::sched::raise_loop_priority("the test's network relay");
}
