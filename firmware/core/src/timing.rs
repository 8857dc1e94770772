//! The control loop's schedule and its own timing statistics, from timestamps the caller passes in.
//!
//! Cycle `k` is due at `anchor + k·10⁶ / rate` µs, where the anchor is the first cycle's start: the schedule is a
//! fixed grid, so the mean rate is exact at any rate (also where 10⁶ / rate is not a whole number of µs) and
//! lateness never accumulates. The caller wakes at a deadline, calls [`LoopClock::start`], does the cycle's work,
//! and calls [`LoopClock::finish`], which returns the next deadline to sleep until. If the work ran past the next
//! deadline, the loop does not burst to catch up: the missed starts are skipped and counted as overruns.
//!
//! Statistics cover windows of one second of cycles (`rate` cycles): the deviation of each period (start to start)
//! from its scheduled length, as a maximum and an RMS, and the longest cycle (start to end of its work). A start
//! skipped after an overrun counts as an overrun, not as jitter: the period is compared with the scheduled gap.

use dexmouse_protocol::link::LoopTiming;

const US_PER_S: u64 = 1_000_000;

/// Statistics of the cycles of one window.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Window {
    cycles: u32,
    period_samples: u32,
    sum_sq_dev_us2: u64,
    max_dev_us: u64,
    busy_max_us: u64,
}

impl Window {
    fn summary(&self, overruns: u32) -> LoopTiming {
        let rms = match self.period_samples {
            0 => 0,
            n => (self.sum_sq_dev_us2 / u64::from(n)).isqrt(),
        };
        LoopTiming {
            period_jitter_max_us: saturate(self.max_dev_us),
            period_jitter_rms_us: saturate(rms),
            busy_max_us: saturate(self.busy_max_us),
            overruns,
        }
    }
}

fn saturate(v: u64) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

/// The loop's deadline grid and its timing statistics. Time is in µs on the caller's monotonic clock.
#[derive(Debug, Clone)]
pub struct LoopClock {
    rate_hz: u64,
    window_cycles: u32,
    /// The first cycle's start: deadline 0 of the grid.
    anchor_us: Option<u64>,
    /// The grid index of the cycle under way (or of the last one).
    index: u64,
    /// The grid index the next start belongs to.
    next_index: u64,
    /// Start of the cycle under way (or of the last one), and its grid index.
    last_start: Option<(u64, u64)>,
    /// The current cycle's start, until [`LoopClock::finish`].
    in_cycle: Option<u64>,
    window: Window,
    published: Option<Window>,
    overruns: u32,
}

impl LoopClock {
    /// A clock for a loop at `rate_hz` (clamped to 1..=1000, the range [`crate::ControlConfig`] accepts).
    pub fn new(rate_hz: u16) -> Self {
        let rate_hz = rate_hz.clamp(1, 1000);
        Self {
            rate_hz: u64::from(rate_hz),
            window_cycles: u32::from(rate_hz),
            anchor_us: None,
            index: 0,
            next_index: 0,
            last_start: None,
            in_cycle: None,
            window: Window::default(),
            published: None,
            overruns: 0,
        }
    }

    /// The nominal period, rounded to the nearest µs.
    pub fn period_us(&self) -> u64 {
        (US_PER_S + self.rate_hz / 2) / self.rate_hz
    }

    /// The deadline of grid index `k`, once the grid is anchored.
    fn deadline_us(&self, anchor_us: u64, k: u64) -> u64 {
        let offset = u128::from(k) * u128::from(US_PER_S) / u128::from(self.rate_hz);
        anchor_us.saturating_add(u64::try_from(offset).unwrap_or(u64::MAX))
    }

    /// The last grid index at or before `now_us` (up to the rounding of the deadlines).
    fn index_at(&self, anchor_us: u64, now_us: u64) -> u64 {
        let k = u128::from(now_us.saturating_sub(anchor_us)) * u128::from(self.rate_hz) / u128::from(US_PER_S);
        u64::try_from(k).unwrap_or(u64::MAX)
    }

