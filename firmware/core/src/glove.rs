//! One control cycle of the glove: handshake, feedback, force rendering, state frame, loop timing.
//!
//! # Safety
//! - The actuators' torque is enabled only after a valid handshake ([`StepOutput::torque_enabled`]); a refused
//!   handshake (another protocol version) disables it again.
//! - Without fresh feedback from the host (none for `feedback_timeout_us`, or a [`HostMessage::Release`]) every
//!   Goal Current is zero: on loss of the host link the force goes to zero.
//! - A thumb encoder without a magnet, or that did not answer, never moves the reported angle: the last good one is
//!   held and the fault is reported in [`GloveState::encoder`].

use dexmouse_protocol::PROTOCOL_VERSION;
use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};
use dexmouse_protocol::link::{
    DeviceInfo, EncoderStatus, FeedbackFlags, ForceFeedback, GloveMessage, GloveState, HostMessage,
};

pub use crate::control::ActuatorCommand;
use crate::control::{
    ConfigError, ControlConfig, ThumbAngleFilter, VelocityEstimator, actuator_command, rendered_current_ma,
};
use crate::timing::LoopClock;

/// What the sensors read at the start of a cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Sensors {
    /// Actuator Present Position, in ticks.
    pub position_ticks: [i32; ACTUATOR_COUNT],
    /// Actuator Present Current, in mA.
    pub current_ma: [i16; ACTUATOR_COUNT],
    /// The AS5600's raw angle, 0..=4095 (the last one read, if this cycle's read failed).
    pub thumb_abduction_raw_ticks: u16,
    /// The AS5600's status this cycle (see [`crate::encoder::reading`]).
    pub thumb_encoder: EncoderStatus,
}

/// What a cycle produces.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Goal position and goal current for each actuator.
    pub commands: [ActuatorCommand; ACTUATOR_COUNT],
    /// The state frame to send, while a host is connected.
    pub state: Option<GloveState>,
    /// Whether the actuators' torque should be on: only after a valid handshake.
    pub torque_enabled: bool,
}

/// The commands for a cycle whose actuator reading failed: no force, each goal where its finger was last read. A
/// stale position must never place the force's virtual wall.
pub fn no_force_commands(position_ticks: &[i32; ACTUATOR_COUNT]) -> [ActuatorCommand; ACTUATOR_COUNT] {
    position_ticks.map(|goal_position_ticks| ActuatorCommand { goal_position_ticks, goal_current_ma: 0 })
}

/// The glove's firmware logic. Feed it host messages as they arrive and call [`GloveCore::step`] once per cycle.
pub struct GloveCore {
    cfg: ControlConfig,
    info: DeviceInfo,
    connected: bool,
    seq: u32,
    thumb: ThumbAngleFilter,
    thumb_initialised: bool,
    velocity: [VelocityEstimator; ACTUATOR_COUNT],
    feedback: Option<(ForceFeedback, u64)>,
    last_feedback_seq: u32,
    clock: LoopClock,
}

impl GloveCore {
    /// A glove with id `device_id` and firmware version `firmware_version`, running `cfg`.
    pub fn new(device_id: u32, firmware_version: [u8; 3], cfg: ControlConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        Ok(Self {
            info: DeviceInfo {
                device_id,
                firmware_version,
                protocol_version: PROTOCOL_VERSION,
                loop_rate_hz: cfg.loop_rate_hz,
            },
            thumb: ThumbAngleFilter::new(cfg.ema_alpha),
            cfg,
            connected: false,
            seq: 0,
            thumb_initialised: false,
            velocity: [VelocityEstimator::default(); ACTUATOR_COUNT],
            feedback: None,
            last_feedback_seq: 0,
            clock: LoopClock::new(cfg.loop_rate_hz),
        })
    }

    /// The configuration in force.
    pub fn config(&self) -> &ControlConfig {
        &self.cfg
    }

    /// What the glove reports in the handshake.
    pub fn device_info(&self) -> DeviceInfo {
        self.info
    }

    /// True once a host completed the handshake.
    pub fn is_connected(&self) -> bool {
        self.connected
    }

