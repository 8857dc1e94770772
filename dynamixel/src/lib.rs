//! Dynamixel Protocol 2.0 for DEX-Mouse: the glove's five XL330-M077-T actuators and Dynamixel robot hands.
//!
//! The codec is `no_std` and sans-io: [`packet`] encodes instruction and status packets into caller buffers,
//! [`decode`] finds packets in a byte stream. With the `std` feature, [`bus`] runs transactions over any serial
//! port with timeouts computed from the baud rate and packet sizes, and [`virtual_bus`] simulates a bus of servos
//! ([`virtual_servo`]) that honour the control table ([`control_table`]).
//!
//! Facts: ROBOTIS e-manual, Protocol 2.0 and the XL330-M077 control table (see `hardware.md`, sections 1 and 2).
#![cfg_attr(not(feature = "std"), no_std)]

pub mod control_table;
pub mod crc;
pub mod decode;
pub mod packet;

#[cfg(feature = "std")]
pub mod bus;
#[cfg(feature = "std")]
pub mod load;
#[cfg(feature = "std")]
pub mod virtual_bus;
#[cfg(feature = "std")]
pub mod virtual_servo;
