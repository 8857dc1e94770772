//! One control cycle of the Inspire RH56 over Modbus RTU (one write of ANGLE_SET, a read of ANGLE_ACT and one of
//! FORCE_ACT, and every 10th cycle one of ERROR, as `InspireHand` does), against the simulated hand on a
//! pseudo-terminal paced at 115200 bit/s, and unpaced; and the same over Modbus TCP on loopback. The floor is the
//! cycle's time on the line at 115200 bit/s: its bytes at 8N1 and the 1.75 ms silence that ends each request.
//!
//! Run: `cargo bench -p dexmouse-inspire --bench inspire_cycle`.

use std::time::{Duration, Instant};

use dexmouse_hand::HandDriver;
use dexmouse_inspire::driver::{ERROR_EVERY, RtuLink, TcpLink};
use dexmouse_inspire::modbus::rtu_transaction_time;
use dexmouse_inspire::model::SimInspire;
use dexmouse_inspire::server::{Shared, serve_rtu, serve_tcp};
use dexmouse_inspire::{InspireConfig, InspireHand};
use dexmouse_pty::Pty;
use dexmouse_rt::Shutdown;

const CYCLES: usize = 2000;

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn measure(mut hand: InspireHand) -> (f64, f64, f64) {
    let targets = [0.2f32; 6];
    let mut times: Vec<f64> = (0..CYCLES)
        .map(|k| {
            let t = Instant::now();
            let q = if k % 2 == 0 { targets } else { [0.4; 6] };
            hand.command(Duration::ZERO, &q).expect("command");
            hand.read(Duration::ZERO).expect("read");
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (quantile(&times, 0.5), quantile(&times, 0.99), times.iter().sum::<f64>() / times.len() as f64)
}

fn rtu(paced: bool) -> (f64, f64, f64) {
    let mut pty = Pty::open(None).expect("a pseudo-terminal");
    pty.set_timeout(Duration::from_millis(2)).expect("timeout");
    let path = pty.slave_path().to_str().expect("utf-8").to_owned();
    let shared = Shared::new(SimInspire::new(1, [None; 6]));
    let stop = Shutdown::new();
    let server = {
        let (shared, stop) = (shared.clone(), stop.clone());
        std::thread::spawn(move || serve_rtu(&mut pty.master, 1, paced.then_some(115_200), &shared, &stop))
    };
    let port = serialport::new(&path, 115_200).timeout(Duration::from_millis(1)).open_native().expect("the port");
    let link = RtuLink::new(port, 1, Duration::from_millis(200));
    let hand = InspireHand::open(Box::new(link), InspireConfig::load("inspire").expect("config")).expect("open");
    let r = measure(hand);
    stop.trigger();
    let _ = server.join();
    r
}

fn tcp() -> (f64, f64, f64) {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = listener.local_addr().expect("addr").to_string();
    let shared = Shared::new(SimInspire::new(1, [None; 6]));
    let stop = Shutdown::new();
    let server = {
        let (shared, stop) = (shared.clone(), stop.clone());
        std::thread::spawn(move || serve_tcp(listener, shared, stop))
    };
    let link = TcpLink::connect(&addr, 1, Duration::from_millis(200)).expect("connect");
    let hand = InspireHand::open(Box::new(link), InspireConfig::load("inspire").expect("config")).expect("open");
    let r = measure(hand);
    stop.trigger();
    let _ = server.join();
    r
}

fn main() {
    // Transactions of a cycle, request and answer bytes: the ANGLE_SET write (21, 8), two reads of six registers
    // (8, 17) each, and every 10th cycle the ERROR read (8, 11).
    let floor = rtu_transaction_time(21, 8, 115_200)
        + rtu_transaction_time(8, 17, 115_200) * 2
        + rtu_transaction_time(8, 11, 115_200) / ERROR_EVERY as u32;
    let floor_us = floor.as_secs_f64() * 1e6;
    println!(
        "Inspire RH56 cycle (write ANGLE_SET, read ANGLE_ACT and FORCE_ACT; ERROR every {ERROR_EVERY}th), {CYCLES} cycles"
    );
    println!(
        "wire-time floor at 115200 bit/s: {floor_us:.0} us (8N1, 10 bits a byte; a 1.75 ms frame gap per transaction)"
    );
    println!("{:<34} {:>9} {:>9} {:>9} {:>12}", "link", "p50 us", "p99 us", "mean us", "p50 / floor");
    for (name, (p50, p99, mean)) in
        [("RTU, pty paced at 115200", rtu(true)), ("RTU, pty unpaced", rtu(false)), ("TCP, loopback", tcp())]
    {
        println!("{name:<34} {p50:>9.0} {p99:>9.0} {mean:>9.0} {:>11.2}x", p50 / floor_us);
    }
}
