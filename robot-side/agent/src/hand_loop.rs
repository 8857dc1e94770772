//! The hand loop as a state machine: glove frames, replayed commands, mode changes and ticks go in with `now`; hand
//! commands, force feedback, hand states and log-once notices come out through [`HandOutputs`].
//!
//! It owns the hand (behind [`SafetyLimits`]) because the [`HandDriver`] trait already takes time as an input, so
//! a simulated hand makes the whole loop deterministic. It reads no clock and does no network I/O: the runner in
//! `lib.rs` stamps and publishes what comes out, and decides on which thread each event is handled.

use std::time::Duration;

use dexmouse_hand::{HandDriver, HandReading, JointFault, JointLimit, SafetyCounters, SafetyLimits};
use dexmouse_protocol::glove::ACTUATOR_COUNT;
use dexmouse_protocol::net::{GloveSample, LinkState, Mode};
use dexmouse_retarget::Profile;

use crate::RobotError;

/// How the hand loop behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandLoopConfig {
    /// Hold the hand when the newest glove frame is older than this.
    pub stale_after: Duration,
    /// Blend from the held targets to the glove's over this time when following resumes.
    pub blend: Duration,
    /// Publish force feedback.
    pub feedback: bool,
    /// The period of the hand-state tick.
    pub period: Duration,
}

/// What a hand command follows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandSource<'a> {
    /// A glove frame (attached and teleop).
    Glove(&'a GloveSample),
    /// A replayed command (replay), recorded at this time, ns since the Unix epoch.
    Replay {
        /// The recorded command's time.
        recorded_ns: u64,
    },
}

/// Where the loop's results go. The runner publishes them; tests collect them.
pub trait HandOutputs {
    /// The targets sent to the hand for `source` (after the safety limits accepted the command).
    fn hand_command(&mut self, source: CommandSource<'_>, targets_rad: &[f32]);
    /// Force feedback for `glove`'s frame: where the robot's fingers are, in the glove's ticks.
    fn feedback(&mut self, glove: &GloveSample, robot_position_ticks: [Option<i32>; ACTUATOR_COUNT]);
    /// A reading of the hand at the tick's rate; `holding` while the hand does not follow the glove.
    fn hand_state(&mut self, reading: &HandReading, holding: bool);
    /// Something to log. Failures are reported once (then only counted); state changes each time they happen.
    fn notice(&mut self, notice: Notice);
}

/// Something worth a line in the log.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// No glove frame for `after`: the hand holds where it is.
    GloveStale {
        /// The stale threshold.
        after: Duration,
    },
    /// The edge agent left the rig (its presence token went): the hand holds where it is without waiting for the
    /// stale timeout.
    EdgeGone,
    /// Glove frames arrive again after a stale period: the hand blends back to following.
    GloveBack,
    /// The first failure of the hand driver (later ones are only counted).
    HandFailed {
        /// "command" or "read".
        during: &'static str,
        /// The driver's error.
        error: String,
    },
    /// The first reading with faulted joints (later ones are only counted).
    HandFaults(Vec<JointFault>),
    /// In replay, no replayed command for `after`: the hand holds where it is.
    ReplayStale {
        /// The stale threshold.
        after: Duration,
    },
    /// The first replayed command outside replay mode (later ones are only counted): ignored.
    ReplayIgnored(Mode),
    /// A replayed command whose length is not the hand's joint count (later ones are only counted): ignored.
    ReplayWrongLength {
        /// Its targets.
        got: usize,
        /// The hand's joints.
        want: usize,
    },
}

