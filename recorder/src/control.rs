//! Episode control: from any peer through the recorder's queryable, from `dexmouse episode`, and from single keys
//! in the recorder's terminal (local or over SSH).
//!
//! A query on `dexmouse/<rig>/recorder/episode` carries its command as JSON in the payload
//! (`{"action": "start", "task": "pick ball"}`) or as selector parameters (`?action=stop`); the recorder answers with
//! an [`EpisodeReply`] as JSON (`{"episode": 3, "task": ..., "file": ...}`) once the command has been carried out,
//! or with an error reply saying why not ([`ControlError`]).

use std::path::Path;
use std::sync::mpsc::Sender;
use std::time::Duration;

use dexmouse_net::clock::AskError;
pub use dexmouse_net::contracts::EpisodeReply;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys};
use serde::{Deserialize, Serialize};

use crate::RecorderError;
use crate::episode::Outcome;

/// Why an episode command was not carried out.
#[derive(Debug, thiserror::Error)]
pub enum ControlError {
    /// The query's payload is not an episode command.
    #[error("bad episode command: {0}")]
    BadCommand(#[source] serde_json::Error),
    /// The query has neither a payload nor an `action` parameter.
    #[error("an episode command needs an action")]
    NoAction,
    /// Start while an episode is recording.
    #[error("episode {0} is already recording")]
    AlreadyRecording(u64),
    /// Stop while no episode is recording.
    #[error("no episode is recording")]
    NotRecording,
    /// Discard with neither a current nor a finished episode.
    #[error("no episode to discard")]
    NothingToDiscard,
    /// Mark with neither a current nor a finished episode.
    #[error("no episode to mark")]
    NothingToMark,
    /// Writing the episode or the index failed.
    #[error(transparent)]
    Recorder(#[from] RecorderError),
}

impl ControlError {
    /// As the recorder's error, for a command the recorder gives itself (the first episode, the last one at
    /// shutdown): a write failure as it is, any other reason as an error about the dataset folder `dir`.
    pub fn into_recorder_error(self, dir: &Path) -> RecorderError {
        match self {
            ControlError::Recorder(e) => e,
            other => RecorderError::Io { path: dir.display().to_string(), reason: other.to_string() },
        }
    }
}

/// What the recorder is asked to do.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "action", rename_all = "lowercase")]
pub enum Command {
    /// Start an episode (with a task label; default: the recorder's).
    Start {
        /// The task.
        #[serde(default)]
        task: Option<String>,
    },
    /// Finish the current episode and index it.
    Stop,
    /// Throw away the current episode, or else the last finished one.
    Discard,
    /// Mark the outcome of the current episode, or else of the last finished one.
    Mark {
        /// Success or failure.
        outcome: Outcome,
    },
    /// Throw away the current (or last) episode and start it again with the same task.
    Rerecord,
    /// Start if idle, stop if recording (the terminal's space bar).
    Toggle,
    /// Finish and quit the recorder.
    Quit,
}

/// A command and where its answer goes.
pub struct Request {
    /// The command.
    pub command: Command,
    /// The query to answer, for commands from the network.
    pub query: Option<dexmouse_net::zenoh::query::Query>,
}

impl Request {
    /// Answers the request: the reply as JSON on success, the reason on failure (logged for terminal commands).
    pub fn answer(self, result: Result<EpisodeReply, ControlError>) {
        // An EpisodeReply always serializes (numbers and strings).
        let json = |r: &EpisodeReply| serde_json::to_string(r).unwrap_or_default();
        match (self.query, result) {
            (Some(q), Ok(r)) => {
                let _ = q.reply(q.key_expr().clone(), json(&r)).wait();
            }
            (Some(q), Err(e)) => {
                let _ = q.reply_err(e.to_string()).wait();
            }
            (None, Ok(r)) => tracing::info!("{}", json(&r)),
            (None, Err(e)) => tracing::warn!("{e}"),
        }
    }
}

fn parse(query: &dexmouse_net::zenoh::query::Query) -> Result<Command, ControlError> {
    let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
    let params = query.parameters();
    parse_command(&payload, |name| params.get(name))
}

/// The command in a query's `payload` (JSON), or else in its selector parameters (`param(name)`).
fn parse_command<'a>(payload: &[u8], param: impl Fn(&str) -> Option<&'a str>) -> Result<Command, ControlError> {
    if !payload.is_empty() {
        return serde_json::from_slice(payload).map_err(ControlError::BadCommand);
    }
    let action = param("action").ok_or(ControlError::NoAction)?;
    // The parameters as the command's JSON object, so both forms are read by the same serde definition.
    let mut object = serde_json::Map::new();
    object.insert("action".into(), action.into());
    for name in ["task", "outcome"] {
        if let Some(v) = param(name) {
            object.insert(name.into(), v.into());
        }
    }
    serde_json::from_value(object.into()).map_err(ControlError::BadCommand)
}

/// Declares the episode control queryable; commands go to `tx`.
pub fn serve(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    tx: Sender<Request>,
) -> Result<dexmouse_net::zenoh::query::Queryable<()>, NetError> {
    let key = keys.episode_control();
    session
        .declare_queryable(key.clone())
        .callback(move |query| match parse(&query) {
            Ok(command) => {
                let _ = tx.send(Request { command, query: Some(query) });
            }
            Err(e) => {
                let _ = query.reply_err(e.to_string()).wait();
            }
        })
        .wait()
        .map_err(|source| NetError::Zenoh { context: format!("declaring {key}"), source })
}

/// Sends `command` to the recorder of `keys`' rig and returns its answer.
pub fn send(
    session: &dexmouse_net::Session,
    keys: &RigKeys,
    command: &Command,
    timeout: Duration,
) -> Result<EpisodeReply, AskError> {
    // A Command always serializes (a tag and strings).
    let payload = serde_json::to_vec(command).unwrap_or_default();
    let (agent, selector) = (dexmouse_net::keys::agents::RECORDER, keys.episode_control());
    dexmouse_net::presence::ask_agent(session, keys, agent, &selector, Some(payload), timeout, "recorder")
}

/// Single-key control in the recorder's terminal (raw mode while it lives, restored on drop).
pub mod keyboard {
    use std::io::Read;
    use std::os::fd::AsFd;
    use std::sync::mpsc::Sender;

