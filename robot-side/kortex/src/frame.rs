//! Kortex frames, sans I/O: the `Kinova.Api.Frame` message with its header's bit fields, the TCP stream's framing
//! (a magic and a big-endian length before each frame) and the UDP transport's (one bare frame per datagram).
//!
//! From `Frame.proto` (fork `pitt-rnel/kortex`, folder `protos/`): `Frame {Header header = 1; bytes payload = 2}`,
//! `Header {fixed32 frame_info = 1; message_info = 2; service_info = 3; payload_info = 4}` with the bit masks
//! documented there, and `Error {ErrorCodes error_code = 1; uint32 error_sub_code = 2; string error_sub_string = 3}`.

use prost::Message;

/// The magic before every frame on the TCP transport (port 10000), then the frame's length as a big-endian u32.
pub const TCP_MAGIC: [u8; 8] = *b"\x07xEtRoK\x07";

/// The largest frame either transport takes (the payload length field has 24 bits).
pub const MAX_FRAME: usize = 0x00FF_FFFF;

/// Frame types (`FrameTypes`).
pub mod frame_type {
    /// A call.
    pub const REQUEST: u8 = 1;
    /// Raw data.
    pub const RAW: u8 = 2;
    /// The answer to a call (an error answer carries the error in the header and an `Error` payload).
    pub const RESPONSE: u8 = 3;
    /// A notification.
    pub const NOTIFICATION: u8 = 5;
}

/// Function UIDs: the service id (`@PROXY_ID`) in the high 16 bits, the function id (`@RPC_ID`) in the low 16.
pub mod function {
    /// `Session.CreateSession(CreateSessionInfo) → Empty`.
    pub const CREATE_SESSION: u32 = 0x0001_0001;
    /// `Session.CloseSession(Empty) → Empty`.
    pub const CLOSE_SESSION: u32 = 0x0001_0002;
    /// `Session.KeepAlive(Empty) → Empty`.
    pub const KEEP_ALIVE: u32 = 0x0001_0003;
    /// `Base.ClearFaults(Empty) → Empty`.
    pub const CLEAR_FAULTS: u32 = 0x0002_0092;
    /// `Base.SetServoingMode(ServoingModeInformation) → Empty`.
    pub const SET_SERVOING_MODE: u32 = 0x0002_0098;
    /// `BaseCyclic.Refresh(Command) → Feedback`.
    pub const REFRESH: u32 = 0x0003_0001;
    /// `BaseCyclic.RefreshFeedback(Empty) → Feedback`.
    pub const REFRESH_FEEDBACK: u32 = 0x0003_0003;
}

/// Error codes (`Errors.proto`: `ErrorCodes`, and the `SubErrorCodes` this stack meets).
pub mod error {
    /// No error.
    pub const NONE: u8 = 0;
    /// The client sent something the server could not take.
    pub const PROTOCOL_CLIENT: u8 = 2;
    /// The device refused.
    pub const DEVICE: u8 = 3;
    /// Sub-error: method not recognised.
    pub const UNSUPPORTED_METHOD: u16 = 5;
    /// Sub-error: session not recognised.
    pub const INVALID_SESSION: u16 = 12;
    /// Sub-error: the payload did not decode.
    pub const PAYLOAD_DECODING_ERR: u16 = 13;
    /// Sub-error: wrong password.
    pub const INVALID_PASSWORD: u16 = 15;
    /// Sub-error: unknown user.
    pub const USER_NOT_FOUND: u16 = 16;
    /// Sub-error: the robot is in fault.
    pub const ROBOT_IN_FAULT: u16 = 22;
    /// Sub-error: the robot is not in the servoing mode the call needs.
    pub const WRONG_SERVOING_MODE: u16 = 75;
}

