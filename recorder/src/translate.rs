//! From what arrives over Zenoh to what is recorded: DEX-Mouse messages become ROS 2 messages (CDR, with ros2msg
//! schemas), so every MCAP tool reads them; anything else is recorded raw with the encoding it carried.
//!
//! | key | channel(s) | schema |
//! |---|---|---|
//! | `glove/state` | `glove/state`, and `glove/joints` | `dexmouse_msgs/msg/GloveState`, `sensor_msgs/msg/JointState` |
//! | `glove/feedback` | `glove/feedback` | `dexmouse_msgs/msg/ForceFeedback` |
//! | `hand/state`, `hand/command` | the same | `sensor_msgs/msg/JointState` (the profile's joint names) |
//! | `hand/state` of a hand that senses force | also `hand/force` | `sensor_msgs/msg/JointState`, effort = force in N |
//! | `wrist/pose` | the same | `geometry_msgs/msg/PoseStamped` |
//! | `camera/<name>` | the same, and `camera/<name>/timing` | `sensor_msgs/msg/CompressedImage`, `dexmouse_msgs/msg/CameraFrameTiming` |
//! | `arm/state` | `arm/state`, `arm/command` and `arm/tip` | `sensor_msgs/msg/JointState` (measured, commanded), `geometry_msgs/msg/PoseStamped` |
//! | `robot/mode` | the same | `dexmouse_msgs/msg/RobotMode` |
//! | `health/<agent>` | the same | `dexmouse_msgs/msg/Health` |
//! | JSON (`application/json`), e.g. `recorder/status` | the same, raw | none; message encoding `json` |
//! | anything else | the same, raw | none; the sample's encoding as message encoding |
//!
//! The recorder's clock estimates ([`Translator::clock_estimate`]) go on `recorder/clock`
//! (`dexmouse_msgs/msg/ClockEstimate`). The console's Foxglove server translates with the same [`Translator`], so
//! live topics, schemas and bytes are those of the files.

use dexmouse_net::RigKeys;
use dexmouse_net::clock::ClockEstimate;
use dexmouse_net::keys::publisher_of;
use dexmouse_protocol::codec::decode;
use dexmouse_protocol::net::{
    ArmState, CameraFrame, FeedbackCommand, GloveSample, HandCommand, HandState, Health, NetMessage, RobotMode,
    WristPose,
};

use crate::dexmouse_msgs;
use crate::ros2::{self, Ros2Schema};
use crate::writer::Sample;

/// A schema as MCAP stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SchemaRef {
    /// The type's name.
    pub name: &'static str,
    /// The schema encoding (`ros2msg`).
    pub encoding: &'static str,
    /// The schema's text.
    pub text: &'static str,
}

impl From<Ros2Schema> for SchemaRef {
    fn from(s: Ros2Schema) -> Self {
        Self { name: s.name, encoding: ros2::SCHEMA_ENCODING, text: s.text }
    }
}

impl From<&'static dexmouse_msgs::OwnedSchema> for SchemaRef {
    fn from(s: &'static dexmouse_msgs::OwnedSchema) -> Self {
        Self { name: s.name, encoding: ros2::SCHEMA_ENCODING, text: s.text.as_str() }
    }
}

/// One message to record.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    /// The MCAP topic: `/` and the key (or a derived stream).
    pub topic: String,
    /// Its schema, for known types.
    pub schema: Option<SchemaRef>,
    /// The message encoding (`cdr`, or the raw sample's encoding).
    pub message_encoding: String,
    /// The encoded message.
    pub data: Vec<u8>,
    /// The source's sequence number, for DEX-Mouse messages.
    pub seq: Option<u64>,
    /// The source's capture stamp (on its own clock), for DEX-Mouse messages.
    pub stamp_ns: Option<u64>,
    /// The agent whose clock `stamp_ns` is on, where known.
    pub source: Option<String>,
}

/// Translates samples of one rig.
pub struct Translator {
    keys: RigKeys,
    hand_names: Vec<String>,
}

impl Translator {
    /// A translator for `keys`' rig.
    pub fn new(keys: RigKeys) -> Self {
        Self { keys, hand_names: Vec::new() }
    }

