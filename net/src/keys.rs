//! Key expressions, defined once. Every stream of a rig lives under `dexmouse/<rig>/`.
//!
//! | key | type | from |
//! |---|---|---|
//! | `dexmouse/<rig>/glove/state` | `GloveSample` | edge, at the glove's rate |
//! | `dexmouse/<rig>/glove/feedback` | `FeedbackCommand` | robot, one per glove frame |
//! | `dexmouse/<rig>/hand/command` | `HandCommand` | robot, one per glove frame |
//! | `dexmouse/<rig>/hand/state` | `HandState` | robot, at its loop rate |
//! | `dexmouse/<rig>/wrist/pose` | `WristPose` | tracker (`dexmouse sim-tracker`, or the VIVE bridge) |
//! | `dexmouse/<rig>/arm/state` | `ArmState` | robot, at its state rate (100 Hz) |
//! | `dexmouse/<rig>/replay/command` | `ReplayCommand` | `dexmouse replay` (from the edge's or the console's machine) |
//! | `dexmouse/<rig>/robot/mode` | `RobotMode` | robot, on change and once a second |
//! | `dexmouse/<rig>/robot/set-mode` | queryable: `?to=attached\|teleop\|hold` → JSON | robot |
//! | `dexmouse/<rig>/camera/<name>` | `CameraFrame` | the camera's agent `camera-<name>` (`dexmouse camera`, `dexmouse sim-camera`) |
//! | `dexmouse/<rig>/health/<agent>` | `Health` | every agent, once a second |
//! | `dexmouse/<rig>/presence/<agent>` | liveliness token, held while the agent is up | every agent |
//! | `dexmouse/<rig>/clock/<agent>` | queryable: `ClockRequest` → `ClockReply` | every agent |
//! | `dexmouse/<rig>/config/<agent>` | queryable: the agent's configuration as JSON | every agent |
//! | `dexmouse/<rig>/hand/info` | queryable: the hand's profile and joint names as JSON | robot |
//! | `dexmouse/<rig>/recorder/episode` | queryable: episode control (`?action=start;task=…`) | recorder |
//! | `dexmouse/<rig>/recorder/status` | `RecorderStatus` as JSON | recorder, once a second and on every change |

use crate::NetError;

/// The agents' names: in their keys (`health/<agent>`, `presence/<agent>`, ...), reports and stats files.
pub mod agents {
    /// The edge agent (the glove's serial port).
    pub const EDGE: &str = "edge";
    /// The robot agent (hand, arm, modes).
    pub const ROBOT: &str = "robot";
    /// The recorder.
    pub const RECORDER: &str = "recorder";
    /// The wrist tracker (simulated, or the VIVE bridge).
    pub const TRACKER: &str = "tracker";
}

/// The root of every DEX-Mouse key.
pub const ROOT: &str = "dexmouse";

/// The keys of one rig.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RigKeys {
    rig: String,
}

impl RigKeys {
    /// The keys of rig `rig`; the name must be non-empty and use only letters, digits, `-` and `_`.
    pub fn new(rig: &str) -> Result<Self, NetError> {
        let valid = !rig.is_empty() && rig.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
        if valid { Ok(Self { rig: rig.to_owned() }) } else { Err(NetError::RigName(rig.to_owned())) }
    }

    /// The rig's name.
    pub fn rig(&self) -> &str {
        &self.rig
    }

    fn key(&self, stream: &str) -> String {
        format!("{ROOT}/{}/{stream}", self.rig)
    }

    /// Glove state, published by the edge.
    pub fn glove_state(&self) -> String {
        self.key("glove/state")
    }

    /// Force feedback for the glove, published by the robot agent.
    pub fn glove_feedback(&self) -> String {
        self.key("glove/feedback")
    }

    /// Hand joint targets, published by the robot agent.
    pub fn hand_command(&self) -> String {
        self.key("hand/command")
    }

    /// Measured hand state, published by the robot agent.
    pub fn hand_state(&self) -> String {
        self.key("hand/state")
    }

    /// The health report of `agent`.
    pub fn health(&self, agent: &str) -> String {
        self.key(&format!("health/{agent}"))
    }

    /// The liveliness token of `agent`, held while it is up (see [`crate::presence`]).
    pub fn presence(&self, agent: &str) -> String {
        self.key(&format!("presence/{agent}"))
    }

