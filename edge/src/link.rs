//! Frames in and out of the glove link: sans-io helpers around the protocol's framing.

use dexmouse_protocol::codec::decode;
use dexmouse_protocol::frame::{FrameDecoder, FrameError, MAX_FRAME, encode_message};
use dexmouse_protocol::link::{GloveMessage, HostMessage};

/// Encodes a host message as one frame.
pub fn host_frame(msg: &HostMessage) -> Vec<u8> {
    let mut frame = [0u8; MAX_FRAME];
    // Every host message is far smaller than a frame.
    encode_message(msg, &mut frame).map_or_else(Vec::new, |n| frame[..n].to_vec())
}

/// Why received bytes were skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkError {
    /// Framing or checksum failure.
    Frame(FrameError),
    /// A good frame that is not a glove message of our protocol.
    Decode,
}

/// Turns received bytes into glove messages, resynchronising after garbage.
#[derive(Default)]
pub struct GloveReader {
    decoder: FrameDecoder,
}

impl GloveReader {
    /// Forgets any partial frame (after a reconnect).
    pub fn reset(&mut self) {
        self.decoder.reset();
    }

    /// Feeds `bytes`, calling `on` for each message or error, in order.
    pub fn feed(&mut self, mut bytes: &[u8], mut on: impl FnMut(Result<GloveMessage, LinkError>)) {
        while !bytes.is_empty() {
            let (used, frame) = self.decoder.push(bytes);
            bytes = &bytes[used..];
            match frame {
                None => {}
                Some(Err(e)) => on(Err(LinkError::Frame(e))),
                Some(Ok(payload)) => on(decode::<GloveMessage>(payload).map_err(|_| LinkError::Decode)),
            }
        }
    }
}