    /// The hand's joint names (from the robot's `hand/info`), for hand JointStates.
    pub fn set_hand_names(&mut self, names: Vec<String>) {
        self.hand_names = names;
    }

    /// The hand's joint names, if known.
    pub fn hand_names(&self) -> &[String] {
        &self.hand_names
    }

    /// True once the hand's joint names are known.
    pub fn has_hand_names(&self) -> bool {
        !self.hand_names.is_empty()
    }

    fn names(&self, n: usize) -> Vec<String> {
        if self.hand_names.len() == n {
            self.hand_names.clone()
        } else {
            (0..n).map(|i| format!("joint_{i}")).collect()
        }
    }

    /// The record of one clock estimate of `agent` (on the recorder's, or the console's, clock), on
    /// `recorder/clock`.
    pub fn clock_estimate(&self, agent: &str, e: &ClockEstimate) -> Record {
        Record {
            topic: format!("/{}", self.keys.recorder_clock()),
            schema: Some(SchemaRef::from(&dexmouse_msgs::CLOCK_ESTIMATE)),
            message_encoding: ros2::MESSAGE_ENCODING.to_owned(),
            data: dexmouse_msgs::clock_estimate(agent, e),
            seq: None,
            stamp_ns: Some(e.at_ns),
            source: None,
        }
    }

    /// The records for one sample.
    pub fn translate(&self, s: &Sample) -> Vec<Record> {
        let stream = self.keys.stream(&s.key);
        let source = stream.and_then(publisher_of).map(std::borrow::Cow::into_owned);
        let type_name =
            s.encoding.strip_prefix(dexmouse_protocol::net::ENCODING_PREFIX).and_then(|rest| rest.strip_prefix(';'));
        let topic = format!("/{}", s.key);
        let ros = |schema: SchemaRef, data: Vec<u8>, header: dexmouse_protocol::net::Header, topic: String| Record {
            topic,
            schema: Some(schema),
            message_encoding: ros2::MESSAGE_ENCODING.to_owned(),
            data,
            seq: Some(header.seq),
            stamp_ns: Some(header.stamp_ns),
            source: source.clone(),
        };
        let known = match type_name {
            Some(GloveSample::TYPE_NAME) => decode::<GloveSample>(&s.payload).ok().map(|g| {
                let joints =
                    topic.strip_suffix("/state").map_or_else(|| format!("{topic}/joints"), |t| format!("{t}/joints"));
                vec![
                    ros(ros2::GLOVE_STATE.into(), ros2::glove_state(&g), g.header, topic.clone()),
                    ros(ros2::JOINT_STATE.into(), ros2::glove_joint_state(&g), g.header, joints),
                ]
            }),
            Some(FeedbackCommand::TYPE_NAME) => decode::<FeedbackCommand>(&s.payload)
                .ok()
                .map(|f| vec![ros(ros2::FORCE_FEEDBACK.into(), ros2::force_feedback(&f), f.header, topic.clone())]),
            Some(HandState::TYPE_NAME) => decode::<HandState>(&s.payload).ok().map(|h| {
                let names = self.names(h.positions_rad.len());
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                let mut out =
                    vec![ros(ros2::JOINT_STATE.into(), ros2::hand_joint_state(&h, &names), h.header, topic.clone())];
                if !h.forces_n.is_empty() {
                    let force_topic =
                        topic.strip_suffix("/state").map_or_else(|| format!("{topic}/force"), |t| format!("{t}/force"));
                    out.push(ros(
                        ros2::JOINT_STATE.into(),
                        ros2::hand_force_joint_state(&h, &names),
                        h.header,
                        force_topic,
                    ));
                }
                out
            }),
            Some(HandCommand::TYPE_NAME) => decode::<HandCommand>(&s.payload).ok().map(|c| {
                let names = self.names(c.targets_rad.len());
                let names: Vec<&str> = names.iter().map(String::as_str).collect();
                vec![ros(ros2::JOINT_STATE.into(), ros2::hand_command_joint_state(&c, &names), c.header, topic.clone())]
            }),
            Some(WristPose::TYPE_NAME) => decode::<WristPose>(&s.payload).ok().map(|p| {
                let data = ros2::pose_stamped(&p.header, &p.frame_id, p.position_m, p.orientation_xyzw);
                vec![ros(ros2::POSE_STAMPED.into(), data, p.header, topic.clone())]
            }),
            Some(CameraFrame::TYPE_NAME) => decode::<CameraFrame>(&s.payload).ok().map(|f| {
                let data = ros2::compressed_image(&f.header, &f.camera, &f.format, &f.data);
                let timing = crate::dexmouse_msgs::camera_frame_timing(&f);
                vec![
                    ros(ros2::COMPRESSED_IMAGE.into(), data, f.header, topic.clone()),
                    ros(
                        SchemaRef::from(&crate::dexmouse_msgs::CAMERA_FRAME_TIMING),
                        timing,
                        f.header,
                        format!("{topic}/timing"),
                    ),
                ]
            }),
            Some(ArmState::TYPE_NAME) => decode::<ArmState>(&s.payload).ok().map(|a| {
                let names: Vec<&str> = a.joint_names.iter().map(String::as_str).collect();
                let base = format!("{}_base", a.arm);
                let prefix = topic.strip_suffix("/state").unwrap_or(&topic).to_owned();
                let measured = ros2::joint_state(&a.header, &base, &names, &a.positions_rad, &a.velocities_rad_s, &[]);
                let commanded = ros2::joint_state(&a.header, &base, &names, &a.commanded_rad, &[], &[]);
                let tip = ros2::pose_stamped(&a.header, &base, a.tip_position_m, a.tip_orientation_xyzw);
                vec![
                    ros(ros2::JOINT_STATE.into(), measured, a.header, topic.clone()),
                    ros(ros2::JOINT_STATE.into(), commanded, a.header, format!("{prefix}/command")),
                    ros(ros2::POSE_STAMPED.into(), tip, a.header, format!("{prefix}/tip")),
                ]
            }),
            Some(RobotMode::TYPE_NAME) => decode::<RobotMode>(&s.payload).ok().map(|m| {
                vec![ros((&dexmouse_msgs::ROBOT_MODE).into(), dexmouse_msgs::robot_mode(&m), m.header, topic.clone())]
            }),
            Some(Health::TYPE_NAME) => decode::<Health>(&s.payload).ok().map(|h| {
                vec![ros((&dexmouse_msgs::HEALTH).into(), dexmouse_msgs::health(&h), h.header, topic.clone())]
            }),
            _ => None,
        };
        known.unwrap_or_else(|| {
            vec![Record {
                topic,
                schema: None,
                message_encoding: raw_encoding(&s.encoding).to_owned(),
                data: s.payload.clone(),
                seq: None,
                stamp_ns: None,
                source: None,
            }]
        })
    }
}

