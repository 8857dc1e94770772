//! The VIVE bridge (`deploy/vive-bridge/vive_bridge.py`, the rig's `tracker` agent on the Windows machine) speaks
//! our wire format: run as a real process with `--simulate`, its wrist poses, health reports, clock replies and
//! configuration reach a Rust peer and decode with our own types. Its self-test's encodings are ours byte for byte.
//!
//! The interpreter is `DEXMOUSE_PYTHON` (scripts/test.sh points it at a virtual environment with
//! `eclipse-zenoh==1.10.2`), else `python3`. What is not tested here: OpenVR itself (no SteamVR on Linux).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{TempDir, free_port, python, wait_exit, wait_for, zenoh_args};
use dexmouse_net::clock::{CLOCK_OFFSET_ENV, probe, query_all};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{RigKeys, subscribe};
use dexmouse_protocol::codec::{decode, encode_to_vec};
use dexmouse_protocol::net::{ClockReply, Header, Health, LinkState, NetMessage, WristPose};
use dexmouse_rt::stalls::StallWitness;

const BRIDGE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/vive-bridge/vive_bridge.py");
const HINT: &str = "the bridge needs Python with eclipse-zenoh 1.10.2: run the tests through scripts/test.sh, which \
                    sets DEXMOUSE_PYTHON";

