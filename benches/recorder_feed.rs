//! The recorder under a rig's full load: glove at 1 kHz, hand (16 joints) at 1 kHz, wrist pose at 200 Hz and two
//! 30 Hz cameras of 60 KB frames, fed over Zenoh (loopback) to `dexmouse record` as a separate process for 60 s
//! (`DEXMOUSE_BENCH_SECONDS` to change). Reports drops (published − recorded, queue drops, sequence gaps), the
//! recorder's CPU time per second of recording, bytes written, its resident memory over the run, and the CPU time
//! the Python `mcap` writer takes for the same messages, as a ratio.
//!
//! Run: `cargo bench --bench recorder_feed` (the Python writer comes from target/pyenv: `./scripts/test.sh`).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{Qos, RigKeys, TypedPublisher, ZenohArgs, subscribe, unix_now_ns};
use dexmouse_protocol::link::{EncoderStatus, FeedbackFlags, GloveState, LoopTiming};
use dexmouse_protocol::net::{CameraFrame, GloveSample, HandState, Health, WristPose};

fn free_port() -> u16 {
    dexmouse_net::session::free_local_port().expect("a free port")
}

/// The recorder's resident memory (MiB) and CPU time (s) from /proc.
fn proc_usage(pid: u32) -> (f64, f64) {
    let rss = std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        })
        .unwrap_or(0.0)
        / 1024.0;
    let cpu = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<&str> = rest.split_whitespace().collect();
            Some((f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?) / 100.0)
        })
        .unwrap_or(0.0);
    (rss, cpu)
}

fn glove(seq: u32) -> GloveState {
    GloveState {
        seq,
        glove_time_us: u64::from(seq) * 1000,
        position_ticks: [2048 + (seq % 100) as i32; 5],
        velocity_ticks_per_s: [12; 5],
        current_ma: [30; 5],
        goal_current_ma: [0; 5],
        penetration_ticks: [0; 5],
        thumb_abduction_raw_ticks: 123,
        thumb_abduction_ticks: 4100.5,
        feedback_seq: seq,
        feedback: FeedbackFlags::default(),
        encoder: EncoderStatus::default(),
        timing: LoopTiming::default(),
    }
}

