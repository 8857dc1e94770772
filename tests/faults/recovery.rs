//! A partition and a killed robot: the session heals, or a new robot is taken back, without restarting anything
//! else (issue 11, "Proven under faults"; the rig and the figures as in the other fault tests, `tests/faults.rs`).

use dexmouse_net::contracts::{EdgeCounters, EdgeLatency, RobotCounters};
use dexmouse_net::session::ZENOH_RUNTIME_AGENTS;
use dexmouse_protocol::net::GloveSample;
use dexmouse_rt::stalls::StallWitness;
use nix::sys::signal::Signal;

use super::common::{longest_stall_ms, now_ns, wait_exit, wait_for};
use super::figures::{self, logged_at, ms};
use super::rig::{FEEDBACK_TIMEOUT_MS, Link, Rig, STALE_MS, WAIT, alone, source_pauses};
use super::{
    HOLD_SLACK_MS, LEASE, PARTITION, QUIC_RESUME_BOUND_MS, RELEASE_BOUND_MS, RESTART_BOUND_MS, RESUME_BOUND_MS,
    print_put,
};

#[test]
fn a_3_s_partition_releases_the_glove_holds_the_hand_and_heals_without_restarts() {
    partition("partition", Link::Datagram);
}

/// The same on a paired rig: QUIC's connection and the TLS one outlive the partition (or are redialled) as well.
#[test]
fn a_3_s_partition_of_a_paired_rig_over_quic_heals_without_restarts() {
    partition("partition_quic", Link::Secured);
}

