//! Modbus, sans-io: the requests and responses the RH56 takes (read holding registers 0x03, write single register
//! 0x06, write multiple registers 0x10, exceptions), framed as RTU (`id PDU crc16`, CRC-16/MODBUS, low byte first)
//! and as TCP (the MBAP header: transaction, protocol 0, length, unit). Encoders write into a `Vec`; decoders take
//! byte slices and report how much they used, so the same code serves the driver, the simulator and the tests.

/// Function codes.
pub mod function {
    /// Read holding registers.
    pub const READ_HOLDING: u8 = 0x03;
    /// Write one register.
    pub const WRITE_SINGLE: u8 = 0x06;
    /// Write registers.
    pub const WRITE_MULTIPLE: u8 = 0x10;
}

/// Exception codes.
pub mod exception {
    /// The function is not supported.
    pub const ILLEGAL_FUNCTION: u8 = 0x01;
    /// A register outside the map.
    pub const ILLEGAL_ADDRESS: u8 = 0x02;
    /// A value out of range (or a malformed count).
    pub const ILLEGAL_VALUE: u8 = 0x03;
}

/// Registers one read may ask for (the standard's limit).
pub const MAX_READ: u16 = 125;
/// Registers one write may carry.
pub const MAX_WRITE: u16 = 123;

const CRC: crc::Crc<u16> = crc::Crc::<u16>::new(&crc::CRC_16_MODBUS);

/// Bits a byte takes on the line at 8N1 (the RH56's framing): start, 8 data, stop.
pub const BITS_PER_BYTE: u64 = 10;

/// The silence that ends an RTU frame above 19200 bit/s: the standard's fixed 1.75 ms for 3.5 character times.
pub const RTU_FRAME_GAP: std::time::Duration = std::time::Duration::from_micros(1750);

/// The least time one RTU transaction takes on the line at `baud`: the request, the silence by which the device
/// knows the request ended, and the answer.
pub fn rtu_transaction_time(request_bytes: usize, answer_bytes: usize, baud: u32) -> std::time::Duration {
    let bits = BITS_PER_BYTE * (request_bytes + answer_bytes) as u64;
    std::time::Duration::from_nanos(bits * 1_000_000_000 / u64::from(baud.max(1))) + RTU_FRAME_GAP
}

/// CRC-16/MODBUS of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC.checksum(bytes)
}

/// A request.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Request {
    /// Read `count` holding registers from `addr`.
    ReadHolding {
        /// The first register.
        addr: u16,
        /// How many.
        count: u16,
    },
    /// Write `value` to `addr`.
    WriteSingle {
        /// The register.
        addr: u16,
        /// Its value.
        value: u16,
    },
    /// Write `values` from `addr`.
    WriteMultiple {
        /// The first register.
        addr: u16,
        /// The values.
        values: Vec<u16>,
    },
}

/// A response.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Response {
    /// The registers read.
    ReadHolding(Vec<u16>),
    /// The echo of a single write.
    WriteSingle {
        /// The register.
        addr: u16,
        /// Its value.
        value: u16,
    },
    /// The echo of a multiple write.
    WriteMultiple {
        /// The first register.
        addr: u16,
        /// How many were written.
        count: u16,
    },
    /// The device refused the request.
    Exception {
        /// The request's function code.
        function: u8,
        /// Why ([`exception`]).
        code: u8,
    },
}

/// Why bytes are not a Modbus message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The frame's checksum is wrong.
    #[error("CRC mismatch: computed {computed:#06x}, received {received:#06x}")]
    Crc {
        /// Over the frame's bytes.
        computed: u16,
        /// In the frame.
        received: u16,
    },
    /// A function this code does not speak.
    #[error("unsupported function code {0:#04x}")]
    Function(u8),
    /// A length or count that does not fit the frame or the standard.
    #[error("malformed: {0}")]
    Malformed(&'static str),
    /// A TCP frame whose protocol id is not 0.
    #[error("protocol id {0} is not Modbus (0)")]
    Protocol(u16),
}

fn be(bytes: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([bytes[at], bytes[at + 1]])
}

impl Request {
    /// The request's function code.
    pub fn function(&self) -> u8 {
        match self {
            Self::ReadHolding { .. } => function::READ_HOLDING,
            Self::WriteSingle { .. } => function::WRITE_SINGLE,
            Self::WriteMultiple { .. } => function::WRITE_MULTIPLE,
        }
    }

