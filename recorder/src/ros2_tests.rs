//! Byte layouts derived by hand from the CDR rules, and the schema texts' structure.

use dexmouse_protocol::link::{EncoderStatus, FeedbackFlags, GloveState, LoopTiming};
use dexmouse_protocol::net::JointFault;

use super::*;

/// Reads back what [`CdrWriter`] writes, with the same alignment rules, to check values without Python.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        assert_eq!(bytes[..4], CdrWriter::ENCAPSULATION);
        Self { bytes, pos: 4 }
    }

    fn take<const N: usize>(&mut self) -> [u8; N] {
        if N > 1 {
            self.pos += (N - (self.pos - 4) % N) % N;
        }
        let out = self.bytes[self.pos..self.pos + N].try_into().unwrap();
        self.pos += N;
        out
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }

    fn f64(&mut self) -> f64 {
        f64::from_le_bytes(self.take())
    }

    fn string(&mut self) -> String {
        let n = self.u32() as usize;
        let s = std::str::from_utf8(&self.bytes[self.pos..self.pos + n - 1]).unwrap().to_owned();
        assert_eq!(self.bytes[self.pos + n - 1], 0, "NUL terminator");
        self.pos += n;
        s
    }

    fn header(&mut self) -> (i32, u32, String) {
        (i32::from_le_bytes(self.take()), self.u32(), self.string())
    }

    fn f64s(&mut self) -> Vec<f64> {
        (0..self.u32()).map(|_| self.f64()).collect()
    }

    fn joint_state(&mut self) -> (Vec<String>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let names = (0..self.u32()).map(|_| self.string()).collect();
        let out = (names, self.f64s(), self.f64s(), self.f64s());
        assert_eq!(self.pos, self.bytes.len(), "trailing bytes");
        out
    }
}

#[test]
fn a_header_is_sec_nanosec_and_a_nul_terminated_string() {
    let mut w = CdrWriter::new();
    write_header(&mut w, &Header { seq: 3, stamp_ns: 1_700_000_000_123_456_789 }, "map");
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00, // encapsulation: CDR_LE
        0x00, 0xF1, 0x53, 0x65, // sec 1_700_000_000 = 0x6553F100
        0x15, 0xCD, 0x5B, 0x07, // nanosec 123_456_789 = 0x075BCD15
        0x04, 0x00, 0x00, 0x00, b'm', b'a', b'p', 0x00, // "map": length 4 with the NUL
    ];
    assert_eq!(w.finish(), expected);
}

#[test]
fn primitives_align_to_their_size_from_the_end_of_the_encapsulation_header() {
    let mut w = CdrWriter::new();
    w.u8(0xAA); // payload offset 0
    w.u16(0x0102); // 2, after 1 byte of padding
    w.u8(0xBB); // 4
    w.u32(0x0304_0506); // 8, after 3
    w.u8(0xCC); // 12
    w.f64(1.0); // 16, after 3: aligned to 8 in the payload, although at 20 in the message
    w.bool(true); // 24
    w.i16(-2); // 26, after 1
    assert_eq!(w.payload_len(), 28);
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00,
        0xAA, 0x00, 0x02, 0x01, 0xBB, 0x00, 0x00, 0x00,
        0x06, 0x05, 0x04, 0x03, 0xCC, 0x00, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF0, 0x3F,
        0x01, 0x00, 0xFE, 0xFF,
    ];
    assert_eq!(w.finish(), expected);
}

#[test]
fn strings_sequences_and_fixed_arrays() {
    let mut w = CdrWriter::new();
    w.string(""); // length 1: only the NUL
    w.byte_sequence(&[7, 8, 9]); // count at 8 (after 3 bytes of padding), bytes unaligned
    w.sequence(&[-1i16, 2], |w, &v| w.i16(v)); // count at 16 (after 1), elements at 20, 22
    w.i32(5); // a fixed array's elements have no count
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00,
        0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x03, 0x00, 0x00, 0x00, 0x07, 0x08, 0x09, 0x00,
        0x02, 0x00, 0x00, 0x00, 0xFF, 0xFF, 0x02, 0x00,
        0x05, 0x00, 0x00, 0x00,
    ];
    assert_eq!(w.finish(), expected);
}

