//! `dexmouse console --foxglove` against a rig of real agents (the simulated glove on a pseudo-terminal, the edge,
//! the robot with its simulated hand, the recorder), each its own process, and an independent client: Foxglove's
//! own `@foxglove/ws-protocol` in Node.js, decoding with `@foxglove/rosmsg2-serialization`
//! (`tests/foxglove_client.cjs`; `scripts/test.sh` installs them). The recording it is compared with is read by the
//! PyPI `mcap` reader (`tests/mcap_channels.py`).
//!
//! The client's channels are the recorded file's (topic, message encoding, schema name, encoding and text), its
//! messages decode, and they carry the file's bytes; a service call starts, marks and stops an episode and
//! switches the robot's mode; the shipped layout names only topics and services that exist.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::time::{Duration, Instant};

use common::{Proc, TempDir, console_rig, console_rig_edge, dataset_index, free_port, python_json, s, wait_for};
use serde_json::{Value, json};

const WAIT: Duration = Duration::from_secs(120);
const RIG: &str = "fox";

/// The Node.js client, with its stdout read line by line on a thread of its own.
struct Client {
    rig: &'static str,
    child: Child,
    stdin: ChildStdin,
    lines: Receiver<Value>,
}

impl Client {
    fn start(rig: &'static str, port: u16) -> Self {
        let node_path = std::env::var("DEXMOUSE_NODE_PATH")
            .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/target/node/node_modules").to_owned());
        let mut child = Command::new("node")
            .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/foxglove_client.cjs"))
            .arg(format!("ws://127.0.0.1:{port}"))
            .env("NODE_PATH", node_path)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .expect("node runs (scripts/test.sh installs the client's packages: scripts/node-tools.sh)");
        let (stdin, stdout) = (child.stdin.take().unwrap(), child.stdout.take().unwrap());
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                let v: Value =
                    serde_json::from_str(&line).unwrap_or_else(|e| json!({"event": "garbled", "why": e.to_string()}));
                if tx.send(v).is_err() {
                    break;
                }
            }
        });
        Self { rig, child, stdin, lines }
    }

    fn send(&mut self, v: Value) {
        writeln!(self.stdin, "{v}").unwrap();
        self.stdin.flush().unwrap();
    }

    /// The next line with `"event": event` (others are printed and skipped).
    fn next(&mut self, event: &str) -> Value {
        let deadline = Instant::now() + WAIT;
        loop {
            match self.lines.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(v) if v["event"] == event => return v,
                Ok(v) if v["event"] == "error" || v["event"] == "close" => panic!("the Foxglove client: {v}"),
                Ok(v) => println!("client: {v}"),
                Err(RecvTimeoutError::Timeout) => panic!("no {event} from the Foxglove client in {WAIT:?}"),
                Err(RecvTimeoutError::Disconnected) => panic!("the Foxglove client exited waiting for {event}"),
            }
        }
    }

    fn report(&mut self) -> Value {
        self.send(json!({"report": true}));
        self.next("report")
    }

    /// A report with the fingerprints of the messages received.
    fn report_with_payloads(&mut self) -> Value {
        self.send(json!({"report": true, "payloads": true}));
        self.next("report")
    }

    /// Asks for reports until `ok` holds for one; returns it.
    fn wait_report(&mut self, what: &str, mut ok: impl FnMut(&Value) -> bool) -> Value {
        let start = Instant::now();
        loop {
            let r = self.report();
            // A subscription the server refused ("Unknown channel ID") would never deliver: said at once.
            let errors: Vec<&Value> =
                r["statuses"].as_array().into_iter().flatten().filter(|s| s["level"].as_u64() >= Some(2)).collect();
            assert!(errors.is_empty(), "{what}: the server reported errors to the client: {errors:?}");
            if ok(&r) {
                return r;
            }
            assert!(
                start.elapsed() < WAIT,
                "{what}: not in {WAIT:?}; decoded: {}; not decoded: {}; channels advertised: {:?}; last: {}",
                r["decoded"],
                r["failed"],
                r["channels"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|c| format!("{} ({})", c["topic"], c["encoding"]))
                    .collect::<Vec<_>>(),
                r["last"].to_string().chars().take(2000).collect::<String>()
            );
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    /// Calls `service` with `request`; returns (succeeded, the response's text).
    fn call(&mut self, service: &str, request: Value) -> (bool, String) {
        self.send(json!({"call": format!("/dexmouse/{}/{service}", self.rig), "request": request}));
        let r = self.next("reply");
        (r["ok"].as_bool().unwrap(), r["response"].as_str().unwrap().to_owned())
    }
}

impl Drop for Client {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "{}", json!({"quit": true}));
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn topics(report: &Value) -> Vec<String> {
    report["channels"].as_array().unwrap().iter().map(|c| c["topic"].as_str().unwrap().to_owned()).collect()
}

/// Messages of `stream` the client decoded (of the rig it names in its channels' topics).
fn decoded(report: &Value, stream: &str) -> u64 {
    let decoded = report["decoded"].as_object().unwrap();
    decoded.iter().find(|(t, _)| t.ends_with(&format!("/{stream}"))).and_then(|(_, n)| n.as_u64()).unwrap_or(0)
}

/// Channels as (topic → encoding, schema name, schema encoding, schema text).
fn channel_set(v: &Value) -> BTreeMap<String, (String, String, String, String)> {
    v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| {
            let f = |k: &str| c[k].as_str().unwrap_or_default().to_owned();
            (f("topic"), (f("encoding"), f("schemaName"), f("schemaEncoding"), f("schema")))
        })
        .collect()
}

