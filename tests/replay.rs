//! Looking at a recorded demo episode and sending it back to a robot, with the real binary:
//! - `dexmouse plot` draws it as PNG and SVG and reports the force feedback it saw engage and the camera's frames;
//! - `dexmouse replay` switches a separately started robot agent to replay mode, which then commands its hand with
//!   the recorded commands (the robot's `hand/command` stream carries them, glove seq 0), and leaves it in hold;
//!   from a teleoperation episode it also brings the arm to where the recording's arm went.

mod common;

use std::time::Duration;

use common::{Proc, TempDir, Watch, free_port, net_args, rig_alone, s, zenoh_args};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::{ArmState, HandCommand, Health, Mode};

const START: Duration = Duration::from_secs(20);

#[test]
fn a_demo_episode_plots_and_replays_on_a_robot() {
    let _alone = rig_alone();
    let dir = TempDir::new("replay");
    let data = dir.path().join("data");
    let o = dexmouse().args(["demo", "--seconds", "3", "--out"]).arg(&data).output().unwrap();
    assert!(o.status.success(), "demo failed: {}", String::from_utf8_lossy(&o.stderr));
    let episode = data.join("episode-000001.mcap");

    // The plot, both formats.
    for ext in ["png", "svg"] {
        let out = dir.path().join(format!("episode.{ext}"));
        let o = dexmouse().arg("plot").arg(&episode).arg("-o").arg(&out).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "plot failed: {}{text}", String::from_utf8_lossy(&o.stderr));
        let bytes = std::fs::read(&out).unwrap();
        match ext {
            "png" => assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "a PNG file"),
            _ => assert!(String::from_utf8_lossy(&bytes).contains("rendered force"), "the SVG has its panels"),
        }
        // The demo closes the hand on an object: feedback engages on the index finger.
        let index_line = text.lines().find(|l| l.trim_start().starts_with("index")).unwrap_or_default();
        assert!(!index_line.contains("engaged 0.0 s"), "{text}");
        assert!(text.contains("camera wrist:"), "{text}");
        assert!(text.contains("glove frame to feedback: p50"), "{text}");
    }
    let o = dexmouse().arg("inspect").arg(&episode).output().unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("dexmouse plot"), "inspect points to the plot");

    // A robot of another rig name (the recording's rig is the demo's): replay drives it.
    let mut r = Robot::start(&dir, &format!("replay-{}", std::process::id()), &[]);
    let (session, keys, health) = (&r.session, &r.keys, &r.health);
    let commands = Watch::<HandCommand>::new(session, &keys.hand_command());
    let text = r.replay(&episode, &[]);
    assert!(text.contains("in replay mode (was attached)"), "{text}");
    // "replayed N of M hand commands".
    let words: Vec<&str> =
        text.split("replayed ").nth(1).unwrap_or_else(|| panic!("no count: {text}")).split_whitespace().collect();
    let (sent, recorded): (u64, u64) = (words[0].parse().unwrap(), words[2].parse().unwrap());
    assert_eq!(sent, recorded, "every recorded command is sent: {text}");
    assert!(sent > 100, "the demo's 3 s at 100 Hz: {text}");
    // The robot commanded its hand with them (none answer a glove frame), then holds.
    let replayed =
        |c: &[(u64, HandCommand)]| c.iter().filter(|(_, c)| c.glove_seq == 0 && c.glove_stamp_ns == 0).count();
    commands.wait_until(START, "the robot's replayed commands", |c| replayed(c) as u64 >= sent * 9 / 10);
    let counter = health.wait_counter(START, "replay_commands", sent * 9 / 10);
    assert!(counter <= sent);
    let mode = dexmouse_robot::mode::request(session, keys, None, Duration::from_secs(5)).unwrap();
    assert_eq!(mode.mode, Mode::Hold, "replay leaves the robot in hold");
    r.proc.stop();
}

/// A robot agent of rig `rig` (with `extra` flags) as its own process, this test's Zenoh peer connected to it,
/// and its health reports.
struct Robot {
    proc: Proc,
    port: u16,
    rig: String,
    session: dexmouse_net::Session,
    keys: RigKeys,
    health: Watch<Health>,
}

impl Robot {
    fn start(dir: &TempDir, rig: &str, extra: &[&str]) -> Self {
        let port = free_port();
        let mut args = s(&["robot", "--rig", rig]);
        args.extend(s(extra));
        args.extend(net_args(port, &[]));
        let proc = Proc::spawn("robot", dir.path(), &args);
        let session = zenoh_args(free_port(), &[port]).open().unwrap();
        let keys = RigKeys::new(rig).unwrap();
        let health = Watch::<Health>::new(&session, &keys.health(dexmouse_robot::AGENT));
        health.wait_until(START, "the robot's health", |h| !h.is_empty());
        Self { proc, port, rig: rig.to_owned(), session, keys, health }
    }

    /// Runs `dexmouse replay EPISODE [EXTRA...]` against it; its output, after asserting it succeeded.
    fn replay(&self, episode: &std::path::Path, extra: &[&str]) -> String {
        let mut args = s(&["replay"]);
        args.push(episode.display().to_string());
        args.extend(s(&["--rig", &self.rig]));
        args.extend(s(extra));
        args.extend(net_args(free_port(), &[self.port]));
        let o = dexmouse().args(&args).output().unwrap();
        let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "replay failed: {text}");
        text
    }
}

fn dexmouse() -> std::process::Command {
    common::dexmouse()
}

#[test]
fn a_teleoperation_episode_replays_the_arm_too() {
    let _alone = rig_alone();
    let dir = TempDir::new("replay-arm");
    let data = dir.path().join("data");
    let o = dexmouse()
        .args(["demo", "--mode", "teleop", "--seconds", "4", "--no-camera", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "demo failed: {}", String::from_utf8_lossy(&o.stderr));
    let episode = data.join("episode-000001.mcap");
    let recorded = dexmouse_export::episode::read(&episode, "demo").unwrap();
    let arm = &recorded.arm_command;
    assert!(arm.times_ns.len() > 100, "the teleop demo records arm commands");
    let last = arm.values.last().unwrap().clone();

    let mut r = Robot::start(&dir, &format!("replay-arm-{}", std::process::id()), &["--arm", "gen3"]);
    let states = Watch::<ArmState>::new(&r.session, &r.keys.arm_state());
    let at_last = |s: &[(u64, ArmState)]| {
        s.last().is_some_and(|(_, st)| st.commanded_rad.iter().zip(&last).all(|(a, b)| (a - b).abs() < 2e-3))
    };
    let text = r.replay(&episode, &[]);
    assert!(text.contains(&format!("and {} arm commands", arm.times_ns.len())), "{text}");
    // The arm came to rest where the recording's arm last was (it starts from the arm's home, as the demo did).
    assert!(text.contains("the arm reached the recording's last position"), "{text}");
    states.wait_until(START, "the arm at the recording's last command", at_last);
    // Again, ten times as fast as recorded (from the recording's end back to its start, then through it): more
    // than the arm's velocity limits allow, so the arm falls behind its targets. It still ends where the
    // recording's arm did, not short of it where the last target went stale.
    let text = r.replay(&episode, &["--speed", "10"]);
    assert!(text.contains("the arm reached the recording's last position"), "{text}");
    states.wait_until(START, "the arm at the recording's last command after a fast replay", at_last);
    r.proc.stop();
}
