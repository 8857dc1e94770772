//! The bus against virtual XL330s in memory: typed errors, computed timeouts, group reads with a missing servo.

use std::time::{Duration, Instant};

use super::*;
use crate::control_table::{XL330_M077, items, mode};
use crate::virtual_bus::{MemoryPort, VirtualBus};
use crate::virtual_servo::{VirtualServo, status_error};

const BAUD: u32 = 4_000_000;

fn port(ids: &[u8]) -> MemoryPort {
    let servos = ids
        .iter()
        .map(|&id| {
            let mut s = VirtualServo::new(&XL330_M077, id);
            s.write(Duration::ZERO, items::BAUD_RATE.address, &[6]).unwrap();
            s
        })
        .collect();
    MemoryPort::new(VirtualBus::new(servos, BAUD))
}

fn bus(ids: &[u8]) -> Bus<MemoryPort> {
    Bus::new(port(ids), BusTiming::new(BAUD))
}

#[test]
fn timeouts_follow_the_baud_rate_and_the_packet_sizes() {
    let t = BusTiming { latency_margin: Duration::ZERO, turnaround: Duration::ZERO, ..BusTiming::new(1_000_000) };
    assert_eq!(t.wire(100), Duration::from_millis(1), "10 bit times a byte at 1 Mbps");
    // A Fast Sync Read of 5 × 10 bytes at 1 Mbps: 19 + 78 bytes, the 0.97 ms of hardware.md 1.6.
    assert_eq!(t.timeout(19, 5, 78), Duration::from_micros(970));
    let slow = BusTiming { return_delay: Duration::from_micros(500), ..t };
    assert_eq!(slow.timeout(19, 5, 78), Duration::from_micros(970 + 2500), "Return Delay Time per servo");
    // Far below the 34 ms pad of the SDK-derived crates: a LEAP Hand's Fast Sync Read (16 servos) and the Sync
    // Write queued before it fit one 500 Hz cycle even with a servo missing.
    let t = BusTiming::new(BAUD);
    assert!(t.fast_read_timeout(30, 16, 232) + t.wire(14 + 16 * 5) < Duration::from_millis(2));
}

/// A port whose first read after each request finds nothing and returns only after the reply's deadline (as when
/// the reading thread does not run for that long: a busy machine), the reply already in its buffer.
struct LateReader {
    inner: MemoryPort,
    stall: Duration,
    stalled: bool,
}

impl Read for LateReader {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if !self.stalled {
            self.stalled = true;
            std::thread::sleep(self.stall);
            return Err(io::ErrorKind::TimedOut.into());
        }
        self.inner.read(buf)
    }
}

impl Write for LateReader {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.stalled = false;
        self.inner.write(buf)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

impl Port for LateReader {
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        self.inner.set_read_timeout(timeout)
    }
}

#[test]
fn a_reply_waiting_in_the_port_after_its_deadline_is_taken_not_lost() {
    let servo = VirtualServo::new(&XL330_M077, 1);
    let port = MemoryPort::new(VirtualBus::new(vec![servo], 57_600));
    let timing = BusTiming::new(57_600);
    let stall = timing.timeout(10, 1, 14) * 3;
    let mut b = Bus::new(LateReader { inner: port, stall, stalled: false }, timing);
    assert_eq!(b.ping(1).unwrap().model_number, 1190, "the reply was in the buffer when the deadline passed");
    assert_eq!(b.read_item(1, &items::PRESENT_POSITION).unwrap(), 2048);
}

#[test]
fn ping_read_write_and_named_items() {
    let mut b = bus(&[1, 2]);
    assert_eq!(b.ping(2).unwrap(), PingInfo { model_number: 1190, firmware_version: XL330_M077.firmware_version });
    b.write_item(1, &items::OPERATING_MODE, i64::from(mode::CURRENT_BASED_POSITION)).unwrap();
    assert_eq!(b.read_item(1, &items::OPERATING_MODE).unwrap(), 5);
    b.write_item(1, &items::GOAL_CURRENT, -100).unwrap();
    assert_eq!(b.read_item(1, &items::GOAL_CURRENT).unwrap(), -100, "signed items sign-extend");
    assert_eq!(b.read_item(2, &items::PRESENT_POSITION).unwrap(), 2048);
}

#[test]
fn servo_errors_are_typed() {
    let mut b = bus(&[1]);
    b.write_item(1, &items::TORQUE_ENABLE, 1).unwrap();
    // EEPROM with torque on: the servo refuses with an access error.
    match b.write_item(1, &items::OPERATING_MODE, 3) {
        Err(BusError::Servo { id: 1, error }) => assert_eq!(error, status_error::ACCESS),
        other => panic!("{other:?}"),
    }
    let e = b.write_item(1, &items::OPERATING_MODE, 3).unwrap_err();
    assert!(e.to_string().contains("access error"), "{e}");
    // A hardware error raises the alert bit on every status; the request itself still succeeds.
    b.port_mut().bus_mut().servo_mut(1).unwrap().set_hardware_error(0x20);
    assert_eq!(b.read_item(1, &items::HARDWARE_ERROR_STATUS).unwrap(), 0x20);
}

