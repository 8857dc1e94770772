//! The simulated DEX-Mouse glove: the real firmware core ([`dexmouse_firmware_core`]) driving five virtual
//! XL330-M077-T actuators over Dynamixel Protocol 2.0 (the very bytes the STM32 sends), a simulated AS5600 and a
//! simulated operator, speaking the real serial protocol to the host on a pseudo-terminal.
//!
//! # Layout
//! - [`operator`]: the scripted operator: fingers as loads on the virtual actuators, the passive thumb abduction.
//! - [`SimGlove`]: one cycle at a time, sans-io: bytes from the host in, bytes to the host out.
//! - [`run`]: the loop at the firmware's rate.
//! - [`dexmouse_rt::sched`]: the loop thread's scheduling priority.

pub mod operator;

use std::future::Future;
use std::io::{Read, Write};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags};

use dexmouse_dynamixel::control_table::{XL330_M077, baud_rate_code, items};
use dexmouse_dynamixel::virtual_bus::{Reply, VirtualBus};
use dexmouse_dynamixel::virtual_servo::VirtualServo;
use dexmouse_firmware_core::actuators::{ActuatorConfig, ActuatorError, Actuators, ServoLink};
use dexmouse_firmware_core::{ControlConfig, GloveCore, Sensors, no_force_commands};
use dexmouse_protocol::codec::decode;
use dexmouse_protocol::frame::{FrameDecoder, MAX_FRAME, encode_message};
use dexmouse_protocol::glove::GloveChannel;
use dexmouse_protocol::link::{GloveMessage, HostMessage};
use dexmouse_rt::Shutdown;
pub use operator::Script;
use operator::{OperatorFinger, ThumbAbduction};

/// The simulator's firmware version.
pub const FIRMWARE_VERSION: [u8; 3] = [0, 1, 0];

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The control configuration is invalid.
    #[error("invalid control configuration: {0}")]
    Config(#[from] dexmouse_firmware_core::control::ConfigError),
    /// The virtual actuators did not accept the firmware's start-up configuration.
    #[error("configuring the actuators: {0:?}")]
    Actuators(ActuatorError<std::convert::Infallible>),
}

/// How the simulated glove behaves.
#[derive(Debug, Clone)]
pub struct SimGloveConfig {
    /// The id reported in the handshake.
    pub device_id: u32,
    /// The firmware's control law and loop rate.
    pub control: ControlConfig,
    /// The operator's scripted motion.
    pub script: Script,
    /// Inject a burst of garbage (random bytes and a frame with a bad checksum) after every this many state
    /// frames, to exercise the host's resynchronisation.
    pub garbage_every_frames: Option<u32>,
    /// Seed of the encoder noise and garbage.
    pub seed: u64,
    /// Peak-to-peak noise of the AS5600 reading, ticks.
    pub encoder_noise_ticks: u16,
    /// Raise the loop thread's priority in [`run`] (`SCHED_FIFO` where allowed, see [`dexmouse_rt::sched`]). Off by default: a
    /// simulator does not take real-time priority on a shared machine unless asked (at 1 kHz on a busy machine a
    /// normal thread misses deadlines; at 100 Hz it keeps them).
    pub realtime: bool,
}

impl Default for SimGloveConfig {
    fn default() -> Self {
        Self {
            device_id: 0xD3_0001,
            control: ControlConfig::default(),
            script: Script::default(),
            garbage_every_frames: None,
            seed: 1,
            encoder_noise_ticks: 4,
            realtime: false,
        }
    }
}

/// What the simulated glove did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SimStats {
    /// Valid state frames sent.
    pub state_frames: u64,
    /// Garbage bursts injected.
    pub garbage_bursts: u64,
    /// Host messages received and understood.
    pub host_messages: u64,
    /// Feedback messages received.
    pub feedback_messages: u64,
    /// Host frames that failed framing, checksum or decoding.
    pub host_errors: u64,
    /// State frames sent while an actuator rendered force.
    pub engaged_frames: u64,
    /// Frames that could not be written because nobody read the port.
    pub unread_drops: u64,
    /// Cycles whose actuator read or write failed.
    pub actuator_errors: u64,
    /// Deadlines the loop missed (its cycle ran past the next cycle's start), as the state frames report them.
    pub loop_overruns: u64,
    /// 1 if [`run`]'s loop ran under `SCHED_FIFO` ([`dexmouse_rt::sched::raise_loop_priority`]), else 0.
    pub sched_fifo: u64,
}

