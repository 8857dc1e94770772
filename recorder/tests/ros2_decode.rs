//! The ROS 2 encodings decode with the reference Python tools.
//!
//! Writes an MCAP file with one message of each [`dexmouse_recorder::ros2`] schema (and the glove as a
//! JointState), decodes it with `tests/ros2_decode.py` (PyPI `mcap` + `mcap-ros2-support`) run by the interpreter
//! named by `DEXMOUSE_PYTHON` (default `python3`), and checks every decoded value against what was encoded. The
//! test fails if that interpreter cannot run the script or cannot decode a message.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::process::Command;

use dexmouse_protocol::glove::RAD_PER_TICK;
use dexmouse_protocol::link::{EncoderStatus, FeedbackFlags, GloveState, LoopTiming};
use dexmouse_protocol::net::{FeedbackCommand, GloveSample, Header};
use dexmouse_recorder::ros2::{self, Ros2Schema};
use mcap::records::MessageHeader;
use serde_json::Value;

/// Typed access to the script's JSON output; a missing field or a wrong type fails the test with the value.
trait JsonExt {
    fn field(&self, key: &str) -> &Value;
    fn path(&self, keys: &str) -> &Value;
    fn arr(&self) -> &[Value];
    fn num<T: std::str::FromStr>(&self) -> T;
    fn nums<T: std::str::FromStr>(&self) -> Vec<T>;
    fn text(&self) -> &str;
    fn texts(&self) -> Vec<&str>;
    fn flag(&self) -> bool;
}

impl JsonExt for Value {
    fn field(&self, key: &str) -> &Value {
        self.get(key).unwrap_or_else(|| panic!("no field {key:?} in {self}"))
    }
    fn path(&self, keys: &str) -> &Value {
        keys.split('.').fold(self, |v, k| v.field(k))
    }
    fn arr(&self) -> &[Value] {
        self.as_array().unwrap_or_else(|| panic!("not an array: {self}"))
    }
    fn num<T: std::str::FromStr>(&self) -> T {
        assert!(self.is_number(), "not a number: {self}");
        // serde_json prints integers exactly and floats in their shortest round-tripping form.
        self.to_string().parse().unwrap_or_else(|_| panic!("{self} does not fit"))
    }
    fn nums<T: std::str::FromStr>(&self) -> Vec<T> {
        self.arr().iter().map(|v| v.num()).collect()
    }
    fn text(&self) -> &str {
        self.as_str().unwrap_or_else(|| panic!("not a string: {self}"))
    }
    fn texts(&self) -> Vec<&str> {
        self.arr().iter().map(|v| v.text()).collect()
    }
    fn flag(&self) -> bool {
        self.as_bool().unwrap_or_else(|| panic!("not a bool: {self}"))
    }
}

/// Removes the recording when the test ends, passed or not.
struct TempFile(PathBuf);

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

struct Recording {
    writer: mcap::Writer<BufWriter<File>>,
    schemas: BTreeMap<&'static str, u16>,
}

impl Recording {
    fn write(&mut self, topic: &str, schema: &Ros2Schema, header: &Header, data: &[u8]) {
        let schema_id = match self.schemas.get(schema.name) {
            Some(&id) => id,
            None => {
                let id = self.writer.add_schema(schema.name, ros2::SCHEMA_ENCODING, schema.text.as_bytes()).unwrap();
                *self.schemas.entry(schema.name).or_insert(id)
            }
        };
        let metadata = BTreeMap::from([("offered_qos_profiles".to_owned(), String::new())]);
        let channel_id = self.writer.add_channel(schema_id, topic, ros2::MESSAGE_ENCODING, &metadata).unwrap();
        let message = MessageHeader {
            channel_id,
            sequence: header.seq as u32,
            log_time: header.stamp_ns + 1_000,
            publish_time: header.stamp_ns,
        };
        self.writer.write_to_known_channel(&message, data).unwrap();
    }
}