fn main() {
    let seconds: u64 = std::env::var("DEXMOUSE_BENCH_SECONDS").ok().and_then(|s| s.parse().ok()).unwrap_or(60);
    let dir = std::env::temp_dir().join(format!("dexmouse-recbench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let stats_path = dir.join("recorder.json");
    std::fs::create_dir_all(&dir).expect("temp dir");
    let mut recorder = std::process::Command::new(env!("CARGO_BIN_EXE_dexmouse"))
        .args(["record", "--rig", "bench", "--task", "bench", "--out"])
        .arg(dir.join("data"))
        .args(["--listen", &endpoint, "--no-multicast-scouting", "--stats"])
        .arg(&stats_path)
        .env("RUST_LOG", "warn")
        .stdin(std::process::Stdio::null())
        .spawn()
        .expect("the dexmouse binary");
    let session = ZenohArgs { connect: vec![endpoint], no_multicast_scouting: true, ..Default::default() }
        .open()
        .expect("a session");
    let keys = RigKeys::new("bench").expect("rig");
    // Wait until the recorder is up (its health report reaches us).
    let (tx, rx) = std::sync::mpsc::channel();
    let _health = subscribe::<Health, _>(&session, &keys.health("recorder"), move |_| {
        let _ = tx.send(());
    })
    .expect("subscribe");
    rx.recv_timeout(Duration::from_secs(30)).expect("the recorder did not come up");
    std::thread::sleep(Duration::from_millis(500));

    let mut glove_pub =
        TypedPublisher::<GloveSample>::declare(&session, &keys.glove_state(), Qos::Control).expect("pub");
    let mut hand_pub = TypedPublisher::<HandState>::declare(&session, &keys.hand_state(), Qos::State).expect("pub");
    let mut wrist_pub = TypedPublisher::<WristPose>::declare(&session, &keys.wrist_pose(), Qos::State).expect("pub");
    let mut cams: Vec<TypedPublisher<CameraFrame>> = ["left", "right"]
        .iter()
        .map(|c| TypedPublisher::declare(&session, &keys.camera(c), Qos::Telemetry).expect("pub"))
        .collect();
    // JPEG data does not compress: random bytes stand in for it.
    let mut rng = fastrand::Rng::with_seed(0x9E37_79B9_7F4A_7C15);
    let jpeg: Vec<u8> = (0..60_000).map(|_| rng.u8(..)).collect();
    std::thread::sleep(Duration::from_millis(500));

    let start = Instant::now();
    let (rss0, cpu0) = proc_usage(recorder.id());
    let mut rss_series = Vec::new();
    let mut next_sample = start + Duration::from_secs(1);
    let mut tick: u64 = 0;
    let mut next_cam = start;
    let period = Duration::from_micros(1000);
    while start.elapsed() < Duration::from_secs(seconds) {
        let now_ns = unix_now_ns();
        let g = GloveSample { header: glove_pub.next_header(now_ns), device_id: 1, state: glove(tick as u32) };
        let _ = glove_pub.put(&g);
        let h = HandState {
            header: hand_pub.next_header(now_ns),
            positions_rad: vec![0.5; 16],
            currents_ma: vec![120.0; 16],
            forces_n: vec![],
            holding: false,
            faults: vec![],
        };
        let _ = hand_pub.put(&h);
        if tick.is_multiple_of(5) {
            let w = WristPose {
                header: wrist_pub.next_header(now_ns),
                frame_id: "vive_world".into(),
                source_id: "sim:bench".into(),
                position_m: [0.1, 0.2, 0.3],
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                tracked: true,
            };
            let _ = wrist_pub.put(&w);
        }
        if Instant::now() >= next_cam {
            next_cam += Duration::from_secs_f64(1.0 / 30.0);
            for (k, cam) in cams.iter_mut().enumerate() {
                let f = CameraFrame {
                    header: cam.next_header(now_ns),
                    camera: format!("cam{k}"),
                    format: "jpeg".into(),
                    width: 640,
                    height: 480,
                    received_ns: now_ns,
                    device_sequence: 0,
                    data: jpeg.clone(),
                };
                let _ = cam.put(&f);
            }
        }
        tick += 1;
        if Instant::now() >= next_sample {
            rss_series.push(proc_usage(recorder.id()).0);
            next_sample += Duration::from_secs(1);
        }
        let due = start + period * tick as u32;
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
    let elapsed = start.elapsed().as_secs_f64();
    let (_, cpu1) = proc_usage(recorder.id());
    std::thread::sleep(Duration::from_millis(500));
    let _ = nix::sys::signal::kill(nix::unistd::Pid::from_raw(recorder.id() as i32), nix::sys::signal::Signal::SIGINT);
    let _ = recorder.wait();

    let published: BTreeMap<String, u64> = [
        (glove_pub.key(), glove_pub.sequenced()),
        (hand_pub.key(), hand_pub.sequenced()),
        (wrist_pub.key(), wrist_pub.sequenced()),
        (cams[0].key(), cams[0].sequenced()),
        (cams[1].key(), cams[1].sequenced()),
    ]
    .into_iter()
    .collect();
    let stats = AgentStats::read(&stats_path).expect("the recorder's stats");
    let index = std::fs::read_to_string(dir.join("data/index.jsonl")).expect("the index");
    let entry: serde_json::Value = serde_json::from_str(index.lines().next().unwrap_or("{}")).expect("an index line");
    let file = dir.join("data").join(entry["file"].as_str().unwrap_or_default());
    let bytes = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
    println!("Recorder under load for {elapsed:.1} s (glove 1 kHz, hand 1 kHz, wrist 200 Hz, 2 × 30 Hz 60 KB frames)");
    println!("{:<36}{:>12}{:>12}{:>8}", "stream", "published", "recorded", "gaps");
    let mut lost = 0i64;
    for (key, n) in &published {
        let s = &entry["streams"][format!("/{key}")];
        let (count, gaps) = (s["count"].as_u64().unwrap_or(0), s["gaps"].as_u64().unwrap_or(0));
        lost += *n as i64 - count as i64;
        println!("{key:<36}{n:>12}{count:>12}{gaps:>8}");
    }
    let queue_drops = stats.counters.get("dropped").copied().unwrap_or(0);
    let cpu_per_s = (cpu1 - cpu0) / elapsed;
    println!("drops: {lost} lost, {queue_drops} dropped at the recorder's queue");
    println!("recorder CPU: {cpu_per_s:.3} s per s of recording ({:.1} % of one core)", cpu_per_s * 100.0);
    println!("bytes written: {:.1} MB ({:.2} MB/s)", bytes as f64 / 1e6, bytes as f64 / 1e6 / elapsed);
    let (first, last, max) = (
        rss_series.first().copied().unwrap_or(rss0),
        rss_series.last().copied().unwrap_or(rss0),
        rss_series.iter().copied().fold(0.0, f64::max),
    );
    println!("recorder RSS: {rss0:.1} MiB at start, {first:.1} after 1 s, {last:.1} at the end, {max:.1} peak");

    // The Python mcap writer, writing the same messages (same counts and sizes per stream) as fast as it can.
    let python = std::env::var("DEXMOUSE_PYTHON")
        .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/target/pyenv/bin/python").to_owned());
    let sizes = mcap_sizes(&file);
    let spec: Vec<serde_json::Value> = sizes
        .iter()
        .map(|(topic, (count, size))| serde_json::json!({ "topic": topic, "count": count, "size": size }))
        .collect();
    let out = std::process::Command::new(python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/benches/mcap_write.py"))
        .arg(serde_json::Value::Array(spec).to_string())
        .arg(dir.join("python.mcap"))
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_default();
            let py_cpu = v["cpu_s"].as_f64().unwrap_or(0.0);
            let ours = cpu1 - cpu0;
            println!(
                "Python mcap writer, same messages: {py_cpu:.2} s CPU vs the recorder's {ours:.2} s (receive, translate, write): ratio {:.2}",
                py_cpu / ours.max(1e-9)
            );
        }
        Ok(o) => println!("Python writer failed: {}", String::from_utf8_lossy(&o.stderr)),
        Err(e) => println!("Python writer not run: {e}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Messages and average payload size per topic of an MCAP file.
fn mcap_sizes(path: &std::path::Path) -> BTreeMap<String, (u64, u64)> {
    let bytes = std::fs::read(path).unwrap_or_default();
    let mut out: BTreeMap<String, (u64, u64)> = BTreeMap::new();
    if let Ok(stream) = mcap::MessageStream::new(&bytes) {
        for m in stream.flatten() {
            let e = out.entry(m.channel.topic.clone()).or_default();
            e.0 += 1;
            e.1 += m.data.len() as u64;
        }
    }
    out.into_iter().map(|(k, (n, total))| (k, (n, total / n.max(1)))).collect()
}
