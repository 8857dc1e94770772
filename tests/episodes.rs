//! Episodes: controlled from another process through `dexmouse episode` (the recorder's queryable) and from single
//! keys in the recorder's terminal (a real pseudo-terminal, as over SSH), each a file of its own, indexed with
//! task, outcome, counts and gaps, decodable by the independent readers; Ctrl-C finishes the current one.

mod common;

use std::io::Write;
use std::process::Stdio;
use std::time::Duration;

use common::{Proc, TempDir, dexmouse, endpoint, free_port, net_args, python, s, wait_exit, wait_for};
use nix::sys::signal::Signal;
use serde_json::Value;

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
    let _robot = Proc::spawn("robot", dir.path(), &[s(&["robot", "--rig", "ep"]), net_args(p_robot, &[])].concat());
    let data = dir.path().join("data");
    let data_s = data.display().to_string();
    let mut recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[
            s(&["record", "--rig", "ep", "--out", &data_s, "--wait", "--collection-mode", "teleoperation"]),
            net_args(p_rec, &[p_robot]),
        ]
        .concat(),
    );
    let started = wait_for(Duration::from_secs(20), "the recorder to answer", || {
        let (ok, out, _) = episode(p_rec, &["start", "--task", "pick ball"]);
        ok.then_some(out)
    });
    assert!(started.contains("\"episode\":1"), "{started}");
    let (ok, _, err) = episode(p_rec, &["start"]);
    assert!(!ok && err.contains("already recording"), "{err}");
    std::thread::sleep(Duration::from_millis(1200));
    let (ok, out, err) = episode(p_rec, &["stop", "--outcome", "success"]);
    assert!(ok, "{err}");
    assert!(out.contains("\"outcome\":\"success\""), "{out}");
    let (ok, _, err) = episode(p_rec, &["stop"]);
    assert!(!ok && err.contains("no episode is recording"), "{err}");

    // Episode 2 is thrown away.
    assert!(episode(p_rec, &["start", "--task", "peg"]).0);
    std::thread::sleep(Duration::from_millis(500));
    let (ok, out, _) = episode(p_rec, &["discard"]);
    assert!(ok && out.contains("\"discarded\":2"), "{out}");
    // Episode 3 is finished by Ctrl-C.
    assert!(episode(p_rec, &["start", "--task", "hammer"]).0);
    std::thread::sleep(Duration::from_millis(800));
    recorder.stop();

    let entries = index(&data);
    assert_eq!(entries.len(), 2, "{entries:?}");
    assert_eq!((entries[0]["id"].as_u64(), entries[0]["task"].as_str()), (Some(1), Some("pick ball")));
    assert_eq!(entries[0]["outcome"], "success");
    assert_eq!((entries[1]["id"].as_u64(), entries[1]["outcome"].is_null()), (Some(3), true));
    let streams = entries[0]["streams"].as_object().unwrap();
    let hand = &streams["/dexmouse/ep/hand/state"];
    assert!(hand["count"].as_u64().unwrap() > 150, "1.2 s of 200 Hz hand state: {hand}");
    assert_eq!(hand["gaps"], 0);
    assert!(entries[0]["duration_s"].as_f64().unwrap() > 1.0);
    assert!(data.join("episode-000001.mcap").exists() && data.join("episode-000003.mcap").exists());
    assert!(!data.join("episode-000002.mcap").exists(), "the discarded episode is gone");

    // Every message of an episode decodes with the independent readers, and its metadata says what it was.
    let out = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py"))
        .args([data.join("episode-000001.mcap").to_str().unwrap(), "--decode"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let py: Value = serde_json::from_slice(&out.stdout).unwrap();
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
    std::thread::sleep(Duration::from_millis(1000));
    again.signal(Signal::SIGINT);
    assert!(wait_exit(&mut again.child, Duration::from_secs(10)).success());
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
    let mut press = |k: &[u8], wait_ms: u64| {
        keys.write_all(k).unwrap();
        keys.flush().unwrap();
        std::thread::sleep(Duration::from_millis(wait_ms));
    };
    std::thread::sleep(Duration::from_millis(2500)); // the recorder starts
    press(b" ", 1000); // start
    press(b" ", 300); // stop
    press(b"s", 300); // the last one succeeded
    press(b" ", 600); // start another
    press(b"\x1b[D", 600); // ← re-record it: discard and start again
    press(b"\x1b[C", 300); // → stop
    press(b"f", 300);
    press(b"q", 0); // quit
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
