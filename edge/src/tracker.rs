//! The simulated wrist tracker: the `tracker` agent of a rig without a VIVE Ultimate Tracker.
//!
//! It publishes [`WristPose`] on `dexmouse/<rig>/wrist/pose` at its rate, as the VIVE bridge in
//! `deploy/vive-bridge/` does from SteamVR, and serves the same clock, config and health keys. The motion is
//! scripted and deterministic in time: the hand rests, then draws a horizontal figure eight while the wrist
//! rolls and pitches, rests again at the turning points, and repeats. Tracking loss can be scripted too
//! (`lose_tracking`): the pose is then published with `tracked = false`, as SteamVR reports an occluded tracker.

use std::f64::consts::TAU;
use std::time::{Duration, Instant};

use dexmouse_net::AgentScaffold;
use dexmouse_net::contracts::SimTrackerDescription;
use dexmouse_net::telemetry::AgentStats;
use dexmouse_net::{NetError, Qos, RigKeys, Shutdown, TypedPublisher, unix_now_ns};
use dexmouse_protocol::net::{LinkState, WristPose};

/// The tracker agent's name (its clock, config and health keys).
pub const AGENT: &str = dexmouse_net::keys::agents::TRACKER;

/// How the simulated tracker runs.
#[derive(Debug, Clone)]
pub struct SimTrackerConfig {
    /// The rig's keys.
    pub keys: RigKeys,
    /// Poses per second.
    pub rate_hz: f64,
    /// Where the hand rests, in the tracker's world frame (m).
    pub center_m: [f64; 3],
    /// Half the figure eight's width (m); its depth is half of that, its height swing a quarter.
    pub amplitude_m: f64,
    /// Seconds for one figure eight.
    pub period_s: f64,
    /// Rest before the motion starts (s).
    pub rest_s: f64,
    /// Wrist roll and pitch amplitude (rad).
    pub wrist_rad: f64,
    /// Report the tracker as not tracked from `.0` for `.1` (seconds since start).
    pub lose_tracking: Option<(f64, f64)>,
}

impl SimTrackerConfig {
    /// Defaults: 100 Hz, at (0.3, 0, 1.0) m, an 8 cm figure eight every 6 s after 1 s of rest, 15° of wrist motion.
    pub fn new(keys: RigKeys) -> Self {
        Self {
            keys,
            rate_hz: 100.0,
            center_m: [0.3, 0.0, 1.0],
            amplitude_m: 0.04,
            period_s: 6.0,
            rest_s: 1.0,
            wrist_rad: 15f64.to_radians(),
            lose_tracking: None,
        }
    }

    /// The scripted pose at `t_s`: position and a unit quaternion x, y, z, w.
    pub fn pose_at(&self, t_s: f64) -> ([f64; 3], [f64; 4]) {
        let moving = (t_s - self.rest_s).max(0.0);
        let phase = TAU * moving / self.period_s;
        // Ease in over the first second so the motion starts from rest.
        let ease = (moving / 1.0).min(1.0);
        let ease = ease * ease * (3.0 - 2.0 * ease);
        let a = self.amplitude_m * ease;
        let [cx, cy, cz] = self.center_m;
        let p = [cx + 0.5 * a * (2.0 * phase).sin(), cy + a * phase.sin(), cz + 0.25 * a * (1.0 - phase.cos())];
        let (roll, pitch) = (self.wrist_rad * ease * phase.sin(), 0.5 * self.wrist_rad * ease * (2.0 * phase).sin());
        // q = Rx(roll) then Ry(pitch) applied in the world (q = qy * qx).
        let (sr, cr) = (0.5 * roll).sin_cos();
        let (sp, cp) = (0.5 * pitch).sin_cos();
        let q = [cp * sr, sp * cr, -sp * sr, cp * cr];
        (p, q)
    }

    fn validate(&self) -> Result<(), NetError> {
        let ok = self.rate_hz.is_finite()
            && (1.0..=2000.0).contains(&self.rate_hz)
            && self.period_s.is_finite()
            && self.period_s > 0.1
            && self.amplitude_m.is_finite()
            && (0.0..=1.0).contains(&self.amplitude_m)
            && self.center_m.iter().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(NetError::Config("sim tracker: rate 1..=2000 Hz, period > 0.1 s, amplitude 0..=1 m".into()))
        }
    }
}

/// Publishes the scripted pose until `shutdown`; returns the agent's stats.
pub fn run(
    config: SimTrackerConfig,
    session: &dexmouse_net::Session,
    shutdown: &Shutdown,
) -> Result<AgentStats, NetError> {
    config.validate()?;
    let keys = &config.keys;
    let mut publisher = TypedPublisher::<WristPose>::declare(session, &keys.wrist_pose(), Qos::State)?;
    let description = SimTrackerDescription {
        agent: AGENT.into(),
        source: "sim".into(),
        rate_hz: config.rate_hz,
        center_m: config.center_m,
        amplitude_m: config.amplitude_m,
        period_s: config.period_s,
        version: env!("CARGO_PKG_VERSION").into(),
    };
    let mut agent = AgentScaffold::start(session, keys, AGENT, &description)?;
    agent.announce(session)?;
    tracing::info!("simulated tracker for rig {:?} at {} Hz", keys.rig(), config.rate_hz);
    let period = Duration::from_secs_f64(1.0 / config.rate_hz);
    let start = Instant::now();
    let mut next = start;
    let mut untracked = 0u64;
    while !shutdown.is_triggered() {
        next += period;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        let t = start.elapsed().as_secs_f64();
        let (position_m, orientation_xyzw) = config.pose_at(t);
        let tracked = !config.lose_tracking.is_some_and(|(from, len)| t >= from && t < from + len);
        untracked += u64::from(!tracked);
        let pose = WristPose {
            header: publisher.next_header(unix_now_ns()),
            frame_id: "sim_world".into(),
            source_id: "sim:figure-eight".into(),
            position_m,
            orientation_xyzw,
            tracked,
        };
        let _ = publisher.put(&pose);
        let link = if tracked { LinkState::Up } else { LinkState::Stale };
        agent.health(Instant::now(), link, || {
            vec![("poses".into(), publisher.sequenced()), ("untracked".into(), untracked)]
        });
    }
    let mut stats = AgentStats::new(AGENT);
    stats.counters.insert("poses".into(), publisher.sequenced());
    stats.counters.insert("untracked".into(), untracked);
    stats.published.insert(publisher.key(), publisher.sequenced());
    agent.finish(&mut stats);
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_script_rests_then_moves_smoothly_with_unit_quaternions() {
        let c = SimTrackerConfig::new(RigKeys::new("t").unwrap());
        let (p0, q0) = c.pose_at(0.0);
        assert_eq!(c.pose_at(0.5), (p0, q0), "at rest during rest_s");
        assert_eq!(q0, [0.0, 0.0, 0.0, 1.0]);
        let mut prev = p0;
        let mut max_dist = 0.0f64;
        for k in 1..2000 {
            let t = k as f64 * 0.01;
            let (p, q) = c.pose_at(t);
            let step = (0..3).map(|i| (p[i] - prev[i]).powi(2)).sum::<f64>().sqrt();
            assert!(step < 0.002, "a 10 ms step of {step} m at {t} s");
            assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
            max_dist = max_dist.max((0..3).map(|i| (p[i] - p0[i]).powi(2)).sum::<f64>().sqrt());
            prev = p;
        }
        assert!(max_dist > 0.03, "it moves: {max_dist}");
    }
}
