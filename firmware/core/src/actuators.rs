//! The glove's five XL330-M077-T actuators, over Dynamixel Protocol 2.0.
//!
//! Each cycle reads Present Current, Velocity and Position of all five as one 10-byte block from address 126
//! with a single Fast Sync Read, and writes Goal Current and Goal Position with one Sync Write each. Start-up
//! ([`Actuators::configure`]) configures every actuator as DEX-Mouse needs, in the order the control table
//! requires, and leaves the torque off: torque off, Return Delay Time 0 (else every read costs 500 µs per servo),
//! operating mode 5 (current-based position) *before* the gains and limits (switching mode resets them), gains,
//! Goal Current 0, and the Bus Watchdog cleared.
//!
//! [`Actuators::set_torque`] turns the torque on (after the host's handshake, see
//! [`crate::glove::StepOutput::torque_enabled`]) with the Bus Watchdog armed: if the firmware stops talking to the
//! actuators for `bus_watchdog_20ms` × 20 ms, they stop, holding where they are with at most the last Goal Current
//! (zero unless force was being rendered). The board's hardware watchdog then resets the firmware, whose start-up
//! turns the torque off.
//!
//! The board and the simulator implement [`ServoLink`]: bytes out, bytes in with a timeout. Everything else,
//! packets, parsing and timing, is here, so both send exactly the same bytes. The link is async so the board can
//! wait for its DMA transfers without blocking its other tasks; the simulator's link is always ready.

use dexmouse_dynamixel::control_table::{items, mode};
use dexmouse_dynamixel::decode::Decoder;
use dexmouse_dynamixel::packet::{self, BufferTooSmall, inst};
use dexmouse_protocol::glove::ACTUATOR_COUNT;

use crate::control::ActuatorCommand;

/// The half-duplex servo bus, as the board (UART with DMA, single wire) or a simulator provides it.
// The firmware runs on single-threaded executors: the futures need not be `Send`.
#[allow(async_fn_in_trait)]
pub trait ServoLink {
    /// The link's error.
    type Error;
    /// Sends `bytes`, returning once they are on the wire, so that the reply can be received.
    async fn send(&mut self, bytes: &[u8]) -> Result<(), Self::Error>;
    /// Receives into `buf` until it is full or `timeout_us` has passed; returns the byte count.
    async fn receive(&mut self, buf: &mut [u8], timeout_us: u32) -> Result<usize, Self::Error>;
}

/// How the actuators are set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActuatorConfig {
    /// Servo ids of index, middle, ring, little and thumb flexion.
    pub ids: [u8; ACTUATOR_COUNT],
    /// The bus's baud rate (for timeouts).
    pub baud_bps: u32,
    /// Position P gain (control table units; K_P = value / 128).
    pub position_p_gain: u16,
    /// Position D gain (K_D = value / 16).
    pub position_d_gain: u16,
    /// Current Limit, mA (EEPROM; caps every Goal Current in hardware).
    pub current_limit_ma: u16,
    /// Bus Watchdog, in 20 ms units: the actuators stop if no instruction arrives for this long (1..=127).
    pub bus_watchdog_20ms: u8,
}

impl Default for ActuatorConfig {
    fn default() -> Self {
        Self {
            ids: [1, 2, 3, 4, 5],
            baud_bps: 4_000_000,
            position_p_gain: 400,
            position_d_gain: 0,
            current_limit_ma: 1750,
            bus_watchdog_20ms: 5,
        }
    }
}

/// Why talking to the actuators failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActuatorError<E> {
    /// The link failed.
    Link(E),
    /// No complete reply from the servo in time.
    Timeout {
        /// The servo (0xFE for a combined reply).
        id: u8,
    },
    /// The servo reported an error (the status packet's error byte).
    Servo {
        /// The servo.
        id: u8,
        /// Its error byte.
        error: u8,
    },
    /// The servo at this id is not an XL330-M077 (its model number).
    WrongModel {
        /// The servo.
        id: u8,
        /// What it reported.
        model_number: u16,
    },
    /// A request did not fit the transmit buffer (a bug).
    Encode,
}

