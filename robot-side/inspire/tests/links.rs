//! The driver against the simulated hand on real links: Modbus TCP on loopback and Modbus RTU on a
//! pseudo-terminal. Each test waits for the fingers to get where they are sent (bounded by a deadline), never for
//! a fixed time.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::{Duration, Instant};

use dexmouse_hand::HandDriver;
use dexmouse_inspire::driver::{Link, LinkError, RtuLink, TcpLink};
use dexmouse_inspire::modbus::{Request, exception, rtu_frame};
use dexmouse_inspire::model::SimInspire;
use dexmouse_inspire::registers::{error_bit, reg};
use dexmouse_inspire::server::{Shared, serve_rtu, serve_tcp};
use dexmouse_inspire::{InspireConfig, InspireHand};
use dexmouse_pty::Pty;
use dexmouse_rt::Shutdown;

/// The index (register 3) meets an object at 600: closed from 1000 it stops there.
fn hand() -> SimInspire {
    SimInspire::new(1, [None, None, None, Some(600), None, None])
}

/// Reads the hand until `done` says so, for up to 10 s (a loaded machine is slow, never this slow).
fn read_until(hand: &mut InspireHand, what: &str, done: impl Fn(&[f32], &[f32]) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let r = hand.read(Duration::ZERO).unwrap();
        if done(&r.positions_rad, &r.forces_n) {
            return;
        }
        assert!(Instant::now() < deadline, "{what}: still {:?}, forces {:?}", r.positions_rad, r.forces_n);
    }
}

/// Closes the hand: every finger reaches its target but the index, which stops on the object and pushes.
fn close_on_the_object(hand: &mut InspireHand) {
    let config = InspireConfig::load("inspire").unwrap();
    let closed: Vec<f32> = config.actuators.iter().map(|a| a.at_0_rad).collect();
    hand.command(Duration::ZERO, &closed).unwrap();
    read_until(hand, "closing", |q, f| {
        // Joint 2 is the index: 600 of 1000 open is 0.4 of its 1.47 rad.
        let index_at_object = (q[2] - 1.47 * 0.4).abs() < 0.01;
        let others_closed = [0, 1, 3, 4, 5].iter().all(|&j| (q[j] - closed[j]).abs() < 0.01);
        index_at_object && others_closed && f[2] > 0.0
    });
    // The force is the hand's limit (500 units in the configuration), 0.01 N a unit.
    read_until(hand, "pushing", |_, f| {
        (f[2] - 5.0).abs() < 1e-3 && f.iter().enumerate().all(|(j, &v)| j == 2 || v == 0.0)
    });
}

#[test]
fn the_driver_closes_the_hand_over_modbus_tcp_and_reads_the_force_on_the_object() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap().to_string();
    let shared = Shared::new(hand());
    let shutdown = Shutdown::new();
    let server = {
        let (shared, shutdown) = (shared.clone(), shutdown.clone());
        std::thread::spawn(move || serve_tcp(listener, shared, shutdown))
    };
    let link = TcpLink::connect(&addr, 1, Duration::from_secs(2)).unwrap();
    let mut hand = InspireHand::open(Box::new(link), InspireConfig::load("inspire").unwrap()).unwrap();
    // open() wrote the configuration's speed and force limit to every actuator.
    assert_eq!(shared.with_hand(|h| h.read(reg::FORCE_SET, 6)), Ok(vec![500; 6]));
    close_on_the_object(&mut hand);

    // An actuator in error is a fault of its joint, with the bits in words (ERROR is read every 10th reading).
    shared.with_hand(|h| h.inject_error(3, error_bit::OVER_CURRENT));
    let deadline = Instant::now() + Duration::from_secs(10);
    let fault = loop {
        let r = hand.read(Duration::ZERO).unwrap();
        if let Some(f) = r.faults.first() {
            break f.clone();
        }
        assert!(Instant::now() < deadline, "no fault reported");
    };
    assert_eq!((fault.joint, fault.reason.as_str()), (2, "actuator 3: over current"));

    // A request the hand refuses comes back as its exception, and the link goes on.
    let mut raw = TcpLink::connect(&addr, 1, Duration::from_secs(2)).unwrap();
    let refused = raw.transact(&Request::WriteMultiple { addr: reg::ANGLE_ACT, values: vec![0] });
    assert_eq!(refused, Err(LinkError::Exception { function: 0x10, code: exception::ILLEGAL_ADDRESS }));
    assert!(raw.transact(&Request::ReadHolding { addr: reg::ID, count: 1 }).is_ok());
    shutdown.trigger();
    server.join().unwrap().unwrap();
}

