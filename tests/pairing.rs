//! A paired rig refuses strangers: real agents with bundles from `dexmouse pair` (TLS only, mutual authentication,
//! the roles' access policy) keep working for each other, while a peer without a certificate, one of another rig's
//! authority and one whose certificate has the wrong role each try to watch the glove, command the hand, send
//! feedback, switch the mode and control the recorder, and get or cause nothing. Denied traffic is silent in Zenoh
//! (a denied put returns Ok, a denied query ends with no reply), so every check watches the receiving side, against
//! a legitimate observer that receives all the while.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{Proc, TempDir, Watch, dexmouse, free_port, s, wait_for};
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Qos, RigKeys, TypedPublisher, ZenohArgs, subscribe};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample, HandCommand, Header, Health};

const WAIT: Duration = Duration::from_secs(20);

fn pair(args: &[&str]) {
    let out = dexmouse().arg("pair").args(args).output().unwrap();
    assert!(out.status.success(), "pair {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// Rig `rig` in `dir/rig`, with a bundle per role named in `roles`, in `dir/<role>`.
fn make_rig(dir: &Path, rig: &str, roles: &[&str]) -> PathBuf {
    let rig_dir = dir.join(format!("{rig}-authority"));
    pair(&["init", "--rig", rig, "--dir", rig_dir.to_str().unwrap()]);
    for role in roles {
        let out = dir.join(format!("{rig}-{role}"));
        pair(&[
            "add",
            "--dir",
            rig_dir.to_str().unwrap(),
            "--role",
            role,
            "--host",
            "127.0.0.1",
            "-o",
            out.to_str().unwrap(),
        ]);
    }
    rig_dir
}

fn bundle(dir: &Path, rig: &str, role: &str) -> String {
    dir.join(format!("{rig}-{role}")).display().to_string()
}

/// A session of this test with `bundle` (or none), connecting to `endpoint`.
fn session(bundle: Option<String>, endpoint: &str) -> dexmouse_net::Session {
    ZenohArgs {
        connect: vec![endpoint.to_owned()],
        no_multicast_scouting: true,
        rig_dir: bundle.map(PathBuf::from),
        listen: vec![],
        ..Default::default()
    }
    .open()
    .unwrap()
}

/// Counts the glove samples a session receives.
fn count_gloves(session: &dexmouse_net::Session, keys: &RigKeys) -> (Arc<AtomicU64>, impl Sized) {
    let n = Arc::new(AtomicU64::new(0));
    let c = n.clone();
    let sub = subscribe::<GloveSample, _>(session, &keys.glove_state(), move |_| {
        c.fetch_add(1, Ordering::Relaxed);
    })
    .unwrap();
    (n, sub)
}

#[test]
fn a_paired_rig_works_for_its_roles_and_refuses_strangers_other_rigs_and_wrong_roles() {
    // A whole rig, and thousands of strangers' puts: not beside the demo's rig, whose every frame is counted.
    let _alone = common::rig_alone();
    let dir = TempDir::new("pairing");
    let d = dir.path();
    make_rig(d, "lab1", &["robot", "edge", "recorder", "console", "tracker"]);
    make_rig(d, "lab2", &["edge"]);
    let port = free_port();
    let robot_at = format!("tls/127.0.0.1:{port}");
    // The robot's datagram twin on the same port number (UDP): QUIC, TLS 1.3 and the same certificates.
    let quic_at = format!("quic/127.0.0.1:{port}?rel=0");
    let off = "--no-multicast-scouting";
    let listen = format!("{robot_at},{quic_at}");
    let robot_args = s(&["robot", "--rig-dir", &bundle(d, "lab1", "robot"), "--listen", &listen, off]);
    let robot = Proc::spawn("robot", d, &robot_args);
    let link = d.join("glove").display().to_string();
    let _glove = Proc::spawn("sim-glove", d, &s(&["sim-glove", "--link", &link]));
    wait_for(WAIT, "the glove's link", || std::fs::read_link(d.join("glove")).ok());
    let edge_args = s(&["edge", "--rig-dir", &bundle(d, "lab1", "edge"), "--port", &link, "--connect", &robot_at, off]);
    let _edge = Proc::spawn("edge", d, &edge_args);
    let data = d.join("data");
    let rec = s(&["record", "--rig-dir", &bundle(d, "lab1", "recorder"), "--out", data.to_str().unwrap(), "--wait"]);
    let _recorder = Proc::spawn("recorder", d, &[rec, s(&["--connect", &robot_at, off])].concat());
    let keys = RigKeys::new("lab1").unwrap();

    // The console sees the rig: glove state flows, feedback engages, the health reports come.
    let console = session(Some(bundle(d, "lab1", "console")), &robot_at);
    let (console_gloves, _c1) = count_gloves(&console, &keys);
    let edge_health = Watch::<Health>::new(&console, &keys.health("edge"));
    let robot_health = Watch::<Health>::new(&console, &keys.health("robot"));
    edge_health.wait_counter(WAIT, "feedback_written", 50);
    let impostor_cmds = Arc::new(Mutex::new(0u64));
    let seen = impostor_cmds.clone();
    let (_c2, _) = subscribe::<HandCommand, _>(&console, &keys.hand_command(), move |rx| {
        if rx.msg.glove_seq == 4_242_424 {
            *seen.lock().unwrap() += 1;
        }
    })
    .unwrap();

    // Three strangers: no certificate (plain TCP cannot even reach a TLS-only agent; it connects to nothing), a
    // machine of another rig's authority, and a machine of this rig with the wrong role (the tracker's).
    let no_cert = session(None, &format!("tcp/127.0.0.1:{port}"));
    let other_rig = session(Some(bundle(d, "lab2", "edge")), &robot_at);
    let wrong_role = session(Some(bundle(d, "lab1", "tracker")), &robot_at);
    // The same three at the robot's QUIC endpoint alone, against a console that receives glove state over it.
    let no_cert_udp = session(None, &format!("udp/127.0.0.1:{port}"));
    let other_rig_quic = session(Some(bundle(d, "lab2", "edge")), &quic_at);
    let wrong_role_quic = session(Some(bundle(d, "lab1", "tracker")), &quic_at);
    let console_quic = session(Some(bundle(d, "lab1", "console")), &quic_at);
    let (quic_gloves, _c3) = count_gloves(&console_quic, &keys);
    let strangers = [
        ("no certificate", &no_cert),
        ("another rig's authority", &other_rig),
        ("the wrong role", &wrong_role),
        ("no certificate (UDP to the QUIC port)", &no_cert_udp),
        ("another rig's authority over QUIC", &other_rig_quic),
        ("the wrong role over QUIC", &wrong_role_quic),
    ];
    let counts: Vec<_> = strangers.iter().map(|(_, s)| count_gloves(s, &keys)).collect();

    // Each stranger commands the hand and sends feedback, a thousand times each, while the console receives 300
    // more glove samples (3 s at 100 Hz, longer on a busy machine).
    let before = console_gloves.load(Ordering::Relaxed);
    let (edge_fb0, robot_fb0) =
        (edge_health.counter("feedback_received").unwrap(), robot_health.counter("feedback_published").unwrap());
    for (name, s) in &strangers {
        let mut cmd = TypedPublisher::<HandCommand>::declare(s, &keys.hand_command(), Qos::Control).unwrap();
        let mut fb = TypedPublisher::<FeedbackCommand>::declare(s, &keys.glove_feedback(), Qos::Control).unwrap();
        for k in 0..1000u32 {
            let h = Header { seq: u64::from(k), stamp_ns: 1 };
            cmd.put(&HandCommand { header: h, glove_seq: 4_242_424, glove_stamp_ns: 1, targets_rad: vec![3.0; 8] })
                .unwrap_or_else(|e| panic!("{name}: a denied put still returns Ok in Zenoh: {e}"));
            let _ = fb.put(&FeedbackCommand {
                header: h,
                glove_seq: 4_242_424,
                glove_stamp_ns: 1,
                robot_position_ticks: [Some(0); 5],
            });
        }
    }
    wait_for(WAIT, "300 more glove samples at the console", || {
        (console_gloves.load(Ordering::Relaxed) >= before + 300).then_some(())
    });
    // Both counters after the strangers' feedback: taken from reports that came after it.
    let (r_edge, r_robot) = (edge_health.len(), robot_health.len());
    wait_for(WAIT, "the next health reports", || {
        (edge_health.len() > r_edge + 1 && robot_health.len() > r_robot + 1).then_some(())
    });
    assert!(quic_gloves.load(Ordering::Relaxed) > 0, "the console over QUIC received no glove state");
    for ((name, _), (n, _)) in strangers.iter().zip(&counts) {
        assert_eq!(n.load(Ordering::Relaxed), 0, "{name} received glove state");
    }
    assert_eq!(*impostor_cmds.lock().unwrap(), 0, "a stranger's hand command reached the console");
    let edge_fb = edge_health.counter("feedback_received").unwrap() - edge_fb0;
    let robot_fb = robot_health.counter("feedback_published").unwrap() - robot_fb0;
    // The two counters come from reports taken up to a second apart on each side (100 feedback messages at
    // 100 Hz, each way): a margin of 300 is far below the 1000 that any one stranger's feedback would add.
    assert!(
        edge_fb <= robot_fb + 300,
        "the edge took {edge_fb} feedback messages while the robot sent {robot_fb}: strangers' feedback got in"
    );

    // Switching the mode and controlling the recorder: refused (no answer), and nothing changes.
    let ask = |bundle_dir: Option<String>, args: &[&str]| {
        let mut cmd = dexmouse();
        cmd.args(args).args(["--connect", &robot_at, off]);
        match bundle_dir {
            Some(b) => cmd.args(["--rig-dir", &b]),
            None => cmd.args(["--rig", "lab1"]),
        };
        cmd.output().unwrap()
    };
    // All six at once: a stranger that reaches nothing waits out the client's 5 s for the agent's presence.
    let tries = [
        ("the wrong role", Some(bundle(d, "lab1", "tracker"))),
        ("another rig", Some(bundle(d, "lab2", "edge"))),
        ("no certificate", None),
    ];
    std::thread::scope(|scope| {
        let mut runs = Vec::new();
        for (name, b) in &tries {
            runs.push((name, "switched the mode", scope.spawn(|| ask(b.clone(), &["mode", "hold"]))));
            runs.push((
                name,
                "started an episode",
                scope.spawn(|| ask(b.clone(), &["episode", "start", "--task", "impostor"])),
            ));
        }
        for (name, what, run) in runs {
            let out = run.join().unwrap();
            assert!(!out.status.success(), "{name} {what}");
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(err.contains("is up but nothing answered") || err.contains("is up on rig"), "{name}: {err}");
        }
    });
    // The operator's own machine (the edge's bundle) still can, and the robot never left attached before.
    let mode = ask(Some(bundle(d, "lab1", "edge")), &["mode"]);
    let mode: serde_json::Value = serde_json::from_slice(&mode.stdout).unwrap();
    assert_eq!(mode["mode"], "attached", "a stranger's switch took effect");
    assert!(
        !data.join("index.jsonl").exists()
            || !std::fs::read_to_string(data.join("index.jsonl")).unwrap().contains("impostor")
    );
    let started = ask(Some(bundle(d, "lab1", "edge")), &["episode", "start", "--task", "legit"]);
    assert!(started.status.success(), "{}", String::from_utf8_lossy(&started.stderr));
    let stopped = ask(Some(bundle(d, "lab1", "console")), &["episode", "stop"]);
    assert!(stopped.status.success(), "{}", String::from_utf8_lossy(&stopped.stderr));
    let index = std::fs::read_to_string(data.join("index.jsonl")).unwrap();
    assert!(index.contains("\"task\":\"legit\"") && !index.contains("impostor"), "{index}");
    // The robot's log names the machine that connected with the wrong role (whose requests it then ignored), once
    // per link it opened, by its certificate.
    let log = robot.log_text();
    let named = log.lines().filter(|l| l.contains("link up") && l.contains("certificate tracker.lab1")).count();
    assert!(named >= 1, "the robot's log does not name the tracker-role peer:\n{log}");
    // The strangers refused at the handshake (another rig's authority, no certificate) redialled all along: each
    // reason is logged once, the attempts are counted, and none of Zenoh's own per-attempt warnings is left.
    let refused: Vec<&str> =
        log.lines().filter(|l| l.contains("refused a machine at the TLS/QUIC handshake")).collect();
    assert!(!refused.is_empty(), "the robot logged no refused handshake:\n{log}");
    for line in &refused {
        println!("robot: {line}");
    }
    let mut reasons: Vec<&str> = refused.iter().map(|l| l.split("handshake: ").nth(1).unwrap_or(l)).collect();
    reasons.iter_mut().for_each(|r| *r = r.split(" (it holds").next().unwrap_or(r));
    let mut unique = reasons.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), reasons.len(), "a reason logged twice: {refused:#?}");
    assert!(!log.contains("Hint: increase the system open file limit"), "Zenoh's per-attempt warnings:\n{log}");
    let counted = robot_health.counter("refused_handshakes").unwrap_or(0);
    assert!(counted >= refused.len() as u64, "refused_handshakes {counted} for {} reasons", refused.len());
    let _ = console.close().wait();
}

