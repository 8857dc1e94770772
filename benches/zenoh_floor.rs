//! Zenoh's own latency floor on this machine, with the agents' own Zenoh settings: the figure the stack's glove→hand
//! and feedback latencies are compared with (`scripts/latency.sh`, BENCHMARKS.md).
//!
//! Ping-pong of a 64-byte sample between two processes over loopback TCP. The bench is the ping; it starts a second
//! copy of itself as the pong. Both sessions are opened from `dexmouse_net::ZenohArgs` exactly as the agents open
//! theirs (`--listen`, `--connect`, `--no-multicast-scouting`, no configuration file), and both publishers are what
//! the agents' control streams use: express, `Priority::RealTime`, `CongestionControl::Drop`. The pong answers
//! from inside Zenoh's receive callback, stamping its receive time into the sample.
//!
//! With `--realtime` both processes first put themselves under the scheduling the demo gives the edge and the robot
//! (`dexmouse_rt::sched::raise_agent_priority`, their `--realtime`: `SCHED_FIFO` where allowed, else a raised nice
//! value), before their sessions start any thread, so every Zenoh thread of both runs under it as the agents' do;
//! without it both run at the priority they were started with. The JSON file names what the ping obtained.
//!
//! At each rate the ping sends on a fixed grid of deadlines (sleeping in between, as an agent woken by its input
//! does), and for every answered sample records:
//! - the round trip (ping send → ping receive of the answer), and half of it;
//! - the one-way time from the ping's send stamp to the pong's receive stamp (both the Unix clock of this one
//!   machine, which is what the agents' latencies are measured on).
//!
//! `cargo bench --bench zenoh_floor [-- --rates 100:2000,1000:5000] [--realtime] [--json FILE]` (rate in Hz :
//! samples).

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_net::zenoh::Wait;
use dexmouse_net::zenoh::qos::{CongestionControl, Priority};
use dexmouse_net::{ZenohArgs, unix_now_ns, zenoh};
use dexmouse_rt::sched::{current_scheduling, raise_agent_priority};

const PONG_ENV: &str = "DEXMOUSE_FLOOR_PONG";
/// Set for the pong when the ping was given `--realtime`.
const REALTIME_ENV: &str = "DEXMOUSE_FLOOR_REALTIME";
const PING_KEY: &str = "dexmouse-floor/ping";
const PONG_KEY: &str = "dexmouse-floor/pong";
const PAYLOAD_BYTES: usize = 64;

/// One answered ping: the ping's send stamp, the pong's receive stamp, the ping's receive stamp (Unix ns).
#[derive(Debug, Clone, Copy)]
struct Echo {
    seq: u64,
    sent_ns: u64,
    pong_rx_ns: u64,
    ping_rx_ns: u64,
}

fn session(listen: &str, connect: Option<&str>) -> zenoh::Session {
    ZenohArgs {
        listen: vec![listen.to_owned()],
        connect: connect.map(|c| vec![c.to_owned()]).unwrap_or_default(),
        no_multicast_scouting: true,
        ..Default::default()
    }
    .open()
    .expect("opening a Zenoh session")
}

fn publisher(session: &zenoh::Session, key: &'static str) -> zenoh::pubsub::Publisher<'static> {
    session
        .declare_publisher(key)
        .express(true)
        .priority(Priority::RealTime)
        .congestion_control(CongestionControl::Drop)
        .wait()
        .expect("declaring a publisher")
}

fn word(bytes: &[u8], i: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&bytes[8 * i..8 * i + 8]);
    u64::from_le_bytes(w)
}

/// The pong: answer every ping from the receive callback, with this process's receive stamp, until stdin closes
/// (the ping holds the other end, so the pong never outlives it).
fn pong(spec: &str) {
    let (listen, connect) = spec.split_once(';').expect("pong spec: LISTEN;CONNECT");
    let session = session(listen, Some(connect));
    let reply = publisher(&session, PONG_KEY);
    let _sub = session
        .declare_subscriber(PING_KEY)
        .callback(move |sample| {
            let rx_ns = unix_now_ns();
            let mut bytes = sample.payload().to_bytes().into_owned();
            if bytes.len() >= 24 {
                bytes[16..24].copy_from_slice(&rx_ns.to_le_bytes());
                let _ = reply.put(bytes).wait();
            }
        })
        .wait()
        .expect("subscribing to pings");
    let mut sink = Vec::new();
    let _ = std::io::stdin().read_to_end(&mut sink);
}

