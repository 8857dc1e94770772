//! The motor-and-load model of [`VirtualServo`]: one physics step at a time (see the parent module's docs).

use super::*;

impl VirtualServo {
    /// Moves the profile one step toward `goal` (position, or velocity when `of_velocity`).
    pub(super) fn profile(&mut self, goal: f64, h: f64, of_velocity: bool) {
        let unit = f64::from(ct::TICKS_S_PER_VELOCITY_UNIT);
        let accel = f64::from(self.get(&items::PROFILE_ACCELERATION)) * f64::from(ct::TICKS_S2_PER_ACCELERATION_UNIT);
        let limit_accel =
            |from: f64, to: f64| if accel > 0.0 { from + (to - from).clamp(-accel * h, accel * h) } else { to };
        if of_velocity {
            self.traj_ticks_per_s = limit_accel(self.traj_ticks_per_s, goal);
            self.traj_ticks = self.present_ticks();
            return;
        }
        let pv = f64::from(self.get(&items::PROFILE_VELOCITY)) * unit;
        let d = goal - self.traj_ticks;
        if d == 0.0 || (pv == 0.0 && accel == 0.0) {
            (self.traj_ticks, self.traj_ticks_per_s) = (goal, 0.0);
            return;
        }
        let mut speed = if pv > 0.0 { pv } else { f64::INFINITY };
        if accel > 0.0 {
            speed = speed.min((2.0 * accel * d.abs()).sqrt());
        }
        self.traj_ticks_per_s = limit_accel(self.traj_ticks_per_s, speed.copysign(d));
        let next = self.traj_ticks + self.traj_ticks_per_s * h;
        if (next - goal) * d >= 0.0 {
            (self.traj_ticks, self.traj_ticks_per_s) = (goal, 0.0);
        } else {
            self.traj_ticks = next;
        }
    }

    /// One physics step from `sim_time`.
    pub(super) fn step(&mut self) {
        let t = self.sim_time;
        let h = PHYSICS_STEP.as_secs_f64();
        let torque = self.torque_enabled();
        let wd = self.get(&items::BUS_WATCHDOG);
        if torque && wd > 0 && t.saturating_sub(self.last_instruction) >= Duration::from_millis(20 * wd as u64) {
            self.expire_watchdog();
        }
        let m = self.operating_mode();
        let model_limit = f64::from(self.model.current_limit_ma);
        let current_limit = f64::from(self.get(&items::CURRENT_LIMIT));
        let goal_pwm = f64::from(self.get(&items::GOAL_PWM)) / f64::from(ct::PWM_FULL_SCALE);
        let pwm_clip = goal_pwm.abs() * model_limit;
        if !torque || m == mode::CURRENT || m == mode::PWM {
            (self.traj_ticks, self.traj_ticks_per_s) = (self.present_ticks(), 0.0);
        }
        // Drive current I = clip(a − c_v·v1, ±clip), v1 the step's end velocity.
        let (a, c_v, clip) = if !torque {
            (0.0, 0.0, 0.0)
        } else if mode::is_position(m) {
            self.profile(f64::from(self.get(&items::GOAL_POSITION)), h, false);
            let kp = self.getf(&items::POSITION_P_GAIN) / 128.0 * POSITION_P_MA_PER_TICK;
            let kd = self.getf(&items::POSITION_D_GAIN) / 16.0 * POSITION_D_MA_S_PER_TICK;
            let mut clip = current_limit.min(pwm_clip);
            if m == mode::CURRENT_BASED_POSITION {
                clip = clip.min(self.getf(&items::GOAL_CURRENT).abs());
            }
            (kp * (self.traj_ticks - self.present_ticks()), kp * h + kd, clip)
        } else if m == mode::VELOCITY {
            let goal = self.getf(&items::GOAL_VELOCITY) * f64::from(ct::TICKS_S_PER_VELOCITY_UNIT);
            self.profile(goal, h, true);
            let kv = self.getf(&items::VELOCITY_P_GAIN) / 128.0 * VELOCITY_P_MA_S_PER_TICK;
            (kv * self.traj_ticks_per_s, kv, current_limit.min(pwm_clip))
        } else if m == mode::CURRENT {
            (self.getf(&items::GOAL_CURRENT), 0.0, current_limit.min(pwm_clip))
        } else {
            (goal_pwm * model_limit, 0.0, model_limit)
        };
        let (q0, v0) = (self.q_ticks, self.v_ticks_per_s);
        let (ext, k, c) = match self.load.as_mut() {
            Some(load) => {
                let ext = finite_or_zero(load.external_ma(t, q0, v0), -BOUND);
                (
                    ext,
                    finite_or_zero(load.stiffness_ma_per_tick(q0), 0.0),
                    finite_or_zero(load.damping_ma_s_per_tick(q0), 0.0),
                )
            }
            None => (0.0, 0.0, 0.0),
        };
        // b·v1 = I + ext − k·h·v1 − c·(v1 − v0)  ⇒  d·v1 = I + r.
        let d = self.damping_ma_s_per_tick() + k * h + c;
        let r = ext + c * v0;
        let mut v1 = (a + r) / (d + c_v);
        let mut i = a - c_v * v1;
        if i.abs() > clip {
            i = clip.copysign(i);
            v1 = (i + r) / d;
        }
        let v_max = f64::from(self.model.no_load_ticks_per_s());
        v1 = v1.clamp(-v_max, v_max);
        let mut q1 = q0 + h * v1;
        if torque && m == mode::POSITION {
            let offset = f64::from(self.get(&items::HOMING_OFFSET));
            // Never further outside the limits (an output that starts outside is not teleported in).
            let lo = (self.getf(&items::MIN_POSITION_LIMIT) - offset).min(q0);
            let hi = (self.getf(&items::MAX_POSITION_LIMIT) - offset).max(q0);
            if lo <= hi {
                q1 = q1.clamp(lo, hi);
                v1 = (q1 - q0) / h;
                i = (a - c_v * v1).clamp(-clip, clip);
            }
        }
        (self.q_ticks, self.v_ticks_per_s, self.current_ma) = (q1, v1, i);
    }