/// A running bridge, killed on drop so that a failing test leaves none behind.
struct Bridge {
    child: Child,
    log: PathBuf,
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts the bridge with `args`, its clock 50 ms ahead of ours, and `dir` on its module path (for a stand-in
/// `openvr`).
fn bridge(dir: &TempDir, args: &[&str]) -> Bridge {
    let log = dir.path().join("bridge.log");
    // With --realtime, as the agents in the other tests (beside other work, poses keep their schedule).
    let child = Command::new(python())
        .arg(BRIDGE)
        .args(args)
        .arg("--realtime")
        .env("PYTHONPATH", dir.path())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .env(CLOCK_OFFSET_ENV, "50000000")
        .spawn()
        .unwrap_or_else(|e| panic!("starting {} {BRIDGE}: {e}; {HINT}", python()));
    Bridge { child, log }
}

/// Asserts that `seqs` (the poses' sequence numbers, as received) increase by one: a pose lost is a gap, allowed
/// only for the stalls of the machine itself the witness saw, 100 ms of the 100 Hz stream each (as tests/common
/// allows the agents' streams).
fn assert_no_gaps(seqs: &[u64], witness: &StallWitness) {
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "the sequence does not increase: {seqs:?}");
    let gaps: u64 = seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    let stalls = witness.stalls().at_least(common::STALL);
    let allowed = common::stall_loss_allowed(stalls, 100.0);
    assert!(gaps <= allowed, "{gaps} poses missing from the sequence (at most {allowed}, {stalls} stalls): {seqs:?}");
}

fn text(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

#[test]
fn the_self_test_passes_and_its_encodings_are_ours_byte_for_byte() {
    let out = Command::new(python()).arg(BRIDGE).arg("--self-test").output().unwrap();
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "--self-test failed: {stdout}{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["checks"].as_u64().unwrap() > 1000, "{report}");
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let pose = WristPose {
        header: Header { seq: 7, stamp_ns: 1_700_000_000_123_456_789 },
        frame_id: "vive_world".into(),
        source_id: "vive:LHR-1A2B3C4D".into(),
        position_m: [0.5, -1.25, 2.0],
        orientation_xyzw: [0.0, 0.0, half, half],
        tracked: true,
    };
    let bytes = unhex(report["wrist_pose"].as_str().unwrap());
    assert_eq!(decode::<WristPose>(&bytes).unwrap(), pose);
    assert_eq!(bytes, encode_to_vec(&pose));
    let health = Health {
        header: Header { seq: 300, stamp_ns: 1_700_000_000_000_000_000 },
        agent: "tracker".into(),
        link: LinkState::Stale,
        uptime_s: 12.5,
        counters: vec![("poses".into(), 1234), ("untracked".into(), 5)],
    };
    let bytes = unhex(report["health"].as_str().unwrap());
    assert_eq!(decode::<Health>(&bytes).unwrap(), health);
    assert_eq!(bytes, encode_to_vec(&health));
    let reply = ClockReply { t1_ns: 1, t2_ns: 1 << 40, t3_ns: u64::MAX };
    assert_eq!(unhex(report["clock_reply"].as_str().unwrap()), encode_to_vec(&reply));
}

#[test]
fn the_simulated_tracker_streams_poses_health_and_its_clock_to_a_rust_peer() {
    let witness = StallWitness::start();
    let dir = TempDir::new("vive-bridge");
    let port = free_port();
    let session = zenoh_args(port, &[]).open().unwrap();
    let keys = RigKeys::new("vive").unwrap();
    let poses = Arc::new(Mutex::new(Vec::new()));
    let sink = poses.clone();
    let (_poses_sub, pose_errors) = subscribe::<WristPose, _>(&session, &keys.wrist_pose(), move |rx| {
        sink.lock().unwrap().push(rx);
    })
    .unwrap();
    let healths = Arc::new(Mutex::new(Vec::new()));
    let sink = healths.clone();
    let (_health_sub, health_errors) =
        subscribe::<Health, _>(&session, &keys.health("tracker"), move |rx| sink.lock().unwrap().push(rx.msg)).unwrap();
    // The encodings, which the typed subscriptions do not show.
    let encodings = Arc::new(Mutex::new(std::collections::BTreeMap::<(String, String), u64>::new()));
    let sink = encodings.clone();
    let _raw = session
        .declare_subscriber(format!("dexmouse/{}/**", keys.rig()))
        .callback(move |s| {
            *sink.lock().unwrap().entry((s.key_expr().to_string(), s.encoding().to_string())).or_default() += 1;
        })
        .wait()
        .unwrap();

    let endpoint = format!("tcp/127.0.0.1:{port}");
    // 8 s: long enough for the clock probes below to find a quiet moment on a busy machine.
    let args = ["--simulate", "--connect", &endpoint, "--rig", "vive", "--rate-hz", "100", "--duration-s", "8"];
    let mut b = bridge(&dir, &args);
    wait_for(Duration::from_secs(30), "the first wrist pose", || {
        if let Ok(Some(status)) = b.child.try_wait() {
            panic!("the bridge exited with {status}: {}\n{HINT}", text(&b.log));
        }
        (!poses.lock().unwrap().is_empty()).then_some(())
    });
    // The bridge's clock is 50 ms ahead of ours (injected): its clock queryable must say so. Probed until a round
    // trip under 5 ms (a stall of the bridge, a process at normal priority, stretches one on a busy machine), so
    // the estimate is good to 2.5 ms.
    let estimate = wait_for(Duration::from_secs(20), "the bridge's clock to answer within 5 ms", || {
        probe(&session, &keys.clock("tracker"), 8, Duration::from_millis(500)).unwrap().filter(|e| e.rtt_ns < 5_000_000)
    });
    let config = query_all(&session, &keys.config("tracker"), Duration::from_secs(5)).unwrap();
    let status = wait_exit(&mut b.child, Duration::from_secs(30));
    assert!(status.success(), "the bridge exited with {status}: {}", text(&b.log));
    assert!(text(&b.log).contains("stopped"), "{}", text(&b.log));

    assert!((estimate.offset_ns - 50_000_000).abs() < 5_000_000, "{estimate:?}, injected 50 ms");
    assert_eq!(config.len(), 1, "{config:?}");
    assert_eq!(config[0].0, keys.config("tracker"));
    let described: serde_json::Value = serde_json::from_slice(&config[0].1).unwrap();
    assert_eq!(
        (described["agent"].as_str(), described["rig"].as_str()),
        (Some("tracker"), Some("vive")),
        "{described}"
    );
    assert_eq!(described["source"], "sim", "{described}");

    assert_eq!((pose_errors.count(), health_errors.count()), (0, 0));
    let poses = poses.lock().unwrap();
    let first = &poses[0].msg;
    let in_3_s = poses.iter().filter(|p| p.msg.header.stamp_ns - first.header.stamp_ns < 3_000_000_000).count();
    assert!(in_3_s >= 200, "{in_3_s} poses in the first 3 s at 100 Hz");
    assert_no_gaps(&poses.iter().map(|rx| rx.msg.header.seq).collect::<Vec<_>>(), &witness);
    let mut extent = [f64::MAX, f64::MIN];
    for (i, rx) in poses.iter().enumerate() {
        let p = &rx.msg;
        assert_eq!((p.frame_id.as_str(), p.source_id.as_str(), p.tracked), ("vive_world", "sim:vive-bridge", true));
        let norm = p.orientation_xyzw.iter().map(|c| c * c).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-9, "|q| = {norm} at pose {i}");
        assert!(p.orientation_xyzw[3] >= 0.0, "w < 0 at pose {i}");
        // On the documented 5 cm circle around (0, -0.3) in the horizontal plane.
        let radius = p.position_m[0].hypot(p.position_m[2] + 0.3);
        assert!((radius - 0.05).abs() < 1e-6, "radius {radius} at pose {i}");
        extent = [extent[0].min(p.position_m[0]), extent[1].max(p.position_m[0])];
        if i > 0 {
            let q = &poses[i - 1].msg;
            let dt = (p.header.stamp_ns as f64 - q.header.stamp_ns as f64) / 1e9;
            assert!(dt > 0.0, "stamps do not increase at pose {i}");
            let step = (0..3).map(|k| (p.position_m[k] - q.position_m[k]).powi(2)).sum::<f64>().sqrt();
            // The circle's speed is about 0.03 m/s: a step is bounded by the time it took (longer when the machine
            // itself stalled the bridge: 80 ms beside two CPU-bound processes), never a jump.
            assert!(step < 0.005 + 0.1 * dt && step / dt < 0.1, "a jump of {step} m in {dt} s at pose {i}");
            // The wrist turns at most 0.55 rad/s (±20 degrees every 4 s): a turn is bounded by the time it took too.
            let dot: f64 = (0..4).map(|k| p.orientation_xyzw[k] * q.orientation_xyzw[k]).sum();
            let turn_rad = 2.0 * dot.abs().min(1.0).acos();
            assert!(turn_rad < 0.028 + 0.6 * dt, "the wrist turned {turn_rad} rad in {dt} s at pose {i}");
        }
    }
    assert!(extent[1] - extent[0] > 0.05, "the wrist hardly moved: x in {extent:?}");
    // Stamps are the bridge's capture times on its clock: brought onto ours they precede the arrival slightly.
    let mut lag: Vec<i64> =
        poses.iter().map(|rx| rx.received_ns as i64 - estimate.to_local_ns(rx.msg.header.stamp_ns) as i64).collect();
    lag.sort_unstable();
    // (To within the estimate's error, half its round trip.)
    let error_ns = (estimate.rtt_ns / 2 + 1_000_000).max(2_000_000) as i64;
    assert!(
        (-error_ns..10_000_000).contains(&lag[lag.len() / 2]),
        "median lag {} ns (±{error_ns})",
        lag[lag.len() / 2]
    );

    let healths = healths.lock().unwrap();
    assert!(healths.len() >= 2, "{healths:?}");
    for (i, h) in healths.iter().enumerate() {
        assert_eq!((h.agent.as_str(), h.link), ("tracker", LinkState::Up), "{h:?}");
        assert_eq!(h.header.seq, healths[0].header.seq + i as u64, "{healths:?}");
        assert!(h.counters.iter().any(|(name, _)| name == "poses"), "{h:?}");
    }
    assert!(healths.windows(2).all(|w| w[1].uptime_s > w[0].uptime_s), "{healths:?}");
    let encodings = encodings.lock().unwrap();
    for (key, encoding) in [(keys.wrist_pose(), WristPose::ENCODING), (keys.health("tracker"), Health::ENCODING)] {
        let seen: Vec<_> = encodings.iter().filter(|((k, _), _)| *k == key).collect();
        assert_eq!(seen.len(), 1, "{key}: {seen:?}");
        assert_eq!(seen[0].0.1, encoding, "{key}");
    }
}

#[test]
fn the_bridge_waits_for_its_peer_and_stops_cleanly_on_ctrl_c() {
    let dir = TempDir::new("vive-bridge-wait");
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut b = bridge(&dir, &["--simulate", "--connect", &endpoint, "--rig", "vive-wait"]);
    // Nobody listens yet: a client cannot open its session, and the bridge keeps trying instead of exiting. It has
    // tried once it says so; it must then still be trying 1.5 s later (a window in which nothing may happen: on a
    // busy machine the bridge tries less often in it, which makes this check weaker, never wrong).
    wait_for(Duration::from_secs(20), "the bridge's first failed attempt", || {
        assert!(b.child.try_wait().unwrap().is_none(), "the bridge exited: {}\n{HINT}", text(&b.log));
        text(&b.log).contains("cannot open the Zenoh session").then_some(())
    });
    std::thread::sleep(Duration::from_millis(1500));
    assert!(b.child.try_wait().unwrap().is_none(), "the bridge gave up: {}\n{HINT}", text(&b.log));
    let session = zenoh_args(port, &[]).open().unwrap();
    let keys = RigKeys::new("vive-wait").unwrap();
    let count = Arc::new(Mutex::new(0u64));
    let sink = count.clone();
    let _sub = subscribe::<WristPose, _>(&session, &keys.wrist_pose(), move |_| *sink.lock().unwrap() += 1).unwrap();
    wait_for(Duration::from_secs(15), "poses once the peer is up", || (*count.lock().unwrap() >= 50).then_some(()));
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(b.child.id() as i32), nix::sys::signal::Signal::SIGINT).unwrap();
    let status = wait_exit(&mut b.child, Duration::from_secs(30));
    let log = text(&b.log);
    assert!(status.success(), "exited with {status} after SIGINT: {log}");
    assert_eq!(log.matches("cannot open the Zenoh session").count(), 1, "logged once, not every retry: {log}");
    assert!(log.contains("stopped"), "{log}");
}

