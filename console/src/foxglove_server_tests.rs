use std::sync::Mutex;

use dexmouse_protocol::codec::encode_to_vec;
use dexmouse_protocol::net::{GloveSample, Header, NetMessage};
use dexmouse_recorder::control::Command;
use foxglove::{Metadata, Sink, SinkId};

use super::*;

/// A sink that subscribes to every channel and keeps what is logged: (topic, bytes, log time).
struct Collect {
    id: SinkId,
    got: Mutex<Vec<(String, Vec<u8>, u64)>>,
}

impl Sink for Collect {
    fn id(&self) -> SinkId {
        self.id
    }

    fn log(&self, channel: &RawChannel, msg: &[u8], metadata: &Metadata) -> Result<(), foxglove::FoxgloveError> {
        self.got.lock().unwrap().push((channel.topic().to_owned(), msg.to_vec(), metadata.log_time));
        Ok(())
    }
}

fn glove(seq: u64) -> Sample {
    let g = GloveSample { header: Header { seq, stamp_ns: 1_000 + seq }, device_id: 7, state: Default::default() };
    Sample {
        key: "dexmouse/t/glove/state".into(),
        encoding: GloveSample::ENCODING.into(),
        payload: encode_to_vec(&g),
        received_ns: 50_000 + seq,
    }
}

fn bridge() -> (Arc<Context>, Bridge, Arc<BridgeCounters>) {
    let (context, counters) = (Context::new(), Arc::new(BridgeCounters::default()));
    let bridge = Bridge::new(context.clone(), RigKeys::new("t").unwrap(), counters.clone());
    (context, bridge, counters)
}

#[test]
fn samples_become_the_recorders_channels_and_bytes() {
    let (context, mut bridge, counters) = bridge();
    let sink = Arc::new(Collect { id: SinkId::next(), got: Mutex::new(Vec::new()) });
    context.add_sink(sink.clone());
    let sample = glove(3);
    bridge.on_sample(&sample);

    // The channels, schemas and encodings of the recorder's files.
    assert_eq!(bridge.topics(), ["/dexmouse/t/glove/joints", "/dexmouse/t/glove/state"]);
    let state = context.get_channel_by_topic("/dexmouse/t/glove/state").unwrap();
    assert_eq!(state.message_encoding(), "cdr");
    let schema = state.schema().unwrap();
    assert_eq!((schema.name.as_str(), schema.encoding.as_str()), ("dexmouse_msgs/msg/GloveState", "ros2msg"));
    let joints = context.get_channel_by_topic("/dexmouse/t/glove/joints").unwrap();
    assert_eq!(joints.schema().unwrap().name, "sensor_msgs/msg/JointState");

    // The bytes are the translator's, logged at the sample's arrival.
    let expected = Translator::new(RigKeys::new("t").unwrap()).translate(&sample);
    let got = sink.got.lock().unwrap().clone();
    assert_eq!(got.len(), 2);
    for (rec, (topic, bytes, log_time)) in expected.iter().zip(&got) {
        assert_eq!((&rec.topic, &rec.data, *log_time), (topic, bytes, 50_003));
    }
    assert_eq!(counters.forwarded.load(Ordering::Relaxed), 2);

    // Clock estimates go on recorder/clock, as in a file.
    let e = ClockEstimate { offset_ns: -5, rtt_ns: 100, at_ns: 9 };
    bridge.on(Input::Clocks(BTreeMap::from([("robot".to_owned(), e)])));
    let clock = context.get_channel_by_topic("/dexmouse/t/recorder/clock").unwrap();
    assert_eq!(clock.schema().unwrap().name, "dexmouse_msgs/msg/ClockEstimate");
    assert_eq!(sink.got.lock().unwrap().len(), 3);
}

#[test]
fn a_stream_nobody_watches_is_advertised_but_not_translated_again() {
    let (context, mut bridge, counters) = bridge();
    bridge.on_sample(&glove(1));
    // Its channels exist (a client can subscribe to them), nothing was logged ...
    assert!(context.get_channel_by_topic("/dexmouse/t/glove/state").is_some());
    assert_eq!(counters.forwarded.load(Ordering::Relaxed), 0);
    // ... and the next samples are skipped before translation.
    bridge.on_sample(&glove(2));
    bridge.on_sample(&glove(3));
    assert_eq!(counters.unwatched.load(Ordering::Relaxed), 2);
    // Once someone subscribes, they are translated and logged again.
    let sink = Arc::new(Collect { id: SinkId::next(), got: Mutex::new(Vec::new()) });
    context.add_sink(sink.clone());
    bridge.on_sample(&glove(4));
    assert_eq!(sink.got.lock().unwrap().len(), 2);
    assert_eq!(counters.unwatched.load(Ordering::Relaxed), 2);
}

#[test]
fn hand_names_arrive_before_the_hands_joint_states_are_named() {
    let (_context, mut bridge, _) = bridge();
    assert!(!bridge.has_hand_names());
    bridge.on(Input::HandNames(vec!["index".into(), "thumb".into()]));
    assert!(bridge.has_hand_names());
}

#[test]
fn service_requests_are_the_recorders_commands_and_the_robots_modes() {
    let act = |service: &str, json: &str| service_action(service, "t", json.as_bytes());
    assert_eq!(
        act("/dexmouse/t/recorder/episode", r#"{"action":"start","task":"pick"}"#),
        Ok(Action::Episode(Command::Start { task: Some("pick".into()) }))
    );
    assert_eq!(act("/dexmouse/t/recorder/episode", r#"{"action":"stop"}"#), Ok(Action::Episode(Command::Stop)));
    let bad = act("/dexmouse/t/recorder/episode", r#"{"action":"jump"}"#).unwrap_err();
    assert!(bad.contains("not an episode command"), "{bad}");
    assert!(act("/dexmouse/t/recorder/episode", r#"{"action":"quit"}"#).is_err());
    assert_eq!(act("/dexmouse/t/robot/set-mode", r#"{"to":"teleop"}"#), Ok(Action::Mode("teleop".into())));
    assert!(act("/dexmouse/t/robot/set-mode", r#"{"to":"fly"}"#).unwrap_err().contains("expected attached"));
    assert!(act("/dexmouse/t/robot/set-mode", "teleop").is_err());
    assert_eq!(act("/dexmouse/t/robot/stop", "{}"), Ok(Action::Stop));
    assert!(act("/dexmouse/t/robot/fly", "{}").is_err());
}

#[test]
fn every_service_takes_its_example_request() {
    for (name, schema) in SERVICES {
        let request = match name {
            "recorder/episode" => r#"{"action":"toggle"}"#,
            "robot/set-mode" => r#"{"to":"hold"}"#,
            _ => "{}",
        };
        assert!(service_action(&format!("/dexmouse/t/{name}"), "t", request.as_bytes()).is_ok(), "{name}");
        let schema: serde_json::Value = serde_json::from_str(schema).unwrap();
        assert_eq!(schema["type"], "object", "{name}");
    }
}