    /// Writes the present values into the table.
    pub(super) fn refresh(&mut self) {
        let unit = f64::from(ct::TICKS_S_PER_VELOCITY_UNIT);
        let present = self.present_ticks();
        let pwm = self.current_ma / f64::from(self.model.current_limit_ma) * f64::from(ct::PWM_FULL_SCALE);
        let moving = self.v_ticks_per_s.abs() > f64::from(self.get(&items::MOVING_THRESHOLD)) * unit;
        let (in_position, ongoing) = if mode::is_position(self.operating_mode()) {
            let goal = f64::from(self.get(&items::GOAL_POSITION));
            ((goal - present).abs() <= IN_POSITION_TICKS, self.traj_ticks != goal)
        } else {
            let goal = f64::from(self.get(&items::GOAL_VELOCITY)) * unit;
            (false, self.operating_mode() == mode::VELOCITY && self.traj_ticks_per_s != goal)
        };
        let ongoing = ongoing && self.torque_enabled();
        self.set(&items::PRESENT_POSITION, round_i32(present));
        self.set(&items::PRESENT_VELOCITY, round_i32(self.v_ticks_per_s / unit));
        self.set(&items::PRESENT_CURRENT, round_i32(self.current_ma));
        self.set(&items::PRESENT_PWM, round_i32(pwm).clamp(-ct::PWM_FULL_SCALE, ct::PWM_FULL_SCALE));
        self.set(&items::MOVING, i32::from(moving));
        self.set(&items::MOVING_STATUS, i32::from(in_position) | i32::from(ongoing) << 1);
        self.set(&items::REALTIME_TICK, (self.sim_time.as_millis() % 32_768) as i32);
        self.set(&items::VELOCITY_TRAJECTORY, round_i32(self.traj_ticks_per_s / unit));
        self.set(&items::POSITION_TRAJECTORY, round_i32(self.traj_ticks));
        self.set(&items::PRESENT_INPUT_VOLTAGE, INPUT_VOLTAGE_DV);
        self.set(&items::PRESENT_TEMPERATURE, TEMPERATURE_C);
    }
}
