//! The rig under network faults (issue 11, "Proven under faults"): the robot agent in a network namespace of its
//! own, the simulated glove, the edge, the recorder and this test's observer in the root namespace, and between them a
//! namespace standing for the network, which drops, partitions or refuses packets (tests/common/netns.rs), or a
//! userspace relay that delays them (tests/common/relay.rs). Each test breaks the network in one way while the real
//! processes run, then asserts and prints, one line per stream, what got through, at what rate, with what gaps and
//! latency.
//!
//! The edge listens on `tcp/IP:P,udp/IP:P` and the robot dials both (the datagram path for the real-time streams),
//! or `tcp/` alone to compare, or, on a rig paired for the test, `tls/IP:P,quic/IP:P?rel=0` ([`Link`]). Every link
//! across the network is dialled by the robot alone: it listens only on its own loopback, and is given the
//! endpoints of the edge, the recorder and the observer, which listen on the root side's address. So each link has
//! one dialling side (zenoh issue #2806), and Zenoh dials each again when it closes, and a restarted robot redials
//! them all. (A link that only gossip made would be made once: `a_link_lost_alone_past_its_lease_is_dialled_again`.
//! That test and `setup_a` also give the process whose links close one receive thread, and hold the drop 5 s past the
//! closes: a close that blocked the thread, as Zenoh's lingering closes did, would stop its other links' streams.)
//!
//! Figures come from the processes themselves: health reports (counters, taken inside the fault's window), the
//! hand commands this test's session receives (each carries its glove frame's stamp: glove-to-hand latency), the
//! glove frames the edge publishes (whether the glove renders fresh feedback), the recording's log times, the
//! agents' stats files and their logs' timestamps (when the edge released and the robot held). All processes share
//! this machine's clock.
//!
//! A machine that cannot make namespaces (not root, no `ip netns`) skips each test with one line saying why. The
//! tests run one at a time (`rig::alone`): each is a whole rig of real-time processes, and two on two cores would
//! measure each other.

mod common;

#[path = "faults/figures.rs"]
mod figures;
#[path = "faults/recovery.rs"]
mod recovery;
#[path = "faults/rig.rs"]
mod rig;
#[path = "faults/setup_a.rs"]
mod setup_a;

use std::net::SocketAddr;
use std::time::Duration;

use common::relay::{Relay, RelayConfig};
use common::{free_port, now_ns, stall_loss_allowed};
use dexmouse_net::contracts::{EdgeLatency, RobotLatency};
use dexmouse_net::telemetry::LatencySummary;
use dexmouse_protocol::net::GloveSample;
use dexmouse_rt::stalls::StallWitness;
use figures::{Goals, Percentiles, Window, ms, percentiles, print_streams};
use rig::{
    FEEDBACK_TIMEOUT_MS, Link, Rig, STALE_MS, WAIT, alone, glove_line, glove_to_hand_ms, loop_streams, source_pauses,
    traffic, udp_share, us, window,
};