/// The MCAP message encoding of a raw sample's Zenoh encoding: JSON is MCAP's well-known `json` (which Foxglove
/// and every MCAP tool decode); anything else stays as the sample said.
pub fn raw_encoding(zenoh_encoding: &str) -> &str {
    let media = zenoh_encoding.split(';').next().unwrap_or_default();
    if media == "application/json" { "json" } else { zenoh_encoding }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_samples_are_recorded_as_mcaps_json_and_other_raw_samples_keep_their_encoding() {
        let keys = RigKeys::new("t").unwrap();
        let t = Translator::new(keys.clone());
        let sample = |key: String, encoding: &str| Sample {
            key,
            encoding: encoding.to_owned(),
            payload: br#"{"seq":1}"#.to_vec(),
            received_ns: 5,
        };
        let status = t.translate(&sample(keys.recorder_status(), "application/json"));
        assert_eq!(status.len(), 1);
        assert_eq!(
            (status[0].topic.as_str(), status[0].message_encoding.as_str()),
            ("/dexmouse/t/recorder/status", "json")
        );
        assert_eq!((status[0].schema, status[0].seq, &status[0].data[..]), (None, None, &br#"{"seq":1}"#[..]));
        assert_eq!(t.translate(&sample(keys.recorder_status(), "application/json;x"))[0].message_encoding, "json");
        assert_eq!(t.translate(&sample("dexmouse/t/x".to_owned(), "text/plain"))[0].message_encoding, "text/plain");
        assert_eq!(raw_encoding("zenoh/bytes"), "zenoh/bytes");
    }
}