#[test]
fn the_driver_closes_the_hand_over_modbus_rtu_on_a_serial_line_and_garbage_on_it_is_skipped() {
    let mut pty = Pty::open(None).unwrap();
    pty.set_timeout(Duration::from_millis(2)).unwrap();
    let slave = pty.slave_path().to_owned();
    let shared = Shared::new(hand());
    let shutdown = Shutdown::new();
    let server = {
        let (shared, shutdown) = (shared.clone(), shutdown.clone());
        std::thread::spawn(move || {
            let mut pty = pty;
            serve_rtu(&mut pty.master, 1, Some(115_200), &shared, &shutdown)
        })
    };
    let open =
        || serialport::new(slave.to_str().unwrap(), 115_200).timeout(Duration::from_millis(1)).open_native().unwrap();
    let mut hand = InspireHand::open(
        Box::new(RtuLink::new(open(), 1, Duration::from_secs(2))),
        InspireConfig::load("inspire").unwrap(),
    )
    .unwrap();
    close_on_the_object(&mut hand);
    drop(hand); // it holds the port exclusively

    // Garbage, a frame with a bad CRC and a frame for another device, then a good request: only it is answered.
    let mut port = open();
    let good = rtu_frame(1, &[0x03, 0x03, 0xe8, 0x00, 0x01]); // read the id (1000)
    let mut corrupt = good.clone();
    corrupt[3] ^= 1;
    let other = rtu_frame(9, &[0x03, 0x03, 0xe8, 0x00, 0x01]);
    let dropped_before = shared.dropped.load(std::sync::atomic::Ordering::Relaxed);
    let mut line = vec![0xff, 0x00, 0x42];
    line.extend(&corrupt);
    line.extend(&other);
    line.extend(&good);
    port.write_all(&line).unwrap();
    let want = rtu_frame(1, &[0x03, 0x02, 0x00, 0x01]);
    let mut got = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while got.len() < want.len() {
        let mut b = [0u8; 64];
        if let Ok(n) = port.read(&mut b) {
            got.extend_from_slice(&b[..n]);
        }
        assert!(Instant::now() < deadline, "no answer; got {got:02x?}");
    }
    assert_eq!(got, want, "one answer, to the good request only");
    assert!(shared.dropped.load(std::sync::atomic::Ordering::Relaxed) > dropped_before);
    shutdown.trigger();
    server.join().unwrap().unwrap();
}

#[test]
fn a_restarted_hand_on_modbus_tcp_is_connected_again_and_set_up_again() {
    let serve = |listener: TcpListener| {
        let (shared, shutdown) = (Shared::new(hand()), Shutdown::new());
        let server = {
            let (shared, shutdown) = (shared.clone(), shutdown.clone());
            std::thread::spawn(move || serve_tcp(listener, shared, shutdown))
        };
        (shared, shutdown, server)
    };
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let (_, shutdown, server) = serve(listener);
    let link = TcpLink::connect(&addr.to_string(), 1, Duration::from_secs(2)).unwrap();
    let mut hand = InspireHand::open(Box::new(link), InspireConfig::load("inspire").unwrap()).unwrap();
    hand.read(Duration::ZERO).unwrap();

    // The hand goes away: its connections close, and readings fail (an error, not a panic, not a hang).
    shutdown.trigger();
    server.join().unwrap().unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while hand.read(Duration::ZERO).is_ok() {
        assert!(Instant::now() < deadline, "readings still succeed with the hand gone");
    }

    // It comes back on the same address, restarted: its own speed and force limit (1000), fingers open.
    let (shared, shutdown, server) = serve(TcpListener::bind(addr).unwrap());
    assert_eq!(shared.with_hand(|h| h.read(reg::FORCE_SET, 6)), Ok(vec![1000; 6]));
    let deadline = Instant::now() + Duration::from_secs(10);
    while hand.read(Duration::ZERO).is_err() {
        assert!(Instant::now() < deadline, "the driver did not connect again");
    }
    // Connected again, the driver wrote the configuration's limits before anything else.
    assert_eq!(shared.with_hand(|h| h.read(reg::FORCE_SET, 6)), Ok(vec![500; 6]));
    assert_eq!(shared.with_hand(|h| h.read(reg::SPEED_SET, 6)), Ok(vec![1000; 6]));
    close_on_the_object(&mut hand);
    shutdown.trigger();
    server.join().unwrap().unwrap();
}