impl std::fmt::Display for Notice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Notice::GloveStale { after } => {
                write!(f, "no glove state for {} ms: holding the hand where it is", after.as_millis())
            }
            Notice::EdgeGone => f.write_str("the edge agent left the rig: holding the hand where it is"),
            Notice::GloveBack => f.write_str("glove state is back: following the glove again"),
            Notice::HandFailed { during, error } => {
                write!(f, "hand {during} failed: {error} (further failures are only counted)")
            }
            Notice::ReplayStale { after } => {
                write!(f, "no replayed command for {} ms: holding the hand where it is", after.as_millis())
            }
            Notice::ReplayIgnored(mode) => write!(
                f,
                "a replayed command in {} mode: ignored (replay needs `dexmouse mode replay`; further ones only counted)",
                mode.name()
            ),
            Notice::ReplayWrongLength { got, want } => {
                write!(
                    f,
                    "a replayed command of {got} joints for a hand of {want}: ignored (further ones only counted)"
                )
            }
            Notice::HandFaults(faults) => {
                let list: Vec<String> = faults.iter().map(|j| format!("joint {} ({})", j.joint, j.reason)).collect();
                write!(
                    f,
                    "hand faults: {}; the other joints keep working (further faults only counted)",
                    list.join(", ")
                )
            }
        }
    }
}

/// The hand loop's counters (names as in the agent's stats and health reports).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HandCounters {
    /// Glove frames received.
    pub glove_samples: u64,
    /// Glove frames missing from the sequence.
    pub glove_seq_gaps: u64,
    /// Glove frames replaced by a newer one of the same backlog before they were commanded.
    pub glove_superseded: u64,
    /// Hand commands sent.
    pub hand_commands: u64,
    /// Feedback messages produced.
    pub feedback: u64,
    /// Hand states produced.
    pub hand_states: u64,
    /// Driver failures (command or read).
    pub hand_errors: u64,
    /// Times the glove went stale and the hand was held.
    pub holds: u64,
    /// Faulted joints, summed over readings.
    pub joint_faults: u64,
    /// Replayed commands sent to the hand.
    pub replay_commands: u64,
    /// Replayed commands ignored (outside replay mode, or of the wrong length).
    pub replay_ignored: u64,
}

/// The longest step one glove frame advances a blend: a pause in the glove's stream (a stalled process, a USB
/// hiccup) must not advance the blend by the length of the pause, or the first frame after it would step the hand.
pub const MAX_BLEND_STEP: Duration = Duration::from_millis(10);

/// A blend from held targets toward the glove's, advanced by the glove frames it is applied to.
#[derive(Debug, Clone, PartialEq)]
struct Blend {
    from: Vec<f32>,
    /// How far it has run, in time: the sum of the gaps between the frames it was applied to, each at most
    /// [`MAX_BLEND_STEP`].
    progress: Duration,
    /// The first frame after it started has not been seen yet: that frame is commanded exactly at `from`.
    fresh: bool,
}

impl From<Vec<f32>> for Blend {
    fn from(from: Vec<f32>) -> Self {
        Self { from, progress: Duration::ZERO, fresh: true }
    }
}

impl Blend {
    /// The blend factor for a frame at `now` whose predecessor arrived at `previous` (0: `from`, 1: the glove's).
    fn advance(&mut self, now: Duration, previous: Option<Duration>, over: Duration) -> f32 {
        if self.fresh {
            self.fresh = false;
        } else {
            let gap = previous.map_or(Duration::ZERO, |p| now.saturating_sub(p));
            self.progress += gap.min(MAX_BLEND_STEP);
        }
        self.progress.as_secs_f32() / over.as_secs_f32().max(1e-6)
    }
}

/// The hand loop: retarget every glove frame, command the hand through its safety limits, map the fingers back
/// into glove ticks; at its own rate read the hand and hold it when the glove is stale.
pub struct HandLoop<H: HandDriver> {
    cfg: HandLoopConfig,
    profile: Profile,
    hand: SafetyLimits<H>,
    targets: Vec<f32>,
    mode: Mode,
    last_glove_at: Option<Duration>,
    last_glove_seq: Option<u32>,
    stale: bool,
    last_replay_at: Option<Duration>,
    /// In replay: no replayed command within the stale time (also before the first).
    replay_stale: bool,
    replay_ignored_logged: bool,
    /// The targets last sent (what the safety limits let through): blends start from there.
    commanded: Option<Vec<f32>>,
    blend: Option<Blend>,
    /// The reading taken for the last glove frame, reused by the next tick within one period.
    fresh: Option<(Duration, HandReading)>,
    next_tick: Duration,
    faulted: bool,
    hand_error_logged: bool,
    fault_logged: bool,
    max_penetration_ticks: i32,
    counters: HandCounters,
}

