//! Tests of `contracts`.

use super::*;
use crate::telemetry::{AgentStats, LatencySummary, StatKind};

fn round_trip<T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug>(value: &T) -> String {
    let json = serde_json::to_string(value).unwrap();
    assert_eq!(&serde_json::from_str::<T>(&json).unwrap(), value, "{json}");
    json
}

fn robot(arm: Option<ArmDescription>) -> RobotDescription {
    RobotDescription {
        agent: "robot".into(),
        rig: "lab".into(),
        hand: "blue-robin".into(),
        joints: 6,
        rate_hz: 200,
        stale_after_ms: 100,
        feedback: true,
        max_velocity_rad_s: 8.0,
        start_mode: Mode::Attached,
        blend_ms: 500,
        arm,
        version: "0.1.0".into(),
    }
}

#[test]
fn every_reply_and_description_round_trips_as_json() {
    let info = HandInfo { profile: "leap".into(), joint_names: vec!["index_mcp".into(), "thumb_ip".into()] };
    assert_eq!(round_trip(&info), r#"{"profile":"leap","joint_names":["index_mcp","thumb_ip"]}"#);
    let edge = EdgeDescription {
        agent: "edge".into(),
        rig: "lab".into(),
        port: "/dev/ttyUSB0".into(),
        baud: 4_000_000,
        feedback_timeout_ms: 100,
        protocol_version: 3,
        version: "0.1.0".into(),
    };
    round_trip(&edge);
    let arm = ArmDescription {
        model: "gen3".into(),
        joints: vec!["j1".into(), "j2".into()],
        ik_rate_hz: 20.0,
        control_rate_hz: 1000.0,
        workspace_min_m: [0.2, -0.4, 0.05],
        workspace_max_m: [0.8, 0.4, 0.7],
        tracker_to_hand: FrameDescription { xyz: [0.0, 0.0, 0.1], rpy: [0.0, 1.5, 0.0] },
        motion_scale: 1.0,
    };
    let with_arm = round_trip(&robot(Some(arm)));
    assert!(with_arm.contains(r#""start_mode":"attached""#) && with_arm.contains(r#""tracker_to_hand":{"xyz""#));
    assert!(round_trip(&robot(None)).contains(r#""arm":null"#));
    let tracker = SimTrackerDescription {
        agent: "tracker".into(),
        source: "sim".into(),
        rate_hz: 100.0,
        center_m: [0.0, 0.0, 1.0],
        amplitude_m: 0.04,
        period_s: 6.0,
        version: "0.1.0".into(),
    };
    round_trip(&tracker);
    let camera = CameraDescription {
        agent: "camera-wrist".into(),
        camera: "wrist".into(),
        source: "v4l2".into(),
        device: "/dev/video0".into(),
        width: 640,
        height: 480,
        fps: 30.0,
        format: "jpeg".into(),
        stamp: "v4l2: ...".into(),
        latency_correction_ns: -12_000_000,
        version: "0.1.0".into(),
    };
    let json = round_trip(&camera);
    assert!(matches!(
        AgentDescription::decode("camera-wrist", json.as_bytes()).unwrap(),
        AgentDescription::Camera(c) if c.latency_correction_ns == -12_000_000
    ));
    assert!(AgentDescription::decode("camera-wrist", br#"{"agent":"camera-wrist"}"#).is_err());
    for (mode, previous) in [(Mode::Teleop, Mode::Attached), (Mode::Hold, Mode::Hold)] {
        round_trip(&ModeReply { mode, previous });
    }
    let replies = [
        EpisodeReply::Stopped {
            episode: 1,
            messages: 900,
            gaps: 2,
            silences: 1,
            duration_s: 1.5,
            file: "e1.mcap".into(),
        },
        EpisodeReply::Started { episode: 2, task: "pick ball".into(), file: "e2.mcap".into() },
        EpisodeReply::Marked { episode: 2, outcome: Outcome::Failure },
        EpisodeReply::Discarded { discarded: 2 },
        EpisodeReply::Quitting { quitting: true },
    ];
    for r in &replies {
        round_trip(r);
    }
    assert_eq!(round_trip(&replies[3]), r#"{"discarded":2}"#);
    assert_eq!(round_trip(&replies[2]), r#"{"episode":2,"outcome":"failure"}"#);
}

#[test]
fn the_json_the_agents_publish_today_decodes() {
    // As edge/src/lib.rs, robot-side/agent/src/lib.rs and edge/src/tracker.rs build it with `json!`.
    let edge = br#"{"agent":"edge","rig":"demo","port":"/tmp/glove","baud":4000000,"feedback_timeout_ms":100,
        "protocol_version":3,"version":"0.1.0"}"#;
    assert!(
        matches!(AgentDescription::decode("edge", edge).unwrap(), AgentDescription::Edge(e) if e.baud == 4_000_000)
    );
    let robot = br#"{"agent":"robot","rig":"demo","hand":"blue-robin","joints":6,"rate_hz":200,
        "stale_after_ms":100,"feedback":true,"max_velocity_rad_s":8.0,"start_mode":"teleop","blend_ms":500,
        "arm":{"model":"gen3","joints":["a","b"],"ik_rate_hz":20.0,"control_rate_hz":1000.0,
        "workspace_min_m":[0.2,-0.4,0.05],"workspace_max_m":[0.8,0.4,0.7],
        "tracker_to_hand":{"xyz":[0.0,0.0,0.0],"rpy":[0.0,0.0,0.0]},"motion_scale":1.0},"version":"0.1.0"}"#;
    let AgentDescription::Robot(r) = AgentDescription::decode("robot", robot).unwrap() else { panic!() };
    assert_eq!((r.start_mode, r.arm.unwrap().model.as_str()), (Mode::Teleop, "gen3"));
    let tracker = br#"{"agent":"tracker","source":"sim","rate_hz":100.0,"center_m":[0.4,0.0,0.3],
        "amplitude_m":0.04,"period_s":6.0,"version":"0.1.0"}"#;
    assert!(matches!(AgentDescription::decode("tracker", tracker).unwrap(), AgentDescription::SimTracker(_)));
    // The VIVE bridge (Python) has its own fields; any other agent's object is kept as it is.
    let vive = br#"{"agent":"tracker","rig":"demo","program":"vive_bridge.py","source":"openvr"}"#;
    assert!(matches!(AgentDescription::decode("tracker", vive).unwrap(), AgentDescription::Other(o) if o.len() == 4));
    // A Rust agent's description that lost a field, or one that is not an object, is an error.
    assert!(AgentDescription::decode("edge", br#"{"agent":"edge","rig":"demo"}"#).is_err());
    assert!(AgentDescription::decode("camera", b"[1, 2]").is_err());
    assert!(serde_json::from_str::<ModeReply>(r#"{"mode":"flying","previous":"hold"}"#).is_err());
    let teleoperation: ModeReply = serde_json::from_str(r#"{"mode":"teleoperation","previous":"hold"}"#).unwrap();
    assert_eq!(teleoperation.mode, Mode::Teleop);
}

#[test]
fn outcomes_parse_by_name() {
    assert_eq!("success".parse(), Ok(Outcome::Success));
    assert_eq!("failure".parse(), Ok(Outcome::Failure));
    assert_eq!("meh".parse::<Outcome>().unwrap_err().to_string(), "outcome \"meh\": expected success or failure");
}

#[test]
fn stats_names_write_and_read_back_and_a_missing_one_is_named() {
    let mut stats = AgentStats::new("edge");
    let counters = EdgeCounters { glove_published: 391, releases: 1, ..Default::default() };
    counters.write_into(&mut stats);
    assert_eq!(stats.counters.len(), EdgeCounters::NAMES.len());
    assert_eq!(stats.counters["glove_published"], 391);
    assert_eq!(EdgeCounters::from_stats(&stats), Ok(counters));
    assert_eq!(counters.to_pairs()[1], ("glove_published".to_owned(), 391));
    let latency = EdgeLatency {
        force_loop: LatencySummary { count: 3, p50_us: 700, p90_us: 800, p99_us: 900, max_us: 950 },
        ..Default::default()
    };
    latency.write_into(&mut stats);
    assert_eq!(EdgeLatency::from_stats(&stats), Ok(latency));

    stats.counters.remove("releases");
    let e = EdgeCounters::from_stats(&stats).unwrap_err();
    assert_eq!((e.agent.as_str(), e.kind, e.name.as_str()), ("edge", StatKind::Counter, "releases"));
    assert_eq!(e.to_string(), "the edge's stats have no counter \"releases\"");
    let e = RobotValues::from_stats(&stats).unwrap_err();
    assert_eq!((e.kind, e.name.as_str()), (StatKind::Value, "max_penetration_ticks"));
    let e = RobotLatency::from_stats(&stats).unwrap_err();
    assert_eq!((e.kind, e.name.as_str()), (StatKind::Latency, "glove_to_hand"));
}

#[test]
fn the_names_are_the_ones_the_agents_write_today() {
    // The counter names of edge/src/lib.rs's counters_list, robot-side/agent/src/{lib,arm}.rs, src/main.rs's
    // simulated glove, recorder/src/lib.rs and edge/src/tracker.rs, as they are written now.
    assert_eq!(EdgeCounters::NAMES[..3], ["glove_frames", "glove_published", "frame_errors"]);
    assert_eq!(EdgeCounters::NAMES.len(), 19);
    assert!(EdgeCounters::NAMES.contains(&"robot_departures"));
    assert_eq!(EdgeCounters::NAMES.last(), Some(&"feedback_stale"));
    assert_eq!(RobotCounters::NAMES[..10].last(), Some(&"joint_faults"));
    assert_eq!(RobotCounters::NAMES[2..4], ["glove_queue_drops", "glove_superseded"]);
    assert_eq!(RobotCounters::NAMES[10..12], ["replay_commands", "replay_ignored"]);
    assert_eq!(ArmCounters::NAMES.len(), 17);
    assert_eq!(ArmCounters::NAMES[14..], ["arm_replay_targets", "arm_replay_ignored", "arm_faults"]);
    assert_eq!(ArmValues::NAMES[4], "arm_tracking_error_mm_p99");
    assert_eq!(SimGloveCounters::NAMES[..2], ["state_frames", "engaged_frames"]);
    assert_eq!(RecorderCounters::NAMES, ["recorded", "dropped", "outside_episodes", "episodes", "gaps", "silences"]);
    assert_eq!(TrackerCounters::NAMES, ["poses", "untracked"]);
}
