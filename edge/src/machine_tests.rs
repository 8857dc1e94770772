//! The edge's decisions with simulated time: open and retry, handshake, corrupt bytes, feedback and release,
//! silence, port loss.

use std::time::Duration;

use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::frame::{MAX_FRAME, encode_message};
use dexmouse_protocol::link::{DeviceInfo, GloveMessage, GloveState, HostMessage};
use dexmouse_protocol::net::{FeedbackCommand, Header, LinkState};

use super::*;

#[derive(Default)]
struct Io {
    port_open: bool,
    full: bool,
    written: Vec<HostMessage>,
    published: Vec<(u32, u64, u32)>,
    notices: Vec<Notice>,
    now_ns: u64,
}

impl EdgeOutputs for Io {
    fn write(&mut self, msg: &HostMessage) -> Written {
        if !self.port_open {
            return Written::NoPort;
        }
        if self.full {
            return Written::Failed;
        }
        self.written.push(msg.clone());
        Written::Yes
    }
    fn publish(&mut self, state: GloveState, received_ns: u64, device_id: u32) {
        self.published.push((state.seq, received_ns, device_id));
    }
    fn notice(&mut self, notice: Notice) {
        self.notices.push(notice);
    }
    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }
}

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn timings() -> EdgeTimings {
    EdgeTimings { feedback_timeout: ms(100), reconnect_interval: ms(200), silence_timeout: ms(500) }
}

const INFO: DeviceInfo = DeviceInfo {
    device_id: 0xD3_0001,
    firmware_version: [0, 1, 0],
    protocol_version: PROTOCOL_VERSION,
    loop_rate_hz: 100,
};

fn frame(msg: &GloveMessage) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME];
    let n = encode_message(msg, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn state(seq: u32, feedback_seq: u32) -> Vec<u8> {
    frame(&GloveMessage::State(GloveState { seq, feedback_seq, ..Default::default() }))
}

fn feedback(glove_seq: u32, glove_stamp_ns: u64) -> FeedbackCommand {
    FeedbackCommand {
        header: Header { seq: 0, stamp_ns: glove_stamp_ns + 300_000 },
        glove_seq,
        glove_stamp_ns,
        robot_position_ticks: [Some(2048); 5],
    }
}

/// Ticks every 5 ms from `from_ms` to `to_ms` (inclusive), as the edge's loop does.
fn ticks(e: &mut EdgeCore, io: &mut Io, from_ms: u64, to_ms: u64) {
    for t in (from_ms..=to_ms).step_by(5) {
        e.on_tick(ms(t), io);
    }
    e.on_tick(ms(to_ms), io);
}

/// An edge whose port opened at 0 and whose glove answered the handshake.
fn connected(io: &mut Io) -> EdgeCore {
    let mut e = EdgeCore::new(timings());
    assert!(e.should_open(Duration::ZERO));
    io.port_open = true;
    e.on_opened(Duration::ZERO, io);
    e.on_bytes(ms(1), 1_000, &frame(&GloveMessage::Hello(INFO)), io).unwrap();
    e
}

#[test]
fn a_missing_port_is_retried_at_its_interval_and_reported_once() {
    let mut io = Io::default();
    let mut e = EdgeCore::new(timings());
    for i in 0..5 {
        let now = ms(200 * i);
        assert!(e.should_open(now));
        e.on_open_failed(now, &"no such device", &mut io);
        assert!(!e.should_open(now + ms(199)), "not before the interval");
    }
    assert_eq!(e.counters().open_failures, 5);
    assert_eq!(io.notices, vec![Notice::OpenFailed("no such device".into())]);
    assert_eq!(e.link_state(ms(1000)), LinkState::Down);
    io.port_open = true;
    e.on_opened(ms(1000), &mut io);
    assert_eq!(io.written, vec![HostMessage::Hello { protocol_version: PROTOCOL_VERSION }]);
    assert_eq!(e.link_state(ms(1001)), LinkState::Stale, "open, but the glove has not answered");
}

#[test]
fn frames_are_published_with_their_receive_stamp_and_the_device_id() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    assert_eq!(e.link_state(ms(2)), LinkState::Up);
    assert_eq!(io.notices.last(), Some(&Notice::Glove(INFO)));
    let mut bytes = state(0, 0);
    bytes.extend(state(1, 0));
    e.on_bytes(ms(10), 42_000, &bytes, &mut io).unwrap();
    e.on_bytes(ms(20), 43_000, &state(4, 0), &mut io).unwrap();
    assert_eq!(
        io.published,
        vec![(0, 42_000, INFO.device_id), (1, 42_000, INFO.device_id), (4, 43_000, INFO.device_id)]
    );
    assert_eq!(e.counters().glove_frames, 3);
    assert_eq!(e.counters().seq_gaps, 2);
}

