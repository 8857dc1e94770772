//! Safety and robustness of the running agents, each a separate process on loopback:
//! killing the robot makes the edge release the glove's force within 200 ms; the edge resumes by itself when the
//! glove's port comes back; the robot holds the hand still when the glove's stream goes stale.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Proc, TempDir, Watch, free_port, net_args, now_ns, s, wait_for, zenoh_args};
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::{GloveSample, HandState, Health};
use nix::sys::signal::Signal;

const START: Duration = Duration::from_secs(20);

fn robot(dir: &TempDir, rig: &str, port: u16, extra: &[&str]) -> Proc {
    // Every process with --realtime, as the README runs the agents beside other work.
    let mut args = s(&["robot", "--rig", rig, "--hand", "leap", "--realtime"]);
    args.extend(s(extra));
    args.extend(net_args(port, &[]));
    Proc::spawn("robot", dir.path(), &args)
}

fn glove(dir: &TempDir, name: &str, extra: &[&str]) -> Proc {
    let mut args = s(&["sim-glove", "--link", &dir.path().join("glove").display().to_string(), "--realtime"]);
    args.extend(s(extra));
    let p = Proc::spawn(name, dir.path(), &args);
    let link = dir.path().join("glove");
    wait_for(START, "the glove's link", || std::fs::read_link(&link).ok().filter(|t| t.exists()));
    p
}

fn edge(dir: &TempDir, rig: &str, port: u16, connect: &[u16]) -> Proc {
    let mut args = s(&["edge", "--rig", rig, "--port", &dir.path().join("glove").display().to_string(), "--realtime"]);
    args.extend(net_args(port, connect));
    Proc::spawn("edge", dir.path(), &args)
}

/// Every glove sample this test's own Zenoh peer receives.
fn watch_glove(session: &dexmouse_net::Session, rig: &str) -> (Arc<Mutex<Vec<GloveSample>>>, impl Sized) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let sink = seen.clone();
    let sub = subscribe::<GloveSample, _>(session, &RigKeys::new(rig).unwrap().glove_state(), move |rx| {
        sink.lock().unwrap().push(rx.msg);
    })
    .unwrap();
    (seen, sub)
}

#[test]
fn killing_the_robot_releases_the_glove_within_200_ms() {
    let witness = dexmouse_rt::stalls::StallWitness::start();
    let dir = TempDir::new("kill-robot");
    let (p_robot, p_edge, p_test) = (free_port(), free_port(), free_port());
    let robot = robot(&dir, "kill", p_robot, &[]);
    // The glove's own timeout is set long, so only the edge's release can explain a quick one.
    let _glove = glove(&dir, "sim-glove", &["--feedback-timeout-ms", "5000"]);
    let mut edge = edge(&dir, "kill", p_edge, &[p_robot]);
    let session = zenoh_args(p_test, &[p_robot, p_edge]).open().unwrap();
    let (seen, _sub) = watch_glove(&session, "kill");

    // Wait until the grasp meets the object and the glove renders force.
    wait_for(START, "force feedback to engage", || {
        seen.lock().unwrap().iter().any(|g| g.state.feedback.engaged_mask != 0).then_some(())
    });
    robot.signal(Signal::SIGKILL);
    let killed_ns = now_ns();
    let released = wait_for(Duration::from_secs(30), "the glove to release force", || {
        seen.lock()
            .unwrap()
            .iter()
            .find(|g| g.header.stamp_ns > killed_ns && g.state.goal_current_ma == [0; 5])
            .cloned()
    });
    let delay_ms = (released.header.stamp_ns - killed_ns) as f64 / 1e6;
    // Within 200 ms, and the longest stall of the machine itself the witness saw, if any (the release waits on
    // timers and a frame of the glove's that a withheld CPU runs late).
    let stall_ms = common::longest_stall_ms(&witness.stalls());
    assert!(
        delay_ms < 200.0 + stall_ms,
        "force released {delay_ms:.1} ms after the robot died (stalls: {stall_ms:.0} ms)"
    );
    // The edge released it (the glove's own timeout is 5 s): as soon as the robot's presence went (its connection
    // closed with the process), or, had that been noticed later, at the edge's 100 ms feedback timeout.
    // It stays released, and the edge keeps running and said so exactly once: over the next 30 glove frames
    // (300 ms at 100 Hz).
    let later = wait_for(Duration::from_secs(30), "the glove stream to continue", || {
        let later: Vec<_> =
            seen.lock().unwrap().iter().filter(|g| g.header.stamp_ns > released.header.stamp_ns).cloned().collect();
        (later.len() >= 30).then_some(later)
    });
    assert!(later.iter().all(|g| g.state.goal_current_ma == [0; 5] && g.state.feedback.stale));
    assert!(edge.is_running());
    edge.stop();
    let log = edge.log_text();
    assert_eq!(log.matches("the robot agent left the rig").count(), 1, "{log}");
    // A stall of the machine itself before the kill (a vCPU its host withheld for ~100 ms, seen by the witness)
    // may have released it once more, as made: feedback stopped for the timeout.
    let stalls = witness.finish().at_least(Duration::from_millis(50)) as usize;
    let releases = log.matches("released the glove's force").count();
    assert!(releases <= 1 + stalls, "one release at most by the timeout ({stalls} stalls of the machine): {log}");
}

