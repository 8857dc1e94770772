//! The hand loop's decisions with simulated time: stale glove, hold and blend, mode switches, replay, failures
//! logged once.

use std::time::Duration;

use dexmouse_hand::{HandDriver, HandError, HandReading, SimHand};
use dexmouse_protocol::glove::ACTUATOR_COUNT;
use dexmouse_protocol::link::GloveState;
use dexmouse_protocol::net::{GloveSample, Header, LinkState, Mode};
use dexmouse_retarget::Profile;

use super::*;

#[derive(Default)]
struct Collected {
    commands: Vec<(u32, Vec<f32>)>,
    replayed: Vec<(u64, Vec<f32>)>,
    feedback: Vec<(u32, [Option<i32>; ACTUATOR_COUNT])>,
    states: Vec<bool>,
    notices: Vec<Notice>,
}

impl HandOutputs for Collected {
    fn hand_command(&mut self, source: CommandSource<'_>, targets_rad: &[f32]) {
        match source {
            CommandSource::Glove(glove) => self.commands.push((glove.state.seq, targets_rad.to_vec())),
            CommandSource::Replay { recorded_ns } => self.replayed.push((recorded_ns, targets_rad.to_vec())),
        }
    }
    fn feedback(&mut self, glove: &GloveSample, robot_position_ticks: [Option<i32>; ACTUATOR_COUNT]) {
        self.feedback.push((glove.state.seq, robot_position_ticks));
    }
    fn hand_state(&mut self, _reading: &HandReading, holding: bool) {
        self.states.push(holding);
    }
    fn notice(&mut self, notice: Notice) {
        self.notices.push(notice);
    }
}

fn ms(v: u64) -> Duration {
    Duration::from_millis(v)
}

fn profile() -> Profile {
    Profile::builtin("blue-robin").unwrap()
}

fn config() -> HandLoopConfig {
    HandLoopConfig { stale_after: ms(100), blend: ms(500), feedback: true, period: ms(5) }
}

fn looped(mode: Mode) -> HandLoop<SimHand> {
    let p = profile();
    let hand = crate::sim_hand_for(&p, 0.0);
    HandLoop::new(config(), p, hand, 1000.0, mode, Duration::ZERO).unwrap()
}

/// A glove frame with every finger closed to `closed` of its travel (0 open, 1 closed).
fn glove(seq: u32, closed: f32) -> GloveSample {
    let mut state = GloveState { seq, ..Default::default() };
    for (i, ch) in dexmouse_protocol::glove::GloveChannel::ALL.iter().enumerate().take(ACTUATOR_COUNT) {
        state.position_ticks[i] = ch.range().ticks_at(closed).round() as i32;
    }
    GloveSample { header: Header { seq: u64::from(seq), stamp_ns: 0 }, device_id: 1, state }
}

fn targets_for(closed: f32) -> Vec<f32> {
    let p = profile();
    let mut t = vec![0.0; p.joint_count()];
    p.retarget(&glove(0, closed).state, &mut t);
    t
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Feeds frames every 10 ms from `from` for `count` frames, ticking every 5 ms; returns the time after the last.
fn stream(
    l: &mut HandLoop<SimHand>,
    out: &mut Collected,
    from: Duration,
    seq0: u32,
    count: u32,
    closed: f32,
) -> Duration {
    let mut now = from;
    for i in 0..count {
        l.on_glove(now, &glove(seq0 + i, closed), out);
        l.on_tick(now, out);
        now += ms(5);
        l.on_tick(now, out);
        now += ms(5);
    }
    now
}

#[test]
fn the_first_frames_blend_from_where_the_hand_is() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let open = l.hand().clone().read(Duration::ZERO).unwrap().positions_rad;
    let closed = targets_for(1.0);
    // Frames every 10 ms: the first is where the hand was, the 25th half way, the 50th and later the glove's.
    for k in 0..60u32 {
        l.on_glove(ms(10 * u64::from(k)), &glove(k, 1.0), &mut out);
    }
    assert!(max_diff(&out.commands[0].1, &open) < 1e-6, "{:?}", out.commands[0]);
    let half: Vec<f32> = open.iter().zip(&closed).map(|(o, t)| o + 0.5 * (t - o)).collect();
    assert!(max_diff(&out.commands[25].1, &half) < 1e-4);
    assert!(max_diff(&out.commands[50].1, &closed) < 1e-6, "after the blend the glove's targets");
    assert!(out.notices.is_empty(), "{:?}", out.notices);
    assert_eq!(out.feedback.len(), 60);
}