    /// Appends the PDU (function code and data).
    pub fn encode_pdu(&self, out: &mut Vec<u8>) {
        out.push(self.function());
        match self {
            Self::ReadHolding { addr, count } => {
                out.extend(addr.to_be_bytes());
                out.extend(count.to_be_bytes());
            }
            Self::WriteSingle { addr, value } => {
                out.extend(addr.to_be_bytes());
                out.extend(value.to_be_bytes());
            }
            Self::WriteMultiple { addr, values } => {
                out.extend(addr.to_be_bytes());
                out.extend((values.len() as u16).to_be_bytes());
                out.push((values.len() * 2) as u8);
                values.iter().for_each(|v| out.extend(v.to_be_bytes()));
            }
        }
    }

    /// The PDU's length from its first bytes, once known (`None`: more bytes needed); an error for a function
    /// this code does not speak.
    fn pdu_len(bytes: &[u8]) -> Result<Option<usize>, FrameError> {
        match bytes.first() {
            None => Ok(None),
            Some(&function::READ_HOLDING | &function::WRITE_SINGLE) => Ok(Some(5)),
            Some(&function::WRITE_MULTIPLE) => Ok(bytes.get(5).map(|&n| 6 + usize::from(n))),
            Some(&f) => Err(FrameError::Function(f)),
        }
    }

    /// Decodes a whole PDU.
    pub fn decode_pdu(pdu: &[u8]) -> Result<Self, FrameError> {
        let short = FrameError::Malformed("a request shorter than its function's");
        let f = *pdu.first().ok_or(short.clone())?;
        if Self::pdu_len(pdu)? != Some(pdu.len()) {
            return Err(short);
        }
        Ok(match f {
            function::READ_HOLDING => {
                let count = be(pdu, 3);
                if count == 0 || count > MAX_READ {
                    return Err(FrameError::Malformed("a read of 0 or more than 125 registers"));
                }
                Self::ReadHolding { addr: be(pdu, 1), count }
            }
            function::WRITE_SINGLE => Self::WriteSingle { addr: be(pdu, 1), value: be(pdu, 3) },
            _ => {
                let count = be(pdu, 3);
                if count == 0 || count > MAX_WRITE || usize::from(pdu[5]) != usize::from(count) * 2 {
                    return Err(FrameError::Malformed("a write whose count and byte count disagree"));
                }
                let values = pdu[6..].chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect();
                Self::WriteMultiple { addr: be(pdu, 1), values }
            }
        })
    }
}

impl Response {
    /// Appends the PDU.
    pub fn encode_pdu(&self, out: &mut Vec<u8>) {
        match self {
            Self::ReadHolding(values) => {
                out.push(function::READ_HOLDING);
                out.push((values.len() * 2) as u8);
                values.iter().for_each(|v| out.extend(v.to_be_bytes()));
            }
            Self::WriteSingle { addr, value } => {
                out.push(function::WRITE_SINGLE);
                out.extend(addr.to_be_bytes());
                out.extend(value.to_be_bytes());
            }
            Self::WriteMultiple { addr, count } => {
                out.push(function::WRITE_MULTIPLE);
                out.extend(addr.to_be_bytes());
                out.extend(count.to_be_bytes());
            }
            Self::Exception { function, code } => {
                out.push(function | 0x80);
                out.push(*code);
            }
        }
    }

    fn pdu_len(bytes: &[u8]) -> Result<Option<usize>, FrameError> {
        match bytes.first() {
            None => Ok(None),
            Some(&f) if f & 0x80 != 0 => Ok(Some(2)),
            Some(&function::READ_HOLDING) => Ok(bytes.get(1).map(|&n| 2 + usize::from(n))),
            Some(&function::WRITE_SINGLE | &function::WRITE_MULTIPLE) => Ok(Some(5)),
            Some(&f) => Err(FrameError::Function(f)),
        }
    }

    /// Decodes a whole PDU.
    pub fn decode_pdu(pdu: &[u8]) -> Result<Self, FrameError> {
        let short = FrameError::Malformed("a response shorter than its function's");
        let f = *pdu.first().ok_or(short.clone())?;
        if Self::pdu_len(pdu)? != Some(pdu.len()) {
            return Err(short);
        }
        Ok(match f {
            f if f & 0x80 != 0 => Self::Exception { function: f & 0x7f, code: pdu[1] },
            function::READ_HOLDING => {
                if !pdu[1].is_multiple_of(2) {
                    return Err(FrameError::Malformed("an odd byte count of registers"));
                }
                Self::ReadHolding(pdu[2..].chunks_exact(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect())
            }
            function::WRITE_SINGLE => Self::WriteSingle { addr: be(pdu, 1), value: be(pdu, 3) },
            _ => Self::WriteMultiple { addr: be(pdu, 1), count: be(pdu, 3) },
        })
    }

    /// Whether this answers `request` (its function, its registers' echo or count).
    pub fn answers(&self, request: &Request) -> bool {
        match (self, request) {
            (Self::Exception { function, .. }, r) => *function == r.function(),
            (Self::ReadHolding(v), Request::ReadHolding { count, .. }) => v.len() == usize::from(*count),
            (Self::WriteSingle { addr, value }, Request::WriteSingle { addr: a, value: v }) => addr == a && value == v,
            (Self::WriteMultiple { addr, count }, Request::WriteMultiple { addr: a, values }) => {
                addr == a && usize::from(*count) == values.len()
            }
            _ => false,
        }
    }
}

/// An RTU frame: `id`, the PDU, the CRC (low byte first).
pub fn rtu_frame(id: u8, pdu: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(pdu.len() + 3);
    out.push(id);
    out.extend_from_slice(pdu);
    out.extend(crc16(&out).to_le_bytes());
    out
}

/// Which side's frames an RTU decoder reads (their lengths follow from the function code differently).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Requests (the device reads them).
    Requests,
    /// Responses (the driver reads them).
    Responses,
}

