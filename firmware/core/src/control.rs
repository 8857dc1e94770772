//! The control law of the paper ("Embedded Control Architecture", "Force Feedback Implementation").
//!
//! Units: positions in actuator ticks (0.088°), in the paper's orientation (ticks grow toward extension, see
//! [`dexmouse_protocol::glove`]); velocities in ticks per second; currents in mA; time in microseconds.

/// The control law's parameters. [`ControlConfig::default`] gives the paper's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlConfig {
    /// Control loop rate. The paper runs at 100 Hz; 1 to 1000 Hz are accepted.
    pub loop_rate_hz: u16,
    /// EMA coefficient α of the thumb abduction filter, `y ← α·x + (1 − α)·y` (paper: 0.1).
    pub ema_alpha: f32,
    /// K_nominal, the contact stiffness, in mA of Goal Current per tick of penetration (paper: 5.0).
    pub k_nominal_ma_per_tick: f32,
    /// γ, the stiffness reduction during free motion, in `[0, 1]` (paper: 0.1).
    pub gamma: f32,
    /// v_th, the speed above which the finger is in free motion (paper: 20 ticks per 10 ms = 2000 ticks/s).
    pub v_th_ticks_per_s: f32,
    /// ε, the dead zone: force is rendered only when the penetration exceeds it (paper: 100 ticks ≈ 8.8°).
    pub epsilon_ticks: i32,
    /// The largest Goal Current ever written, in mA (the XL330's Current Limit is 1750).
    pub max_goal_current_ma: u16,
    /// How far toward extension, from the operator's finger, the goal position is placed while force is rendered,
    /// in ticks. It must be large enough that the servo's position loop saturates at Goal Current.
    pub wall_offset_ticks: i32,
    /// Without feedback from the host for this long, no force is rendered (default 100 ms).
    pub feedback_timeout_us: u64,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            loop_rate_hz: 100,
            ema_alpha: 0.1,
            k_nominal_ma_per_tick: 5.0,
            gamma: 0.1,
            v_th_ticks_per_s: 2000.0,
            epsilon_ticks: 100,
            max_goal_current_ma: 1000,
            wall_offset_ticks: 400,
            feedback_timeout_us: 100_000,
        }
    }
}

/// A parameter outside its valid range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ConfigError {
    /// `loop_rate_hz` is not in 1..=1000.
    LoopRate,
    /// `ema_alpha` is not in (0, 1].
    EmaAlpha,
    /// `gamma` is not in [0, 1].
    Gamma,
    /// A gain, threshold, offset or timeout is negative, zero where it must not be, or not finite.
    Parameter(&'static str),
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::LoopRate => f.write_str("loop_rate_hz must be between 1 and 1000"),
            ConfigError::EmaAlpha => f.write_str("ema_alpha must be in (0, 1]"),
            ConfigError::Gamma => f.write_str("gamma must be in [0, 1]"),
            ConfigError::Parameter(name) => write!(f, "{name} must be positive and finite"),
        }
    }
}

impl core::error::Error for ConfigError {}

impl ControlConfig {
    /// Checks every parameter's range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if !(1..=1000).contains(&self.loop_rate_hz) {
            return Err(ConfigError::LoopRate);
        }
        if !(self.ema_alpha > 0.0 && self.ema_alpha <= 1.0) {
            return Err(ConfigError::EmaAlpha);
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(ConfigError::Gamma);
        }
        let positive =
            [("k_nominal_ma_per_tick", self.k_nominal_ma_per_tick), ("v_th_ticks_per_s", self.v_th_ticks_per_s)];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(ConfigError::Parameter(name));
            }
        }
        if self.epsilon_ticks < 0 {
            return Err(ConfigError::Parameter("epsilon_ticks"));
        }
        if self.wall_offset_ticks <= 0 {
            return Err(ConfigError::Parameter("wall_offset_ticks"));
        }
        if self.max_goal_current_ma == 0 || self.max_goal_current_ma > 1750 {
            return Err(ConfigError::Parameter("max_goal_current_ma (1..=1750)"));
        }
        if self.feedback_timeout_us == 0 {
            return Err(ConfigError::Parameter("feedback_timeout_us"));
        }
        Ok(())
    }

    /// The loop period in microseconds.
    pub fn period_us(&self) -> u64 {
        1_000_000 / u64::from(self.loop_rate_hz.max(1))
    }
}