impl<H: HandDriver> HandLoop<H> {
    /// A loop driving `hand` for `profile` in `mode`, starting at `now`.
    pub fn new(
        cfg: HandLoopConfig,
        profile: Profile,
        hand: H,
        max_velocity_rad_s: f32,
        mode: Mode,
        now: Duration,
    ) -> Result<Self, RobotError> {
        let n = profile.joint_count();
        if hand.joint_count() != n {
            return Err(RobotError::Config(format!(
                "profile {:?} has {n} joints but the hand has {}",
                profile.name,
                hand.joint_count()
            )));
        }
        if cfg.period.is_zero() {
            return Err(RobotError::Config("the hand loop's period is zero".into()));
        }
        let limits = profile.joints.iter().map(|j| JointLimit { min_rad: j.min_rad, max_rad: j.max_rad }).collect();
        let mut hand = SafetyLimits::new(hand, limits, max_velocity_rad_s)?;
        let commanded = hand.read(now).ok().map(|r| r.positions_rad);
        Ok(Self {
            cfg,
            profile,
            hand,
            targets: vec![0.0; n],
            mode,
            last_glove_at: None,
            last_glove_seq: None,
            stale: true,
            last_replay_at: None,
            replay_stale: true,
            replay_ignored_logged: false,
            commanded,
            blend: None,
            fresh: None,
            next_tick: now,
            faulted: false,
            hand_error_logged: false,
            fault_logged: false,
            max_penetration_ticks: 0,
            counters: HandCounters::default(),
        })
    }

    /// The mode changed (or was re-entered). Leaving hold or replay blends the hand from where it was commanded
    /// to what it follows next (the glove, or replayed commands); entering replay waits for its first command.
    pub fn on_mode(&mut self, _now: Duration, mode: Mode) {
        let leaves = matches!(self.mode, Mode::Hold | Mode::Replay) && mode != self.mode;
        if leaves || (mode == Mode::Replay && self.mode != Mode::Replay) {
            self.blend = self.commanded.clone().map(Blend::from);
        }
        if mode == Mode::Replay && self.mode != Mode::Replay {
            self.replay_stale = true;
            self.last_replay_at = None;
        }
        self.mode = mode;
    }

    /// A replayed command arrived at `now`: in replay mode the hand follows it through the safety limits,
    /// blending from where it was; otherwise it is ignored (and reported once). One without hand targets (the
    /// arm's) is not the hand's.
    pub fn on_replay(&mut self, now: Duration, recorded_ns: u64, targets_rad: &[f32], out: &mut impl HandOutputs) {
        // An arm-only command: nothing for the hand.
        if targets_rad.is_empty() {
            return;
        }
        if self.mode != Mode::Replay {
            self.counters.replay_ignored += 1;
            if !self.replay_ignored_logged {
                self.replay_ignored_logged = true;
                out.notice(Notice::ReplayIgnored(self.mode));
            }
            return;
        }
        if targets_rad.len() != self.targets.len() {
            self.counters.replay_ignored += 1;
            if !self.replay_ignored_logged {
                self.replay_ignored_logged = true;
                out.notice(Notice::ReplayWrongLength { got: targets_rad.len(), want: self.targets.len() });
            }
            return;
        }
        let previous = self.last_replay_at.replace(now);
        if self.replay_stale {
            if self.commanded.is_none() {
                self.commanded = self.hand.read(now).ok().map(|r| r.positions_rad);
            }
            self.blend = self.commanded.clone().map(Blend::from);
            self.replay_stale = false;
        }
        self.targets.copy_from_slice(targets_rad);
        if self.blend_and_command(now, previous, CommandSource::Replay { recorded_ns }, out) {
            self.counters.replay_commands += 1;
        }
    }