/// A frame found in a byte stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// RTU: the device's id; TCP: the unit id.
    pub id: u8,
    /// TCP: the transaction id (0 for RTU).
    pub transaction: u16,
    /// The PDU.
    pub pdu: &'a [u8],
    /// The bytes the frame took, header and CRC included.
    pub len: usize,
}

/// The first RTU frame in `bytes`: `Ok(None)` if more bytes are needed, or an error for bytes that are no frame
/// (the caller drops one byte and looks again: RTU has no other way to resynchronise).
pub fn parse_rtu(bytes: &[u8], side: Side) -> Result<Option<Frame<'_>>, FrameError> {
    let Some(rest) = bytes.get(1..) else { return Ok(None) };
    let len = match side {
        Side::Requests => Request::pdu_len(rest)?,
        Side::Responses => Response::pdu_len(rest)?,
    };
    let Some(len) = len else { return Ok(None) };
    if len > 253 {
        return Err(FrameError::Malformed("a PDU longer than 253 bytes"));
    }
    let total = 1 + len + 2;
    if bytes.len() < total {
        return Ok(None);
    }
    let computed = crc16(&bytes[..1 + len]);
    let received = u16::from_le_bytes([bytes[1 + len], bytes[2 + len]]);
    if computed != received {
        return Err(FrameError::Crc { computed, received });
    }
    Ok(Some(Frame { id: bytes[0], transaction: 0, pdu: &bytes[1..1 + len], len: total }))
}

/// A TCP frame: the MBAP header (`transaction`, protocol 0, length, `unit`) and the PDU.
pub fn tcp_frame(transaction: u16, unit: u8, pdu: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(pdu.len() + 7);
    out.extend(transaction.to_be_bytes());
    out.extend(0u16.to_be_bytes());
    out.extend(((pdu.len() + 1) as u16).to_be_bytes());
    out.push(unit);
    out.extend_from_slice(pdu);
    out
}