/// The durations: 30 s of loss, a 3 s partition.
const LOSS: Duration = Duration::from_secs(30);
const PARTITION: Duration = Duration::from_secs(3);
/// How long the loop runs behind the delaying relay, at each delay.
const DELAYED: Duration = Duration::from_secs(10);
/// The relay's delay each way, and its jitter: the 100 ms, whose round trip exceeds the feedback timeout,
/// and a shorter one whose round trip is within it.
const DELAY_MS: u64 = 100;
const JITTER_MS: u64 = 10;
const SHORT_DELAY_MS: u64 = 30;
const SHORT_JITTER_MS: u64 = 5;
/// Glove-to-hand p99 that a busy machine keeps, added to any delay (two CPU-bound processes beside the rig: the
/// glove's own stream then stalls and reaches the edge in bursts, up to ~125 ms p99 measured with the glove missing
/// most of its deadlines); head-of-line blocking fails it (TCP alone: 0.9 to 6.3 s at 20 % loss here). The quiet
/// machine's aim, 20 ms, is printed.
const BUSY_GLOVE_TO_HAND_P99_MS: f64 = 150.0;
/// The bound: the edge releases force within this of the feedback stopping.
const RELEASE_BOUND_MS: f64 = 200.0;
/// A stall of the machine this long or longer (a CPU that did not run the witness's real-time thread) can hold up
/// the feedback for the glove's 100 ms timeout, together with the rest of the loop.
const STALL: Duration = common::STALL;
/// The robot holds at its stale timeout plus one hand-loop tick (5 ms at 200 Hz); allowed on a busy machine.
const HOLD_SLACK_MS: f64 = 50.0;
/// After a partition heals, the datagram path carries fresh samples again within this (measured 20 to 70 ms, also
/// beside two CPU-bound processes; TCP alone took about 0.7 s, its retransmission backing off).
const RESUME_BOUND_MS: f64 = 2_000.0;
/// The same over QUIC (a paired rig): 1.4 to 2.0 s measured, most likely because QUIC sends its datagrams under its
/// loss recovery, whose probe timeout doubles with every unanswered probe through the partition, so its first probe
/// after the heal can come up to about the partition's length later; Zenoh 1.10 exposes no setting of quinn's for it.
const QUIC_RESUME_BOUND_MS: f64 = 2.0 * PARTITION.as_secs_f64() * 1e3;
/// Zenoh's link lease (its default; `TUNING` keeps it): a link that hears nothing for this long is closed.
const LEASE: Duration = Duration::from_secs(10);
/// A restarted robot (process start included) is back in the loop, and in the recording, within this.
const RESTART_BOUND_MS: f64 = 10_000.0;

/// Prints how long the edge's glove put took (its receive stamp to the put returned) over the whole run: what the
/// queue settings trade (`TUNING`: a put waits up to 20 ms for a free batch before it drops).
fn print_put(put: &LatencySummary) {
    println!(
        "  the edge's glove put (receive -> put returned, whole run): p50 {:.3} / p99 {:.3} / max {:.2} ms",
        us(put.p50_us),
        us(put.p99_us),
        us(put.max_us)
    );
}

