//! A TLS link carries traffic both ways at once without failing. Zenoh 1.10.2's TLS link shared one rustls
//! connection between its receive and transmit tasks through an `UnsafeCell` (eclipse-zenoh/zenoh#2557): a write
//! while the receive task was decrypting a record found the connection's state taken out ("handshake not complete"),
//! the transmit task failed and the transport closed, losing the samples in flight, and the same race is undefined
//! behaviour besides. The workspace patches the crate (`third_party/zenoh-link-tls`, see its README); this test is
//! what shows the patch is needed and works: two sessions of a paired rig open a TLS link, over and over, and both
//! publish reliably at once from the first moment; no link may go down, and every sample must arrive.

mod common;

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use common::{TempDir, dexmouse, free_port, wait_for};
use dexmouse_net::ZenohArgs;
use dexmouse_net::zenoh::Wait;
use dexmouse_net::zenoh::qos::{CongestionControl, Reliability};
use dexmouse_net::zenoh::sample::SampleKind;

const WAIT: Duration = Duration::from_secs(30);
/// How often a fresh pair of sessions opens a link: the race was most likely in a link's first milliseconds
/// (the client decrypting the server's session tickets while the first batches go out).
const ROUNDS: usize = 12;
/// Samples each side publishes per round, as fast as the link takes them.
const SAMPLES: u64 = 3000;

fn pair(args: &[&str]) {
    let out = dexmouse().arg("pair").args(args).output().unwrap();
    assert!(out.status.success(), "pair {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

fn make_rig(dir: &Path) {
    let authority = dir.join("authority");
    pair(&["init", "--rig", "duplex", "--dir", authority.to_str().unwrap()]);
    for role in ["edge", "robot"] {
        let out = dir.join(role);
        let (a, o) = (authority.to_str().unwrap(), out.to_str().unwrap());
        pair(&["add", "--dir", a, "--role", role, "--host", "127.0.0.1", "-o", o]);
    }
}

fn session(dir: &Path, role: &str, listen: Vec<String>, connect: Vec<String>) -> dexmouse_net::Session {
    ZenohArgs { listen, connect, no_multicast_scouting: true, rig_dir: Some(dir.join(role)), ..Default::default() }
        .open()
        .unwrap()
}

/// Counts the samples `session` receives on `key`, and the links of `session` that go down.
fn counters(session: &dexmouse_net::Session, key: &str) -> (Arc<AtomicU64>, Arc<AtomicU64>, impl Sized) {
    let (received, downs) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let r = received.clone();
    let sub = session.declare_subscriber(key).callback(move |_| {
        r.fetch_add(1, Ordering::Relaxed);
    });
    let d = downs.clone();
    let links = session
        .info()
        .link_events_listener()
        .callback(move |event| {
            if event.kind() == SampleKind::Delete {
                d.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .unwrap();
    (received, downs, (sub.wait().unwrap(), links))
}

#[test]
fn a_tls_link_carries_traffic_both_ways_at_once_from_its_first_moment() {
    let dir = TempDir::new("tls-duplex");
    make_rig(dir.path());
    // The edge may publish glove state, the robot glove feedback (the rig's access policy).
    let (to_robot, to_edge) = ("dexmouse/duplex/glove/state", "dexmouse/duplex/glove/feedback");
    let payload = vec![0x5a_u8; 2048];
    for round in 0..ROUNDS {
        let port = free_port();
        let robot = session(dir.path(), "robot", vec![format!("tls/127.0.0.1:{port}")], vec![]);
        let (at_robot, robot_downs, _r) = counters(&robot, to_robot);
        let edge = session(dir.path(), "edge", vec![], vec![format!("tls/127.0.0.1:{port}")]);
        let (at_edge, edge_downs, _e) = counters(&edge, to_edge);
        let robot_zid = robot.zid();
        wait_for(WAIT, "the edge's link to the robot", || {
            edge.info().peers_zid().wait().any(|z| z == robot_zid).then_some(())
        });
        // Both publish at once, reliably, blocking on congestion: nothing may be lost unless a link fails.
        let publisher = |s: &dexmouse_net::Session, key: &'static str| {
            s.declare_publisher(key)
                .reliability(Reliability::Reliable)
                .congestion_control(CongestionControl::Block)
                .wait()
                .unwrap()
        };
        let (edge_pub, robot_pub) = (publisher(&edge, to_robot), publisher(&robot, to_edge));
        // The subscriptions must have reached the publishers' sides first.
        wait_for(WAIT, "the robot's subscription at the edge", || {
            edge_pub.matching_status().wait().unwrap().matching().then_some(())
        });
        wait_for(WAIT, "the edge's subscription at the robot", || {
            robot_pub.matching_status().wait().unwrap().matching().then_some(())
        });
        std::thread::scope(|s| {
            s.spawn(|| (0..SAMPLES).for_each(|_| edge_pub.put(payload.clone()).wait().unwrap()));
            s.spawn(|| (0..SAMPLES).for_each(|_| robot_pub.put(payload.clone()).wait().unwrap()));
        });
        let all = |n: &AtomicU64, downs: &AtomicU64, what: &str| {
            wait_for(WAIT, &format!("round {round}: {what} (links down: {})", downs.load(Ordering::Relaxed)), || {
                (n.load(Ordering::Relaxed) >= SAMPLES).then_some(())
            })
        };
        all(&at_robot, &robot_downs, "every sample at the robot");
        all(&at_edge, &edge_downs, "every sample at the edge");
        let downs = (robot_downs.load(Ordering::Relaxed), edge_downs.load(Ordering::Relaxed));
        assert_eq!(downs, (0, 0), "round {round}: links went down while both sides published (robot, edge)");
        assert_eq!(at_robot.load(Ordering::Relaxed), SAMPLES, "round {round}");
        assert_eq!(at_edge.load(Ordering::Relaxed), SAMPLES, "round {round}");
    }
}
