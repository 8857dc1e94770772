use dexmouse_protocol::glove::CHANNEL_COUNT;
use dexmouse_protocol::link::{EncoderStatus, FeedbackFlags, LoopTiming};

use super::*;
use crate::BUILTIN;

/// A glove state with each channel (in [`GloveChannel::ALL`] order) at the given fraction of its travel.
fn glove_at(fractions: [f32; CHANNEL_COUNT]) -> GloveState {
    let mut position_ticks = [0; ACTUATOR_COUNT];
    for (i, ticks) in position_ticks.iter_mut().enumerate() {
        *ticks = GloveChannel::ALL[i].range().ticks_at(fractions[i]).round() as i32;
    }
    GloveState {
        seq: 1,
        glove_time_us: 0,
        position_ticks,
        velocity_ticks_per_s: [0; ACTUATOR_COUNT],
        current_ma: [0; ACTUATOR_COUNT],
        goal_current_ma: [0; ACTUATOR_COUNT],
        penetration_ticks: [0; ACTUATOR_COUNT],
        thumb_abduction_raw_ticks: 0,
        thumb_abduction_ticks: GloveChannel::ThumbAbduction.range().ticks_at(fractions[5]),
        feedback_seq: 0,
        feedback: FeedbackFlags::default(),
        encoder: EncoderStatus::default(),
        timing: LoopTiming::default(),
    }
}

fn retarget(profile: &Profile, glove: &GloveState) -> Vec<f32> {
    let mut targets = vec![f32::NAN; profile.joint_count()];
    profile.retarget(glove, &mut targets);
    targets
}

fn builtins() -> Vec<Profile> {
    BUILTIN.iter().map(|n| Profile::builtin(n).unwrap()).collect()
}

/// Equal within the rounding of a fraction to whole glove ticks (1/2048 of the travel, ~1e-3 rad here).
fn approx(a: f32, b: f32) -> bool {
    (a - b).abs() < 2e-3
}

#[test]
fn channel_fraction_reads_positions_and_the_abduction_encoder() {
    let glove = glove_at([0.0, 0.25, 0.5, 0.75, 1.0, 0.5]);
    let expected = [0.0, 0.25, 0.5, 0.75, 1.0, 0.5];
    for (channel, want) in GloveChannel::ALL.into_iter().zip(expected) {
        assert!(approx(channel_fraction(&glove, channel), want), "{channel:?}");
    }
}

#[test]
fn an_open_glove_gives_open_targets_and_a_closed_glove_closed_targets() {
    for profile in builtins() {
        let open = retarget(&profile, &glove_at([0.0; CHANNEL_COUNT]));
        let closed = retarget(&profile, &glove_at([1.0; CHANNEL_COUNT]));
        for (i, j) in profile.joints.iter().enumerate() {
            assert_eq!(open[i], j.open_rad, "{} {}", profile.name, j.name);
            let want = if j.source.is_some() { j.closed_rad } else { j.open_rad };
            assert!(approx(closed[i], want), "{} {}: {} vs {want}", profile.name, j.name, closed[i]);
        }
    }
}

#[test]
fn beyond_the_stops_the_glove_saturates() {
    let profile = Profile::builtin("leap").unwrap();
    let mut glove = glove_at([1.0; CHANNEL_COUNT]);
    glove.position_ticks = [0; ACTUATOR_COUNT]; // past the closed stop (1024)
    glove.thumb_abduction_ticks = 9000.0;
    assert_eq!(retarget(&profile, &glove), retarget(&profile, &glove_at([1.0; CHANNEL_COUNT])));
    glove.position_ticks = [4095; ACTUATOR_COUNT]; // past the open stop (3072)
    glove.thumb_abduction_ticks = 0.0;
    assert_eq!(retarget(&profile, &glove), retarget(&profile, &glove_at([0.0; CHANNEL_COUNT])));
}

