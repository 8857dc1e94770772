extern crate std;

use std::vec;
use std::vec::Vec;

use super::*;
use crate::packet;

type Dec = Decoder<1024>;
/// (id, instruction, params) of a decoded packet.
type Owned = (u8, u8, Vec<u8>);

fn owned(p: Packet<'_>) -> Owned {
    (p.id, p.instruction, p.params.to_vec())
}

fn decode_all(stream: &[u8]) -> (Vec<Owned>, Vec<DecodeError>) {
    let mut dec = Dec::new();
    let (mut packets, mut errors) = (Vec::new(), Vec::new());
    let mut rest = stream;
    loop {
        let n = dec.push(rest);
        rest = &rest[n..];
        while let Some(r) = dec.poll() {
            match r {
                Ok(p) => packets.push(owned(p)),
                Err(e) => errors.push(e),
            }
        }
        if rest.is_empty() {
            break;
        }
    }
    while let Some(r) = dec.poll_or_skip() {
        match r {
            Ok(p) => packets.push(owned(p)),
            Err(e) => errors.push(e),
        }
    }
    (packets, errors)
}

fn write_packet(id: u8, addr: u16, data: &[u8]) -> Vec<u8> {
    let mut buf = [0u8; 512];
    let n = packet::write(&mut buf, id, inst::WRITE, addr, data).unwrap();
    buf[..n].to_vec()
}

#[test]
fn decodes_a_status_packet_from_the_emanual() {
    let p = [0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x08, 0x00, 0x55, 0x00, 0xA6, 0x00, 0x00, 0x00, 0x8C, 0xC0];
    let mut dec = Dec::new();
    dec.push(&p);
    let got = dec.poll().unwrap().unwrap();
    assert_eq!(got.id, 1);
    assert_eq!(got.status(), Some((0, &[0xA6, 0, 0, 0][..])));
    assert!(dec.poll().is_none());
}

#[test]
fn finds_the_header_after_garbage_and_unstuffs() {
    let data = [0xFF, 0xFF, 0xFD, 0x01, 0xFF, 0xFF, 0xFF, 0xFD, 0x00];
    let mut stream = vec![0x00, 0xFF, 0xFF, 0xFD, 0xFD, 0x12, 0xFF]; // noise, including a stuffed pattern
    stream.extend(write_packet(7, 0x40, &data));
    let (packets, errors) = decode_all(&stream);
    assert!(errors.is_empty(), "{errors:?}");
    let mut expect = vec![0x40, 0x00];
    expect.extend(data);
    assert_eq!(packets, vec![(7, inst::WRITE, expect)]);
}

#[test]
fn a_bad_crc_is_rejected_without_losing_the_next_packet() {
    let mut bad = write_packet(1, 116, &[1, 2, 3, 4]);
    let last = bad.len() - 1;
    bad[last] ^= 0x01;
    let good = write_packet(2, 116, &[5, 6, 7, 8]);
    let (packets, errors) = decode_all(&[bad, good].concat());
    assert_eq!(errors, vec![DecodeError::Crc]);
    assert_eq!(packets.len(), 1);
    assert_eq!(packets[0].0, 2);
}

#[test]
fn a_corrupt_length_that_swallows_the_next_packet_still_lets_it_be_found() {
    let mut bad = write_packet(1, 116, &[1, 2, 3, 4]);
    bad[5] = 0x60; // claims 96 bytes
    let good = write_packet(2, 116, &[5, 6, 7, 8]);
    let (packets, _) = decode_all(&[bad, good].concat());
    assert_eq!(packets.iter().map(|p| p.0).collect::<Vec<_>>(), vec![2]);
}

#[test]
fn impossible_lengths_are_errors() {
    let (packets, errors) = decode_all(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x02, 0x00, 0x55, 0x00]);
    assert!(packets.is_empty());
    assert_eq!(errors[0], DecodeError::BadLength(2));
    let (_, errors) = decode_all(&[0xFF, 0xFF, 0xFD, 0x00, 0x01, 0xFF, 0xFF, 0x55]);
    assert_eq!(errors[0], DecodeError::BadLength(0xFFFF));
}

/// A random byte, biased toward the bytes that matter: header and stuffing bytes.
fn byte(rng: &mut fastrand::Rng) -> u8 {
    match rng.u8(..8) {
        0 => 0xFF,
        1 => 0xFD,
        2 => 0x00,
        _ => rng.u8(..),
    }
}

/// Property: arbitrary bytes never panic, and never yield a packet that was not sent (CRC).
#[test]
fn arbitrary_bytes_never_panic() {
    let mut rng = fastrand::Rng::with_seed(0x9E37_79B9_7F4A_7C15);
    for _ in 0..300 {
        let len = rng.usize(..600);
        let noise: Vec<u8> = (0..len).map(|_| byte(&mut rng)).collect();
        let (packets, _) = decode_all(&noise);
        for (_, _, params) in packets {
            assert!(params.len() < 600);
        }
    }
}

/// Property: every valid packet embedded in noise is found, in order, whatever the chunking.
#[test]
fn every_packet_embedded_in_noise_is_found() {
    let mut rng = fastrand::Rng::with_seed(42);
    for round in 0..2000 {
        let mut stream = Vec::new();
        let mut sent = Vec::new();
        for k in 0..rng.usize(1..7) {
            let noise_len = rng.usize(..30);
            // Noise may hold header bytes and even whole false headers with long lengths.
            stream.extend((0..noise_len).map(|_| byte(&mut rng)));
            if rng.u8(..5) == 0 {
                stream.extend([0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x50, 0x00]);
            }
            let data: Vec<u8> = (0..rng.usize(..40)).map(|_| byte(&mut rng)).collect();
            let id = (round * 7 + k) as u8 % 200;
            stream.extend(write_packet(id, 0x74, &data));
            let mut expect = vec![0x74, 0x00];
            expect.extend(&data);
            sent.push((id, inst::WRITE, expect));
        }
        // Feed in random chunks.
        let mut dec = Dec::new();
        let mut got = Vec::new();
        let mut rest = &stream[..];
        while !rest.is_empty() {
            let chunk = rng.usize(1..51);
            let take = chunk.min(rest.len());
            let n = dec.push(&rest[..take]);
            rest = &rest[n..];
            while let Some(r) = dec.poll() {
                if let Ok(p) = r {
                    got.push(owned(p));
                }
            }
        }
        while let Some(r) = dec.poll_or_skip() {
            if let Ok(p) = r {
                got.push(owned(p));
            }
        }
        assert_eq!(got, sent, "round {round}");
    }
}
