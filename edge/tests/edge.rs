//! The edge agent in-process, against a glove on a socket pair: the simulated glove's firmware, or a scripted
//! glove of another protocol version.

use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use dexmouse_edge::port::{GloveLink, PortOpener};
use dexmouse_edge::{EdgeConfig, EdgeError, run};
use dexmouse_glove_sim::{SimGlove, SimGloveConfig, push_frame};
use dexmouse_net::{Qos, RigKeys, Shutdown, TypedPublisher, ZenohArgs, subscribe, unix_now_ns};
use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::link::GloveMessage;
use dexmouse_protocol::net::{FeedbackCommand, GloveSample};

/// Hands out one end of a socket pair; the test holds the other.
struct SocketOpener(Option<UnixStream>);

impl PortOpener for SocketOpener {
    fn open(&mut self, _path: &Path, _baud: u32) -> std::io::Result<GloveLink> {
        let s = self.0.take().ok_or_else(|| std::io::Error::new(std::io::ErrorKind::NotFound, "unplugged"))?;
        s.set_read_timeout(Some(Duration::from_millis(2)))?;
        let w = s.try_clone()?;
        Ok(GloveLink { reader: Box::new(s), writer: Box::new(w) })
    }
}

fn session() -> dexmouse_net::Session {
    ZenohArgs { listen: vec!["tcp/127.0.0.1:0".into()], no_multicast_scouting: true, ..Default::default() }
        .open()
        .unwrap()
}

fn config(rig: &str) -> EdgeConfig {
    EdgeConfig::new(RigKeys::new(rig).unwrap(), "/dev/test-glove".into())
}

/// The simulated glove's firmware on the test's end of the socket pair, until `stop`; its stats.
fn spawn_glove(
    cfg: SimGloveConfig,
    mut theirs: UnixStream,
    stop: &Shutdown,
) -> std::thread::JoinHandle<dexmouse_glove_sim::SimStats> {
    theirs.set_read_timeout(Some(Duration::from_millis(1))).unwrap();
    let stop = stop.clone();
    std::thread::spawn(move || {
        let mut glove = SimGlove::new(cfg).unwrap();
        dexmouse_glove_sim::run(&mut glove, &mut theirs, &stop)
    })
}

/// Counts events and triggers `shutdown` at the `n`th; if they have not all come within 30 s, a watchdog triggers it.
struct StopAt {
    count: AtomicU64,
    n: u64,
    shutdown: Shutdown,
}

impl StopAt {
    fn new(n: u64, shutdown: &Shutdown) -> (Arc<Self>, std::thread::JoinHandle<()>) {
        let watchdog = {
            let shutdown = shutdown.clone();
            std::thread::spawn(move || {
                if !shutdown.sleep(Duration::from_secs(30)) {
                    shutdown.trigger();
                }
            })
        };
        (Arc::new(Self { count: AtomicU64::new(0), n, shutdown: shutdown.clone() }), watchdog)
    }

    fn hit(&self) {
        if self.count.fetch_add(1, Ordering::Relaxed) + 1 == self.n {
            self.shutdown.trigger();
        }
    }

    fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }
}

#[test]
fn a_glove_of_another_protocol_version_is_refused_naming_both() {
    let (ours, mut glove) = UnixStream::pair().unwrap();
    let responder = std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        let _ = glove.read(&mut buf).unwrap(); // the host's hello
        let mut out = Vec::new();
        let refused = GloveMessage::Refused {
            glove_protocol_version: PROTOCOL_VERSION + 8,
            host_protocol_version: PROTOCOL_VERSION,
        };
        push_frame(&refused, &mut out);
        glove.write_all(&out).unwrap();
        glove
    });
    let err = run(config("mismatch"), &session(), &mut SocketOpener(Some(ours)), &Shutdown::new()).unwrap_err();
    let _glove = responder.join().unwrap();
    assert!(
        matches!(err, EdgeError::ProtocolMismatch { glove, host } if glove == PROTOCOL_VERSION + 8 && host == PROTOCOL_VERSION)
    );
    let text = err.to_string();
    assert!(
        text.contains(&format!("version {}", PROTOCOL_VERSION + 8))
            && text.contains(&format!("version {PROTOCOL_VERSION}")),
        "{text}"
    );
}

