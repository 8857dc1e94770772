//! The whole loop through `dexmouse demo`: glove → edge → Zenoh → robot → hand, force feedback back to the glove,
//! everything recorded. Guards: the hand follows the glove; contact produces feedback that limits penetration;
//! the recording holds every channel with exactly the counts published, readable by an independent reader;
//! garbage on the serial link is skipped without losing the stream.

mod common;

use std::collections::BTreeMap;

use common::{TempDir, python, python_json, rig_alone, run_demo};
use dexmouse_protocol::glove::GloveChannel;
use dexmouse_protocol::link::GloveState;
use dexmouse_retarget::Profile;
use serde_json::Value;

fn counts(v: &Value) -> BTreeMap<String, u64> {
    v.as_object().unwrap().iter().map(|(k, n)| (k.clone(), n.as_u64().unwrap())).collect()
}

#[test]
fn the_loop_runs_and_the_recording_holds_every_channel() {
    let _alone = rig_alone();
    let dir = TempDir::new("demo");
    let s = run_demo(dir.path(), "on", &["--seconds", "4"]);
    let n = |k: &str| s[k].as_u64().unwrap_or_else(|| panic!("{k} missing in {s}"));

    // Every stage saw every frame of a 100 Hz glove over 4 s: each cycle of the glove's is a frame received or a
    // deadline the glove reports it missed (a busy machine delays the simulator itself).
    let glove = n("glove_frames");
    assert!(glove + n("glove_missed_deadlines") >= 360 && glove >= common::floor_less_stalls(&s, 200, 100.0), "{s}");
    assert!(n("glove_sent_frames") >= glove);
    // Exact, also on a busy machine: a glove frame lost between the edge and the robot is a bug (the drops below
    // say where it went), not load; but for what a witnessed stall of the machine itself loses.
    common::assert_glove_frames_commanded(&s, 100.0);
    assert_eq!(n("feedback_frames"), n("hand_commands"), "one feedback per glove frame the robot got: {s}");
    common::assert_feedback_written(&s);
    assert!(n("feedback_engaged_frames") > 20, "contact rendered force: {s}");
    // A release while the glove streams means feedback stopped for the glove's 100 ms timeout: lost feedback,
    // unless the machine itself stalled that long (one while the glove itself paused is the safety behaviour). On
    // a two-vCPU virtual machine beside two CPU-bound processes the host withholds a vCPU for about 100 ms a few
    // times a minute, whatever the threads' priority; the demo's witness (a real-time thread pinned to each CPU)
    // counts those stalls, and each release while streaming must have one.
    let stalls = &s["machine_stalls"];
    assert!(
        n("feedback_releases_while_streaming") <= common::demo_stalls(&s),
        "releases while the glove streamed without as many stalls of the machine: {s}"
    );
    // Nothing lost on the loop but what a stall of the machine itself drops (the glove's 100 Hz stream to the
    // robot, the feedback's back; a transmit thread that does not run fills its queue as toward the recorder); on
    // the way to the recorder, the same (glove, feedback and hand commands at 100 Hz, hand state at 200 Hz, the
    // camera at 30 Hz).
    let allowed = common::recording_loss_allowed(&s, 530.0);
    let glove_allowed = common::recording_loss_allowed(&s, 100.0);
    for (what, v) in s["drops"].as_object().unwrap() {
        let bound = match what.as_str() {
            "recording_gaps" => allowed,
            "robot_glove_seq_gaps" | "feedback_lost" => glove_allowed,
            _ => 0,
        };
        assert!(v.as_u64().unwrap() <= bound, "{what}: {v} lost (at most {bound}): {s}");
    }
    // Under 100 ms, the glove's feedback timeout; but a stall of the machine itself holds up the frames of its
    // length together (10 frames of a 100 ms stall, more than 1 % of a 4 s run's), so with one the p99 may be
    // that much longer.
    let stall_us = if common::demo_stalls(&s) > 0 { (stalls["longest_ms"].as_f64().unwrap() * 1e3) as u64 } else { 0 };
    for k in ["glove_to_hand_p50", "glove_to_hand_p99", "force_loop_p50", "force_loop_p99"] {
        let us = s["latency_us"][k].as_u64().unwrap();
        let bound = if k.ends_with("p99") { 100_000 + stall_us } else { 100_000 };
        assert!(us > 0 && us < bound, "{k} = {us} µs (at most {bound}; the machine's stalls {stalls})");
    }
    let rss = s["peak_rss_mb"].as_object().unwrap();
    for agent in ["edge", "robot", "recorder", "sim-glove"] {
        assert!(rss[agent].as_f64().unwrap() > 1.0, "{agent}: {rss:?}");
    }

    // The recording holds every channel, with exactly what was published, plus what the recorder derives: the
    // glove as a JointState, its clock estimates and its own status.
    let recorded = counts(&s["recorded_messages"]);
    let published = counts(&s["published_messages"]);
    let mut missing = 0;
    for (topic, n) in &published {
        let got = recorded.get(topic).copied().unwrap_or(0);
        assert!(got <= *n, "{topic}: recorded {recorded:?}");
        missing += n - got;
    }
    assert!(missing <= allowed, "{missing} published messages not recorded (at most {allowed}): {recorded:?}");
    assert_eq!(recorded["/dexmouse/demo/glove/joints"], recorded["/dexmouse/demo/glove/state"]);
    assert!(recorded["/dexmouse/demo/recorder/clock"] >= 3, "clock estimates for edge, robot, recorder");
    assert!(recorded["/dexmouse/demo/recorder/status"] >= 1, "the recorder's status while it recorded");
    // ... and the camera's frame timing beside its images.
    assert_eq!(recorded.len(), published.len() + 4, "{recorded:?}");
    assert_eq!(recorded["/dexmouse/demo/camera/wrist/timing"], recorded["/dexmouse/demo/camera/wrist"]);
    for topic in ["glove/state", "glove/feedback", "hand/command", "hand/state", "health/edge", "health/robot"] {
        assert!(recorded.contains_key(&format!("/dexmouse/demo/{topic}")), "{topic} missing: {recorded:?}");
    }

    // The independent readers (Python `mcap` and `mcap-ros2-support`) decode every message of the file.
    let path = s["recording"].as_str().unwrap();
    let out = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/read_mcap.py"))
        .args([path, "--decode"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the Python readers failed (scripts/test.sh installs them): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(counts(&py["counts"]), recorded);
    // ROS 2 CDR throughout, but the recorder's own status: JSON.
    let encodings = py["encodings"].as_object().unwrap();
    assert!(
        encodings.iter().all(|(t, e)| e == if t.ends_with("/recorder/status") { "json" } else { "cdr" }),
        "{encodings:?}"
    );
    assert_eq!(py["has_summary"], true, "the file was finished cleanly");
    assert_eq!(py["statistics_count"].as_u64().unwrap(), recorded.values().sum::<u64>());
    assert!(py["sequences_increase"].as_object().unwrap().values().all(|v| v == true), "{py}");
    let meta = &py["metadata"];
    let episode = &meta["episode"];
    assert_eq!((episode["task"].as_str(), episode["rig"].as_str()), (Some("demo"), Some("demo")));
    assert_eq!(episode["mode"], "attached");
    assert_eq!(meta["hand"]["profile"], "blue-robin");
    assert!(meta["config/robot"]["json"].as_str().unwrap().contains("blue-robin"), "{meta}");
    assert!(meta["config/edge"]["json"].as_str().unwrap().contains("feedback_timeout_ms"), "{meta}");
    check_camera(&s, &py);

    // The hand follows the glove: command k is the profile's retargeting of glove frame k (the robot answers
    // every frame, in order), and the measured index finger travels from open to the object.
    let profile = Profile::load("blue-robin").unwrap();
    let gloves = py["decoded"]["/dexmouse/demo/glove/state"].as_array().unwrap();
    let commands = py["decoded"]["/dexmouse/demo/hand/command"].as_array().unwrap();
    // Command k answers glove frame k: checked by their places in the file, so only when the recording lost none
    // of either (a stall of the machine may drop some on the way to the recorder, bounded above).
    let paired = gloves.len() == commands.len();
    assert!(paired || missing > 0, "{} glove frames and {} commands recorded", gloves.len(), commands.len());
    let names: Vec<&str> = commands[0]["name"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
    assert_eq!(names, profile.joint_names(), "the hand's joints are named after the profile");
    let mut expected = vec![0.0; profile.joint_count()];
    let v_max = dexmouse_robot::DEFAULT_MAX_VELOCITY_RAD_S;
    let position = |c: &Value| -> Vec<f32> {
        c["position"].as_array().unwrap().iter().map(|p| p.as_f64().unwrap() as f32).collect()
    };
    // The first commands blend from where the hand starts to the glove's targets over 0.5 s of the glove's stream,
    // each frame advancing the blend by the gap since the one before, at most 10 ms (MAX_BLEND_STEP): 50 frames at
    // 100 Hz, more when frames reached the robot bunched together. A pause of the stream longer than the stale
    // timeout (100 ms; a starved machine) holds the hand and starts a new blend. Commands inside a blend are not
    // checked here (the mode-switch test bounds their steps).
    let stamp = |c: &Value| c["publish_time"].as_u64().unwrap() as f64 / 1e9;
    let max_step = dexmouse_robot::hand_loop::MAX_BLEND_STEP.as_secs_f64();
    let mut blended = 0.0;
    let in_blend: Vec<bool> = (0..commands.len())
        .map(|k| {
            let gap = if k == 0 { f64::INFINITY } else { stamp(&commands[k]) - stamp(&commands[k - 1]) };
            if gap > 0.095 {
                blended = 0.0;
            } else {
                blended += gap.clamp(0.0, max_step);
            }
            blended <= 0.5 + 2.0 * max_step
        })
        .collect();
    let after_blend = in_blend.iter().position(|b| !b).expect("the blend ends within the run");
    let checked = if paired { gloves.len() } else { 0 };
    for (k, (g, cmd)) in gloves.iter().zip(commands).enumerate().take(checked).skip(after_blend) {
        if in_blend[k] || in_blend[k - 1] {
            continue;
        }
        let mut state = GloveState::default();
        for (i, t) in g["position_ticks"].as_array().unwrap().iter().enumerate() {
            state.position_ticks[i] = t.as_i64().unwrap() as i32;
        }
        state.thumb_abduction_ticks = g["thumb_abduction_ticks"].as_f64().unwrap() as f32;
        profile.retarget(&state, &mut expected);
        // The recorded command is what the safety layer let through: the glove's target, or, where the velocity
        // limit held it back (frames that reached the robot bunched together on a busy machine), a step from the
        // command before toward that target, no longer than the limit allows in the time between the two.
        let (got, was) = (position(cmd), position(&commands[k - 1]));
        let dt_s = (cmd["publish_time"].as_u64().unwrap() as f64
            - commands[k - 1]["publish_time"].as_u64().unwrap() as f64)
            / 1e9;
        for (j, ((got, was), want)) in got.iter().zip(&was).zip(&expected).enumerate() {
            let on_target = (got - want).abs() < 0.2;
            let step = got - was;
            let toward = step * (want - was) >= 0.0 && (got - want).abs() <= (was - want).abs() + 1e-4;
            let within_limit = step.abs() as f64 <= f64::from(v_max) * (dt_s.max(0.0) + 0.003) + 1e-4;
            assert!(
                on_target || (toward && within_limit),
                "glove {} joint {j}: commanded {got} (before {was}, {:.1} ms earlier), target {want}",
                g["seq"],
                dt_s * 1e3
            );
        }
    }
    let index = profile.feedback_joint(GloveChannel::Index).unwrap();
    let positions: Vec<f32> = py["decoded"]["/dexmouse/demo/hand/state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["position"][index].as_f64().unwrap() as f32)
        .collect();
    let (lo, hi) = positions.iter().fold((f32::MAX, f32::MIN), |(lo, hi), &q| (lo.min(q), hi.max(q)));
    let joint = &profile.joints[index];
    assert!((lo - joint.open_rad).abs() < 0.05, "the index opened: {lo}");
    assert!(hi > joint.open_rad + 0.4 * (joint.closed_rad - joint.open_rad), "the index closed: {hi}");
    // Publish times are the sources' stamps on the recorder's clock: they precede their arrival by the delivery, to
    // within the error of the recorder's estimate of the edge's clock, at most half its probe's round trip (the
    // recorded estimates say; on an idle machine well under a millisecond).
    let clocks = py["decoded"]["/dexmouse/demo/recorder/clock"].as_array().unwrap();
    let edge_rtt_ns = clocks.iter().filter(|c| c["agent"] == "edge").map(|c| c["rtt_ns"].as_i64().unwrap()).max();
    let error_ns = edge_rtt_ns.expect("the recorder recorded the edge's clock") / 2 + 100_000;
    // The upper bound catches a correction gone wrong by far (a clock taken for another's), not a slow delivery: on
    // a busy machine a sample reached the recorder 57 ms after its stamp (two CPU-bound processes beside the suite).
    for m in gloves {
        let lead_ns = m["log_time"].as_i64().unwrap() - m["publish_time"].as_i64().unwrap();
        assert!((-error_ns..500_000_000).contains(&lead_ns), "publish time {lead_ns} ns before arrival (±{error_ns})");
    }
}

#[test]
fn force_feedback_limits_penetration() {
    let _alone = rig_alone();
    let dir = TempDir::new("penetration");
    // 4.5 s covers a whole grasp (rest, close, hold) of the script.
    let on = run_demo(dir.path(), "on", &["--seconds", "4.5", "--no-camera"]);
    let off = run_demo(dir.path(), "off", &["--seconds", "4.5", "--no-feedback", "--no-camera"]);
    let (p_on, p_off) = (on["max_penetration_ticks"].as_f64().unwrap(), off["max_penetration_ticks"].as_f64().unwrap());
    assert!(p_off > 600.0, "without feedback the operator closes far past the object: {p_off}");
    // Idle, feedback stops the finger at 421 ticks against 919 without (0.46); how soon it stops depends on the
    // force loop's latency, which a busy machine stretches (572 against 919, 0.62, measured beside two CPU-bound
    // processes and the rest of the suite). Feedback that works takes at least 30 % off; none or broken takes none.
    // With a stall of the machine the demo's witness saw, no bound (`common::wall_is_bounded`: the simulated
    // glove's firmware stalls with the machine; each release of the force is checked to have its stall).
    if common::wall_is_bounded(&on) {
        assert!(
            p_on < 0.7 * p_off,
            "feedback must limit penetration: {p_on} with vs {p_off} without (at most 0.7×):\n{on}\n{off}"
        );
    }
    assert!(on["feedback_engaged_frames"].as_u64().unwrap() > 0);
    assert_eq!(off["feedback_engaged_frames"].as_u64().unwrap(), 0);
    assert_eq!(off["feedback_frames"].as_u64().unwrap(), 0);
}

#[test]
fn garbage_on_the_serial_link_is_skipped_without_losing_the_stream() {
    let _alone = rig_alone();
    let dir = TempDir::new("garbage");
    let s = run_demo(dir.path(), "garbage", &["--seconds", "3", "--garbage-every", "7", "--no-camera"]);
    let glove = s["glove_frames"].as_u64().unwrap();
    assert!(s["link_errors"].as_u64().unwrap() >= 20, "garbage was seen and counted: {s}");
    assert_eq!(s["drops"]["edge_glove_seq_gaps"], 0, "no good frame was lost: {s}");
    assert!(
        glove + s["glove_missed_deadlines"].as_u64().unwrap() >= 270
            && glove >= common::floor_less_stalls(&s, 150, 100.0),
        "{s}"
    );
    common::assert_glove_frames_commanded(&s, 100.0);
}

#[test]
fn the_loop_runs_through_a_virtual_dynamixel_leap_hand() {
    let _alone = rig_alone();
    let dir = TempDir::new("demo-dxl");
    // The LEAP Hand's profile and Dynamixel driver on 16 virtual XC330s holding the object.
    let on = run_demo(dir.path(), "leap", &["--seconds", "4.5", "--hand", "leap", "--dynamixel-hand", "--no-camera"]);
    let glove = on["glove_frames"].as_u64().unwrap();
    assert!(
        glove + on["glove_missed_deadlines"].as_u64().unwrap() >= 400
            && glove >= common::floor_less_stalls(&on, 200, 100.0),
        "{on}"
    );
    common::assert_glove_frames_commanded(&on, 100.0);
    assert!(on["feedback_engaged_frames"].as_u64().unwrap() > 20, "the servos' walls produce feedback: {on}");
    // The glove's wall holds the operator's finger near the object: 414 ticks past it on a quiet machine, against
    // 912 for the same grasp without feedback (`--no-feedback`, 2026-12-24): at most 600. With a stall of the
    // machine the demo's witness saw, no bound (`common::wall_is_bounded`; stress runs: 705, 803 and 874).
    let p = on["max_penetration_ticks"].as_f64().unwrap();
    assert!(p > 100.0, "the object blocks the hand's fingers: penetration {p}");
    if common::wall_is_bounded(&on) {
        assert!(p < 600.0, "the glove's wall holds the operator near the object: {p} (at most 600)");
    }
    // The hand's state comes from the bus at the driver's loop rate (500 Hz), every read counted.
    // (Less what the machine's stalls the demo's witness saw kept it from reading, and a late reply of each joint
    // for each 2 ms cycle of such a stall.)
    let states = on["recorded_messages"]["/dexmouse/demo/hand/state"].as_u64().unwrap();
    let least = common::floor_less_stalls(&on, 1500, 500.0);
    assert!(states > least, "{states} hand states in 4.5 s (at least {least})");
    let faults = on["drops"]["robot_hand_joint_faults"].as_u64().unwrap();
    let faults_allowed = 16 * (20 + common::recording_loss_allowed(&on, 500.0));
    assert!(
        faults <= faults_allowed,
        "a late reply on a loaded machine is a counted fault, not a habit: {faults} (at most {faults_allowed})"
    );
    assert!(on["peak_rss_mb"]["sim-servos"].as_f64().unwrap() > 1.0);
}

/// The demo's simulated camera: ~30 frames a second over the run, each a JPEG of 320x240 (decoded here with
/// zune-jpeg, a decoder independent of the encoder), stamped at capture before the agent received it and the
/// recorder logged it, with a timing record each; its description (with the latency correction) in the episode.
fn check_camera(s: &Value, py: &Value) {
    let frames = s["camera_frames"].as_u64().unwrap();
    let seconds = s["seconds"].as_f64().unwrap();
    // The camera starts before the glove and stops with it: the run's length at least, at 30 Hz, less slots a
    // busy machine made it miss (counted).
    let missed = s["camera_device_drops"].as_u64().unwrap();
    assert!(frames + missed >= (seconds * 30.0 * 0.9) as u64, "{frames} frames and {missed} missed in {seconds} s");
    let images = py["decoded"]["/dexmouse/demo/camera/wrist"].as_array().unwrap();
    let timing = py["decoded"]["/dexmouse/demo/camera/wrist/timing"].as_array().unwrap();
    assert_eq!(images.len(), timing.len(), "a timing record beside each image");
    // Every frame the camera published is recorded, but for 100 ms of the stream per stall of the machine the
    // demo's witness saw (a transmit queue toward the recorder that its thread did not drain).
    let lost = frames.checked_sub(images.len() as u64).expect("no more images recorded than published");
    let lost_allowed = common::recording_loss_allowed(s, 30.0);
    assert!(
        lost <= lost_allowed,
        "{lost} camera frames not recorded (at most {lost_allowed}): {}",
        s["machine_stalls"]
    );
    // Drawn, encoded and received within 100 ms, plus whatever stalls of the machine itself its witness saw (a
    // stress run: 205 ms).
    let capture_bound_ns = 100_000_000 + (s["machine_stalls"]["total_ms"].as_f64().unwrap() * 1e6) as u64;
    for (image, t) in images.iter().zip(timing) {
        assert_eq!((image["format"].as_str(), image["frame_id"].as_str()), (Some("jpeg"), Some("wrist")));
        assert_eq!(image["jpeg_markers"], true, "a whole JPEG");
        assert_eq!((t["width"].as_u64(), t["height"].as_u64()), (Some(320), Some(240)));
        assert_eq!(image["stamp_ns"], t["stamp_ns"], "one capture stamp for both");
        let (capture, received) = (t["stamp_ns"].as_u64().unwrap(), t["received_ns"].as_u64().unwrap());
        assert!(
            capture <= received && received - capture < capture_bound_ns,
            "drawn and encoded in {} ns (at most {capture_bound_ns}; the machine's stalls {})",
            received - capture,
            s["machine_stalls"]
        );
        assert!(t["log_time"].as_u64().unwrap() >= t["publish_time"].as_u64().unwrap(), "logged after its capture");
    }
    let seqs: Vec<u64> = timing.iter().map(|t| t["seq"].as_u64().unwrap()).collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "frames in the order published: {seqs:?}");
    let seq_gaps: u64 = seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(seq_gaps <= lost, "no frame lost after the camera but the {lost} not recorded: {seqs:?}");
    let device: Vec<u64> = timing.iter().map(|t| t["device_sequence"].as_u64().unwrap()).collect();
    let gaps: u64 = device.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(
        gaps <= missed + lost,
        "the device counter's gaps ({gaps}) are the slots the camera counted as missed ({missed}) and the frames \
         not recorded ({lost})"
    );
    for image in [&images[0], &images[images.len() - 1]] {
        let hex = image["data_hex"].as_str().unwrap();
        let bytes: Vec<u8> =
            (0..hex.len()).step_by(2).map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap()).collect();
        let mut d = zune_jpeg::JpegDecoder::new(zune_jpeg::zune_core::bytestream::ZCursor::new(&bytes[..]));
        let pixels = d.decode().unwrap();
        let info = d.info().unwrap();
        assert_eq!((info.width, info.height, pixels.len()), (320, 240, 320 * 240 * 3));
    }
    let description = py["metadata"]["config/camera-wrist"]["json"].as_str().unwrap();
    for field in [r#""source":"sim""#, r#""latency_correction_ns":0"#, r#""width":320"#, r#""stamp":"sim: "#] {
        assert!(description.contains(field), "{field} in {description}");
    }
}

#[test]
fn the_loop_runs_through_a_simulated_inspire_hand_over_modbus_rtu() {
    let _alone = rig_alone();
    let dir = TempDir::new("demo-inspire");
    // The Inspire RH56's profile and Modbus driver on a pseudo-terminal, the simulated hand paced at 115200 bit/s,
    // its four fingers stopping on the object half-way.
    let on =
        run_demo(dir.path(), "inspire", &["--seconds", "4.5", "--hand", "inspire", "--inspire-sim", "--no-camera"]);
    let glove = on["glove_frames"].as_u64().unwrap();
    assert!(
        glove + on["glove_missed_deadlines"].as_u64().unwrap() >= 400
            && glove >= common::floor_less_stalls(&on, 200, 100.0),
        "{on}"
    );
    assert!(on["feedback_engaged_frames"].as_u64().unwrap() > 20, "the object stops the fingers: feedback: {on}");
    // The bus cycle (about 13 ms) is longer than the glove's period: the hand follows the newest frame, and every
    // frame is either commanded or superseded, none lost.
    // (The glove stops first: its last frame may still be on its way when the robot stops; more of them after a
    // stall of the machine itself that the demo's witness saw, as far as tests/common allows for a stall.)
    let (commands, superseded) = (on["hand_commands"].as_u64().unwrap(), on["glove_superseded"].as_u64().unwrap());
    let in_flight = 2 + common::recording_loss_allowed(&on, 100.0);
    assert!(commands + superseded + in_flight >= glove, "{on}");
    assert!(commands > 150, "{commands} commands in 4.5 s");
    // Feedback through the slower hand still holds the operator's fingers near the object: against the same grasp
    // without feedback (about 870 ticks past; with it, 370 on a quiet machine and 570 beside two busy processes).
    let off = run_demo(
        dir.path(),
        "inspire-off",
        &["--seconds", "4.5", "--hand", "inspire", "--inspire-sim", "--no-camera", "--no-feedback"],
    );
    let (p, p_off) = (on["max_penetration_ticks"].as_f64().unwrap(), off["max_penetration_ticks"].as_f64().unwrap());
    // With a stall of the machine the demo's witness saw (100 ms beside two CPU-bound processes), no bound
    // (`common::wall_is_bounded`: the simulated glove's firmware stalls with the machine; a stress run: 972
    // against 868); each release of the force is checked to have its stall.
    assert!(p > 100.0, "the object blocks the hand's fingers: penetration {p}");
    if common::wall_is_bounded(&on) {
        assert!(
            p < 0.8 * p_off,
            "the glove's wall holds the operator near the object: {p} vs {p_off} (at most 0.8×): {on}"
        );
    }
    // The hand's state comes over Modbus RTU at the driver's loop rate (60 Hz), every read counted.
    let states = on["recorded_messages"]["/dexmouse/demo/hand/state"].as_u64().unwrap();
    assert!(states > 150, "{states} hand states in 4.5 s");
    assert_eq!(on["drops"]["robot_hand_joint_faults"].as_u64(), Some(0), "{on}");
    assert!(on["peak_rss_mb"]["sim-inspire"].as_f64().unwrap() > 1.0);

    // The hand's force sensors (FORCE_ACT) are recorded beside its joints, as a JointState's effort in N: read
    // back by the independent reader, the four fingers pressed on the object, the thumb's two actuators did not.
    assert_eq!(on["recorded_messages"]["/dexmouse/demo/hand/force"].as_u64(), Some(states), "{on}");
    let py = python_json("read_mcap.py", [on["recording"].as_str().unwrap(), "--decode"]);
    let forces = py["decoded"]["/dexmouse/demo/hand/force"].as_array().unwrap();
    let names: Vec<&str> = forces[0]["name"].as_array().unwrap().iter().map(|n| n.as_str().unwrap()).collect();
    assert_eq!(names, Profile::builtin("inspire").unwrap().joint_names());
    let peak_n: Vec<f64> =
        (0..6).map(|j| forces.iter().map(|f| f["effort"][j].as_f64().unwrap()).fold(0.0, f64::max)).collect();
    assert!(peak_n[2..].iter().all(|&f| f > 0.5), "the fingers pressed on the object: {peak_n:?} N");
    assert!(peak_n[..2].iter().all(|&f| f < 0.01), "the thumb touched nothing: {peak_n:?} N");
}