    use nix::sys::termios::{self, SetArg, Termios};

    use super::{Command, Request};
    use crate::episode::Outcome;

    /// The keys, for the help line.
    pub const HELP: &str = "keys: space start/stop · → stop · ← re-record · s success · f failure · d discard · q quit";

    /// Restores the terminal when dropped.
    pub struct Keyboard {
        saved: Termios,
    }

    impl Drop for Keyboard {
        fn drop(&mut self) {
            let _ = termios::tcsetattr(std::io::stdin().as_fd(), SetArg::TCSANOW, &self.saved);
        }
    }

    /// Starts reading single keys from the terminal, if standard input is one; `None` otherwise.
    pub fn start(tx: Sender<Request>) -> Option<Keyboard> {
        let stdin = std::io::stdin();
        let saved = termios::tcgetattr(stdin.as_fd()).ok()?;
        let mut raw = saved.clone();
        // Keys arrive one at a time, unechoed; output processing stays on so log lines still end properly.
        raw.local_flags.remove(termios::LocalFlags::ICANON | termios::LocalFlags::ECHO);
        termios::tcsetattr(stdin.as_fd(), SetArg::TCSANOW, &raw).ok()?;
        std::thread::spawn(move || {
            let mut stdin = std::io::stdin();
            let mut buf = [0u8; 8];
            while let Ok(n) = stdin.read(&mut buf) {
                if n == 0 {
                    break;
                }
                let command = match &buf[..n] {
                    b" " => Command::Toggle,
                    [0x1B, b'[', b'C'] => Command::Stop,
                    [0x1B, b'[', b'D'] | b"r" => Command::Rerecord,
                    b"s" => Command::Mark { outcome: Outcome::Success },
                    b"f" => Command::Mark { outcome: Outcome::Failure },
                    b"d" => Command::Discard,
                    b"q" | [0x1B] => Command::Quit,
                    _ => continue,
                };
                if tx.send(Request { command, query: None }).is_err() {
                    break;
                }
            }
        });
        Some(Keyboard { saved })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_come_as_json_or_as_selector_parameters() {
        let none = |_: &str| None;
        let json = br#"{"action": "start", "task": "pick ball"}"#;
        assert_eq!(parse_command(json, none).unwrap(), Command::Start { task: Some("pick ball".into()) });
        let params = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| pairs.iter().find(|(k, _)| *k == name).map(|(_, v)| *v)
        };
        assert_eq!(parse_command(b"", params(&[("action", "stop")])).unwrap(), Command::Stop);
        assert_eq!(parse_command(b"", params(&[("action", "start")])).unwrap(), Command::Start { task: None });
        assert_eq!(
            parse_command(b"", params(&[("action", "mark"), ("outcome", "success")])).unwrap(),
            Command::Mark { outcome: Outcome::Success }
        );
        assert!(matches!(parse_command(b"", none), Err(ControlError::NoAction)));
        let bad = parse_command(b"", params(&[("action", "mark"), ("outcome", "meh")])).unwrap_err();
        assert!(matches!(bad, ControlError::BadCommand(_)) && bad.to_string().starts_with("bad episode command"));
        assert!(matches!(parse_command(b"{not json", none), Err(ControlError::BadCommand(_))));
    }

    #[test]
    fn a_refusal_given_to_itself_names_the_dataset() {
        let e = ControlError::AlreadyRecording(3).into_recorder_error(Path::new("/data/set"));
        assert_eq!(e.to_string(), "/data/set: episode 3 is already recording");
        let io = RecorderError::Io { path: "/data/set/episode-000003.mcap".into(), reason: "disk full".into() };
        let e = ControlError::Recorder(io).into_recorder_error(Path::new("/data/set"));
        assert_eq!(e.to_string(), "/data/set/episode-000003.mcap: disk full", "a write failure names its file");
    }
}
