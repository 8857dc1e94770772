//! The Kinova Gen3 over the Kortex API, for low-level servoing at 1 kHz.
//!
//! # Layout
//! - [`frame`]: the `Frame` message, its header's bit fields, function UIDs and error codes; the TCP stream's
//!   records (magic, big-endian length) and the UDP transport's bare frames. Sans I/O.
//! - [`messages`]: the session, servoing-mode and cyclic messages as `prost` structs from the protos' field
//!   numbers (no `protoc` at build time); degrees as Kortex wraps them.
//! - [`client`]: [`KortexArm`], the arm behind [`dexmouse_arm::ArmDriver`].
//! - [`sim`]: [`SimGen3`], a simulated arm's server logic (sessions, servoing mode, error answers, the watchdog that
//!   faults a stopped stream), sans I/O; [`server`]: its TCP and UDP sockets.
//!
//! Sources: `Kinovarobotics/ros_kortex` (`kortex_driver/protos/`: Session, Base, BaseCyclic, Common, Errors), the
//! fork `pitt-rnel/kortex` (`protos/Frame.proto`), Kinova's low-level examples (`flags = 1`, `command_id` =
//! `frame_id`) and ros2_kortex (frame ids wrapping at 65535, angles wrapped to (−π, π]).

pub mod client;
pub mod frame;
pub mod messages;
pub mod server;
pub mod sim;

pub use client::{KortexArm, KortexConfig, KortexError};
pub use sim::{SimConfig, SimGen3};
