//! ROBOTIS's own Python SDK (`dynamixel-sdk`, the reference implementation) and our bus drive the same virtual
//! XL330s (`dexmouse sim-servos`) over a pseudo-terminal through the same session: ping, reads and writes of 1, 2
//! and 4 bytes, Sync Write, Sync Read, Fast Sync Read and Bulk Read of all five. Both must see exactly the same.

mod common;

use std::time::Duration;

use common::{Proc, TempDir, python, s, wait_for};
use dexmouse_dynamixel::bus::{Bus, BusTiming, ReadStatus};
use serde_json::{Value, json};

const IDS: [u8; 5] = [1, 2, 3, 4, 5];

fn servos(dir: &TempDir, name: &str) -> (Proc, String) {
    let link = dir.path().join(name).display().to_string();
    let p = Proc::spawn(
        name,
        dir.path(),
        &s(&["sim-servos", "--model", "xl330-m077", "--ids", "1-5", "--baud", "4000000", "--link", &link]),
    );
    wait_for(Duration::from_secs(20), "the servo bus's link", || std::fs::read_link(&link).ok());
    (p, link)
}

fn sdk_session(link: &str) -> Value {
    let out = std::process::Command::new(python())
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/dxl_sdk_session.py"))
        .args([link, "4000000"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "the dynamixel-sdk session failed (scripts/test.sh installs the SDK): {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn le(bytes: &[u8]) -> i64 {
    let mut v = [0u8; 8];
    v[..bytes.len()].copy_from_slice(bytes);
    i64::from_le_bytes(v)
}

/// The same session as tests/dxl_sdk_session.py, through our bus. Values are reported as the SDK reports them
/// (unsigned little-endian words).
fn our_session(link: &str) -> Value {
    let port = serialport::new(link, 4_000_000).timeout(Duration::from_millis(10)).open_native().unwrap();
    // A pseudo-terminal on a loaded test machine is no real-time link: allow it a generous latency.
    let timing = BusTiming {
        return_delay: Duration::from_micros(500),
        latency_margin: Duration::from_millis(100),
        ..BusTiming::new(4_000_000)
    };
    let mut bus = Bus::new(port, timing);
    let mut ping = serde_json::Map::new();
    for id in IDS {
        ping.insert(id.to_string(), json!(bus.ping(id).unwrap().model_number));
    }
    bus.write(1, 65, &[1]).unwrap();
    bus.write(2, 84, &555u16.to_le_bytes()).unwrap();
    bus.write(3, 112, &12_345u32.to_le_bytes()).unwrap();
    let mut b1 = [0u8; 1];
    let mut b2 = [0u8; 2];
    let mut b4 = [0u8; 4];
    bus.read(1, 65, &mut b1).unwrap();
    let read1 = le(&b1);
    bus.read(2, 84, &mut b2).unwrap();
    let read2 = le(&b2);
    bus.read(3, 112, &mut b4).unwrap();
    let read4 = le(&b4);
    bus.read(4, 6, &mut b1).unwrap();
    let firmware = le(&b1);
    let data: Vec<u8> = IDS.iter().flat_map(|&id| (10 * u16::from(id)).to_le_bytes()).collect();
    bus.sync_write(102, 2, &IDS, &data).unwrap();
    let mut out = [0u8; 10];
    let mut status = [ReadStatus::Missing; 5];
    bus.sync_read(102, 2, &IDS, &mut out, &mut status).unwrap();
    assert_eq!(status, [ReadStatus::Ok; 5]);
    let sync_read: serde_json::Map<_, _> =
        IDS.iter().enumerate().map(|(k, id)| (id.to_string(), json!(le(&out[2 * k..2 * k + 2])))).collect();
    let mut out = [0u8; 50];
    bus.fast_sync_read(126, 10, &IDS, &mut out, &mut status).unwrap();
    assert_eq!(status, [ReadStatus::Ok; 5]);
    let fast: serde_json::Map<_, _> = IDS
        .iter()
        .enumerate()
        .map(|(k, id)| {
            let d = &out[10 * k..10 * k + 10];
            (id.to_string(), json!([le(&d[0..2]), le(&d[2..6]), le(&d[6..10])]))
        })
        .collect();
    let items = [(1u8, 65u16, 1u16), (2, 84, 2), (3, 112, 4), (4, 0, 2), (5, 132, 4)];
    let mut out = [0u8; 13];
    bus.bulk_read(&items, &mut out, &mut status).unwrap();
    assert_eq!(status, [ReadStatus::Ok; 5]);
    let mut bulk = serde_json::Map::new();
    let mut at = 0;
    for (id, _, len) in items {
        let len = usize::from(len);
        bulk.insert(id.to_string(), json!(le(&out[at..at + len])));
        at += len;
    }
    json!({
        "ping": ping, "read1": read1, "read2": read2, "read4": read4, "firmware": firmware,
        "sync_read": sync_read, "fast_sync_read": fast, "bulk_read": bulk,
    })
}

#[test]
fn the_vendor_sdk_and_our_bus_see_the_same_servos() {
    let dir = TempDir::new("dxl-sdk");
    // A fresh bus for each client, so that each starts from the factory state.
    let (mut a, link_a) = servos(&dir, "bus-sdk");
    let theirs = sdk_session(&link_a);
    a.stop();
    let (mut b, link_b) = servos(&dir, "bus-ours");
    let ours = our_session(&link_b);
    b.stop();
    assert_eq!(ours, theirs, "ours:\n{ours:#}\nthe SDK's:\n{theirs:#}");
    // And the values are the servos' own: model 1190, what was written, a servo at rest at 2048.
    assert_eq!(theirs["ping"]["3"], 1190);
    assert_eq!(
        (theirs["read1"].clone(), theirs["read2"].clone(), theirs["read4"].clone()),
        (json!(1), json!(555), json!(12345))
    );
    assert_eq!(theirs["sync_read"]["4"], 40);
    assert_eq!(theirs["fast_sync_read"]["5"], json!([0, 0, 2048]));
    assert_eq!(theirs["bulk_read"]["2"], 555);
}