#[test]
fn a_joint_state_with_two_joints() {
    let header = Header { seq: 0, stamp_ns: 1_500_000_000 };
    let bytes = joint_state(&header, "base", &["a", "bc"], &[0.5, -1.25], &[], &[2.0, 100.0]);
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00,
        0x01, 0x00, 0x00, 0x00,                         //  0 stamp.sec 1
        0x00, 0x65, 0xCD, 0x1D,                         //  4 stamp.nanosec 500_000_000
        0x05, 0x00, 0x00, 0x00, b'b', b'a', b's', b'e', //  8 frame_id "base"
        0x00, 0x00, 0x00, 0x00,                         // 16 its NUL, 3 bytes of padding
        0x02, 0x00, 0x00, 0x00,                         // 20 name: 2 strings
        0x02, 0x00, 0x00, 0x00, b'a', 0x00, 0x00, 0x00, // 24 "a", NUL, 2 of padding
        0x03, 0x00, 0x00, 0x00, b'b', b'c', 0x00, 0x00, // 32 "bc", NUL, 1 of padding
        0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 40 position: 2, 4 of padding to 48
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xE0, 0x3F, // 48 0.5
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF4, 0xBF, // 56 -1.25
        0x00, 0x00, 0x00, 0x00,                         // 64 velocity: empty
        0x02, 0x00, 0x00, 0x00,                         // 68 effort: 2, already aligned at 72
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x40, // 72 2.0
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x59, 0x40, // 80 100.0
    ];
    assert_eq!(bytes, expected);
}

#[test]
fn force_feedback_layout() {
    let cmd = FeedbackCommand {
        header: Header { seq: 7, stamp_ns: 0 },
        glove_seq: 9,
        glove_stamp_ns: 0x0102_0304_0506_0708,
        robot_position_ticks: [Some(100), None, Some(-1), None, Some(2048)],
    };
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //  0 stamp 0
        0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, //  8 frame_id "", 3 of padding
        0x07, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 16 stream_seq
        0x09, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 24 glove_seq, 4 of padding
        0x08, 0x07, 0x06, 0x05, 0x04, 0x03, 0x02, 0x01, // 32 glove_stamp_ns
        0x01, 0x00, 0x01, 0x00, 0x01, 0x00, 0x00, 0x00, // 40 has_robot_position[5], 3 of padding
        0x64, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 48 robot_position_ticks[5]
        0xFF, 0xFF, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x00,
        0x00, 0x08, 0x00, 0x00,
    ];
    assert_eq!(force_feedback(&cmd), expected);
}

fn sample() -> GloveSample {
    GloveSample {
        header: Header { seq: 11, stamp_ns: 1_700_000_001_000_000_002 },
        device_id: 0xDEAD_BEEF,
        state: GloveState {
            seq: 42,
            glove_time_us: 123_456_789,
            position_ticks: [3072, 1024, 2048, 0, -4096],
            velocity_ticks_per_s: [1, -2, 3, -4, 5],
            current_ma: [-100, 200, -300, 400, i16::MIN],
            goal_current_ma: [0, 10, 20, 30, u16::MAX],
            penetration_ticks: [5, 0, -5, 0, 9],
            thumb_abduction_raw_ticks: 4095,
            thumb_abduction_ticks: 4100.25,
            feedback_seq: 99,
            feedback: FeedbackFlags { engaged_mask: 0b10101, stale: true },
            encoder: EncoderStatus {
                magnet_missing: false,
                magnet_too_weak: true,
                magnet_too_strong: false,
                read_failed: true,
            },
            timing: LoopTiming {
                period_jitter_max_us: 17,
                period_jitter_rms_us: 5,
                busy_max_us: 1234,
                overruns: 0x0102_0304,
            },
        },
    }
}

#[test]
fn glove_state_layout() {
    let bytes = glove_state(&sample());
    // Payload offsets: stamp 0..8, frame_id "" 8..13, padding to 16, stream_seq 16..24, device_id 24..28,
    // seq 28..32, glove_time_us 32..40, position 40..60, velocity 60..80, current 80..90, goal 90..100,
    // penetration 100..120 (already aligned), raw 120..122, padding to 124, thumb_abduction_ticks 124..128,
    // feedback_seq 128..132, mask 132, stale 133, encoder flags 134..138, loop timing 4 × u32 at 140..156.
    assert_eq!(bytes.len(), 4 + 156);
    let p = |offset: usize| 4 + offset;
    assert_eq!(bytes[p(16)..p(24)], 11u64.to_le_bytes());
    assert_eq!(bytes[p(24)..p(28)], 0xDEAD_BEEFu32.to_le_bytes());
    assert_eq!(bytes[p(100)..p(104)], 5i32.to_le_bytes());
    assert_eq!(bytes[p(120)..p(122)], 4095u16.to_le_bytes());
    assert_eq!(bytes[p(122)..p(124)], [0, 0]);
    assert_eq!(bytes[p(124)..p(128)], 4100.25f32.to_le_bytes());
    assert_eq!(bytes[p(128)..p(138)], [99, 0, 0, 0, 0b10101, 1, 0, 1, 0, 1]);
    assert_eq!(bytes[p(138)..p(140)], [0, 0], "padding to the u32");
    assert_eq!(bytes[p(140)..p(148)], [17, 0, 0, 0, 5, 0, 0, 0]);
    assert_eq!(bytes[p(148)..], [0xD2, 0x04, 0, 0, 0x04, 0x03, 0x02, 0x01]);
}

