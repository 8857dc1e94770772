use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};

use super::*;
use crate::ros2::CdrWriter;

const T0: u64 = 1_765_000_000_000_000_000;
const MS: u64 = 1_000_000;
const GLOVE: &str = "/dexmouse/lab1/glove/state";
const HAND: &str = "/dexmouse/lab1/hand/state";
const CLOCK: &str = "/dexmouse/lab1/recorder/clock";
const CAMERA: &str = "/dexmouse/lab1/camera";

/// A fresh, empty folder for one test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("dexmouse-inspect-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn clock_estimate(stamp_ns: u64, agent: &str, offset_ns: i64, rtt_ns: u64) -> Vec<u8> {
    let mut w = CdrWriter::new();
    let (sec, nanosec) = crate::ros2::ros_time(stamp_ns);
    w.i32(sec);
    w.u32(nanosec);
    w.string("recorder");
    w.string(agent);
    w.i64(offset_ns);
    w.u64(rtt_ns);
    w.finish()
}

/// Pseudo-random bytes, so that chunks do not compress to nothing.
fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut rng = fastrand::Rng::with_seed(seed);
    (0..n).map(|_| rng.u8(..)).collect()
}

/// The test recording: an episode metadata record; three clock estimates (edge twice, robot once); 100 glove
/// messages every 10 ms whose sequence skips 2 numbers halfway; 10 hand messages every 100 ms whose source
/// restarts once and later loses 1; a camera channel without messages. A chunk is closed every 100 ms.
fn write_recording(path: &Path) {
    let file = BufWriter::new(File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)).create(file).unwrap();
    let mut meta = BTreeMap::new();
    for (k, v) in [("task", "pick ball"), ("rig", "lab1"), ("mode", "teleop"), ("hand", "right")] {
        meta.insert(k.to_owned(), v.to_owned());
    }
    meta.insert("software_version".into(), "0.1.0".into());
    w.write_metadata(&Metadata { name: "episode".into(), metadata: meta }).unwrap();

    let none = BTreeMap::new();
    let schema = w
        .add_schema(CLOCK_SCHEMA, "ros2msg", b"std_msgs/Header header\nstring agent\nint64 offset_ns\nuint64 rtt_ns\n")
        .unwrap();
    let clock = w.add_channel(schema, CLOCK, "cdr", &none).unwrap();
    let glove = w.add_channel(0, GLOVE, "postcard", &none).unwrap();
    let hand = w.add_channel(0, HAND, "postcard", &none).unwrap();
    w.add_channel(0, CAMERA, "jpeg", &none).unwrap();
    let put = |w: &mut mcap::Writer<_>, channel_id, sequence, log_time, data: &[u8]| {
        let h = MessageHeader { channel_id, sequence, log_time, publish_time: log_time - MS };
        w.write_to_known_channel(&h, data).unwrap();
    };
    let estimates = [("edge", 1_500_000, 800_000), ("robot", 250_000, 1_000_000), ("edge", -500_000, 600_000)];
    for (i, (agent, offset, rtt)) in estimates.into_iter().enumerate() {
        let t = T0 + (i as u64 + 1) * MS;
        put(&mut w, clock, i as u32, t, &clock_estimate(t, agent, offset, rtt));
    }
    w.flush().unwrap();
    let hand_seq = [100, 101, 102, 103, 0, 1, 2, 4, 5, 6];
    for k in 0..100u64 {
        let seq = if k < 50 { k } else { k + 2 };
        put(&mut w, glove, seq as u32, T0 + k * 10 * MS, &noise(k, 200));
        if k % 10 == 0 {
            put(&mut w, hand, hand_seq[k as usize / 10], T0 + k * 10 * MS + 5 * MS, &noise(1000 + k, 300));
        }
        if k % 10 == 9 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
}

fn channel<'a>(r: &'a FileReport, topic: &str) -> &'a ChannelReport {
    r.channels.iter().find(|c| c.topic == topic).unwrap_or_else(|| panic!("no channel {topic}"))
}

fn file_report(path: &Path) -> FileReport {
    match inspect(path).unwrap() {
        Report::File(r) => r,
        Report::Dataset(d) => panic!("a file inspected as a dataset: {d:?}"),
    }
}

fn dataset_report(path: &Path) -> DatasetReport {
    match inspect(path).unwrap() {
        Report::Dataset(d) => d,
        Report::File(r) => panic!("a folder inspected as a file: {r:?}"),
    }
}