/// A [`PARTITION`] of the network on an established session, over `link`.
fn partition(name: &str, link: Link) {
    let _alone = alone();
    let Some(mut rig) = Rig::start(name, link) else { return };
    rig.start_robot(&rig.edge_endpoints());
    rig.wait_loop("before the partition");
    rig.wait_recorder_takes_robot(0);
    rig.gloves.wait_until(WAIT, "the glove rendering fresh feedback before the partition", |g| {
        g.last().is_some_and(|(_, g)| !g.state.feedback.stale)
    });

    // The rule takes effect between these two (the iptables command takes milliseconds, more on a busy machine).
    let witness = StallWitness::start();
    let cut_ns = now_ns();
    rig.net.partition();
    let cut_done_ns = now_ns();
    std::thread::sleep(PARTITION); // the partition's duration
    let heal_ns = now_ns();
    let dropped = rig.net.heal();
    let stall_ms = longest_stall_ms(&witness.finish());
    // Resumed: a glove frame captured after the heal commanded the hand, the robot's feedback for one crossed back
    // (to this test's session, as to the edge), and the glove renders fresh feedback.
    rig.commands.wait_until(WAIT, "a hand command for a glove frame taken after the heal", |c| {
        c.iter().any(|(_, c)| c.glove_stamp_ns > heal_ns)
    });
    rig.feedback.wait_until(WAIT, "feedback for a glove frame taken after the heal", |f| {
        f.iter().any(|(_, f)| f.glove_stamp_ns > heal_ns)
    });
    rig.gloves.wait_until(WAIT, "the glove rendering fresh feedback after the heal", |g| {
        g.iter().any(|(_, g)| g.header.stamp_ns > heal_ns && !g.state.feedback.stale)
    });
    rig.wait_loop("after the heal");
    // And the recorder records the robot again: its links to the robot recover on their own (over QUIC, each
    // connection's loss recovery on its own schedule, so later than the edge's in some runs).
    rig.wait_recorder_takes_robot(heal_ns);
    let robot = rig.robot.as_mut().unwrap();
    for p in [robot, &mut rig.edge, &mut rig.glove, &mut rig.recorder] {
        assert!(p.is_running(), "the {} runs on through the partition: {}", p.name, p.log_text());
    }
    let (robot_stats, robot_log) = rig.stop_robot();
    let edge_log = rig.edge.log_text();
    let run = rig.finish();

    let hand_back_ns =
        rig.commands.seen().iter().map(|(_, c)| c).find(|c| c.glove_stamp_ns > heal_ns).unwrap().header.stamp_ns;
    // When the first feedback for a post-heal glove frame arrived here (its own stamp is the robot's, before its put).
    let feedback_back_ns = rig.feedback.seen().iter().find(|(_, f)| f.glove_stamp_ns > heal_ns).unwrap().0;
    let gloves: Vec<GloveSample> = rig.gloves.seen().iter().map(|(_, g)| g.clone()).collect();
    let force_back_ns =
        gloves.iter().find(|g| g.header.stamp_ns > heal_ns && !g.state.feedback.stale).unwrap().header.stamp_ns;
    // The release, as the glove reports it: its first frame after the cut without fresh feedback; and the last frame
    // before it in which the glove applied a new feedback message.
    let released = gloves.iter().find(|g| g.header.stamp_ns > cut_ns && g.state.feedback.stale);
    let released_ns = released.expect("the glove reported its force released during the partition").header.stamp_ns;
    let last_feedback_ns = gloves
        .windows(2)
        .filter(|w| w[1].header.stamp_ns < released_ns && w[1].state.feedback_seq != w[0].state.feedback_seq)
        .map(|w| w[1].header.stamp_ns)
        .next_back()
        .unwrap_or(cut_ns);
    let edge_released_ns = logged_at(&edge_log, "released the glove's force").into_iter().find(|&t| t > cut_ns);
    // The hold, as the robot logged it; the last hand command this test got before it was written at or before the
    // robot's last glove frame (so the hold's delay from that frame is at most this).
    let held_ns = logged_at(&robot_log, "holding the hand where it is").into_iter().find(|&t| t > cut_ns);
    let held_ns = held_ns.unwrap_or_else(|| panic!("the robot logged no hold after the cut:\n{robot_log}"));
    let last_command_ns =
        rig.commands.seen().iter().map(|(_, c)| c.header.stamp_ns).filter(|&t| t < held_ns).max().unwrap();
    // The network's part: both ways carry fresh samples again. (The glove's force follows once the feedback is fresh
    // at the edge, on a busy machine later: its age is checked against the timeout.)
    let resumed_ms = ms(hand_back_ns.max(feedback_back_ns) - heal_ns);
    let edge_c = EdgeCounters::from_stats(&run.edge).unwrap();
    let robot_c = RobotCounters::from_stats(&robot_stats).unwrap();
    let put = &EdgeLatency::from_stats(&run.edge).unwrap().receive_to_put;

    let hand_state = run.recording.messages(&rig.topic(&rig.keys.hand_state()));
    let hand_gap = figures::longest_gap(hand_state);
    let after_heal = hand_state.iter().filter(|(_, t)| *t > heal_ns).count();
    let recorded = run.recording.stream_in(
        "hand/state robot -> recorder (whole episode)",
        &rig.topic(&rig.keys.hand_state()),
        0,
        u64::MAX,
    );
    println!(
        "faults::{name} ({}, everything dropped both ways for {:.1} s; {dropped} packets dropped)",
        rig.link.name(),
        ms(heal_ns - cut_ns) / 1e3
    );
    println!(
        "  release: the glove without fresh feedback {:.1} ms after it last applied feedback, the edge logged its \
         release after {} ms ({:.1} and {} ms after the cut began; the rule took {:.1} ms to apply)",
        ms(released_ns.saturating_sub(last_feedback_ns)),
        edge_released_ns.map_or("(none)".to_owned(), |t| format!("{:.1}", ms(t.saturating_sub(last_feedback_ns)))),
        ms(released_ns - cut_ns),
        edge_released_ns.map_or("(none)".to_owned(), |t| format!("{:.1}", ms(t - cut_ns))),
        ms(cut_done_ns - cut_ns)
    );
    println!(
        "  hold: the robot held {:.1} ms after the last hand command this test got from it ({:.1} ms after the cut)",
        ms(held_ns - last_command_ns),
        ms(held_ns.saturating_sub(cut_ns))
    );
    println!(
        "  resume after the heal: a fresh glove frame commanded the hand after {:.1} ms, its feedback was back \
         across the network after {:.1} ms, the glove rendered fresh feedback after {:.1} ms",
        ms(hand_back_ns - heal_ns),
        ms(feedback_back_ns.saturating_sub(heal_ns)),
        ms(force_back_ns.saturating_sub(heal_ns))
    );
    println!(
        "  counts: edge releases {} ({} while streaming), robot departures {}; robot holds {}",
        edge_c.releases, edge_c.releases_while_streaming, edge_c.robot_departures, robot_c.holds
    );
    print_put(put);
    println!(
        "  recording: hand/state longest arrival gap {:.0} ms, {} messages after the heal; {}",
        hand_gap,
        after_heal,
        recorded.line()
    );

    // Measured from the last feedback the glove applied: when the feedback really stopped (the rule's own start
    // is known only to within the command's duration).
    // The bounds grow by the longest stall of the machine the witness saw during the partition, if any.
    let after_feedback_ms = ms(released_ns.saturating_sub(last_feedback_ns));
    let release_bound_ms = RELEASE_BOUND_MS + stall_ms;
    assert!(
        after_feedback_ms <= release_bound_ms,
        "the glove's force released within {release_bound_ms:.0} ms: {after_feedback_ms:.1}"
    );
    let edge_released_ns = edge_released_ns.unwrap_or_else(|| panic!("the edge logged no release:\n{edge_log}"));
    let edge_ms = ms(edge_released_ns.saturating_sub(last_feedback_ns));
    assert!(
        edge_ms <= release_bound_ms,
        "the edge released within {release_bound_ms:.0} ms of the last feedback: {edge_ms:.1} ms"
    );
    let hold_ms = ms(held_ns - last_command_ns);
    assert!(
        hold_ms <= STALE_MS as f64 + HOLD_SLACK_MS + stall_ms,
        "the hand held within its stale timeout of the last glove frame: {hold_ms:.1} ms (stalls: {stall_ms:.0} ms)"
    );
    let bound_ms = if link == Link::Secured { QUIC_RESUME_BOUND_MS } else { RESUME_BOUND_MS };
    assert!(resumed_ms <= bound_ms, "the session resumed within {bound_ms} ms: {resumed_ms:.1} ms");
    assert!(run.recording.complete, "the recorder finished its episode's file");
    assert_eq!(run.index.lines().count(), 1, "the episode is indexed: {}", run.index);
    assert!(hand_gap >= 2_000.0, "the recording shows the partition as a gap: {hand_gap:.0} ms");
    assert!(after_heal > 100, "the recording goes on after the heal: {after_heal} hand states");
}