/// Random loss of `p` each way for [`LOSS`] on an established session.
fn loss(name: &str, link: Link, p: f64) {
    let _alone = alone();
    let Some(mut rig) = Rig::start(name, link) else { return };
    rig.start_robot(&rig.edge_endpoints());
    rig.wait_loop("before the loss");
    rig.wait_recorder_takes_robot(0);

    let before = rig.net.counts();
    rig.net.drop_randomly(p);
    let on_ns = now_ns();
    let witness = StallWitness::start();
    std::thread::sleep(LOSS); // the fault's duration
    let off_ns = now_ns();
    let seen = witness.finish();
    let stalls = seen.at_least(STALL);
    // Each stall of the machine may cost a stream about 100 ms (what the transmit queues hold), of the window's
    // share, and holds up the frames behind it for as long as it lasts.
    let stall_share = stalls as f64 * 0.1 / LOSS.as_secs_f64();
    let stall_ms = common::longest_stall_ms(&seen);
    let counts = rig.net.counts().since(&before);
    let dropped = rig.net.heal();
    // The session goes on by itself once the loss ends; over TCP alone that may take a backed-off retransmission
    // or a lease's expiry and a new link (the comparison's point), so it gets longer.
    rig.wait_loop_within("after the loss", if link.datagram() { WAIT } else { 4 * WAIT });
    let robot = window(&rig.robot_health, on_ns, off_ns, "robot");
    let edge = window(&rig.edge_health, on_ns, off_ns, "edge");
    let (latencies, commands_got, commands_sent) = glove_to_hand_ms(&rig.commands, on_ns, off_ns);
    let (robot_stats, _) = rig.stop_robot();
    let run = rig.finish();

    let g2h = percentiles(&latencies);
    let robot_l = RobotLatency::from_stats(&robot_stats).unwrap();
    let edge_l = EdgeLatency::from_stats(&run.edge).unwrap();
    let streams = loop_streams(&rig, &robot, &edge, &run.recording, (on_ns, off_ns), (commands_got, commands_sent));
    println!(
        "faults::{name} ({}, {:.0} % random drop each way for {:.1} s; {dropped} packets dropped)",
        link.name(),
        p * 100.0,
        ms(off_ns - on_ns) / 1e3
    );
    print_streams(&streams);
    println!(
        "  glove->hand in the window (robot stamps, this test's commands) p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        g2h.p50, g2h.p99, g2h.max
    );
    println!(
        "  whole run (stats): glove->hand p50 {:.2} / p99 {:.2} ms; feedback at the port p50 {:.2} / p99 {:.2} ms; \
         force loop p50 {:.2} / p99 {:.2} ms",
        us(robot_l.glove_to_hand.p50_us),
        us(robot_l.glove_to_hand.p99_us),
        us(edge_l.feedback_to_port.p50_us),
        us(edge_l.feedback_to_port.p99_us),
        us(edge_l.force_loop.p50_us),
        us(edge_l.force_loop.p99_us)
    );
    print_put(&edge_l.receive_to_put);
    let (releases, streaming, holds) =
        (edge.delta("releases"), edge.delta("releases_while_streaming"), robot.delta("holds"));
    let (pauses, longest_pause_ms) = source_pauses(&rig.gloves, on_ns, off_ns, STALE_MS as f64);
    println!(
        "  edge releases {releases} ({streaming} while the glove streamed); robot holds {holds}; the machine \
         stalled {stalls} times for {} ms or more",
        STALL.as_millis()
    );
    println!(
        "  before the network: {}; the edge's glove stream paused {pauses} times for {STALE_MS} ms or more \
         (longest {longest_pause_ms:.0} ms)",
        glove_line(&run.glove)
    );
    println!("  network (window): {}", traffic(&counts, &["edge", "recorder", "test"]));

    // The streams go on whatever the link: every one keeps a share, and the loop ran again after the loss (above).
    for s in &streams {
        assert!(s.fraction() >= 0.10, "{name}: {} stopped under loss: {}", s.name, s.line());
    }
    let (udp_to, udp_from) = udp_share(&counts, "edge");
    let mut goals = Goals::default();
    if link.datagram() {
        goals.require(
            udp_to >= 0.5 && udp_from >= 0.5,
            format!(
                "the real-time streams take the datagram path: UDP {:.0} % of the packets to the robot, {:.0} % from it",
                udp_to * 100.0,
                udp_from * 100.0
            ),
        );
    }
    let least = 0.75 - stall_share;
    for s in &streams {
        goals.require(
            s.fraction() >= least,
            format!("{} keeps at least {:.1} %: {:.1} %", s.name, least * 100.0, s.fraction() * 100.0),
        );
    }
    goals.aim(g2h.p99 < 20.0, format!("glove->hand p99 under 20 ms: {:.2} ms", g2h.p99));
    let p99_bound = BUSY_GLOVE_TO_HAND_P99_MS + stall_ms;
    goals.require(
        g2h.p99 < p99_bound,
        format!(
            "glove->hand p99 under {p99_bound:.0} ms (a busy machine's bound, and the longest stall): {:.2} ms",
            g2h.p99
        ),
    );
    // With 20 % loss each way, ten round trips lost in a row (what the 100 ms timeouts take) happen about once in
    // 30,000 frames. What else stops the feedback is the glove's own stream pausing (the glove or its serial link
    // stalled on a busy machine, counted above, before any network): the robot holds, and the edge releases, maybe
    // as the stream resumes ("while streaming"), and the machine itself stalling (a vCPU its host withheld for
    // about 100 ms, seen by the witness). Beyond those, at most two.
    goals.require(
        streaming <= pauses + stalls + 2 && holds <= pauses + stalls + 2,
        format!(
            "force released only when feedback stops: {streaming} releases while streaming, {holds} holds for \
             {pauses} pauses of the glove's own stream and {stalls} stalls of the machine"
        ),
    );
    goals.finish(name, link.datagram());
}

#[test]
fn loss_of_5_percent_on_the_datagram_path_keeps_every_stream() {
    loss("loss_5", Link::Datagram, 0.05);
}