    /// Blends `self.targets` from the blend's start (if one runs) and commands the hand; true if it took them.
    fn blend_and_command(
        &mut self,
        now: Duration,
        previous: Option<Duration>,
        source: CommandSource<'_>,
        out: &mut impl HandOutputs,
    ) -> bool {
        if let Some(blend) = &mut self.blend {
            let alpha = blend.advance(now, previous, self.cfg.blend);
            if alpha >= 1.0 {
                self.blend = None;
            } else {
                for (t, f) in self.targets.iter_mut().zip(&blend.from) {
                    *t = f + alpha * (*t - f);
                }
            }
        }
        if let Err(e) = self.hand.command(now, &self.targets) {
            self.failed("command", &e, out);
            return false;
        }
        self.counters.hand_commands += 1;
        // What the safety limits let through is what the hand was told, what `hand/command` carries, and where a
        // later blend starts.
        let sent = self.hand.last_command_rad().unwrap_or(&self.targets);
        out.hand_command(source, sent);
        match &mut self.commanded {
            Some(c) if c.len() == sent.len() => c.copy_from_slice(sent),
            c => *c = Some(sent.to_vec()),
        }
        true
    }

    /// Counts a glove frame and the frames missing before it.
    fn count_glove(&mut self, sample: &GloveSample) {
        let c = &mut self.counters;
        c.glove_samples += 1;
        if let Some(prev) = self.last_glove_seq {
            let gap = sample.state.seq.wrapping_sub(prev).wrapping_sub(1);
            if gap != 0 && gap < u32::MAX / 2 {
                c.glove_seq_gaps += u64::from(gap);
            }
        }
        self.last_glove_seq = Some(sample.state.seq);
    }

    /// A glove frame that a newer one waiting behind it replaces: counted (received, in sequence), never
    /// commanded. For a hand whose bus cycle is longer than the glove's period, where commanding every frame of a
    /// backlog would only make the hand lag further behind the operator.
    pub fn on_glove_superseded(&mut self, sample: &GloveSample) {
        self.count_glove(sample);
        self.counters.glove_superseded += 1;
    }

    /// A glove frame arrived at `now`.
    pub fn on_glove(&mut self, now: Duration, sample: &GloveSample, out: &mut impl HandOutputs) {
        self.count_glove(sample);
        let c = &mut self.counters;
        let previous_frame_at = self.last_glove_at.replace(now);
        // In replay the glove's coming and going changes nothing: the hand follows the replayed commands.
        if self.stale && self.mode != Mode::Replay {
            if c.glove_samples > 1 {
                out.notice(Notice::GloveBack);
            }
            if self.commanded.is_none() {
                // Nothing sent yet and no reading at start: where the hand is now is where to blend from.
                self.commanded = self.hand.read(now).ok().map(|r| r.positions_rad);
            }
            self.blend = self.commanded.clone().map(Blend::from);
            self.stale = false;
        }
        // In hold nothing follows; in replay the hand follows the replayed commands, and the glove gets no
        // feedback, so it renders no force.
        if matches!(self.mode, Mode::Hold | Mode::Replay) {
            return;
        }

        self.profile.retarget(&sample.state, &mut self.targets);
        if !self.blend_and_command(now, previous_frame_at, CommandSource::Glove(sample), out) {
            return;
        }

        // Where the fingers are now, in the glove's ticks: the glove renders the difference.
        let reading = match self.hand.read(now) {
            Ok(r) => r,
            Err(e) => {
                self.failed("read", &e, out);
                return;
            }
        };
        let robot_ticks = self.profile.feedback_ticks(&reading.positions_rad);
        for (q_robot, q_operator) in robot_ticks.iter().zip(sample.state.position_ticks) {
            if let Some(q_robot) = q_robot {
                self.max_penetration_ticks = self.max_penetration_ticks.max(q_robot - q_operator);
            }
        }
        if self.cfg.feedback {
            self.counters.feedback += 1;
            out.feedback(sample, robot_ticks);
        }
        self.fresh = Some((now, reading));
    }

