//! How often this machine itself stalls: the stall witness (`dexmouse_rt::stalls`, one real-time thread pinned to
//! each CPU, waking every 5 ms) for SECONDS (default 30) with nothing beside it, then beside one and two CPU-bound
//! processes (`yes`), one after the other in one run. A stall here is a CPU that did not run a `SCHED_FIFO` thread
//! for 20 ms or more: not the machine's scheduler (that thread preempts every normal task at once) but the CPU
//! itself, e.g. a virtual CPU its host withheld.
//!
//!     cargo bench -p dexmouse-rt --bench machine_stalls [-- SECONDS]

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use dexmouse_rt::stalls::StallWitness;

fn main() {
    let seconds: u64 = std::env::args().skip(1).find_map(|a| a.parse().ok()).unwrap_or(30);
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("machine_stalls: {seconds} s per row, {cpus} CPUs; a stall: a real-time thread woke 20 ms or more late");
    println!("| beside | wake-ups | stalls ≥ 20 ms | ≥ 50 ms | longest (ms) | total (ms) | per CPU | real-time |");
    println!("|---|---:|---:|---:|---:|---:|---|---|");
    for load in [0, 1, 2] {
        let mut hogs: Vec<Child> =
            (0..load).map(|_| Command::new("yes").stdout(Stdio::null()).spawn().expect("starting yes")).collect();
        let witness = StallWitness::start();
        std::thread::sleep(Duration::from_secs(seconds));
        let s = witness.finish();
        for h in &mut hogs {
            let _ = h.kill();
            let _ = h.wait();
        }
        let per_cpu: Vec<String> =
            (0..cpus).map(|c| s.first.iter().filter(|x| x.cpu == c).count().to_string()).collect();
        println!(
            "| {} | {} | {} | {} | {:.1} | {:.1} | {} | {} |",
            match load {
                0 => "nothing".to_owned(),
                n => format!("{n} × yes"),
            },
            s.wakeups,
            s.count,
            s.at_least(Duration::from_millis(50)),
            s.longest.as_secs_f64() * 1e3,
            s.total.as_secs_f64() * 1e3,
            per_cpu.join(" / "),
            if s.realtime { "yes" } else { "no (normal policy)" }
        );
    }
}