#[test]
fn loss_of_20_percent_on_the_datagram_path_keeps_every_stream() {
    loss("loss_20", Link::Datagram, 0.20);
}

/// The same loss on a paired rig: TLS and QUIC datagrams, mutual authentication and the access policy on every link
/// (what a lab's Wi-Fi should carry).
#[test]
fn loss_of_20_percent_on_a_paired_rig_over_quic_datagrams_keeps_every_stream() {
    loss("loss_20_quic", Link::Secured, 0.20);
}

/// The same loss over TCP alone: the goals are printed (met or not: head-of-line blocking), only the streams going
/// on is asserted.
#[test]
fn loss_of_20_percent_over_tcp_alone_for_comparison() {
    loss("loss_20_tcp", Link::Tcp, 0.20);
}

/// One phase of the delay test: the relay's delay each way, and the figures of its window.
struct Delayed {
    delay_ms: u64,
    jitter_ms: u64,
    robot: Window,
    edge: Window,
    g2h: Percentiles,
    commands: (u64, u64),
    window: (u64, u64),
    /// Glove frames in the window, and how many rendered fresh feedback.
    frames: u64,
    fresh: u64,
    pauses: u64,
    /// Stalls of the machine in the window (the witness's, [`STALL`] or longer).
    stalls: u64,
}

/// Sets the relay's delay, waits until it is on the glove's way (a hand command at least that late) and the glove
/// shows its effect (fresh feedback if `rendered`, else none), then lets the loop run [`DELAYED`] and takes the
/// window's figures.
fn delayed(rig: &Rig, relay: &Relay, delay_ms: u64, jitter_ms: u64, rendered: bool) -> Delayed {
    relay.set_delay(Duration::from_millis(delay_ms), Duration::from_millis(jitter_ms));
    let set_ns = now_ns();
    let late_ns = (delay_ms - jitter_ms) * 1_000_000;
    rig.commands.wait_until(WAIT, &format!("a hand command {delay_ms} ms late"), |c| {
        c.iter().any(|(_, c)| c.header.stamp_ns > set_ns && c.header.stamp_ns - c.glove_stamp_ns >= late_ns)
    });
    let late_seen_ns = now_ns();
    let what = if rendered { "fresh feedback" } else { "no fresh feedback (released)" };
    rig.gloves.wait_until(WAIT, &format!("the glove rendering {what} at {delay_ms} ms"), |g| {
        g.iter().any(|(_, g)| g.header.stamp_ns > late_seen_ns && g.state.feedback.stale != rendered)
    });
    let on_ns = now_ns();
    let witness = StallWitness::start();
    std::thread::sleep(DELAYED); // how long the loop runs delayed
    let off_ns = now_ns();
    let stalls = witness.finish().at_least(STALL);
    let robot = window(&rig.robot_health, on_ns, off_ns, "robot");
    let edge = window(&rig.edge_health, on_ns, off_ns, "edge");
    let (latencies, got, sent) = glove_to_hand_ms(&rig.commands, on_ns, off_ns);
    let (frames, fresh) = {
        let seen = rig.gloves.seen();
        let inside: Vec<&GloveSample> =
            seen.iter().map(|(_, g)| g).filter(|g| (on_ns..=off_ns).contains(&g.header.stamp_ns)).collect();
        (inside.len() as u64, inside.iter().filter(|g| !g.state.feedback.stale).count() as u64)
    };
    let (pauses, _) = source_pauses(&rig.gloves, on_ns, off_ns, STALE_MS as f64);
    Delayed {
        delay_ms,
        jitter_ms,
        robot,
        edge,
        g2h: percentiles(&latencies),
        commands: (got, sent),
        window: (on_ns, off_ns),
        frames,
        fresh,
        pauses,
        stalls,
    }
}

