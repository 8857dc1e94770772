//! The files in deploy/ work as documented: every Zenoh configuration loads, the two-machine peer pair talks over TLS
//! with its bundles (endpoints overridden to loopback, as deploy/README.md shows), and every flag the systemd units pass
//! exists on the subcommand they run.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{dexmouse, free_port, wait_for};
use dexmouse_net::ZenohArgs;
use dexmouse_net::zenoh::Wait;

fn deploy(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy").join(rel)
}

#[test]
fn every_zenoh_configuration_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(deploy("zenoh")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json5") {
            let args = ZenohArgs { zenoh_config: Some(path.clone()), ..Default::default() };
            let config = args.to_config().unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(config.get_json("scouting/multicast/enabled").unwrap(), "false", "{}", path.display());
            for (key, value) in dexmouse_net::session::TUNING {
                assert_eq!(config.get_json(key).unwrap(), *value, "{}: {key}", path.display());
            }
            n += 1;
        }
    }
    assert!(n >= 4, "expected the peer pair, the router and its client");
}

#[test]
fn the_peer_pair_talks_over_tls_with_its_bundles() {
    // The files as deployed, with each machine's bundle from `dexmouse pair add`, endpoints moved to loopback.
    let dir = common::TempDir::new("deploy-pair");
    let rig_dir = dir.path().join("rig");
    let pair = |args: &[&str]| {
        let out = dexmouse().arg("pair").args(args).output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    };
    pair(&["init", "--rig", "deploy-test", "--dir", rig_dir.to_str().unwrap()]);
    for (role, out) in [("robot", "robot"), ("edge", "laptop")] {
        let out = dir.path().join(out);
        pair(&["add", "--dir", rig_dir.to_str().unwrap(), "--role", role, "-o", out.to_str().unwrap()]);
    }
    let port = free_port();
    let tls = |p: u16| format!("tls/127.0.0.1:{p}");
    // With the files' datagram twin: QUIC datagrams on the same port, the same certificates.
    let quic = |p: u16| format!("quic/127.0.0.1:{p}?rel=0");
    let robot = ZenohArgs {
        zenoh_config: Some(deploy("zenoh/peer-robot.json5")),
        listen: vec![tls(port), quic(port)],
        rig_dir: Some(dir.path().join("robot")),
        ..Default::default()
    }
    .open()
    .unwrap();
    let laptop = ZenohArgs {
        zenoh_config: Some(deploy("zenoh/peer-laptop.json5")),
        listen: vec![tls(free_port())],
        connect: vec![tls(port), quic(port)],
        rig_dir: Some(dir.path().join("laptop")),
        ..Default::default()
    }
    .open()
    .unwrap();
    // Without the bundle the same files' TLS endpoints have no certificate: the session cannot listen.
    let bare = ZenohArgs {
        zenoh_config: Some(deploy("zenoh/peer-robot.json5")),
        listen: vec![tls(free_port())],
        ..Default::default()
    };
    assert!(bare.open().is_err(), "a TLS listener without the bundle's certificate");
    let got = Arc::new(Mutex::new(Vec::new()));
    let sink = got.clone();
    let _sub = robot
        .declare_subscriber("dexmouse/deploy-test/glove/state")
        .callback(move |s| sink.lock().unwrap().push(s.payload().to_bytes().into_owned()))
        .wait()
        .unwrap();
    wait_for(Duration::from_secs(30), "the laptop's put to reach the robot", || {
        // Best-effort, as the real-time streams are: it takes the datagram link.
        laptop
            .put("dexmouse/deploy-test/glove/state", vec![1u8, 2, 3])
            .reliability(dexmouse_net::zenoh::qos::Reliability::BestEffort)
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(20));
        (!got.lock().unwrap().is_empty()).then_some(())
    });
    assert_eq!(got.lock().unwrap()[0], vec![1, 2, 3]);
    // Two links to the robot, both under its certificate: the TLS stream and the QUIC datagram link, which is the
    // one the best-effort put took.
    let links: Vec<_> = wait_for(Duration::from_secs(30), "both links to the robot", || {
        let links: Vec<_> = laptop.info().links().wait().collect();
        (links.len() == 2).then_some(links)
    });
    let mut protocols: Vec<String> = links.iter().map(|l| l.dst().protocol().as_str().to_owned()).collect();
    protocols.sort();
    assert_eq!(protocols, ["quic", "tls"], "{links:?}");
    for link in &links {
        assert_eq!(link.auth_identifier(), Some("robot.deploy-test"), "{link:?}");
        assert_eq!(link.is_streamed(), link.dst().protocol().as_str() == "tls", "{link:?}");
    }
}

