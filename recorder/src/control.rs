//! Episode control: from any peer through the recorder's queryable, from `dexmouse episode`, and from single keys
//! in the recorder's terminal (local or over SSH).
//!
//! A query on `dexmouse/<rig>/recorder/episode` carries its command as JSON in the payload
//! (`{"action": "start", "task": "pick ball"}`) or as selector parameters (`?action=stop`); the recorder answers with
//! JSON (`{"ok": true, "episode": 3, ...}`) once the command has been carried out, or with an error saying why not.

use std::sync::mpsc::Sender;
use std::time::Duration;

use dexmouse_net::zenoh::Wait;
use dexmouse_net::{NetError, RigKeys};
use serde::{Deserialize, Serialize};

use crate::episode::Outcome;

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
    /// Answers the request: JSON on success, the reason on failure (logged for terminal commands).
    pub fn answer(self, result: Result<serde_json::Value, String>) {
        match (self.query, result) {
            (Some(q), Ok(v)) => {
                let _ = q.reply(q.key_expr().clone(), v.to_string()).wait();
            }
            (Some(q), Err(e)) => {
                let _ = q.reply_err(e).wait();
            }
            (None, Ok(v)) => tracing::info!("{v}"),
            (None, Err(e)) => tracing::warn!("{e}"),
        }
    }
}

fn parse(query: &dexmouse_net::zenoh::query::Query) -> Result<Command, String> {
    if let Some(payload) = query.payload() {
        let bytes = payload.to_bytes();
        if !bytes.is_empty() {
            return serde_json::from_slice(&bytes).map_err(|e| format!("bad episode command: {e}"));
        }
    }
    let params = query.parameters();
    let action = params.get("action").ok_or("an episode command needs an action")?;
    let json = serde_json::json!({
        "action": action,
        "task": params.get("task"),
        "outcome": params.get("outcome"),
    });
    serde_json::from_value(json).map_err(|e| format!("bad episode command: {e}"))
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
                let _ = query.reply_err(e).wait();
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
) -> Result<serde_json::Value, String> {
    let payload = serde_json::to_vec(command).map_err(|e| e.to_string())?;
    dexmouse_net::clock::ask_json(session, &keys.episode_control(), Some(payload), timeout, "recorder")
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
