//! `KortexArm` against the simulated Gen3 on real sockets (TCP and UDP on loopback): set-up, the cyclic stream,
//! a stalled stream faulting the arm, a new connection clearing it, and the arm left in single-level servoing with
//! its sessions closed when the driver goes. Waits are for events, bounded by deadlines.

use std::net::{TcpListener, UdpSocket};
use std::sync::Arc;
use std::time::{Duration, Instant};

use dexmouse_arm::{ArmCommand, ArmDriver, SimArm};
use dexmouse_kortex::messages::arm_state;
use dexmouse_kortex::server::{Shared, serve};
use dexmouse_kortex::{KortexArm, KortexConfig, KortexError, SimConfig, SimGen3};
use dexmouse_rt::Shutdown;

struct Rig {
    shared: Arc<Shared>,
    config: KortexConfig,
    stop: Shutdown,
    server: Option<std::thread::JoinHandle<std::io::Result<()>>>,
}

impl Rig {
    fn start() -> Self {
        let tcp = TcpListener::bind("127.0.0.1:0").unwrap();
        let udp = UdpSocket::bind("127.0.0.1:0").unwrap();
        let spec = format!("127.0.0.1:{}:{}", tcp.local_addr().unwrap().port(), udp.local_addr().unwrap().port());
        let shared = Shared::new(SimGen3::new(SimArm::new(vec![0.0; 7], vec![1.0; 7], 40.0), SimConfig::default()));
        let stop = Shutdown::new();
        let server = {
            let (shared, stop) = (shared.clone(), stop.clone());
            std::thread::spawn(move || serve(tcp, udp, shared, stop))
        };
        let mut config = KortexConfig::parse(&spec).unwrap();
        // A loaded test machine answers loopback within milliseconds, not always within the 3 ms a real cycle has.
        config.feedback_timeout = Duration::from_millis(50);
        Self { shared, config, stop, server: Some(server) }
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.stop.trigger();
        if let Some(s) = self.server.take() {
            s.join().unwrap().unwrap();
        }
    }
}

fn toward(arm: &mut KortexArm, q: f64, cycles: usize) {
    let start = Instant::now();
    for k in 0..cycles {
        let now = start.elapsed();
        arm.read(now).unwrap();
        arm.command(now, &ArmCommand { positions_rad: vec![q; 7], velocities_rad_s: vec![0.0; 7] }).unwrap();
        std::thread::sleep(Duration::from_micros(if k % 2 == 0 { 1000 } else { 500 }));
    }
}

#[test]
fn the_arm_streams_faults_when_the_stream_stalls_and_a_new_connection_recovers() {
    let rig = Rig::start();
    let mut arm = KortexArm::connect(&rig.config, 7).unwrap();
    assert_eq!(rig.shared.sim().counters().sessions, 2, "one session on TCP, one on UDP");
    // Low-level servoing starts with the stream, not before (the arm faults when a stream does not follow).
    assert_eq!(rig.shared.sim().arm_state(), arm_state::SERVOING_READY);

    // Toward -0.3 rad on every joint (sent as 342.8 degrees): the feedback follows.
    toward(&mut arm, -0.3, 600);
    assert_eq!(rig.shared.sim().arm_state(), arm_state::SERVOING_LOW_LEVEL);
    let r = arm.read(Duration::ZERO).unwrap();
    assert!(r.positions_rad.iter().all(|q| (q + 0.3).abs() < 0.02), "{:?}", r.positions_rad);
    assert_eq!(r.fault, None);
    let c = arm.counters();
    assert_eq!(c.refreshes.load(std::sync::atomic::Ordering::Relaxed), 600);
    assert_eq!(rig.shared.sim().counters().refreshes, 600);

    // The stream stops for longer than the arm's watchdog (500 ms): the arm faults; the next cycle's reading says
    // so, and the arm stays where it was.
    let deadline = Instant::now() + Duration::from_secs(10);
    while rig.shared.sim().arm_state() != arm_state::IN_FAULT {
        assert!(Instant::now() < deadline, "the arm did not fault");
        std::thread::sleep(Duration::from_millis(10));
    }
    arm.command(Duration::ZERO, &ArmCommand { positions_rad: vec![0.5; 7], velocities_rad_s: vec![0.0; 7] }).unwrap();
    let r = arm.read(Duration::ZERO).unwrap();
    assert!(r.fault.as_deref().is_some_and(|f| f.contains("in fault")), "{:?}", r.fault);
    assert!(arm.counters().error_frames.load(std::sync::atomic::Ordering::Relaxed) >= 1);
    let now = rig.shared.now();
    assert!(rig.shared.sim().positions_rad(now).iter().all(|q| (q + 0.3).abs() < 0.02), "held in fault");

    // Dropped, the driver leaves servoing and closes its sessions; a new one clears the fault and servos again.
    drop(arm);
    let mut arm = KortexArm::connect(&rig.config, 7).unwrap();
    assert_eq!(rig.shared.sim().arm_state(), arm_state::SERVOING_READY, "the fault cleared");
    toward(&mut arm, 0.2, 600);
    let r = arm.read(Duration::ZERO).unwrap();
    assert!(r.positions_rad.iter().all(|q| (q - 0.2).abs() < 0.02), "{:?}", r.positions_rad);
    assert_eq!(r.fault, None);
    drop(arm);
    assert_eq!(rig.shared.sim().arm_state(), arm_state::SERVOING_READY, "left in single-level servoing");
}

#[test]
fn wrong_credentials_and_a_wrong_arm_are_clear_errors() {
    let rig = Rig::start();
    let mut bad = rig.config.clone();
    bad.password = "nope".into();
    match KortexArm::connect(&bad, 7) {
        Err(KortexError::Refused { sub_code, .. }) => assert_eq!(sub_code, 15, "INVALID_PASSWORD"),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("logged in with a wrong password"),
    }
    let err = KortexArm::connect(&rig.config, 6).err().expect("six joints for a seven-joint arm");
    assert!(err.to_string().contains("7 actuators"), "{err}");
    let mut nowhere = rig.config.clone();
    nowhere.tcp_port = 1;
    assert!(matches!(KortexArm::connect(&nowhere, 7), Err(KortexError::Io(_))));
    for spec in ["", "host:1", "host:x:2", ":1:2"] {
        assert!(KortexConfig::parse(spec).is_err(), "{spec:?}");
    }
}
