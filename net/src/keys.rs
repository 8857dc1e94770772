//! Key expressions, defined once. Every stream of a rig lives under `dexmouse/<rig>/`.
//!
//! | key | type | from |
//! |---|---|---|
//! | `dexmouse/<rig>/glove/state` | `GloveSample` | edge, at the glove's rate |
//! | `dexmouse/<rig>/glove/feedback` | `FeedbackCommand` | robot, one per glove frame |
//! | `dexmouse/<rig>/hand/command` | `HandCommand` | robot, one per glove frame |
//! | `dexmouse/<rig>/hand/state` | `HandState` | robot, at its loop rate |
//! | `dexmouse/<rig>/health/<agent>` | `Health` | every agent, once a second |
//! | `dexmouse/<rig>/clock/<agent>` | queryable: `ClockRequest` → `ClockReply` | every agent |

use crate::NetError;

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

    /// The clock probe queryable of `agent`.
    pub fn clock(&self, agent: &str) -> String {
        self.key(&format!("clock/{agent}"))
    }

    /// Everything of this rig.
    pub fn all(&self) -> String {
        self.key("**")
    }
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
        for bad in ["", "a/b", "a*", "with space", "x?y"] {
            assert!(RigKeys::new(bad).is_err(), "{bad:?}");
        }
    }
}