#[test]
fn the_glove_as_a_joint_state() {
    let s = sample();
    let bytes = glove_joint_state(&s);
    let mut r = Reader::new(&bytes);
    assert_eq!(r.header(), (1_700_000_001, 2, String::new()));
    let (names, position, velocity, effort) = r.joint_state();
    assert_eq!(names, ["index", "middle", "ring", "little", "thumb_flexion", "thumb_abduction"]);
    let rad = f64::from(RAD_PER_TICK);
    assert_eq!(position, [3072.0 * rad, 1024.0 * rad, 2048.0 * rad, 0.0, -4096.0 * rad, 4100.25 * rad]);
    assert!((position[4] + std::f64::consts::TAU).abs() < 1e-6, "-4096 ticks is one turn back");
    assert!(velocity.is_empty());
    assert_eq!(effort, [-100.0, 200.0, -300.0, 400.0, -32768.0, 0.0]);
}

#[test]
fn hand_state_and_command_as_joint_states() {
    let state = HandState {
        header: Header { seq: 1, stamp_ns: 2_000_000_007 },
        positions_rad: vec![0.25, -0.5],
        currents_ma: vec![12.5, -3.0],
        forces_n: vec![1.5, 0.0],
        holding: true,
        faults: vec![JointFault { joint: 1, servo_id: Some(3), reason: "timeout".into() }],
    };
    let bytes = hand_joint_state(&state, &["j0", "j1"]);
    let mut r = Reader::new(&bytes);
    assert_eq!(r.header(), (2, 7, String::new()));
    assert_eq!(r.joint_state(), (vec!["j0".into(), "j1".into()], vec![0.25, -0.5], vec![], vec![12.5, -3.0]));

    let bytes = hand_force_joint_state(&state, &["j0", "j1"]);
    let mut r = Reader::new(&bytes);
    assert_eq!(r.header(), (2, 7, String::new()));
    assert_eq!(r.joint_state(), (vec!["j0".into(), "j1".into()], vec![], vec![], vec![1.5, 0.0]), "effort = N");

    let cmd = HandCommand { header: state.header, glove_seq: 4, glove_stamp_ns: 5, targets_rad: vec![1.5] };
    let bytes = hand_command_joint_state(&cmd, &["j0"]);
    let mut r = Reader::new(&bytes);
    r.header();
    assert_eq!(r.joint_state(), (vec!["j0".into()], vec![1.5], vec![], vec![]));

    // Mismatched lengths are written as given, never a panic.
    let bytes = hand_command_joint_state(&cmd, &[]);
    let mut r = Reader::new(&bytes);
    r.header();
    assert_eq!(r.joint_state(), (vec![], vec![1.5], vec![], vec![]));
}

#[test]
fn stamps_split_into_ros_time_and_saturate_past_2038() {
    assert_eq!(ros_time(0), (0, 0));
    assert_eq!(ros_time(1_999_999_999), (1, 999_999_999));
    assert_eq!(ros_time(i32::MAX as u64 * 1_000_000_000 + 5), (i32::MAX, 5));
    assert_eq!(ros_time((i32::MAX as u64 + 1) * 1_000_000_000), (i32::MAX, 999_999_999));
    assert_eq!(ros_time(u64::MAX), (i32::MAX, 999_999_999));
}

#[test]
fn pose_and_image_layouts() {
    let header = Header { seq: 0, stamp_ns: 0 };
    let bytes = pose_stamped(&header, "", [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]);
    // Header 13 bytes, padded to 16, then 7 float64.
    assert_eq!(bytes.len(), 4 + 16 + 7 * 8);
    assert_eq!(bytes[4 + 16..4 + 24], 1.0f64.to_le_bytes());
    assert_eq!(bytes[bytes.len() - 8..], 1.0f64.to_le_bytes());

    let bytes = compressed_image(&header, "cam", "png", &[0x89, b'P']);
    #[rustfmt::skip]
    let expected = [
        0x00, 0x01, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00,
        0x04, 0x00, 0x00, 0x00, b'c', b'a', b'm', 0x00,
        0x04, 0x00, 0x00, 0x00, b'p', b'n', b'g', 0x00,
        0x02, 0x00, 0x00, 0x00, 0x89, b'P',
    ];
    assert_eq!(bytes, expected);
}

