//! `dexmouse export`: three demo episodes in one dataset (the second marked a failure, the third without a
//! camera), exported in both formats.
//! - `--format zarr`, read back as diffusion policy reads a replay buffer (zarr 2, numcodecs, imagecodecs' JPEG
//!   codec), and checked row by row against the dataset's own MCAP files by an independent reader
//!   (`tests/read_zarr.py`): each row's action and hand state are the latest recorded at or before its time, its
//!   image the latest camera frame.
//! - `--format lerobot`, read back by `tests/read_lerobot.py` (pyarrow, pandas, PyAV) with LeRobot's loader checks:
//!   types, indices, task text, every video frame decodable at from_timestamp + i/fps within 1e-4 s, statistics,
//!   and each frame's PSNR against the recorded JPEG it encodes; and checked by `lerobot-doctor` (PyPI).
//!
//! Failures are exported only on request, an episode whose streams differ from the others' is skipped with the
//! reason, the grid is exact, and an export never overwrites or leaves half a folder.

mod common;

use std::path::Path;

use common::{TempDir, dexmouse, python, rig_alone};
use serde_json::Value;

fn export(dataset: &Path, out: &Path, extra: &[&str]) -> (bool, Value, String) {
    export_as("zarr", dataset, out, extra)
}

fn export_as(format: &str, dataset: &Path, out: &Path, extra: &[&str]) -> (bool, Value, String) {
    let summary = out.with_extension("summary.json");
    let o = dexmouse()
        .arg("export")
        .arg(dataset)
        .args(["--format", format, "-o"])
        .arg(out)
        .arg("--summary")
        .arg(&summary)
        .args(extra)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let json = std::fs::read(&summary).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or(Value::Null);
    (o.status.success(), json, text)
}

fn read_lerobot(out: &Path, zarr: &Path) -> Value {
    let o = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_lerobot.py"))
        .arg(out)
        .arg(zarr)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the LeRobot checks failed (scripts/test.sh installs pyarrow, pandas and av): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// `lerobot-doctor --json` (a third party's torch-free checker of LeRobot datasets, from PyPI) on `out`: each
/// check's name and severity, and the summary.
fn lerobot_doctor(out: &Path) -> Value {
    let doctor = Path::new(&python()).with_file_name("lerobot-doctor");
    let o = std::process::Command::new(&doctor).arg(out).arg("--json").output().unwrap();
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!("lerobot-doctor gave no JSON report ({}, {e}): {}", o.status, String::from_utf8_lossy(&o.stderr))
    })
}