#[test]
fn a_killed_robot_restarts_and_the_edge_and_the_recorder_take_it_back() {
    restart("restart", Link::Datagram);
}

/// The same on a paired rig: the new robot's TLS and QUIC handshakes, the old one's QUIC connection left to time out.
#[test]
fn a_killed_robot_of_a_paired_rig_restarts_and_is_taken_back_over_quic() {
    restart("restart_quic", Link::Secured);
}

/// The robot SIGKILLed on an established session over `link`, then started again at once.
fn restart(name: &str, link: Link) {
    let _alone = alone();
    let Some(mut rig) = Rig::start(name, link) else { return };
    rig.start_robot(&rig.edge_endpoints());
    rig.wait_loop("the first robot");
    rig.wait_recorder_takes_robot(0);

    let witness = StallWitness::start();
    let kill_ns = now_ns();
    let mut first = rig.robot.take().unwrap();
    first.signal(Signal::SIGKILL);
    wait_exit(&mut first.child, WAIT);
    rig.old_robots.push(first);
    rig.gloves.wait_until(WAIT, "the glove released after the kill", |g| {
        g.iter().any(|(_, g)| g.header.stamp_ns > kill_ns && g.state.feedback.stale)
    });
    let stall_ms = longest_stall_ms(&witness.finish());
    let restart_ns = now_ns();
    rig.start_robot(&rig.edge_endpoints());
    rig.gloves.wait_until(WAIT, "the glove rendering the new robot's feedback", |g| {
        g.iter().any(|(_, g)| g.header.stamp_ns > restart_ns && !g.state.feedback.stale)
    });
    rig.wait_loop("the new robot");
    rig.wait_recorder_takes_robot(restart_ns);
    // The old robot's session outlives it on the datagram link, which has no close, until its lease: the new
    // robot must drive on through that session's end.
    let lease_over_ns = kill_ns + LEASE.as_nanos() as u64 + 2_000_000_000;
    rig.edge_health.wait_until(WAIT, "an edge report 2 s past the old robot's lease", |h| {
        h.iter().any(|(_, r)| r.header.stamp_ns > lease_over_ns)
    });
    rig.wait_loop("after the old robot's lease");
    for p in [&mut rig.edge, &mut rig.glove, &mut rig.recorder] {
        assert!(p.is_running(), "the {} runs on: {}", p.name, p.log_text());
    }
    let stop_ns = now_ns();
    let counted = |name| rig.edge_health.counter(name).unwrap_or(0);
    let (releases, departures) = (counted("releases"), counted("robot_departures"));
    rig.stop_robot();
    let edge_log = rig.edge.log_text();
    let run = rig.finish();

    let gloves: Vec<GloveSample> = rig.gloves.seen().iter().map(|(_, g)| g.clone()).collect();
    let released_ns =
        gloves.iter().find(|g| g.header.stamp_ns > kill_ns && g.state.feedback.stale).unwrap().header.stamp_ns;
    let back_ns =
        gloves.iter().find(|g| g.header.stamp_ns > restart_ns && !g.state.feedback.stale).unwrap().header.stamp_ns;
    let stale_after_back =
        gloves.iter().filter(|g| (back_ns..stop_ns).contains(&g.header.stamp_ns) && g.state.feedback.stale).count();
    let (pauses, _) = source_pauses(&rig.gloves, back_ns, stop_ns, FEEDBACK_TIMEOUT_MS as f64);
    let left = logged_at(&edge_log, "the robot agent left the rig");
    let back = logged_at(&edge_log, "the robot agent is back on the rig");
    let hand_state = run.recording.messages(&rig.topic(&rig.keys.hand_state()));
    let recorder_back_ns = hand_state.iter().map(|&(_, t)| t).find(|&t| t > restart_ns);
    let restarts = hand_state.windows(2).filter(|w| w[1].0 < w[0].0).count();
    let since_kill = |t: &u64| format!("{:.1} ms", ms(t.saturating_sub(kill_ns)));
    println!("faults::{name} ({}; the robot SIGKILLed, then started again at once)", rig.link.name());
    println!("  the glove without fresh feedback {:.1} ms after the kill", ms(released_ns - kill_ns));
    println!(
        "  the edge logged the robot leaving at {:?} and back at {:?} after the kill",
        left.iter().filter(|&&t| t > kill_ns && t < stop_ns).map(since_kill).collect::<Vec<_>>(),
        back.iter().filter(|&&t| t > kill_ns && t < stop_ns).map(since_kill).collect::<Vec<_>>()
    );
    println!(
        "  from the restart: the glove rendered the new robot's feedback after {:.1} ms, the recorder recorded its \
         hand state after {} (process start included)",
        ms(back_ns - restart_ns),
        recorder_back_ns.map_or("(never)".to_owned(), |t| format!("{:.1} ms", ms(t - restart_ns)))
    );
    println!(
        "  edge until the new robot stopped: releases {releases}, robot departures {departures}; \
         {stale_after_back} glove frames without fresh feedback after the new robot's came ({pauses} pauses of the \
         glove's own stream); recording: hand/state \
         restarts its sequence {restarts} time(s)"
    );

    let release_bound_ms = RELEASE_BOUND_MS + stall_ms;
    assert!(
        ms(released_ns - kill_ns) <= release_bound_ms,
        "the glove released within {release_bound_ms:.0} ms of the robot's death: {:.1} ms",
        ms(released_ns - kill_ns)
    );
    assert!(ms(back_ns - restart_ns) <= RESTART_BOUND_MS, "the edge took the new robot back");
    let recorder_back_ns = recorder_back_ns.expect("the recorder recorded the new robot");
    assert!(ms(recorder_back_ns - restart_ns) <= RESTART_BOUND_MS, "the recorder took the new robot back");
    // The old robot's session ends (its lease) while the new one drives: the edge must not take the robot for gone.
    let gone_while_driving = left.iter().filter(|&&t| t > back_ns && t < stop_ns).count();
    assert_eq!(gone_while_driving, 0, "the edge took the robot for gone while the new one drove:\n{edge_log}");
    assert!(run.recording.complete && restarts >= 1, "one episode holds both robots' hand states");
}