#[test]
fn a_complete_file_reports_counts_rates_gaps_clocks_and_metadata() {
    let dir = temp_dir("complete");
    let path = dir.join("episode-000001.mcap");
    write_recording(&path);
    let r = file_report(&path);

    assert!(r.complete);
    assert_eq!(r.path, path);
    assert_eq!(r.messages, 113);
    assert!((r.duration_s - 0.99).abs() < 1e-12, "{}", r.duration_s);
    let topics: Vec<&str> = r.channels.iter().map(|c| c.topic.as_str()).collect();
    assert_eq!(topics, [CAMERA, GLOVE, HAND, CLOCK]);

    let g = channel(&r, GLOVE);
    assert_eq!((g.count, g.first_ns, g.last_ns, g.gaps), (100, T0, T0 + 990 * MS, 2));
    assert_eq!((g.message_encoding.as_str(), g.schema.as_str()), ("postcard", ""));
    assert!((g.rate_hz - 100.0).abs() < 1e-9, "{}", g.rate_hz);
    let h = channel(&r, HAND);
    assert_eq!((h.count, h.first_ns, h.last_ns, h.gaps), (10, T0 + 5 * MS, T0 + 905 * MS, 1));
    assert!((h.rate_hz - 10.0).abs() < 1e-9, "{}", h.rate_hz);
    let c = channel(&r, CLOCK);
    assert_eq!((c.count, c.gaps, c.schema.as_str(), c.message_encoding.as_str()), (3, 0, CLOCK_SCHEMA, "cdr"));
    let cam = channel(&r, CAMERA);
    assert_eq!((cam.count, cam.rate_hz, cam.gaps, cam.message_encoding.as_str()), (0, 0.0, 0, "jpeg"));

    let edge = ClockReport {
        agent: "edge".into(),
        estimates: 2,
        last_offset_ns: -500_000,
        min_rtt_ns: 600_000,
        offset_spread_ns: 2_000_000,
    };
    let robot = ClockReport {
        agent: "robot".into(),
        estimates: 1,
        last_offset_ns: 250_000,
        min_rtt_ns: 1_000_000,
        offset_spread_ns: 0,
    };
    assert_eq!(r.clocks, [edge, robot]);
    let episode = &r.metadata["episode"];
    assert_eq!(episode.len(), 5);
    assert_eq!((episode["task"].as_str(), episode["rig"].as_str()), ("pick ball", "lab1"));
    assert_eq!(episode["software_version"], "0.1.0");

    let text = r.to_string();
    for needle in [
        "(complete)",
        "113 messages on 4 channels over 0.990 s",
        GLOVE,
        "100.0",
        "10.0",
        "0.990",
        "edge",
        "-0.500",
        "2.000",
        "0.600",
        "pick ball",
        "software_version",
        CLOCK_SCHEMA,
    ] {
        assert!(text.contains(needle), "{needle:?} missing from:\n{text}");
    }
    assert!(!text.contains("dexmouse recover"), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_cut_off_file_reports_every_complete_chunk() {
    let dir = temp_dir("cut");
    let full = dir.join("full.mcap");
    write_recording(&full);
    let bytes = std::fs::read(&full).unwrap();
    let cut_len = bytes.len() * 7 / 10;
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..cut_len]).unwrap();

    // Expected: the messages of the chunks wholly within the first 70 %.
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut expected: BTreeMap<String, u64> = BTreeMap::new();
    for index in &summary.chunk_indexes {
        if index.chunk_start_offset + index.chunk_length <= cut_len as u64 {
            for m in summary.stream_chunk(&bytes, index).unwrap() {
                *expected.entry(m.unwrap().channel.topic.clone()).or_insert(0) += 1;
            }
        }
    }
    let total: u64 = expected.values().sum();
    assert!(total > 3 && total < 113, "the cut should fall among the chunks: {expected:?}");

    let r = file_report(&cut);
    assert!(!r.complete);
    assert_eq!(r.messages, total);
    let counts: BTreeMap<String, u64> = r.channels.iter().map(|c| (c.topic.clone(), c.count)).collect();
    assert_eq!(counts, expected);
    let full_report = file_report(&full);
    assert_eq!(r.clocks, full_report.clocks);
    assert_eq!(r.metadata, full_report.metadata);
    let g = channel(&r, GLOVE);
    assert_eq!(g.first_ns, T0);
    assert_eq!(g.last_ns, T0 + (g.count - 1) * 10 * MS);
    assert_eq!(g.gaps, if g.count > 50 { 2 } else { 0 });

    let text = Report::File(r).to_string();
    assert!(text.contains("INCOMPLETE"), "{text}");
    assert!(text.contains(&format!("dexmouse recover {}", cut.display())), "{text}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_dataset_reports_episodes_tasks_outcomes_and_unindexed_files() {
    let dir = temp_dir("dataset");
    for n in 1..=3 {
        write_recording(&dir.join(format!("episode-00000{n}.mcap")));
    }
    std::fs::write(dir.join("notes.txt"), "not a recording").unwrap();
    let index = concat!(
        r#"{"id":1,"file":"episode-000001.mcap","task":"pick ball","outcome":"success","rig":"lab1","#,
        r#""start_ns":1765000000000000000,"end_ns":1765000012500000000,"duration_s":12.5,"#,
        r#""streams":{"/dexmouse/lab1/glove/state":{"count":1250,"gaps":0},"/dexmouse/lab1/hand/state":{"count":125,"gaps":3}}}"#,
        "\n\n",
        r#"{"id":2,"file":"episode-000002.mcap","task":"pick ball","outcome":null,"start_ns":1765000020000000000,"#,
        r#""end_ns":1765000027000000000,"duration_s":7.0,"streams":{"/dexmouse/lab1/glove/state":{"count":700,"gaps":4}},"#,
        r#""operator":{"name":"ada"}}"#,
        "\n",
    );
    std::fs::write(dir.join(INDEX_FILE), index).unwrap();

    let d = dataset_report(&dir);
    assert_eq!(d.path, dir);
    assert_eq!(d.episodes.len(), 2);
    let (e1, e2) = (&d.episodes[0], &d.episodes[1]);
    assert_eq!((e1.id, e1.file.as_str(), e1.task.as_deref()), (1, "episode-000001.mcap", Some("pick ball")));
    assert_eq!((e1.outcome.as_deref(), e1.duration_s, e1.messages(), e1.gaps()), (Some("success"), 12.5, 1375, 3));
    assert_eq!((e1.start_ns, e1.end_ns), (1_765_000_000_000_000_000, 1_765_000_012_500_000_000));
    assert_eq!(e1.streams[HAND], StreamCount { count: 125, gaps: 3, ..Default::default() });
    assert_eq!((e2.id, e2.outcome.as_deref(), e2.duration_s, e2.messages(), e2.gaps()), (2, None, 7.0, 700, 4));
    assert_eq!(d.total_duration_s, 19.5);
    assert_eq!(d.tasks, BTreeMap::from([("pick ball".to_owned(), 2)]));
    assert_eq!(d.outcomes, BTreeMap::from([("success".to_owned(), 1), ("unmarked".to_owned(), 1)]));
    assert_eq!(d.unindexed_files, ["episode-000003.mcap"]);

    let text = d.to_string();
    for needle in ["2 episodes", "19.5", "pick ball", "success", "unmarked", "12.5", "1375", "episode-000003.mcap"] {
        assert!(text.contains(needle), "{needle:?} missing from:\n{text}");
    }
    assert!(text.contains("dexmouse recover"), "{text}");

    // The index itself names the dataset too.
    assert_eq!(dataset_report(&dir.join(INDEX_FILE)), d);
    // Without an index every recording is unindexed.
    std::fs::remove_file(dir.join(INDEX_FILE)).unwrap();
    let d = dataset_report(&dir);
    assert!(d.episodes.is_empty() && d.tasks.is_empty() && d.total_duration_s == 0.0);
    assert_eq!(d.unindexed_files, ["episode-000001.mcap", "episode-000002.mcap", "episode-000003.mcap"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn io_reason(result: Result<Report, RecorderError>) -> (String, String) {
    match result {
        Err(RecorderError::Io { path, reason }) => (path, reason),
        other => panic!("expected an Io error, got {other:?}"),
    }
}

#[test]
fn bad_inputs_are_errors_that_say_what_is_wrong() {
    let dir = temp_dir("bad");
    let (path, reason) = io_reason(inspect(&dir.join("missing")));
    assert!(path.ends_with("missing") && reason.contains("cannot open"), "{reason}");
    let (_, reason) = io_reason(inspect(&dir));
    assert!(reason.contains("not a dataset"), "{reason}");

    let random = dir.join("random.mcap");
    std::fs::write(&random, noise(7, 4096)).unwrap();
    assert!(io_reason(inspect(&random)).1.contains("not an MCAP file"));
    std::fs::write(&random, b"").unwrap();
    assert!(io_reason(inspect(&random)).1.contains("not an MCAP file"));
    let mut magic_then_noise = mcap::MAGIC.to_vec();
    magic_then_noise.extend(noise(8, 4096));
    std::fs::write(&random, &magic_then_noise).unwrap();
    assert!(io_reason(inspect(&random)).1.contains("not an MCAP file"));

    let good = r#"{"id":1,"file":"episode-000001.mcap","task":null,"outcome":null,"duration_s":1.0,"streams":{}}"#;
    std::fs::write(dir.join(INDEX_FILE), format!("{good}\n{{\"id\":2,\"file\":\n")).unwrap();
    let (path, reason) = io_reason(inspect(&dir));
    assert!(path.ends_with(INDEX_FILE) && reason.starts_with("line 2: "), "{path}: {reason}");
    std::fs::write(dir.join(INDEX_FILE), format!("{good}\n\n{{\"file\":\"x.mcap\"}}\n")).unwrap();
    assert!(io_reason(inspect(&dir)).1.starts_with("line 3: "));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn no_input_makes_it_panic() {
    let dir = temp_dir("fuzz");
    let good = dir.join("good.mcap");
    write_recording(&good);
    let bytes = std::fs::read(&good).unwrap();
    let probe = dir.join("probe.mcap");
    let try_bytes = |b: &[u8]| {
        std::fs::write(&probe, b).unwrap();
        let _ = inspect(&probe).map(|r| r.to_string());
    };
    for len in (0..bytes.len()).step_by(97) {
        try_bytes(&bytes[..len]);
    }
    for i in 0..1000u64 {
        let mut b = bytes.clone();
        let flips = noise(i, 8);
        for pair in flips.chunks(2) {
            let at = (usize::from(pair[0]) * 257 + i as usize * 131) % b.len();
            b[at] ^= pair[1] | 1;
        }
        try_bytes(&b);
    }
    for seed in 0..50 {
        let mut b = mcap::MAGIC.to_vec();
        b.extend(noise(seed, 64 + seed as usize * 13));
        try_bytes(&b);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn clock_estimates_decode_and_anything_short_of_one_does_not() {
    let msg = clock_estimate(T0, "robot", -42, 7);
    let want = ClockEstimate { agent: "robot".into(), offset_ns: -42, rtt_ns: 7 };
    assert_eq!(decode_clock_estimate(&msg), Some(want));
    for len in 0..msg.len() {
        assert_eq!(decode_clock_estimate(&msg[..len]), None, "{len} bytes");
    }
    let mut big_endian = msg.clone();
    big_endian[1] = 0x00;
    assert_eq!(decode_clock_estimate(&big_endian), None);
}

#[test]
fn a_file_reports_the_silences_its_log_times_show() {
    let dir = temp_dir("silences");
    let path = dir.join("e.mcap");
    let mut w = mcap::WriteOptions::new().create(BufWriter::new(File::create(&path).unwrap())).unwrap();
    let none = BTreeMap::new();
    let (glove, hand) =
        (w.add_channel(0, GLOVE, "postcard", &none).unwrap(), w.add_channel(0, HAND, "postcard", &none).unwrap());
    // The hand at 100 Hz for 6 s; the glove at 100 Hz but for 2.5 s from 1 s on, and not after 4.5 s.
    for k in 0..600u64 {
        let t = T0 + k * 10 * MS;
        let h = MessageHeader { channel_id: hand, sequence: k as u32, log_time: t, publish_time: t };
        w.write_to_known_channel(&h, b"h").unwrap();
        if k < 100 || (350..450).contains(&k) {
            let g = MessageHeader { channel_id: glove, sequence: k as u32, log_time: t + MS, publish_time: t };
            w.write_to_known_channel(&g, b"g").unwrap();
        }
    }
    w.finish().unwrap();
    let r = file_report(&path);
    let g = channel(&r, GLOVE);
    assert_eq!(g.silences, 1, "{g:?}");
    assert!((g.silent_s - 2.51).abs() < 1e-9, "from 0.99 s to 3.5 s: {g:?}");
    assert!((g.ended_early_s - 1.499).abs() < 1e-9, "its last at 4.491 s, the file's at 5.99 s: {g:?}");
    let h = channel(&r, HAND);
    assert_eq!((h.silences, h.silent_s, h.ended_early_s), (0, 0.0, 0.0));
    let text = r.to_string();
    assert!(text.contains("1 (2.5 s); 1 ended 1.5 s early"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}
