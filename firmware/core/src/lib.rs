//! The DEX-Mouse glove's firmware logic, as deterministic `no_std` code.
//!
//! Nothing here reads a clock or touches a peripheral: the caller passes `now` and the sensor readings in, and
//! gets actuator commands and the frames to send back. The STM32 board and the PC simulator run the very same
//! code, and every formula is unit-tested on the host.
//!
//! # Layout
//! - [`control`]: the paper's control law: the thumb encoder's unwrap and EMA filter, velocity estimation, dynamic
//!   gain scheduling and unidirectional force rendering, with the paper's constants as defaults.
//! - [`glove`]: [`glove::GloveCore`], one control cycle at a time: handshake, feedback timeout, state frames.
//! - [`actuators`]: the five XL330-M077-T actuators over Dynamixel Protocol 2.0: start-up configuration, torque
//!   on and off, one Fast Sync Read and two Sync Writes per cycle, through the [`actuators::ServoLink`] trait the
//!   board and the simulator implement.
//! - [`encoder`]: the AS5600 thumb encoder's registers and status bits.
//! - [`timing`]: [`timing::LoopClock`], the loop's fixed-rate schedule, its jitter and its overruns.
//! - [`identity`]: the device id from the chip's unique id, the firmware version from the crate's.
#![no_std]

pub mod actuators;
pub mod control;
pub mod encoder;
pub mod glove;
pub mod identity;
pub mod timing;

pub use control::ControlConfig;
pub use glove::{ActuatorCommand, GloveCore, Sensors, StepOutput, no_force_commands};