/// The glove's servo bus, in memory: the firmware core's packets go to five virtual XL330s.
pub struct SimLink {
    bus: VirtualBus,
    now: Duration,
    replies: Vec<Reply>,
    pending: std::collections::VecDeque<u8>,
}

impl SimLink {
    /// The bus's servos.
    pub fn servos(&self) -> &[VirtualServo] {
        self.bus.servos()
    }
}

impl ServoLink for SimLink {
    type Error = std::convert::Infallible;
    async fn send(&mut self, bytes: &[u8]) -> Result<(), Self::Error> {
        let _ = self.bus.receive(self.now, bytes, &mut self.replies);
        for r in self.replies.drain(..) {
            self.pending.extend(r.bytes);
        }
        Ok(())
    }
    async fn receive(&mut self, buf: &mut [u8], _timeout_us: u32) -> Result<usize, Self::Error> {
        let n = buf.len().min(self.pending.len());
        for (b, v) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *b = v;
        }
        Ok(n)
    }
}

/// Runs a future of the firmware core on the simulated bus to completion. [`SimLink`] answers at once, so the
/// future is ready on its first poll; polling again is only a fallback.
fn ready<F: Future>(fut: F) -> F::Output {
    let mut fut = std::pin::pin!(fut);
    let mut cx = Context::from_waker(Waker::noop());
    loop {
        if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
            return v;
        }
        std::thread::yield_now();
    }
}

/// The glove, one cycle at a time, with no I/O.
pub struct SimGlove {
    cfg: SimGloveConfig,
    core: GloveCore,
    actuators: Actuators<SimLink>,
    thumb: ThumbAbduction,
    sensors: Sensors,
    decoder: FrameDecoder,
    rng: u64,
    stats: SimStats,
}

impl SimGlove {
    /// A glove at rest, its actuators configured by the firmware as at boot.
    pub fn new(cfg: SimGloveConfig) -> Result<Self, SimError> {
        let core = GloveCore::new(cfg.device_id, FIRMWARE_VERSION, cfg.control)?;
        let act_cfg = ActuatorConfig::default();
        let code = baud_rate_code(act_cfg.baud_bps).unwrap_or(6);
        let start = cfg.script.targets_ticks(0.0);
        let servos = act_cfg
            .ids
            .iter()
            .zip(GloveChannel::ALL)
            .map(|(&id, channel)| {
                let mut s = VirtualServo::new(&XL330_M077, id);
                // Wired and set up at the factory for the glove's bus.
                let _ = s.write(Duration::ZERO, items::BAUD_RATE.address, &[code]);
                s.set_position_ticks(start[channel.index()]);
                s.set_load(Some(Box::new(OperatorFinger::new(cfg.script, channel))));
                s
            })
            .collect();
        let link = SimLink {
            bus: VirtualBus::new(servos, act_cfg.baud_bps),
            now: Duration::ZERO,
            replies: Vec::new(),
            pending: Default::default(),
        };
        let mut actuators = Actuators::new(link, act_cfg);
        ready(actuators.configure()).map_err(SimError::Actuators)?;
        Ok(Self {
            thumb: ThumbAbduction::new(cfg.script),
            sensors: Sensors::default(),
            actuators,
            rng: cfg.seed | 1,
            cfg,
            core,
            decoder: FrameDecoder::new(),
            stats: SimStats::default(),
        })
    }

    /// The virtual actuators.
    pub fn servos(&self) -> &[VirtualServo] {
        self.actuators.link().servos()
    }

    /// What happened so far.
    pub fn stats(&self) -> SimStats {
        self.stats
    }

    /// The firmware core (for its configuration and connection state).
    pub fn core(&self) -> &GloveCore {
        &self.core
    }

    fn next_random(&mut self) -> u64 {
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        self.rng
    }