fn read_zarr(out: &Path, dataset: &Path) -> Value {
    let o = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_zarr.py"))
        .arg(out)
        .arg(dataset)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "the zarr reader failed (scripts/test.sh installs it): {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

fn mark_failure(dataset: &Path, episode: u64) {
    let index = dataset.join("index.jsonl");
    let lines: Vec<String> = std::fs::read_to_string(&index)
        .unwrap()
        .lines()
        .map(|l| {
            let mut e: Value = serde_json::from_str(l).unwrap();
            if e["id"] == episode {
                e["outcome"] = "failure".into();
            }
            e.to_string()
        })
        .collect();
    std::fs::write(&index, lines.join("\n") + "\n").unwrap();
}

#[test]
fn demo_episodes_export_to_a_replay_buffer_and_a_lerobot_dataset() {
    let _alone = rig_alone();
    let dir = TempDir::new("export");
    let data = dir.path().join("data");
    // Three runs of the demo into one dataset: episodes 1, 2 and 3.
    // The longest stall of the machine itself (a CPU that did not run, seen by each demo's witness) while the
    // episodes recorded: the streams pause that long, whatever the stack does.
    let mut stall_ms: f64 = 0.0;
    for (k, extra) in [&[][..], &[][..], &["--no-camera"][..]].into_iter().enumerate() {
        let summary = dir.path().join(format!("demo-{k}.json"));
        let o = dexmouse()
            .args(["demo", "--seconds", "3", "--out"])
            .arg(&data)
            .arg("--summary")
            .arg(&summary)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "demo failed: {}", String::from_utf8_lossy(&o.stderr));
        let s: Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
        stall_ms = stall_ms.max(s["machine_stalls"]["longest_ms"].as_f64().unwrap());
    }
    mark_failure(&data, 2);

    // By default failures stay out, and so does the episode without a camera (other streams than the first's).
    let out = dir.path().join("default.zarr");
    // The gap rule is unit-tested (export/src/tests.rs); here a busy machine's pauses (a camera slot or a glove
    // frame late by a tenth of a second) must not change which episodes are exported.
    let (ok, s, text) = export(&data, &out, &["--max-gap-ms", "2000"]);
    assert!(ok, "{text}");
    assert_eq!(s["exported"].as_array().unwrap().len(), 1, "{s}");
    let skipped = s["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1, "{s}");
    assert_eq!(skipped[0][0], 3);
    assert!(skipped[0][1].as_str().unwrap().contains("differ"), "{s}");
    assert!(text.contains("skipped episode 3"), "{text}");

    // With failures: episodes 1 and 2, read back and checked row by row.
    let all = dir.path().join("all.zarr");
    let (ok, s, text) = export(&data, &all, &["--outcome", "any", "--fps", "20", "--max-gap-ms", "2000"]);
    assert!(ok, "{text}");
    let exported = s["exported"].as_array().unwrap();
    assert_eq!(exported.iter().map(|e| e["episode"].as_u64().unwrap()).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(exported[1]["outcome"], "failure");
    let durations: Vec<f64> = std::fs::read_to_string(data.join("index.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap()["duration_s"].as_f64().unwrap())
        .collect();
    for e in exported {
        // The glove streams for the demo's 3 s at least (longer on a slow machine: it starts before the demo's
        // timer and stops after the pipeline drains); the rows span where every stream has samples, within the
        // episode.
        let (rows, seconds) = (e["rows"].as_u64().unwrap(), e["seconds"].as_f64().unwrap());
        let episode_s = durations[e["episode"].as_u64().unwrap() as usize - 1];
        assert!(rows >= 55 && seconds <= episode_s, "{rows} rows over {seconds} s of a {episode_s} s episode: {e}");
        assert_eq!(rows, (seconds * 20.0).round() as u64 + 1, "one row every 1/20 s: {e}");
        let err = &e["resampling_error"];
        // The latest sample at or before each row: at most one period of the stream behind (hand state 200 Hz,
        // the camera 30 Hz), plus scheduling on a busy machine, plus any stall of the machine itself (a 3 s
        // episode at 20 rows a second has 60 rows: a 100 ms stall is two of them, above its p99).
        assert!(err["robot_hand_joint"]["p50_ms"].as_f64().unwrap() <= 10.0, "{e}");
        assert!(err["robot_hand_joint"]["p99_ms"].as_f64().unwrap() <= 20.0 + stall_ms, "stalls {stall_ms} ms: {e}");
        assert!(err["camera_wrist"]["max_ms"].as_f64().unwrap() <= 150.0 + stall_ms, "stalls {stall_ms} ms: {e}");
    }
    let py = read_zarr(&all, &data);
    let ends: Vec<u64> = py["episode_ends"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap()).collect();
    let rows: Vec<u64> = exported.iter().map(|e| e["rows"].as_u64().unwrap()).collect();
    assert_eq!(ends, [rows[0], rows[0] + rows[1]]);
    let arrays = &py["arrays"];
    assert_eq!(arrays["camera_wrist"]["shape"], serde_json::json!([ends[1], 240, 320, 3]), "{arrays}");
    assert_eq!(arrays["camera_wrist"]["dtype"], "uint8");
    assert_eq!(arrays["camera_wrist"]["compressor"], "imagecodecs_jpeg");
    assert_eq!(arrays["action"]["shape"], serde_json::json!([ends[1], 8]), "blue-robin's 8 joints: {arrays}");
    assert_eq!(arrays["robot_hand_joint"]["dtype"], "float32");
    assert_eq!(arrays["timestamp"]["dtype"], "float64");
    assert!(arrays["glove_joint"]["shape"][0] == ends[1], "{arrays}");
    let checked = &py["checked"];
    assert_eq!(checked["rows"], ends[1]);
    assert_eq!(checked["action_mismatches"], 0, "{checked}");
    assert_eq!(checked["state_mismatches"], 0, "{checked}");
    assert!(checked["frames"].as_u64().unwrap() >= ends[1] / 5, "{checked}");
    assert_eq!(checked["frame_mismatches"], 0, "{checked}");
    // Rows 1/20 s apart within each episode (float64 seconds since the epoch: to a microsecond).
    let step = &py["step_s"];
    assert!(
        (step["min"].as_f64().unwrap() - 0.05).abs() < 1e-6 && (step["max"].as_f64().unwrap() - 0.05).abs() < 1e-6,
        "{step}"
    );
    let attrs = &py["attrs"];
    assert_eq!(attrs["fps"], 20.0);
    assert_eq!(attrs["episodes"][0]["task"], "demo");
    assert_eq!(attrs["names"]["action"].as_array().unwrap().len(), 8, "{attrs}");

    // The same episodes as a LeRobot dataset, at the same rate: the same rows, and video frames that are the
    // replay buffer's (the recorded JPEGs) re-encoded.
    let lerobot = dir.path().join("all-lerobot");
    let (ok, ls, text) =
        export_as("lerobot", &data, &lerobot, &["--outcome", "any", "--fps", "20", "--max-gap-ms", "2000"]);
    assert!(ok, "{text}");
    assert_eq!(ls["exported"], s["exported"], "both formats take the same episodes and rows");
    assert_eq!(ls["frames"], ends[1], "one frame a row for the one camera: {ls}");
    let py = read_lerobot(&lerobot, &all);
    assert_eq!(py["info"]["total_episodes"], 2);
    assert_eq!(py["info"]["total_frames"], ends[1]);
    assert_eq!(py["info"]["fps"], 20);
    assert_eq!(py["tasks"], serde_json::json!(["demo"]));
    let episodes = py["episodes"].as_array().unwrap();
    assert_eq!(episodes.iter().map(|e| e["length"].as_u64().unwrap()).collect::<Vec<_>>(), rows);
    assert_eq!(episodes.iter().map(|e| e["source_episode"].as_u64().unwrap()).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(episodes[1]["outcome"], "failure");
    let state = &py["info"]["features"]["observation.state"];
    // The hand's 8 joints, then the glove's.
    assert!(state["shape"][0].as_u64().unwrap() > 8, "{state}");
    assert!(state["names"][0].as_str().unwrap().starts_with("hand."), "{state}");
    let video = &py["videos"]["observation.images.wrist"];
    assert_eq!(video["frames"], ends[1], "{video}");
    assert_eq!(video["checked"], ends[1], "{video}");
    let psnr = video["psnr_db"]["min"].as_f64().unwrap();
    assert!(psnr > 30.0, "the video frames are the recorded ones: PSNR {psnr:.1} dB: {video}");
    // One episode per file (LeRobot's packing at its smallest): the same dataset to its reader.
    let packed = dir.path().join("one-per-file");
    let args =
        ["--outcome", "any", "--fps", "20", "--max-gap-ms", "2000", "--data-file-mb", "0", "--video-file-mb", "0"];
    let (ok, _, text) = export_as("lerobot", &data, &packed, &args);
    assert!(ok, "{text}");
    let py = read_lerobot(&packed, &all);
    assert_eq!(py["files"]["data"], 2, "{}", py["files"]);
    assert_eq!(py["files"]["video"], 2, "{}", py["files"]);
    assert_eq!(py["videos"]["observation.images.wrist"]["checked"], ends[1]);
    // A third party's checker agrees: no check fails, and those of the format, the timestamps, the videos and
    // training readiness pass (its anomaly check may warn: the demo's object holds some joints still).
    let report = lerobot_doctor(&lerobot);
    assert_eq!(report["summary"]["FAIL"], 0, "{report}");
    for name in ["Metadata & Format Compliance", "Temporal Consistency", "Video Integrity", "Training Readiness"] {
        let check = report["checks"].as_array().unwrap().iter().find(|c| c["name"] == name);
        assert_eq!(check.map(|c| c["severity"].clone()), Some("PASS".into()), "{name}: {report}");
    }
    let (ok, _, text) = export_as("lerobot", &data, &dir.path().join("odd-rate"), &["--fps", "20.5"]);
    assert!(!ok && text.contains("whole number"), "{text}");

    // Never over an existing folder; nothing half-written beside it; clear errors for a bad selection.
    let (ok, _, text) = export(&data, &all, &["--outcome", "any"]);
    assert!(!ok && text.contains("exists"), "{text}");
    let (ok, _, text) = export(&data, &dir.path().join("none.zarr"), &["--episodes", "7"]);
    assert!(!ok && text.contains("no episode 7"), "{text}");
    let (ok, _, text) = export(&data, &dir.path().join("only-failures.zarr"), &["--outcome", "success"]);
    assert!(!ok && text.contains("no episode of the dataset matches"), "{text}");
    let (ok, _, text) = export(dir.path(), &dir.path().join("x.zarr"), &[]);
    assert!(!ok && text.contains("not a dataset"), "{text}");
    let leftovers: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|n| {
            n.contains("partial") || ["none.zarr", "only-failures.zarr", "x.zarr", "odd-rate"].contains(&n.as_str())
        })
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}
