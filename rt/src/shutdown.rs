//! The shutdown signal: set once (by Ctrl-C, SIGTERM, or a test), seen by every loop, agent and simulator alike.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A cloneable shutdown signal. Loops poll [`Shutdown::is_triggered`] (one atomic load) or wait in
/// [`Shutdown::sleep`], which returns as soon as it is triggered. Agents and simulators take the same type, so one
/// signal stops every loop of a process without adapter threads.
#[derive(Debug, Clone, Default)]
pub struct Shutdown(Arc<Inner>);

#[derive(Debug, Default)]
struct Inner {
    flag: AtomicBool,
    lock: Mutex<()>,
    wake: Condvar,
}

impl Shutdown {
    /// A signal that is not set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks everything holding a clone to stop, and wakes every [`Shutdown::sleep`].
    pub fn trigger(&self) {
        self.0.flag.store(true, Ordering::SeqCst);
        let _guard = self.0.lock.lock().unwrap_or_else(|p| p.into_inner());
        self.0.wake.notify_all();
    }

    /// True once [`Shutdown::trigger`] was called.
    pub fn is_triggered(&self) -> bool {
        self.0.flag.load(Ordering::SeqCst)
    }

    /// Sleeps for `d`, returning at once when shutdown is triggered; returns true if it was.
    pub fn sleep(&self, d: Duration) -> bool {
        self.sleep_until(Instant::now() + d)
    }

    /// Sleeps until `deadline`, returning at once when shutdown is triggered; returns true if it was.
    pub fn sleep_until(&self, deadline: Instant) -> bool {
        let mut guard = self.0.lock.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if self.is_triggered() {
                return true;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return false;
            }
            guard = self.0.wake.wait_timeout(guard, left).unwrap_or_else(|p| p.into_inner()).0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trigger_wakes_a_long_sleep_at_once() {
        let s = Shutdown::new();
        let other = s.clone();
        let t = std::thread::spawn(move || {
            let start = Instant::now();
            (other.sleep(Duration::from_secs(600)), start.elapsed())
        });
        // Trigger only once the sleeper is asleep or about to be: either way it must return true, long before 600 s.
        s.trigger();
        let (triggered, slept) = t.join().unwrap();
        assert!(triggered);
        assert!(slept < Duration::from_secs(60), "{slept:?}");
        assert!(s.is_triggered());
        assert!(s.sleep(Duration::from_secs(600)), "already triggered: no sleep");
    }

    #[test]
    fn an_untriggered_sleep_runs_to_its_deadline() {
        let s = Shutdown::new();
        let start = Instant::now();
        assert!(!s.sleep(Duration::from_millis(20)));
        assert!(start.elapsed() >= Duration::from_millis(20));
        assert!(!s.is_triggered());
    }
}
