//! The arm driver trait and the simulated arm.

use std::time::Duration;

/// What an arm reports each cycle.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ArmReading {
    /// Joint positions, base to tip.
    pub positions_rad: Vec<f64>,
    /// Joint velocities.
    pub velocities_rad_s: Vec<f64>,
    /// Why the arm is not following commands, if it is not (in fault, out of its servoing mode, its feedback
    /// missing): the positions are still the arm's last known ones. Teleoperation holds while it is set.
    pub fault: Option<String>,
}

/// One cycle's command: where every joint should be now, and how fast it is moving there (the feed-forward a
/// position-streaming controller such as Kortex's low-level servoing or Fairino's `ServoJ` can use).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ArmCommand {
    /// Joint position targets.
    pub positions_rad: Vec<f64>,
    /// Joint velocities along the path.
    pub velocities_rad_s: Vec<f64>,
}

/// Why an arm driver failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    /// The command or reading has the wrong number of joints.
    #[error("expected {expected} joints, got {got}")]
    JointCount {
        /// The arm's joints.
        expected: usize,
        /// Given.
        got: usize,
    },
    /// A NaN or infinite command.
    #[error("joint {0} command is not finite")]
    NonFinite(usize),
    /// The arm or its link failed.
    #[error("arm: {0}")]
    Device(String),
}

/// An arm streamed joint positions at a fixed rate (1 kHz for the Kinova Gen3's low-level servoing, 125 Hz for
/// the Fairino FR5's `ServoJ`). `now` is the time since the agent started: drivers must not read a clock of
/// their own for control decisions.
///
/// A real driver maps this onto its protocol: Kortex `BaseCyclic.Refresh(Command) → Feedback` each cycle
/// (positions in degrees, `frame_id` wrapping at 65535) returns the reading with the command; Fairino streams
/// `ServoJ` over XML-RPC or UDP and reads state from its CNDE stream.
pub trait ArmDriver: Send {
    /// The number of joints.
    fn joint_count(&self) -> usize;
    /// The arm's state now.
    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError>;
    /// Sends this cycle's command.
    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError>;
    /// What the link to the arm counted (missed and late feedback, error answers), for the agent's stats.
    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }
}

impl<D: ArmDriver + ?Sized> ArmDriver for Box<D> {
    fn joint_count(&self) -> usize {
        (**self).joint_count()
    }
    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError> {
        (**self).read(now)
    }
    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        (**self).command(now, command)
    }
    fn link_counters(&self) -> Vec<(&'static str, u64)> {
        (**self).link_counters()
    }
}

/// A simulated arm: each joint is a position servo (a critically damped second-order response with the given
/// bandwidth, like a stiff joint controller) that also respects the joint's velocity limit.
#[derive(Debug, Clone)]
pub struct SimArm {
    q: Vec<f64>,
    v: Vec<f64>,
    target: Vec<f64>,
    target_v: Vec<f64>,
    max_velocity_rad_s: Vec<f64>,
    bandwidth_rad_s: f64,
    last: Option<Duration>,
    /// Commands received.
    pub commands: u64,
}

impl SimArm {
    /// An arm at `start_rad` with per-joint velocity limits; `bandwidth_rad_s` is the servo's natural frequency.
    pub fn new(start_rad: Vec<f64>, max_velocity_rad_s: Vec<f64>, bandwidth_rad_s: f64) -> Self {
        let n = start_rad.len();
        Self {
            target: start_rad.clone(),
            q: start_rad,
            v: vec![0.0; n],
            target_v: vec![0.0; n],
            max_velocity_rad_s,
            bandwidth_rad_s,
            last: None,
            commands: 0,
        }
    }

    fn advance(&mut self, now: Duration) {
        let Some(last) = self.last.replace(now) else { return };
        let mut dt = now.saturating_sub(last).as_secs_f64();
        let w = self.bandwidth_rad_s;
        // Sub-steps of at most 0.5 ms keep the integration stable for any call rate.
        while dt > 0.0 {
            let h = dt.min(5e-4);
            dt -= h;
            for i in 0..self.q.len() {
                let a = w * w * (self.target[i] - self.q[i]) + 2.0 * w * (self.target_v[i] - self.v[i]);
                let vmax = self.max_velocity_rad_s[i];
                self.v[i] = (self.v[i] + a * h).clamp(-vmax, vmax);
                self.q[i] += self.v[i] * h;
            }
        }
    }
}

impl ArmDriver for SimArm {
    fn joint_count(&self) -> usize {
        self.q.len()
    }

    fn read(&mut self, now: Duration) -> Result<ArmReading, ArmError> {
        self.advance(now);
        Ok(ArmReading { positions_rad: self.q.clone(), velocities_rad_s: self.v.clone(), fault: None })
    }

    fn command(&mut self, now: Duration, command: &ArmCommand) -> Result<(), ArmError> {
        self.advance(now);
        let n = self.q.len();
        if command.positions_rad.len() != n || command.velocities_rad_s.len() != n {
            return Err(ArmError::JointCount { expected: n, got: command.positions_rad.len() });
        }
        self.target.copy_from_slice(&command.positions_rad);
        self.target_v.copy_from_slice(&command.velocities_rad_s);
        self.commands += 1;
        Ok(())
    }
}
