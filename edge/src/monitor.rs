//! The glove's own health, from its state frames: the thumb encoder's magnet and the firmware loop's deadlines.
//!
//! Sans-io: [`GloveMonitor::observe`] takes each frame and `now`, and reports a [`Notice`] only when something
//! changes: an encoder fault when it appears and when it clears, and missed deadlines at most every
//! [`OVERRUN_REPORT_INTERVAL`] (summed in between). What to look at when checking a newly built glove.

use std::fmt;
use std::time::Duration;

use dexmouse_protocol::link::{EncoderStatus, GloveState};

/// Missed deadlines are reported at most this often.
pub const OVERRUN_REPORT_INTERVAL: Duration = Duration::from_secs(10);

/// Something about the glove worth a log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Notice {
    /// The thumb encoder reports a fault (or a different one).
    EncoderFault(EncoderStatus),
    /// The thumb encoder is healthy again.
    EncoderHealthy,
    /// The glove's loop missed deadlines.
    Overruns {
        /// Missed since the last notice.
        new: u64,
        /// The glove's count since it booted.
        since_boot: u32,
        /// The worst period jitter of the glove's last complete second, µs.
        jitter_max_us: u32,
    },
}

impl fmt::Display for Notice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Notice::EncoderFault(s) => {
                f.write_str("the glove's thumb abduction encoder (AS5600):")?;
                let faults = [
                    (s.magnet_missing, " no magnet detected"),
                    (s.magnet_too_weak, " magnet too weak (too far from the chip)"),
                    (s.magnet_too_strong, " magnet too strong (too close to the chip)"),
                    (s.read_failed, " does not answer on I2C"),
                ];
                let mut first = true;
                for (_, text) in faults.iter().filter(|(on, _)| *on) {
                    if !first {
                        f.write_str(";")?;
                    }
                    f.write_str(text)?;
                    first = false;
                }
                if s.angle_valid() {
                    f.write_str(" (the angle is still measured)")
                } else {
                    f.write_str(" (the glove holds the last good angle)")
                }
            }
            Notice::EncoderHealthy => f.write_str("the glove's thumb abduction encoder is healthy"),
            Notice::Overruns { new, since_boot, jitter_max_us } => write!(
                f,
                "the glove's control loop missed {new} deadline(s) ({since_boot} since it booted; worst period jitter {jitter_max_us} us over its last second)"
            ),
        }
    }
}

/// Watches the frames of one glove.
#[derive(Debug, Default)]
pub struct GloveMonitor {
    encoder: EncoderStatus,
    encoder_fault_frames: u64,
    last_overruns: Option<u32>,
    overruns: u64,
    unreported_overruns: u64,
    last_report: Option<Duration>,
}

impl GloveMonitor {
    /// Takes one frame received at `now` (any monotonic time, e.g. since the agent started); calls `notice` for what changed.
    pub fn observe(&mut self, state: &GloveState, now: Duration, mut notice: impl FnMut(Notice)) {
        if !state.encoder.is_healthy() {
            self.encoder_fault_frames += 1;
        }
        if state.encoder != self.encoder {
            notice(if state.encoder.is_healthy() {
                Notice::EncoderHealthy
            } else {
                Notice::EncoderFault(state.encoder)
            });
            self.encoder = state.encoder;
        }

        let count = state.timing.overruns;
        let new = match self.last_overruns {
            Some(last) if count >= last => count - last,
            // A lower count: the glove rebooted and counts from zero again.
            _ => count,
        };
        self.last_overruns = Some(count);
        self.overruns += u64::from(new);
        self.unreported_overruns += u64::from(new);
        let due = self.last_report.is_none_or(|t| now.saturating_sub(t) >= OVERRUN_REPORT_INTERVAL);
        if self.unreported_overruns > 0 && due {
            notice(Notice::Overruns {
                new: self.unreported_overruns,
                since_boot: count,
                jitter_max_us: state.timing.period_jitter_max_us,
            });
            self.unreported_overruns = 0;
            self.last_report = Some(now);
        }
    }

    /// Frames whose encoder status was not healthy.
    pub fn encoder_fault_frames(&self) -> u64 {
        self.encoder_fault_frames
    }

    /// Deadlines the glove reported missing while watched (across its reboots).
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
}

#[cfg(test)]
mod tests {
    use dexmouse_protocol::link::LoopTiming;

    use super::*;

    fn state(encoder: EncoderStatus, overruns: u32) -> GloveState {
        GloveState {
            seq: 1,
            encoder,
            timing: LoopTiming { overruns, period_jitter_max_us: 40, ..LoopTiming::default() },
            ..GloveState::default()
        }
    }

    fn notices(m: &mut GloveMonitor, s: &GloveState, now: Duration) -> Vec<Notice> {
        let mut out = Vec::new();
        m.observe(s, now, |n| out.push(n));
        out
    }

    #[test]
    fn encoder_faults_are_reported_when_they_appear_and_clear() {
        let (mut m, t) = (GloveMonitor::default(), Duration::from_secs(100));
        let ok = EncoderStatus::default();
        let missing = EncoderStatus { magnet_missing: true, ..ok };
        assert_eq!(notices(&mut m, &state(ok, 0), t), []);
        assert_eq!(notices(&mut m, &state(missing, 0), t), [Notice::EncoderFault(missing)]);
        assert_eq!(notices(&mut m, &state(missing, 0), t), [], "once, not every frame");
        let weak = EncoderStatus { magnet_too_weak: true, ..ok };
        assert_eq!(notices(&mut m, &state(weak, 0), t), [Notice::EncoderFault(weak)]);
        assert_eq!(notices(&mut m, &state(ok, 0), t), [Notice::EncoderHealthy]);
        assert_eq!(m.encoder_fault_frames(), 3);
        let text = Notice::EncoderFault(EncoderStatus { read_failed: true, ..missing }).to_string();
        assert!(text.contains("no magnet detected; does not answer on I2C (the glove holds"), "{text}");
    }

    #[test]
    fn overruns_are_summed_and_reported_at_most_every_ten_seconds() {
        let (mut m, t) = (GloveMonitor::default(), Duration::from_secs(100));
        assert_eq!(notices(&mut m, &state(EncoderStatus::default(), 0), t), []);
        let first = notices(&mut m, &state(EncoderStatus::default(), 2), t);
        assert_eq!(first, [Notice::Overruns { new: 2, since_boot: 2, jitter_max_us: 40 }]);
        assert_eq!(notices(&mut m, &state(EncoderStatus::default(), 5), t + Duration::from_secs(1)), []);
        let later = notices(&mut m, &state(EncoderStatus::default(), 6), t + Duration::from_secs(10));
        assert_eq!(later, [Notice::Overruns { new: 4, since_boot: 6, jitter_max_us: 40 }]);
        // The glove rebooted: its count starts again.
        notices(&mut m, &state(EncoderStatus::default(), 1), t + Duration::from_secs(30));
        assert_eq!(m.overruns(), 7);
        assert!(later[0].to_string().contains("missed 4 deadline(s) (6 since it booted"));
    }

    #[test]
    fn a_glove_that_boots_with_overruns_is_reported_at_once() {
        let mut m = GloveMonitor::default();
        let n = notices(&mut m, &state(EncoderStatus::default(), 3), Duration::ZERO);
        assert_eq!(n, [Notice::Overruns { new: 3, since_boot: 3, jitter_max_us: 40 }]);
    }
}