#[test]
fn mid_travel_interpolates_along_the_proportional_profile() {
    let leap = Profile::builtin("leap").unwrap();
    // Index at 60 %: MCP-forward (0..1) at 60 %, PIP (0.2..1) at 50 %, DIP (0.4..1) at 1/3.
    let t = retarget(&leap, &glove_at([0.6, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(approx(t[1], 0.6 * 1.6), "{}", t[1]);
    assert!(approx(t[2], 0.5 * 1.5), "{}", t[2]);
    assert!(approx(t[3], 1.2 / 3.0), "{}", t[3]);
    assert_eq!(t[0], 0.0);
    assert!(t[4..].iter().all(|q| *q == 0.0));
    // Index at 10 %: only the MCP moves.
    let t = retarget(&leap, &glove_at([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(approx(t[1], 0.16));
    assert_eq!((t[2], t[3]), (0.0, 0.0));

    let robin = Profile::builtin("blue-robin").unwrap();
    let t = retarget(&robin, &glove_at([0.0, 0.65, 0.0, 0.0, 0.5, 0.25]));
    assert!(approx(t[0], 0.25 * 1.4) && approx(t[1], 0.5 * 1.4));
    assert!(approx(t[4], 0.65 * 1.5) && approx(t[5], 0.5 * 1.5), "{t:?}");

    let adroit = Profile::builtin("adroit").unwrap();
    let t = retarget(&adroit, &glove_at([0.0, 0.0, 0.0, 0.0, 0.5, 0.0]));
    assert!(approx(t[20], 0.6) && approx(t[23], -0.6), "{t:?}");
}

#[test]
fn from_to_intervals_and_negative_ranges() {
    let text = "name = \"t\"\n[[joint]]\nname = \"j\"\nsource = \"middle\"\nmin_rad = -2.0\nmax_rad = 0.5\n\
                open_rad = 0.5\nclosed_rad = -1.5\nfrom = 0.25\nto = 0.75\n";
    let profile = Profile::from_toml(text, "t").unwrap();
    let j = &profile.joints[0];
    for (fraction, want) in [(0.0, 0.5), (0.25, 0.5), (0.5, -0.5), (0.625, -1.0), (0.75, -1.5), (1.0, -1.5)] {
        assert!(approx(j.target_rad(fraction), want), "{fraction}: {}", j.target_rad(fraction));
        let t = retarget(&profile, &glove_at([0.0, fraction, 0.0, 0.0, 0.0, 0.0]));
        assert!(approx(t[0], want), "{fraction}: {}", t[0]);
    }
}

#[test]
fn targets_are_clamped_to_the_limits_even_for_unvalidated_profiles() {
    let mut profile = Profile::builtin("blue-robin").unwrap();
    profile.joints[2].closed_rad = 3.0; // beyond max_rad 1.57
    profile.joints[3].open_rad = -1.0; // below min_rad 0
    let closed = retarget(&profile, &glove_at([1.0; CHANNEL_COUNT]));
    assert_eq!(closed[2], 1.57);
    let open = retarget(&profile, &glove_at([0.0; CHANNEL_COUNT]));
    assert_eq!(open[3], 0.0);
    // Inverted limits or an empty interval do not panic.
    profile.joints[4].min_rad = 2.0;
    profile.joints[5].from = 0.5;
    profile.joints[5].to = 0.5;
    let t = retarget(&profile, &glove_at([0.5; CHANNEL_COUNT]));
    assert!(t[4].is_finite() && t[5].is_finite());
}

#[test]
fn a_non_finite_abduction_reading_gives_nan_only_where_it_is_used() {
    let profile = Profile::builtin("leap").unwrap();
    let mut glove = glove_at([0.5; CHANNEL_COUNT]);
    glove.thumb_abduction_ticks = f32::NAN;
    let t = retarget(&profile, &glove);
    for (i, q) in t.iter().enumerate() {
        assert_eq!(q.is_nan(), i == 12, "joint {i}: {q}");
    }
}

#[test]
fn feedback_inverts_retarget_within_a_tick() {
    for profile in builtins() {
        for step in 0..=20 {
            let fraction = step as f32 / 20.0;
            let glove = glove_at([fraction; CHANNEL_COUNT]);
            let ticks = profile.feedback_ticks(&retarget(&profile, &glove));
            for channel in &GloveChannel::ALL[..ACTUATOR_COUNT] {
                let Some(joint) = profile.feedback_joint(*channel) else {
                    assert_eq!(ticks[channel.index()], None, "{} {channel:?}", profile.name);
                    continue;
                };
                let j = &profile.joints[joint];
                let inside = (j.from..=j.to).contains(&fraction);
                let got = ticks[channel.index()].unwrap_or_else(|| panic!("{} {channel:?}", profile.name));
                let want = glove.position_ticks[channel.index()];
                if inside {
                    assert!((got - want).abs() <= 1, "{} {channel:?} at {fraction}: {got} vs {want}", profile.name);
                }
            }
        }
    }
}

#[test]
fn feedback_reports_a_blocked_finger_where_it_stopped() {
    let leap = Profile::builtin("leap").unwrap();
    let mut positions = retarget(&leap, &glove_at([1.0; CHANNEL_COUNT]));
    positions[1] = 0.4; // index MCP-forward stopped by an object at 1/4 of its 1.6 rad travel
    positions[5] = -0.3; // middle beyond its open target: reported at the open stop
    positions[9] = f32::NAN; // ring: a bad reading renders no force
    let ticks = leap.feedback_ticks(&positions);
    let range = GloveChannel::Index.range();
    assert_eq!(ticks[0], Some(range.ticks_at(0.25).round() as i32));
    assert_eq!(ticks[1], Some(range.open_ticks));
    assert_eq!(ticks[2], None);
    assert_eq!(ticks[3], None, "LEAP has no little finger");
    assert_eq!(ticks[4], Some(GloveChannel::ThumbFlexion.range().closed_ticks));
}

#[test]
fn feedback_uses_the_explicit_joint_and_its_interval() {
    let text = "name = \"t\"\n\
        [[joint]]\nname = \"mcp\"\nsource = \"index\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\nclosed_rad = 1.0\n\
        [[joint]]\nname = \"pip\"\nsource = \"index\"\nmin_rad = 0.0\nmax_rad = 1.0\nopen_rad = 0.0\nclosed_rad = 0.5\n\
        from = 0.5\nfeedback = true\n";
    let profile = Profile::from_toml(text, "t").unwrap();
    let range = GloveChannel::Index.range();
    let ticks = profile.feedback_ticks(&[1.0, 0.25]);
    assert_eq!(ticks[0], Some(range.ticks_at(0.75).round() as i32));
    assert_eq!(profile.feedback_ticks(&[1.0, 0.0])[0], Some(range.ticks_at(0.5).round() as i32));
    assert_eq!(&ticks[1..], &[None; ACTUATOR_COUNT - 1]);
}