/// Prints a phase; checks what holds whatever the delay: the hand follows the glove late by the delay and no later,
/// nothing is lost, nothing holds or releases but for the glove's own stream pausing.
fn check_delayed(rig: &Rig, run: &rig::Finished, d: &Delayed) {
    let streams = loop_streams(rig, &d.robot, &d.edge, &run.recording, d.window, d.commands);
    let (written, stale, received) =
        (d.edge.delta("feedback_written"), d.edge.delta("feedback_stale"), d.edge.delta("feedback_received"));
    let (streaming, holds) = (d.edge.delta("releases_while_streaming"), d.robot.delta("holds"));
    println!(
        "  {} ms ± {} ms each way, {:.1} s: glove->hand p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms",
        d.delay_ms,
        d.jitter_ms,
        ms(d.window.1 - d.window.0) / 1e3,
        d.g2h.p50,
        d.g2h.p99,
        d.g2h.max
    );
    print_streams(&streams);
    println!(
        "    feedback at the edge: {received} received, {written} written, {stale} dropped as older than the \
         {FEEDBACK_TIMEOUT_MS} ms timeout; the glove rendered fresh feedback in {} of {} frames",
        d.fresh, d.frames
    );
    println!(
        "    edge releases while streaming {streaming}; robot holds {holds}; the glove's own stream paused {} times; \
         the machine stalled {} times",
        d.pauses, d.stalls
    );
    // The feedback's count is from two agents' reports (interpolated): looser than the others, counted by sequence.
    // Beyond that share, each stall of the machine the witness saw may cost 100 ms of a stream, as everywhere in
    // the suite (`common::stall_loss_allowed`): a publisher whose threads do not run that long drops toward the
    // recorder after its 20 ms queue (a stress run lost 109 of 1,860 hand states in 17 stalls).
    for s in &streams {
        let least = if s.name.starts_with("glove/feedback") { 0.85 } else { 0.95 };
        let rate_per_s = if s.seconds > 0.0 { s.sent as f64 / s.seconds } else { 0.0 };
        let allowed = stall_loss_allowed(d.stalls, rate_per_s).max(((1.0 - least) * s.sent as f64).floor() as u64);
        let lost = s.sent.saturating_sub(s.received);
        assert!(
            lost <= allowed,
            "delay is no loss: {} ({lost} lost, {allowed} allowed for {} stalls of the machine)",
            s.line(),
            d.stalls
        );
    }
    let (delay, jitter) = (d.delay_ms as f64, d.jitter_ms as f64);
    assert!(d.g2h.p50 >= delay - jitter, "the delay is on the glove's way: glove->hand p50 {:.1} ms", d.g2h.p50);
    let bound = delay + jitter + BUSY_GLOVE_TO_HAND_P99_MS;
    assert!(d.g2h.p99 <= bound, "glove->hand stays bounded by {bound} ms: p99 {:.1} ms", d.g2h.p99);
    // A queue that delays without losing keeps the arrivals' spacing: nothing goes stale but for the glove's own
    // stream pausing (on a busy machine) or the machine stalling (seen by the witness); the release after such a
    // pause may come as the stream resumes, the feedback for the new frames being a round trip behind.
    let excused = d.pauses + d.stalls + 1;
    assert!(
        streaming <= excused && holds <= excused,
        "{streaming} releases while streaming, {holds} holds for {} pauses of the glove's stream and {} stalls of \
         the machine, under delay alone",
        d.pauses,
        d.stalls
    );
}

