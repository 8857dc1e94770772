//! Setup A as `deploy/README.md` installs it, on a paired rig: the robot computer (the robot agent, and the
//! recorder with `recorder.env`'s robot-side arguments, both with `peer-robot.json5`) in the robot's namespace; the
//! laptop (the simulated glove, and the edge with `peer-laptop.json5` and `edge.env`'s endpoints) in the root one.
//! Only the Wi-Fi link between the laptop's edge and the robot computer's recorder is cut, until both ends closed
//! it at their leases, while the robot and the edge go on. A link that gossip made would stay closed (Zenoh dials
//! a peer it learnt of by gossip only on news of it, and the rest of the mesh, unchanged, gives none): the recording
//! would go on without the glove. The laptop is given the recorder's endpoint, so it dials it again. The recorder
//! says, during the cut, that the glove stopped arriving, and the episode's index line has the silence.
//!
//! `DEXMOUSE_HOLD_CUT_S=N` holds the cut N seconds longer (a longer Wi-Fi drop), to look at what else a long drop
//! does; `DEXMOUSE_TEST_RUST_LOG` sets the processes' `RUST_LOG` (`tests/common`).

use std::path::PathBuf;
use std::time::Duration;

use dexmouse_net::contracts::RECORDING_NOTE;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{RigKeys, ZenohArgs};
use dexmouse_protocol::net::Health;

use super::common::netns::{FaultNet, Unavailable};
use super::common::{TempDir, Watch, now_ns, s, wait_for};
use super::figures::{Recording, counter, logged_at, longest_gap, ms};
use super::rig::{WAIT, alone, pair, robot_ns_cmd, root_cmd, spawn};

/// `peer-robot.json5`'s port (the robot agent), and `recorder.env`'s for the robot computer's recorder.
const ROBOT_PORT: u16 = 7447;
const RECORDER_PORT: u16 = 7448;
/// The deployed files' lease (`transport/link/tx/lease`), within which each end closes a silent link.
const DEPLOYED_LEASE: Duration = Duration::from_secs(3);

/// How long the Wi-Fi drop goes on after both ends closed the link (the fault's length, not a wait for an event;
/// `DEXMOUSE_HOLD_CUT_S` sets another): longer than a closing link could block a thread, were it to (Zenoh's links
/// lingered up to 10 s in `close`; `third_party/zenoh-link-tls/README.md`).
const HOLD_CUT_S: u64 = 5;

/// The robot computer's recorder runs with one receive thread (`ZENOH_RUNTIME`; two by default), so a close that
/// blocked its thread would stop every other link's receiving, and the robot's streams would stop arriving.
const RECORDER_RUNTIME: &str = "(rx: (worker_threads: 1))";

fn deploy(rel: &str) -> String {
    format!("{}/deploy/{rel}", env!("CARGO_MANIFEST_DIR"))
}

/// The arguments of the commented `#EXTRA_ARGS=` line of `deploy/systemd/<env>` that contains `with`, the
/// placeholder address of the robot computer replaced by `robot_ip` (the env files' own examples, as shipped).
fn extra_args(env: &str, with: &str, robot_ip: &str) -> Vec<String> {
    let text = std::fs::read_to_string(deploy(&format!("systemd/{env}"))).unwrap();
    let line = text.lines().find_map(|l| l.strip_prefix("#EXTRA_ARGS=").filter(|a| a.contains(with)));
    let line = line.unwrap_or_else(|| panic!("{env}: no example EXTRA_ARGS with {with:?}"));
    line.replace("192.168.1.20", robot_ip).split(' ').map(str::to_owned).collect()
}

