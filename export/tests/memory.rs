//! An export's memory is bounded by a chunk, not by the episode or the dataset: the camera frames stream from the
//! episode's file. This binary counts every allocation (its own global allocator) and exports an episode whose
//! frames come to many times that bound, to both formats.

// A global allocator is an unsafe trait; this one only forwards to the system's and counts.
#![expect(unsafe_code, reason = "the counting global allocator")]

use std::alloc::{GlobalAlloc, Layout, System};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};

use dexmouse_export::{ExportConfig, Format, OutcomeFilter, export};
use dexmouse_protocol::net::Header;
use dexmouse_recorder::episode::{Dataset, EpisodeEntry};
use dexmouse_recorder::ros2::{self, COMPRESSED_IMAGE, JOINT_STATE, Ros2Schema};
use dexmouse_recorder::translate::{Record, SchemaRef};
use dexmouse_recorder::writer::McapSink;

/// The system allocator, counting the bytes allocated now and at most.
struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = NOW.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        NOW.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Runs `f` and returns what it returned with the most bytes allocated during it beyond those allocated before.
fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = NOW.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed) - before)
}

/// A 320x240 JPEG of noise (large, as a busy scene's frame is), seeded by `seed`.
fn noise_jpeg(seed: u64) -> Vec<u8> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let rgb: Vec<u8> = (0..320 * 240 * 3).map(|_| rng.u8(..)).collect();
    let mut jpeg = Vec::new();
    jpeg_encoder::Encoder::new(&mut jpeg, 90).encode(&rgb, 320, 240, jpeg_encoder::ColorType::Rgb).unwrap();
    jpeg
}

fn record(topic: &str, schema: Ros2Schema, data: Vec<u8>) -> Record {
    Record {
        topic: topic.to_owned(),
        schema: Some(SchemaRef { name: schema.name, encoding: ros2::SCHEMA_ENCODING, text: schema.text }),
        message_encoding: ros2::MESSAGE_ENCODING.to_owned(),
        data,
        seq: None,
        stamp_ns: None,
        source: None,
    }
}

/// Records a `seconds` s episode of rig `r`: the hand's state and command at 100 Hz, a camera at 30 Hz. Returns the
/// bytes of its camera frames.
fn record_episode(dataset: &Path, seconds: u64) -> usize {
    let mut d = Dataset::open(dataset).unwrap();
    let (id, path) = d.next_episode();
    let mut sink = McapSink::create(&path).unwrap();
    let frames: Vec<Vec<u8>> = (0..4).map(noise_jpeg).collect();
    let start_ns = 1_700_000_000_000_000_000u64;
    let names = ["a", "b", "c", "d", "e"];
    let mut image_bytes = 0;
    let mut k = 0u64;
    for ms in (0..seconds * 1000).step_by(10) {
        let t = start_ns + ms * 1_000_000;
        let header = Header { seq: ms / 10, stamp_ns: t };
        let q = [ms as f64 * 1e-4; 5];
        for topic in ["/dexmouse/r/hand/state", "/dexmouse/r/hand/command"] {
            let data = ros2::joint_state(&header, "hand", &names, &q, &[], &[]);
            sink.write(&record(topic, JOINT_STATE, data), t, t).unwrap();
        }
        // A frame every 1/30 s.
        while k * 1_000_000_000 / 30 <= ms * 1_000_000 {
            let jpeg = &frames[k as usize % frames.len()];
            let ft = start_ns + k * 1_000_000_000 / 30;
            let header = Header { seq: k, stamp_ns: ft };
            let data = ros2::compressed_image(&header, "wrist", "jpeg", jpeg);
            sink.write(&record("/dexmouse/r/camera/wrist", COMPRESSED_IMAGE, data), ft, ft).unwrap();
            image_bytes += jpeg.len();
            k += 1;
        }
    }
    let summary = sink.finish().unwrap();
    d.add(EpisodeEntry {
        id,
        file: path.file_name().unwrap().to_string_lossy().into_owned(),
        task: "memory".into(),
        outcome: None,
        rig: "r".into(),
        start_ns,
        end_ns: start_ns + seconds * 1_000_000_000,
        duration_s: seconds as f64,
        streams: summary.streams,
    })
    .unwrap();
    image_bytes
}

fn config(format: Format, dataset: &Path, out: &Path) -> ExportConfig {
    ExportConfig {
        format,
        dataset: dataset.to_owned(),
        out: out.to_owned(),
        fps: 30.0,
        episodes: None,
        outcome: OutcomeFilter::NotFailed,
        max_gap_ns: None,
        video_gop: 2,
        video_qp: 23,
        file_sizes: Default::default(),
    }
}

#[test]
fn an_export_holds_a_chunk_of_the_episode_not_its_frames() {
    let dir = std::env::temp_dir().join(format!("dexmouse-export-memory-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let dataset = dir.join("data");
    let image_bytes = record_episode(&dataset, 12);
    let file_bytes = std::fs::metadata(dataset.join("episode-000001.mcap")).unwrap().len() as usize;
    assert!(image_bytes > 30 << 20, "the frames should come to far more than the bound: {image_bytes} bytes");

    let mut peaks = BTreeMap::new();
    for (name, format) in [("zarr", Format::Zarr), ("lerobot", Format::LeRobot)] {
        let out = dir.join(name);
        let (summary, peak) = peak_during(|| export(&config(format, &dataset, &out), |_| {}).unwrap());
        assert_eq!(summary.exported.len(), 1, "{name}: {summary:?}");
        assert_eq!(summary.frames, summary.rows, "{name}: one frame a row");
        assert!(summary.frames >= 359, "{name}: {} frames", summary.frames);
        peaks.insert(name, peak);
    }
    // One MCAP chunk (1 MiB) and its decompressed copy, a frame or two, a decoded picture, the episode's
    // low-dimensional rows and the writers' buffers: a few MiB, against the file's tens.
    for (name, peak) in &peaks {
        assert!(
            *peak < 8 << 20,
            "{name}: {:.1} MiB allocated at most, for an episode of {:.1} MiB ({:.1} MiB of frames)",
            *peak as f64 / (1 << 20) as f64,
            file_bytes as f64 / (1 << 20) as f64,
            image_bytes as f64 / (1 << 20) as f64
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
    eprintln!("peak allocated during export (bytes): {peaks:?}; episode file {file_bytes}, frames {image_bytes}");
}
