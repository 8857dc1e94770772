use dexmouse_protocol::net::Header;
use dexmouse_recorder::ros2;

use super::cdr::{self, jpeg_size};
use super::resample::{Grid, latest_at_or_before, longest_gap, max_gap_ns};
use super::*;

const H: Header = Header { seq: 7, stamp_ns: 1_800_000_000_123_456_789 };

#[test]
fn the_recorders_messages_decode_back() {
    let js = ros2::joint_state(&H, "base", &["a", "bb"], &[0.5, -1.25], &[1.0, 2.0], &[]);
    let back = cdr::joint_state(&js).unwrap();
    assert_eq!((back.names, back.positions), (vec!["a".to_owned(), "bb".to_owned()], vec![0.5, -1.25]));
    let image = ros2::compressed_image(&H, "wrist", "jpeg", &[0xFF, 0xD8, 1, 2, 3]);
    assert_eq!(cdr::compressed_image(&image).unwrap(), ("jpeg".to_owned(), &[0xFF, 0xD8, 1, 2, 3][..]));
    let pose = ros2::pose_stamped(&H, "base", [0.1, 0.2, 0.3], [0.0, 0.0, 0.6, 0.8]);
    assert_eq!(cdr::pose_stamped(&pose).unwrap(), [0.1, 0.2, 0.3, 0.0, 0.0, 0.6, 0.8]);
    let mut r = cdr::CdrReader::new(&js).unwrap();
    assert_eq!(r.header().unwrap(), (H.stamp_ns, "base".to_owned()));
}

#[test]
fn short_or_corrupt_messages_are_errors_not_panics() {
    let js = ros2::joint_state(&H, "base", &["a", "bb"], &[0.5, -1.25], &[], &[]);
    // Cut anywhere before the positions end (the last 8 bytes are the empty velocity and effort counts, which the
    // export does not read).
    for n in 0..js.len() - 8 {
        assert!(cdr::joint_state(&js[..n]).is_err(), "cut at {n}");
    }
    // A sequence count far beyond the message.
    let mut huge = js.clone();
    // The names' count: after the encapsulation (4), the stamp (8), frame_id's length (4) and "base\0" (5),
    // aligned to 4.
    huge[24..28].copy_from_slice(&u32::MAX.to_le_bytes());
    assert!(cdr::joint_state(&huge).is_err());
    assert!(cdr::compressed_image(&[0, 0, 0, 0]).is_err(), "big-endian CDR is not ours");
    let mut rng = fastrand::Rng::with_seed(11);
    for _ in 0..2000 {
        let junk: Vec<u8> = (0..rng.usize(0..80)).map(|_| rng.u8(..)).collect();
        let _ = (cdr::joint_state(&junk), cdr::compressed_image(&junk), cdr::pose_stamped(&junk), jpeg_size(&junk));
    }
}

#[test]
fn a_jpegs_size_is_read_from_its_frame_header() {
    // SOI, an APP0 of 16 bytes, a DQT of 4, then SOF0: precision 8, height 240, width 320.
    let mut j = vec![0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x10];
    j.extend([0u8; 14]);
    j.extend([0xFF, 0xDB, 0x00, 0x04, 0, 0]);
    j.extend([0xFF, 0xC0, 0x00, 0x11, 8, 0x00, 0xF0, 0x01, 0x40, 3]);
    assert_eq!(jpeg_size(&j), Some((320, 240)));
    j[27] = 0xC2; // progressive
    assert_eq!(jpeg_size(&j), Some((320, 240)));
    assert_eq!(jpeg_size(&j[..10]), None);
    let mut no_height = j.clone();
    no_height[31..33].copy_from_slice(&[0, 0]);
    assert_eq!(jpeg_size(&no_height), None, "a frame of height 0 is no image to export");
    assert_eq!(jpeg_size(b"not a jpeg"), None);
}

#[test]
fn the_grid_is_exact_and_each_point_takes_the_latest_sample_at_or_before_it() {
    let g = Grid::over(1_000_000_000, 2_000_000_000, 30.0).unwrap();
    assert_eq!(g.len, 31);
    assert_eq!(g.time_ns(3), 1_100_000_000);
    assert_eq!(g.time_ns(30), 2_000_000_000);
    // Point k is start + k/fps, not an accumulated step.
    assert_eq!(Grid::over(0, 10_000_000_000, 3.0).unwrap().time_ns(29), 9_666_666_667);
    assert!(Grid::over(2, 1, 30.0).is_none() && Grid::over(0, 1, 0.0).is_none());

    let times = [1_000_000_000, 1_040_000_000, 1_110_000_000, 1_200_000_000];
    let g = Grid { start_ns: 1_000_000_000, len: 6, fps: 25.0 }; // every 40 ms up to 1.2 s
    let (picks, e) = latest_at_or_before(&times, &g).unwrap();
    assert_eq!(picks, [0, 1, 1, 2, 2, 3]);
    // Errors 0, 0, 40, 10, 50, 0 ms.
    assert_eq!((e.p50_ms, e.max_ms), (10.0, 50.0));
    let early = Grid { start_ns: 999_000_000, len: 2, fps: 25.0 };
    assert!(latest_at_or_before(&times, &early).is_none(), "a point before the first sample has none");
}

