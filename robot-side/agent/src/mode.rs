//! The agent's mode (attached, teleoperation, hold): one shared cell, the queryable that switches it, the
//! publication that records it, and the client side of `dexmouse mode`.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use dexmouse_net::clock::AskError;
use dexmouse_net::contracts::ModeReply;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys};
use dexmouse_protocol::net::Mode;

/// Why a mode switch was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ModeError {
    /// Teleoperation was asked of an agent without an arm.
    #[error("this robot agent drives no arm: start it with --arm (or an [arm] in --rig-config) for teleoperation")]
    NoArm,
    /// The request named no mode.
    #[error("unknown mode {0:?}: one of {modes}", modes = Mode::ALL.map(Mode::name).join(", "))]
    Unknown(String),
}

/// The mode, shared by the hand loop, the arm loop and the queryable. Every change bumps a version, so a loop
/// notices a change even when the mode is back where it was by its next cycle (teleop → hold → teleop re-latches
/// the clutch); it acts on the mode at that moment.
#[derive(Debug)]
pub struct ModeCell {
    state: Mutex<(Mode, String)>,
    version: AtomicU64,
    has_arm: bool,
}

impl ModeCell {
    /// Starts in `mode`; `has_arm` says whether teleoperation is possible.
    pub fn new(mode: Mode, has_arm: bool) -> Arc<Self> {
        Arc::new(Self { state: Mutex::new((mode, "start".into())), version: AtomicU64::new(0), has_arm })
    }

    /// The version of the last change, without taking the lock: a loop compares it every cycle and calls
    /// [`ModeCell::get`] only when it moved.
    pub fn version(&self) -> u64 {
        self.version.load(Ordering::Acquire)
    }

    /// The mode and the version of the last change.
    pub fn get(&self) -> (Mode, u64) {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        (s.0, self.version.load(Ordering::Acquire))
    }

    /// The mode, the reason for it and the version.
    pub fn describe(&self) -> (Mode, String, u64) {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        (s.0, s.1.clone(), self.version.load(Ordering::Acquire))
    }

    /// Switches to `mode`; returns the previous mode. Teleoperation needs an arm.
    pub fn set(&self, mode: Mode, reason: &str) -> Result<Mode, ModeError> {
        if mode == Mode::Teleop && !self.has_arm {
            return Err(ModeError::NoArm);
        }
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let previous = s.0;
        if previous != mode {
            *s = (mode, reason.to_owned());
            self.version.fetch_add(1, Ordering::AcqRel);
            tracing::info!("mode: {} -> {} ({reason})", previous.name(), mode.name());
        }
        Ok(previous)
    }
}

/// Why a switch asked with `?why=stop` happened: the emergency stop of `dexmouse stop`.
pub const STOP_REASON: &str = "emergency stop";

/// The reason a request gives for its switch: `?why=stop` is the emergency stop, anything else a request.
fn reason(query: &dexmouse_net::zenoh::query::Query) -> &'static str {
    match query.parameters().get("why") {
        Some("stop") => STOP_REASON,
        _ => "requested",
    }
}

fn parse(query: &dexmouse_net::zenoh::query::Query) -> Result<Option<Mode>, ModeError> {
    let from_payload = query.payload().map(|p| String::from_utf8_lossy(&p.to_bytes()).trim().to_owned());
    let name = match from_payload.filter(|s| !s.is_empty()) {
        Some(s) => Some(s),
        None => query.parameters().get("to").map(str::to_owned),
    };
    match name {
        None => Ok(None),
        Some(n) => Mode::from_name(&n).map(Some).ok_or(ModeError::Unknown(n)),
    }
}

/// Declares the mode switch queryable: `?to=<mode>` (or the mode's name as the payload) switches, no parameter
/// asks, `why=stop` marks the switch as the emergency stop (its reason in `robot/mode`); the answer is a [`ModeReply`] as JSON (`{"mode": ..., "previous": ...}`), or an error reply naming the
/// problem.
pub fn serve(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    cell: Arc<ModeCell>,
) -> Result<dexmouse_net::zenoh::query::Queryable<()>, NetError> {
    let key = keys.mode_control();
    let reply_key = key.clone();
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            let answer = parse(&query).and_then(|want| {
                let (current, _) = cell.get();
                let previous = match want {
                    Some(m) => cell.set(m, reason(&query))?,
                    None => current,
                };
                let (mode, _) = cell.get();
                Ok(ModeReply { mode, previous })
            });
            let _ = match answer {
                // A ModeReply always serializes (two strings).
                Ok(r) => query.reply(reply_key.clone(), serde_json::to_vec(&r).unwrap_or_default()).wait(),
                Err(e) => query.reply_err(e.to_string()).wait(),
            };
        })
        .wait()
        .map_err(|source| NetError::Zenoh { context: format!("declaring {key}"), source })
}

/// Asks the robot agent of `keys`' rig to switch to `mode` (or, with `None`, for its mode); returns its answer.
/// Waits for the robot's presence first (at most `timeout`), so it works from any machine of the rig.
pub fn request(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    mode: Option<Mode>,
    timeout: Duration,
) -> Result<ModeReply, AskError> {
    let payload = mode.map(|m| m.name().as_bytes().to_vec());
    let (agent, selector) = (dexmouse_net::keys::agents::ROBOT, keys.mode_control());
    dexmouse_net::presence::ask_agent(session, keys, agent, &selector, payload, timeout, "robot agent")
}

/// The emergency stop: asks the robot agent of `keys`' rig to hold (arm stopped, hand held, no force feedback,
/// so the edge releases the glove), with [`STOP_REASON`] as the reason. It stays in hold until a mode is asked
/// again ([`request`]).
pub fn stop(session: &dexmouse_net::Session, keys: &RigKeys, timeout: Duration) -> Result<ModeReply, AskError> {
    let (agent, selector) = (dexmouse_net::keys::agents::ROBOT, format!("{}?to=hold;why=stop", keys.mode_control()));
    dexmouse_net::presence::ask_agent(session, keys, agent, &selector, None, timeout, "robot agent")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn switches_report_the_previous_mode_and_teleop_needs_an_arm() {
        let cell = ModeCell::new(Mode::Attached, false);
        assert_eq!(cell.set(Mode::Teleop, "asked"), Err(ModeError::NoArm));
        assert_eq!(cell.get(), (Mode::Attached, 0), "a refused switch changes nothing");
        assert_eq!(cell.set(Mode::Hold, "asked"), Ok(Mode::Attached));
        assert_eq!(cell.describe(), (Mode::Hold, "asked".to_owned(), 1));
        let armed = ModeCell::new(Mode::Attached, true);
        assert_eq!(armed.set(Mode::Teleop, "asked"), Ok(Mode::Attached));
        assert!(ModeError::NoArm.to_string().contains("--arm"));
        assert_eq!(
            ModeError::Unknown("flying".into()).to_string(),
            "unknown mode \"flying\": one of attached, teleop, hold, replay"
        );
    }
}
