//! Clock probes across processes: an agent whose clock is off by a known amount (injected with
//! DEXMOUSE_CLOCK_OFFSET_NS, as a machine with a wrong clock) is measured to within half the probe's round trip
//! (within a millisecond from a probe that returns within 2 ms), and its stamps carry that offset, so a recorder
//! can take them back onto its own clock.
//!
//! The bounds hold on a loaded machine: every process here runs on one machine and one clock, so a stamp taken
//! before a message was sent precedes its arrival exactly and an estimate errs by at most half its round trip;
//! the injected offsets (50 and 80 ms) are told apart from a delivery, and from an estimate's error, by a margin
//! of several times what a busy loopback sees (the delivery itself is not what these tests measure).

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{TempDir, Watch, dexmouse, free_port, net_args, s, wait_for, zenoh_args};
use dexmouse_net::clock::{CLOCK_OFFSET_ENV, ClockEstimate, probe};
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::{HandState, Health};

#[test]
fn an_agents_clock_offset_is_measured_within_a_millisecond() {
    let dir = TempDir::new("clock");
    let port = free_port();
    let offset_ns: i64 = 50_000_000;
    let log = std::fs::File::create(dir.path().join("robot.log")).unwrap();
    // With --realtime, as the README runs the agents beside other work.
    let mut args = s(&["robot", "--rig", "clock", "--hand", "leap", "--realtime"]);
    args.extend(net_args(port, &[]));
    let mut robot = dexmouse().args(&args).env(CLOCK_OFFSET_ENV, offset_ns.to_string()).stderr(log).spawn().unwrap();
    let session = zenoh_args(free_port(), &[port]).open().unwrap();
    let keys = RigKeys::new("clock").unwrap();
    let states = Arc::new(Mutex::new(Vec::new()));
    let sink = states.clone();
    let _sub = subscribe::<HandState, _>(&session, &keys.hand_state(), move |rx| {
        sink.lock().unwrap().push((rx.received_ns, rx.msg.header.stamp_ns));
    })
    .unwrap();
    // The first answer, while the robot is still starting: on a busy machine its round trip can be tens of ms.
    // Whatever the round trip, an estimate errs by at most half of it (NTP's bound: both one-way delays are
    // positive).
    let first = wait_for(Duration::from_secs(20), "the robot's clock to answer", || {
        probe(&session, &keys.clock("robot"), 8, Duration::from_millis(500)).unwrap()
    });
    let within_bound = |e: &ClockEstimate| (e.offset_ns - offset_ns).unsigned_abs() <= e.rtt_ns / 2 + 1;
    assert!(within_bound(&first), "estimated {first:?}, injected {offset_ns} ns: beyond half the round trip");
    wait_for(Duration::from_secs(30), "hand states", || (states.lock().unwrap().len() >= 100).then_some(()));
    // Probed until one of 8 probes returns within 2 ms (at once on an idle machine; a busy one needs a few
    // rounds): that estimate is within a millisecond.
    let estimate = wait_for(Duration::from_secs(20), "a clock probe with a round trip under 2 ms", || {
        let e = probe(&session, &keys.clock("robot"), 8, Duration::from_millis(500)).unwrap()?;
        assert!(within_bound(&e), "estimated {e:?}, injected {offset_ns} ns: beyond half the round trip");
        (e.rtt_ns < 2_000_000).then_some(e)
    });
    let _ = robot.kill();
    let _ = robot.wait();
    assert!(
        (estimate.offset_ns - offset_ns).abs() < 1_000_000,
        "estimated {} ns, injected {offset_ns} ns (round trip {} ns)",
        estimate.offset_ns,
        estimate.rtt_ns
    );
    // The robot's stamps are on its (wrong) clock, 50 ms ahead of their arrival here; the estimate brings them back
    // onto ours, where they precede their arrival by the delivery time (loopback: well under a millisecond).
    let states = states.lock().unwrap();
    let mut raw: Vec<i64> = states.iter().map(|&(rx, stamp)| stamp as i64 - rx as i64).collect();
    let mut corrected: Vec<i64> =
        states.iter().map(|&(rx, stamp)| estimate.to_local_ns(stamp) as i64 - rx as i64).collect();
    raw.sort_unstable();
    corrected.sort_unstable();
    let (raw_median, corrected_median) = (raw[raw.len() / 2], corrected[corrected.len() / 2]);
    // On one clock a stamp precedes its arrival, so every raw skew is below the offset: by the delivery time.
    // A stamp on our own clock would sit 50 ms away from the offset, not within a fifth of it.
    let raw_max = *raw.last().unwrap();
    assert!(raw_max <= offset_ns, "a stamp {} ns after its arrival, beyond the offset", raw_max - offset_ns);
    assert!(offset_ns - raw_median < offset_ns / 5, "raw skew {raw_median} ns for an offset of {offset_ns} ns");
    // Corrected, the stamps precede their arrival by the delivery, give or take the estimate's error (< 1 ms,
    // checked above).
    assert!(
        (-offset_ns / 5..1_000_000).contains(&corrected_median),
        "corrected skew {corrected_median} ns (raw {raw_median} ns, estimate {estimate:?})"
    );
}

