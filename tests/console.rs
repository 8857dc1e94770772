//! `dexmouse console` against a rig of real agents (the simulated glove on a pseudo-terminal, the edge, the robot
//! with its simulated hand, the recorder), each its own process:
//! - in `tmux` (its own server), as over SSH: every agent shows up with its streams; space, `s` and the letter
//!   alias of → start, mark and stop an episode, and the dataset's `index.jsonl` shows it; `q` quits.
//! - in a real headless Chromium driven by Playwright (`tests/console_page.py`): the page shows every agent and
//!   live rates, updates its cells in place, and its buttons start and stop an episode.
//! - with a stalled client: one that never reads its event stream loses its oldest updates while the rig's loop,
//!   the console's model and every other client go on; it gets the newest when it reads again.

mod common;

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use common::{Proc, Rig, TempDir, console_rig as rig, dataset_index as index, free_port, python, s, wait_for};
use serde_json::Value;

const WAIT: Duration = Duration::from_secs(60);

/// A tmux server of the test's own, so nothing of the user's is touched; killed on drop.
struct Tmux {
    socket: String,
}

impl Tmux {
    fn run(&self, args: &[&str]) -> std::process::Output {
        Command::new("tmux")
            .args(["-L", &self.socket])
            .args(args)
            .output()
            .expect("tmux runs (scripts/test.sh installs it)")
    }

    fn screen(&self) -> String {
        String::from_utf8_lossy(&self.run(&["capture-pane", "-p", "-t", "con"]).stdout).into_owned()
    }

    fn keys(&self, keys: &[&str]) {
        let out = self.run(&[&["send-keys", "-t", "con"][..], keys].concat());
        assert!(out.status.success(), "send-keys: {}", String::from_utf8_lossy(&out.stderr));
    }

    /// Waits until the screen shows a line with every one of `parts`.
    fn wait_line(&self, what: &str, parts: &[&str]) -> String {
        wait_for(WAIT, what, || {
            let screen = self.screen();
            screen.lines().any(|l| parts.iter().all(|p| l.contains(p))).then_some(screen)
        })
    }
}

impl Drop for Tmux {
    fn drop(&mut self) {
        let _ = self.run(&["kill-server"]);
    }
}

#[test]
fn the_terminal_view_in_tmux_shows_the_rig_and_its_keys_start_mark_and_stop_an_episode() {
    let dir = TempDir::new("console-tmux");
    let rig = rig(dir.path(), "con-tmux");
    let tmux = Tmux { socket: format!("dexmouse-test-{}", std::process::id()) };
    let command = format!(
        "{} console --rig con-tmux {} 2> {}; echo console exited $?; sleep 60",
        env!("CARGO_BIN_EXE_dexmouse"),
        rig.net.join(" "),
        dir.path().join("console.log").display()
    );
    let out = tmux.run(&["new-session", "-d", "-s", "con", "-x", "140", "-y", "50", &command]);
    assert!(out.status.success(), "tmux new-session: {}", String::from_utf8_lossy(&out.stderr));

    // Every agent up, and the streams live.
    for agent in ["edge", "robot", "recorder"] {
        tmux.wait_line(&format!("the {agent} up"), &[agent, " up "]);
    }
    // The glove's 100 Hz, or most of it on a busy machine: the rate is the stream's second column.
    wait_for(WAIT, "glove frames at their rate", || {
        let screen = tmux.screen();
        let line = screen.lines().find(|l| l.contains("glove/state"))?.to_owned();
        let hz: f64 = line.split_whitespace().skip_while(|w| !w.contains("glove/state")).nth(1)?.parse().ok()?;
        (hz > 50.0).then_some(())
    });
    tmux.wait_line("hand states", &["hand/state"]);
    tmux.wait_line("the recorder's status", &["recorder: idle; 0 episodes"]);
    tmux.wait_line("the robot's mode", &["mode: attached"]);

    // Space starts an episode (the recorder's status says so), s marks it, l (→) stops it.
    tmux.keys(&["Space"]);
    tmux.wait_line("episode 1 recording", &["recording episode 1 \"pick\""]);
    tmux.keys(&["s"]);
    tmux.wait_line("episode 1 marked", &["recording episode 1", "success"]);
    tmux.keys(&["l"]);
    tmux.wait_line("episode 1 stopped", &["idle; 1 episodes (1 success, 0 failure)"]);
    let entries = index(&rig.data);
    assert_eq!(entries.len(), 1, "{entries:?}");
    assert_eq!((entries[0]["id"].as_u64(), entries[0]["outcome"].as_str()), (Some(1), Some("success")));
    assert_eq!(entries[0]["task"], "pick");

    // 3 holds the robot, 1 attaches it again (through its own mode queryable); q quits the console.
    tmux.keys(&["3"]);
    tmux.wait_line("the robot holding", &["mode: hold"]);
    tmux.keys(&["1"]);
    tmux.wait_line("the robot attached again", &["mode: attached"]);
    tmux.keys(&["q"]);
    tmux.wait_line("the console to quit", &["console exited 0"]);
}

/// Starts `dexmouse console --http` on a free port; waits until it serves.
fn web_console(dir: &Path, rig: &Rig, name: &str) -> (Proc, u16) {
    let port = free_port();
    let args =
        [s(&["console", "--rig", name, "--no-terminal", "--http", &format!("127.0.0.1:{port}")]), rig.net.clone()];
    let console = Proc::spawn("console", dir, &args.concat());
    wait_for(WAIT, "the console's page", || TcpStream::connect(("127.0.0.1", port)).ok());
    (console, port)
}