/// One link lost alone, past its lease, while the rest of the mesh stays up: every packet of the robot's links to
/// this test's session (which takes its hand commands) dropped until both ends closed them. Zenoh dials a peer that
/// gossip told it of only on news of that peer, which the rest of the mesh, unchanged, never gives: a link that
/// only gossip made stays closed. (This rig's robot used to reach the test's session by gossip, and in one CI run
/// of `loss_of_20_percent_over_tcp_alone_for_comparison` lost it for good.) The robot is given the endpoint
/// ([`Rig::start_robot`]), so Zenoh dials it again.
#[test]
fn a_link_lost_alone_past_its_lease_is_dialled_again() {
    use dexmouse_net::zenoh::Wait;
    let _alone = alone();
    let Some(mut rig) = Rig::start("lost_link", Link::Datagram) else { return };
    // The robot with one receive thread: had closing the cut TCP link blocked it (Zenoh's links lingered up to
    // 10 s in `close`: third_party/zenoh-link-tcp/README.md), the robot would stop taking the glove's frames, and
    // the recorder would find its hand commands and feedback silent.
    let runtime =
        format!("{}, rx: (worker_threads: 1))", ZENOH_RUNTIME_AGENTS.strip_suffix(")").unwrap_or(ZENOH_RUNTIME_AGENTS));
    rig.start_robot_with_env(&rig.edge_endpoints(), &[("ZENOH_RUNTIME", runtime.as_str())]);
    rig.wait_loop("before the cut");
    rig.wait_recorder_takes_robot(0);
    let robot_ip = rig.net.robot_ip.to_string();
    let links_to_robot =
        |rig: &Rig| rig._session.info().links().wait().filter(|l| l.dst().to_string().contains(&robot_ip)).count();
    assert!(links_to_robot(&rig) >= 1, "the robot dialled this test's session");
    let test_link = format!("link down to tcp/{}:{}", rig.net.root_ip, rig.test_port);
    let robot_log = |rig: &Rig| rig.robot.as_ref().unwrap().log_text();

    let written = rig.edge_health.counter("feedback_written").unwrap_or(0);
    let cut_ns = now_ns();
    rig.net.partition_port(rig.test_port);
    // The rest of the mesh goes on: the edge renders the robot's feedback, the recorder records the robot.
    rig.edge_health.wait_counter(WAIT, "feedback_written", written + 50);
    rig.wait_recorder_takes_robot(cut_ns);
    // Both ends close the cut links at their leases (each on its own schedule).
    wait_for(LEASE + WAIT, "the robot closing its link to this test's session", || {
        robot_log(&rig).contains(&test_link).then_some(())
    });
    wait_for(LEASE + WAIT, "this test's session closing its links to the robot", || {
        (links_to_robot(&rig) == 0).then_some(())
    });
    // The drop goes on 5 s more (its length, not a wait for an event): a close that blocked the robot's receive
    // thread would block it that long, and its hand commands would stop arriving at the recorder.
    std::thread::sleep(std::time::Duration::from_secs(5));
    let dropped = rig.net.heal();
    let heal_ns = now_ns();
    rig.commands.wait_until(2 * WAIT, "a hand command for a glove frame taken after the heal", |c| {
        c.iter().any(|(_, c)| c.glove_stamp_ns > heal_ns)
    });
    let back_ns = rig.commands.seen().iter().find(|(_, c)| c.glove_stamp_ns > heal_ns).unwrap().0;
    rig.wait_loop("after the heal");
    let (_, log) = rig.stop_robot();
    rig.finish();
    let up = format!("link up to tcp/{}:{}", rig.net.root_ip, rig.test_port);
    let ups = logged_at(&log, &up);
    println!(
        "faults::lost_link ({}; the robot's links to this test's session cut for {:.1} s, {dropped} packets \
         dropped, until both ends closed them): hand commands back {:.1} ms after the heal; the robot logged the \
         link up {} times",
        rig.link.name(),
        ms(heal_ns - cut_ns) / 1e3,
        ms(back_ns.saturating_sub(heal_ns)),
        ups.len()
    );
    assert!(ups.iter().any(|&t| t > heal_ns), "the robot dialled this test's session again:\n{log}");
    let silences = rig.recorder_health.counter("silences");
    assert_eq!(silences, Some(0), "no stream stopped arriving at the recorder (its log says which did)");
}