/// The reply to a WebSocket handshake asking for `subprotocol`: its status line.
fn handshake(port: u16, subprotocol: &str) -> String {
    let mut c = TcpStream::connect(("127.0.0.1", port)).unwrap();
    write!(
        c,
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: {subprotocol}\r\n\r\n"
    )
    .unwrap();
    let mut reply = [0u8; 256];
    let n = c.read(&mut reply).unwrap();
    String::from_utf8_lossy(&reply[..n]).lines().next().unwrap_or_default().to_owned()
}

#[test]
fn a_foxglove_client_gets_the_recordings_channels_and_bytes_and_its_service_calls_run_the_rig() {
    let dir = TempDir::new("foxglove");
    // The glove and the edge first; the robot and the recorder once the client is connected (below).
    let mut rig = console_rig_edge(dir.path(), RIG);
    let port = free_port();
    let stats = dir.path().join("console-stats.json");
    let args = [
        s(&["console", "--rig", RIG, "--no-terminal", "--foxglove", &format!("127.0.0.1:{port}")]),
        s(&["--stats", stats.to_str().unwrap()]),
        rig.net.clone(),
    ];
    let mut console = Proc::spawn("console", dir.path(), &args.concat());
    wait_for(WAIT, "the Foxglove server", || TcpStream::connect(("127.0.0.1", port)).ok());

    // The SDK's subprotocol only: Foxglove Studio 1.x's older one is refused.
    assert!(handshake(port, "foxglove.sdk.v1").contains(" 101 "), "the current subprotocol is accepted");
    let old = handshake(port, "foxglove.websocket.v1");
    assert!(old.contains(" 400 "), "the old subprotocol is refused: {old}");

    let mut client = Client::start(RIG, port);
    client.next("open");
    let info = client.next("serverInfo");
    assert_eq!(info["metadata"]["rig"], RIG, "{info}");
    assert!(info["capabilities"].as_array().unwrap().contains(&json!("services")), "{info}");
    // The robot's and the recorder's channels are made while the client is connected: each is advertised to it
    // and subscribed by it at once (the SDK's advertisement race, third_party/foxglove/README.md).
    rig.start_robot_and_recorder(dir.path(), RIG);
    // ... and the hand's joints named as the robot names them (its `hand/info`), here and in the files (the
    // recorder's status says when it has the names: on a busy machine it may get them after the console does).
    let live = client.wait_report("the glove, the hand (its joints named) and every agent's health, decoded", |r| {
        let first_joint = r["last"][format!("/dexmouse/{RIG}/hand/command")]["name"][0].as_str().unwrap_or("joint_0");
        decoded(r, "glove/joints") > 50
            && decoded(r, "hand/state") > 10
            && first_joint != "joint_0"
            && r["last"][format!("/dexmouse/{RIG}/recorder/status")]["hand"].is_string()
            && ["edge", "robot", "recorder"].iter().all(|a| decoded(r, &format!("health/{a}")) > 0)
    });
    let services: BTreeSet<&str> = live["services"].as_array().unwrap().iter().filter_map(Value::as_str).collect();
    for name in ["recorder/episode", "robot/set-mode", "robot/stop"] {
        assert!(services.contains(format!("/dexmouse/{RIG}/{name}").as_str()), "{name} in {services:?}");
    }
    // A decoded JointState of the glove: its six joints (five actuators and the thumb's abduction), named.
    let joints = &live["samples"][format!("/dexmouse/{RIG}/glove/joints")];
    assert_eq!(joints["position"].as_array().map(Vec::len), Some(6), "{joints}");
    assert_eq!(joints["name"][5], "thumb_abduction", "{joints}");

    // An episode through the recorder's service: started, marked, then stopped after a few seconds of the rig.
    let (ok, started) = client.call("recorder/episode", json!({"action": "start", "task": "pour"}));
    assert!(ok && started.contains("\"task\":\"pour\""), "{started}");
    let before = client.report();
    client.wait_report("three health reports of each agent in the episode", |r| {
        ["edge", "robot", "recorder"].iter().all(|a| {
            let stream = format!("health/{a}");
            decoded(r, &stream) >= decoded(&before, &stream) + 3
        }) && decoded(r, "recorder/clock") > decoded(&before, "recorder/clock")
    });
    let (ok, marked) = client.call("recorder/episode", json!({"action": "mark", "outcome": "success"}));
    assert!(ok && marked.contains("success"), "{marked}");
    let (ok, stopped) = client.call("recorder/episode", json!({"action": "stop"}));
    assert!(ok && stopped.contains("\"episode\":1"), "{stopped}");
    let entries = dataset_index(&rig.data);
    assert_eq!(entries.len(), 1, "{entries:?}");
    assert_eq!((entries[0]["task"].as_str(), entries[0]["outcome"].as_str()), (Some("pour"), Some("success")));

    // A request that is not one is refused with the reason; the mode service holds and attaches the robot.
    let (ok, why) = client.call("recorder/episode", json!({"action": "jump"}));
    assert!(!ok && why.contains("not an episode command"), "{why}");
    let (ok, held) = client.call("robot/set-mode", json!({"to": "hold"}));
    assert!(ok && held.contains("\"mode\":\"hold\""), "{held}");
    let (ok, attached) = client.call("robot/set-mode", json!({"to": "attached"}));
    assert!(ok && attached.contains("\"mode\":\"attached\""), "{attached}");
    // The emergency stop holds the robot until a mode is set again.
    let (ok, stopped) = client.call("robot/stop", json!({}));
    assert!(ok && stopped.contains("\"mode\":\"hold\"") && stopped.contains("\"previous\":\"attached\""), "{stopped}");
    let (ok, attached) = client.call("robot/set-mode", json!({"to": "attached"}));
    assert!(ok && attached.contains("\"mode\":\"attached\""), "{attached}");

    // The recording, read by the mcap reader.
    let file = rig.data.join(entries[0]["file"].as_str().unwrap());
    let recorded = python_json("mcap_channels.py", [&file]);
    let recorded_channels = channel_set(&recorded);
    assert!(recorded_channels.len() >= 11, "{:?}", recorded_channels.keys());

    // The live channels are the file's: the same topics, message encodings and schemas.
    client.wait_report("the live channels equal the recording's", |r| channel_set(r) == recorded_channels);
    println!("{} channels, live and recorded: {:?}", recorded_channels.len(), recorded_channels.keys());

    // Every live message decoded, and each stream's messages carry the file's bytes (but the clock estimates,
    // which the console makes itself where the recorder made its own): most of them, byte for byte (a stall of a
    // busy machine may drop a few on the way to either).
    let live = client.report_with_payloads();
    assert_eq!(live["failed"], json!({}), "messages that did not decode");
    for topic in recorded_channels.keys() {
        let got = live["decoded"][topic].as_u64().unwrap_or(0);
        assert!(got > 0, "no message decoded on {topic}");
        if topic.ends_with("/recorder/clock") {
            continue;
        }
        let fingerprints = |v: &Value| -> BTreeSet<String> {
            v["payloads"][topic].as_array().unwrap().iter().map(|p| p.as_str().unwrap().to_owned()).collect()
        };
        let (live_bytes, file_bytes) = (fingerprints(&live), fingerprints(&recorded));
        let shared = live_bytes.intersection(&file_bytes).count();
        assert!(2 * shared >= file_bytes.len(), "{topic}: {shared} of {} recorded messages live", file_bytes.len());
        println!("{topic}: {shared} of {} recorded messages byte for byte live", file_bytes.len());
    }

    // The layout for a DEX-Mouse rig names only topics and services that exist (its rig is `demo`).
    let layout: Value =
        serde_json::from_str(include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/deploy/foxglove/dexmouse.json")))
            .unwrap();
    let mut named = Vec::new();
    collect_strings(&layout, &mut named);
    let (live_topics, mut checked) = (topics(&live), 0);
    for name in named.iter().filter(|n| n.starts_with("/dexmouse/demo/")) {
        let name = name.replacen("/dexmouse/demo/", &format!("/dexmouse/{RIG}/"), 1);
        // A message path: the topic, then `.field`, `[index]` or `{filter}`.
        let topic = name.split(['.', '[', '{']).next().unwrap();
        assert!(
            live_topics.iter().any(|t| t == topic) || services.contains(topic),
            "the layout names {name}, which is neither a channel nor a service"
        );
        checked += 1;
    }
    assert!(checked >= 8, "the layout names {checked} topics");

    drop(client);
    console.stop();
    let stats: Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
    println!("console: {}", stats["counters"]);
    assert!(stats["counters"]["foxglove_forwarded"].as_u64().unwrap() > 500, "{stats}");
}

fn collect_strings(v: &Value, out: &mut Vec<String>) {
    match v {
        Value::String(s) => out.push(s.clone()),
        Value::Array(a) => a.iter().for_each(|v| collect_strings(v, out)),
        Value::Object(o) => o.values().for_each(|v| collect_strings(v, out)),
        _ => {}
    }
}

/// The stalled client's TCP window: what the server may have sent it beyond what it read.
const STALLED_WINDOW: u32 = 4096;

/// Bounds the TCP window `stream` advertises to `bytes` (`TCP_WINDOW_CLAMP`; raised again, the window opens at
/// once). A small receive buffer (`SO_RCVBUF`) would bound it too, but for good: with a window that small, the
/// peer's send buffer (up to 4 MB) drains at the pace of delayed acknowledgements, over a minute.
#[allow(unsafe_code)] // one setsockopt that nix does not name
fn window_clamp(stream: &TcpStream, bytes: u32) {
    use std::os::fd::AsRawFd;
    let value = libc::c_int::try_from(bytes).unwrap();
    // SAFETY: a valid socket, and a pointer to a c_int of the size given.
    let rc = unsafe {
        libc::setsockopt(
            stream.as_raw_fd(),
            libc::IPPROTO_TCP,
            libc::TCP_WINDOW_CLAMP,
            (&raw const value).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    assert_eq!(rc, 0, "TCP_WINDOW_CLAMP: {}", std::io::Error::last_os_error());
}

/// A WebSocket client of our own, as small as the protocol allows, so it can stall: a TCP window of
/// [`STALLED_WINDOW`] while it stalls, and it reads only when told.
struct RawClient {
    stream: TcpStream,
}

impl RawClient {
    fn connect(port: u16) -> Self {
        let mut stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
        // A server that stops sending fails the test with a reason instead of hanging it.
        stream.set_read_timeout(Some(WAIT)).unwrap();
        window_clamp(&stream, STALLED_WINDOW);
        write!(
            stream,
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        )
        .unwrap();
        let mut head = Vec::new();
        let mut byte = [0u8; 1];
        while !head.ends_with(b"\r\n\r\n") {
            stream.read_exact(&mut byte).unwrap();
            head.push(byte[0]);
        }
        assert!(String::from_utf8_lossy(&head).contains(" 101 "), "{}", String::from_utf8_lossy(&head));
        Self { stream }
    }

    /// Lets the socket's window open again (to 4 MB).
    fn unstall(&mut self) {
        window_clamp(&self.stream, 4 << 20);
    }

    /// The next frame: (opcode, payload). The server's frames are unmasked and unfragmented.
    fn frame(&mut self) -> (u8, Vec<u8>) {
        let mut h = [0u8; 2];
        self.stream.read_exact(&mut h).unwrap();
        let len = match h[1] & 0x7f {
            126 => {
                let mut l = [0u8; 2];
                self.stream.read_exact(&mut l).unwrap();
                u64::from(u16::from_be_bytes(l))
            }
            127 => {
                let mut l = [0u8; 8];
                self.stream.read_exact(&mut l).unwrap();
                u64::from_be_bytes(l)
            }
            n => u64::from(n),
        };
        let mut payload = vec![0u8; usize::try_from(len).unwrap()];
        self.stream.read_exact(&mut payload).unwrap();
        (h[0] & 0x0f, payload)
    }

    /// Sends a text frame (masked, as a client must; with a zero key the bytes are unchanged).
    fn text(&mut self, text: &str) {
        let mut f = vec![0x81u8];
        match text.len() {
            n if n < 126 => f.push(0x80 | n as u8),
            n => {
                f.push(0x80 | 126);
                f.extend_from_slice(&u16::try_from(n).unwrap().to_be_bytes());
            }
        }
        f.extend_from_slice(&[0, 0, 0, 0]);
        f.extend_from_slice(text.as_bytes());
        self.stream.write_all(&f).unwrap();
    }
}

#[test]
fn a_stalled_foxglove_client_loses_its_oldest_messages_and_slows_nothing() {
    let dir = TempDir::new("foxglove-stall");
    let rig = console_rig(dir.path(), "fox-stall");
    // A camera: its frames (tens of KB each) fill a stalled client's buffers within seconds.
    let camera = s(&["sim-camera", "--rig", "fox-stall", "--name", "wrist", "--size", "640x480", "--quality", "95"]);
    let camera = [camera, rig.net.clone()];
    let _camera = Proc::spawn("camera", dir.path(), &camera.concat());
    let port = free_port();
    let foxglove = format!("127.0.0.1:{port}");
    // A small backlog: a second of the camera's frames.
    let args = [
        s(&["console", "--rig", "fox-stall", "--no-terminal", "--foxglove", &foxglove, "--foxglove-backlog", "30"]),
        rig.net.clone(),
    ];
    let mut console = Proc::spawn("console", dir.path(), &args.concat());
    wait_for(WAIT, "the Foxglove server", || TcpStream::connect(("127.0.0.1", port)).ok());

    // The client that reads.
    let mut reader = Client::start("fox-stall", port);
    reader.next("open");
    reader.wait_report("glove and camera frames at the reading client", |r| {
        decoded(r, "glove/joints") > 50 && decoded(r, "camera/wrist") > 10
    });

    // The client that stalls, beside it: subscribes to the camera, then reads nothing.
    let mut stalled = RawClient::connect(port);
    let camera_id = loop {
        let (op, payload) = stalled.frame();
        if op != 1 {
            continue;
        }
        let v: Value = serde_json::from_slice(&payload).unwrap();
        let found = v["channels"].as_array().and_then(|channels| {
            channels.iter().find(|c| c["topic"] == "/dexmouse/fox-stall/camera/wrist").map(|c| c["id"].clone())
        });
        if let (true, Some(id)) = (v["op"] == "advertise", found) {
            break id;
        }
    };
    stalled.text(&json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": camera_id}]}).to_string());

    // The stalled client reads nothing while the reader gets 600 camera frames (20 s at 30 Hz; longer when a busy
    // machine slows the camera), far more than a client's buffers and backlog hold.
    let (before, start) = (reader.report(), Instant::now());
    let after = reader.wait_report("600 camera frames at the reading client", |r| {
        decoded(r, "camera/wrist") >= decoded(&before, "camera/wrist") + 600
    });
    let elapsed = start.elapsed().as_secs_f64();
    let sent = decoded(&after, "camera/wrist") - decoded(&before, "camera/wrist");
    let glove_hz = (decoded(&after, "glove/joints") - decoded(&before, "glove/joints")) as f64 / elapsed;
    // The reading client (and so the console and the rig) kept the glove's rate, or most of it on a busy machine.
    assert!(glove_hz > 60.0, "the reading client got the glove at {glove_hz:.0} Hz beside a stalled client");

    // The stalled client reads again, its window open: what its buffers held, then the newest, not everything in
    // between.
    stalled.unstall();
    let resume_ns = common::now_ns();
    let (mut got, mut last_ns, mut largest_gap_ns) = (0u64, 0u64, 0u64);
    while last_ns < resume_ns {
        let (op, payload) = stalled.frame();
        if op != 2 || payload.first() != Some(&1) {
            continue;
        }
        let log_ns = u64::from_le_bytes(payload[5..13].try_into().unwrap());
        if last_ns > 0 {
            largest_gap_ns = largest_gap_ns.max(log_ns.saturating_sub(last_ns));
        }
        (got, last_ns) = (got + 1, log_ns);
    }
    println!(
        "stalled client: {got} camera frames after its {elapsed:.1} s stall, largest gap {:.1} s; the reader got {sent}",
        largest_gap_ns as f64 / 1e9
    );
    assert!(got * 4 < sent * 3, "the stalled client lost what it could not take: it got {got} of {sent}");
    assert!(largest_gap_ns > 2_000_000_000, "and skipped from its oldest to the newest");
    drop(reader);
    console.stop();
}
