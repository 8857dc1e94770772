//! The recorder's status on `dexmouse/<rig>/recorder/status`: whether it records, which episode, its task, how long
//! it has run, what the dataset holds and how the last episode ended. Published as JSON once a second and at once
//! on every change (an episode started, stopped, marked or discarded), so every console shows the same thing while
//! the recorder alone owns the episodes.

use serde::{Deserialize, Serialize};

use crate::contracts::Outcome;

/// The recorder's status.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecorderStatus {
    /// Counts up by one with each status the recorder publishes.
    pub seq: u64,
    /// When it was published, ns since the Unix epoch on the recorder's clock.
    pub stamp_ns: u64,
    /// The dataset folder, as the recorder names it.
    pub dataset: String,
    /// The episode being recorded, if one is.
    pub current: Option<CurrentEpisode>,
    /// Episodes in the dataset's index (finished, not discarded).
    pub episodes: u64,
    /// Of those, marked a success.
    pub successes: u64,
    /// Of those, marked a failure.
    pub failures: u64,
    /// The newest finished episode in the index, if any.
    pub last: Option<FinishedEpisode>,
    /// The task the next episode gets unless its start names one.
    pub default_task: String,
    /// The robot's hand profile whose joint names the hand's JointStates are recorded with; `None` until the robot
    /// answered the recorder's `hand/info` (until then they are named `joint_0`, `joint_1`, …).
    #[serde(default)]
    pub hand: Option<String>,
}

/// The episode being recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurrentEpisode {
    /// Its number.
    pub episode: u64,
    /// Its task label.
    pub task: String,
    /// Seconds since it started.
    pub elapsed_s: f64,
    /// Messages recorded in it so far.
    pub messages: u64,
    /// Sequence gaps in it so far, over all streams (samples lost upstream).
    pub gaps: u64,
    /// Its outcome, if already marked.
    pub outcome: Option<Outcome>,
    /// Streams that stopped arriving and are silent now (`glove/state`), in name order: the episode records on
    /// without them.
    #[serde(default)]
    pub silent: Vec<String>,
}

/// A finished episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FinishedEpisode {
    /// Its number.
    pub episode: u64,
    /// Its task label.
    pub task: String,
    /// Its duration, s.
    pub duration_s: f64,
    /// Its outcome, if marked.
    pub outcome: Option<Outcome>,
}

impl RecorderStatus {
    /// Whether `other` differs from this one in more than what changes by itself while an episode runs (its elapsed
    /// time, messages and gaps) and the stamps: a change the recorder publishes at once (a stream going silent or
    /// coming back is one).
    pub fn changed_from(&self, other: &RecorderStatus) -> bool {
        let steady = |s: &RecorderStatus| {
            (
                s.dataset.clone(),
                s.current.as_ref().map(|c| (c.episode, c.task.clone(), c.outcome, c.silent.clone())),
                (s.episodes, s.successes, s.failures),
                s.last.clone(),
                s.default_task.clone(),
                s.hand.clone(),
            )
        };
        steady(self) != steady(other)
    }

    /// One line for a terminal: `recording episode 3 "pick" 12.4 s` (and `, glove/state SILENT` for a stream that
    /// stopped arriving) or `idle; 2 episodes (1 success), last 2`.
    pub fn line(&self) -> String {
        let outcome = |o: Option<Outcome>| match o {
            Some(Outcome::Success) => " success",
            Some(Outcome::Failure) => " failure",
            None => "",
        };
        let dataset = format!("{} episodes ({} success, {} failure)", self.episodes, self.successes, self.failures);
        match &self.current {
            Some(c) => format!(
                "recording episode {} {:?} {:.1} s{}{}; {dataset}",
                c.episode,
                c.task,
                c.elapsed_s,
                outcome(c.outcome),
                c.silent.iter().map(|s| format!(", {s} SILENT")).collect::<String>()
            ),
            None => match &self.last {
                Some(l) => {
                    format!("idle; {dataset}; last: episode {} {:.1} s{}", l.episode, l.duration_s, outcome(l.outcome))
                }
                None => format!("idle; {dataset}"),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn idle() -> RecorderStatus {
        RecorderStatus {
            seq: 1,
            stamp_ns: 10,
            dataset: "data".into(),
            current: None,
            episodes: 2,
            successes: 1,
            failures: 0,
            last: Some(FinishedEpisode { episode: 2, task: "pick".into(), duration_s: 4.0, outcome: None }),
            default_task: "pick".into(),
            hand: Some("blue-robin".into()),
        }
    }

    #[test]
    fn elapsed_time_and_counts_are_no_change_but_a_mark_or_a_start_is() {
        let mut a = idle();
        a.current = Some(CurrentEpisode {
            episode: 3,
            task: "pick".into(),
            elapsed_s: 1.0,
            messages: 10,
            gaps: 0,
            outcome: None,
            silent: vec![],
        });
        let mut b = a.clone();
        (b.seq, b.stamp_ns) = (2, 20);
        let c = b.current.as_mut().unwrap();
        (c.elapsed_s, c.messages, c.gaps) = (2.0, 20, 1);
        assert!(!b.changed_from(&a));
        b.current.as_mut().unwrap().outcome = Some(Outcome::Success);
        assert!(b.changed_from(&a));
        let mut quiet = a.clone();
        quiet.current.as_mut().unwrap().silent = vec!["glove/state".into()];
        assert!(quiet.changed_from(&a), "a stream went silent");
        assert!(a.changed_from(&quiet), "it came back");
        assert_eq!(
            quiet.line(),
            "recording episode 3 \"pick\" 1.0 s, glove/state SILENT; 2 episodes (1 success, 0 failure)"
        );
        assert!(idle().changed_from(&a), "stopped");
        let unnamed = RecorderStatus { hand: None, ..idle() };
        assert!(idle().changed_from(&unnamed), "the hand's names arrived");
        let old: RecorderStatus =
            serde_json::from_str(&serde_json::to_string(&idle()).unwrap().replace(r#","hand":"blue-robin""#, ""))
                .unwrap();
        assert_eq!(old.hand, None, "a status from before the field reads");
    }

    #[test]
    fn it_travels_as_json_and_reads_back() {
        let s = idle();
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"current\":null") && json.contains("\"episodes\":2"), "{json}");
        assert_eq!(serde_json::from_str::<RecorderStatus>(&json).unwrap(), s);
        assert_eq!(s.line(), "idle; 2 episodes (1 success, 0 failure); last: episode 2 4.0 s");
    }
}
