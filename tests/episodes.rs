//! Episodes: controlled from another process through `dexmouse episode` (the recorder's queryable) and from single
//! keys in the recorder's terminal (a real pseudo-terminal, as over SSH), each a file of its own, indexed with
//! task, outcome, counts and gaps, decodable by the independent readers; Ctrl-C finishes the current one.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::Duration;

use common::{
    Proc, TempDir, Watch, dexmouse, endpoint, free_port, net_args, python_json, s, wait_exit, wait_for, zenoh_args,
};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::Health;
use dexmouse_rt::stalls::StallWitness;
use nix::sys::signal::Signal;
use serde_json::Value;

/// The longest any awaited event may take on a busy machine before the test fails.
const WAIT: Duration = Duration::from_secs(20);

fn index(dir: &std::path::Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("index.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn episode(port: u16, args: &[&str]) -> (bool, String, String) {
    let out = dexmouse()
        .arg("episode")
        .args(args)
        .args([
            "--rig",
            "ep",
            "--connect",
            &endpoint(port),
            "--no-multicast-scouting",
            "--listen",
            &endpoint(free_port()),
        ])
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn episodes_are_started_stopped_marked_and_discarded_from_another_process() {
    let dir = TempDir::new("episodes");
    let (p_robot, p_rec) = (free_port(), free_port());
    // The robot holds: a holding robot says nothing about how data is collected, so the recorder's own
    // --collection-mode is what each episode records (a following robot's live mode would replace it, whenever its
    // once-a-second report arrives; tests/teleop.rs checks that).
    // Both at the agents' raised priority, as the demo runs them (and the robot's service unit): at nice 0 beside
    // CPU-bound processes a transmit thread waits its turn for longer than its queue holds the 200 Hz hand state.
    let robot_args = s(&["robot", "--rig", "ep", "--start-mode", "hold", "--realtime"]);
    let _robot = Proc::spawn("robot", dir.path(), &[robot_args, net_args(p_robot, &[])].concat());
    let data = dir.path().join("data");
    let data_s = data.display().to_string();
    let mut recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[
            s(&[
                "record",
                "--rig",
                "ep",
                "--out",
                &data_s,
                "--wait",
                "--collection-mode",
                "teleoperation",
                "--realtime",
            ]),
            net_args(p_rec, &[p_robot]),
        ]
        .concat(),
    );
    // The recorder's health counts what it has written: the test waits on that, not on time.
    let session = zenoh_args(free_port(), &[p_rec]).open().unwrap();
    let health = Watch::<Health>::new(&session, &RigKeys::new("ep").unwrap().health("recorder"));
    let started = wait_for(Duration::from_secs(20), "the recorder to answer", || {
        let (ok, out, _) = episode(p_rec, &["start", "--task", "pick ball"]);
        ok.then_some(out)
    });
    assert!(started.contains("\"episode\":1"), "{started}");
    // Episode 1's hand state has no gap but for what a stall of the machine itself drops (100 ms of the 200 Hz
    // stream per stall of 50 ms or more that the witness sees).
    let witness = StallWitness::start();
    let (ok, _, err) = episode(p_rec, &["start"]);
    assert!(!ok && err.contains("already recording"), "{err}");
    // 250 messages written: more than 1.2 s of the robot's 200 Hz hand state.
    let recorded = health.wait_counter(WAIT, "recorded", 250);
    let (ok, out, err) = episode(p_rec, &["stop", "--outcome", "success"]);
    let stalls = witness.finish();
    assert!(ok, "{err}");
    assert!(out.contains("\"outcome\":\"success\""), "{out}");
    let (ok, _, err) = episode(p_rec, &["stop"]);
    assert!(!ok && err.contains("no episode is recording"), "{err}");

    // Episode 2 is thrown away.
    assert!(episode(p_rec, &["start", "--task", "peg"]).0);
    let recorded = health.wait_counter(WAIT, "recorded", recorded + 50);
    let (ok, out, _) = episode(p_rec, &["discard"]);
    assert!(ok && out.contains("\"discarded\":2"), "{out}");
    // Episode 3 is finished by Ctrl-C.
    assert!(episode(p_rec, &["start", "--task", "hammer"]).0);
    health.wait_counter(WAIT, "recorded", recorded + 100);
    recorder.stop();

    let entries = index(&data);
    assert_eq!(entries.len(), 2, "{entries:?}");
    assert_eq!((entries[0]["id"].as_u64(), entries[0]["task"].as_str()), (Some(1), Some("pick ball")));
    assert_eq!(entries[0]["outcome"], "success");
    assert_eq!((entries[1]["id"].as_u64(), entries[1]["outcome"].is_null()), (Some(3), true));
    let streams = entries[0]["streams"].as_object().unwrap();
    let hand = &streams["/dexmouse/ep/hand/state"];
    assert!(hand["count"].as_u64().unwrap() > 150, "1.2 s of 200 Hz hand state: {hand}");
    let allowed = common::stall_loss_allowed(stalls.at_least(common::STALL), 200.0);
    assert!(hand["gaps"].as_u64().unwrap() <= allowed, "hand state lost (at most {allowed}): {hand}; {stalls:?}");
    assert!(entries[0]["duration_s"].as_f64().unwrap() > 1.0);
    assert!(data.join("episode-000001.mcap").exists() && data.join("episode-000003.mcap").exists());
    assert!(!data.join("episode-000002.mcap").exists(), "the discarded episode is gone");

    // Every message of an episode decodes with the independent readers, and its metadata says what it was.
    let py = python_json("read_mcap.py", [data.join("episode-000001.mcap").to_str().unwrap(), "--decode"]);
    assert_eq!(py["metadata"]["episode"]["task"], "pick ball");
    assert_eq!(py["metadata"]["episode"]["mode"], "teleoperation");
    assert_eq!(py["counts"]["/dexmouse/ep/hand/state"].as_u64(), hand["count"].as_u64());

    // `dexmouse inspect` reports the dataset.
    let report = dexmouse().arg("inspect").arg(&data).output().unwrap();
    assert!(report.status.success());
    let report = String::from_utf8_lossy(&report.stdout);
    assert!(report.contains("2 episodes") && report.contains("pick ball") && report.contains("success"), "{report}");

    // A new recorder continues the numbering.
    let mut again = Proc::spawn(
        "recorder-2",
        dir.path(),
        &[s(&["record", "--rig", "ep", "--out", &data_s]), net_args(free_port(), &[p_robot])].concat(),
    );
    wait_for(WAIT, "the new recorder's first episode", || data.join("episode-000004.mcap").exists().then_some(()));
    again.signal(Signal::SIGINT);
    assert!(wait_exit(&mut again.child, Duration::from_secs(30)).success());
    assert_eq!(index(&data).last().unwrap()["id"], 4);
}

#[test]
fn single_keys_in_the_recorders_terminal_control_episodes() {
    let dir = TempDir::new("keys");
    let p_robot = free_port();
    let _robot = Proc::spawn("robot", dir.path(), &[s(&["robot", "--rig", "keys"]), net_args(p_robot, &[])].concat());
    let data = dir.path().join("data");
    let command = format!(
        "{} record --rig keys --out {} --wait --task tap --listen {} --connect {} --no-multicast-scouting",
        env!("CARGO_BIN_EXE_dexmouse"),
        data.display(),
        endpoint(free_port()),
        endpoint(p_robot)
    );
    // `script` runs the recorder on a pseudo-terminal of its own, as an SSH session does, and types what we send.
    let log = std::fs::File::create(dir.path().join("script.log")).unwrap();
    let mut term = std::process::Command::new("script")
        .args(["-qfec", &command, "/dev/null"])
        .stdin(Stdio::piped())
        .stdout(log)
        .stderr(Stdio::null())
        .spawn()
        .expect("script (util-linux) runs the recorder on a pseudo-terminal");
    let mut keys = term.stdin.take().unwrap();
    let script_log = dir.path().join("script.log");
    let log = || std::fs::read_to_string(&script_log).unwrap_or_default();
    let episode_file = |id: u64| data.join(format!("episode-{id:06}.mcap"));
    // Each key, then what it does to the dataset (every change rewrites the index; each episode is a file).
    let mut press = |k: &[u8], what: &str, done: &dyn Fn() -> bool| {
        keys.write_all(k).unwrap();
        keys.flush().unwrap();
        wait_for(WAIT, what, || done().then_some(()));
    };
    // The recorder prints its keys once its terminal is in raw mode.
    wait_for(WAIT, "the recorder's key help", || log().contains("keys: space").then_some(()));
    let outcome = |i: usize| index(&data).get(i).and_then(|e| e["outcome"].as_str().map(str::to_owned));
    press(b" ", "episode 1 to start", &|| episode_file(1).exists());
    press(b" ", "episode 1 to stop", &|| index(&data).len() == 1);
    press(b"s", "episode 1 marked a success", &|| outcome(0).as_deref() == Some("success"));
    press(b" ", "episode 2 to start", &|| episode_file(2).exists());
    // ← re-record it: discard and start again.
    press(b"\x1b[D", "episode 2 discarded and 3 started", &|| !episode_file(2).exists() && episode_file(3).exists());
    press(b"\x1b[C", "episode 3 to stop", &|| index(&data).len() == 2);
    press(b"f", "episode 3 marked a failure", &|| outcome(1).as_deref() == Some("failure"));
    keys.write_all(b"q").unwrap();
    keys.flush().unwrap();
    let status = wait_exit(&mut term, Duration::from_secs(15));
    assert!(
        status.success(),
        "{status}: {}",
        std::fs::read_to_string(dir.path().join("script.log")).unwrap_or_default()
    );
    let entries = index(&data);
    let summary: Vec<(u64, &str, Option<&str>)> = entries
        .iter()
        .map(|e| (e["id"].as_u64().unwrap(), e["task"].as_str().unwrap(), e["outcome"].as_str()))
        .collect();
    assert_eq!(summary, vec![(1, "tap", Some("success")), (3, "tap", Some("failure"))]);
    assert!(!data.join("episode-000002.mcap").exists());
}

#[test]
fn a_stream_that_stops_during_an_episode_is_said_at_once_and_written_in_the_index() {
    use dexmouse_net::recorder_status::RecorderStatus;
    use dexmouse_net::zenoh::Wait;
    use std::sync::{Arc, Mutex};
    use std::time::Instant;

    let dir = TempDir::new("silences");
    let (p_robot, p_rec) = (free_port(), free_port());
    let robot_args = s(&["robot", "--rig", "ep", "--realtime"]);
    let _robot = Proc::spawn("robot", dir.path(), &[robot_args, net_args(p_robot, &[])].concat());
    let data = dir.path().join("data");
    let record = s(&["record", "--rig", "ep", "--out", data.to_str().unwrap(), "--realtime"]);
    let recorder = Proc::spawn("recorder", dir.path(), &[record, net_args(p_rec, &[p_robot])].concat());
    let link = dir.path().join("glove").display().to_string();
    let _glove = Proc::spawn("sim-glove", dir.path(), &s(&["sim-glove", "--link", &link]));
    wait_for(WAIT, "the glove's link", || std::fs::read_link(dir.path().join("glove")).ok());
    // The edge dials the robot and the recorder itself: the edge that comes back is reached the same way.
    let edge_args = |port| [s(&["edge", "--rig", "ep", "--port", &link]), net_args(port, &[p_robot, p_rec])].concat();
    let edge = Proc::spawn("edge", dir.path(), &edge_args(free_port()));
    let session = zenoh_args(free_port(), &[p_rec, p_robot]).open().unwrap();
    let keys = RigKeys::new("ep").unwrap();
    let edge_health = Watch::<Health>::new(&session, &keys.health("edge"));
    let recorder_health = Watch::<Health>::new(&session, &keys.health("recorder"));
    let statuses = Arc::new(Mutex::new(Vec::<RecorderStatus>::new()));
    let sink = statuses.clone();
    let _status = session
        .declare_subscriber(keys.recorder_status())
        .callback(move |s| sink.lock().unwrap().extend(serde_json::from_slice(&s.payload().to_bytes()).ok()))
        .wait()
        .unwrap();
    let silent_now = || {
        let seen = statuses.lock().unwrap();
        seen.last().and_then(|s| s.current.as_ref()).map(|c| c.silent.clone())
    };
    edge_health.wait_counter(WAIT, "glove_published", 200);
    wait_for(WAIT, "the recorder to record", || silent_now().filter(|s| s.is_empty()));
    let witness = StallWitness::start();

    // The edge dies: the recorder says at once that the glove stopped arriving, once, and its status names it,
    // while the robot's hand state goes on.
    edge.signal(Signal::SIGKILL);
    let killed = Instant::now();
    let silent = wait_for(WAIT, "the recorder's status to name the glove silent", || {
        silent_now().filter(|s| s.iter().any(|s| s == "glove/state"))
    });
    let said_after = killed.elapsed();
    assert!(!silent.contains(&"hand/state".to_owned()), "{silent:?}");
    let warning = "/dexmouse/ep/glove/state stopped arriving";
    wait_for(WAIT, "the recorder's warning", || recorder.log_text().contains(warning).then_some(()));
    assert!(said_after < Duration::from_secs(10), "said {said_after:?} after the kill");

    // The edge again: the glove comes back, and the recorder says so.
    let _edge = Proc::spawn("edge-again", dir.path(), &edge_args(free_port()));
    wait_for(WAIT, "the glove back in the recorder's status", || {
        silent_now().filter(|s| !s.iter().any(|s| s == "glove/state"))
    });
    let resumed_after = killed.elapsed();
    let stalls = witness.finish();
    recorder_health.wait_counter(WAIT, "silences", 1);
    let log = recorder.log_text();
    assert_eq!(log.matches(warning).count(), 1, "said once: {log}");
    assert!(log.contains("/dexmouse/ep/glove/state arrives again, after"), "{log}");

    let (ok, out, err) = episode(p_rec, &["stop"]);
    assert!(ok, "{err}");
    let reply: Value = serde_json::from_str(&out).unwrap();
    assert!(reply["silences"].as_u64().unwrap() >= 1, "{reply}");
    // The index says how long the glove was silent: from its last message before the kill to its first after the
    // edge came back, so no shorter than until the status said it, no longer than until the status said it back
    // plus how long before the kill that last message came: up to one frame of the 100 Hz glove, plus a delay too
    // short for the stall witness to count, plus the longest stall of the machine it saw.
    let entries = index(&data);
    let streams = entries[0]["streams"].as_object().unwrap();
    let glove = &streams["/dexmouse/ep/glove/state"];
    let silent_ms = glove["silent_ms"].as_u64().unwrap();
    assert_eq!(glove["silences"], 1, "{glove}");
    assert!(glove.get("ended_early_ms").is_none(), "it came back: {glove}");
    let before_kill = Duration::from_millis(10) + dexmouse_rt::stalls::THRESHOLD + stalls.longest;
    let (low, high) = (said_after.as_millis() as u64, (resumed_after + before_kill).as_millis() as u64);
    assert!(silent_ms + 5 >= low && silent_ms <= high + 5, "{silent_ms} ms, not in {low}..{high}: {glove}; {stalls:?}");
    assert!(streams["/dexmouse/ep/hand/state"].get("silences").is_none(), "{streams:?}");

    // The independent reader finds the same hole in the file: one gap of a second or more, as long as the index's.
    let py = python_json("mcap_silences.py", [data.join("episode-000001.mcap").to_str().unwrap(), "1000000000"]);
    let file = &py["/dexmouse/ep/glove/state"];
    assert_eq!(file["long_gaps"], 1, "{py}");
    assert_eq!(file["longest_gap_ns"].as_u64().unwrap() / 1_000_000, silent_ms, "{py}");
    assert_eq!(py["/dexmouse/ep/hand/state"]["long_gaps"], 0, "{py}");

    // `dexmouse inspect` of the file says it too, from the log times alone.
    let report = dexmouse().arg("inspect").arg(data.join("episode-000001.mcap")).output().unwrap();
    let report = String::from_utf8_lossy(&report.stdout);
    let row = report.lines().find(|l| l.trim_start().starts_with("/dexmouse/ep/glove/state ")).unwrap_or_default();
    let seconds = file["longest_gap_ns"].as_u64().unwrap() as f64 / 1e9;
    assert!(row.contains(&format!("1 ({seconds:.1} s)")), "{report}");
}