    /// Handles one message from the host received at `now_us`; returns the reply to send, if any.
    pub fn on_host_message(&mut self, now_us: u64, msg: HostMessage) -> Option<GloveMessage> {
        match msg {
            HostMessage::Hello { protocol_version } if protocol_version == PROTOCOL_VERSION => {
                self.connected = true;
                self.feedback = None;
                Some(GloveMessage::Hello(self.info))
            }
            HostMessage::Hello { protocol_version } => {
                self.connected = false;
                self.feedback = None;
                Some(GloveMessage::Refused {
                    glove_protocol_version: PROTOCOL_VERSION,
                    host_protocol_version: protocol_version,
                })
            }
            HostMessage::Feedback(fb) => {
                self.last_feedback_seq = fb.seq;
                self.feedback = Some((fb, now_us));
                None
            }
            HostMessage::Release => {
                self.feedback = None;
                None
            }
        }
    }

    /// The loop's schedule and timing statistics.
    pub fn clock(&self) -> &LoopClock {
        &self.clock
    }

    /// Ends the cycle whose work finished at `now_us` and returns when the next one is due, in µs on the same
    /// clock (see [`LoopClock::finish`]): the caller sleeps until then and calls [`GloveCore::step`].
    pub fn finish_cycle(&mut self, now_us: u64) -> u64 {
        self.clock.finish(now_us)
    }

