//! Assembling the robot agent from what its command line says: the profile, the hand (simulated, or a Dynamixel
//! hand on a serial port), the arm from a rig config and flags, merged into a [`RobotConfig`] and its [`Devices`].

use std::path::PathBuf;
use std::time::Duration;

use dexmouse_arm::ArmDriver;
use dexmouse_hand::HandDriver;
use dexmouse_hand::dynamixel::{DynamixelHand, DynamixelHandConfig};
use dexmouse_inspire::driver::{Link, RtuLink, TcpLink};
use dexmouse_inspire::{InspireConfig, InspireHand};
use dexmouse_kortex::{KortexArm, KortexConfig};
use dexmouse_net::RigKeys;
use dexmouse_protocol::net::Mode;
use dexmouse_retarget::Profile;

use crate::arm::{ArmSection, ArmSetup, RigConfig};
use crate::{Devices, RobotConfig, RobotError, sim_hand_for};

/// What the robot agent is asked to drive, as its command line says it.
#[derive(Debug, Clone)]
pub struct RobotOptions {
    /// The rig's name.
    pub rig: String,
    /// The hand profile: a built-in name or a TOML file.
    pub hand: String,
    /// A hand on this serial port (a Dynamixel bus, or the Inspire RH56's RS-485 line); `None` and no
    /// `modbus_tcp`: the simulated hand.
    pub port: Option<PathBuf>,
    /// The Inspire RH56 over Modbus TCP at this `HOST:PORT` (`HOST` alone: port 6000, the hand's).
    pub modbus_tcp: Option<String>,
    /// The Dynamixel hand's driver configuration (default: the one named like the profile).
    pub driver_config: Option<String>,
    /// How long a bus reply may sit in the USB adapter or the OS, ms.
    pub bus_latency_ms: f64,
    /// The hand loop's rate (default: 500 Hz for a Dynamixel hand, 200 Hz simulated).
    pub rate_hz: Option<u32>,
    /// Hold the hand when the glove's state is older than this.
    pub stale_after: Duration,
    /// Publish force feedback.
    pub feedback: bool,
    /// Where the simulated hand's object stops the fingers, as a fraction of their travel.
    pub object_at: f32,
    /// The mode at start.
    pub start_mode: Mode,
    /// A simulated arm: a built-in model or a URDF file (overrides the rig config's model).
    pub arm: Option<String>,
    /// Drive the real Gen3 at this Kortex address (`HOST` or `HOST:TCP_PORT:UDP_PORT`; overrides the rig
    /// config's `[arm] kortex`).
    pub kortex: Option<String>,
    /// The rig config file (`[arm]`, `[teleop]`).
    pub rig_config: Option<PathBuf>,
    /// IK solves per second (overrides the rig config).
    pub ik_rate_hz: Option<f64>,
}

/// The hand loop's default rates. An Inspire cycle (command, read) is three Modbus transactions, 12.4 ms on the
/// line at 115200 bit/s (the bytes at 8N1 and a 1.75 ms frame gap each; `cargo bench -p dexmouse-inspire`), so
/// over RTU the hand's state is read at 60 Hz and glove frames that arrive while the bus is busy are superseded by
/// the newest; over TCP at 100 Hz.
const DYNAMIXEL_RATE_HZ: u32 = 500;
const INSPIRE_RTU_RATE_HZ: u32 = 60;
const INSPIRE_TCP_RATE_HZ: u32 = 100;
const SIM_RATE_HZ: u32 = 200;

/// Whether the profile is the Inspire RH56's (its driver talks Modbus, not Dynamixel).
fn is_inspire(opts: &RobotOptions, profile: &Profile) -> bool {
    profile.name == "inspire" || opts.driver_config.as_deref() == Some("inspire") || opts.modbus_tcp.is_some()
}

/// The Kinova Gen3 at `spec` over Kortex, set up for low-level servoing: fails here, before the agent joins the
/// rig, if the arm cannot be reached or refuses.
fn kortex_arm(spec: &str, joints: usize) -> Result<KortexArm, RobotError> {
    let config = KortexConfig::parse(spec).map_err(|e| RobotError::Config(format!("--kortex: {e}")))?;
    KortexArm::connect(&config, joints).map_err(|e| RobotError::Arm(format!("the arm at {spec}: {e}")))
}