#[test]
fn the_edge_resumes_when_the_glove_comes_back() {
    let dir = TempDir::new("reconnect");
    let (p_edge, p_test) = (free_port(), free_port());
    let mut first = glove(&dir, "glove-1", &["--device-id", "1"]);
    let mut edge = edge(&dir, "replug", p_edge, &[]);
    let session = zenoh_args(p_test, &[p_edge]).open().unwrap();
    let (seen, _sub) = watch_glove(&session, "replug");
    let health = Watch::<Health>::new(&session, &RigKeys::new("replug").unwrap().health("edge"));
    wait_for(START, "glove frames", || (seen.lock().unwrap().len() > 20).then_some(()));

    // Unplug: the glove goes away and so does its device node (the simulator removes its link as it exits, as
    // udev removes /dev/dexmouse-glove on a real unplug; after a SIGKILL the stale link could point at another
    // test's pseudo-terminal once the kernel reuses the pts number).
    first.stop();
    assert!(std::fs::symlink_metadata(dir.path().join("glove")).is_err(), "the link is gone");
    // Once the edge reports the port lost, it publishes nothing more, watched over its next two health reports
    // (2 s: the edge's loop keeps running, retrying the port).
    health.wait_counter(Duration::from_secs(30), "port_losses", 1);
    let unplugged_ns = now_ns();
    let reports = health.len();
    health.wait_until(Duration::from_secs(30), "two more health reports of the edge", |h| h.len() >= reports + 2);
    assert!(seen.lock().unwrap().iter().all(|g| g.header.stamp_ns < unplugged_ns), "no frames while the glove is gone");
    assert!(edge.is_running(), "the edge survives the port vanishing");

    // Plug a glove back in at the same path: the edge finds it and the stream resumes.
    let _second = glove(&dir, "glove-2", &["--device-id", "2"]);
    wait_for(START, "frames from the new glove", || {
        (seen.lock().unwrap().iter().filter(|g| g.device_id == 2).count() > 20).then_some(())
    });
    edge.stop();
    let log = edge.log_text();
    assert!(log.contains("lost the glove"), "{log}");
}

#[test]
fn the_robot_holds_the_hand_when_the_glove_goes_stale() {
    let dir = TempDir::new("hold");
    let (p_robot, p_edge, p_test) = (free_port(), free_port(), free_port());
    let mut robot = robot(&dir, "hold", p_robot, &[]);
    let _glove = glove(&dir, "sim-glove", &[]);
    let edge = edge(&dir, "hold", p_edge, &[p_robot]);
    let session = zenoh_args(p_test, &[p_robot]).open().unwrap();
    let states = Arc::new(Mutex::new(Vec::<(u64, HandState)>::new()));
    let sink = states.clone();
    let _sub = subscribe::<HandState, _>(&session, &RigKeys::new("hold").unwrap().hand_state(), move |rx| {
        sink.lock().unwrap().push((rx.received_ns, rx.msg));
    })
    .unwrap();
    // Wait until the hand is mid-motion, following the glove.
    wait_for(START, "the hand to follow the glove", || {
        states.lock().unwrap().iter().any(|(_, s)| !s.holding && s.positions_rad[1] > 0.3).then_some(())
    });
    edge.signal(Signal::SIGKILL);
    let killed_ns = now_ns();
    // The robot notices (after its 100 ms stale timeout) and reports holding; from 150 ms after that (on the
    // robot's clock: the simulated hand has reached its last target by then) 40 states (200 ms at 200 Hz) must
    // show the hand still.
    let held_ns = wait_for(Duration::from_secs(30), "the robot to report holding", || {
        states.lock().unwrap().iter().find(|(t, s)| *t > killed_ns && s.holding).map(|(_, s)| s.header.stamp_ns)
    });
    wait_for(Duration::from_secs(30), "40 hand states while holding", || {
        let n = states.lock().unwrap().iter().filter(|(_, s)| s.header.stamp_ns > held_ns + 150_000_000).count();
        (n >= 40).then_some(())
    });
    let states = states.lock().unwrap();
    let after: Vec<&HandState> =
        states.iter().filter(|(_, s)| s.header.stamp_ns > held_ns + 150_000_000).map(|(_, s)| s).collect();
    assert!(after.iter().all(|s| s.holding), "the robot reports that it holds");
    let first = &after[0].positions_rad;
    for s in &after {
        for (a, b) in s.positions_rad.iter().zip(first) {
            assert!((a - b).abs() < 1e-4, "the hand moved while holding: {a} vs {b}");
        }
    }
    drop(states);
    robot.stop();
    assert!(robot.log_text().contains("holding the hand"));
}