#[test]
fn a_pause_in_the_glove_stream_does_not_advance_the_blend() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let closed = targets_for(1.0);
    for k in 0..10u32 {
        l.on_glove(ms(10 * u64::from(k)), &glove(k, 1.0), &mut out);
    }
    // The glove's stream stops for 90 ms (shorter than the stale timeout), then resumes.
    l.on_glove(ms(180), &glove(10, 1.0), &mut out);
    let step = max_diff(&out.commands[10].1, &out.commands[9].1);
    let one_frame = max_diff(&out.commands[9].1, &out.commands[8].1);
    assert!(step <= one_frame * 1.0001, "a pause stepped the hand {step} rad, one frame is {one_frame} rad");
    assert!(max_diff(&out.commands[10].1, &closed) > 0.1, "still blending");
}

#[test]
fn a_stale_glove_holds_the_hand_once_and_its_return_blends() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 80, 0.2);
    assert_eq!(l.link_state(), LinkState::Up);
    let held = out.commands.last().unwrap().1.clone();
    // 100 ms without frames is still fresh; past it, the hand holds, once.
    let mut t = now;
    while t < now + ms(95) {
        l.on_tick(t, &mut out);
        t += ms(5);
    }
    assert!(!l.is_holding());
    let last_frame = now - ms(10);
    l.on_tick(last_frame + ms(101), &mut out);
    l.on_tick(last_frame + ms(200), &mut out);
    assert!(l.is_holding());
    assert_eq!(l.link_state(), LinkState::Stale);
    assert_eq!(out.notices, vec![Notice::GloveStale { after: ms(100) }]);
    assert_eq!(l.counters().holds, 1);
    assert_eq!(out.states.last(), Some(&true), "hand states say holding");
    // The glove comes back fully closed: the first command is the held one, then it blends.
    let back = last_frame + ms(300);
    let commands_before = out.commands.len();
    stream(&mut l, &mut out, back, 80, 60, 1.0);
    assert_eq!(out.notices[1], Notice::GloveBack);
    assert!(max_diff(&out.commands[commands_before].1, &held) < 1e-6, "no jump when the glove returns");
    for w in out.commands[commands_before..].windows(2) {
        // 10 ms of a 500 ms blend over at most ~2 rad: no step above a few hundredths of a radian.
        assert!(max_diff(&w[0].1, &w[1].1) < 0.06, "blend step {:?}", w);
    }
    assert!(max_diff(&out.commands.last().unwrap().1, &targets_for(1.0)) < 1e-6);
    assert_eq!(l.counters().glove_seq_gaps, 0);
}

#[test]
fn hold_takes_no_frames_and_leaving_it_blends_from_the_held_targets() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 80, 0.3);
    let held = out.commands.last().unwrap().1.clone();
    let (commands, feedback) = (out.commands.len(), out.feedback.len());
    l.on_mode(now, Mode::Hold);
    let now = stream(&mut l, &mut out, now, 80, 50, 0.9);
    assert_eq!(out.commands.len(), commands, "no hand commands in hold");
    assert_eq!(out.feedback.len(), feedback, "no feedback in hold");
    assert!(l.is_holding());
    assert_eq!(out.states.last(), Some(&true));
    assert_eq!(l.counters().glove_samples, 130, "frames are still counted");
    l.on_mode(now, Mode::Attached);
    stream(&mut l, &mut out, now, 130, 60, 0.9);
    assert!(max_diff(&out.commands[commands].1, &held) < 1e-6, "leaving hold starts where it held");
    assert!(max_diff(&out.commands.last().unwrap().1, &targets_for(0.9)) < 1e-6);
    assert!(out.notices.is_empty(), "{:?}", out.notices);
}

