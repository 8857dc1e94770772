//! A recorder killed with SIGKILL loses at most the last second, and `dexmouse recover` turns its partial file
//! into a complete, indexed one that the independent Python reader reads whole.

mod common;

use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Proc, TempDir, Watch, dexmouse, free_port, net_args, now_ns, python_json, s, wait_for, zenoh_args};
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::net::{HandState, Health};
use nix::sys::signal::Signal;

#[test]
fn a_killed_recording_is_recovered_losing_at_most_a_second() {
    let dir = TempDir::new("crash");
    let (p_robot, p_rec) = (free_port(), free_port());
    let _robot = Proc::spawn("robot", dir.path(), &[s(&["robot", "--rig", "crash"]), net_args(p_robot, &[])].concat());
    let out = dir.path().join("rec");
    let out_s = out.display().to_string();
    // Watch what the robot publishes, to know what the recorder must have had: from before the recorder starts,
    // so that everything it records was seen here too.
    let session = zenoh_args(free_port(), &[p_robot]).open().unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let sink = seen.clone();
    let _sub = subscribe::<HandState, _>(&session, &RigKeys::new("crash").unwrap().hand_state(), move |rx| {
        sink.lock().unwrap().push(rx.msg.header.stamp_ns);
    })
    .unwrap();
    wait_for(Duration::from_secs(20), "the robot's hand states", || (!seen.lock().unwrap().is_empty()).then_some(()));
    let recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[s(&["record", "--rig", "crash", "--out", &out_s]), net_args(p_rec, &[p_robot])].concat(),
    );
    wait_for(Duration::from_secs(20), "the recording to start", || {
        std::fs::read_dir(&out).ok()?.next()?.ok().map(|e| e.path())
    });
    // The episode's file exists: nothing that arrived before now can be missing from it for the recorder's sake.
    let started_ns = now_ns();
    // Until the recorder reports having written 500 messages (2.5 s of the robot's 200 Hz hand state): several of
    // its once-a-second flushes.
    let rec_session = zenoh_args(free_port(), &[p_rec]).open().unwrap();
    let health = Watch::<Health>::new(&rec_session, &RigKeys::new("crash").unwrap().health("recorder"));
    health.wait_counter(Duration::from_secs(30), "recorded", 500);
    recorder.signal(Signal::SIGKILL);
    let killed_ns = now_ns();
    let file = std::fs::read_dir(&out).unwrap().next().unwrap().unwrap().path();
    // Counted by the robot's stamps (one machine, one clock), once this test has one stamped after the kill: then
    // it has what the robot published before it, however late a busy machine ran this test's subscriber.
    wait_for(Duration::from_secs(20), "a hand state stamped after the kill", || {
        seen.lock().unwrap().iter().any(|&t| t > killed_ns).then_some(())
    });

    let recovered = dir.path().join("recovered.mcap");
    let status = dexmouse().arg("recover").arg(&file).arg("-o").arg(&recovered).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let report = String::from_utf8_lossy(&status.stdout);
    assert!(report.contains("cut off"), "{report}");

    // Every message in the recovered file, read by the independent reader (which needs the summary).
    let py = python_json("read_mcap.py", [&recovered]);
    assert_eq!(py["has_summary"], true);
    let recorded = py["counts"]["/dexmouse/crash/hand/state"].as_u64().unwrap();
    // The robot's hand state at 200 Hz: at most what it published until the kill, and at least what it published
    // while the episode's file existed, less at most one second of it.
    let seen = seen.lock().unwrap().clone();
    let published = seen.iter().filter(|&&t| t < killed_ns).count() as u64;
    let during = seen.iter().filter(|&&t| t > started_ns && t < killed_ns).count() as u64;
    assert!(recorded > 100, "{recorded}");
    assert!(recorded <= published + 5, "recorded {recorded} of {published}");
    assert!(during - recorded.min(during) <= 200 + 40, "lost more than a second: {recorded} of {during}");
    // The default output name sits beside the input.
    let status = dexmouse().arg("recover").arg(&file).output().unwrap();
    assert!(status.status.success());
    assert!(file.with_file_name(format!("{}.recovered.mcap", file.file_stem().unwrap().to_string_lossy())).exists());
}

