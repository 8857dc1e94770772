//! The Inspire RH56 dexterous hand (six actuators, twelve joints) over Modbus, and a simulator on the same wire.
//!
//! - [`modbus`]: the Modbus requests and responses the hand takes, framed as RTU and as TCP; no I/O.
//! - [`registers`]: the hand's register map and its configuration file (actuator order, direction, ranges).
//! - [`model`]: the simulated hand's registers and fingers (time as an input).
//! - [`driver`]: [`InspireHand`], a [`dexmouse_hand::HandDriver`] over a [`driver::Link`] (RTU on a serial port, or
//!   TCP), one write and two reads a cycle.
//! - [`server`]: the simulated hand served over TCP and over a serial line (a pseudo-terminal).

pub mod driver;
pub mod modbus;
pub mod model;
pub mod registers;
pub mod server;

pub use driver::InspireHand;
pub use registers::InspireConfig;