#[test]
fn corrupt_bytes_are_counted_logged_once_and_the_next_frame_is_kept() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    for seq in 0..50 {
        let mut bytes = vec![0x17, 0x42, 0x99, 0x00];
        bytes.extend(state(seq, 0));
        e.on_bytes(ms(10 + u64::from(seq)), 1, &bytes, &mut io).unwrap();
    }
    assert_eq!(e.counters().glove_frames, 50, "every good frame after garbage survives");
    assert_eq!(e.counters().seq_gaps, 0);
    assert!(e.counters().frame_errors + e.counters().decode_errors >= 50);
    assert_eq!(io.notices.iter().filter(|n| matches!(n, Notice::Corrupt(_))).count(), 1);
}

#[test]
fn a_glove_of_another_protocol_stops_the_edge() {
    let mut io = Io::default();
    let mut e = EdgeCore::new(timings());
    io.port_open = true;
    e.on_opened(Duration::ZERO, &mut io);
    let other = DeviceInfo { protocol_version: PROTOCOL_VERSION + 1, ..INFO };
    assert_eq!(
        e.on_bytes(ms(1), 0, &frame(&GloveMessage::Hello(other)), &mut io),
        Err(ProtocolMismatch { glove: PROTOCOL_VERSION + 1 })
    );
    let refused = GloveMessage::Refused { glove_protocol_version: 9, host_protocol_version: PROTOCOL_VERSION };
    assert_eq!(e.on_bytes(ms(2), 0, &frame(&refused), &mut io), Err(ProtocolMismatch { glove: 9 }));
}

#[test]
fn feedback_is_written_at_once_and_released_once_when_it_stops() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    io.written.clear();
    for i in 0..10u32 {
        io.now_ns = 1_000_000 * u64::from(i) + 400_000;
        e.on_feedback(ms(10 * u64::from(i)), &feedback(i, 1_000_000 * u64::from(i)), &mut io);
        e.on_tick(ms(10 * u64::from(i)), &mut io);
    }
    assert_eq!(io.written.len(), 10);
    assert!(matches!(&io.written[3], HostMessage::Feedback(f) if f.seq == 4 && f.glove_seq == 3));
    assert_eq!(e.to_port.count(), 10);
    let p50 = e.to_port.quantile_us(0.5).unwrap();
    assert!((399..=401).contains(&p50), "glove frame to port on the edge's clock: {p50} us");
    assert!(!e.is_released());
    // Within the timeout nothing happens; past it, one release (the edge ticks every few milliseconds).
    ticks(&mut e, &mut io, 95, 190);
    assert_eq!(io.written.len(), 10);
    ticks(&mut e, &mut io, 191, 300);
    assert_eq!(&io.written[10..], &[HostMessage::Release]);
    assert_eq!(e.counters().releases, 1);
    assert_eq!(e.counters().releases_while_streaming, 0, "the glove sent nothing after its handshake either");
    assert_eq!(io.notices.last(), Some(&Notice::Released { after: ms(100) }));
    // Feedback comes back: written, and said once.
    e.on_feedback(ms(400), &feedback(40, 0), &mut io);
    assert_eq!(io.notices.last(), Some(&Notice::FeedbackResumed));
    assert!(!e.is_released());
}