/// `Kinova.Api.Header`: four fixed32 words of bit fields.
#[derive(Clone, Copy, PartialEq, Eq, Message)]
pub struct RawHeader {
    /// Version, frame type, device id, error code and sub-code.
    #[prost(fixed32, tag = "1")]
    pub frame_info: u32,
    /// Session id and message id.
    #[prost(fixed32, tag = "2")]
    pub message_info: u32,
    /// Service version, service id and function id.
    #[prost(fixed32, tag = "3")]
    pub service_info: u32,
    /// Payload length.
    #[prost(fixed32, tag = "4")]
    pub payload_info: u32,
}

/// `Kinova.Api.Frame`.
#[derive(Clone, PartialEq, Message)]
pub struct RawFrame {
    /// The header.
    #[prost(message, optional, tag = "1")]
    pub header: Option<RawHeader>,
    /// The call's or the answer's message, encoded.
    #[prost(bytes = "vec", tag = "2")]
    pub payload: Vec<u8>,
}

/// `Kinova.Api.Error`: the payload of an error answer.
#[derive(Clone, PartialEq, Eq, Message)]
pub struct ErrorPayload {
    /// `ErrorCodes`.
    #[prost(uint32, tag = "1")]
    pub error_code: u32,
    /// `SubErrorCodes`.
    #[prost(uint32, tag = "2")]
    pub error_sub_code: u32,
    /// Free text.
    #[prost(string, tag = "3")]
    pub error_sub_string: String,
}

/// A frame's header, its bit fields apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Header {
    /// [`frame_type`].
    pub frame_type: u8,
    /// 0 for the base, 1..=7 for an actuator.
    pub device_id: u8,
    /// [`error`] code (4 bits).
    pub error_code: u8,
    /// Sub-code (12 bits).
    pub error_sub_code: u16,
    /// The session, 0 before one is created.
    pub session_id: u16,
    /// Chosen by the caller, echoed by the answer.
    pub message_id: u16,
    /// [`function`] UID: service id (12 bits) and function id.
    pub function: u32,
}

impl Header {
    /// A request for `function` in `session`, numbered `message_id`.
    pub fn request(function: u32, session_id: u16, message_id: u16) -> Self {
        Self { frame_type: frame_type::REQUEST, session_id, message_id, function, ..Self::default() }
    }

    /// The answer to this request (same session, message and function), with an error code or [`error::NONE`].
    pub fn response(&self, error_code: u8, error_sub_code: u16) -> Self {
        Self { frame_type: frame_type::RESPONSE, error_code, error_sub_code, ..*self }
    }

    fn to_raw(self, payload_len: usize) -> RawHeader {
        RawHeader {
            frame_info: (1 << 28)
                | (u32::from(self.frame_type & 0x0F) << 24)
                | (u32::from(self.device_id) << 16)
                | (u32::from(self.error_code & 0x0F) << 12)
                | u32::from(self.error_sub_code & 0x0FFF),
            message_info: (u32::from(self.session_id) << 16) | u32::from(self.message_id),
            service_info: (1 << 28) | (self.function & 0x0FFF_FFFF),
            payload_info: (payload_len as u32) & 0x00FF_FFFF,
        }
    }

    fn from_raw(raw: RawHeader) -> Self {
        Self {
            frame_type: ((raw.frame_info >> 24) & 0x0F) as u8,
            device_id: ((raw.frame_info >> 16) & 0xFF) as u8,
            error_code: ((raw.frame_info >> 12) & 0x0F) as u8,
            error_sub_code: (raw.frame_info & 0x0FFF) as u16,
            session_id: (raw.message_info >> 16) as u16,
            message_id: (raw.message_info & 0xFFFF) as u16,
            function: raw.service_info & 0x0FFF_FFFF,
        }
    }
}

/// One frame: a header and its payload (an encoded message).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frame {
    /// The header.
    pub header: Header,
    /// The payload.
    pub payload: Vec<u8>,
}