/// The types a schema text defines, in order: its own, then each `MSG:` dependency.
fn sections(schema: &Ros2Schema) -> Vec<(&str, &str)> {
    let separator = format!("\n{}\nMSG: ", "=".repeat(80));
    let mut parts = schema.text.split(separator.as_str());
    let mut out = vec![(schema.name, parts.next().unwrap())];
    for part in parts {
        let (name, text) = part.split_once('\n').unwrap();
        out.push((name, text));
    }
    out
}

/// A section's fields as `type name`, without comments, blank lines or default values.
fn fields(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty())
        .map(|l| l.split_whitespace().take(2).collect::<Vec<_>>().join(" "))
        .collect()
}

#[test]
fn schema_texts_concatenate_dependencies_as_rosbag2_does() {
    let names = |s: &Ros2Schema| sections(s).into_iter().map(|(n, _)| n.to_owned()).collect::<Vec<_>>();
    let stamped = ["std_msgs/Header", "builtin_interfaces/Time"];
    assert_eq!(names(&JOINT_STATE), [&["sensor_msgs/msg/JointState"][..], &stamped].concat());
    assert_eq!(names(&COMPRESSED_IMAGE), [&["sensor_msgs/msg/CompressedImage"][..], &stamped].concat());
    assert_eq!(names(&GLOVE_STATE), [&["dexmouse_msgs/msg/GloveState"][..], &stamped].concat());
    assert_eq!(names(&FORCE_FEEDBACK), [&["dexmouse_msgs/msg/ForceFeedback"][..], &stamped].concat());
    assert_eq!(
        names(&POSE_STAMPED),
        [
            "geometry_msgs/msg/PoseStamped",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "std_msgs/Header",
            "builtin_interfaces/Time"
        ]
    );
    for schema in SCHEMAS {
        assert!(schema.text.ends_with('\n'), "{}", schema.name);
        for (name, text) in sections(&schema) {
            assert!(text.ends_with('\n') && !text.ends_with("\n\n"), "{name}");
            assert!(!fields(text).is_empty(), "{name}");
        }
        let (_, header) = sections(&schema)[sections(&schema).len() - 2];
        assert_eq!(fields(header), ["builtin_interfaces/Time stamp", "string frame_id"]);
        let (_, time) = *sections(&schema).last().unwrap();
        assert_eq!(fields(time), ["int32 sec", "uint32 nanosec"]);
    }
    assert_eq!(
        fields(sections(&JOINT_STATE)[0].1),
        ["std_msgs/Header header", "string[] name", "float64[] position", "float64[] velocity", "float64[] effort"]
    );
    assert_eq!(fields(sections(&COMPRESSED_IMAGE)[0].1), ["std_msgs/Header header", "string format", "uint8[] data"]);
}

#[test]
fn our_schemas_name_every_field_with_its_unit() {
    assert_eq!(
        fields(sections(&GLOVE_STATE)[0].1),
        [
            "std_msgs/Header header",
            "uint64 stream_seq",
            "uint32 device_id",
            "uint32 seq",
            "uint64 glove_time_us",
            "int32[5] position_ticks",
            "int32[5] velocity_ticks_per_s",
            "int16[5] current_ma",
            "uint16[5] goal_current_ma",
            "int32[5] penetration_ticks",
            "uint16 thumb_abduction_raw_ticks",
            "float32 thumb_abduction_ticks",
            "uint32 feedback_seq",
            "uint8 feedback_engaged_mask",
            "bool feedback_stale",
            "bool encoder_magnet_missing",
            "bool encoder_magnet_too_weak",
            "bool encoder_magnet_too_strong",
            "bool encoder_read_failed",
            "uint32 loop_period_jitter_max_us",
            "uint32 loop_period_jitter_rms_us",
            "uint32 loop_busy_max_us",
            "uint32 loop_overruns",
        ]
    );
    assert_eq!(
        fields(sections(&FORCE_FEEDBACK)[0].1),
        [
            "std_msgs/Header header",
            "uint64 stream_seq",
            "uint32 glove_seq",
            "uint64 glove_stamp_ns",
            "bool[5] has_robot_position",
            "int32[5] robot_position_ticks",
        ]
    );
}