/// A port in memory that remembers the longest read timeout the bus asked of it.
struct TimeoutWatch {
    inner: MemoryPort,
    longest: Duration,
}

impl std::io::Read for TimeoutWatch {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        self.inner.read(buf)
    }
}

impl std::io::Write for TimeoutWatch {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.inner.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Port for TimeoutWatch {
    fn set_read_timeout(&mut self, timeout: Duration) -> std::io::Result<()> {
        self.longest = self.longest.max(timeout);
        self.inner.set_read_timeout(timeout)
    }
    fn clear_input(&mut self) -> std::io::Result<()> {
        self.inner.clear_input()
    }
}

#[test]
fn a_missing_servo_times_out_after_the_computed_time_only() {
    let mut b = Bus::new(TimeoutWatch { inner: port(&[1]), longest: Duration::ZERO }, BusTiming::new(BAUD));
    let t = Instant::now();
    match b.ping(9) {
        Err(BusError::Timeout { id: 9, waited }) => {
            assert_eq!(waited, b.timing().timeout(10, 1, 14));
            assert!(waited < Duration::from_millis(2));
            // No read waits past the computed deadline (the port is asked for no more than it).
            assert!(b.port_mut().longest <= waited, "asked the port to wait {:?}", b.port_mut().longest);
        }
        other => panic!("{other:?}"),
    }
    // Nor does anything else pad the call: bounded for a loaded machine, whose stalls stay far below this.
    assert!(t.elapsed() < Duration::from_secs(2), "no fixed pad: {:?}", t.elapsed());
    // The bus keeps working.
    assert!(b.ping(1).is_ok());
}

#[test]
fn group_reads_report_each_servo() {
    let mut b = bus(&[1, 2, 4]);
    let ids = [1, 2, 3, 4];
    let data: Vec<u8> = ids.iter().flat_map(|&id| (100 * i16::from(id)).to_le_bytes()).collect();
    b.sync_write(items::GOAL_CURRENT.address, 2, &ids, &data).unwrap();
    for fast in [false, true] {
        let mut out = [0u8; 8];
        let mut status = [ReadStatus::Ok; 4];
        if fast {
            b.fast_sync_read(items::GOAL_CURRENT.address, 2, &ids, &mut out, &mut status).unwrap();
        } else {
            b.sync_read(items::GOAL_CURRENT.address, 2, &ids, &mut out, &mut status).unwrap();
        }
        if fast {
            // The combined reply stops at the missing servo's place in the chain... ours carries the present ones.
            assert_eq!(status[2], ReadStatus::Missing);
        } else {
            assert_eq!(status, [ReadStatus::Ok, ReadStatus::Ok, ReadStatus::Missing, ReadStatus::Ok]);
        }
        assert_eq!(i16::from_le_bytes([out[0], out[1]]), 100, "fast {fast}");
        assert_eq!(i16::from_le_bytes([out[2], out[3]]), 200);
        assert_eq!(status[0], ReadStatus::Ok);
    }
    let items = [(1u8, items::GOAL_CURRENT.address, 2u16), (2, items::MODEL_NUMBER.address, 2), (3, 0, 2)];
    let mut out = [0u8; 6];
    let mut status = [ReadStatus::Ok; 3];
    b.bulk_read(&items, &mut out, &mut status).unwrap();
    assert_eq!(status, [ReadStatus::Ok, ReadStatus::Ok, ReadStatus::Missing]);
    assert_eq!(u16::from_le_bytes([out[2], out[3]]), 1190);
}

#[test]
fn reg_write_action_reboot_and_factory_reset() {
    let mut b = bus(&[1]);
    b.reg_write(1, items::LED.address, &[1]).unwrap();
    assert_eq!(b.read_item(1, &items::LED).unwrap(), 0, "registered, not yet executed");
    assert_eq!(b.read_item(1, &items::REGISTERED_INSTRUCTION).unwrap(), 1);
    b.action(1).unwrap();
    assert_eq!(b.read_item(1, &items::LED).unwrap(), 1);
    b.reboot(1).unwrap();
    assert_eq!(b.read_item(1, &items::LED).unwrap(), 0, "RAM back to defaults");
    assert_eq!(b.read_item(1, &items::BAUD_RATE).unwrap(), 6, "EEPROM kept");
    b.factory_reset(1, 0x02).unwrap();
    assert_eq!(b.read_item(1, &items::BAUD_RATE).unwrap(), 6, "mode 0x02 keeps the baud rate");
}