#[test]
fn gaps_are_measured_inside_the_span_and_bounded_by_the_rate() {
    let t: Vec<u64> = (0..100).map(|k| k * 10_000_000).chain([1_400_000_000, 1_410_000_000]).collect();
    assert_eq!(longest_gap(&t, 0, 2_000_000_000), Some((990_000_000, 410_000_000)));
    assert_eq!(longest_gap(&t, 0, 500_000_000).map(|(_, g)| g), Some(10_000_000), "the late gap is outside");
    // 100 Hz samples at 30 fps: three grid periods (100 ms); a 30 Hz camera at 100 fps: five of its periods.
    assert_eq!(max_gap_ns(&t, 30.0), 100_000_000);
    let camera: Vec<u64> = (0..30).map(|k| k * 33_333_333).collect();
    assert_eq!(max_gap_ns(&camera, 100.0), 166_666_665);
}

#[test]
fn outcomes_are_filtered_failures_only_on_request() {
    use OutcomeFilter::*;
    let cases = [None, Some(Outcome::Success), Some(Outcome::Failure)];
    let admitted = |f: OutcomeFilter| cases.map(|o| f.admits(o));
    assert_eq!(admitted(NotFailed), [true, true, false]);
    assert_eq!(admitted(Success), [false, true, false]);
    assert_eq!(admitted(Failure), [false, false, true]);
    assert_eq!(admitted(Any), [true, true, true]);
}

/// An episode of hand state at 200 Hz and hand commands at 100 Hz from `t0` for `seconds`, commands missing over
/// `hole` (s from the start).
fn episode(seconds: f64, hole: (f64, f64)) -> episode::Episode {
    let t0 = 1_800_000_000_000_000_000u64;
    let series = |hz: f64, skip: bool| {
        let mut s = episode::Series { names: vec!["a".into(), "b".into()], ..Default::default() };
        for k in 0..(seconds * hz) as u64 {
            let t_s = k as f64 / hz;
            if skip && t_s >= hole.0 && t_s < hole.1 {
                continue;
            }
            s.times_ns.push(t0 + (t_s * 1e9) as u64);
            s.values.push(vec![k as f64, -(k as f64)]);
        }
        s
    };
    episode::Episode { hand_state: series(200.0, false), hand_command: series(100.0, true), ..Default::default() }
}

#[test]
fn an_episode_is_resampled_onto_one_grid_or_refused_for_a_gap() {
    let e = episode(2.0, (0.0, 0.0));
    let (r, errors, seconds) = rows(&e, 10.0, None).unwrap();
    assert_eq!(r.times_ns.len(), 20);
    assert!((seconds - 1.9).abs() < 1e-9, "{seconds}");
    // The action at row k (k/10 s) is command 10k exactly (on the grid), the state sample 20k.
    let (names, action) = &r.low_dim["action"];
    assert_eq!(names, &["a", "b"]);
    assert_eq!(action[7], [70.0, -70.0]);
    assert_eq!(r.low_dim["robot_hand_joint"].1[7], [140.0, -140.0]);
    assert!(errors["robot_hand_joint"].max_ms < 0.001, "on the grid: {:?}", errors["robot_hand_joint"]);

    // No commands from 0.8 s to 1.1 s: a gap of 310 ms (0.79 to 1.1 s). At 5 rows a second three periods are
    // 600 ms, so it passes; at 10 (300 ms) it is refused, with the reason; a larger bound given lets it through.
    let holed = episode(2.0, (0.8, 1.1));
    assert!(rows(&holed, 5.0, None).is_ok());
    let why = rows(&holed, 10.0, None).err().unwrap();
    assert_eq!(why, "hand_command has a gap of 310 ms, 0.79 s into the span (at most 300 ms allowed)");
    let (r, errors, _) = rows(&holed, 20.0, Some(400_000_000)).unwrap();
    // Inside the hole the rows hold the last command before it (0.79 s): row 21 (1.05 s) is 260 ms behind.
    assert_eq!(r.low_dim["action"].1[21], [79.0, -79.0]);
    assert!((errors["hand_command"].max_ms - 260.0).abs() < 1e-3, "{:?}", errors["hand_command"]);

    let empty = episode::Episode { hand_state: episode(1.0, (0.0, 0.0)).hand_state, ..Default::default() };
    assert_eq!(rows(&empty, 10.0, None).err().unwrap(), "it has no hand/command");
}

#[test]
fn only_names_a_camera_agent_accepts_are_cameras() {
    use super::episode::is_camera_name;
    assert!(is_camera_name("wrist") && is_camera_name("cam_2-left"));
    // Nothing that could leave the export's folder or split a zarr key, and not a camera's timing topic.
    for bad in ["", "../x", "a/b", "wrist/timing", "..", "a b"] {
        assert!(!is_camera_name(bad), "{bad:?}");
    }
}
