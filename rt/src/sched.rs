//! Scheduling of the loops that keep deadlines: real-time where the process may, else the highest normal priority
//! it may set.
//!
//! On a shared machine a normal thread that wakes for its deadline often waits for a core while other runnable
//! threads hold them; that wait, not the sleep or the work, is what makes a 1 kHz loop miss deadlines and what makes
//! force feedback late while a build runs beside the rig. Three calls, for three kinds of thread:
//!
//! - [`raise_loop_priority`] gives the calling thread `SCHED_FIFO` at [`FIFO_PRIORITY`] where the process is allowed
//!   (`CAP_SYS_NICE`, which root has, or an `RLIMIT_RTPRIO` of at least that), else the lowest nice value from
//!   [`TARGET_NICE`] up that the kernel accepts (`RLIMIT_NICE`), else leaves the thread as it was. For a thread of
//!   its own that sleeps or blocks on every cycle and stands for hardware or measures the machine (the simulated
//!   glove's loop, the stall witness, the tests' network relay).
//! - [`raise_agent_priority`] does the same at the lower [`AGENT_FIFO_PRIORITY`], called first thing in the edge's
//!   and the robot's `main` (`--realtime`), before any session or runtime starts its threads: on Linux a new thread
//!   inherits its creator's policy and priority, so every thread of the agent runs under it, Zenoh's receive and
//!   transmit threads included, where the agents decide in callbacks. The teleoperation loop is those callbacks;
//!   at 1 kHz beside the recorder and a camera its tail was the wait for a core (BENCHMARKS.md, "The 1 kHz tail").
//! - [`raise_process_priority`] only lowers the nice value (never real-time), of the calling thread and so, called
//!   as early, of every thread of the process: for processes that do bulk work beside the loop (the recorder, which
//!   compresses and writes every stream) and simulators of devices with their own timing (servos, hands, arms, the
//!   tracker). A niced thread still shares the cores fairly by weight (nice −10 has about nine times nice 0's
//!   share), so nothing a process does at this priority can starve the machine.
//!
//! # Why a real-time thread cannot starve the machine
//! A `SCHED_FIFO` thread runs until it blocks, so it is safe only if it blocks often. Every loop given this policy
//! sleeps on every cycle until its next deadline, or blocks reading a port, and its cycle's work is far shorter than
//! its period (the simulated glove's process used 0.42 s of CPU in 10 s at 1 kHz, BENCHMARKS.md). Only a cycle whose
//! work alone took longer than the period would run back to back with the next, and even then the kernel's
//! real-time throttling (`sched_rt_runtime_us`, 95 % of each second by default) keeps a share of that core for
//! normal threads, and the thread holds one core of the machine, never more. Never add a busy wait (spinning until
//! a deadline) to a loop running under this policy.
//!
//! An agent under [`raise_agent_priority`] has more threads, and each of them blocks the same way: on a port, a
//! socket (Zenoh's receive and transmit threads wait in the kernel for data or for a message to send), a timer, a
//! channel or a lock held for a step. Each wakes for one event and does that event's work, which the agents keep
//! short (the robot's callback 4–11 µs to the hand command, the edge's 8 µs to its put, BENCHMARKS.md); at 1 kHz
//! with a camera the edge and the robot each used about 20 % of one core (BENCHMARKS.md). What could keep
//! such a thread running is input faster than it can handle: a peer flooding the agent's subscriptions keeps
//! Zenoh's receive threads (two per process) busy, and there the kernel's throttling is what leaves normal threads
//! their share, where it is on (Linux's default; a system with `sched_rt_runtime_us` at −1 or at the whole period,
//! as the machine the project's CI runs on has it, has none); the rig's access control (`deploy/`) decides who may
//! publish to an agent at all. The agents sit below [`FIFO_PRIORITY`], so the loops that stand for hardware and the
//! stall witness preempt them.

use thread_priority::{
    NormalThreadSchedulePolicy, RealtimeThreadSchedulePolicy, ThreadPriority, ThreadPriorityValue,
    ThreadSchedulePolicy, set_thread_priority_and_policy, thread_native_id, thread_schedule_policy_param,
};

/// The `SCHED_FIFO` priority the loop asks for: modest (1 is the lowest, 99 the highest), below the kernel's own
/// real-time threads (50 for threaded interrupts) and anything an administrator set higher.
pub const FIFO_PRIORITY: u8 = 10;

/// The `SCHED_FIFO` priority of an agent's threads under [`raise_agent_priority`]: below [`FIFO_PRIORITY`].
pub const AGENT_FIFO_PRIORITY: u8 = 5;

/// The nice value the loop aims for when it may not run real-time (−20 is the highest priority, 19 the lowest).
pub const TARGET_NICE: i32 = -10;