/// A full disk: the recorder stops with a clear error naming the file and the cause, and the episode finished
/// before is intact (file and index). Uses a 400 KB tmpfs (the tests run as root, as CI does).
#[test]
fn a_full_disk_is_a_clear_error_and_earlier_episodes_stay_intact() {
    use dexmouse_net::{Qos, TypedPublisher};
    use dexmouse_protocol::net::CameraFrame;

    let dir = TempDir::new("full-disk");
    let disk = dir.path().join("disk");
    std::fs::create_dir_all(&disk).unwrap();
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=400k", "tmpfs"])
        .arg(&disk)
        .status()
        .unwrap();
    assert!(mounted.success(), "mounting a small tmpfs needs root");
    struct Unmount(std::path::PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(&self.0).status();
        }
    }
    let _unmount = Unmount(disk.clone());

    let p_rec = free_port();
    let data = disk.join("data");
    let mut recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[
            s(&["record", "--rig", "full", "--out", &data.display().to_string(), "--task", "first"]),
            net_args(p_rec, &[]),
        ]
        .concat(),
    );
    let session = zenoh_args(free_port(), &[p_rec]).open().unwrap();
    let keys = RigKeys::new("full").unwrap();
    let mut camera = TypedPublisher::<CameraFrame>::declare(&session, &keys.camera("c"), Qos::Telemetry).unwrap();
    // Publish only once this peer is connected to the recorder (its health report reaches us).
    let healthy = Arc::new(Mutex::new(false));
    let flag = healthy.clone();
    let _health = subscribe::<dexmouse_protocol::net::Health, _>(&session, &keys.health("recorder"), move |_| {
        *flag.lock().unwrap() = true;
    })
    .unwrap();
    wait_for(Duration::from_secs(20), "the recorder's health", || (*healthy.lock().unwrap()).then_some(()));
    wait_for(Duration::from_secs(20), "the first episode", || data.join("episode-000001.mcap").exists().then_some(()));
    // JPEG-like data does not compress: random bytes.
    let mut rng = fastrand::Rng::with_seed(0x2545_F491_4F6C_DD1D);
    let mut frame = |camera: &mut TypedPublisher<CameraFrame>, size: usize| CameraFrame {
        header: camera.next_header(now_ns()),
        camera: "c".into(),
        format: "jpeg".into(),
        width: 640,
        height: 480,
        received_ns: now_ns(),
        device_sequence: 0,
        data: (0..size).map(|_| rng.u8(..)).collect(),
    };
    // A small first episode, finished properly.
    for _ in 0..5 {
        let f = frame(&mut camera, 1000);
        camera.put(&f).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let stop = dexmouse()
        .args(["episode", "stop", "--rig", "full", "--no-multicast-scouting", "--connect", &common::endpoint(p_rec)])
        .output()
        .unwrap();
    assert!(stop.status.success(), "{}", String::from_utf8_lossy(&stop.stderr));
    let start = dexmouse()
        .args([
            "episode",
            "start",
            "--rig",
            "full",
            "--task",
            "second",
            "--no-multicast-scouting",
            "--connect",
            &common::endpoint(p_rec),
        ])
        .output()
        .unwrap();
    assert!(start.status.success(), "{}", String::from_utf8_lossy(&start.stderr));
    // Then frames until the disk is full and the recorder gives up.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while recorder.is_running() {
        assert!(
            std::time::Instant::now() < deadline,
            "the recorder kept running on a full disk: {}",
            recorder.log_text()
        );
        let f = frame(&mut camera, 30_000);
        let _ = camera.put(&f);
        std::thread::sleep(Duration::from_millis(10));
    }
    let status = recorder.child.wait().unwrap();
    assert!(!status.success());
    let log = recorder.log_text();
    assert!(log.contains("No space left on device") && log.contains("episode-000002.mcap"), "{log}");
    assert!(!log.contains("panicked"), "{log}");
    // Episode 1 is whole: in the index, and read completely by the independent reader.
    let index = std::fs::read_to_string(data.join("index.jsonl")).unwrap();
    assert_eq!(index.lines().count(), 1, "{index}");
    assert!(index.contains("\"task\":\"first\""));
    let py = python_json("read_mcap.py", [data.join("episode-000001.mcap")]);
    assert_eq!(py["has_summary"], true);
    assert_eq!(py["counts"]["/dexmouse/full/camera/c"], 5);
}
