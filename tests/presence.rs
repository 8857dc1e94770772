//! Presence and the rig-wide clients: every command-line client (`episode`, `mode`, `status`, `stop`) reaches its
//! agent through a third process whatever the topology (a peer mesh in which the client knows one peer, or a
//! router), says clearly when the agent is not up, and the edge and the robot react to each other leaving.

mod common;

use std::path::Path;
use std::time::Duration;

use common::{Proc, TempDir, Watch, dexmouse, endpoint, free_port, s, wait_for, zenoh_args};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::Health;
use nix::sys::signal::Signal;
use serde_json::Value;

/// The longest any awaited event may take on a busy machine before the test fails.
const WAIT: Duration = Duration::from_secs(20);

/// How the test's rig is wired.
#[derive(Clone, Copy, Debug)]
enum Topology {
    /// The edge listens; the robot and the recorder connect to it; clients know only the edge.
    Mesh,
    /// A router; every agent and client is a Zenoh client of it (so everything goes through it).
    Router,
}

struct Rig {
    _agents: Vec<Proc>,
    /// The flags a client uses to reach the rig: the edge's or the router's endpoint only.
    client_net: Vec<String>,
    data: std::path::PathBuf,
}

fn start(dir: &Path, rig: &str, topology: Topology) -> Rig {
    let entry = free_port();
    let off = "--no-multicast-scouting".to_owned();
    let mut agents = Vec::new();
    let (edge_net, other_net) = match topology {
        Topology::Mesh => {
            let edge = vec!["--listen".into(), endpoint(entry), off.clone()];
            (edge, vec!["--connect".into(), endpoint(entry), off.clone()])
        }
        Topology::Router => {
            let router = s(&["router", "--listen", &endpoint(entry), "--no-multicast-scouting"]);
            agents.push(Proc::spawn("router", dir, &router));
            // A Zenoh client gives up at start when its router is not there (Zenoh's default; systemd restarts it):
            // the agents start once the router listens.
            wait_for(WAIT, "the router to listen", || std::net::TcpStream::connect(("127.0.0.1", entry)).ok());
            let client = vec!["--mode".into(), "client".into(), "--connect".into(), endpoint(entry), off.clone()];
            (client.clone(), client)
        }
    };
    let client_net = match topology {
        Topology::Mesh => vec!["--connect".into(), endpoint(entry), off],
        Topology::Router => vec!["--mode".into(), "client".into(), "--connect".into(), endpoint(entry), off],
    };
    // No glove: the edge runs on, retrying its port, which is all this test needs of it.
    let glove = dir.join("no-glove").display().to_string();
    agents.push(Proc::spawn("edge", dir, &[s(&["edge", "--rig", rig, "--port", &glove]), edge_net].concat()));
    agents.push(Proc::spawn("robot", dir, &[s(&["robot", "--rig", rig]), other_net.clone()].concat()));
    let data = dir.join("data");
    let record = s(&["record", "--rig", rig, "--out", data.to_str().unwrap(), "--wait"]);
    agents.push(Proc::spawn("recorder", dir, &[record, other_net].concat()));
    Rig { _agents: agents, client_net, data }
}

/// Runs `dexmouse ARGS --rig RIG` with the rig's client flags: (success, stdout, stderr).
fn client(rig: &Rig, name: &str, args: &[&str]) -> (bool, String, String) {
    let out = dexmouse().args(args).args(["--rig", name]).args(&rig.client_net).output().unwrap();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.success(), text(&out.stdout), text(&out.stderr))
}

fn ok(rig: &Rig, name: &str, args: &[&str]) -> String {
    let (ok, out, err) = client(rig, name, args);
    assert!(ok, "dexmouse {args:?} failed:\n{err}");
    out
}

#[test]
fn every_client_reaches_its_agent_through_a_third_process_in_each_topology() {
    for topology in [Topology::Mesh, Topology::Router] {
        let dir = TempDir::new(&format!("presence-{topology:?}"));
        let name = format!("reach-{topology:?}").to_lowercase();
        let rig = start(dir.path(), &name, topology);
        // Straight after the agents start: each client waits for its agent's presence, then asks once.
        let started = ok(&rig, &name, &["episode", "start", "--task", "reach"]);
        assert!(started.contains("\"episode\":1"), "{topology:?}: {started}");
        let mode: Value = serde_json::from_str(&ok(&rig, &name, &["mode"])).unwrap();
        assert_eq!(mode["mode"], "attached", "{topology:?}");

        // `status` lists what it saw within its wait; an agent's second health report (its rates) may come later
        // on a busy machine, so it is asked again until all three are up with the robot's rates.
        let status: Value = wait_for(WAIT, "all three agents up in `status`, the robot with rates", || {
            let (done, out, _) = client(&rig, &name, &["status", "--json"]);
            let status: Value = serde_json::from_str(&out).ok().filter(|_| done)?;
            let agents = status["agents"].as_array()?;
            let complete = agents.len() == 3
                && agents.iter().all(|a| a["state"] == "up")
                && agents.iter().any(|a| a["rates_per_s"]["hand_states"].as_f64().is_some());
            complete.then_some(status)
        });
        let agents = status["agents"].as_array().unwrap();
        let names: Vec<&str> = agents.iter().map(|a| a["agent"].as_str().unwrap()).collect();
        assert_eq!(names, ["edge", "recorder", "robot"], "{topology:?}: {status}");
        for a in agents {
            assert_eq!((a["state"].as_str(), a["present"].as_bool()), (Some("up"), Some(true)), "{a}");
            assert_eq!(a["version"], env!("CARGO_PKG_VERSION"), "{a}");
            assert!(a["clock_rtt_ms"].as_f64().is_some(), "the agent answered a clock probe: {a}");
        }
        let robot = &agents[2];
        let hand_rate = robot["rates_per_s"]["hand_states"].as_f64().unwrap();
        assert!(hand_rate > 50.0, "the simulated hand's 200 Hz state, measured over two reports: {robot}");
        let table = wait_for(WAIT, "`status` showing 3 of 3 agents up with rates", || {
            let (done, table, _) = client(&rig, &name, &["status"]);
            (done && table.contains("3 of 3 agents up") && table.contains("hand_states")).then_some(table)
        });
        assert!(table.contains("3 of 3 agents up") && table.contains("hand_states"), "{table}");

        // The emergency stop holds the robot until a mode is asked again.
        let (stopped, _, said) = client(&rig, &name, &["stop"]);
        assert!(stopped && said.contains("holds"), "{topology:?}: {said}");
        let mode: Value = serde_json::from_str(&ok(&rig, &name, &["mode"])).unwrap();
        assert_eq!((mode["mode"].as_str(), mode["previous"].as_str()), (Some("hold"), Some("hold")));
        let resumed: Value = serde_json::from_str(&ok(&rig, &name, &["mode", "attached"])).unwrap();
        assert_eq!((resumed["mode"].as_str(), resumed["previous"].as_str()), (Some("attached"), Some("hold")));

        let stopped = ok(&rig, &name, &["episode", "stop", "--outcome", "success"]);
        assert!(stopped.contains("\"outcome\":\"success\""), "{stopped}");
        let index = std::fs::read_to_string(rig.data.join("index.jsonl")).unwrap();
        assert!(index.contains("\"task\":\"reach\"") && index.contains("\"success\""), "{index}");
    }
}