    /// Runs one control cycle starting at `now_us` on `sensors`.
    pub fn step(&mut self, now_us: u64, sensors: &Sensors) -> StepOutput {
        self.clock.start(now_us);
        let encoder = sensors.thumb_encoder;
        if encoder.angle_valid() {
            self.thumb.update(sensors.thumb_abduction_raw_ticks);
            if !self.thumb_initialised {
                let range = GloveChannel::ThumbAbduction.range();
                self.thumb.align_turn((range.open_ticks + range.closed_ticks) / 2);
                self.thumb_initialised = true;
            }
        }
        let thumb = self.thumb.value();

        let fresh = match self.feedback {
            Some((fb, at_us)) if now_us.saturating_sub(at_us) <= self.cfg.feedback_timeout_us => Some(fb),
            _ => None,
        };
        let mut commands = [ActuatorCommand::default(); ACTUATOR_COUNT];
        let mut velocity_ticks_per_s = [0i32; ACTUATOR_COUNT];
        let mut penetration_ticks = [0i32; ACTUATOR_COUNT];
        let mut goal_current_ma = [0u16; ACTUATOR_COUNT];
        let mut engaged_mask = 0u8;
        for i in 0..ACTUATOR_COUNT {
            let q_op = sensors.position_ticks[i];
            let v = self.velocity[i].update(now_us, q_op);
            velocity_ticks_per_s[i] = v as i32;
            let robot = fresh.and_then(|fb| fb.robot_position_ticks[i]);
            let current = match robot {
                Some(q_robot) => {
                    penetration_ticks[i] = q_robot.saturating_sub(q_op).max(0);
                    rendered_current_ma(&self.cfg, q_robot, q_op, v)
                }
                None => 0.0,
            };
            commands[i] = actuator_command(&self.cfg, q_op, current);
            goal_current_ma[i] = commands[i].goal_current_ma;
            if goal_current_ma[i] > 0 {
                engaged_mask |= 1 << i;
            }
        }

        let state = self.connected.then(|| {
            self.seq = self.seq.wrapping_add(1);
            GloveState {
                seq: self.seq,
                glove_time_us: now_us,
                position_ticks: sensors.position_ticks,
                velocity_ticks_per_s,
                current_ma: sensors.current_ma,
                goal_current_ma,
                penetration_ticks,
                thumb_abduction_raw_ticks: sensors.thumb_abduction_raw_ticks & 0x0FFF,
                thumb_abduction_ticks: thumb,
                feedback_seq: self.last_feedback_seq,
                feedback: FeedbackFlags { engaged_mask, stale: fresh.is_none() },
                encoder,
                timing: self.clock.timing(),
            }
        });
        StepOutput { commands, state, torque_enabled: self.connected }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn core() -> GloveCore {
        GloveCore::new(42, [0, 1, 0], ControlConfig::default()).unwrap()
    }

    fn sensors(pos: i32) -> Sensors {
        Sensors { position_ticks: [pos; ACTUATOR_COUNT], ..Sensors::default() }
    }

    fn feedback(seq: u32, robot: i32) -> HostMessage {
        HostMessage::Feedback(ForceFeedback { seq, glove_seq: 0, robot_position_ticks: [Some(robot); ACTUATOR_COUNT] })
    }

    #[test]
    fn handshake_reports_identity_and_refuses_another_version() {
        let mut g = core();
        assert_eq!(g.step(0, &sensors(2000)).state, None, "silent before the handshake");
        let reply = g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION + 1 });
        assert_eq!(
            reply,
            Some(GloveMessage::Refused {
                glove_protocol_version: PROTOCOL_VERSION,
                host_protocol_version: PROTOCOL_VERSION + 1
            })
        );
        assert!(!g.is_connected());
        let reply = g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        let Some(GloveMessage::Hello(info)) = reply else { panic!("{reply:?}") };
        assert_eq!((info.device_id, info.firmware_version, info.loop_rate_hz), (42, [0, 1, 0], 100));
        assert_eq!(info.protocol_version, PROTOCOL_VERSION);
        let s1 = g.step(10_000, &sensors(2000)).state.unwrap();
        let s2 = g.step(20_000, &sensors(2000)).state.unwrap();
        assert_eq!((s1.seq + 1, s2.glove_time_us), (s2.seq, 20_000));
    }

    #[test]
    fn contact_renders_force_and_times_out_after_100_ms() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        g.step(0, &sensors(2000));
        g.on_host_message(5_000, feedback(1, 2300));
        let out = g.step(10_000, &sensors(2000));
        assert_eq!(out.commands[0], ActuatorCommand { goal_position_ticks: 2400, goal_current_ma: 1000 });
        let s = out.state.unwrap();
        assert_eq!((s.feedback.engaged_mask, s.feedback.stale, s.penetration_ticks[0]), (0x1F, false, 300));
        assert_eq!(s.feedback_seq, 1);
        // 100 ms after the feedback arrived it still holds; a microsecond later force is gone.
        assert_eq!(g.step(105_000, &sensors(2000)).commands[0].goal_current_ma, 1000);
        let out = g.step(105_001, &sensors(2000));
        assert_eq!(out.commands, [ActuatorCommand { goal_position_ticks: 2000, goal_current_ma: 0 }; 5]);
        assert!(out.state.unwrap().feedback.stale);
    }

    #[test]
    fn release_drops_force_at_once_and_withdrawing_is_free() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        g.on_host_message(0, feedback(1, 2150));
        g.step(0, &sensors(2000));
        assert_eq!(g.step(10_000, &sensors(2000)).commands[1].goal_current_ma, 750);
        // The operator withdraws past the dead zone: no force, however fresh the feedback.
        assert_eq!(g.step(20_000, &sensors(2050)).commands[1].goal_current_ma, 0);
        g.on_host_message(20_000, feedback(2, 2300));
        assert!(g.step(30_000, &sensors(2050)).commands[1].goal_current_ma > 0);
        g.on_host_message(30_000, HostMessage::Release);
        assert_eq!(g.step(30_001, &sensors(2050)).commands[1].goal_current_ma, 0);
    }

    #[test]
    fn fast_motion_into_contact_uses_the_reduced_gain() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        g.step(0, &sensors(2500));
        g.on_host_message(0, feedback(1, 2300));
        // 300 ticks in 10 ms = 30 000 ticks/s > v_th: penetration 200 ticks at γ·K = 0.5 mA/tick.
        assert_eq!(g.step(10_000, &sensors(2100)).commands[2].goal_current_ma, 100);
    }

    #[test]
    fn thumb_abduction_wraps_inside_the_range_without_a_jump() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        let mut s = sensors(2000);
        s.thumb_abduction_raw_ticks = 4000;
        let first = g.step(0, &s).state.unwrap().thumb_abduction_ticks;
        assert_eq!(first, 4000.0);
        s.thumb_abduction_raw_ticks = 100; // 4196 unwrapped
        let next = g.step(10_000, &s).state.unwrap().thumb_abduction_ticks;
        assert!((next - 4019.6).abs() < 0.01, "{next}");
    }

    #[test]
    fn a_failed_reading_renders_no_force() {
        let cmds = no_force_commands(&[1, 2, 3, 4, 5]);
        assert_eq!(cmds.map(|c| (c.goal_position_ticks, c.goal_current_ma)), [(1, 0), (2, 0), (3, 0), (4, 0), (5, 0)]);
    }

    #[test]
    fn torque_is_enabled_only_after_a_valid_handshake() {
        let mut g = core();
        assert!(!g.step(0, &sensors(2000)).torque_enabled, "not before any handshake");
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION + 1 });
        assert!(!g.step(10_000, &sensors(2000)).torque_enabled, "not after a refused one");
        g.on_host_message(10_000, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        let out = g.step(20_000, &sensors(2000));
        assert!(out.torque_enabled);
        assert_eq!(out.commands[0].goal_current_ma, 0, "torque on, but no force without feedback");
        // The host goes away: torque stays on (the servos hold no force), force is zero after the timeout.
        g.on_host_message(20_000, feedback(1, 2300));
        assert!(g.step(30_000, &sensors(2000)).commands[0].goal_current_ma > 0);
        let out = g.step(130_001, &sensors(2000));
        assert!(out.torque_enabled && out.commands.iter().all(|c| c.goal_current_ma == 0));
        // A later handshake with another version turns it off.
        g.on_host_message(140_000, HostMessage::Hello { protocol_version: 0 });
        let out = g.step(140_000, &sensors(2000));
        assert!(!out.torque_enabled && out.state.is_none());
    }

    #[test]
    fn encoder_faults_are_reported_and_hold_the_angle() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        let mut s = sensors(2000);
        // No magnet at boot: the angle is not initialised from garbage.
        s.thumb_abduction_raw_ticks = 1234;
        s.thumb_encoder = EncoderStatus { magnet_missing: true, ..Default::default() };
        let state = g.step(0, &s).state.unwrap();
        assert_eq!((state.thumb_abduction_ticks, state.encoder), (0.0, s.thumb_encoder));
        // The magnet appears: the first good reading initialises the filter, in the mechanical range.
        s.thumb_abduction_raw_ticks = 200;
        s.thumb_encoder = EncoderStatus::default();
        let state = g.step(10_000, &s).state.unwrap();
        assert_eq!(state.thumb_abduction_ticks, 4296.0);
        assert!(state.encoder.is_healthy());
        // A failed read, then a missing magnet: the angle holds whatever the raw value says.
        for fault in [
            EncoderStatus { read_failed: true, ..Default::default() },
            EncoderStatus { magnet_missing: true, ..Default::default() },
        ] {
            s.thumb_abduction_raw_ticks = 3000;
            s.thumb_encoder = fault;
            let state = g.step(20_000, &s).state.unwrap();
            assert_eq!((state.thumb_abduction_ticks, state.encoder), (4296.0, fault));
        }
        // A weak magnet still gives an angle, and says so.
        s.thumb_abduction_raw_ticks = 210;
        s.thumb_encoder = EncoderStatus { magnet_too_weak: true, ..Default::default() };
        let state = g.step(30_000, &s).state.unwrap();
        assert!((state.thumb_abduction_ticks - 4297.0).abs() < 1e-3, "{}", state.thumb_abduction_ticks);
        assert!(state.encoder.magnet_too_weak);
    }

    #[test]
    fn the_state_frame_reports_the_loops_timing() {
        let mut g = core();
        g.on_host_message(0, HostMessage::Hello { protocol_version: PROTOCOL_VERSION });
        let mut deadline = 0;
        let mut last = None;
        for k in 0..150u64 {
            // Cycle 7 wakes 120 µs late; cycle 20 works for 23 ms and misses two deadlines.
            let start = deadline + if k == 7 { 120 } else { 0 };
            last = g.step(start, &sensors(2000)).state;
            deadline = g.finish_cycle(start + if k == 20 { 23_000 } else { 800 });
        }
        let t = last.unwrap().timing;
        assert_eq!((t.period_jitter_max_us, t.busy_max_us, t.overruns), (120, 23_000, 2));
        assert!(t.period_jitter_rms_us > 0 && t.period_jitter_rms_us < 120);
        assert_eq!(g.clock().period_us(), 10_000);
    }
}