#[test]
fn setup_a_the_laptop_dials_the_robot_computers_recorder_again_after_a_wifi_drop() {
    let _alone = alone();
    let net = match FaultNet::create("setup_a") {
        Ok(net) => net,
        Err(Unavailable::Skip(why)) => {
            println!("faults::setup_a: skipped: {why}");
            return;
        }
        Err(Unavailable::Broken(why)) => panic!("{why}"),
    };
    let dir = TempDir::new("faults-setup-a");
    let rig = "faults-setup-a";
    let keys = RigKeys::new(rig).unwrap();
    let bundles = pair(dir.path(), rig, net.robot_ip);
    let bundle = |role: &str| bundles.join(role).display().to_string();
    let file = |f: &str| dir.path().join(f).display().to_string();
    let (robot_file, laptop_file) = (deploy("zenoh/peer-robot.json5"), deploy("zenoh/peer-laptop.json5"));
    let ip = net.robot_ip;
    let (tls, recorder_tls) = (format!("tls/{ip}:{ROBOT_PORT}"), format!("tls/{ip}:{RECORDER_PORT}"));
    let quic = format!("quic/{ip}:{ROBOT_PORT}?rel=0");

    // The robot computer.
    let mut cmd = robot_ns_cmd(&net);
    cmd.args(s(&["robot", "--rig-dir", &bundle("robot"), "--hand", "blue-robin", "--realtime"]))
        .args(["--zenoh-config", robot_file.as_str()]);
    let mut robot = spawn("robot", dir.path(), cmd);
    let mut cmd = robot_ns_cmd(&net);
    let recorder_args = extra_args("recorder.env", &format!("--listen tls/0.0.0.0:{RECORDER_PORT}"), &ip.to_string());
    cmd.args(s(&["record", "--rig-dir", &bundle("recorder"), "--out", &file("data"), "--task", "setup-a"]))
        .args(s(&["--realtime", "--stats", &file("recorder.json"), "--zenoh-config", &robot_file]))
        .args(recorder_args)
        // One receive thread: a link's close that blocked it would stop every other link's receiving.
        .env("ZENOH_RUNTIME", RECORDER_RUNTIME);
    let mut recorder = spawn("recorder", dir.path(), cmd);
    // The laptop.
    let glove_link = file("glove");
    let glove = root_cmd(&["sim-glove", "--link", &glove_link, "--realtime", "--stats", &file("sim-glove.json")]);
    let mut glove = spawn("sim-glove", dir.path(), glove);
    wait_for(WAIT, "the glove's link", || std::fs::read_link(&glove_link).ok());
    let edge_args = extra_args("edge.env", &recorder_tls.replace(&ip.to_string(), "192.168.1.20"), &ip.to_string());
    assert_eq!(edge_args, ["--connect", &[tls.as_str(), quic.as_str(), recorder_tls.as_str()].join(",")]);
    let mut edge = root_cmd(&[
        "edge",
        "--rig-dir",
        &bundle("edge"),
        "--port",
        &glove_link,
        "--realtime",
        "--stats",
        &file("edge.json"),
        "--zenoh-config",
        &laptop_file,
    ]);
    edge.args(edge_args);
    let mut edge = spawn("edge", dir.path(), edge);
    // This test's session: a console on the laptop, dialling both machines' listeners itself.
    dexmouse_rt::sched::raise_process_priority("the setup-A test's observer");
    let session = ZenohArgs {
        zenoh_config: Some(PathBuf::from(&laptop_file)),
        connect: vec![tls.clone(), recorder_tls.clone()],
        rig_dir: Some(bundles.join("console")),
        ..Default::default()
    }
    .open()
    .unwrap();
    let edge_health: Watch<Health> = Watch::new(&session, &keys.health("edge"));
    let recorder_health: Watch<Health> = Watch::new(&session, &keys.health("recorder"));

    // The edge's links to the recorder, as each end logs them.
    let from_edge = format!("certificate edge.{rig}");
    let to_recorder = format!("link up to {recorder_tls}");
    let recorder_saw = |what: &str| {
        let log = recorder.log_text();
        log.lines().filter(|l| l.contains(what) && l.contains(&from_edge)).map(str::to_owned).collect::<Vec<_>>()
    };
    wait_for(WAIT, "the edge's link to the recorder", || (!recorder_saw("stream link up").is_empty()).then_some(()));
    edge_health.wait_counter(WAIT, "feedback_written", 50);
    recorder_health.wait_until(WAIT, "the recorder's health", |h| !h.is_empty());

    let written = edge_health.counter("feedback_written").unwrap_or(0);
    let cut_ns = now_ns();
    net.partition_port(RECORDER_PORT);
    // The loop goes on across the other link.
    edge_health.wait_counter(WAIT, "feedback_written", written + 50);
    let lease_wait = DEPLOYED_LEASE + WAIT;
    wait_for(lease_wait, "the recorder closing the edge's link", || {
        (!recorder_saw("stream link down").is_empty()).then_some(())
    });
    let edge_down = format!("link down to {recorder_tls}");
    wait_for(lease_wait, "the edge closing its link to the recorder", || {
        edge.log_text().contains(&edge_down).then_some(())
    });
    // The recorder said, while the link was down, that the glove stopped arriving there (its reports do not reach
    // this session now: its link to the recorder is cut too).
    let silent_warning = format!("/{} stopped arriving", keys.glove_state());
    let said = wait_for(WAIT, "the recorder's warning", || logged_at(&recorder.log_text(), &silent_warning).pop());
    let hold_s = std::env::var("DEXMOUSE_HOLD_CUT_S").ok().and_then(|s| s.parse().ok()).unwrap_or(HOLD_CUT_S);
    std::thread::sleep(Duration::from_secs(hold_s));
    let dropped = net.heal();
    let heal_ns = now_ns();
    let up_ns = wait_for(2 * WAIT, "the edge's link to the recorder again", || {
        let ups: Vec<u64> = recorder_saw("stream link up").iter().flat_map(|l| logged_at(l, "link up")).collect();
        ups.into_iter().find(|&t| t > heal_ns)
    });
    // A second of recording after the link came back, in the recorder's own reports.
    recorder_health.wait_until(WAIT, "a recorder report 1 s after the edge's link came back", |h| {
        h.iter().any(|(_, r)| r.header.stamp_ns > up_ns + 1_000_000_000)
    });
    for p in [&mut robot, &mut recorder, &mut glove, &mut edge] {
        assert!(p.is_running(), "the {} runs on: {}", p.name, p.log_text());
    }
    glove.stop();
    edge.stop();
    let stopped_ns = now_ns();
    recorder_health.wait_until(WAIT, "a recorder report after the edge stopped, the glove silent", |h| {
        h.iter().any(|(_, r)| r.header.stamp_ns > stopped_ns && counter(r, "silent_streams").is_some_and(|n| n > 0))
    });
    recorder.stop();
    robot.stop();
    let stats = AgentStats::read(&dir.path().join("recorder.json")).unwrap();
    let file = PathBuf::from(stats.note(RECORDING_NOTE).unwrap());
    let recording = Recording::read(&file);
    let glove_topic = format!("/{}", keys.glove_state());
    let gloves = recording.messages(&glove_topic);
    let after = gloves.iter().filter(|&&(_, t)| t > up_ns).count();
    let edge_log = edge.log_text();
    let edge_ups = logged_at(&edge_log, &to_recorder);
    println!(
        "faults::setup_a (the deployed files, paired; the edge <-> recorder link cut for {:.1} s, {dropped} packets \
         dropped, until both ends closed it): the edge dialled the recorder again {:.1} ms after the heal (it \
         logged {} links up to it); the recording's {glove_topic}: {} messages, {after} after that, longest gap \
         {:.0} ms",
        ms(heal_ns - cut_ns) / 1e3,
        ms(up_ns.saturating_sub(heal_ns)),
        edge_ups.len(),
        gloves.len(),
        longest_gap(gloves)
    );
    assert!(recording.complete, "the recorder finished its file");
    assert!(after >= 50, "the recording has the glove again after the link came back: {after} messages");
    assert!(
        longest_gap(gloves) >= ms(DEPLOYED_LEASE.as_nanos() as u64),
        "the cut shows as a gap in the glove's stream"
    );
    // The episode's index line says it: one silence of the glove, as long as the gap in the file; and, as the
    // glove stopped before the recorder, that the glove's stream ended early.
    let index = super::common::dataset_index(file.parent().unwrap());
    let glove_count = &index.last().unwrap()["streams"][&glove_topic];
    println!("  the index's {glove_topic}: {glove_count}; the streams: {}", index.last().unwrap()["streams"]);
    let warnings = logged_at(&recorder.log_text(), &silent_warning);
    assert!((cut_ns..heal_ns).contains(&said), "the warning came while the link was down");
    let during = warnings.iter().filter(|t| (cut_ns..heal_ns).contains(*t)).count();
    assert_eq!(during, 1, "said once while the link was down: {}", recorder.log_text());
    assert_eq!(glove_count["silences"], 1, "{glove_count}");
    let silent_ms = glove_count["silent_ms"].as_u64().unwrap() as f64;
    assert!((silent_ms - longest_gap(gloves)).abs() <= 1.0, "{glove_count} against {} ms", longest_gap(gloves));
    assert!(glove_count["ended_early_ms"].as_u64().unwrap() >= 1000, "{glove_count}");
    // The robot's own streams, on the robot computer, never stopped arriving at its recorder.
    let streams = &index.last().unwrap()["streams"];
    let hand_topic = format!("/{}", keys.hand_state());
    assert!(streams[&hand_topic].get("silences").is_none(), "{hand_topic}: {}", streams[&hand_topic]);
}