#[test]
fn recorded_streams_line_up_although_the_robots_clock_is_off() {
    let dir = TempDir::new("clock-rec");
    let (p_robot, p_rec) = (free_port(), free_port());
    let offset_ns: i64 = -80_000_000;
    let mut args = s(&["robot", "--rig", "skew", "--hand", "leap", "--realtime"]);
    args.extend(net_args(p_robot, &[]));
    let mut robot = dexmouse()
        .args(&args)
        .env(CLOCK_OFFSET_ENV, offset_ns.to_string())
        .stderr(std::fs::File::create(dir.path().join("robot.log")).unwrap())
        .spawn()
        .unwrap();
    let data = dir.path().join("data");
    let mut rec_args = s(&["record", "--rig", "skew", "--out", &data.display().to_string(), "--realtime"]);
    rec_args.extend(net_args(p_rec, &[p_robot]));
    let mut recorder = common::Proc::spawn("recorder", dir.path(), &rec_args);
    // Until the recorder reports (in its health) having written 2.5 s of the robot's 200 Hz hand states: by then
    // its periodic clock probe (every 2 s) has run at least once besides the first one.
    let session = zenoh_args(free_port(), &[p_rec]).open().unwrap();
    let health = Watch::<Health>::new(&session, &RigKeys::new("skew").unwrap().health("recorder"));
    health.wait_counter(Duration::from_secs(30), "recorded", 500);
    recorder.stop();
    let _ = robot.kill();
    let _ = robot.wait();

    let out = std::process::Command::new(common::python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py"))
        .args([data.join("episode-000001.mcap").to_str().unwrap(), "--decode"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // The recorder measured the robot's clock and recorded its estimates.
    let clocks = py["decoded"]["/dexmouse/skew/recorder/clock"].as_array().unwrap();
    let robot_clock: Vec<(i64, u64)> = clocks
        .iter()
        .filter(|c| c["agent"] == "robot")
        .map(|c| (c["offset_ns"].as_i64().unwrap(), c["rtt_ns"].as_u64().unwrap()))
        .collect();
    assert!(!robot_clock.is_empty(), "{clocks:?}");
    // Each estimate errs by at most half its round trip (NTP's bound), which on a busy machine can be a few ms (and
    // more while the robot is still starting); the one of the shortest round trip far less than the offset.
    for &(o, rtt) in &robot_clock {
        let err = (o - offset_ns).unsigned_abs();
        assert!(err <= rtt / 2 + 1, "estimated {o} ns, injected {offset_ns} ns: beyond half the round trip {rtt} ns");
    }
    let &(best, best_rtt) = robot_clock.iter().min_by_key(|(_, rtt)| *rtt).unwrap();
    assert!(
        (best - offset_ns).unsigned_abs() < offset_ns.unsigned_abs() / 8,
        "the best estimate {best} ns (round trip {best_rtt} ns), injected {offset_ns} ns"
    );
    // Publish times are on the recorder's clock: they precede the arrival times by the delivery, though the robot
    // stamped them 80 ms behind. Uncorrected, they would precede them by 80 ms and the delivery; corrected twice
    // (or the wrong way), follow them by 80 ms. Off the delivery only by the estimate's error (checked above).
    let states = py["decoded"]["/dexmouse/skew/hand/state"].as_array().unwrap();
    assert!(states.len() > 200, "{}", states.len());
    let mut lead: Vec<i64> =
        states.iter().map(|m| m["log_time"].as_i64().unwrap() - m["publish_time"].as_i64().unwrap()).collect();
    lead.sort_unstable();
    let median = lead[lead.len() / 2];
    let bound = offset_ns.abs() / 8;
    assert!((-bound..bound).contains(&median), "publish time {median} ns before arrival (median); {robot_clock:?}");
}