impl<E> From<BufferTooSmall> for ActuatorError<E> {
    fn from(_: BufferTooSmall) -> Self {
        ActuatorError::Encode
    }
}

/// One actuator's reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServoReading {
    /// Present Current, mA.
    pub current_ma: i16,
    /// Present Velocity, in units of 0.229 rpm.
    pub velocity_raw: i32,
    /// Present Position, ticks.
    pub position_ticks: i32,
}

/// The XL330-M077's model number.
pub const XL330_M077_MODEL: u16 = 1190;
/// Address and length of the block read every cycle: Present Current (2), Velocity (4), Position (4).
pub const READ_BLOCK: (u16, u16) = (126, 10);

/// How long after its wire time a reply may come, in µs: the servo's own turnaround, with Return Delay Time 0.
const REPLY_MARGIN_US: u64 = 500;
/// The longest Return Delay Time, 254 × 2 µs.
const MAX_RETURN_DELAY_US: u64 = 508;

/// The glove's actuators on a [`ServoLink`].
pub struct Actuators<L: ServoLink> {
    link: L,
    cfg: ActuatorConfig,
    decoder: Decoder<256>,
    tx: [u8; 96],
    rx: [u8; 128],
    torque_enabled: bool,
    /// Every Return Delay Time is known to be 0.
    configured: bool,
    /// When [`Actuators::set_torque`] was last called.
    last_cycle_us: Option<u64>,
}

impl<L: ServoLink> Actuators<L> {
    /// The actuators on `link`.
    pub fn new(link: L, cfg: ActuatorConfig) -> Self {
        Self {
            link,
            cfg,
            decoder: Decoder::new(),
            tx: [0; 96],
            rx: [0; 128],
            torque_enabled: false,
            configured: false,
            last_cycle_us: None,
        }
    }

    /// The link.
    pub fn link(&self) -> &L {
        &self.link
    }

    /// The link (e.g. to let a simulator's time advance).
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The configuration.
    pub fn config(&self) -> &ActuatorConfig {
        &self.cfg
    }

    /// Wire time of `bytes` plus a 500 µs margin, in µs; until [`Actuators::configure`] has set every Return
    /// Delay Time to 0, the margin also covers the longest one (254 × 2 µs), as a servo fresh from the factory has.
    fn timeout_us(&self, bytes: usize) -> u32 {
        let margin_us = if self.configured { REPLY_MARGIN_US } else { REPLY_MARGIN_US + MAX_RETURN_DELAY_US };
        (bytes as u64 * 10_000_000 / u64::from(self.cfg.baud_bps.max(1)) + margin_us) as u32
    }

    /// Whether the torque is on (as last set successfully).
    pub fn torque_enabled(&self) -> bool {
        self.torque_enabled
    }

    /// Sends `n` bytes of the transmit buffer and waits for one status packet of `data.len()` data bytes.
    async fn transact(&mut self, id: u8, n: usize, data: &mut [u8]) -> Result<(), ActuatorError<L::Error>> {
        self.link.send(&self.tx[..n]).await.map_err(ActuatorError::Link)?;
        let reply = 11 + data.len();
        let timeout = self.timeout_us(n + reply);
        self.receive(id, reply, timeout, data).await
    }

    async fn receive(
        &mut self,
        id: u8,
        reply: usize,
        timeout_us: u32,
        data: &mut [u8],
    ) -> Result<(), ActuatorError<L::Error>> {
        self.decoder.clear();
        let mut got = 0;
        // One receive of the expected size normally suffices; tolerate a split reply once.
        for _ in 0..2 {
            let want = (reply - got.min(reply)).clamp(1, self.rx.len());
            let n = self.link.receive(&mut self.rx[..want], timeout_us).await.map_err(ActuatorError::Link)?;
            got += n;
            self.decoder.push(&self.rx[..n]);
            if let Some(Ok(p)) = self.decoder.poll() {
                let Some((error, params)) = p.status() else { continue };
                if p.id != id {
                    continue;
                }
                if error & 0x7F != 0 {
                    return Err(ActuatorError::Servo { id, error });
                }
                let k = params.len().min(data.len());
                data[..k].copy_from_slice(&params[..k]);
                return if k == data.len() { Ok(()) } else { Err(ActuatorError::Timeout { id }) };
            }
            if n == 0 {
                break;
            }
        }
        Err(ActuatorError::Timeout { id })
    }