/// A stand-in for pyopenvr (`openvr` 2.x) with the calls the bridge makes, scripted in time from the first successful
/// `init`: the first `init` fails (SteamVR not running); then one tracker (device 3) is tracked for 1.2 s, not
/// tracked for 1.2 s, switched off for 1.2 s, tracked for 1.2 s, then SteamVR quits; from the next `init` on it is
/// tracked again. Its pose is fixed: a 120 degree turn about (1, 1, 1) at (0.1, 1.2, -0.4).
const FAKE_OPENVR: &str = r#"
import time
VRApplication_Other = 0
k_unMaxTrackedDeviceCount = 64
TrackedDeviceClass_Invalid, TrackedDeviceClass_HMD, TrackedDeviceClass_GenericTracker = 0, 1, 3
Prop_ModelNumber_String, Prop_SerialNumber_String = 1001, 1002
TrackingUniverseStanding = 1
TrackingResult_Running_OK, TrackingResult_Calibrating_OutOfRange = 200, 101
VREvent_Quit = 700
_inits, _start, _quit_sent = 0, None, False

class VREvent_t:
    eventType = 0

class _Pose:
    def __init__(self, connected, valid, result):
        self.bDeviceIsConnected, self.bPoseIsValid, self.eTrackingResult = connected, valid, result
        self.mDeviceToAbsoluteTracking = [[0.0, 0.0, 1.0, 0.1], [1.0, 0.0, 0.0, 1.2], [0.0, 1.0, 0.0, -0.4]]