#[test]
fn switching_between_following_modes_does_not_restart_the_blend() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 80, 0.4);
    l.on_mode(now, Mode::Teleop);
    l.on_glove(now, &glove(80, 0.8), &mut out);
    assert!(max_diff(&out.commands.last().unwrap().1, &targets_for(0.8)) < 1e-6, "attached -> teleop keeps following");
}

#[test]
fn no_feedback_when_it_is_off_and_gaps_are_counted() {
    let p = profile();
    let hand = crate::sim_hand_for(&p, 0.5);
    let cfg = HandLoopConfig { feedback: false, ..config() };
    let mut l = HandLoop::new(cfg, p, hand, 10.0, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    l.on_glove(ms(0), &glove(0, 0.5), &mut out);
    l.on_glove(ms(10), &glove(3, 0.5), &mut out);
    assert!(out.feedback.is_empty());
    assert_eq!(out.commands.len(), 2);
    assert_eq!(l.counters().glove_seq_gaps, 2);
}

#[test]
fn superseded_frames_are_counted_in_sequence_and_never_commanded() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    l.on_glove(ms(0), &glove(0, 0.2), &mut out);
    // A backlog of three behind a slow bus: the two older ones are superseded by the newest.
    l.on_glove_superseded(&glove(1, 0.3));
    l.on_glove_superseded(&glove(2, 0.4));
    l.on_glove(ms(30), &glove(3, 0.5), &mut out);
    let seqs: Vec<u32> = out.commands.iter().map(|(seq, _)| *seq).collect();
    assert_eq!(seqs, [0, 3], "only the newest of a backlog is commanded");
    let c = l.counters();
    assert_eq!((c.glove_samples, c.glove_superseded, c.glove_seq_gaps), (4, 2, 0), "superseded is not lost");
    assert_eq!(out.feedback.len(), 2, "feedback for each commanded frame");
}

/// A simulated hand that counts its reads.
struct Counted(SimHand, std::sync::Arc<std::sync::atomic::AtomicUsize>);

impl HandDriver for Counted {
    fn joint_count(&self) -> usize {
        self.0.joint_count()
    }
    fn read(&mut self, now: Duration) -> Result<HandReading, HandError> {
        self.1.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        self.0.read(now)
    }
    fn command(&mut self, now: Duration, targets_rad: &[f32]) -> Result<(), HandError> {
        self.0.command(now, targets_rad)
    }
}

#[test]
fn a_tick_reports_the_glove_frames_reading_of_the_last_period_instead_of_reading_again() {
    let p = profile();
    let reads = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let hand = Counted(crate::sim_hand_for(&p, 0.0), reads.clone());
    let mut l = HandLoop::new(config(), p, hand, 1000.0, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let count = || reads.load(std::sync::atomic::Ordering::Relaxed);
    let at_start = count();
    l.on_glove(ms(1), &glove(0, 0.2), &mut out);
    assert_eq!(count(), at_start + 1, "a glove frame reads the hand for its feedback");
    // The tick due at 0 (period 5 ms) runs at 4: the frame's reading is 3 ms old, reported as is.
    assert_eq!(l.on_tick(ms(4), &mut out), ms(5));
    assert_eq!((count(), out.states.len()), (at_start + 1, 1));
    // The next tick has no new frame's reading: it reads the hand.
    l.on_tick(ms(5), &mut out);
    assert_eq!((count(), out.states.len()), (at_start + 2, 2));
    // A frame's reading older than a period is not reported: the tick reads.
    l.on_glove(ms(6), &glove(1, 0.2), &mut out);
    l.on_tick(ms(12), &mut out);
    assert_eq!((count(), out.states.len()), (at_start + 4, 3));
}

#[test]
fn ticks_keep_their_rate_and_resume_without_a_burst() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    assert_eq!(l.on_tick(Duration::ZERO, &mut out), ms(5));
    assert_eq!(l.on_tick(ms(3), &mut out), ms(5), "nothing before the deadline");
    assert_eq!(out.states.len(), 1);
    // A stall of a second: one tick, then the period again from there.
    let next = l.on_tick(ms(1000), &mut out);
    assert_eq!(out.states.len(), 2);
    assert_eq!(next, ms(1005));
    assert_eq!(l.on_tick(ms(1001), &mut out), ms(1005));
    assert_eq!(out.states.len(), 2);
}