/// How a thread is scheduled after [`raise_loop_priority`] or [`raise_process_priority`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopScheduling {
    /// A real-time policy: `SCHED_FIFO` set here at [`FIFO_PRIORITY`], or the real-time policy the thread already
    /// had (left as it was).
    Realtime {
        /// `SCHED_FIFO` (`false`: `SCHED_RR` or `SCHED_DEADLINE`, as the thread already had).
        fifo: bool,
        /// The real-time priority, 1..=99 (0 under `SCHED_DEADLINE`).
        priority: i32,
        /// Whether [`raise_loop_priority`] set it (`false`: the thread already ran real-time).
        set_here: bool,
    },
    /// A normal (not real-time) policy: `SCHED_OTHER` after any attempt to set a nice value here.
    Normal {
        /// The thread's nice value now.
        nice: i32,
        /// Its nice value before: equal to `nice` when it was not raised.
        from: i32,
    },
}

impl LoopScheduling {
    /// Whether the thread runs under `SCHED_FIFO`.
    pub fn is_fifo(&self) -> bool {
        matches!(self, Self::Realtime { fifo: true, .. })
    }
}

/// In the words `chrt` and `ps` use: "SCHED_FIFO 5", "SCHED_OTHER nice -10".
impl std::fmt::Display for LoopScheduling {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Realtime { fifo: true, priority, .. } => write!(f, "SCHED_FIFO {priority}"),
            Self::Realtime { priority, .. } => write!(f, "real-time priority {priority}"),
            Self::Normal { nice, .. } => write!(f, "SCHED_OTHER nice {nice}"),
        }
    }
}

/// How the calling thread is scheduled now; changes nothing and logs nothing (`set_here` false, `from` its nice
/// value now).
pub fn current_scheduling() -> LoopScheduling {
    if let Some(realtime) = realtime_now() {
        return realtime;
    }
    let nice = thread_nice().unwrap_or(0);
    LoopScheduling::Normal { nice, from: nice }
}

/// Gives the calling thread the highest scheduling priority this module allows and the process may set, in this
/// order: any real-time policy it already has (left as it is); `SCHED_FIFO` at [`FIFO_PRIORITY`]; the normal
/// policy at the lowest nice value from [`TARGET_NICE`] up to (not including) its current one that the kernel
/// accepts; else unchanged. Never lowers the thread's priority. Logs once what it obtained: at info, or at warn if
/// nothing could be raised and the thread stays above [`TARGET_NICE`].
///
/// Affects only the calling thread (on Linux both the policy and the nice value are per thread), and only until it
/// changes them again: call it at the start of a thread of its own that sleeps every cycle (see the module's
/// documentation for why that cannot starve the machine). `what` names the loop in the log line ("the glove's
/// loop").
pub fn raise_loop_priority(what: &str) -> LoopScheduling {
    raise_to_fifo(what, FIFO_PRIORITY)
}

/// [`raise_loop_priority`] at [`AGENT_FIFO_PRIORITY`], for an agent's whole process: called first thing in `main`,
/// before any library starts a thread, every thread of the process inherits what it obtains (see the module's
/// documentation for why that cannot starve the machine). `what` names the agent in the log line ("the edge
/// agent").
pub fn raise_agent_priority(what: &str) -> LoopScheduling {
    raise_to_fifo(what, AGENT_FIFO_PRIORITY)
}

/// Any real-time policy the thread has; else `SCHED_FIFO` at `priority`; else the nice fallback.
fn raise_to_fifo(what: &str, priority: u8) -> LoopScheduling {
    let me = thread_native_id();
    if let Some(already) = already_realtime(what) {
        return already;
    }
    let fifo_error = match ThreadPriorityValue::try_from(priority) {
        Ok(value) => match set_thread_priority_and_policy(
            me,
            ThreadPriority::Crossplatform(value),
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
        ) {
            Ok(()) => {
                tracing::info!("{what} runs SCHED_FIFO at priority {priority}");
                return LoopScheduling::Realtime { fifo: true, priority: i32::from(priority), set_here: true };
            }
            Err(e) => describe(&e),
        },
        Err(e) => e,
    };
    raise_nice(what, &format!("may not run SCHED_FIFO ({fifo_error})"))
}

/// Lowers the calling thread's nice value to the lowest from [`TARGET_NICE`] up that the kernel accepts, never
/// real-time and never raising it; left alone if it already runs a real-time policy. Called first thing in a
/// process's `main`, before any library starts a thread, every thread of the process inherits it (see the module's
/// documentation). `what` names the process in the log line ("the edge agent").
pub fn raise_process_priority(what: &str) -> LoopScheduling {
    already_realtime(what).unwrap_or_else(|| raise_nice(what, "runs the normal policy"))
}

/// The calling thread's real-time policy, if it already has one (both raises leave it as it is).
fn already_realtime(what: &str) -> Option<LoopScheduling> {
    let already = realtime_now()?;
    tracing::info!("{what} already runs {already}; left as it is");
    Some(already)
}