/// The Inspire RH56 on `opts.port` (Modbus RTU) or `opts.modbus_tcp`.
fn inspire_hand(opts: &RobotOptions, profile: &Profile) -> Result<InspireHand, RobotError> {
    let name = opts.driver_config.as_deref().unwrap_or("inspire");
    let driver =
        InspireConfig::load(name).map_err(|e| RobotError::Config(format!("the driver configuration {name:?}: {e}")))?;
    let joints: Vec<&str> = driver.actuators.iter().map(|a| a.joint.as_str()).collect();
    let names = profile.joint_names();
    if joints != names {
        return Err(RobotError::Config(format!(
            "the driver configuration {name:?} drives the joints {joints:?}, the profile {:?} has {names:?}",
            profile.name
        )));
    }
    let timeout = Duration::from_millis(100);
    let link: Box<dyn Link> = match (&opts.modbus_tcp, &opts.port) {
        (Some(addr), _) => {
            // The RH56 serves Modbus TCP on port 6000.
            let addr = if addr.contains(':') { addr.clone() } else { format!("{addr}:6000") };
            Box::new(
                TcpLink::connect(&addr, driver.slave, timeout)
                    .map_err(|e| RobotError::Config(format!("connecting to the hand at {addr}: {e}")))?,
            )
        }
        (None, Some(port)) => {
            let path = port.to_str().ok_or_else(|| RobotError::Config("the port's path is not UTF-8".into()))?;
            let serial = serialport::new(path, driver.baud_bps)
                .timeout(Duration::from_millis(1))
                .open_native()
                .map_err(|e| RobotError::Config(format!("opening the hand's line at {}: {e}", port.display())))?;
            Box::new(RtuLink::new(serial, driver.slave, timeout))
        }
        (None, None) => return Err(RobotError::Config("the Inspire hand needs --port or --modbus-tcp".into())),
    };
    Ok(InspireHand::open(link, driver)?)
}

/// The configuration and the opened devices for `opts`. A Dynamixel hand is opened and pinged here, so a missing
/// or miswired hand fails before the agent joins the rig.
pub fn assemble(opts: &RobotOptions) -> Result<(RobotConfig, Devices<Box<dyn HandDriver>>), RobotError> {
    let profile = Profile::load(&opts.hand).map_err(|e| RobotError::Config(e.to_string()))?;
    let keys = RigKeys::new(&opts.rig)?;
    let mut config = RobotConfig::new(keys, profile);
    config.stale_after = opts.stale_after;
    config.feedback = opts.feedback;
    config.start_mode = opts.start_mode;
    config.arm = arm_setup(opts)?;
    let arm = match &config.arm {
        Some(a) => Some(match &a.kortex {
            Some(spec) => Box::new(kortex_arm(spec, a.model.dof())?) as Box<dyn ArmDriver>,
            None => Box::new(a.sim_arm()) as Box<dyn ArmDriver>,
        }),
        None => None,
    };
    let hand: Box<dyn HandDriver> = match &opts.port {
        _ if (opts.port.is_some() || opts.modbus_tcp.is_some()) && is_inspire(opts, &config.profile) => {
            let hand = inspire_hand(opts, &config.profile)?;
            let default = if opts.modbus_tcp.is_some() { INSPIRE_TCP_RATE_HZ } else { INSPIRE_RTU_RATE_HZ };
            config.rate_hz = opts.rate_hz.unwrap_or(default);
            Box::new(hand)
        }
        Some(port) => {
            let name = opts.driver_config.as_deref().unwrap_or(&opts.hand);
            let driver = DynamixelHandConfig::load(name)
                .map_err(|e| RobotError::Config(format!("the driver configuration {name:?}: {e}")))?;
            if driver.joints.len() != config.profile.joint_count() {
                return Err(RobotError::Config(format!(
                    "the driver configuration {name:?} has {} joints but the profile {:?} has {}",
                    driver.joints.len(),
                    config.profile.name,
                    config.profile.joint_count()
                )));
            }
            if !(opts.bus_latency_ms.is_finite() && (0.0..=100.0).contains(&opts.bus_latency_ms)) {
                return Err(RobotError::Config("the bus latency must be between 0 and 100 ms".into()));
            }
            let path = port.to_str().ok_or_else(|| RobotError::Config("the port's path is not UTF-8".into()))?;
            let serial = serialport::new(path, driver.baud_bps)
                .timeout(Duration::from_millis(1))
                .open_native()
                .map_err(|e| RobotError::Config(format!("opening the hand's bus at {}: {e}", port.display())))?;
            // The adapter's latency applies from the first ping on (a loaded machine delays a pty's replies too).
            let margin = Duration::from_secs_f64(opts.bus_latency_ms / 1000.0);
            let hand = DynamixelHand::open_with_latency_margin(serial, driver, margin)?;
            config.rate_hz = opts.rate_hz.unwrap_or(DYNAMIXEL_RATE_HZ);
            let period = Duration::from_secs_f64(1.0 / f64::from(config.rate_hz.max(1)));
            if hand.cycle_budget() > period {
                tracing::warn!(
                    "in the worst case (a servo not answering) one bus cycle takes {:?}, longer than the {} Hz loop's \
                     period: that cycle runs late; lower --rate-hz or raise the baud rate to avoid it",
                    hand.cycle_budget(),
                    config.rate_hz
                );
            }
            Box::new(hand)
        }
        None => {
            config.rate_hz = opts.rate_hz.unwrap_or(SIM_RATE_HZ);
            Box::new(sim_hand_for(&config.profile, opts.object_at))
        }
    };
    Ok((config, Devices { hand, arm }))
}