/// A hand whose every call fails.
struct Broken(usize);

impl HandDriver for Broken {
    fn joint_count(&self) -> usize {
        self.0
    }
    fn read(&mut self, _now: Duration) -> Result<HandReading, HandError> {
        Err(HandError::Io("bus unplugged".into()))
    }
    fn command(&mut self, _now: Duration, _targets_rad: &[f32]) -> Result<(), HandError> {
        Err(HandError::Io("bus unplugged".into()))
    }
}

#[test]
fn driver_failures_are_counted_and_reported_once() {
    let p = profile();
    let n = p.joint_count();
    let mut l = HandLoop::new(config(), p, Broken(n), 10.0, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    for i in 0..100 {
        l.on_glove(ms(u64::from(i) * 10), &glove(i, 0.5), &mut out);
        l.on_tick(ms(u64::from(i) * 10), &mut out);
    }
    assert_eq!(out.notices.iter().filter(|n| matches!(n, Notice::HandFailed { .. })).count(), 1, "{:?}", out.notices);
    assert!(l.counters().hand_errors >= 100);
    assert!(out.commands.is_empty());
    assert_eq!(l.link_state(), LinkState::Down);
}

#[test]
fn a_hand_of_the_wrong_size_is_refused() {
    let e = HandLoop::new(config(), profile(), Broken(3), 10.0, Mode::Attached, Duration::ZERO).err().unwrap();
    assert!(e.to_string().contains("joints"), "{e}");
}

#[test]
fn the_published_command_is_what_the_safety_limits_let_through() {
    // 1 rad/s: a glove that closes at once is followed at 10 mrad per 10 ms frame.
    let p = profile();
    let hand = crate::sim_hand_for(&p, 0.0);
    let mut l = HandLoop::new(config(), p, hand, 1.0, Mode::Attached, Duration::ZERO).unwrap();
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 60, 0.0);
    stream(&mut l, &mut out, now, 60, 20, 1.0);
    let closed = targets_for(1.0);
    for pair in out.commands[59..].windows(2) {
        let step = max_diff(&pair[1].1, &pair[0].1);
        assert!(step <= 0.01 + 1e-5, "frame {}: the published command stepped {step} rad", pair[1].0);
    }
    let last = &out.commands.last().unwrap().1;
    assert_eq!(last, &l.hand().targets_rad(), "the published command is the hand's target");
    assert!(max_diff(last, &closed) > 0.5, "the limits held the hand back from the glove's targets");
    // Hold, then attached again: the first command is exactly the last one published.
    l.on_mode(ms(2000), Mode::Hold);
    l.on_mode(ms(2001), Mode::Attached);
    let before = last.clone();
    l.on_glove(ms(2010), &glove(200, 1.0), &mut out);
    assert!(max_diff(&out.commands.last().unwrap().1, &before) < 1e-6);
}

#[test]
fn the_edge_leaving_holds_at_once_and_its_return_blends() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 60, 0.5);
    let held = out.commands.last().unwrap().1.clone();
    // 10 ms after the last frame, well inside the 100 ms stale timeout: the edge's presence goes.
    l.on_edge_gone(now, &mut out);
    assert!(l.is_holding());
    assert_eq!(l.link_state(), LinkState::Stale);
    assert_eq!(out.notices, vec![Notice::EdgeGone]);
    l.on_tick(now + ms(5), &mut out);
    assert_eq!(out.states.last(), Some(&true), "the hand state says holding");
    // Gone and then stale: one hold, and the stale timeout says nothing more.
    l.on_tick(now + ms(200), &mut out);
    assert_eq!((l.counters().holds, out.notices.len()), (1, 1), "{:?}", out.notices);
    // A new edge's first frame is commanded exactly where the hand was held, then the blend goes on.
    let n = out.commands.len();
    stream(&mut l, &mut out, now + ms(300), 1000, 3, 1.0);
    assert!(max_diff(&out.commands[n].1, &held) < 1e-6);
    assert!(max_diff(&out.commands[n + 2].1, &held) > 0.0);
    assert_eq!(out.notices.last(), Some(&Notice::GloveBack));
}