/// The calling thread's real-time policy, if it has one, as not set here.
fn realtime_now() -> Option<LoopScheduling> {
    let Ok((ThreadSchedulePolicy::Realtime(policy), params)) = thread_schedule_policy_param(thread_native_id()) else {
        return None;
    };
    let fifo = policy == RealtimeThreadSchedulePolicy::Fifo;
    Some(LoopScheduling::Realtime { fifo, priority: params.sched_priority, set_here: false })
}

/// The nice part of both: `why` says why the thread stays under the normal policy.
fn raise_nice(what: &str, why: &str) -> LoopScheduling {
    let from = thread_nice();
    let mut nice_error = None;
    for nice in TARGET_NICE..from.unwrap_or(0) {
        match set_nice(nice) {
            Ok(()) => {
                let now = thread_nice().unwrap_or(nice);
                let from = from.unwrap_or(0);
                tracing::info!("{what} {why}; raised from nice {from} to nice {now}");
                return LoopScheduling::Normal { nice: now, from };
            }
            Err(e) => {
                nice_error.get_or_insert(describe(&e));
            }
        }
    }
    let from = from.unwrap_or(0);
    match nice_error {
        // No nice value was tried: the thread already runs at TARGET_NICE or below.
        None => tracing::info!("{what} {why}; it already runs at nice {from}"),
        Some(nice_error) => tracing::warn!(
            "cannot raise the priority of {what} ({why}; nice {TARGET_NICE}: {nice_error}): it stays at nice {from} \
             and will be late while other processes hold the cores"
        ),
    }
    LoopScheduling::Normal { nice: from, from }
}

/// An error of `thread-priority`, with the OS's error named.
fn describe(e: &thread_priority::Error) -> String {
    match e {
        thread_priority::Error::OS(code) => nix::errno::Errno::from_raw(*code).desc().to_string(),
        other => other.to_string(),
    }
}

/// The `thread-priority` value that sets `nice` under the normal policy: the crate maps its 0..=99 scale onto the
/// nice values, so this picks the one its own mapping turns into `nice` (every nice value −20..=19 has one).
fn priority_for_nice(nice: i32) -> Option<ThreadPriority> {
    let normal = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other);
    (u8::from(ThreadPriorityValue::MIN)..=u8::from(ThreadPriorityValue::MAX))
        .filter_map(|p| ThreadPriorityValue::try_from(p).ok())
        .map(ThreadPriority::Crossplatform)
        .find(|prio| prio.to_posix(normal).ok() == Some(nice))
}

/// Puts the calling thread under `SCHED_OTHER` at `nice`.
fn set_nice(nice: i32) -> Result<(), thread_priority::Error> {
    let prio = priority_for_nice(nice).ok_or(thread_priority::Error::Priority("no such nice value"))?;
    set_thread_priority_and_policy(
        thread_native_id(),
        prio,
        ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
    )
}

/// The calling thread's nice value, from `/proc/thread-self/stat` (`None` where it cannot be read).
fn thread_nice() -> Option<i32> {
    nice_from_stat(&std::fs::read_to_string("/proc/thread-self/stat").ok()?)
}