#[test]
fn feedback_older_than_the_timeout_is_never_rendered_and_the_glove_is_released() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    io.written.clear();
    // Fresh feedback (50 ms after its glove frame): written.
    io.now_ns = 1_050_000_000;
    e.on_feedback(ms(50), &feedback(0, 1_000_000_000), &mut io);
    assert_eq!(io.written.len(), 1);
    // Then every answer arrives 210 ms after its glove frame (a 100 ms delay each way): none is written, the first
    // is reported, and since nothing fresh arrives the glove is released at the timeout as if feedback had stopped.
    for i in 1..=30u64 {
        let t_ms = 50 + 10 * i;
        io.now_ns = 1_000_000_000 + t_ms * 1_000_000;
        e.on_feedback(ms(t_ms), &feedback(i as u32, io.now_ns - 210_000_000), &mut io);
        e.on_tick(ms(t_ms), &mut io);
    }
    assert_eq!(e.counters().feedback_stale, 30);
    assert_eq!(e.counters().feedback_written, 1);
    assert!(!io.written.iter().any(|m| matches!(m, HostMessage::Feedback(f) if f.glove_seq > 0)), "stale rendered");
    assert_eq!(io.written.last(), Some(&HostMessage::Release));
    assert_eq!(e.counters().releases, 1);
    let stale: Vec<_> = io.notices.iter().filter(|n| matches!(n, Notice::FeedbackStale { .. })).collect();
    assert_eq!(stale, [&Notice::FeedbackStale { age: ms(210), timeout: ms(100) }], "reported once");
    // Fresh feedback again: written, and a later stale one is reported again.
    io.now_ns = 1_400_000_000;
    e.on_feedback(ms(400), &feedback(40, 1_395_000_000), &mut io);
    assert!(!e.is_released());
    e.on_feedback(ms(410), &feedback(41, 1_200_000_000), &mut io);
    assert_eq!(io.notices.iter().filter(|n| matches!(n, Notice::FeedbackStale { .. })).count(), 2);
}

#[test]
fn a_release_while_the_glove_streams_is_told_apart_from_a_silent_glove() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    e.on_feedback(ms(10), &feedback(0, 0), &mut io);
    // The glove keeps sending frames every 10 ms; the robot's feedback stops.
    for t in (20..=200).step_by(10) {
        e.on_bytes(ms(t), 0, &state(t as u32, 1), &mut io).unwrap();
        e.on_tick(ms(t), &mut io);
    }
    assert_eq!((e.counters().releases, e.counters().releases_while_streaming), (1, 1));
}

#[test]
fn the_force_loop_is_measured_when_the_glove_reports_feedback_applied() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    io.now_ns = 10_500_000;
    e.on_feedback(ms(10), &feedback(0, 10_000_000), &mut io);
    e.on_feedback(ms(11), &feedback(1, 10_100_000), &mut io);
    // The glove's next frame (received 9.9 ms after the first answered frame) says it applied feedback 2.
    e.on_bytes(ms(20), 20_000_000, &state(1, 2), &mut io).unwrap();
    assert_eq!(e.force_loop.count(), 1, "one measurement: feedback 2; feedback 1 was overtaken");
    let p50 = e.force_loop.quantile_us(0.5).unwrap();
    assert!((9_890..=9_910).contains(&p50), "{p50} us");
}

#[test]
fn a_full_port_counts_write_errors_and_nothing_is_written_without_a_port() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    io.full = true;
    e.on_feedback(ms(10), &feedback(0, 0), &mut io);
    assert_eq!(e.counters().write_errors, 1);
    assert_eq!(e.counters().feedback_written, 0);
    io.port_open = false;
    e.on_port_lost(ms(11), &"gone", &mut io);
    e.on_feedback(ms(12), &feedback(1, 0), &mut io);
    assert_eq!(e.counters().write_errors, 1, "no port is not a write error");
    assert!(e.should_open(ms(11)), "reopen at once");
    assert_eq!(e.link_state(ms(12)), LinkState::Down);
    assert!(e.is_released());
}

