//! One router for two rigs of a lab (issue 11, "Routers"): `dexmouse router --rig-listen` serves `lab1` and `lab2`,
//! each on its own TLS listener (lab1 with its QUIC datagram twin) with that rig's router certificate. Each rig runs
//! its real loop through the router (the simulated glove, the edge and the robot, Zenoh clients of the router, with
//! their bundles): each rig's console receives its own rig's glove state and hand commands and nothing of the other
//! rig's, `dexmouse status` through the router lists only the asking rig's agents, a lab1 machine dialling lab2's
//! listener gets nothing at all, and a lab1 machine with its own access policy turned off can neither watch lab2 nor
//! command its hand: the router's copy of the policies stops it.

mod common;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use common::{Proc, TempDir, dexmouse, free_port, s, wait_for};
use dexmouse_net::session::ZenohMode;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Qos, TypedPublisher, ZenohArgs, subscribe};
use dexmouse_protocol::net::{HandCommand, Header};

const WAIT: Duration = Duration::from_secs(20);
const ROLES: [&str; 4] = ["router", "edge", "robot", "console"];

/// Rig `rig` with a bundle per role of [`ROLES`] in `dir/<rig>-<role>`.
fn make_rig(dir: &Path, rig: &str) {
    let authority = dir.join(format!("{rig}-authority"));
    let pair = |args: &[&str]| {
        let out = dexmouse().arg("pair").args(args).output().unwrap();
        assert!(out.status.success(), "pair {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    pair(&["init", "--rig", rig, "--dir", authority.to_str().unwrap()]);
    for role in ROLES {
        let out = dir.join(format!("{rig}-{role}"));
        pair(&["add", "--dir", authority.to_str().unwrap(), "--role", role, "-o", out.to_str().unwrap()]);
    }
}

fn bundle(dir: &Path, rig: &str, role: &str) -> PathBuf {
    dir.join(format!("{rig}-{role}"))
}

/// Counts the samples a session receives on `key_expr` (none if the router refuses the subscription).
fn count(session: &dexmouse_net::Session, key_expr: &str) -> (Arc<AtomicU64>, impl Sized) {
    let n = Arc::new(AtomicU64::new(0));
    let c = n.clone();
    let sub = session
        .declare_subscriber(key_expr.to_owned())
        .callback(move |_| {
            c.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    (n, sub)
}

/// The rig's loop as Zenoh clients of the router at `entry`: the glove, the edge, the robot.
fn start_loop(dir: &Path, rig: &str, entry: &str) -> Vec<Proc> {
    let client = |role: &str| {
        s(&[
            "--rig-dir",
            bundle(dir, rig, role).to_str().unwrap(),
            "--mode",
            "client",
            "--connect",
            entry,
            "--no-multicast-scouting",
        ])
    };
    let link = dir.join(format!("{rig}-glove")).display().to_string();
    let glove = Proc::spawn(&format!("{rig}-glove"), dir, &s(&["sim-glove", "--link", &link]));
    wait_for(WAIT, "the glove's link", || std::fs::read_link(&link).ok());
    let robot = Proc::spawn(&format!("{rig}-robot"), dir, &[s(&["robot"]), client("robot")].concat());
    let edge = Proc::spawn(&format!("{rig}-edge"), dir, &[s(&["edge", "--port", &link]), client("edge")].concat());
    vec![glove, robot, edge]
}

#[test]
fn one_router_serves_two_rigs_that_never_see_each_other() {
    let dir = TempDir::new("router");
    let d = dir.path();
    make_rig(d, "lab1");
    make_rig(d, "lab2");
    let (p1, p2) = (free_port(), free_port());
    let (lab1_at, lab2_at) = (format!("tls/127.0.0.1:{p1}"), format!("tls/127.0.0.1:{p2}"));
    let serve = |rig: &str, endpoint: &str| format!("{}={endpoint}", bundle(d, rig, "router").display());
    let router = Proc::spawn(
        "router",
        d,
        &s(&[
            "router",
            "--rig-listen",
            &serve("lab1", &lab1_at),
            "--rig-listen",
            &serve("lab1", &format!("quic/127.0.0.1:{p1}?rel=0")),
            "--rig-listen",
            &serve("lab2", &lab2_at),
            "--no-multicast-scouting",
        ]),
    );
    // A Zenoh client gives up at start when its router is not there: start the rigs once it listens.
    for p in [p1, p2] {
        wait_for(WAIT, "the router to listen", || std::net::TcpStream::connect(("127.0.0.1", p)).ok());
    }
    let _lab1 = start_loop(d, "lab1", &lab1_at);
    let _lab2 = start_loop(d, "lab2", &lab2_at);

    let console = |rig: &str, entry: &str| {
        ZenohArgs {
            mode: Some(ZenohMode::Client),
            connect: vec![entry.to_owned()],
            no_multicast_scouting: true,
            rig_dir: Some(bundle(d, rig, "console")),
            ..Default::default()
        }
        .open()
        .unwrap()
    };
    let (c1, c2) = (console("lab1", &lab1_at), console("lab2", &lab2_at));
    // Each console watches its own rig's loop and tries to watch the other's.
    let (own1, _s1) = count(&c1, "dexmouse/lab1/hand/command");
    let (gloves1, _s2) = count(&c1, "dexmouse/lab1/glove/state");
    let (other1, _s3) = count(&c1, "dexmouse/lab2/**");
    let (own2, _s4) = count(&c2, "dexmouse/lab2/hand/command");
    let (other2, _s5) = count(&c2, "dexmouse/lab1/**");
    // A machine of lab1 at lab2's listener: lab2's authority did not sign its certificate (a peer: it opens, alone).
    let intruder = ZenohArgs {
        connect: vec![lab2_at.clone()],
        no_multicast_scouting: true,
        rig_dir: Some(bundle(d, "lab1", "console")),
        listen: vec![format!("tls/127.0.0.1:{}", free_port())],
        ..Default::default()
    }
    .open()
    .unwrap();
    let (intruded, _s6) = count(&intruder, "dexmouse/**");
    // A machine of lab1 whose owner turned its own access policy off: only the router's copy of the policies stands
    // between it and lab2 (whose machines accept whatever the router, lab2's router certificate, sends them).
    let rogue = || {
        let args = ZenohArgs {
            mode: Some(ZenohMode::Client),
            connect: vec![lab1_at.clone()],
            no_multicast_scouting: true,
            rig_dir: Some(bundle(d, "lab1", "console")),
            ..Default::default()
        };
        let mut config = args.to_config().unwrap();
        config.insert_json5("access_control", r#"{"enabled": false}"#).unwrap();
        dexmouse_net::zenoh::open(config).wait().unwrap()
    };
    // Two of them: one watches, one commands (a session's own puts reach its own subscribers).
    let (rogue_watch, rogue) = (rogue(), rogue());
    let (rogue_got, _s7) = count(&rogue_watch, "dexmouse/lab2/**");
    let marked = Arc::new(AtomicU64::new(0));
    let m = marked.clone();
    let _s8 = subscribe::<HandCommand, _>(&c2, "dexmouse/lab2/hand/command", move |rx| {
        if rx.msg.glove_seq == 4_242_424 {
            m.fetch_add(1, Ordering::Relaxed);
        }
    })
    .unwrap();

    // Both loops run through the router: 200 hand commands each (2 s at 100 Hz, longer on a busy machine).
    wait_for(WAIT, "200 hand commands of each rig through the router", || {
        (own1.load(Ordering::Relaxed) >= 200 && own2.load(Ordering::Relaxed) >= 200).then_some(())
    });
    assert!(gloves1.load(Ordering::Relaxed) >= 100, "lab1's console gets its glove state");
    // `status` through the router, from each rig's console bundle: only its own agents.
    let status = |rig: &str, entry: &str| {
        let out = dexmouse()
            .args(["status", "--json", "--rig-dir", bundle(d, rig, "console").to_str().unwrap()])
            .args(["--mode", "client", "--connect", entry, "--no-multicast-scouting"])
            .output()
            .unwrap();
        assert!(out.status.success(), "status of {rig}: {}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let mut up: Vec<String> = v["agents"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|a| a["present"] == true)
            .map(|a| a["agent"].as_str().unwrap().to_owned())
            .collect();
        up.sort();
        (v["rig"].as_str().unwrap().to_owned(), up)
    };
    // (`status` reports what it saw in its wait: on a busy machine an agent's presence may come after it, so ask
    // until both of the rig's agents are listed, then check that nothing else is.)
    for (rig, entry) in [("lab1", &lab1_at), ("lab2", &lab2_at)] {
        let (seen_rig, up) = wait_for(WAIT, "status listing the rig's edge and robot", || {
            let (r, up) = status(rig, entry);
            (up.iter().any(|a| a == "edge") && up.iter().any(|a| a == "robot")).then_some((r, up))
        });
        assert_eq!((seen_rig.as_str(), up), (rig, vec!["edge".to_owned(), "robot".to_owned()]), "status of {rig}");
    }
    // The rogue commands lab2's hand, a thousand times.
    let mut cmd = TypedPublisher::<HandCommand>::declare(&rogue, "dexmouse/lab2/hand/command", Qos::Control).unwrap();
    for k in 0..1000u64 {
        let h = Header { seq: k, stamp_ns: 1 };
        cmd.put(&HandCommand { header: h, glove_seq: 4_242_424, glove_stamp_ns: 1, targets_rad: vec![3.0; 8] })
            .unwrap();
    }
    // After all that traffic, nothing crossed.
    let before = own1.load(Ordering::Relaxed);
    wait_for(WAIT, "100 more hand commands of lab1", || (own1.load(Ordering::Relaxed) >= before + 100).then_some(()));
    assert_eq!(other1.load(Ordering::Relaxed), 0, "lab1's console received lab2's samples");
    assert_eq!(other2.load(Ordering::Relaxed), 0, "lab2's console received lab1's samples");
    assert_eq!(intruded.load(Ordering::Relaxed), 0, "a lab1 machine at lab2's listener received samples");
    assert_eq!(rogue_got.load(Ordering::Relaxed), 0, "the router let a lab1 machine watch lab2");
    assert_eq!(marked.load(Ordering::Relaxed), 0, "the router let a lab1 machine command lab2's hand");
    let log = router.log_text();
    assert!(log.contains("rig lab1 on") && log.contains("rig lab2 on"), "the router says what it serves:\n{log}");
    // The intruder redialled lab2's listener all along: the router logged the refusal, once per reason.
    wait_for(WAIT, "the router to log the refused intruder", || {
        router.log_text().contains("router: refused a machine at the TLS/QUIC handshake").then_some(())
    });
    assert!(!router.log_text().contains("Hint: increase the system open file limit"), "Zenoh's per-attempt lines");
    let _ = c1.close().wait();
    let _ = c2.close().wait();
}