class _System:
    def getTrackedDeviceClass(self, i):
        return {0: TrackedDeviceClass_HMD, 3: TrackedDeviceClass_GenericTracker}.get(i, TrackedDeviceClass_Invalid)
    def getStringTrackedDeviceProperty(self, i, prop):
        return "LHR-TEST0001" if i == 3 else "Null Serial Number"
    def pollNextEvent(self, event):
        global _quit_sent
        if not _quit_sent and time.monotonic() - _start >= 4.8:
            _quit_sent, event.eventType = True, VREvent_Quit
            return True
        return False
    def acknowledgeQuit_Exiting(self):
        pass
    def getDeviceToAbsoluteTrackingPose(self, universe, predicted, count):
        assert universe == TrackingUniverseStanding and predicted == 0
        t = time.monotonic() - _start
        poses = [_Pose(i == 0, i == 0, TrackingResult_Running_OK) for i in range(count)]
        if _quit_sent or t < 1.2 or 3.6 <= t:
            poses[3] = _Pose(True, True, TrackingResult_Running_OK)
        elif t < 2.4:
            poses[3] = _Pose(True, False, TrackingResult_Calibrating_OutOfRange)
        else:
            poses[3] = _Pose(False, False, TrackingResult_Calibrating_OutOfRange)
        return poses