/// Why bytes are not a frame.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// Not a `Frame` message.
    #[error("not a Kortex frame: {0}")]
    Decode(String),
    /// A frame without a header.
    #[error("a frame without its header")]
    NoHeader,
    /// The header's version is not 1.
    #[error("header version {0}, not 1")]
    Version(u32),
    /// The header's payload length is not the payload's.
    #[error("the header says {said} bytes of payload, the frame has {has}")]
    PayloadLength {
        /// In the header.
        said: usize,
        /// In the frame.
        has: usize,
    },
    /// The TCP stream did not start with the magic.
    #[error("the TCP stream is out of step (no magic where a frame should start)")]
    NoMagic,
    /// A frame longer than the transport takes.
    #[error("a frame of {0} bytes, more than a transport takes")]
    TooLong(usize),
}

impl Frame {
    /// A frame of `header` with `message` as its payload.
    pub fn new(header: Header, message: &impl Message) -> Self {
        Self { header, payload: message.encode_to_vec() }
    }

    /// The encoded frame: what a UDP datagram carries. Written field by field, as `RawFrame` would encode it
    /// (the payload left out when empty, as proto3 does), without copying the payload into a `RawFrame` first.
    pub fn encode(&self) -> Vec<u8> {
        let header = self.header.to_raw(self.payload.len());
        let mut out = Vec::with_capacity(self.payload.len() + 32);
        prost::encoding::message::encode(1, &header, &mut out);
        if !self.payload.is_empty() {
            prost::encoding::bytes::encode(2, &self.payload, &mut out);
        }
        out
    }

    /// The frame a UDP datagram (or a TCP record, without its magic and length) carries.
    pub fn decode(bytes: &[u8]) -> Result<Self, FrameError> {
        let raw = RawFrame::decode(bytes).map_err(|e| FrameError::Decode(e.to_string()))?;
        let h = raw.header.ok_or(FrameError::NoHeader)?;
        if h.frame_info >> 28 != 1 {
            return Err(FrameError::Version(h.frame_info >> 28));
        }
        let said = (h.payload_info & 0x00FF_FFFF) as usize;
        if said != raw.payload.len() {
            return Err(FrameError::PayloadLength { said, has: raw.payload.len() });
        }
        Ok(Self { header: Header::from_raw(h), payload: raw.payload })
    }

    /// The payload as message `M`.
    pub fn message<M: Message + Default>(&self) -> Result<M, FrameError> {
        M::decode(self.payload.as_slice()).map_err(|e| FrameError::Decode(e.to_string()))
    }

    /// The error an error answer carries, if it is one: `(code, sub-code, text)`.
    pub fn error(&self) -> Option<(u8, u16, String)> {
        (self.header.error_code != error::NONE).then(|| {
            let text = ErrorPayload::decode(self.payload.as_slice()).map(|e| e.error_sub_string).unwrap_or_default();
            (self.header.error_code, self.header.error_sub_code, text)
        })
    }

    /// The frame as one record of the TCP stream: the magic, the length (big-endian u32), the frame.
    pub fn to_tcp(&self) -> Vec<u8> {
        let frame = self.encode();
        let mut out = Vec::with_capacity(12 + frame.len());
        out.extend_from_slice(&TCP_MAGIC);
        out.extend_from_slice(&(frame.len() as u32).to_be_bytes());
        out.extend_from_slice(&frame);
        out
    }
}

/// The first whole record of a TCP stream in `buf`: `Ok(None)` while it is incomplete, else the frame and the
/// bytes it took. A stream that does not start with the magic is out of step and cannot be resynchronised.
pub fn parse_tcp(buf: &[u8]) -> Result<Option<(Frame, usize)>, FrameError> {
    let have = buf.len().min(TCP_MAGIC.len());
    if buf[..have] != TCP_MAGIC[..have] {
        return Err(FrameError::NoMagic);
    }
    if buf.len() < 12 {
        return Ok(None);
    }
    let len = u32::from_be_bytes([buf[8], buf[9], buf[10], buf[11]]) as usize;
    if len > MAX_FRAME {
        return Err(FrameError::TooLong(len));
    }
    if buf.len() < 12 + len {
        return Ok(None);
    }
    Ok(Some((Frame::decode(&buf[12..12 + len])?, 12 + len)))
}

#[cfg(test)]
#[path = "frame_tests.rs"]
mod tests;