fn get(port: u16, path: &str) -> String {
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(c, "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n").unwrap();
    let mut text = String::new();
    c.read_to_string(&mut text).unwrap();
    text
}

#[test]
fn the_page_in_chromium_shows_every_agent_and_live_rates_and_its_buttons_start_and_stop_an_episode() {
    let dir = TempDir::new("console-web");
    let rig = rig(dir.path(), "con-web");
    let (mut console, port) = web_console(dir.path(), &rig, "con-web");
    let screenshot = std::env::var_os("DEXMOUSE_CONSOLE_SCREENSHOT")
        .map(PathBuf::from)
        .unwrap_or_else(|| dir.path().join("console.png"));
    let out = Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/console_page.py"))
        .arg(format!("http://127.0.0.1:{port}/"))
        .arg(&screenshot)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the browser test failed (scripts/test.sh installs chromium and playwright):\n{}\n{}\nconsole:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
        console.log_text()
    );
    let report: Value = serde_json::from_slice(&out.stdout).unwrap();
    println!("{report:#}");
    assert!(report["glove_hz"].as_f64().unwrap() > 50.0, "{report}");
    assert_eq!(report["cells_replaced"], 0, "cells are updated in place: {report}");
    // The buttons went through the recorder: one episode, in the dataset's index.
    let entries = index(&rig.data);
    assert_eq!(entries.len(), 1, "{entries:?}");
    assert_eq!(entries[0]["task"], "pick");
    assert!(std::fs::metadata(&screenshot).unwrap().len() > 10_000, "a screenshot of the page");
    console.stop();
}

/// Reads server-sent events from `r` until one arrives; returns its id.
fn next_event_id(r: &mut impl BufRead) -> u64 {
    let mut line = String::new();
    loop {
        line.clear();
        assert!(r.read_line(&mut line).unwrap() > 0, "the event stream ended");
        if let Some(id) = line.trim_end().strip_prefix("id: ").or_else(|| line.trim_end().strip_prefix("id:")) {
            return id.trim().parse().unwrap();
        }
    }
}

#[test]
fn a_stalled_client_loses_its_oldest_updates_and_slows_nothing() {
    let dir = TempDir::new("console-stall");
    let rig = rig(dir.path(), "con-stall");
    let (mut console, port) = web_console(dir.path(), &rig, "con-stall");
    wait_for(WAIT, "the robot in the console's snapshot", || {
        get(port, "/snapshot").contains("\"robot\"").then_some(())
    });

    // A client that asks for the event stream with a small receive buffer and then reads nothing.
    let stalled = small_buffer_client(port);
    let mut req = stalled.try_clone().unwrap();
    write!(req, "GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n").unwrap();
    // A client that reads, beside it.
    let reader = TcpStream::connect(("127.0.0.1", port)).unwrap();
    // A server that stops sending fails the test with a reason instead of hanging it (both clients).
    reader.set_read_timeout(Some(WAIT)).unwrap();
    stalled.set_read_timeout(Some(WAIT)).unwrap();
    write!(&reader, "GET /events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n").unwrap();
    let mut reader = BufReader::new(reader);
    let first = next_event_id(&mut reader);

    // Long enough for the stalled client's buffers to fill many times over (a snapshot is ~2 KB, five a second).
    let glove_frames = |s: &str| -> u64 {
        let v: Value = serde_json::from_str(s.split("\r\n\r\n").nth(1).unwrap_or("{}")).unwrap_or(Value::Null);
        let streams = v["streams"].as_array().cloned().unwrap_or_default();
        streams.iter().find(|st| st["stream"] == "glove/state").and_then(|st| st["received"].as_u64()).unwrap_or(0)
    };
    let start = Instant::now();
    let frames_before = glove_frames(&get(port, "/snapshot"));
    let mut last = first;
    while start.elapsed() < Duration::from_secs(12) {
        last = next_event_id(&mut reader);
    }
    let elapsed = start.elapsed().as_secs_f64();
    let frames = glove_frames(&get(port, "/snapshot")) - frames_before;
    // The other client kept getting updates, about five a second, and the rig kept its glove's 100 Hz.
    assert!((last - first) as f64 >= 2.0 * elapsed, "{first} -> {last} in {elapsed:.1} s");
    assert!(frames as f64 >= 60.0 * elapsed, "{frames} glove frames in {elapsed:.1} s");

    // The stalled client reads again: what its buffers held, then the newest snapshot, not every one between.
    let mut stalled = BufReader::new(stalled);
    let mut ids = Vec::new();
    let current = next_event_id(&mut reader);
    while ids.last().is_none_or(|&id| id < current) {
        ids.push(next_event_id(&mut stalled));
    }
    let skipped = ids.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
    println!(
        "stalled client read {} events after the stall, ids {:?} .. {:?}; largest jump {skipped}",
        ids.len(),
        ids.first(),
        ids.last()
    );
    assert!(skipped > 5, "the stalled client skipped the updates it could not take: {ids:?}");
    assert!((ids.len() as u64) < current - first, "and did not get every one: {} of {}", ids.len(), current - first);
    console.stop();
}

/// A connection to `port` whose receive buffer is as small as the kernel allows, so a client that does not read
/// stalls its server's writes quickly.
fn small_buffer_client(port: u16) -> TcpStream {
    use nix::sys::socket::{setsockopt, sockopt};
    let c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    setsockopt(&c, sockopt::RcvBuf, &2048).unwrap();
    c
}
