//! A recorder killed with SIGKILL loses at most the last second, and `dexmouse recover` turns its partial file
//! into a complete, indexed one that the independent Python reader reads whole.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Proc, TempDir, dexmouse, free_port, net_args, now_ns, python, s, wait_for, zenoh_args};
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::HandState;
use nix::sys::signal::Signal;

#[test]
fn a_killed_recording_is_recovered_losing_at_most_a_second() {
    let dir = TempDir::new("crash");
    let (p_robot, p_rec) = (free_port(), free_port());
    let _robot = Proc::spawn("robot", dir.path(), &[s(&["robot", "--rig", "crash"]), net_args(p_robot, &[])].concat());
    let out = dir.path().join("rec");
    let out_s = out.display().to_string();
    let recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[s(&["record", "--rig", "crash", "--out", &out_s]), net_args(p_rec, &[p_robot])].concat(),
    );
    // Watch what the robot publishes, to know what the recorder must have had.
    let session = zenoh_args(free_port(), &[p_robot]).open().unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let sink = seen.clone();
    let _sub = subscribe::<HandState, _>(&session, &RigKeys::new("crash").unwrap().hand_state(), move |rx| {
        sink.lock().unwrap().push(rx.received_ns);
    })
    .unwrap();
    wait_for(Duration::from_secs(20), "the recording to start", || {
        std::fs::read_dir(&out).ok()?.next()?.ok().map(|e| e.path())
    });
    std::thread::sleep(Duration::from_millis(2500));
    recorder.signal(Signal::SIGKILL);
    let killed_ns = now_ns();
    let file = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();

    let recovered = dir.path().join("recovered.mcap");
    let status = dexmouse().arg("recover").arg(&file).arg("-o").arg(&recovered).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let report = String::from_utf8_lossy(&status.stdout);
    assert!(report.contains("cut off"), "{report}");

    // Every message in the recovered file, read by the independent reader (which needs the summary).
    let py = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py"))
        .arg(&recovered)
        .output()
        .unwrap();
    assert!(py.status.success(), "{}", String::from_utf8_lossy(&py.stderr));
    let py: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    assert_eq!(py["has_summary"], true);
    let recorded = py["counts"]["/dexmouse/crash/hand/state"].as_u64().unwrap();
    // The robot's hand state at 200 Hz: what arrived here until the kill, less at most one second of it.
    let published = seen.lock().unwrap().iter().filter(|&&t| t < killed_ns).count() as u64;
    assert!(recorded > 100, "{recorded}");
    assert!(recorded <= published + 5, "recorded {recorded} of {published}");
    assert!(published - recorded.min(published) <= 200 + 40, "lost more than a second: {recorded} of {published}");
    // The default output name sits beside the input.
    let status = dexmouse().arg("recover").arg(&file).output().unwrap();
    assert!(status.status.success());
    assert!(file.with_file_name(format!("{}.recovered.mcap", file.file_stem().unwrap().to_string_lossy())).exists());
}