    /// A cycle starts at `now_us` (the caller woke at, or after, its deadline). The first call anchors the grid.
    pub fn start(&mut self, now_us: u64) {
        let anchor = *self.anchor_us.get_or_insert(now_us);
        if self.window.cycles >= self.window_cycles {
            self.published = Some(self.window);
            self.window = Window::default();
        }
        self.index = self.next_index;
        if let Some((last_us, last_index)) = self.last_start {
            let scheduled = self.deadline_us(anchor, self.index).saturating_sub(self.deadline_us(anchor, last_index));
            let actual = now_us.saturating_sub(last_us);
            let dev = actual.abs_diff(scheduled);
            self.window.max_dev_us = self.window.max_dev_us.max(dev);
            self.window.sum_sq_dev_us2 = self.window.sum_sq_dev_us2.saturating_add(dev.saturating_mul(dev));
            self.window.period_samples += 1;
        }
        self.window.cycles += 1;
        self.last_start = Some((now_us, self.index));
        self.in_cycle = Some(now_us);
        // Without a `finish`, the next start is taken to be the next grid point.
        self.next_index = self.index.saturating_add(1);
    }

    /// The cycle's work ended at `now_us`. Returns the deadline of the next cycle: the next grid point, or, if the
    /// work ran past it, the first grid point after `now_us` (the skipped ones count as overruns).
    pub fn finish(&mut self, now_us: u64) -> u64 {
        let anchor = *self.anchor_us.get_or_insert(now_us);
        if let Some(start_us) = self.in_cycle.take() {
            self.window.busy_max_us = self.window.busy_max_us.max(now_us.saturating_sub(start_us));
        }
        let mut next = self.index.saturating_add(1);
        if self.deadline_us(anchor, next) < now_us {
            // The first grid point not before `now_us`: estimate, then correct the floor rounding.
            next = next.max(self.index_at(anchor, now_us));
            while self.deadline_us(anchor, next) < now_us && next < u64::MAX {
                next += 1;
            }
            let skipped = next.saturating_sub(self.index.saturating_add(1));
            self.overruns = self.overruns.wrapping_add(skipped as u32);
        }
        self.next_index = next;
        self.deadline_us(anchor, next)
    }

    /// Deadlines missed since the first cycle (wraps around).
    pub fn overruns(&self) -> u32 {
        self.overruns
    }