#[test]
fn the_edge_leaving_after_the_stale_timeout_is_one_hold_with_both_reasons_said() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let now = stream(&mut l, &mut out, Duration::ZERO, 0, 60, 0.5);
    l.on_tick(now + ms(150), &mut out);
    l.on_edge_gone(now + ms(160), &mut out);
    assert_eq!(l.counters().holds, 1);
    assert_eq!(out.notices, vec![Notice::GloveStale { after: ms(100) }, Notice::EdgeGone]);
}

#[test]
fn replay_follows_recorded_commands_from_where_the_hand_is_and_ignores_the_glove() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    // Following the glove half closed, then switched to replay.
    let mut now = stream(&mut l, &mut out, ms(0), 0, 80, 0.5);
    let held = out.commands.last().unwrap().1.clone();
    l.on_mode(now, Mode::Replay);
    assert!(l.is_holding(), "replay holds until its first command");
    // Glove frames go on: no command, no feedback (the glove renders no force).
    let (commands, feedback) = (out.commands.len(), out.feedback.len());
    now = stream(&mut l, &mut out, now, 80, 5, 1.0);
    assert_eq!((out.commands.len(), out.feedback.len()), (commands, feedback));
    // Recorded commands every 10 ms toward fully closed: the first is where the hand was held, the 50th the
    // recording's.
    let closed = targets_for(1.0);
    for k in 0..60u64 {
        l.on_replay(now, 1_000 + k, &closed, &mut out);
        l.on_tick(now, &mut out);
        now += ms(10);
    }
    assert_eq!(out.replayed.len(), 60);
    assert_eq!(out.replayed[0].0, 1_000, "the recorded time travels with the command");
    assert!(max_diff(&out.replayed[0].1, &held) < 1e-6, "{:?} vs {held:?}", out.replayed[0].1);
    assert!(max_diff(&out.replayed[50].1, &closed) < 1e-6);
    assert!(!l.is_holding());
    assert_eq!(l.counters().replay_commands, 60);
    // The commands stop: after the stale time the hand holds, once.
    for _ in 0..30 {
        l.on_tick(now, &mut out);
        now += ms(5);
    }
    assert!(l.is_holding());
    assert_eq!(l.link_state(), LinkState::Stale);
    assert_eq!(out.notices.iter().filter(|n| matches!(n, Notice::ReplayStale { .. })).count(), 1, "{:?}", out.notices);
    // Back to attached: from the replayed pose to the glove's, blended.
    l.on_mode(now, Mode::Attached);
    let before = out.commands.len();
    stream(&mut l, &mut out, now, 85, 3, 0.0);
    assert!(max_diff(&out.commands[before].1, &closed) < 1e-6, "the first glove command starts at the replayed pose");
}

#[test]
fn replayed_commands_outside_replay_or_of_the_wrong_length_are_ignored_and_reported_once() {
    let mut l = looped(Mode::Attached);
    let mut out = Collected::default();
    let closed = targets_for(1.0);
    for k in 0..3 {
        l.on_replay(ms(k), 0, &closed, &mut out);
    }
    assert!(out.replayed.is_empty());
    assert_eq!(l.counters().replay_ignored, 3);
    assert_eq!(out.notices, vec![Notice::ReplayIgnored(Mode::Attached)]);
    let mut l = looped(Mode::Replay);
    let mut out = Collected::default();
    l.on_replay(ms(0), 0, &closed[..2], &mut out);
    l.on_replay(ms(1), 0, &[], &mut out);
    assert_eq!(l.counters().replay_ignored, 1, "an arm-only command is not the hand's, and not wrong");
    assert!(out.replayed.is_empty());
    assert_eq!(out.notices, vec![Notice::ReplayWrongLength { got: 2, want: closed.len() }]);
    // Within the hand's limits: a target past a joint's range is clamped.
    let mut wild = closed.clone();
    wild[0] = 100.0;
    for k in 0..60 {
        l.on_replay(ms(10 * k), 0, &wild, &mut out);
    }
    let max = profile().joints[0].max_rad;
    assert!(out.replayed.iter().all(|(_, t)| t[0] <= max + 1e-6), "clamped to {max}");
    assert!(l.safety_counters().clamped > 0);
}