    async fn write(&mut self, id: u8, addr: u16, data: &[u8]) -> Result<(), ActuatorError<L::Error>> {
        let n = packet::write(&mut self.tx, id, inst::WRITE, addr, data)?;
        self.transact(id, n, &mut []).await
    }

    /// Configures every actuator for DEX-Mouse and leaves the torque off, with no force (Goal Current 0).
    ///
    /// First every actuator is pinged (it must be an XL330-M077) and its torque turned off, so that after a reset
    /// of the board none keeps holding while the others are configured; then each is configured.
    pub async fn configure(&mut self) -> Result<(), ActuatorError<L::Error>> {
        let cfg = self.cfg;
        self.torque_enabled = false;
        self.configured = false;
        for id in cfg.ids {
            let n = packet::ping(&mut self.tx, id)?;
            let mut info = [0u8; 3];
            self.transact(id, n, &mut info).await?;
            let model_number = u16::from_le_bytes([info[0], info[1]]);
            if model_number != XL330_M077_MODEL {
                return Err(ActuatorError::WrongModel { id, model_number });
            }
            self.write(id, items::TORQUE_ENABLE.address, &[0]).await?;
        }
        for id in cfg.ids {
            // EEPROM (torque off): no reply delay, mode 5 before anything it resets, the hardware current cap.
            self.write(id, items::RETURN_DELAY_TIME.address, &[0]).await?;
            self.write(id, items::OPERATING_MODE.address, &[mode::CURRENT_BASED_POSITION]).await?;
            self.write(id, items::CURRENT_LIMIT.address, &cfg.current_limit_ma.to_le_bytes()).await?;
            // RAM, after the mode switch that resets it.
            self.write(id, items::POSITION_P_GAIN.address, &cfg.position_p_gain.to_le_bytes()).await?;
            self.write(id, items::POSITION_I_GAIN.address, &0u16.to_le_bytes()).await?;
            self.write(id, items::POSITION_D_GAIN.address, &cfg.position_d_gain.to_le_bytes()).await?;
            self.write(id, items::PROFILE_VELOCITY.address, &0u32.to_le_bytes()).await?;
            self.write(id, items::PROFILE_ACCELERATION.address, &0u32.to_le_bytes()).await?;
            self.write(id, items::GOAL_CURRENT.address, &0i16.to_le_bytes()).await?;
            // Clear a watchdog that expired earlier (it must be written 0 before it can be armed again).
            self.write(id, items::BUS_WATCHDOG.address, &[0]).await?;
        }
        self.configured = true;
        Ok(())
    }

    /// Turns every actuator's torque on, with the Bus Watchdog armed, or off; call it once per cycle, at `now_us`.
    ///
    /// Does nothing if the torque already is as asked, except after a gap between calls of more than half the Bus
    /// Watchdog time: the loop stalled, the watchdog may have stopped the actuators (refusing Goal writes until it
    /// is cleared), so it is cleared and armed again. After a failure the state is unchanged, so the next call
    /// retries.
    pub async fn set_torque(&mut self, on: bool, now_us: u64) -> Result<(), ActuatorError<L::Error>> {
        let watchdog_us = u64::from(self.cfg.bus_watchdog_20ms) * 20_000;
        let stalled = self.last_cycle_us.is_some_and(|t| now_us.saturating_sub(t) > watchdog_us / 2);
        self.last_cycle_us = Some(now_us);
        if on == self.torque_enabled && !(on && stalled) {
            return Ok(());
        }
        let cfg = self.cfg;
        for id in cfg.ids {
            if on {
                // Clear an expired watchdog, enable torque, arm the watchdog (it only runs with torque on).
                self.write(id, items::BUS_WATCHDOG.address, &[0]).await?;
                self.write(id, items::TORQUE_ENABLE.address, &[1]).await?;
                self.write(id, items::BUS_WATCHDOG.address, &[cfg.bus_watchdog_20ms]).await?;
            } else {
                self.write(id, items::TORQUE_ENABLE.address, &[0]).await?;
            }
        }
        self.torque_enabled = on;
        Ok(())
    }