#[test]
fn a_silent_glove_gets_the_handshake_again_and_it_is_said_once() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    io.written.clear();
    e.on_tick(ms(500), &mut io);
    assert!(io.written.is_empty(), "not before the silence timeout");
    assert_eq!(e.link_state(ms(501)), LinkState::Up);
    assert_eq!(e.link_state(ms(502)), LinkState::Stale);
    for t in (600..3000).step_by(10) {
        e.on_tick(ms(t), &mut io);
    }
    let hellos = io.written.iter().filter(|m| matches!(m, HostMessage::Hello { .. })).count();
    // At 600 ms, then every time the last hello is more than 500 ms old: 1110, 1620, 2130, 2640.
    assert_eq!(hellos, 5, "every silence timeout: {:?}", io.written);
    assert_eq!(io.notices.iter().filter(|n| **n == Notice::Silent).count(), 1);
}

#[test]
fn shutdown_leaves_the_glove_without_force() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    e.on_shutdown(&mut io);
    assert_eq!(io.written.last(), Some(&HostMessage::Release));
}

#[test]
fn the_robot_leaving_releases_the_glove_at_once_and_its_return_engages_it_again() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    e.on_robot_back(ms(2), &mut io);
    assert!(!io.notices.contains(&Notice::RobotBack), "the robot's first appearance is no return");
    for i in 0..5u32 {
        e.on_feedback(ms(10 * u64::from(i)), &feedback(i, 0), &mut io);
    }
    io.written.clear();
    // 1 ms after the last feedback, far inside the 100 ms timeout: its presence went.
    e.on_robot_gone(ms(41), &mut io);
    assert_eq!(io.written, vec![HostMessage::Release]);
    assert!(e.is_released());
    assert_eq!(io.notices.last(), Some(&Notice::RobotGone));
    // The timeout then finds the glove released: no second release.
    e.on_tick(ms(200), &mut io);
    assert_eq!(io.written, vec![HostMessage::Release]);
    let c = e.counters();
    assert_eq!((c.releases, c.releases_while_streaming, c.robot_departures), (1, 0, 1));
    // A robot that comes back is said, and its feedback engages the glove again.
    e.on_robot_back(ms(300), &mut io);
    assert_eq!(io.notices.last(), Some(&Notice::RobotBack));
    e.on_feedback(ms(310), &feedback(31, 0), &mut io);
    assert!(!e.is_released());
    assert!(matches!(io.written.last(), Some(HostMessage::Feedback(_))));
}

#[test]
fn after_the_edge_itself_stalled_a_release_waits_for_the_feedback_held_up_with_it() {
    let mut io = Io::default();
    let mut e = connected(&mut io);
    for i in 0..5u64 {
        e.on_feedback(ms(10 * i), &feedback(i as u32, 0), &mut io);
        e.on_tick(ms(10 * i + 1), &mut io);
    }
    io.written.clear();
    // The edge's thread does not run from 41 ms to 200 ms (a starved machine): its next tick sees feedback 160 ms
    // old, but it is itself the reason; the feedback that arrived meanwhile is written just after.
    e.on_tick(ms(200), &mut io);
    assert!(!e.is_released(), "no release at the tick right after the edge's own stall");
    e.on_feedback(ms(205), &feedback(20, 0), &mut io);
    e.on_tick(ms(210), &mut io);
    assert!(!e.is_released() && !io.written.contains(&HostMessage::Release));
    // Feedback that really stopped is released at the timeout, the edge ticking normally again.
    ticks(&mut e, &mut io, 215, 300);
    assert!(!e.is_released(), "95 ms after the last feedback");
    ticks(&mut e, &mut io, 305, 310);
    assert!(e.is_released());
    assert_eq!(io.written.iter().filter(|m| **m == HostMessage::Release).count(), 1);
    // A stall with no feedback during it: the release comes when the grace ends, not before.
    let mut io = Io::default();
    let mut e = connected(&mut io);
    e.on_feedback(ms(10), &feedback(1, 0), &mut io);
    e.on_tick(ms(11), &mut io);
    e.on_tick(ms(300), &mut io);
    assert!(!e.is_released());
    e.on_tick(ms(319), &mut io);
    assert!(!e.is_released());
    e.on_tick(ms(321), &mut io);
    assert!(e.is_released());
}