    /// Takes bytes received from the host at `now_us`; replies (handshake) are appended to `out`.
    pub fn receive(&mut self, now_us: u64, mut input: &[u8], out: &mut Vec<u8>) {
        while !input.is_empty() {
            let (used, frame) = self.decoder.push(input);
            input = &input[used..];
            let msg = match frame {
                None => continue,
                Some(Err(_)) => {
                    self.stats.host_errors += 1;
                    continue;
                }
                Some(Ok(payload)) => match decode::<HostMessage>(payload) {
                    Ok(msg) => msg,
                    Err(_) => {
                        self.stats.host_errors += 1;
                        continue;
                    }
                },
            };
            self.stats.host_messages += 1;
            if matches!(msg, HostMessage::Feedback(_)) {
                self.stats.feedback_messages += 1;
            }
            if let Some(reply) = self.core.on_host_message(now_us, msg) {
                push_frame(&reply, out);
            }
        }
    }

    /// Runs one firmware cycle at `now_us`: advances the physics, reads the sensors, runs the control law, applies
    /// the commands (torque on once a host completed the handshake), and appends the state frame (and any injected
    /// garbage) to `out`. Call [`SimGlove::finish_cycle`] when the cycle's output is written.
    pub fn cycle(&mut self, now_us: u64, out: &mut Vec<u8>) {
        self.actuators.link_mut().now = Duration::from_micros(now_us);
        let read_ok = match ready(self.actuators.read()) {
            Ok(readings) => {
                for (i, r) in readings.iter().enumerate() {
                    self.sensors.position_ticks[i] = r.position_ticks;
                    self.sensors.current_ma[i] = r.current_ma;
                }
                true
            }
            Err(_) => {
                self.stats.actuator_errors += 1;
                false
            }
        };
        let abduction = self.thumb.advance_to(now_us);
        let noise = if self.cfg.encoder_noise_ticks == 0 {
            0
        } else {
            (self.next_random() % u64::from(self.cfg.encoder_noise_ticks + 1)) as i64
                - i64::from(self.cfg.encoder_noise_ticks / 2)
        };
        self.sensors.thumb_abduction_raw_ticks = (abduction.round() as i64 + noise).rem_euclid(4096) as u16;
        // The simulated AS5600 always sees its magnet in range and answers.
        self.sensors.thumb_encoder = Default::default();
        let mut step = self.core.step(now_us, &self.sensors);
        if !read_ok {
            step.commands = no_force_commands(&self.sensors.position_ticks);
        }
        if ready(self.actuators.set_torque(step.torque_enabled, now_us)).is_err() {
            self.stats.actuator_errors += 1;
        }
        if ready(self.actuators.write_commands(&step.commands)).is_err() {
            self.stats.actuator_errors += 1;
        }
        if let Some(state) = step.state {
            if state.feedback.engaged_mask != 0 {
                self.stats.engaged_frames += 1;
            }
            push_frame(&GloveMessage::State(state), out);
            self.stats.state_frames += 1;
            if let Some(n) = self.cfg.garbage_every_frames
                && n > 0
                && self.stats.state_frames.is_multiple_of(u64::from(n))
            {
                self.inject_garbage(out);
            }
        }
    }

    /// Ends the cycle whose work (including writing its output) finished at `now_us`; returns when the next cycle
    /// is due, in µs on the same clock. The firmware's own schedule: a cycle that ran past the next deadline skips
    /// it and counts an overrun in the state frames' timing.
    pub fn finish_cycle(&mut self, now_us: u64) -> u64 {
        let next_us = self.core.finish_cycle(now_us);
        self.stats.loop_overruns = u64::from(self.core.clock().overruns());
        next_us
    }

    fn inject_garbage(&mut self, out: &mut Vec<u8>) {
        self.stats.garbage_bursts += 1;
        let len = 1 + (self.next_random() % 40) as usize;
        for _ in 0..len {
            out.push(self.next_random() as u8);
        }
        out.push(0);
        // A well-formed frame whose checksum is wrong.
        let start = out.len();
        push_frame(&GloveMessage::Refused { glove_protocol_version: 0, host_protocol_version: 0 }, out);
        if out.len() >= start + 2 {
            out[start + 1] ^= 0x5A;
            if out[start + 1] == 0 {
                out[start + 1] = 0x01;
            }
        }
    }
}

