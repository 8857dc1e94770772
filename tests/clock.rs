//! Clock probes across processes: an agent whose clock is off by a known amount (injected with
//! DEXMOUSE_CLOCK_OFFSET_NS, as a machine with a wrong clock) is measured to within a millisecond, and its stamps
//! carry that offset, so a recorder can take them back onto its own clock.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{TempDir, dexmouse, free_port, net_args, s, wait_for, zenoh_args};
use dexmouse_net::clock::{CLOCK_OFFSET_ENV, probe};
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::HandState;

#[test]
fn an_agents_clock_offset_is_measured_within_a_millisecond() {
    let dir = TempDir::new("clock");
    let port = free_port();
    let offset_ns: i64 = 50_000_000;
    let log = std::fs::File::create(dir.path().join("robot.log")).unwrap();
    let mut args = s(&["robot", "--rig", "clock", "--hand", "leap"]);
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
    let estimate = wait_for(Duration::from_secs(20), "the robot's clock to answer", || {
        probe(&session, &keys.clock("robot"), 8, Duration::from_millis(500)).unwrap()
    });
    wait_for(Duration::from_secs(10), "hand states", || (states.lock().unwrap().len() >= 100).then_some(()));
    let _ = robot.kill();
    let _ = robot.wait();
    assert!(
        (estimate.offset_ns - offset_ns).abs() < 1_000_000,
        "estimated {} ns, injected {offset_ns} ns (round trip {} ns)",
        estimate.offset_ns,
        estimate.rtt_ns
    );
    assert!(estimate.rtt_ns < 20_000_000, "{estimate:?}");
    // The robot's stamps are on its (wrong) clock, 50 ms ahead of their arrival here; the estimate brings them back
    // onto ours, where they precede their arrival by the delivery time (loopback: well under a millisecond).
    let states = states.lock().unwrap();
    let mut raw: Vec<i64> = states.iter().map(|&(rx, stamp)| stamp as i64 - rx as i64).collect();
    let mut corrected: Vec<i64> =
        states.iter().map(|&(rx, stamp)| estimate.to_local_ns(stamp) as i64 - rx as i64).collect();
    raw.sort_unstable();
    corrected.sort_unstable();
    let (raw_median, corrected_median) = (raw[raw.len() / 2], corrected[corrected.len() / 2]);
    assert!((raw_median - offset_ns).abs() < 2_000_000, "raw skew {raw_median} ns");
    assert!(corrected_median.abs() < 1_000_000, "corrected skew {corrected_median} ns");
}

#[test]
fn recorded_streams_line_up_although_the_robots_clock_is_off() {
    let dir = TempDir::new("clock-rec");
    let (p_robot, p_rec) = (free_port(), free_port());
    let offset_ns: i64 = -80_000_000;
    let mut args = s(&["robot", "--rig", "skew", "--hand", "leap"]);
    args.extend(net_args(p_robot, &[]));
    let mut robot = dexmouse()
        .args(&args)
        .env(CLOCK_OFFSET_ENV, offset_ns.to_string())
        .stderr(std::fs::File::create(dir.path().join("robot.log")).unwrap())
        .spawn()
        .unwrap();
    let data = dir.path().join("data");
    let mut rec_args = s(&["record", "--rig", "skew", "--out", &data.display().to_string()]);
    rec_args.extend(net_args(p_rec, &[p_robot]));
    let recorder = common::Proc::spawn("recorder", dir.path(), &rec_args);
    std::thread::sleep(Duration::from_millis(3000));
    let mut recorder = recorder;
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
    let robot_clock: Vec<i64> =
        clocks.iter().filter(|c| c["agent"] == "robot").map(|c| c["offset_ns"].as_i64().unwrap()).collect();
    assert!(!robot_clock.is_empty(), "{clocks:?}");
    for o in &robot_clock {
        assert!((o - offset_ns).abs() < 1_000_000, "estimated {o} ns, injected {offset_ns} ns");
    }
    // Publish times are on the recorder's clock: they line up with the arrival times within a millisecond, though
    // the robot stamped them 80 ms behind.
    let states = py["decoded"]["/dexmouse/skew/hand/state"].as_array().unwrap();
    assert!(states.len() > 200, "{}", states.len());
    let mut lead: Vec<i64> =
        states.iter().map(|m| m["log_time"].as_i64().unwrap() - m["publish_time"].as_i64().unwrap()).collect();
    lead.sort_unstable();
    let median = lead[lead.len() / 2];
    assert!((0..1_000_000).contains(&median), "publish time {median} ns before arrival (median)");
}