#[test]
fn two_rigs_on_one_machine_with_multicast_scouting_never_see_each_other() {
    let _alone = common::rig_alone();
    let dir = TempDir::new("two-rigs");
    let d = dir.path();
    let mut observers = Vec::new();
    let mut agents = Vec::new();
    for rig in ["rig-a", "rig-b"] {
        make_rig(d, rig, &["robot", "console"]);
        // Multicast scouting on (Zenoh's default): each rig's agents find everyone on the machine.
        agents.push(Proc::spawn(&format!("{rig}-robot"), d, &s(&["robot", "--rig-dir", &bundle(d, rig, "robot")])));
        let obs = ZenohArgs { rig_dir: Some(bundle(d, rig, "console").into()), ..Default::default() }.open().unwrap();
        let foreign = Arc::new(AtomicU64::new(0));
        let own = Arc::new(AtomicU64::new(0));
        // Its own rig's keys, and the other rig's: the policy lets it ask only for its own (a wider subscription
        // such as dexmouse/** is refused whole), so the second one shows that nothing of the other rig gets in.
        let other = if rig == "rig-a" { "rig-b" } else { "rig-a" };
        let o = own.clone();
        let mine = obs.declare_subscriber(format!("dexmouse/{rig}/**")).callback(move |_| {
            o.fetch_add(1, Ordering::Relaxed);
        });
        let f = foreign.clone();
        let theirs = obs.declare_subscriber(format!("dexmouse/{other}/**")).callback(move |_| {
            f.fetch_add(1, Ordering::Relaxed);
        });
        let subs = (mine.wait().unwrap(), theirs.wait().unwrap());
        observers.push((rig, obs, subs, own, foreign));
    }
    // Each observer receives 1000 samples of its own rig (hand states at 200 Hz, health) ...
    for (rig, _, _, own, _) in &observers {
        wait_for(WAIT, &format!("{rig}'s own samples"), || (own.load(Ordering::Relaxed) >= 1000).then_some(()));
    }
    // ... and none of the other's. Multicast scouting told every session of the three others on the machine, but the
    // TLS handshakes across rigs fail (each listener trusts only its rig's authority): each observer is connected to
    // its own robot alone.
    for (rig, obs, _, _, foreign) in &observers {
        assert_eq!(foreign.load(Ordering::Relaxed), 0, "{rig} saw the other rig's samples");
        let peers: Vec<_> = obs.info().peers_zid().wait().collect();
        assert_eq!(peers.len(), 1, "{rig}'s observer is connected to {peers:?}: only its own robot may be");
    }
    drop(agents);
}