def init(kind):
    global _inits, _start
    _inits += 1
    if _inits == 1:
        raise RuntimeError("VRInitError_Init_NoServerForBackgroundApp (stand-in)")
    _start = _start or time.monotonic()
    return _System()

def shutdown():
    pass
"#;

#[test]
fn through_openvr_the_bridge_reports_tracked_lost_and_missing_trackers_and_survives_steamvr() {
    let witness = StallWitness::start();
    let dir = TempDir::new("vive-bridge-openvr");
    std::fs::write(dir.path().join("openvr.py"), FAKE_OPENVR).unwrap();
    let port = free_port();
    let session = zenoh_args(port, &[]).open().unwrap();
    let keys = RigKeys::new("vive-vr").unwrap();
    let poses = Arc::new(Mutex::new(Vec::new()));
    let sink = poses.clone();
    let (_p, pose_errors) =
        subscribe::<WristPose, _>(&session, &keys.wrist_pose(), move |rx| sink.lock().unwrap().push(rx.msg)).unwrap();
    let healths = Arc::new(Mutex::new(Vec::new()));
    let sink = healths.clone();
    let (_h, _) =
        subscribe::<Health, _>(&session, &keys.health("tracker"), move |rx| sink.lock().unwrap().push(rx.msg)).unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut b = bridge(&dir, &["--connect", &endpoint, "--rig", "vive-vr", "--duration-s", "8.5"]);
    let status = wait_exit(&mut b.child, Duration::from_secs(30));
    let log = text(&b.log);
    assert!(status.success(), "exited with {status}: {log}\n{HINT}");
    assert_eq!(log.matches("SteamVR is not available").count(), 1, "{log}");
    assert_eq!(log.matches("connected to SteamVR").count(), 2, "{log}");
    assert!(log.contains("is off or disconnected") && log.contains("SteamVR is quitting"), "{log}");

    // Health follows the tracker: Down (no SteamVR), Up, Stale (not tracked), Down (off), ..., Up at the end.
    let healths = healths.lock().unwrap();
    let mut links: Vec<LinkState> = healths.iter().map(|h| h.link).collect();
    links.dedup();
    assert_eq!(links[..4], [LinkState::Down, LinkState::Up, LinkState::Stale, LinkState::Down], "{healths:?}");
    assert!(links.contains(&LinkState::Down) && links.last() == Some(&LinkState::Up), "{links:?}");

    assert_eq!(pose_errors.count(), 0);
    let poses = poses.lock().unwrap();
    let half = 0.5f64;
    let (mut tracked, mut untracked) = (0, 0);
    assert_no_gaps(&poses.iter().map(|p| p.header.seq).collect::<Vec<_>>(), &witness);
    for (i, p) in poses.iter().enumerate() {
        assert_eq!(p.source_id, "vive:LHR-TEST0001");
        // Tracked: the device's pose; not tracked: the last good one, flagged.
        for (got, want) in p.orientation_xyzw.iter().zip([half; 4]).chain(p.position_m.iter().zip([0.1, 1.2, -0.4])) {
            assert!((got - want).abs() < 1e-12, "pose {i}: {p:?}");
        }
        if p.tracked { tracked += 1 } else { untracked += 1 }
    }
    assert!(tracked > 150 && untracked > 60, "{tracked} tracked, {untracked} not tracked");
    // No poses while the tracker is off, nor while SteamVR restarts; tracked ones after each.
    let pauses: Vec<usize> =
        (1..poses.len()).filter(|&i| poses[i].header.stamp_ns - poses[i - 1].header.stamp_ns > 500_000_000).collect();
    assert_eq!(pauses.len(), 2, "pauses before poses {pauses:?}");
    assert!(pauses.iter().all(|&i| poses[i].tracked) && !poses[pauses[0] - 1].tracked, "{pauses:?}");
}