    /// The timing to report: the last complete window (the current one until a window completes), and the
    /// overruns since the first cycle.
    pub fn timing(&self) -> LoopTiming {
        self.published.unwrap_or(self.window).summary(self.overruns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `n` cycles at `rate_hz`, each waking `late_us(k)` after its deadline and busy for `busy_us(k)`.
    fn run(rate_hz: u16, n: u64, late_us: impl Fn(u64) -> u64, busy_us: impl Fn(u64) -> u64) -> LoopClock {
        let mut clock = LoopClock::new(rate_hz);
        let mut deadline = 1_000;
        for k in 0..n {
            let start = deadline + late_us(k);
            clock.start(start);
            deadline = clock.finish(start + busy_us(k));
        }
        clock
    }

    #[test]
    fn a_punctual_loop_has_no_jitter_and_no_overruns() {
        let clock = run(100, 250, |_| 0, |_| 3_000);
        assert_eq!(
            clock.timing(),
            LoopTiming { period_jitter_max_us: 0, period_jitter_rms_us: 0, busy_max_us: 3_000, overruns: 0 }
        );
        assert_eq!(clock.period_us(), 10_000);
    }

    #[test]
    fn the_grid_holds_the_mean_rate_where_the_period_is_not_whole_microseconds() {
        // 300 Hz: 3333.33 µs. Deadlines alternate 3333 / 3334 µs apart and land on 10 ms after 3 cycles.
        let mut clock = LoopClock::new(300);
        clock.start(0);
        let deadlines: [u64; 3] = core::array::from_fn(|_| {
            let d = clock.finish(100);
            clock.start(d);
            d
        });
        assert_eq!(deadlines, [3_333, 6_666, 10_000]);
        assert_eq!(clock.timing().period_jitter_max_us, 0, "the scheduled gaps are the reference");
    }

    #[test]
    fn late_wakeups_are_jitter_with_max_and_rms() {
        // Every 4th cycle wakes 40 µs late: periods deviate by +40 then −40 around it.
        let clock = run(100, 99, |k| if k % 4 == 1 { 40 } else { 0 }, |_| 500);
        let t = clock.timing();
        assert_eq!((t.period_jitter_max_us, t.overruns), (40, 0));
        // 98 periods, 50 of them off by 40 µs: RMS = 40·√(50/98) = 28.6, whole µs rounded down: 28.
        assert_eq!(t.period_jitter_rms_us, 28);
    }

    #[test]
    fn statistics_cover_the_last_complete_window() {
        // At 10 Hz a window is 10 cycles. Cycle 3 wakes 500 µs late; from cycle 10 on all are punctual.
        let clock = run(10, 15, |k| if k == 3 { 500 } else { 0 }, |k| if k == 5 { 90_000 } else { 1_000 });
        let t = clock.timing();
        assert_eq!((t.period_jitter_max_us, t.busy_max_us), (500, 90_000), "the first window, complete");
        let clock = run(10, 21, |k| if k == 3 { 500 } else { 0 }, |k| if k == 5 { 90_000 } else { 1_000 });
        assert_eq!(clock.timing(), LoopTiming { busy_max_us: 1_000, ..Default::default() }, "the second window");
        // Before a window completes, the current one is reported.
        let clock = run(10, 4, |k| if k == 3 { 500 } else { 0 }, |_| 1_000);
        assert_eq!(clock.timing().period_jitter_max_us, 500);
    }

    #[test]
    fn work_past_the_next_deadline_skips_starts_and_counts_overruns() {
        let mut clock = LoopClock::new(100);
        clock.start(0);
        assert_eq!(clock.finish(4_000), 10_000);
        clock.start(10_000);
        // 25 ms of work: the deadlines at 20 and 30 ms are missed; the next start is at 40 ms, on the grid.
        assert_eq!(clock.finish(35_000), 40_000);
        assert_eq!(clock.overruns(), 2);
        clock.start(40_000);
        // Ending exactly at the next deadline is on time.
        assert_eq!(clock.finish(50_000), 50_000);
        clock.start(50_000);
        assert_eq!(clock.finish(50_001), 60_000);
        let t = clock.timing();
        assert_eq!((t.overruns, t.period_jitter_max_us, t.busy_max_us), (2, 0, 25_000));
    }

    #[test]
    fn a_long_stall_resumes_on_the_grid_without_a_burst() {
        let mut clock = LoopClock::new(1000);
        clock.start(0);
        clock.finish(100);
        clock.start(1_000);
        // A 5.5 s stall.
        assert_eq!(clock.finish(5_500_500), 5_501_000);
        assert_eq!(clock.overruns(), 5_499);
    }

    #[test]
    fn starts_without_finish_follow_the_grid_and_bad_clocks_do_not_panic() {
        let mut clock = LoopClock::new(100);
        for k in 0..5 {
            clock.start(k * 10_000 + 7);
        }
        assert_eq!(clock.timing().period_jitter_max_us, 0);
        // Time going backwards, and the largest times: saturating arithmetic, no panic.
        clock.start(3);
        clock.finish(0);
        clock.start(u64::MAX);
        clock.finish(u64::MAX);
        assert!(clock.timing().period_jitter_max_us > 0);
        // Out-of-range rates are clamped.
        assert_eq!(LoopClock::new(0).period_us(), 1_000_000);
        assert_eq!(LoopClock::new(u16::MAX).period_us(), 1_000);
    }
}