    /// The edge agent left the rig (its presence went) at `now`: hold at once, as for a stale glove (one hold,
    /// whichever noticed first); the next glove frame (from an edge that came back) blends back to following.
    /// Reported every time: an edge leaving is rare and worth its line.
    pub fn on_edge_gone(&mut self, _now: Duration, out: &mut impl HandOutputs) {
        if !self.stale {
            self.stale = true;
            self.counters.holds += 1;
        }
        out.notice(Notice::EdgeGone);
    }

    /// The periodic tick: holds the hand if the glove went stale, reads and reports the hand. Does nothing before
    /// its deadline; returns the next one.
    pub fn on_tick(&mut self, now: Duration, out: &mut impl HandOutputs) -> Duration {
        if now < self.next_tick {
            return self.next_tick;
        }
        let period = self.cfg.period;
        self.next_tick += period;
        if now > self.next_tick + period * 10 {
            // Far behind (the process was stopped): resume from now rather than in a burst.
            self.next_tick = now + period;
        }
        if self.mode != Mode::Replay
            && !self.stale
            && self.last_glove_at.is_none_or(|t| now.saturating_sub(t) > self.cfg.stale_after)
        {
            self.stale = true;
            self.counters.holds += 1;
            out.notice(Notice::GloveStale { after: self.cfg.stale_after });
        }
        if self.mode == Mode::Replay
            && !self.replay_stale
            && self.last_replay_at.is_none_or(|t| now.saturating_sub(t) > self.cfg.stale_after)
        {
            self.replay_stale = true;
            self.counters.holds += 1;
            out.notice(Notice::ReplayStale { after: self.cfg.stale_after });
        }
        // A reading taken for a glove frame since the last tick and within the last period is reported as is: the
        // bus is not read twice for one period (on a slow bus, the Inspire's Modbus, that time is the glove's).
        let reading = match self.fresh.take().filter(|(t, _)| now.saturating_sub(*t) < period) {
            Some((_, r)) => Ok(r),
            None => self.hand.read(now),
        };
        match reading {
            Ok(r) => {
                self.faulted = !r.faults.is_empty();
                if self.faulted && !self.fault_logged {
                    self.fault_logged = true;
                    out.notice(Notice::HandFaults(r.faults.clone()));
                }
                self.counters.joint_faults += r.faults.len() as u64;
                self.counters.hand_states += 1;
                out.hand_state(&r, self.is_holding());
            }
            Err(e) => {
                self.faulted = true;
                self.failed("read", &e, out);
            }
        }
        self.next_tick
    }

    fn failed(&mut self, during: &'static str, e: &dexmouse_hand::HandError, out: &mut impl HandOutputs) {
        self.counters.hand_errors += 1;
        if !self.hand_error_logged {
            self.hand_error_logged = true;
            out.notice(Notice::HandFailed { during, error: e.to_string() });
        }
    }

    /// True while the hand follows nothing: hold, a stale glove (attached, teleop), or no replayed commands
    /// (replay).
    pub fn is_holding(&self) -> bool {
        match self.mode {
            Mode::Hold => true,
            Mode::Replay => self.replay_stale,
            Mode::Attached | Mode::Teleop => self.stale,
        }
    }

    /// The link as health reports it: down when the hand faulted at the last tick, stale while what the hand
    /// follows is (the glove; in replay, the replayed commands).
    pub fn link_state(&self) -> LinkState {
        let stale = if self.mode == Mode::Replay { self.replay_stale } else { self.stale };
        if self.faulted {
            LinkState::Down
        } else if stale {
            LinkState::Stale
        } else {
            LinkState::Up
        }
    }

    /// The mode the loop acts on.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The loop's counters.
    pub fn counters(&self) -> HandCounters {
        self.counters
    }

    /// The safety limits' counters.
    pub fn safety_counters(&self) -> SafetyCounters {
        self.hand.counters()
    }

    /// The furthest a robot finger was past the operator's, in glove ticks (0 if never).
    pub fn max_penetration_ticks(&self) -> i32 {
        self.max_penetration_ticks.max(0)
    }

    /// The hand behind its limits.
    pub fn hand(&self) -> &H {
        self.hand.inner()
    }
}