fn decode_with_python(path: &Path) -> Value {
    let python = std::env::var("DEXMOUSE_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/ros2_decode.py");
    let out = Command::new(&python).arg(&script).arg(path).output().unwrap_or_else(|e| {
        panic!("cannot run {python}: {e} (set DEXMOUSE_PYTHON to a Python with mcap and mcap-ros2-support)")
    });
    assert!(
        out.status.success(),
        "{python} {} failed ({}): {}\n(set DEXMOUSE_PYTHON to a Python with mcap and mcap-ros2-support)",
        script.display(),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

fn assert_stamp(msg: &Value, header: &Header, frame_id: &str) {
    let (sec, nanosec) = ros2::ros_time(header.stamp_ns);
    assert_eq!(msg.path("header.stamp.sec").num::<i32>(), sec);
    assert_eq!(msg.path("header.stamp.nanosec").num::<u32>(), nanosec);
    assert_eq!(msg.path("header.frame_id").text(), frame_id);
}

#[test]
fn every_ros2_message_decodes_with_mcap_ros2_support() {
    let joints = Header { seq: 5, stamp_ns: 1_700_000_000_123_456_789 };
    let names = ["index", "thumb_abduction", "jöint ✋"];
    let (position_rad, velocity, effort) =
        ([0.0, -std::f64::consts::FRAC_PI_2, 3.25e-7], [1.0, -2.5, 0.1], [12.0, 0.0, -7.75]);

    let pose = Header { seq: 6, stamp_ns: 1_700_000_000_500_000_000 };
    let (position_m, orientation) = ([0.1, -0.2, 1.5], [0.0, 0.0, std::f64::consts::FRAC_1_SQRT_2, 0.5f64.sqrt()]);

    let image = Header { seq: 7, stamp_ns: 1_700_000_001_000_000_000 };
    let image_data: Vec<u8> = (0..301u32).map(|i| (i * 7 % 256) as u8).collect();

    let sample = GloveSample {
        header: Header { seq: u64::MAX - 1, stamp_ns: 1_700_000_002_000_000_001 },
        device_id: u32::MAX,
        state: GloveState {
            seq: 4_000_000_000,
            glove_time_us: u64::MAX,
            position_ticks: [i32::MIN, -1, 0, 2048, i32::MAX],
            velocity_ticks_per_s: [i32::MAX, -300, 0, 1, i32::MIN],
            current_ma: [i16::MIN, -1, 0, 1, i16::MAX],
            goal_current_ma: [0, 1, 2, 300, u16::MAX],
            penetration_ticks: [-5, 0, 5, i32::MIN, i32::MAX],
            thumb_abduction_raw_ticks: 4095,
            thumb_abduction_ticks: 4100.3,
            feedback_seq: u32::MAX,
            feedback: FeedbackFlags { engaged_mask: 0x1F, stale: true },
            encoder: EncoderStatus {
                magnet_missing: true,
                magnet_too_weak: false,
                magnet_too_strong: true,
                read_failed: false,
            },
            timing: LoopTiming {
                period_jitter_max_us: 42,
                period_jitter_rms_us: 7,
                busy_max_us: 900,
                overruns: u32::MAX,
            },
        },
    };
    let feedback = FeedbackCommand {
        header: Header { seq: 9, stamp_ns: 1_700_000_003_999_999_999 },
        glove_seq: 4_000_000_000,
        glove_stamp_ns: u64::MAX,
        robot_position_ticks: [Some(i32::MIN), None, Some(2048), None, Some(i32::MAX)],
    };

    let file = TempFile(std::env::temp_dir().join(format!("dexmouse-ros2-decode-{}.mcap", std::process::id())));
    let writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .profile("ros2")
        .create(BufWriter::new(File::create(&file.0).unwrap()))
        .unwrap();
    let mut rec = Recording { writer, schemas: BTreeMap::new() };
    let js = ros2::joint_state(&joints, "base_link", &names, &position_rad, &velocity, &effort);
    rec.write("/joint_states", &ros2::JOINT_STATE, &joints, &js);
    let ps = ros2::pose_stamped(&pose, "world", position_m, orientation);
    rec.write("/pose", &ros2::POSE_STAMPED, &pose, &ps);
    let ci = ros2::compressed_image(&image, "camera_optical", "jpeg", &image_data);
    rec.write("/camera/compressed", &ros2::COMPRESSED_IMAGE, &image, &ci);
    rec.write("/glove/state", &ros2::GLOVE_STATE, &sample.header, &ros2::glove_state(&sample));
    rec.write("/glove/feedback", &ros2::FORCE_FEEDBACK, &feedback.header, &ros2::force_feedback(&feedback));
    rec.write("/glove/joint_states", &ros2::JOINT_STATE, &sample.header, &ros2::glove_joint_state(&sample));
    rec.writer.finish().unwrap();
    drop(rec);

    let decoded = decode_with_python(&file.0);
    let messages = decoded.field("messages").arr();
    let mut topics: Vec<&str> = messages.iter().map(|m| m.field("topic").text()).collect();
    topics.sort_unstable(); // The reader yields them in log time order.
    assert_eq!(
        topics,
        ["/camera/compressed", "/glove/feedback", "/glove/joint_states", "/glove/state", "/joint_states", "/pose"]
    );
    for m in messages {
        assert!(
            m.field("reencoded_equal").flag(),
            "{}: mcap_ros2 encodes the decoded values differently",
            m.path("topic").text()
        );
    }
    let by_topic = |topic: &str| {
        let m = messages.iter().find(|m| m.field("topic").text() == topic).unwrap();
        (m.field("schema").text().to_owned(), m.field("message"))
    };

    let (schema, msg) = by_topic("/joint_states");
    assert_eq!(schema, "sensor_msgs/msg/JointState");
    assert_stamp(msg, &joints, "base_link");
    assert_eq!(msg.field("name").texts(), names);
    assert_eq!(msg.field("position").nums::<f64>(), position_rad);
    assert_eq!(msg.field("velocity").nums::<f64>(), velocity);
    assert_eq!(msg.field("effort").nums::<f64>(), effort);

    let (schema, msg) = by_topic("/pose");
    assert_eq!(schema, "geometry_msgs/msg/PoseStamped");
    assert_stamp(msg, &pose, "world");
    let xyz = ["x", "y", "z"].map(|k| msg.path(&format!("pose.position.{k}")).num::<f64>());
    assert_eq!(xyz, position_m);
    let xyzw = ["x", "y", "z", "w"].map(|k| msg.path(&format!("pose.orientation.{k}")).num::<f64>());
    assert_eq!(xyzw, orientation);

    let (schema, msg) = by_topic("/camera/compressed");
    assert_eq!(schema, "sensor_msgs/msg/CompressedImage");
    assert_stamp(msg, &image, "camera_optical");
    assert_eq!(msg.field("format").text(), "jpeg");
    assert_eq!(msg.field("data").nums::<u8>(), image_data);

    let (schema, msg) = by_topic("/glove/state");
    assert_eq!(schema, "dexmouse_msgs/msg/GloveState");
    assert_stamp(msg, &sample.header, "");
    let s = &sample.state;
    assert_eq!(msg.field("stream_seq").num::<u64>(), sample.header.seq);
    assert_eq!(msg.field("device_id").num::<u32>(), sample.device_id);
    assert_eq!(msg.field("seq").num::<u32>(), s.seq);
    assert_eq!(msg.field("glove_time_us").num::<u64>(), s.glove_time_us);
    assert_eq!(msg.field("position_ticks").nums::<i32>(), s.position_ticks);
    assert_eq!(msg.field("velocity_ticks_per_s").nums::<i32>(), s.velocity_ticks_per_s);
    assert_eq!(msg.field("current_ma").nums::<i16>(), s.current_ma);
    assert_eq!(msg.field("goal_current_ma").nums::<u16>(), s.goal_current_ma);
    assert_eq!(msg.field("penetration_ticks").nums::<i32>(), s.penetration_ticks);
    assert_eq!(msg.field("thumb_abduction_raw_ticks").num::<u16>(), s.thumb_abduction_raw_ticks);
    assert_eq!(msg.field("thumb_abduction_ticks").num::<f64>(), f64::from(s.thumb_abduction_ticks));
    assert_eq!(msg.field("feedback_seq").num::<u32>(), s.feedback_seq);
    assert_eq!(msg.field("feedback_engaged_mask").num::<u8>(), s.feedback.engaged_mask);
    assert!(msg.field("feedback_stale").flag());
    let encoder = ["magnet_missing", "magnet_too_weak", "magnet_too_strong", "read_failed"]
        .map(|k| msg.field(&format!("encoder_{k}")).flag());
    assert_eq!(encoder, [true, false, true, false]);
    let timing = ["period_jitter_max_us", "period_jitter_rms_us", "busy_max_us", "overruns"]
        .map(|k| msg.field(&format!("loop_{k}")).num::<u32>());
    assert_eq!(timing, [42, 7, 900, u32::MAX]);

    let (schema, msg) = by_topic("/glove/feedback");
    assert_eq!(schema, "dexmouse_msgs/msg/ForceFeedback");
    assert_stamp(msg, &feedback.header, "");
    assert_eq!(msg.field("stream_seq").num::<u64>(), feedback.header.seq);
    assert_eq!(msg.field("glove_seq").num::<u32>(), feedback.glove_seq);
    assert_eq!(msg.field("glove_stamp_ns").num::<u64>(), feedback.glove_stamp_ns);
    let has: Vec<bool> = msg.field("has_robot_position").arr().iter().map(JsonExt::flag).collect();
    assert_eq!(has, feedback.robot_position_ticks.map(|p| p.is_some()));
    assert_eq!(msg.field("robot_position_ticks").nums::<i32>(), feedback.robot_position_ticks.map(|p| p.unwrap_or(0)));

    let (schema, msg) = by_topic("/glove/joint_states");
    assert_eq!(schema, "sensor_msgs/msg/JointState");
    assert_stamp(msg, &sample.header, "");
    assert_eq!(msg.field("name").texts(), ["index", "middle", "ring", "little", "thumb_flexion", "thumb_abduction"]);
    let rad = f64::from(RAD_PER_TICK);
    let mut expected: Vec<f64> = s.position_ticks.iter().map(|&t| f64::from(t) * rad).collect();
    expected.push(f64::from(s.thumb_abduction_ticks) * rad);
    assert_eq!(msg.field("position").nums::<f64>(), expected);
    assert!(msg.field("velocity").arr().is_empty());
    let mut expected: Vec<f64> = s.current_ma.iter().map(|&c| f64::from(c)).collect();
    expected.push(0.0);
    assert_eq!(msg.field("effort").nums::<f64>(), expected);
}
