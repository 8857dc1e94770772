use std::collections::BTreeMap;
use std::io::Cursor;

use dexmouse_protocol::link::GloveState;
use dexmouse_protocol::net::{CameraFrame, FeedbackCommand, GloveSample, Header};
use dexmouse_recorder::{dexmouse_msgs, ros2};

use super::series::DEG_PER_TICK;
use super::*;

const T0: u64 = 1_800_000_000_000_000_000;

/// An MCAP file of a rig "r": glove frames every 10 ms (force engaged on the index finger from 0.1 s to 0.2 s),
/// feedback 3 ms after each glove frame, and a camera whose device sequence skips one frame.
fn episode() -> Vec<u8> {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("x", "ros2msg", b"").unwrap();
    let meta = BTreeMap::new();
    let glove = w.add_channel(schema, "/dexmouse/r/glove/state", "cdr", &meta).unwrap();
    let fb = w.add_channel(schema, "/dexmouse/r/glove/feedback", "cdr", &meta).unwrap();
    let cam = w.add_channel(schema, "/dexmouse/r/camera/wrist/timing", "cdr", &meta).unwrap();
    let other = w.add_channel(schema, "/dexmouse/other-rig/glove/state", "cdr", &meta).unwrap();
    let mut put = |channel_id, t: u64, data: &[u8]| {
        let h = mcap::records::MessageHeader { channel_id, sequence: 0, log_time: t, publish_time: t };
        w.write_to_known_channel(&h, data).unwrap();
    };
    for k in 0..30u32 {
        let t = T0 + u64::from(k) * 10_000_000;
        let mut state = GloveState { seq: 100 + k, ..Default::default() };
        state.position_ticks = [i32::try_from(k).unwrap() * 4, 0, 0, 0, 2048];
        let engaged = (10..20).contains(&k);
        state.goal_current_ma[0] = if engaged { 120 } else { 0 };
        state.feedback.engaged_mask = u8::from(engaged);
        let sample = GloveSample { header: Header { seq: u64::from(k), stamp_ns: t }, device_id: 1, state };
        put(glove, t, &ros2::glove_state(&sample));
        let cmd = FeedbackCommand {
            header: Header { seq: u64::from(k), stamp_ns: t + 3_000_000 },
            glove_seq: 100 + k,
            glove_stamp_ns: t,
            robot_position_ticks: [Some(40), None, None, None, Some(-8)],
        };
        put(fb, t + 3_000_000, &ros2::force_feedback(&cmd));
    }
    for (k, device_sequence) in [(0u64, 5u64), (1, 6), (2, 8)] {
        let t = T0 + k * 33_000_000;
        let frame = CameraFrame {
            header: Header { seq: k, stamp_ns: t },
            camera: "wrist".into(),
            format: "jpeg".into(),
            width: 2,
            height: 2,
            received_ns: t + 4_000_000,
            device_sequence,
            data: vec![],
        };
        put(cam, t, &dexmouse_msgs::camera_frame_timing(&frame));
    }
    // A corrupt glove message: counted, skipped. Another rig's messages: ignored.
    put(glove, T0 + 295_000_000, &[0, 1, 0, 0, 1]);
    put(other, T0 + 5, &[0, 1, 0, 0]);
    w.finish().unwrap();
    w.into_inner().into_inner()
}

#[test]
fn an_episode_reads_as_per_finger_series_with_engaged_spans_and_latency() {
    let p = read(&episode()).unwrap();
    assert_eq!(p.rig, "r");
    assert_eq!(p.undecoded, 1, "the corrupt glove message");
    assert!((p.duration_s - 0.295).abs() < 1e-9, "{}", p.duration_s);
    let index = &p.fingers[0];
    assert_eq!(index.operator_deg.len(), 30);
    assert!((index.operator_deg[2].1 - 8.0 * DEG_PER_TICK).abs() < 1e-12);
    assert_eq!(index.engaged, vec![(0.1, 0.2)], "engaged from frame 10 up to frame 20");
    assert_eq!(index.force_ma[10], (0.1, 120.0));
    assert!((index.robot_deg[0].1 - 40.0 * DEG_PER_TICK).abs() < 1e-12);
    assert!(p.fingers[1].robot_deg.is_empty(), "no robot finger maps to the middle actuator");
    assert_eq!(p.fingers[4].operator_deg[0].1, 180.0, "2048 ticks: half a turn");
    assert_eq!(p.feedback_latency_ms.len(), 30);
    assert!(p.feedback_latency_ms.iter().all(|&(_, ms)| (ms - 3.0).abs() < 1e-9), "{:?}", p.feedback_latency_ms);
    let wrist = &p.cameras["wrist"];
    assert_eq!(wrist.dropped, 1, "device sequence 6 to 8");
    assert_eq!(wrist.interval_ms, vec![(0.033, 33.0), (0.066, 33.0)]);
    assert!(wrist.capture_to_receive_ms.iter().all(|&(_, ms)| ms == 4.0));
}

#[test]
fn a_file_without_glove_frames_or_no_mcap_is_a_clear_error() {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    w.finish().unwrap();
    let empty = w.into_inner().into_inner();
    assert!(matches!(read(&empty), Err(PlotError::Empty)));
    assert!(matches!(read(b"not an mcap file at all"), Err(PlotError::Mcap(_))));
    let cut = episode();
    assert!(read(&cut[..cut.len() / 2]).is_err(), "a file cut in half");
}

#[test]
fn png_and_svg_render_every_panel() {
    let p = read(&episode()).unwrap();
    let svg = String::from_utf8(render(&p, ImageFormat::Svg).unwrap()).unwrap();
    for title in ["index (rig r)", "thumb flexion", "rendered force", "latency", "camera wrist", "1 dropped"] {
        assert!(svg.contains(title), "no {title:?} in the SVG");
    }
    let png = render(&p, ImageFormat::Png).unwrap();
    let decoder = png::Decoder::new(Cursor::new(&png));
    let mut reader = decoder.read_info().unwrap();
    let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut rgb).unwrap();
    assert_eq!((info.width, info.height), (1400, height(&p)));
    assert_eq!(height(&p), 8 * 230, "five fingers, force, latency, one camera");
    // The operator's line, and the engaged span's green tint, are in the first panel.
    let first_panel = &rgb[..(230 * 1400 * 3) as usize];
    let has = |c: RGBColor| first_panel.chunks(3).any(|px| px == [c.0, c.1, c.2]);
    assert!(has(OPERATOR), "the operator's line");
    assert!(
        first_panel
            .chunks(3)
            .any(|px| u16::from(px[1]) > u16::from(px[0]) + 20 && u16::from(px[1]) > u16::from(px[2]) + 20),
        "the engaged span"
    );
    assert_eq!(ImageFormat::of(Path::new("a/b.PNG")), Some(ImageFormat::Png));
    assert_eq!(ImageFormat::of(Path::new("a/b.jpg")), None);
}