#[test]
fn systemd_units_use_flags_that_exist() {
    let mut n = 0;
    for entry in std::fs::read_dir(deploy("systemd")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        for line in text.lines().filter(|l| l.starts_with("ExecStart=") && l.contains("dexmouse ")) {
            let words: Vec<&str> = line.split_whitespace().collect();
            let sub = words[1];
            let help = dexmouse().args([sub, "--help"]).output().unwrap();
            assert!(help.status.success(), "{}: `dexmouse {sub}` does not exist", path.display());
            let help = String::from_utf8_lossy(&help.stdout);
            for flag in words.iter().filter(|w| w.starts_with("--")) {
                assert!(help.contains(flag), "{}: dexmouse {sub} has no {flag}", path.display());
            }
            n += 1;
        }
    }
    assert_eq!(n, 4, "edge, robot, recorder and router units");
    // The agents' units give Zenoh the runtimes the demo gives its agents.
    for unit in ["dexmouse-edge.service", "dexmouse-robot.service"] {
        let text = std::fs::read_to_string(deploy("systemd").join(unit)).unwrap();
        let expected = format!(
            "Environment=\"{}={}\"",
            dexmouse_net::session::ZENOH_RUNTIME_ENV,
            dexmouse_net::session::ZENOH_RUNTIME_AGENTS
        );
        assert!(text.lines().any(|l| l == expected), "{unit}: no line {expected}");
    }
    // And the measuring scripts default to the same (their floor must run with the agents' Zenoh settings).
    for script in ["latency.sh", "wakeups.sh", "hop-with-and-without-recorder.sh"] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts").join(script);
        let text = std::fs::read_to_string(&path).unwrap();
        let expected =
            format!("export ZENOH_RUNTIME=\"${{ZENOH_RUNTIME:-{}}}\"", dexmouse_net::session::ZENOH_RUNTIME_AGENTS);
        assert!(text.lines().any(|l| l == expected), "{script}: no line {expected}");
    }
}

#[test]
fn every_rig_config_loads_and_its_start_posture_is_usable() {
    let mut n = 0;
    for entry in std::fs::read_dir(deploy("rigs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let rig = dexmouse_robot::arm::RigConfig::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let section = rig.arm.as_ref().unwrap_or_else(|| panic!("{}: no [arm]", path.display()));
            let setup = dexmouse_robot::arm::ArmSetup::new(section, rig.teleop.clone())
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            // The start posture's tip is inside the workspace box, or teleoperation would begin clamped.
            let tip = setup.model.fk(&setup.start_rad).unwrap().translation.vector;
            for k in 0..3 {
                assert!(
                    tip[k] >= rig.teleop.workspace_min_m[k] && tip[k] <= rig.teleop.workspace_max_m[k],
                    "{}: the start tip {tip:?} is outside the workspace box",
                    path.display()
                );
            }
            n += 1;
        }
    }
    assert!(n >= 2, "expected the Gen3 and FR5 rigs");
    // A bad value is named.
    let dir = common::TempDir::new("bad-rig");
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[arm]\nmodel = \"gen3\"\n[teleop]\nik_rate_hz = 5000.0\n").unwrap();
    let e = dexmouse_robot::arm::RigConfig::load(&bad).unwrap_err().to_string();
    assert!(e.contains("ik_rate_hz"), "{e}");
    std::fs::write(&bad, "[arm]\nmodel = \"gen3\"\nspeed = 1\n").unwrap();
    let e = dexmouse_robot::arm::RigConfig::load(&bad).unwrap_err().to_string();
    assert!(e.contains("speed"), "{e}");
}