/// Dynamic gain scheduling: `K_p(v) = K_nominal` when `|v| ≤ v_th` (contact or static), `γ·K_nominal` otherwise
/// (free motion). In mA per tick.
pub fn stiffness_ma_per_tick(cfg: &ControlConfig, velocity_ticks_per_s: f32) -> f32 {
    if velocity_ticks_per_s.abs() <= cfg.v_th_ticks_per_s {
        cfg.k_nominal_ma_per_tick
    } else {
        cfg.gamma * cfg.k_nominal_ma_per_tick
    }
}

/// Unidirectional force rendering: `τ = K_p(v)·(q_robot − q_operator)` when `q_robot − q_operator > ε`, else 0.
/// In mA, before the current limit.
pub fn rendered_current_ma(cfg: &ControlConfig, q_robot_ticks: i32, q_operator_ticks: i32, velocity: f32) -> f32 {
    let penetration = q_robot_ticks.saturating_sub(q_operator_ticks);
    if penetration > cfg.epsilon_ticks { stiffness_ma_per_tick(cfg, velocity) * penetration as f32 } else { 0.0 }
}

/// What one actuator is told to do: the Goal Position and Goal Current of the XL330's current-based position mode
/// (operating mode 5), whose position loop's current demand is clipped by Goal Current.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ActuatorCommand {
    /// Goal Position, in ticks.
    pub goal_position_ticks: i32,
    /// Goal Current, in mA: the force the actuator renders (0 = back-drivable, no force).
    pub goal_current_ma: u16,
}

/// Maps the rendered current onto mode 5: with force, the goal is placed `wall_offset_ticks` toward extension from
/// the operator's finger, so the position loop saturates and the Goal Current alone sets the force, always pushing
/// the finger back toward the robot's. The goal follows the operator every cycle, so it never drags the finger
/// anywhere: as soon as the penetration falls to ε the current is zero. Without force the goal sits on the finger
/// and the current is zero.
pub fn actuator_command(cfg: &ControlConfig, q_operator_ticks: i32, current_ma: f32) -> ActuatorCommand {
    let limited = current_ma.clamp(0.0, f32::from(cfg.max_goal_current_ma));
    // `as` saturates and maps NaN to 0: a non-finite current can only ever mean no force.
    let goal_current_ma = limited as u16;
    let goal_position_ticks =
        if goal_current_ma > 0 { q_operator_ticks.saturating_add(cfg.wall_offset_ticks) } else { q_operator_ticks };
    ActuatorCommand { goal_position_ticks, goal_current_ma }
}

/// Unwraps the AS5600's 12-bit angle into a continuous tick count and filters it with the paper's EMA.
///
/// The unwrap takes the shortest way between successive readings, so it is correct while the thumb moves less
/// than half a turn per cycle. Filtering the unwrapped angle keeps the filter from averaging 4095 and 0 into 2048.
#[derive(Debug, Clone, Copy)]
pub struct ThumbAngleFilter {
    alpha: f32,
    last_raw: Option<u16>,
    unwrapped: i32,
    filtered: f32,
}

impl ThumbAngleFilter {
    /// A filter with EMA coefficient `alpha`.
    pub const fn new(alpha: f32) -> Self {
        Self { alpha, last_raw: None, unwrapped: 0, filtered: 0.0 }
    }

    /// Feeds one raw reading (0..=4095; higher bits are ignored) and returns the filtered, unwrapped angle.
    ///
    /// The first reading initialises the filter at that reading.
    pub fn update(&mut self, raw: u16) -> f32 {
        let raw = raw & 0x0FFF;
        match self.last_raw {
            None => {
                self.unwrapped = i32::from(raw);
                self.filtered = self.unwrapped as f32;
            }
            Some(last) => {
                let mut delta = i32::from(raw) - i32::from(last);
                if delta > 2048 {
                    delta -= 4096;
                } else if delta < -2048 {
                    delta += 4096;
                }
                self.unwrapped += delta;
                self.filtered = self.alpha * self.unwrapped as f32 + (1.0 - self.alpha) * self.filtered;
            }
        }
        self.last_raw = Some(raw);
        self.filtered
    }

