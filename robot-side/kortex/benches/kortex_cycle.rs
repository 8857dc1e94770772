//! The Kortex cyclic link at 1 kHz over loopback UDP: `KortexArm` (one `BaseCyclic.Refresh` per cycle, waiting for
//! its `Feedback`) against the simulated Gen3's server (`dexmouse_kortex::server`), for SECONDS (default 60).
//! Prints the Refresh round trip (p50, p99, max), the cycles that started late (more than 0.5 ms after their slot),
//! and the feedback missed or late, the figures BENCHMARKS.md keeps.
//!
//! Run: `cargo bench -p dexmouse-kortex --bench kortex_cycle [-- SECONDS]`.

use std::net::{TcpListener, UdpSocket};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use dexmouse_arm::{ArmCommand, ArmDriver, SimArm};
use dexmouse_kortex::server::{Shared, serve};
use dexmouse_kortex::{KortexArm, KortexConfig, SimConfig, SimGen3};
use dexmouse_rt::Shutdown;

fn main() {
    let seconds: u64 = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(60);
    let tcp = TcpListener::bind("127.0.0.1:0").unwrap();
    let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
    let spec = format!("127.0.0.1:{}:{}", tcp.local_addr().unwrap().port(), udp.local_addr().unwrap().port());
    let shared = Shared::new(SimGen3::new(SimArm::new(vec![0.0; 7], vec![1.4; 7], 60.0), SimConfig::default()));
    let stop = Shutdown::new();
    let server = {
        let (shared, stop) = (shared.clone(), stop.clone());
        std::thread::spawn(move || serve(tcp, udp, shared, stop))
    };
    let mut arm = KortexArm::connect(&KortexConfig::parse(&spec).unwrap(), 7).unwrap();
    let counters = arm.counters();

    let period = Duration::from_millis(1);
    let cycles = seconds * 1000;
    let (mut rtt_us, mut late) = (Vec::with_capacity(cycles as usize), 0u64);
    let start = Instant::now();
    let mut next = start;
    for k in 0..cycles {
        next += period;
        let wait = next.saturating_duration_since(Instant::now());
        if wait.is_zero() {
            if Instant::now() - next > period / 2 {
                late += 1;
            }
            next = Instant::now();
        } else {
            std::thread::sleep(wait);
        }
        let t = k as f64 / 1000.0;
        let q = 0.3 * (t * 0.5).sin();
        let command = ArmCommand { positions_rad: vec![q; 7], velocities_rad_s: vec![0.15 * (t * 0.5).cos(); 7] };
        let sent = Instant::now();
        arm.command(start.elapsed(), &command).unwrap();
        rtt_us.push(sent.elapsed().as_secs_f64() * 1e6);
        arm.read(start.elapsed()).unwrap();
    }
    let wall = start.elapsed().as_secs_f64();
    rtt_us.sort_by(f64::total_cmp);
    let q = |p: f64| rtt_us[((rtt_us.len() - 1) as f64 * p).round() as usize];
    println!("Kortex cyclic link over loopback UDP, {cycles} cycles at 1 kHz ({wall:.1} s wall)");
    println!("Refresh round trip: p50 {:.0} us, p99 {:.0} us, max {:.0} us", q(0.5), q(0.99), rtt_us[rtt_us.len() - 1]);
    println!(
        "late cycles (> 0.5 ms after their slot): {late}; feedback missed {}, late {}; error frames {}",
        counters.missed.load(Ordering::Relaxed),
        counters.late.load(Ordering::Relaxed),
        counters.error_frames.load(Ordering::Relaxed)
    );
    println!("the simulated arm answered {} Refresh calls", shared.sim().counters().refreshes);
    drop(arm);
    stop.trigger();
    let _ = server.join();
}
