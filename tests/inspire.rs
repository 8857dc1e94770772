//! The Inspire RH56 through the whole rig over Modbus TCP, every piece a process on loopback: the simulated glove,
//! the edge, the robot agent with `--hand inspire --modbus-tcp`, and `sim-inspire` as the hand. Force feedback
//! engages when the simulated fingers stop on the object; the hand's force sensors reach `hand/state`; the hand
//! going away releases the glove's force and the robot keeps running; the hand coming back on its address is
//! driven again without a restart of anything else; the edge going away holds the hand.

mod common;

use std::net::TcpStream;
use std::time::Duration;

use common::{Proc, TempDir, Watch, free_port, net_args, now_ns, s, wait_exit, wait_for, zenoh_args};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::{GloveSample, HandState, Health};
use nix::sys::signal::Signal;

const START: Duration = Duration::from_secs(30);

fn sim_inspire(dir: &TempDir, name: &str, port: u16) -> Proc {
    let p = Proc::spawn(name, dir.path(), &s(&["sim-inspire", "--modbus-tcp", &format!("127.0.0.1:{port}")]));
    wait_for(START, "the simulated hand to listen", || TcpStream::connect(("127.0.0.1", port)).ok());
    p
}

#[test]
fn force_feedback_runs_through_the_inspire_hand_over_modbus_tcp_and_survives_the_hand_restarting() {
    let dir = TempDir::new("inspire-tcp");
    let rig = "inspire";
    let keys = RigKeys::new(rig).unwrap();
    let (p_hand, p_robot, p_edge, p_test) = (free_port(), free_port(), free_port(), free_port());
    let mut hand = sim_inspire(&dir, "sim-inspire-1", p_hand);
    let mut args = s(&["robot", "--rig", rig, "--hand", "inspire", "--modbus-tcp", &format!("127.0.0.1:{p_hand}")]);
    args.extend(net_args(p_robot, &[]));
    let mut robot = Proc::spawn("robot", dir.path(), &args);
    let glove_link = dir.path().join("glove");
    let _glove = Proc::spawn("sim-glove", dir.path(), &s(&["sim-glove", "--link", &glove_link.display().to_string()]));
    wait_for(START, "the glove's link", || std::fs::read_link(&glove_link).ok().filter(|t| t.exists()));
    let mut args = s(&["edge", "--rig", rig, "--port", &glove_link.display().to_string()]);
    args.extend(net_args(p_edge, &[p_robot]));
    let edge = Proc::spawn("edge", dir.path(), &args);
    let session = zenoh_args(p_test, &[p_robot, p_edge]).open().unwrap();
    let glove = Watch::<GloveSample>::new(&session, &keys.glove_state());
    let states = Watch::<HandState>::new(&session, &keys.hand_state());
    let health = Watch::<Health>::new(&session, &keys.health("robot"));

    // The grasp closes the fingers onto the object: the hand's force sensors say so, the glove renders force.
    states.wait_until(START, "the four fingers pressing on the object", |s| {
        s.iter().any(|(_, h)| h.forces_n.len() == 6 && h.forces_n[2..].iter().all(|&f| f > 0.5))
    });
    let engaged_after = |t_ns: u64| {
        move |g: &[(u64, GloveSample)]| g.iter().any(|(at, g)| *at > t_ns && g.state.feedback.engaged_mask != 0)
    };
    glove.wait_until(START, "force feedback to engage", engaged_after(0));
    assert!(states.seen().iter().all(|(_, h)| h.faults.is_empty()), "no faults while all is well");

    // The hand goes away: the robot cannot command it, publishes no feedback for it, and the glove's force is
    // released (the edge's feedback timeout); the robot keeps running and counts the failures.
    hand.signal(Signal::SIGKILL);
    wait_exit(&mut hand.child, Duration::from_secs(30));
    let gone_ns = now_ns();
    health.wait_counter(Duration::from_secs(30), "hand_errors", 1);
    glove.wait_until(Duration::from_secs(30), "the glove to release its force", |g| {
        g.iter().any(|(at, g)| *at > gone_ns && g.state.goal_current_ma == [0; 5])
    });
    assert!(robot.is_running(), "the robot survives the hand going away");

    // It comes back on its address, restarted: the driver connects again, sets its limits, force renders again.
    let back_ns = now_ns();
    let _hand = sim_inspire(&dir, "sim-inspire-2", p_hand);
    glove.wait_until(Duration::from_secs(20), "force feedback after the hand came back", engaged_after(back_ns));
    states.wait_until(Duration::from_secs(30), "forces read from the restarted hand", |s| {
        s.iter().any(|(at, h)| *at > back_ns && h.forces_n[2..].iter().all(|&f| f > 0.5))
    });

    // The edge dies: the robot, whose thread holds its lock through the hand's bus cycles, learns it from the
    // presence callback's flag, holds the hand and says why (the glove's stale timeout would say something else).
    edge.signal(Signal::SIGKILL);
    wait_for(Duration::from_secs(30), "the robot to log the edge leaving", || {
        robot.log_text().contains("the edge agent left the rig: holding the hand where it is").then_some(())
    });
    assert!(robot.is_running());
    robot.stop();
    let log = robot.log_text();
    assert_eq!(log.matches("further failures are only counted").count(), 1, "logged once, not per cycle: {log}");
    assert_eq!(log.matches("the edge agent left the rig").count(), 1, "said once: {log}");
}