    /// The filtered, unwrapped angle after the last reading.
    pub fn value(&self) -> f32 {
        self.filtered
    }

    /// Places the unwrapped angle in the turn nearest `reference_ticks` (e.g. the middle of the mechanical range)
    /// so the absolute value is meaningful. Call after the first reading.
    pub fn align_turn(&mut self, reference_ticks: i32) {
        let turns = (reference_ticks - self.unwrapped + 2048).div_euclid(4096);
        self.unwrapped += turns * 4096;
        self.filtered += (turns * 4096) as f32;
    }
}

/// Finger velocity from successive positions, in ticks per second; independent of the loop rate.
#[derive(Debug, Clone, Copy, Default)]
pub struct VelocityEstimator {
    last: Option<(i32, u64)>,
    velocity: f32,
}

impl VelocityEstimator {
    /// Feeds the position at `now_us` and returns the velocity since the previous call (0 on the first call, and
    /// the previous velocity if no time has passed).
    pub fn update(&mut self, now_us: u64, position_ticks: i32) -> f32 {
        if let Some((last_pos, last_us)) = self.last {
            let dt_us = now_us.saturating_sub(last_us);
            if dt_us > 0 {
                self.velocity = (position_ticks - last_pos) as f32 * 1e6 / dt_us as f32;
            }
        }
        self.last = Some((position_ticks, now_us));
        self.velocity
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> ControlConfig {
        ControlConfig::default()
    }

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let c = cfg();
        assert_eq!((c.loop_rate_hz, c.ema_alpha, c.k_nominal_ma_per_tick, c.gamma), (100, 0.1, 5.0, 0.1));
        assert_eq!((c.v_th_ticks_per_s, c.epsilon_ticks, c.feedback_timeout_us), (2000.0, 100, 100_000));
        assert_eq!(c.validate(), Ok(()));
        assert_eq!(c.period_us(), 10_000);
    }

    #[test]
    fn invalid_configs_are_refused() {
        let bad = [
            ControlConfig { loop_rate_hz: 0, ..cfg() },
            ControlConfig { loop_rate_hz: 1001, ..cfg() },
            ControlConfig { ema_alpha: 0.0, ..cfg() },
            ControlConfig { gamma: 1.5, ..cfg() },
            ControlConfig { k_nominal_ma_per_tick: f32::NAN, ..cfg() },
            ControlConfig { max_goal_current_ma: 2000, ..cfg() },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
        }
        assert!(ControlConfig { loop_rate_hz: 1000, ..cfg() }.validate().is_ok());
    }

    #[test]
    fn gain_at_exactly_v_th_is_nominal_and_just_above_is_reduced() {
        let c = cfg();
        assert_eq!(stiffness_ma_per_tick(&c, 2000.0), 5.0);
        assert_eq!(stiffness_ma_per_tick(&c, -2000.0), 5.0);
        assert_eq!(stiffness_ma_per_tick(&c, 0.0), 5.0);
        assert_eq!(stiffness_ma_per_tick(&c, 2000.1), 0.5);
        assert_eq!(stiffness_ma_per_tick(&c, -2000.1), 0.5);
    }

    #[test]
    fn v_th_is_20_ticks_per_10_ms_at_any_loop_rate() {
        // 20 ticks in one 10 ms cycle at 100 Hz, or 2 ticks in one 1 ms cycle at 1 kHz: the same speed.
        for (period_us, ticks) in [(10_000u64, 20), (1_000, 2)] {
            let mut v = VelocityEstimator::default();
            v.update(0, 0);
            let speed = v.update(period_us, ticks);
            assert_eq!(stiffness_ma_per_tick(&cfg(), speed), 5.0, "exactly v_th");
            let mut v = VelocityEstimator::default();
            v.update(0, 0);
            let speed = v.update(period_us, ticks + 1);
            assert_eq!(stiffness_ma_per_tick(&cfg(), speed), 0.5, "just above v_th");
        }
    }