/// The first TCP frame in `bytes`: `Ok(None)` if more bytes are needed.
pub fn parse_tcp(bytes: &[u8]) -> Result<Option<Frame<'_>>, FrameError> {
    if bytes.len() < 7 {
        return Ok(None);
    }
    let protocol = be(bytes, 2);
    if protocol != 0 {
        return Err(FrameError::Protocol(protocol));
    }
    let len = usize::from(be(bytes, 4));
    if !(2..=254).contains(&len) {
        return Err(FrameError::Malformed("an MBAP length outside 2..=254"));
    }
    let total = 6 + len;
    if bytes.len() < total {
        return Ok(None);
    }
    Ok(Some(Frame { id: bytes[6], transaction: be(bytes, 0), pdu: &bytes[7..total], len: total }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pdu(r: &Request) -> Vec<u8> {
        let mut v = Vec::new();
        r.encode_pdu(&mut v);
        v
    }

    #[test]
    fn requests_encode_to_the_bytes_the_standard_gives() {
        // The standard's own example (Modbus Application Protocol V1.1b3, 6.3): read 3 registers from 0x006B.
        let read = Request::ReadHolding { addr: 0x006b, count: 3 };
        assert_eq!(pdu(&read), [0x03, 0x00, 0x6b, 0x00, 0x03]);
        // The RTU frame of "read 2 registers from 0 of device 1", a widely published vector: 01 03 00 00 00 02 C4 0B.
        let frame = rtu_frame(1, &pdu(&Request::ReadHolding { addr: 0, count: 2 }));
        assert_eq!(frame, [0x01, 0x03, 0x00, 0x00, 0x00, 0x02, 0xc4, 0x0b]);
        assert_eq!(crc16(b"123456789"), 0x4b37, "CRC-16/MODBUS check value");
        // The RH56: six angle targets at 1486 (0x05CE), worked by hand: 10 05CE 0006 0C, then six big-endian words.
        let set = Request::WriteMultiple { addr: 1486, values: vec![1000, 0, 500, 1, 0xffff, 2] };
        assert_eq!(
            pdu(&set),
            [
                0x10, 0x05, 0xce, 0x00, 0x06, 0x0c, 0x03, 0xe8, 0x00, 0x00, 0x01, 0xf4, 0x00, 0x01, 0xff, 0xff, 0x00,
                0x02
            ]
        );
        let tcp = tcp_frame(0x1234, 1, &pdu(&Request::ReadHolding { addr: 1546, count: 6 }));
        assert_eq!(tcp, [0x12, 0x34, 0x00, 0x00, 0x00, 0x06, 0x01, 0x03, 0x06, 0x0a, 0x00, 0x06]);
        for r in [read, set, Request::WriteSingle { addr: 1004, value: 1 }] {
            assert_eq!(Request::decode_pdu(&pdu(&r)), Ok(r.clone()));
        }
    }

    #[test]
    fn responses_round_trip_and_are_matched_to_their_request() {
        let cases = [
            Response::ReadHolding(vec![1, 2, 0xffff]),
            Response::WriteSingle { addr: 1004, value: 1 },
            Response::WriteMultiple { addr: 1486, count: 6 },
            Response::Exception { function: 0x03, code: exception::ILLEGAL_ADDRESS },
        ];
        for r in &cases {
            let mut v = Vec::new();
            r.encode_pdu(&mut v);
            assert_eq!(Response::decode_pdu(&v).as_ref(), Ok(r));
        }
        let mut v = Vec::new();
        cases[3].encode_pdu(&mut v);
        assert_eq!(v, [0x83, 0x02]);
        let read = Request::ReadHolding { addr: 1546, count: 3 };
        assert!(cases[0].answers(&read) && cases[3].answers(&read));
        assert!(!Response::ReadHolding(vec![1]).answers(&read), "a wrong count answers nothing");
        assert!(!cases[2].answers(&Request::WriteMultiple { addr: 1498, values: vec![0; 6] }));
    }

    #[test]
    fn rtu_frames_are_found_in_a_stream_and_corruption_is_refused() {
        let frame = rtu_frame(1, &pdu(&Request::WriteMultiple { addr: 1486, values: vec![7; 6] }));
        for cut in 0..frame.len() {
            assert_eq!(parse_rtu(&frame[..cut], Side::Requests), Ok(None), "cut at {cut}");
        }
        let f = parse_rtu(&frame, Side::Requests).unwrap().unwrap();
        assert_eq!((f.id, f.len), (1, frame.len()));
        assert_eq!(Request::decode_pdu(f.pdu), Ok(Request::WriteMultiple { addr: 1486, values: vec![7; 6] }));
        let mut bad = frame.clone();
        bad[7] ^= 0x40;
        assert!(matches!(parse_rtu(&bad, Side::Requests), Err(FrameError::Crc { .. })));
        assert_eq!(parse_rtu(&[1, 0x2b, 0, 0], Side::Requests), Err(FrameError::Function(0x2b)));
        // A response: 01 03 04 then two registers.
        let resp = rtu_frame(1, &[0x03, 0x04, 0x00, 0x01, 0x00, 0x02]);
        let f = parse_rtu(&resp, Side::Responses).unwrap().unwrap();
        assert_eq!(Response::decode_pdu(f.pdu), Ok(Response::ReadHolding(vec![1, 2])));
        assert!(Request::decode_pdu(&[0x03, 0, 0, 0, 0]).is_err(), "a read of no registers");
        assert!(Request::decode_pdu(&[0x10, 0, 0, 0, 2, 3, 0, 0, 0]).is_err(), "counts disagree");
    }

    #[test]
    fn tcp_frames_wait_for_their_length_and_refuse_other_protocols() {
        let frame = tcp_frame(7, 1, &[0x03, 0x05, 0xce, 0x00, 0x06]);
        assert_eq!(parse_tcp(&frame[..frame.len() - 1]), Ok(None));
        let f = parse_tcp(&frame).unwrap().unwrap();
        assert_eq!((f.transaction, f.id, f.pdu, f.len), (7, 1, &frame[7..], frame.len()));
        let mut other = frame.clone();
        other[3] = 1;
        assert_eq!(parse_tcp(&other), Err(FrameError::Protocol(1)));
        let mut long = frame;
        long[4] = 0x10;
        assert!(parse_tcp(&long).is_err());
    }
}