/// The nice value (field 19) of a `/proc/<pid>/stat` line. The command name (field 2) is in parentheses and may
/// itself hold spaces and parentheses, so the fields are counted from the last `)`.
fn nice_from_stat(stat: &str) -> Option<i32> {
    let (_, rest) = stat.rsplit_once(')')?;
    // After the name: state (field 3) onwards, so field 19 is the 17th.
    rest.split_ascii_whitespace().nth(16)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nice_value_is_read_after_a_command_name_with_spaces_and_parentheses() {
        let stat = "4242 (a) b (c)) S 1 4242 4242 0 -1 4194560 100 0 0 0 5 3 0 0 30 -10 1 0 123 4096 200 \
                    18446744073709551615 1 1 0 0 0 0 0 0 0 0 0 17 1 0 0 0 0 0";
        assert_eq!(nice_from_stat(stat), Some(-10));
        assert_eq!(nice_from_stat("4242 (short) S 1"), None);
        assert_eq!(nice_from_stat("no parenthesis"), None);
    }

    #[test]
    fn every_nice_value_has_a_priority_that_maps_to_it() {
        let normal = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other);
        for nice in -20..=19 {
            let prio = priority_for_nice(nice).unwrap_or_else(|| panic!("nice {nice} has no priority"));
            assert_eq!(prio.to_posix(normal).ok(), Some(nice));
        }
        assert_eq!(priority_for_nice(20), None);
        assert_eq!(priority_for_nice(-21), None);
    }

    #[test]
    fn a_thread_can_always_lower_its_own_priority_to_an_exact_nice_value() {
        // Raising the nice value needs no privilege; on a thread of its own, so no other test runs at nice 19.
        std::thread::spawn(|| {
            let start = thread_nice().expect("/proc/thread-self/stat");
            for nice in [start.max(0) + 3, start.max(0) + 9, 19] {
                set_nice(nice).unwrap();
                assert_eq!(thread_nice(), Some(nice));
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn the_loop_thread_reports_the_scheduling_it_really_has() {
        std::thread::spawn(|| {
            let before = thread_nice().expect("/proc/thread-self/stat");
            let got = raise_loop_priority("the test's loop");
            let (policy, params) = thread_schedule_policy_param(thread_native_id()).unwrap();
            match got {
                LoopScheduling::Realtime { fifo, priority, set_here } => {
                    let ThreadSchedulePolicy::Realtime(policy) = policy else { panic!("{policy:?} is not real-time") };
                    assert_eq!(policy == RealtimeThreadSchedulePolicy::Fifo, fifo);
                    assert_eq!(params.sched_priority, priority);
                    if set_here {
                        assert_eq!(priority, i32::from(FIFO_PRIORITY));
                    }
                }
                LoopScheduling::Normal { nice, from } => {
                    assert!(matches!(policy, ThreadSchedulePolicy::Normal(_)), "{policy:?}");
                    assert_eq!((thread_nice(), from), (Some(nice), before));
                    assert!(nice <= from, "never lowers the priority");
                }
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn the_current_scheduling_is_what_a_raise_obtained_and_is_named_as_chrt_does() {
        std::thread::spawn(|| {
            let before = current_scheduling();
            if let Ok((ThreadSchedulePolicy::Normal(_), _)) = thread_schedule_policy_param(thread_native_id()) {
                let nice = thread_nice().unwrap();
                assert_eq!(before, LoopScheduling::Normal { nice, from: nice });
                assert_eq!(before.to_string(), format!("SCHED_OTHER nice {nice}"));
            }
            let got = raise_agent_priority("the test's agent");
            let now = current_scheduling();
            match got {
                LoopScheduling::Realtime { fifo, priority, .. } => {
                    assert_eq!(now, LoopScheduling::Realtime { fifo, priority, set_here: false });
                    if fifo {
                        assert_eq!(now.to_string(), format!("SCHED_FIFO {priority}"));
                    }
                }
                LoopScheduling::Normal { nice, .. } => assert_eq!(now, LoopScheduling::Normal { nice, from: nice }),
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn an_agents_priority_is_inherited_by_threads_started_after_it() {
        std::thread::spawn(|| {
            let before = thread_nice().expect("/proc/thread-self/stat");
            let got = raise_agent_priority("the test's agent");
            let here = thread_schedule_policy_param(thread_native_id()).unwrap();
            match got {
                LoopScheduling::Realtime { fifo, priority, set_here } => {
                    assert!(matches!(here.0, ThreadSchedulePolicy::Realtime(_)), "{here:?}");
                    assert_eq!(here.1.sched_priority, priority);
                    if set_here {
                        assert!(fifo);
                        assert_eq!(priority, i32::from(AGENT_FIFO_PRIORITY));
                    }
                }
                LoopScheduling::Normal { nice, from } => {
                    assert!(matches!(here.0, ThreadSchedulePolicy::Normal(_)), "{here:?}");
                    assert_eq!((from, thread_nice()), (before, Some(nice)));
                }
            }
            // What a library's thread started later (Zenoh's receive and transmit threads) gets: the same.
            let child =
                std::thread::spawn(|| (thread_schedule_policy_param(thread_native_id()).unwrap(), thread_nice()))
                    .join()
                    .unwrap();
            assert_eq!((child.0.0, child.0.1.sched_priority, child.1), (here.0, here.1.sched_priority, thread_nice()));
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_raised_process_priority_is_inherited_by_threads_started_after_it() {
        std::thread::spawn(|| {
            let before = thread_nice().expect("/proc/thread-self/stat");
            let got = raise_process_priority("the test's process");
            let (policy, _) = thread_schedule_policy_param(thread_native_id()).unwrap();
            let LoopScheduling::Normal { nice, from } = got else {
                // Only a thread that already ran real-time stays so; the test runner's threads do not.
                panic!("{got:?} under {policy:?}: raise_process_priority never sets a real-time policy");
            };
            assert!(matches!(policy, ThreadSchedulePolicy::Normal(_)), "{policy:?}");
            assert_eq!((from, thread_nice()), (before, Some(nice)));
            assert!(nice <= from && nice >= TARGET_NICE.min(from), "{nice} from {from}");
            // What a library's thread started later (Zenoh's) gets: the same nice value.
            let child = std::thread::spawn(thread_nice).join().unwrap();
            assert_eq!(child, Some(nice));
        })
        .join()
        .unwrap();
    }
}
