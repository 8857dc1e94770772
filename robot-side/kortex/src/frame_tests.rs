//! Byte-level vectors derived by hand from the protos (field numbers and wire types) and the header masks of
//! `Frame.proto`, checked both ways: what we encode is these bytes, and these bytes decode to what was meant.

use super::*;
use crate::messages::{ActuatorCommand, Command, CreateSessionInfo, ServoingModeInformation, servoing_mode};

fn hex(s: &str) -> Vec<u8> {
    let s: String = s.split_whitespace().collect();
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap()).collect()
}

/// `Session.CreateSession` on the TCP transport: session 0, message 1, service 1 function 1.
#[test]
fn create_session_encodes_to_the_bytes_the_protos_give() {
    let info = CreateSessionInfo {
        username: "admin".into(),
        session_inactivity_timeout: 60_000,
        password: "admin".into(),
        connection_inactivity_timeout: 2_000,
    };
    let frame = Frame::new(Header::request(function::CREATE_SESSION, 0, 1), &info);
    // Payload: 1 string "admin" (0a 05 ..), 2 varint 60000 (10 e0 d4 03), 3 string "admin" (1a 05 ..),
    // 4 varint 2000 (20 d0 0f): 21 bytes.
    let payload = hex("0a 05 61646d696e  10 e0d403  1a 05 61646d696e  20 d00f");
    assert_eq!(frame.payload, payload);
    // Header, four fixed32 (wire type 5, little-endian): frame_info 0x11000000 (version 1, REQUEST), message_info
    // 0x00000001 (session 0, message 1), service_info 0x10010001 (version 1, service 1, function 1),
    // payload_info 21.
    let header = hex("0d 00000011  15 01000000  1d 01000110  25 15000000");
    let mut want = vec![0x0a, header.len() as u8];
    want.extend(&header);
    want.extend([0x12, payload.len() as u8]);
    want.extend(&payload);
    assert_eq!(frame.encode(), want);
    // On TCP: the magic "\x07xEtRoK\x07" and the length, big-endian.
    let mut tcp = hex("07 78 45 74 52 6f 4b 07  00 00 00 2d");
    tcp.extend(&want);
    assert_eq!(frame.to_tcp(), tcp);

    let (back, used) = parse_tcp(&tcp).unwrap().unwrap();
    assert_eq!((back.clone(), used), (frame, tcp.len()));
    assert_eq!(back.message::<CreateSessionInfo>().unwrap(), info);
}

/// `Base.SetServoingMode(LOW_LEVEL_SERVOING)` in session 0x0102, message 7; and its answer.
#[test]
fn set_servoing_mode_encodes_to_the_bytes_the_protos_give() {
    let frame = Frame::new(
        Header::request(function::SET_SERVOING_MODE, 0x0102, 7),
        &ServoingModeInformation { servoing_mode: servoing_mode::LOW_LEVEL },
    );
    // service_info 0x10020098: version 1, Base (2), SetServoingMode (0x98 = 152). Payload: 1 varint 3.
    let want = hex("0a 14  0d 00000011  15 07000201  1d 98000210  25 02000000  12 02 0803");
    assert_eq!(frame.encode(), want);
    let back = Frame::decode(&want).unwrap();
    assert_eq!(back.header.function, function::SET_SERVOING_MODE);
    assert_eq!((back.header.session_id, back.header.message_id), (0x0102, 7));
    // The answer echoes session, message and function, as a RESPONSE with an empty payload: Empty encodes to no
    // bytes, and proto3 leaves out fields at their default (payload_info 0, the empty payload).
    let answer = Frame { header: back.header.response(error::NONE, 0), payload: vec![] };
    assert_eq!(answer.encode(), hex("0a 0f  0d 00000013  15 07000201  1d 98000210"));
    assert_eq!(Frame::decode(&answer.encode()).unwrap(), answer);
}

/// `BaseCyclic.Refresh` with one actuator, frame 300, the UDP datagram as is.
#[test]
fn refresh_encodes_to_the_bytes_the_protos_give_and_an_error_answer_decodes() {
    let command = Command {
        frame_id: 300,
        actuators: vec![ActuatorCommand {
            command_id: 300,
            flags: 1,
            position: 90.0,
            velocity: -1.5,
            torque_joint: 0.0,
            current_motor: 0.0,
        }],
    };
    let frame = Frame::new(Header::request(function::REFRESH, 5, 300), &command);
    // Command: 1 fixed32 300 (0d 2c010000), 2 ActuatorCommand (12 len ..): 1 fixed32 300 (0d 2c010000),
    // 2 fixed32 1 (15 01000000), 3 float 90.0 = 0x42b40000 (1d 0000b442), 4 float -1.5 = 0xbfc00000
    // (25 0000c0bf); zero torque and current are left out (proto3 defaults).
    let payload = hex("0d 2c010000  12 14  0d 2c010000 15 01000000 1d 0000b442 25 0000c0bf");
    assert_eq!(frame.payload, payload);
    let datagram = frame.encode();
    assert_eq!(&datagram[..22], &hex("0a 14  0d 00000011  15 2c010500  1d 01000310  25 1b000000")[..]);
    let back = Frame::decode(&datagram).unwrap();
    assert_eq!(back.message::<Command>().unwrap(), command);

    // An error answer: DEVICE (3) / WRONG_SERVOING_MODE (75) in the header, an Error payload with the text.
    let payload = ErrorPayload {
        error_code: u32::from(error::DEVICE),
        error_sub_code: u32::from(error::WRONG_SERVOING_MODE),
        error_sub_string: "not in low-level servoing".into(),
    };
    let answer = Frame::new(back.header.response(error::DEVICE, error::WRONG_SERVOING_MODE), &payload);
    let raw = answer.encode();
    assert_eq!(&raw[2..7], &hex("0d 4b300013")[..], "frame_info 0x1300304b: RESPONSE, error 3, sub-error 75");
    let got = Frame::decode(&raw).unwrap();
    assert_eq!(got.error(), Some((error::DEVICE, error::WRONG_SERVOING_MODE, "not in low-level servoing".into())));
}

#[test]
fn the_tcp_stream_waits_for_whole_records_and_refuses_one_out_of_step() {
    let frame = Frame::new(Header::request(function::KEEP_ALIVE, 9, 1), &crate::messages::Empty {});
    let mut two = frame.to_tcp();
    two.extend(frame.to_tcp());
    for cut in 0..frame.to_tcp().len() {
        assert_eq!(parse_tcp(&two[..cut]), Ok(None), "cut at {cut}");
    }
    let (first, used) = parse_tcp(&two).unwrap().unwrap();
    assert_eq!(first, frame);
    assert_eq!(parse_tcp(&two[used..]).unwrap().unwrap().0, frame);
    assert_eq!(parse_tcp(b"GET / HTTP/1.1\r\n"), Err(FrameError::NoMagic));
    let mut huge = TCP_MAGIC.to_vec();
    huge.extend(0x0100_0000u32.to_be_bytes());
    assert_eq!(parse_tcp(&huge), Err(FrameError::TooLong(0x0100_0000)));
    // Garbage as a frame is an error, never a panic.
    for bytes in [&[0xffu8; 40][..], &[0x0a, 0x05, 0x0d][..], &hex("0a 04 0d 00000020")[..]] {
        assert!(Frame::decode(bytes).is_err(), "{bytes:02x?}");
    }
}