    /// Reads all five actuators with one Fast Sync Read of the block at 126.
    pub async fn read(&mut self) -> Result<[ServoReading; ACTUATOR_COUNT], ActuatorError<L::Error>> {
        let ids = self.cfg.ids;
        let (addr, len) = READ_BLOCK;
        let n = packet::sync_read(&mut self.tx, inst::FAST_SYNC_READ, addr, len, &ids)?;
        self.link.send(&self.tx[..n]).await.map_err(ActuatorError::Link)?;
        let reply = 8 + ACTUATOR_COUNT * (usize::from(len) + 4);
        let timeout = self.timeout_us(n + reply);
        let mut params = [0u8; 8 + ACTUATOR_COUNT * 14];
        self.receive(packet::BROADCAST_ID, reply, timeout, &mut params[..reply - 11]).await.map_err(|e| match e {
            // The combined reply's per-servo error bytes are parsed below; only a hard failure is final.
            ActuatorError::Servo { error, .. } => ActuatorError::Servo { id: ids[0], error },
            e => e,
        })?;
        // params: [ID][DATA 10][CRC 2] then [ERR][ID][DATA 10][CRC 2] ... the last block without its CRC.
        let mut out = [ServoReading::default(); ACTUATOR_COUNT];
        let mut at = 0;
        for (k, reading) in out.iter_mut().enumerate() {
            if k > 0 {
                let error = params[at];
                if error & 0x7F != 0 {
                    return Err(ActuatorError::Servo { id: ids[k], error });
                }
                at += 1;
            }
            if params[at] != ids[k] {
                return Err(ActuatorError::Timeout { id: ids[k] });
            }
            let d = &params[at + 1..at + 11];
            *reading = ServoReading {
                current_ma: i16::from_le_bytes([d[0], d[1]]),
                velocity_raw: i32::from_le_bytes([d[2], d[3], d[4], d[5]]),
                position_ticks: i32::from_le_bytes([d[6], d[7], d[8], d[9]]),
            };
            at += 11 + 2;
        }
        Ok(out)
    }

