//! A witness of the machine's own stalls: one thread per CPU, pinned to it, at real-time priority where the process
//! may, sleeping a short period and noting each wake-up that came much later than asked.
//!
//! A thread under `SCHED_FIFO` preempts every normal task in its CPU at once, so when it still wakes tens of
//! milliseconds late, nothing in the machine's scheduler held it: the CPU itself did not run (a virtual CPU the host
//! took away, or a long non-preemptible stretch of the kernel). On the two-vCPU virtual machines this project is
//! built on, two CPU-bound processes beside the agents make the host withhold one vCPU for about 100 ms, a few times
//! a minute (BENCHMARKS.md, "The test suite on a busy machine"); every thread whose timer or run queue is on that CPU
//! waits that long, whatever its priority. The demo reports what its witness saw next to its latencies, so a tail
//! of 100 ms says where it came from, and the end-to-end tests accept a force release only for a stall seen here.
//!
//! Without the privilege for real-time priority the witness runs at the normal policy, and then also sees the wait
//! for a CPU that busy tasks hold: it says so ([`Stalls::realtime`]).
//!
//! The decisions are in [`StallLog`], which takes times as input; [`StallWitness`] is the thin runner.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long the witness's threads sleep between looks: short against the stalls it is for (tens of milliseconds),
/// long enough to cost nothing (two CPUs: 400 wake-ups a second, a few microseconds each).
pub const PERIOD: Duration = Duration::from_millis(5);

/// A wake-up later than asked by this much or more counts as a stall.
pub const THRESHOLD: Duration = Duration::from_millis(20);

/// The stalls kept one by one (the count and the longest cover all of them).
const KEPT: usize = 256;

/// One stall: on which CPU, from when (since the witness started) and for how long beyond the period asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stall {
    /// The CPU the witness's thread was pinned to.
    pub cpu: usize,
    /// When the thread went to sleep, since the witness started.
    pub at: Duration,
    /// How much later than asked it woke.
    pub late: Duration,
}

/// The pure part: wake-ups in, stalls counted.
#[derive(Debug, Clone, Default)]
pub struct StallLog {
    threshold: Duration,
    stalls: Vec<Stall>,
    count: u64,
    longest: Duration,
    total: Duration,
    wakeups: u64,
}

impl StallLog {
    /// A log that counts a wake-up `threshold` or more later than asked as a stall.
    pub fn new(threshold: Duration) -> Self {
        Self { threshold, ..Self::default() }
    }

    /// A thread on `cpu` asked at `slept_at` to sleep `asked`, and woke at `woke_at` (both since the witness
    /// started).
    pub fn on_wake(&mut self, cpu: usize, slept_at: Duration, asked: Duration, woke_at: Duration) {
        self.wakeups += 1;
        let late = woke_at.saturating_sub(slept_at).saturating_sub(asked);
        if late < self.threshold {
            return;
        }
        self.count += 1;
        self.total += late;
        self.longest = self.longest.max(late);
        if self.stalls.len() < KEPT {
            self.stalls.push(Stall { cpu, at: slept_at, late });
        }
    }

    /// What the log holds now.
    pub fn stalls(&self, realtime: bool) -> Stalls {
        Stalls {
            count: self.count,
            longest: self.longest,
            total: self.total,
            wakeups: self.wakeups,
            threshold: self.threshold,
            realtime,
            first: self.stalls.clone(),
        }
    }
}

/// What a witness saw.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stalls {
    /// Wake-ups [`Self::threshold`] or more late.
    pub count: u64,
    /// The latest wake-up, beyond the period asked for.
    pub longest: Duration,
    /// All the stalls' lateness together.
    pub total: Duration,
    /// Wake-ups looked at, over every CPU.
    pub wakeups: u64,
    /// What counted as a stall.
    pub threshold: Duration,
    /// Whether every thread of the witness ran under `SCHED_FIFO`: only then is a stall the machine's, not the wait
    /// for a CPU busy tasks hold.
    pub realtime: bool,
    /// The first stalls, one by one (up to 256).
    pub first: Vec<Stall>,
}

impl Stalls {
    /// The stalls at least `late` long.
    pub fn at_least(&self, late: Duration) -> u64 {
        if late <= self.threshold {
            return self.count;
        }
        self.first.iter().filter(|s| s.late >= late).count() as u64
    }
}