/// Appends `msg` as one frame to `out`.
pub fn push_frame(msg: &GloveMessage, out: &mut Vec<u8>) {
    let mut frame = [0u8; MAX_FRAME];
    if let Some(n) = encode_message(msg, &mut frame) {
        out.extend_from_slice(&frame[..n]);
    }
}

/// Now on `CLOCK_MONOTONIC`, in ns: the clock [`run`] schedules and sleeps on.
fn monotonic_ns() -> u64 {
    nix::time::clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map_or(0, |t| (t.tv_sec() as u64).saturating_mul(1_000_000_000).saturating_add(t.tv_nsec() as u64))
}

/// Sleeps until `deadline_ns` on `CLOCK_MONOTONIC`, with an absolute `clock_nanosleep`: no drift from computing a
/// relative duration first, and a deadline already past returns at once.
fn sleep_until(deadline_ns: u64) {
    let wake = TimeSpec::from_duration(Duration::from_nanos(deadline_ns));
    while let Err(nix::errno::Errno::EINTR) =
        nix::time::clock_nanosleep(ClockId::CLOCK_MONOTONIC, ClockNanosleepFlags::TIMER_ABSTIME, &wake)
    {}
}

/// Runs `glove` on `port` at its loop rate until `shutdown` is set. Returns the final stats.
///
/// The port must not block on reads (a zero or very short timeout): each cycle drains what the host sent, runs,
/// writes, then sleeps until the next deadline of the firmware's schedule ([`SimGlove::finish_cycle`]), so the
/// state frames report this process's real loop timing. The sleep is absolute on `CLOCK_MONOTONIC`, and this
/// thread's timer slack is set to 1 µs (Linux's default lets every sleep end up to 50 µs late).
///
/// On a busy machine a normal thread that wakes at its deadline waits for a core, so with
/// [`SimGloveConfig::realtime`] the calling thread's priority is first raised with [`dexmouse_rt::sched::raise_loop_priority`] (`SCHED_FIFO` at priority [`dexmouse_rt::sched::FIFO_PRIORITY`] where
/// the process may, else the lowest nice value from [`dexmouse_rt::sched::TARGET_NICE`] up that it may set); the thread keeps it
/// after `run` returns, so call `run` on the thread that exists for the loop. A `SCHED_FIFO` loop cannot starve the
/// machine because it sleeps every cycle until a deadline never before the end of the cycle's work: per period it
/// runs for its busy time only (the state frames' `busy_max_us`), see [`dexmouse_rt::sched`]. The returned
/// [`SimStats::sched_fifo`] tells whether it ran under `SCHED_FIFO`.
pub fn run<P: Read + Write + ?Sized>(glove: &mut SimGlove, port: &mut P, shutdown: &Shutdown) -> SimStats {
    if glove.cfg.realtime {
        glove.stats.sched_fifo = u64::from(dexmouse_rt::sched::raise_loop_priority("the glove's loop").is_fifo());
    }
    if let Err(e) = nix::sys::prctl::set_timerslack(1_000) {
        tracing::warn!("cannot set the loop's timer slack to 1 us ({e}): its deadlines may be late by up to 50 us");
    }
    let start_ns = monotonic_ns();
    let elapsed_us = || monotonic_ns().saturating_sub(start_ns) / 1000;
    let mut inbuf = [0u8; 1024];
    let mut out = Vec::with_capacity(4 * MAX_FRAME);
    while !shutdown.is_triggered() {
        let now_us = elapsed_us();
        // Drain whatever the host sent, bounded so a flooding host cannot stall the loop.
        for _ in 0..16 {
            match port.read(&mut inbuf) {
                Ok(n) if n > 0 => glove.receive(now_us, &inbuf[..n], &mut out),
                _ => break,
            }
        }
        glove.cycle(now_us, &mut out);
        if !out.is_empty() {
            if port.write_all(&out).and_then(|()| port.flush()).is_err() {
                glove.stats.unread_drops += 1;
            }
            out.clear();
        }
        let next_us = glove.finish_cycle(elapsed_us());
        sleep_until(start_ns.saturating_add(next_us.saturating_mul(1000)));
    }
    glove.stats()
}

#[cfg(test)]
#[path = "sim_tests.rs"]
mod tests;