    #[test]
    fn force_only_beyond_epsilon_and_only_toward_extension() {
        let c = cfg();
        // Penetration exactly ε renders nothing; one tick more renders K·(ε + 1).
        assert_eq!(rendered_current_ma(&c, 2100, 2000, 0.0), 0.0);
        assert_eq!(rendered_current_ma(&c, 2101, 2000, 0.0), 505.0);
        // In free motion the stiffness is γ·K.
        assert_eq!(rendered_current_ma(&c, 2101, 2000, 5000.0), 50.5);
        // The robot ahead of the operator (operator withdrawing, or robot not blocked) renders nothing.
        assert_eq!(rendered_current_ma(&c, 1000, 2000, 0.0), 0.0);
        assert_eq!(rendered_current_ma(&c, i32::MIN, i32::MAX, 0.0), 0.0);
    }

    #[test]
    fn actuator_command_is_a_wall_ahead_of_the_operator_with_limited_current() {
        let c = cfg();
        assert_eq!(actuator_command(&c, 2000, 0.0), ActuatorCommand { goal_position_ticks: 2000, goal_current_ma: 0 });
        assert_eq!(
            actuator_command(&c, 2000, 505.0),
            ActuatorCommand { goal_position_ticks: 2400, goal_current_ma: 505 }
        );
        assert_eq!(actuator_command(&c, 2000, 1e9).goal_current_ma, 1000);
        assert_eq!(actuator_command(&c, 2000, f32::NAN).goal_current_ma, 0);
        assert_eq!(actuator_command(&c, 2000, -50.0).goal_current_ma, 0);
    }

    #[test]
    fn ema_step_response_follows_alpha() {
        let mut f = ThumbAngleFilter::new(0.1);
        assert_eq!(f.update(1000), 1000.0);
        // A step of 1000 ticks: after k samples the output has covered 1 − 0.9^k of it.
        let mut y = 0.0;
        for k in 1..=22 {
            y = f.update(2000);
            let expected = 1000.0 + 1000.0 * (1.0 - 0.9f32.powi(k));
            assert!((y - expected).abs() < 0.01, "sample {k}: {y} vs {expected}");
        }
        assert!(y > 1900.0, "90 % after 22 samples (ln 0.1 / ln 0.9)");
        let mut f = ThumbAngleFilter::new(1.0);
        f.update(0);
        assert_eq!(f.update(300), 300.0, "α = 1 passes the input through");
    }

    #[test]
    fn unwrap_crosses_zero_without_a_jump() {
        let mut f = ThumbAngleFilter::new(1.0);
        assert_eq!(f.update(4090), 4090.0);
        assert_eq!(f.update(5), 4101.0);
        assert_eq!(f.update(4095), 4095.0);
        assert_eq!(f.update(4000), 4000.0);
        // And downward through zero.
        let mut f = ThumbAngleFilter::new(1.0);
        f.update(3);
        assert_eq!(f.update(4094), -2.0);
        // Filtering a signal that hovers around the wrap must not drift toward the middle of the range.
        let mut f = ThumbAngleFilter::new(0.1);
        f.update(4095);
        for i in 0..100 {
            f.update(if i % 2 == 0 { 1 } else { 4095 });
        }
        let y = f.update(0);
        assert!((y - 4096.0).abs() < 2.0, "{y}");
    }

    #[test]
    fn align_turn_picks_the_turn_nearest_the_reference() {
        let mut f = ThumbAngleFilter::new(0.1);
        f.update(200);
        f.align_turn(4250);
        assert_eq!(f.update(200), 4296.0);
        let mut f = ThumbAngleFilter::new(0.1);
        f.update(3950);
        f.align_turn(4250);
        assert_eq!(f.update(3950), 3950.0);
    }
}