#[test]
fn the_demo_runs_whole_over_a_paired_rig() {
    let _alone = common::rig_alone();
    let dir = TempDir::new("demo-tls");
    let s = common::run_demo(dir.path(), "tls", &["--seconds", "3", "--tls"]);
    assert_eq!(s["transport"], "tls");
    let glove = s["glove_frames"].as_u64().unwrap();
    assert!(glove >= common::floor_less_stalls(&s, 150, 100.0), "{s}");
    // As exact as over plain TCP (tests/demo.rs): every glove frame commanded the hand, and the recording holds
    // everything that was published. Until the TLS link was patched (third_party/zenoh-link-tls, tests/tls_links.rs)
    // links failed under traffic both ways, and a few best-effort samples were lost each time.
    // (But for what a witnessed stall of the machine itself loses: tests/common.)
    common::assert_glove_frames_commanded(&s, 100.0);
    assert_eq!(s["feedback_frames"], s["hand_commands"], "one feedback per glove frame the robot got: {s}");
    common::assert_feedback_written(&s);
    assert!(s["feedback_engaged_frames"].as_u64().unwrap() > 0, "{s}");
    // Nothing lost on the loop but what a stall of the machine itself drops (the glove's stream to the robot, the
    // feedback's back); on the way to the recorder, the same (glove, feedback and hand commands at 100 Hz, hand
    // state at 200 Hz).
    let allowed = common::recording_loss_allowed(&s, 500.0);
    let glove_allowed = common::recording_loss_allowed(&s, 100.0);
    for (what, n) in s["drops"].as_object().unwrap() {
        let bound = match what.as_str() {
            "recording_gaps" => allowed,
            "robot_glove_seq_gaps" | "feedback_lost" => glove_allowed,
            _ => 0,
        };
        assert!(n.as_u64().unwrap() <= bound, "{what}: {n} lost (at most {bound}): {s}");
    }
    let (published, recorded) = (&s["published_messages"], &s["recorded_messages"]);
    assert_eq!(published["/dexmouse/demo/glove/state"].as_u64(), Some(glove), "{s}");
    let mut missing = 0;
    for (topic, n) in published.as_object().unwrap() {
        let got = recorded.get(topic).and_then(serde_json::Value::as_u64).unwrap_or(0);
        assert!(got <= n.as_u64().unwrap(), "{topic} recorded more than published: {s}");
        missing += n.as_u64().unwrap() - got;
    }
    assert!(missing <= allowed, "{missing} published messages not recorded (at most {allowed}): {s}");
}
