//! The vocabulary of DEX-Mouse: every message that crosses the glove's serial link or the network, the units they
//! carry, the one codec that encodes them, and the framing of the serial link.
//!
//! This crate is `no_std` and sans-io: encoders and parsers work on byte slices, so the STM32 firmware, the
//! simulator and the host agents share exactly the same bytes.
//!
//! # Layout
//! - [`glove`]: the glove's channels and their fixed mechanical ranges, in actuator ticks.
//! - [`link`]: the messages of the glove ⇄ laptop serial link, and the handshake.
//! - [`frame`]: COBS framing with a CRC-16 per frame, and a streaming decoder that resynchronises after garbage.
//! - [`codec`]: the postcard codec. Call sites never name postcard, so the codec stays swappable in one file.
//! - [`net`] (feature `alloc`): the messages published over Zenoh; each begins with a [`net::Header`].
//!
//! # Compatibility
//! postcard is not self-describing: field order and variant order are part of the protocol. Any change to a
//! message bumps [`PROTOCOL_VERSION`]. The first variant of [`link::HostMessage`] and the first two variants of
//! [`link::GloveMessage`] (the handshake) keep their layout across versions so that a mismatch can always be
//! reported with both version numbers.
#![no_std]

#[cfg(feature = "alloc")]
extern crate alloc;
#[cfg(feature = "std")]
extern crate std;

pub mod codec;
pub mod crc;
pub mod frame;
pub mod glove;
pub mod link;
#[cfg(feature = "alloc")]
pub mod net;

/// Version of the serial-link and network protocol. Bumped on any change to a message's layout.
pub const PROTOCOL_VERSION: u16 = 3;