fn free_endpoint() -> String {
    let port = dexmouse_net::session::free_local_port().expect("a free port");
    format!("tcp/127.0.0.1:{port}")
}

/// The `q`-quantile of sorted `v` (nearest rank).
fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let rank = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

struct RateResult {
    rate_hz: u32,
    sent: usize,
    echoes: Vec<Echo>,
    /// How long each measured put took (the ping's own cost of handing a sample to Zenoh), µs.
    put_us: Vec<f64>,
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

impl RateResult {
    fn rtt_us(&self) -> Vec<f64> {
        sorted(self.echoes.iter().map(|e| e.ping_rx_ns.saturating_sub(e.sent_ns) as f64 / 1e3).collect())
    }
    fn one_way_stamped_us(&self) -> Vec<f64> {
        sorted(self.echoes.iter().map(|e| e.pong_rx_ns.saturating_sub(e.sent_ns) as f64 / 1e3).collect())
    }
    fn json(&self) -> serde_json::Value {
        let pct = |v: &[f64]| serde_json::json!({ "p50": quantile(v, 0.5), "p99": quantile(v, 0.99), "max": quantile(v, 1.0) });
        let rtt = self.rtt_us();
        let half: Vec<f64> = rtt.iter().map(|r| r / 2.0).collect();
        serde_json::json!({
            "rate_hz": self.rate_hz,
            "sent": self.sent,
            "answered": self.echoes.len(),
            "round_trip_us": pct(&rtt),
            "one_way_half_rtt_us": pct(&half),
            "one_way_stamped_us": pct(&self.one_way_stamped_us()),
            "put_us": pct(&sorted(self.put_us.clone())),
        })
    }
}

fn run_rate(
    ping: &zenoh::pubsub::Publisher<'_>,
    echoes: &Mutex<Vec<Echo>>,
    next_seq: &mut u64,
    rate_hz: u32,
    samples: usize,
) -> RateResult {
    let period = Duration::from_secs_f64(1.0 / f64::from(rate_hz));
    // Half a second at this rate first, not measured: the same warm state an agent at this rate is in.
    let warmup = (rate_hz / 2) as usize;
    let first_measured = *next_seq + warmup as u64;
    let start = Instant::now();
    let mut put_us = Vec::with_capacity(samples);
    for k in 0..(warmup + samples) {
        let deadline = start + period * k as u32;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let mut bytes = [0u8; PAYLOAD_BYTES];
        bytes[..8].copy_from_slice(&next_seq.to_le_bytes());
        bytes[8..16].copy_from_slice(&unix_now_ns().to_le_bytes());
        *next_seq += 1;
        let before = Instant::now();
        let _ = ping.put(bytes.to_vec()).wait();
        if k >= warmup {
            put_us.push(before.elapsed().as_secs_f64() * 1e6);
        }
    }
    let last = *next_seq;
    // Answers still in flight: wait for the last one, at most a second.
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        if echoes.lock().unwrap().last().is_some_and(|e| e.seq + 1 == last) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let got: Vec<Echo> = echoes.lock().unwrap().drain(..).filter(|e| e.seq >= first_measured && e.seq < last).collect();
    RateResult { rate_hz, sent: samples, echoes: got, put_us }
}

fn main() {
    if let Ok(spec) = std::env::var(PONG_ENV) {
        if std::env::var_os(REALTIME_ENV).is_some() {
            raise_agent_priority("the floor's pong");
        }
        pong(&spec);
        return;
    }
    let mut realtime = false;
    let mut rates: Vec<(u32, usize)> = vec![(100, 2000), (1000, 5000)];
    let mut json_out = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--rates" => {
                let spec = args.next().expect("--rates RATE:SAMPLES,...");
                rates = spec
                    .split(',')
                    .map(|p| {
                        let (r, n) = p.split_once(':').expect("RATE:SAMPLES");
                        (r.parse().expect("a rate in Hz"), n.parse().expect("a sample count"))
                    })
                    .collect();
            }
            "--json" => json_out = Some(args.next().expect("--json FILE")),
            "--realtime" => realtime = true,
            // cargo bench passes --bench; anything else is a filter we do not use.
            _ => {}
        }
    }

    // Before the session starts any thread, as the agents' `main` does: its threads inherit the policy.
    let scheduling = if realtime { raise_agent_priority("the floor's ping") } else { current_scheduling() }.to_string();
    let (ping_ep, pong_ep) = (free_endpoint(), free_endpoint());
    let session = session(&ping_ep, None);
    let echoes = Arc::new(Mutex::new(Vec::<Echo>::with_capacity(16_384)));
    let sink = echoes.clone();
    let _sub = session
        .declare_subscriber(PONG_KEY)
        .callback(move |sample| {
            let ping_rx_ns = unix_now_ns();
            let b = sample.payload().to_bytes();
            if b.len() >= 24 {
                let e = Echo { seq: word(&b, 0), sent_ns: word(&b, 1), pong_rx_ns: word(&b, 2), ping_rx_ns };
                if let Ok(mut v) = sink.lock() {
                    v.push(e);
                }
            }
        })
        .wait()
        .expect("subscribing to pongs");
    let ping = publisher(&session, PING_KEY);
    let mut pong = Command::new(std::env::current_exe().expect("this bench's path"));
    pong.env(PONG_ENV, format!("{pong_ep};{ping_ep}"));
    if realtime {
        pong.env(REALTIME_ENV, "1");
    }
    let mut child = pong.stdin(Stdio::piped()).stdout(Stdio::null()).spawn().expect("starting the pong process");

    // Until the pong answers (its session connected and its subscriber declared here): one ping every 10 ms.
    let mut seq = 0u64;
    let until = Instant::now() + Duration::from_secs(30);
    while echoes.lock().unwrap().is_empty() {
        assert!(Instant::now() < until, "the pong process did not answer within 30 s");
        let mut bytes = [0u8; PAYLOAD_BYTES];
        bytes[..8].copy_from_slice(&seq.to_le_bytes());
        bytes[8..16].copy_from_slice(&unix_now_ns().to_le_bytes());
        seq += 1;
        let _ = ping.put(bytes.to_vec()).wait();
        std::thread::sleep(Duration::from_millis(10));
    }
    echoes.lock().unwrap().clear();

    println!("Zenoh floor: 64-byte ping-pong between two processes, loopback TCP, express, RealTime, Drop");
    println!("(sessions from dexmouse_net::ZenohArgs as the agents open them; {scheduling}; all times in µs)");
    println!(
        "{:>8} {:>7} {:>8} | {:>16} | {:>16} | {:>16} | {:>16}",
        "rate Hz", "sent", "answered", "round trip p50/p99", "RTT/2 p50/p99", "stamped 1-way p50/p99", "put p50/p99"
    );
    let mut results = Vec::new();
    for &(rate_hz, samples) in &rates {
        let r = run_rate(&ping, &echoes, &mut seq, rate_hz, samples);
        let (rtt, one, put) = (r.rtt_us(), r.one_way_stamped_us(), sorted(r.put_us.clone()));
        println!(
            "{:>8} {:>7} {:>8} | {:>8.0} / {:>7.0} | {:>8.0} / {:>7.0} | {:>8.0} / {:>7.0} | {:>8.0} / {:>7.0}",
            rate_hz,
            r.sent,
            r.echoes.len(),
            quantile(&rtt, 0.5),
            quantile(&rtt, 0.99),
            quantile(&rtt, 0.5) / 2.0,
            quantile(&rtt, 0.99) / 2.0,
            quantile(&one, 0.5),
            quantile(&one, 0.99),
            quantile(&put, 0.5),
            quantile(&put, 0.99),
        );
        results.push(r.json());
    }
    drop(child.stdin.take());
    let _ = child.wait();
    if let Some(path) = json_out {
        let doc = serde_json::json!({ "payload_bytes": PAYLOAD_BYTES, "scheduling": scheduling, "rates": results });
        std::fs::write(&path, serde_json::to_vec_pretty(&doc).expect("JSON")).expect("writing the JSON file");
        println!("written {path}");
    }
}
