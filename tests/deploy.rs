//! The files in deploy/ work as documented: every Zenoh configuration loads, the two-machine peer pair talks
//! (with its endpoints overridden to loopback, as deploy/README.md shows), and every flag the systemd units pass
//! exists on the subcommand they run.

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use common::{dexmouse, endpoint, free_port, wait_for};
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
fn the_peer_pair_talks() {
    let port = free_port();
    let robot = ZenohArgs {
        zenoh_config: Some(deploy("zenoh/peer-robot.json5")),
        listen: vec![endpoint(port)],
        ..Default::default()
    }
    .open()
    .unwrap();
    let laptop = ZenohArgs {
        zenoh_config: Some(deploy("zenoh/peer-laptop.json5")),
        listen: vec![endpoint(free_port())],
        connect: vec![endpoint(port)],
        ..Default::default()
    }
    .open()
    .unwrap();
    let got = Arc::new(Mutex::new(Vec::new()));
    let sink = got.clone();
    let _sub = robot
        .declare_subscriber("dexmouse/deploy-test/**")
        .callback(move |s| sink.lock().unwrap().push(s.payload().to_bytes().into_owned()))
        .wait()
        .unwrap();
    wait_for(Duration::from_secs(10), "the laptop's put to reach the robot", || {
        laptop.put("dexmouse/deploy-test/glove/state", vec![1u8, 2, 3]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(20));
        (!got.lock().unwrap().is_empty()).then_some(())
    });
    assert_eq!(got.lock().unwrap()[0], vec![1, 2, 3]);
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
    assert_eq!(n, 3, "edge, robot and recorder units");
}