    /// The clock probe queryable of `agent`.
    pub fn clock(&self, agent: &str) -> String {
        self.key(&format!("clock/{agent}"))
    }

    /// The configuration queryable of `agent`.
    pub fn config(&self, agent: &str) -> String {
        self.key(&format!("config/{agent}"))
    }

    /// The hand's description (profile, joint names), a queryable of the robot agent.
    pub fn hand_info(&self) -> String {
        self.key("hand/info")
    }

    /// The recorder's episode control queryable.
    pub fn episode_control(&self) -> String {
        self.key("recorder/episode")
    }

    /// The recorder's status (`recorder_status::RecorderStatus`, JSON).
    pub fn recorder_status(&self) -> String {
        self.key("recorder/status")
    }

    /// The recorder's own channel of clock estimates (a topic in recordings, not published).
    pub fn recorder_clock(&self) -> String {
        self.key("recorder/clock")
    }

    /// The wrist pose.
    pub fn wrist_pose(&self) -> String {
        self.key("wrist/pose")
    }

    /// The arm's state, published by the robot agent.
    pub fn arm_state(&self) -> String {
        self.key("arm/state")
    }

    /// Recorded hand commands sent back by `dexmouse replay`.
    pub fn replay_command(&self) -> String {
        self.key("replay/command")
    }

    /// The robot agent's mode, published on change and once a second.
    pub fn robot_mode(&self) -> String {
        self.key("robot/mode")
    }

    /// The robot agent's mode switch, a queryable (`?to=attached|teleop|hold`; no parameter: the current mode).
    pub fn mode_control(&self) -> String {
        self.key("robot/set-mode")
    }

    /// Camera `name`'s frames.
    pub fn camera(&self, name: &str) -> String {
        self.key(&format!("camera/{name}"))
    }

    /// The stream part of one of this rig's keys (`glove/state` for `dexmouse/<rig>/glove/state`).
    pub fn stream<'k>(&self, key: &'k str) -> Option<&'k str> {
        key.strip_prefix(ROOT)?.strip_prefix('/')?.strip_prefix(self.rig.as_str())?.strip_prefix('/')
    }

    /// Everything of this rig.
    pub fn all(&self) -> String {
        self.key("**")
    }
}

/// Which agent publishes `stream` (whose clock its stamps are on), for the streams this stack defines. A camera's
/// frames come from its own agent, [`camera_agent`] (`camera/wrist` from `camera-wrist`).
pub fn publisher_of(stream: &str) -> Option<std::borrow::Cow<'_, str>> {
    use std::borrow::Cow;
    match stream {
        "glove/state" => Some(Cow::Borrowed("edge")),
        "wrist/pose" => Some(Cow::Borrowed("tracker")),
        s if s.starts_with("camera/") => {
            let name = s["camera/".len()..].split('/').next().filter(|n| !n.is_empty())?;
            Some(Cow::Owned(camera_agent(name)))
        }
        "glove/feedback" | "hand/command" | "hand/state" | "arm/state" | "robot/mode" => Some(Cow::Borrowed("robot")),
        _ => stream.strip_prefix("health/").map(Cow::Borrowed),
    }
}

/// The agent's name of camera `name` (its health, clock, config and presence keys): `camera-<name>`, which the
/// rig's access policy gives the camera role.
pub fn camera_agent(name: &str) -> String {
    format!("camera-{name}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_the_rig() {
        let k = RigKeys::new("lab-1").unwrap();
        assert_eq!(k.glove_state(), "dexmouse/lab-1/glove/state");
        assert_eq!(k.health("edge"), "dexmouse/lab-1/health/edge");
        assert_eq!(k.all(), "dexmouse/lab-1/**");
        assert_eq!(k.stream("dexmouse/lab-1/hand/state"), Some("hand/state"));
        assert_eq!(k.stream("dexmouse/lab-2/hand/state"), None);
        assert_eq!(publisher_of("glove/state").as_deref(), Some("edge"));
        assert_eq!(publisher_of("health/recorder").as_deref(), Some("recorder"));
        assert_eq!(publisher_of("camera/left").as_deref(), Some("camera-left"));
        assert_eq!(publisher_of("camera/").as_deref(), None);
        assert_eq!(publisher_of("other/stream"), None);
        for bad in ["", "a/b", "a*", "with space", "x?y"] {
            assert!(RigKeys::new(bad).is_err(), "{bad:?}");
        }
    }
}