/// The force loop under added delay: a round trip within the feedback timeout slows it but it stays bounded and
/// rendered; beyond the timeout (100 ms each way), feedback still arrives but none of it is rendered.
#[test]
fn added_delay_slows_the_force_loop_within_bounds_and_stale_feedback_is_never_rendered() {
    let _alone = alone();
    let Some(mut rig) = Rig::start("delay", Link::Datagram) else { return };
    let ip = rig.net.root_ip;
    let relay_port = free_port();
    rig.net.count_port("relay", relay_port);
    let config = RelayConfig {
        delay: Duration::from_millis(SHORT_DELAY_MS),
        jitter: Duration::from_millis(SHORT_JITTER_MS),
        seed: 0x5EED,
    };
    let relay = Relay::start(SocketAddr::from((ip, relay_port)), SocketAddr::from((ip, rig.edge_port)), true, config)
        .expect("starting the relay");
    // Gossip tells the robot the edge's own address: refuse it there, so that everything goes through the relay.
    rig.net.reject_from_robot(rig.edge_port);
    rig.start_robot(&rig.link.endpoints(ip, relay_port));
    rig.wait_loop("through the relay");
    let short = delayed(&rig, &relay, SHORT_DELAY_MS, SHORT_JITTER_MS, true);
    let long = delayed(&rig, &relay, DELAY_MS, JITTER_MS, false);
    rig.stop_robot();
    let run = rig.finish();
    let (tcp_connections, udp_datagrams, tcp_bytes) =
        (relay.tcp_connections(), relay.udp_datagrams(), relay.tcp_bytes());
    drop(relay);

    let edge_l = EdgeLatency::from_stats(&run.edge).unwrap();
    let f = |l: LatencySummary| {
        let [p50, p90, p99, max] = [l.p50_us, l.p90_us, l.p99_us, l.max_us].map(us);
        format!("p50 {p50:.1} / p90 {p90:.1} / p99 {p99:.1} / max {max:.1} ms")
    };
    println!(
        "faults::delay (tcp+udp through a relay; it carried {tcp_connections} TCP connections, {tcp_bytes} bytes, \
         {udp_datagrams} datagrams)"
    );
    check_delayed(&rig, &run, &short);
    check_delayed(&rig, &run, &long);
    println!(
        "  rendered feedback only (the whole run): force loop (glove frame -> force applied) {}",
        f(edge_l.force_loop)
    );
    println!("  age of the feedback written to the glove, since its glove frame {}", f(edge_l.feedback_to_port));
    println!("  and since the robot computed it {}", f(edge_l.robot_to_port));
    println!("  {}", glove_line(&run.glove));

    assert!(tcp_connections >= 1, "the robot's stream link went through the relay");
    assert!(udp_datagrams > 1000, "the real-time streams took the datagram path through the relay: {udp_datagrams}");
    // Within the timeout: the feedback is rendered, late by the round trip, bounded. (A busy machine's stalls make
    // some of it older than the timeout, and the edge rightly drops that: 85 % was written beside two CPU-bound
    // processes, all of it on a quiet machine.)
    let (written, received) = (short.edge.delta("feedback_written"), short.edge.delta("feedback_received"));
    assert!(
        written as f64 >= 0.75 * received as f64,
        "feedback within the timeout is rendered: {written} of {received}"
    );
    let (delay, jitter) = (SHORT_DELAY_MS as f64, SHORT_JITTER_MS as f64);
    let force_p50 = us(edge_l.force_loop.p50_us);
    // Late by the round trip both ways and one glove cycle (10 ms) to apply, and no more (with room for a busy
    // machine): its median. Its tail is the glove's own: beside two CPU-bound processes the glove stalls (for up to
    // seconds, before any network) and reports the force applied as late.
    assert!(force_p50 >= 2.0 * (delay - jitter), "the delay is on the force loop both ways: p50 {force_p50:.1} ms");
    assert!(force_p50 <= 2.0 * (delay + jitter) + 10.0 + 50.0, "the force loop stays bounded: p50 {force_p50:.1} ms");
    // Beyond it: feedback arrives (checked with the streams above), none is rendered, the glove is without force.
    let (written, stale) = (long.edge.delta("feedback_written"), long.edge.delta("feedback_stale"));
    assert_eq!(written, 0, "feedback older than the timeout is not written to the glove ({stale} dropped)");
    assert_eq!(long.fresh, 0, "the glove renders no stale force: {} of {} frames", long.fresh, long.frames);
    // And over the whole run, what was written was within the timeout. Its p90: the age is taken after the write,
    // so a thread preempted around the write (on a busy machine) shows as older; p99 and the largest are printed.
    let age_p90_ms = us(edge_l.feedback_to_port.p90_us);
    assert!(
        age_p90_ms <= FEEDBACK_TIMEOUT_MS as f64,
        "feedback older than the timeout was rendered: p90 of the written feedback's age {age_p90_ms:.1} ms"
    );
}