/// On a paired rig the bridge joins with the tracker's bundle (`--rig-dir`): TLS with mutual authentication and the
/// rig's policy. A Rust peer with the console's bundle receives its poses; a bundle of another role is refused by the
/// bridge before it connects (the wrist pose is the tracker's alone to publish).
#[test]
fn on_a_paired_rig_the_bridge_joins_with_the_trackers_bundle() {
    let dir = TempDir::new("vive-paired");
    let d = dir.path();
    let pair = |args: &[&str]| {
        let out = common::dexmouse().arg("pair").args(args).output().unwrap();
        assert!(out.status.success(), "pair {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let authority = d.join("authority").display().to_string();
    pair(&["init", "--rig", "vivelab", "--dir", &authority]);
    let bundle = |role: &str| d.join(role).display().to_string();
    for role in ["tracker", "console"] {
        pair(&["add", "--dir", &authority, "--role", role, "-o", &bundle(role)]);
    }
    let port = free_port();
    let endpoint = format!("tls/127.0.0.1:{port}");
    let session = dexmouse_net::ZenohArgs {
        listen: vec![endpoint.clone()],
        no_multicast_scouting: true,
        rig_dir: Some(PathBuf::from(bundle("console"))),
        ..Default::default()
    }
    .open()
    .unwrap();
    let keys = RigKeys::new("vivelab").unwrap();
    let poses = Arc::new(Mutex::new(0u64));
    let sink = poses.clone();
    let (_sub, _) =
        subscribe::<WristPose, _>(&session, &keys.wrist_pose(), move |_| *sink.lock().unwrap() += 1).unwrap();

    // Another role's bundle: refused at once, with the reason.
    let wrong = Command::new(python())
        .args([BRIDGE, "--simulate", "--connect", &endpoint, "--rig-dir", &bundle("console")])
        .output()
        .unwrap_or_else(|e| panic!("{e}; {HINT}"));
    assert_eq!(wrong.status.code(), Some(2), "{}", String::from_utf8_lossy(&wrong.stderr));
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("the wrist pose is the tracker's"));

    // The tracker's bundle: the rig's name comes from it.
    let args = ["--simulate", "--connect", &endpoint, "--rig-dir", &bundle("tracker"), "--duration-s", "30"];
    let mut b = bridge(&dir, &args);
    wait_for(Duration::from_secs(30), "100 wrist poses over TLS", || {
        if let Ok(Some(status)) = b.child.try_wait() {
            panic!("the bridge exited with {status}: {}\n{HINT}", text(&b.log));
        }
        (*poses.lock().unwrap() >= 100).then_some(())
    });
    // And what it sent went over the rig's TLS link, authenticated as the tracker.
    let links: Vec<_> = session.info().links().wait().collect();
    assert!(
        links.iter().any(|l| l.src().protocol().as_str() == "tls" && l.auth_identifier() == Some("tracker.vivelab")),
        "{links:?}"
    );
    b.child.kill().unwrap();
    let _ = b.child.wait();
}