/// The arm from the rig config and the flags: `--arm` overrides the config's model (and then its start posture),
/// `--ik-rate-hz` its IK rate.
fn arm_setup(opts: &RobotOptions) -> Result<Option<ArmSetup>, RobotError> {
    let rig = opts.rig_config.as_deref().map(RigConfig::load).transpose()?;
    let mut section = rig.as_ref().and_then(|r| r.arm.clone());
    if let Some(name) = &opts.arm {
        let s = section.get_or_insert_with(|| ArmSection {
            model: name.clone(),
            start_rad: None,
            state_rate_hz: 100,
            kortex: None,
        });
        if &s.model != name {
            // Another arm: not the rig file's posture, nor its address.
            s.model = name.clone();
            s.start_rad = None;
            s.kortex = None;
        }
    }
    let mut teleop = rig.map(|r| r.teleop).unwrap_or_default();
    if let Some(rate) = opts.ik_rate_hz {
        teleop.ik_rate_hz = rate;
    }
    if let Some(spec) = &opts.kortex {
        let s = section.as_mut().ok_or_else(|| RobotError::Config("--kortex needs an arm: give --arm gen3".into()))?;
        s.kortex = Some(spec.clone());
    }
    section.map(|s| ArmSetup::new(&s, teleop)).transpose()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> RobotOptions {
        RobotOptions {
            rig: "lab".into(),
            hand: "leap".into(),
            port: None,
            modbus_tcp: None,
            driver_config: None,
            bus_latency_ms: 1.0,
            rate_hz: None,
            stale_after: Duration::from_millis(100),
            feedback: true,
            object_at: 0.5,
            start_mode: Mode::Attached,
            arm: None,
            kortex: None,
            rig_config: None,
            ik_rate_hz: None,
        }
    }

    #[test]
    fn the_simulated_hand_and_an_arm_from_the_flags() {
        let (config, devices) =
            assemble(&RobotOptions { arm: Some("fr5".into()), ik_rate_hz: Some(50.0), ..opts() }).unwrap();
        assert_eq!(config.rate_hz, SIM_RATE_HZ);
        assert_eq!(devices.hand.joint_count(), 16);
        assert!(devices.hand.is_immediate(), "the simulated hand is handled in the callback");
        let arm = config.arm.unwrap();
        assert_eq!((arm.model.name.as_str(), arm.teleop.ik_rate_hz), ("fr5", 50.0));
        assert_eq!(devices.arm.unwrap().joint_count(), 6);
    }

    #[test]
    fn the_rig_config_gives_the_arm_and_flags_override_it() {
        let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../../deploy/rigs/gen3-teleop.toml");
        // The shipped Gen3 rig names the arm's address (Kinova's factory default).
        let arm = RigConfig::load(std::path::Path::new(rig)).unwrap().arm.unwrap();
        assert_eq!((arm.model.as_str(), arm.kortex.as_deref()), ("gen3", Some("192.168.1.10")));
        // --kortex overrides the address; one where no arm answers fails before the agent joins the rig.
        let nowhere = RobotOptions { rig_config: Some(rig.into()), kortex: Some("127.0.0.1:1:2".into()), ..opts() };
        let e = assemble(&nowhere).err().unwrap().to_string();
        assert!(e.contains("the arm at 127.0.0.1:1:2"), "{e}");
        // Another arm on the command line is simulated: the rig file's address is the Gen3's.
        let (config, devices) =
            assemble(&RobotOptions { rig_config: Some(rig.into()), arm: Some("fr5".into()), ..opts() }).unwrap();
        let arm = config.arm.unwrap();
        assert_eq!((arm.model.name.as_str(), arm.kortex), ("fr5", None));
        assert_eq!(devices.arm.unwrap().joint_count(), 6);
    }

    #[test]
    fn bad_options_are_clear_errors() {
        let e = assemble(&RobotOptions { hand: "no-such-hand".into(), ..opts() }).err().unwrap().to_string();
        assert!(e.contains("no-such-hand"), "{e}");
        let e = assemble(&RobotOptions { port: Some("/nonexistent/tty".into()), ..opts() }).err().unwrap().to_string();
        assert!(e.contains("/nonexistent/tty"), "{e}");
        let e = assemble(&RobotOptions { rig: "bad rig".into(), ..opts() }).err().unwrap().to_string();
        assert!(e.contains("bad rig"), "{e}");
    }
}