#[test]
fn corrupt_bytes_are_counted_and_the_stream_survives() {
    let (ours, theirs) = UnixStream::pair().unwrap();
    let stop = Shutdown::new();
    let glove = spawn_glove(SimGloveConfig { garbage_every_frames: Some(3), ..Default::default() }, theirs, &stop);
    // The edge runs until this session has received 150 of its glove samples (1.5 s of a 100 Hz glove on an idle
    // machine; longer on a busy one), however long starting up took.
    let session = session();
    let shutdown = Shutdown::new();
    let (published, watchdog) = StopAt::new(150, &shutdown);
    let counter = published.clone();
    let keys = RigKeys::new("garbage").unwrap();
    let (_sub, _) = subscribe::<GloveSample, _>(&session, &keys.glove_state(), move |_| counter.hit()).unwrap();
    let stats = run(config("garbage"), &session, &mut SocketOpener(Some(ours)), &shutdown).unwrap();
    watchdog.join().unwrap();
    let received = published.count();
    stop.trigger();
    let sim = glove.join().unwrap();
    let c = |k: &str| stats.counters[k];
    assert!(received >= 150, "only {received} glove samples within 30 s: {stats:?}");
    assert!(c("glove_frames") >= 150, "{stats:?}");
    assert!(c("frame_errors") + c("decode_errors") >= sim.garbage_bursts / 2, "{stats:?} {sim:?}");
    assert!(c("frame_errors") > 10);
    assert_eq!(c("seq_gaps"), 0, "no good frame was lost");
    assert_eq!(c("glove_published"), c("glove_frames"));
    assert_eq!(c("handshakes"), 1);
}

/// A port whose writes go through and whose drain fails, as a USB serial adapter's `tcdrain` can; counts the
/// drains asked for.
struct UndrainableWriter {
    inner: Box<dyn Write + Send>,
    drains: Arc<AtomicU64>,
}

impl Write for UndrainableWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.drains.fetch_add(1, Ordering::Relaxed);
        Err(std::io::Error::other("the adapter did not drain"))
    }
}

/// A [`SocketOpener`] whose writer is an [`UndrainableWriter`].
struct UndrainableOpener(SocketOpener, Arc<AtomicU64>);

impl PortOpener for UndrainableOpener {
    fn open(&mut self, path: &Path, baud: u32) -> std::io::Result<GloveLink> {
        let link = self.0.open(path, baud)?;
        Ok(GloveLink { writer: Box::new(UndrainableWriter { inner: link.writer, drains: self.1.clone() }), ..link })
    }
}

/// The edge writes the robot's feedback from Zenoh's receive callback, so it must not wait there for the port to
/// drain (`tcdrain` has no timeout): feedback is written, never drained, and reaches the glove.
#[test]
fn feedback_is_written_to_the_port_without_waiting_for_it_to_drain() {
    let (ours, theirs) = UnixStream::pair().unwrap();
    let stop = Shutdown::new();
    let glove = spawn_glove(SimGloveConfig::default(), theirs, &stop);
    // This session plays the robot: it answers each glove sample with feedback, until it has answered 100.
    let session = session();
    let keys = RigKeys::new("undrainable").unwrap();
    let feedback = std::sync::Mutex::new(
        TypedPublisher::<FeedbackCommand>::declare(&session, &keys.glove_feedback(), Qos::Control).unwrap(),
    );
    let shutdown = Shutdown::new();
    let (answered, watchdog) = StopAt::new(100, &shutdown);
    let counter = answered.clone();
    let (_sub, _) = subscribe::<GloveSample, _>(&session, &keys.glove_state(), move |rx| {
        let mut p = feedback.lock().unwrap();
        let fb = FeedbackCommand {
            header: p.next_header(unix_now_ns()),
            glove_seq: rx.msg.state.seq,
            glove_stamp_ns: rx.msg.header.stamp_ns,
            robot_position_ticks: [Some(2048); 5],
        };
        if p.put(&fb).is_ok() {
            counter.hit();
        }
    })
    .unwrap();
    let drains = Arc::new(AtomicU64::new(0));
    let stats = run(
        config("undrainable"),
        &session,
        &mut UndrainableOpener(SocketOpener(Some(ours)), drains.clone()),
        &shutdown,
    )
    .unwrap();
    watchdog.join().unwrap();
    let answered = answered.count();
    stop.trigger();
    let sim = glove.join().unwrap();
    let c = |k: &str| stats.counters[k];
    assert!(answered >= 100, "only {answered} glove samples answered within 30 s: {stats:?}");
    assert_eq!(drains.load(Ordering::Relaxed), 0, "the edge waited for the port to drain");
    assert_eq!(c("write_errors"), 0, "{stats:?}");
    // Feedback still in flight at the stop, or older than the glove's timeout after a stall, is not written.
    assert!(c("feedback_written") >= c("feedback_received") / 2 && c("feedback_written") >= 50, "{stats:?}");
    assert!(sim.feedback_messages >= 50, "the glove got the feedback: {sim:?}");
}