#[test]
fn a_client_says_clearly_when_its_agent_is_not_up() {
    let dir = TempDir::new("absent");
    let port = free_port();
    // A rig with a robot and no recorder.
    let _robot =
        Proc::spawn("robot", dir.path(), &[s(&["robot", "--rig", "lonely"]), zenoh_args(port, &[]).to_args()].concat());
    let net = s(&["--connect", &endpoint(port), "--no-multicast-scouting"]);
    let run = |args: &[&str]| dexmouse().args(args).args(&net).output().unwrap();
    // The robot is there (its presence is seen), the recorder is not.
    wait_for(WAIT, "the robot to answer", || run(&["mode", "--rig", "lonely"]).status.success().then_some(()));
    let out = run(&["episode", "start", "--rig", "lonely"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no recorder is up on rig \"lonely\"") && err.contains("presence"), "{err}");
    let out = run(&["status", "--rig", "nobody", "--wait-s", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("no agent of rig \"nobody\" is up"), "{err}");
}

#[test]
fn the_edge_releases_the_glove_when_the_robot_leaves_and_the_robot_holds_when_the_edge_leaves() {
    let dir = TempDir::new("leaving");
    let (p_robot, p_edge, p_test) = (free_port(), free_port(), free_port());
    let robot_args = [s(&["robot", "--rig", "leave"]), zenoh_args(p_robot, &[]).to_args()].concat();
    let robot = Proc::spawn("robot", dir.path(), &robot_args);
    let link = dir.path().join("glove").display().to_string();
    let _glove = Proc::spawn("sim-glove", dir.path(), &s(&["sim-glove", "--link", &link]));
    wait_for(WAIT, "the glove's link", || std::fs::read_link(dir.path().join("glove")).ok());
    let edge_args = [s(&["edge", "--rig", "leave", "--port", &link]), zenoh_args(p_edge, &[p_robot]).to_args()];
    let mut edge = Proc::spawn("edge", dir.path(), &edge_args.concat());
    let session = zenoh_args(p_test, &[p_robot, p_edge]).open().unwrap();
    let keys = RigKeys::new("leave").unwrap();
    let edge_health = Watch::<Health>::new(&session, &keys.health("edge"));
    let robot_health = Watch::<Health>::new(&session, &keys.health("robot"));
    edge_health.wait_counter(WAIT, "feedback_written", 50);

    // The robot dies: the edge sees its presence go and releases the glove at once (its log says which path).
    robot.signal(Signal::SIGKILL);
    edge_health.wait_counter(WAIT, "robot_departures", 1);
    let released = edge_health.counter("releases").unwrap();
    assert!(released >= 1, "the glove was released");
    wait_for(WAIT, "the edge to log the robot leaving", || {
        edge.log_text().contains("the robot agent left the rig: the glove is without force").then_some(())
    });
    // A new robot: feedback flows again, no restart of the edge.
    let written = edge_health.counter("feedback_written").unwrap();
    let _robot = Proc::spawn("robot-again", dir.path(), &robot_args);
    edge_health.wait_counter(WAIT, "feedback_written", written + 50);
    assert!(edge.is_running());
    assert!(edge.log_text().contains("the robot agent is back on the rig"), "{}", edge.log_text());

    // The edge dies: the robot holds the hand at once, says why, and runs on.
    edge.signal(Signal::SIGKILL);
    let killed_ns = common::now_ns();
    let robot_log = dir.path().join("robot-again.log");
    wait_for(WAIT, "the robot to log the edge leaving", || {
        let log = std::fs::read_to_string(&robot_log).unwrap_or_default();
        log.contains("the edge agent left the rig: holding the hand where it is").then_some(())
    });
    // The new robot's own report, taken after the kill, counts the hold (the Watch also holds the first robot's).
    robot_health.wait_until(WAIT, "a robot report after the kill counting the hold", |seen| {
        seen.iter()
            .any(|(_, h)| h.header.stamp_ns > killed_ns && h.counters.iter().any(|(k, v)| k == "holds" && *v >= 1))
    });
}
