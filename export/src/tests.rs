use super::resample::{Grid, latest_at_or_before, longest_gap, max_gap_ns};
use super::*;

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

#[test]
fn frames_are_handed_out_in_row_order_from_a_file_in_any_order_holding_only_those_still_wanted() {
    use super::episode::InOrder;
    // Rows want frames 0, 0, 1, 3, 3, 4 (by their place in the file); 2 is wanted by no row.
    let mut order = InOrder::new(vec![0, 0, 1, 3, 3, 4]);
    let mut got: Vec<(usize, u8)> = Vec::new();
    let mut each = |row: usize, frame: &[u8]| -> Result<(), ()> {
        got.push((row, frame[0]));
        Ok(())
    };
    // Frame 1 comes before frame 0: held until rows 0 and 1 have had frame 0.
    order.arrive(1, &[1], &mut each).unwrap();
    assert!(!order.done());
    for o in [0u8, 2, 3, 4] {
        order.arrive(u32::from(o), &[o], &mut each).unwrap();
    }
    assert!(order.done());
    assert_eq!(got, [(0, 0), (1, 0), (2, 1), (3, 3), (4, 3), (5, 4)]);
    assert_eq!(order.most_held(), 2, "frames 1 and 0, once; never more");

    // In a file in time order one frame is held at a time, however many rows repeat it.
    let mut order = InOrder::new((0..300).map(|row| row / 3).collect());
    let mut rows = 0;
    for o in 0..100 {
        order
            .arrive(o, &[0], &mut |_, _| -> Result<(), ()> {
                rows += 1;
                Ok(())
            })
            .unwrap();
    }
    assert_eq!((rows, order.done(), order.most_held()), (300, true, 1));

    // The caller's error stops the hand-out.
    let mut order = InOrder::new(vec![0, 1]);
    assert_eq!(order.arrive(0, &[0], &mut |_, _| Err("full disk")), Err("full disk"));
}
