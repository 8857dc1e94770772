//! The camera agent as its own process: `dexmouse sim-camera` beside a recorder, a camera that drops frames at
//! its "device" (`--drop-every`), and what reaches the recording (read back by the Python `mcap` readers): every
//! frame the agent published, each with its timing record, the device's counter showing exactly the drops the
//! agent counted, capture stamps before receive stamps before the recorder's log times, at the camera's rate.
//! And `dexmouse camera` on a device that is not there fails with a clear error and no panic.

mod common;

use std::time::Duration;

use common::{Proc, TempDir, Watch, dexmouse, free_port, net_args, python_json, s, wait_exit, zenoh_args};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::{CameraFrame, Health};
use nix::sys::signal::Signal;

const WAIT: Duration = Duration::from_secs(20);

#[test]
fn a_camera_agent_is_recorded_frame_by_frame_with_its_device_drops_counted() {
    let dir = TempDir::new("camera");
    let (p_rec, p_cam) = (free_port(), free_port());
    let data = dir.path().join("data");
    let mut recorder = Proc::spawn(
        "recorder",
        dir.path(),
        &[s(&["record", "--rig", "cam", "--out", &data.display().to_string()]), net_args(p_rec, &[])].concat(),
    );
    let session = zenoh_args(free_port(), &[p_rec, p_cam]).open().unwrap();
    let keys = RigKeys::new("cam").unwrap();
    let recorder_health = Watch::<Health>::new(&session, &keys.health("recorder"));
    recorder_health.wait_until(WAIT, "the recorder's first report", |h| !h.is_empty());
    let frames = Watch::<CameraFrame>::new(&session, &keys.camera("left"));
    let health = Watch::<Health>::new(&session, &keys.health("camera-left"));
    // Every fourth frame dropped at the device, 30 Hz, 160x120.
    let stats_file = dir.path().join("camera-stats.json").display().to_string();
    let camera_args = s(&[
        "sim-camera",
        "--rig",
        "cam",
        "--name",
        "left",
        "--size",
        "160x120",
        "--fps",
        "30",
        "--drop-every",
        "4",
        "--stats",
        &stats_file,
    ]);
    let mut camera = Proc::spawn("camera", dir.path(), &[camera_args, net_args(p_cam, &[p_rec])].concat());
    // 60 frames here, and the recorder has as many (its health counts what it wrote).
    frames.wait_until(WAIT, "60 camera frames", |f| f.len() >= 60);
    health.wait_counter(WAIT, "frames", 60);
    camera.signal(Signal::SIGINT);
    assert!(wait_exit(&mut camera.child, WAIT).success(), "{}", camera.log_text());
    let stopped_ns = common::now_ns();
    // Its final counts are in its stats file; the recorder has had a report's time after the camera stopped.
    let stats = dexmouse_net::telemetry::AgentStats::read(&dir.path().join("camera-stats.json")).unwrap();
    let (published, drops) = (stats.counters["frames"], stats.counters["device_drops"]);
    assert_eq!(stats.published["dexmouse/cam/camera/left"], published);
    recorder_health.wait_until(WAIT, "a recorder report after the camera stopped", |h| {
        h.last().is_some_and(|(_, r)| r.header.stamp_ns > stopped_ns)
    });
    recorder.signal(Signal::SIGINT);
    assert!(wait_exit(&mut recorder.child, WAIT).success(), "{}", recorder.log_text());

    // What this test's own session received: consecutive agent sequence numbers, a device counter with every
    // fourth slot missing, and times in order.
    let seen: Vec<CameraFrame> = frames.seen().iter().map(|(_, f)| f.clone()).collect();
    for w in seen.windows(2) {
        assert_eq!(w[1].header.seq, w[0].header.seq + 1);
        assert!(w[1].header.stamp_ns > w[0].header.stamp_ns);
        assert!(w[1].device_sequence > w[0].device_sequence);
    }
    assert!(seen.iter().all(|f| f.device_sequence % 4 != 3), "every fourth slot is dropped");
    assert!(seen.iter().all(|f| (f.width, f.height, f.format.as_str()) == (160, 120, "jpeg")));
    assert!(seen.iter().all(|f| f.header.stamp_ns <= f.received_ns && f.data.starts_with(&[0xFF, 0xD8])));

    // The recording, through the independent readers.
    let episode = data.join("episode-000001.mcap");
    let py = python_json("read_mcap.py", [episode.to_str().unwrap(), "--decode"]);
    let (images, timing) =
        (&py["decoded"]["/dexmouse/cam/camera/left"], &py["decoded"]["/dexmouse/cam/camera/left/timing"]);
    let (images, timing) = (images.as_array().unwrap(), timing.as_array().unwrap());
    assert_eq!((images.len() as u64, timing.len() as u64), (published, published), "every published frame recorded");
    let device: Vec<u64> = timing.iter().map(|t| t["device_sequence"].as_u64().unwrap()).collect();
    let gaps: u64 = device.windows(2).map(|w| w[1] - w[0] - 1).sum::<u64>() + device[0];
    assert_eq!(gaps, drops, "the recording's device counter shows exactly the drops the agent counted");
    assert!(drops >= published / 3 - 1, "every fourth frame: {drops} drops for {published} frames");
    for (image, t) in images.iter().zip(timing) {
        assert_eq!(image["jpeg_markers"], true);
        let (capture, received) = (t["stamp_ns"].as_u64().unwrap(), t["received_ns"].as_u64().unwrap());
        assert!(capture <= received, "captured before received");
        assert!(t["log_time"].as_u64().unwrap() >= received, "received by the agent before the recorder logged it");
    }
    // 30 slots a second: the capture stamps span the device counter's span at 1/30 s each (within a slot).
    let span_s =
        (timing[timing.len() - 1]["stamp_ns"].as_u64().unwrap() - timing[0]["stamp_ns"].as_u64().unwrap()) as f64 / 1e9;
    let slots = (device[device.len() - 1] - device[0]) as f64;
    assert!((span_s * 30.0 - slots).abs() <= 1.5, "{slots} slots over {span_s:.3} s");
    let description = py["metadata"]["config/camera-left"]["json"].as_str().unwrap();
    assert!(description.contains(r#""agent":"camera-left""#) && description.contains(r#""fps":30.0"#), "{description}");
}

#[test]
fn a_camera_device_that_is_not_there_is_a_clear_error() {
    let out = dexmouse()
        .args(["camera", "--rig", "cam", "--name", "left", "--device", "/dev/video-none", "--no-multicast-scouting"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/dev/video-none: cannot open it"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    let out = dexmouse()
        .args(["camera", "--rig", "cam", "--name", "left", "--device", "/dev/null", "--no-multicast-scouting"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("not a V4L2 device"), "{err}");
}