    /// Writes every actuator's Goal Current, then Goal Position, with one Sync Write each.
    pub async fn write_commands(
        &mut self,
        commands: &[ActuatorCommand; ACTUATOR_COUNT],
    ) -> Result<(), ActuatorError<L::Error>> {
        let ids = self.cfg.ids;
        let mut data = [0u8; 4 * ACTUATOR_COUNT];
        for (chunk, c) in data.chunks_exact_mut(2).zip(commands) {
            // Goal Current is signed; ours is a non-negative limit.
            chunk.copy_from_slice(&(c.goal_current_ma.min(i16::MAX as u16) as i16).to_le_bytes());
        }
        let n = packet::sync_write(&mut self.tx, items::GOAL_CURRENT.address, 2, &ids, &data[..2 * ACTUATOR_COUNT])?;
        self.link.send(&self.tx[..n]).await.map_err(ActuatorError::Link)?;
        for (chunk, c) in data.chunks_exact_mut(4).zip(commands) {
            chunk.copy_from_slice(&c.goal_position_ticks.to_le_bytes());
        }
        let n = packet::sync_write(&mut self.tx, items::GOAL_POSITION.address, 4, &ids, &data)?;
        self.link.send(&self.tx[..n]).await.map_err(ActuatorError::Link)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use core::pin::pin;
    use core::task::{Context, Poll, Waker};
    use std::vec::Vec;

    use super::*;

    /// Five XL330s that answer every instruction to them; it records what it was sent and the receive timeouts.
    #[derive(Default)]
    struct ScriptLink {
        /// (instruction, id, address, first data byte) of every instruction.
        sent: Vec<(u8, u8, u16, u8)>,
        timeouts_us: Vec<u32>,
        reply: Vec<u8>,
    }

    impl ServoLink for ScriptLink {
        type Error = ();
        async fn send(&mut self, bytes: &[u8]) -> Result<(), ()> {
            let mut d = Decoder::<256>::new();
            d.push(bytes);
            let Some(Ok(p)) = d.poll() else { return Err(()) };
            let addr = p.params.get(..2).map_or(0, |a| u16::from_le_bytes([a[0], a[1]]));
            self.sent.push((p.instruction, p.id, addr, p.params.get(2).copied().unwrap_or(0)));
            let mut buf = [0u8; 64];
            let n = match p.instruction {
                inst::PING => packet::status(&mut buf, p.id, 0, &[0xA6, 0x04, 52]).map_err(|_| ())?,
                inst::WRITE => packet::status(&mut buf, p.id, 0, &[]).map_err(|_| ())?,
                _ => 0,
            };
            self.reply = buf[..n].to_vec();
            Ok(())
        }
        async fn receive(&mut self, buf: &mut [u8], timeout_us: u32) -> Result<usize, ()> {
            self.timeouts_us.push(timeout_us);
            let n = buf.len().min(self.reply.len());
            buf[..n].copy_from_slice(&self.reply[..n]);
            self.reply.drain(..n);
            Ok(n)
        }
    }

    fn ready<F: Future>(fut: F) -> F::Output {
        let mut fut = pin!(fut);
        match fut.as_mut().poll(&mut Context::from_waker(Waker::noop())) {
            Poll::Ready(v) => v,
            Poll::Pending => panic!("the scripted link never waits"),
        }
    }

    fn actuators() -> Actuators<ScriptLink> {
        Actuators::new(ScriptLink::default(), ActuatorConfig::default())
    }

    #[test]
    fn start_up_turns_every_torque_off_before_configuring_any() {
        let mut a = actuators();
        ready(a.configure()).unwrap();
        let sent = &a.link().sent;
        let first: Vec<_> = sent[..10].iter().map(|&(i, id, addr, _)| (i, id, addr)).collect();
        let mut expected = Vec::new();
        for id in 1..=5 {
            expected.extend([(inst::PING, id, 0), (inst::WRITE, id, items::TORQUE_ENABLE.address)]);
        }
        assert_eq!(first, expected);
        assert!(
            sent.iter().all(|&(i, _, addr, v)| !(i == inst::WRITE && addr == items::TORQUE_ENABLE.address && v != 0))
        );
        assert!(!a.torque_enabled());
    }

    #[test]
    fn replies_may_take_the_factory_return_delay_until_it_is_zero() {
        let mut a = actuators();
        ready(a.configure()).unwrap();
        // The first ping waits the longest Return Delay Time on top of the margin; once configured, only the margin.
        let first = a.link().timeouts_us[0];
        assert!(first >= 500 + 508, "{first} µs");
        a.link_mut().timeouts_us.clear();
        ready(a.set_torque(true, 0)).unwrap();
        assert!(a.link().timeouts_us.iter().all(|&t| (500..1000).contains(&t)), "{:?}", a.link().timeouts_us);
    }

    #[test]
    fn torque_on_clears_then_arms_the_bus_watchdog_and_is_idempotent() {
        let mut a = actuators();
        ready(a.configure()).unwrap();
        a.link_mut().sent.clear();
        ready(a.set_torque(true, 0)).unwrap();
        let writes: Vec<_> = a.link().sent.iter().filter(|s| s.1 == 1).map(|&(_, _, addr, v)| (addr, v)).collect();
        let (watchdog, torque) = (items::BUS_WATCHDOG.address, items::TORQUE_ENABLE.address);
        assert_eq!(writes, [(watchdog, 0), (torque, 1), (watchdog, 5)]);
        assert!(a.torque_enabled());
        // Every cycle after that costs nothing, until a stall longer than half the watchdog's 100 ms.
        let n = a.link().sent.len();
        ready(a.set_torque(true, 10_000)).unwrap();
        ready(a.set_torque(true, 60_000)).unwrap();
        assert_eq!(a.link().sent.len(), n);
        ready(a.set_torque(true, 120_001)).unwrap();
        assert_eq!(a.link().sent.len(), n + 15, "re-armed after 60 ms without a cycle");
        ready(a.set_torque(false, 130_000)).unwrap();
        assert_eq!(a.link().sent.last().map(|s| (s.2, s.3)), Some((torque, 0)));
        assert!(!a.torque_enabled());
    }
}
