//! One control cycle on a Dynamixel bus: a Fast Sync Read of the 10-byte block at 126 (current, velocity,
//! position) and a Sync Write of Goal Position, for 5 servos (the glove) and 16 (a LEAP Hand), against virtual
//! servos on a pseudo-terminal. Ours and ROBOTIS's Python SDK on the same bus in the same run, and the protocol's
//! physical floor at 1 and 4 Mbps from the packet sizes.
//!
//! Run: `cargo bench --bench dynamixel_cycle` (needs the SDK: `./scripts/test.sh` installs it into target/pyenv).

use std::time::{Duration, Instant};

use dexmouse_dynamixel::bus::{Bus, BusTiming, ReadStatus};
use dexmouse_dynamixel::control_table::{XC330_M288, XL330_M077, baud_rate_code, items};
use dexmouse_dynamixel::virtual_bus::{VirtualBus, serve};
use dexmouse_dynamixel::virtual_servo::VirtualServo;
use dexmouse_net::Shutdown;
use dexmouse_pty::Pty;

const BAUD: u32 = 4_000_000;

fn start_bus(n: usize, paced: bool, link: &std::path::Path) -> (Shutdown, std::thread::JoinHandle<()>) {
    let model = if n == 5 { &XL330_M077 } else { &XC330_M288 };
    let first = if n == 5 { 1 } else { 0 };
    let servos = (0..n)
        .map(|k| {
            let mut s = VirtualServo::new(model, first + k as u8);
            let _ = s.write(Duration::ZERO, items::BAUD_RATE.address, &[baud_rate_code(BAUD).unwrap_or(6)]);
            let _ = s.write(Duration::ZERO, items::RETURN_DELAY_TIME.address, &[0]);
            s
        })
        .collect();
    let mut bus = VirtualBus::new(servos, BAUD);
    let mut pty = Pty::open(Some(link)).expect("a pseudo-terminal");
    pty.set_timeout(Duration::from_millis(1)).expect("timeout");
    let stop = Shutdown::new();
    let flag = stop.clone();
    let handle = std::thread::spawn(move || serve(&mut bus, &mut pty.master, paced, &flag));
    (stop, handle)
}

fn ours(link: &std::path::Path, n: usize, cycles: usize) -> f64 {
    let first = if n == 5 { 1 } else { 0 };
    let ids: Vec<u8> = (first..first + n as u8).collect();
    let port = serialport::new(link.to_str().unwrap_or_default(), BAUD)
        .timeout(Duration::from_millis(10))
        .open_native()
        .expect("the bus's pty");
    let mut bus = Bus::new(port, BusTiming { latency_margin: Duration::from_millis(50), ..BusTiming::new(BAUD) });
    let mut out = vec![0u8; 10 * n];
    let mut status = vec![ReadStatus::Missing; n];
    let goals: Vec<u8> = ids.iter().flat_map(|_| 2048i32.to_le_bytes()).collect();
    let mut run = |k: usize| {
        for _ in 0..k {
            bus.fast_sync_read(126, 10, &ids, &mut out, &mut status).expect("fast sync read");
            assert!(status.iter().all(|s| *s == ReadStatus::Ok), "{status:?}");
            bus.sync_write(116, 4, &ids, &goals).expect("sync write");
        }
    };
    run(cycles / 10); // warm up
    let t = Instant::now();
    run(cycles);
    t.elapsed().as_secs_f64() * 1e6 / cycles as f64
}

fn sdk(link: &std::path::Path, n: usize, cycles: usize) -> Option<f64> {
    let python = std::env::var("DEXMOUSE_PYTHON")
        .unwrap_or_else(|_| concat!(env!("CARGO_MANIFEST_DIR"), "/target/pyenv/bin/python").to_owned());
    let first = if n == 5 { "1" } else { "0" };
    let out = std::process::Command::new(python)
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/dxl_sdk_session.py"))
        .args([link.to_str()?, &BAUD.to_string(), "bench", &cycles.to_string(), &n.to_string(), first])
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!("the SDK benchmark failed: {}", String::from_utf8_lossy(&out.stderr));
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["us_per_cycle"].as_f64()
}

/// The wire time of one cycle at `baud`: the Fast Sync Read request and reply and the Sync Write, 10 bit times a
/// byte, with Return Delay Time 0 (no servo turnaround counted).
fn floor_us(n: usize, baud: u32) -> f64 {
    let request = 14 + n;
    let reply = 8 + n * (10 + 4);
    let write = 14 + n * (1 + 4);
    (request + reply + write) as f64 * 10.0 / f64::from(baud) * 1e6
}

fn main() {
    let dir = std::env::temp_dir().join(format!("dexmouse-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let cycles = 2000;
    println!(
        "Dynamixel cycle (Fast Sync Read 10 B at 126 + Sync Write 4 B at 116), virtual servos on a pty, {cycles} cycles"
    );
    println!(
        "{:<8}{:<10}{:>14}{:>14}{:>10}{:>16}{:>16}",
        "servos", "bus", "ours us", "SDK us", "SDK/ours", "floor 1M us", "floor 4M us"
    );
    for n in [5usize, 16] {
        for paced in [false, true] {
            let link = dir.join(format!("bus-{n}-{paced}"));
            let (stop, handle) = start_bus(n, paced, &link);
            std::thread::sleep(Duration::from_millis(50));
            let o = ours(&link, n, cycles);
            let s = sdk(&link, n, cycles);
            stop.trigger();
            let _ = handle.join();
            let sdk_text = s.map_or("n/a".to_owned(), |s| format!("{s:.0}"));
            let ratio = s.map_or("n/a".to_owned(), |s| format!("{:.1}x", s / o));
            let kind = if paced { "paced" } else { "unpaced" };
            println!(
                "{n:<8}{kind:<10}{o:>14.0}{sdk_text:>14}{ratio:>10}{:>16.0}{:>16.0}",
                floor_us(n, 1_000_000),
                floor_us(n, 4_000_000)
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
