//! Tests of `demo`.

use super::*;
use clap::Parser;
use dexmouse_net::contracts::{
    ArmCounters, ArmValues, CameraCounters, EdgeCounters, EdgeLatency, RECORDING_NOTE, RecorderCounters, RobotCounters,
    RobotLatency, RobotValues, SimGloveCounters,
};

#[derive(Parser)]
struct Cli {
    #[command(flatten)]
    demo: DemoArgs,
}

fn args(mode: &str) -> DemoArgs {
    Cli::parse_from(["demo", "--mode", mode]).demo
}

/// Stats with every entry the demo reads, as the agents write them.
fn complete(teleop: bool) -> BTreeMap<&'static str, AgentStats> {
    let mut edge = AgentStats::new("edge");
    EdgeCounters { glove_published: 392, feedback_written: 390, ..Default::default() }.write_into(&mut edge);
    EdgeLatency::default().write_into(&mut edge);
    let mut robot = AgentStats::new("robot");
    RobotCounters { hand_commands: 392, ..Default::default() }.write_into(&mut robot);
    RobotLatency::default().write_into(&mut robot);
    RobotValues { max_penetration_ticks: 12.0 }.write_into(&mut robot);
    if teleop {
        ArmCounters { ik_solves: 200, ..Default::default() }.write_into(&mut robot);
        ArmValues { arm_tracking_error_mm_p99: 4.5, ..Default::default() }.write_into(&mut robot);
    }
    let mut glove = AgentStats::new("sim-glove");
    SimGloveCounters { state_frames: 400, ..Default::default() }.write_into(&mut glove);
    let mut recorder = AgentStats::new("recorder");
    RecorderCounters::default().write_into(&mut recorder);
    recorder.notes.insert(RECORDING_NOTE.into(), "recordings/episode-000001.mcap".into());
    let mut camera = AgentStats::new(CAMERA_AGENT);
    CameraCounters { frames: 120, ..Default::default() }.write_into(&mut camera);
    BTreeMap::from([
        ("edge", edge),
        ("robot", robot),
        ("sim-glove", glove),
        ("recorder", recorder),
        (CAMERA_AGENT, camera),
    ])
}

#[test]
fn the_summary_reads_every_agents_stats() {
    let s = summary_from_stats(&args("attached"), &complete(false)).unwrap();
    assert_eq!((s.glove_sent_frames, s.glove_frames, s.hand_commands), (400, 392, 392));
    assert_eq!((s.feedback_written, s.max_penetration_ticks), (390, 12.0));
    assert_eq!(s.recording, "recordings/episode-000001.mcap");
    assert_eq!(s.ik_solves, None, "no arm in attached mode");
    assert_eq!((s.camera_frames, s.camera_device_drops), (Some(120), Some(0)));
    let s = summary_from_stats(&args("teleop"), &complete(true)).unwrap();
    assert_eq!((s.ik_solves, s.arm_tracking_error_mm_p99), (Some(200), Some(4.5)));
}

#[test]
fn a_missing_counter_value_or_latency_fails_the_summary_naming_the_agent_and_the_entry() {
    let mut stats = complete(false);
    stats.get_mut("robot").unwrap().counters.remove("hand_commands");
    let e = summary_from_stats(&args("attached"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the robot's stats have no counter \"hand_commands\"");

    let mut stats = complete(false);
    stats.get_mut("edge").unwrap().latency.remove("feedback_to_port");
    let e = summary_from_stats(&args("attached"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the edge's stats have no latency \"feedback_to_port\"");

    let mut stats = complete(false);
    stats.get_mut("recorder").unwrap().notes.clear();
    let e = summary_from_stats(&args("attached"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the recorder's stats have no note \"recording\"");

    // Teleop needs the arm's entries.
    let e = summary_from_stats(&args("teleop"), &complete(false)).unwrap_err();
    assert_eq!(e.to_string(), "the robot's stats have no counter \"arm_cycles\"");
    let mut stats = complete(true);
    stats.get_mut("robot").unwrap().values.remove("ik_solve_us_p99");
    let e = summary_from_stats(&args("teleop"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the robot's stats have no value \"ik_solve_us_p99\"");

    let mut stats = complete(false);
    stats.remove("sim-glove");
    let e = summary_from_stats(&args("attached"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the demo has no stats from the sim-glove");

    // The camera's, unless the demo ran without one.
    let mut stats = complete(false);
    stats.remove(CAMERA_AGENT);
    let e = summary_from_stats(&args("attached"), &stats).unwrap_err();
    assert_eq!(e.to_string(), "the demo has no stats from the camera-wrist");
    let no_camera = Cli::parse_from(["demo", "--no-camera"]).demo;
    assert_eq!(summary_from_stats(&no_camera, &stats).unwrap().camera_frames, None);
}