/// The runner: one thread per CPU this process may use, each pinned to its CPU.
pub struct StallWitness {
    log: Arc<Mutex<StallLog>>,
    stop: Arc<AtomicBool>,
    realtime: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl StallWitness {
    /// Starts the threads. A CPU the thread cannot be pinned to is watched unpinned; a thread that may not run
    /// real-time runs at the normal policy and [`Stalls::realtime`] says so.
    pub fn start() -> Self {
        let log = Arc::new(Mutex::new(StallLog::new(THRESHOLD)));
        let stop = Arc::new(AtomicBool::new(false));
        let realtime = Arc::new(AtomicBool::new(true));
        let origin = Instant::now();
        let threads = cpus()
            .into_iter()
            .filter_map(|cpu| {
                let (log, stop, realtime) = (log.clone(), stop.clone(), realtime.clone());
                std::thread::Builder::new()
                    .name(format!("stalls-{cpu}"))
                    .spawn(move || watch(cpu, origin, &log, &stop, &realtime))
                    .ok()
            })
            .collect();
        Self { log, stop, realtime, threads }
    }

    /// What the witness saw so far.
    pub fn stalls(&self) -> Stalls {
        let realtime = self.realtime.load(Ordering::Relaxed);
        self.log.lock().unwrap_or_else(|e| e.into_inner()).stalls(realtime)
    }

    /// Stops the threads and returns what they saw.
    pub fn finish(mut self) -> Stalls {
        self.halt();
        self.stalls()
    }

    fn halt(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for StallWitness {
    fn drop(&mut self) {
        self.halt();
    }
}

fn watch(cpu: usize, origin: Instant, log: &Mutex<StallLog>, stop: &AtomicBool, realtime: &AtomicBool) {
    pin(cpu);
    if !crate::sched::raise_loop_priority(&format!("the stall witness on CPU {cpu}")).is_fifo() {
        realtime.store(false, Ordering::Relaxed);
    }
    while !stop.load(Ordering::Relaxed) {
        let slept_at = origin.elapsed();
        std::thread::sleep(PERIOD);
        let woke_at = origin.elapsed();
        log.lock().unwrap_or_else(|e| e.into_inner()).on_wake(cpu, slept_at, PERIOD, woke_at);
    }
}

/// The CPUs this process may run on.
#[cfg(target_os = "linux")]
fn cpus() -> Vec<usize> {
    use nix::sched::{CpuSet, sched_getaffinity};
    use nix::unistd::Pid;
    match sched_getaffinity(Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count()).filter(|&c| set.is_set(c).unwrap_or(false)).collect(),
        Err(_) => vec![0],
    }
}

#[cfg(not(target_os = "linux"))]
fn cpus() -> Vec<usize> {
    (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect()
}

#[cfg(target_os = "linux")]
fn pin(cpu: usize) {
    use nix::sched::{CpuSet, sched_setaffinity};
    use nix::unistd::Pid;
    let mut set = CpuSet::new();
    if set.set(cpu).is_ok() {
        // Unpinned, the thread still sees stalls, only not which CPU had them.
        let _ = sched_setaffinity(Pid::from_raw(0), &set);
    }
}

#[cfg(not(target_os = "linux"))]
fn pin(_cpu: usize) {}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn only_wakeups_late_by_the_threshold_count_and_the_longest_is_kept() {
        let mut log = StallLog::new(20 * MS);
        log.on_wake(0, Duration::ZERO, 5 * MS, 6 * MS);
        log.on_wake(1, 10 * MS, 5 * MS, 34 * MS); // 19 ms late: not a stall
        log.on_wake(1, 40 * MS, 5 * MS, 145 * MS); // 100 ms late
        log.on_wake(0, 200 * MS, 5 * MS, 230 * MS); // 25 ms late
        let s = log.stalls(true);
        assert_eq!((s.count, s.wakeups, s.longest, s.total), (2, 4, 100 * MS, 125 * MS));
        assert_eq!(s.first[0], Stall { cpu: 1, at: 40 * MS, late: 100 * MS });
        assert_eq!((s.at_least(20 * MS), s.at_least(50 * MS), s.at_least(101 * MS)), (2, 1, 0));
    }

    #[test]
    fn a_clock_that_seems_to_run_backwards_is_no_stall() {
        let mut log = StallLog::new(20 * MS);
        log.on_wake(0, 50 * MS, 5 * MS, 40 * MS);
        assert_eq!(log.stalls(false).count, 0);
    }

    #[test]
    fn the_witness_runs_on_this_machine_and_stops() {
        let w = StallWitness::start();
        // Wait for the threads' first wake-ups (an event), not for a time.
        let deadline = Instant::now() + Duration::from_secs(30);
        while w.stalls().wakeups < 4 && Instant::now() < deadline {
            std::thread::sleep(PERIOD);
        }
        let s = w.finish();
        assert!(s.wakeups >= 4, "{s:?}");
        assert!(s.count <= s.wakeups);
    }
}
