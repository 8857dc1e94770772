//! Typed publish/subscribe over a real Zenoh session pair on loopback: messages arrive decoded with their header,
//! and a malformed payload on the same key is counted, not fatal.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dexmouse_net::zenoh::Wait;
use dexmouse_net::{Qos, TypedPublisher, ZenohArgs, subscribe};
use dexmouse_protocol::net::{Health, LinkState};

/// Below the ephemeral range, so no connection's own port can take it before the session binds it.
fn free_port() -> u16 {
    dexmouse_net::session::free_local_port().unwrap()
}

#[test]
fn typed_messages_arrive_and_garbage_is_counted() {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let a =
        ZenohArgs { listen: vec![endpoint.clone()], no_multicast_scouting: true, ..Default::default() }.open().unwrap();
    let b = ZenohArgs { connect: vec![endpoint], no_multicast_scouting: true, ..Default::default() }.open().unwrap();
    let key = "dexmouse/typed-test/health/x";
    let got = Arc::new(Mutex::new(Vec::new()));
    let sink = got.clone();
    let (_sub, errors) = subscribe::<Health, _>(&a, key, move |rx| sink.lock().unwrap().push(rx.msg)).unwrap();
    let mut publisher = TypedPublisher::<Health>::declare(&b, key, Qos::Telemetry).unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while got.lock().unwrap().len() < 3 {
        assert!(Instant::now() < deadline, "nothing arrived");
        // Garbage on the same key, from a raw publisher: counted, skipped.
        b.put(key, vec![0xFFu8; 7]).wait().unwrap();
        let msg = Health {
            header: publisher.next_header(42),
            agent: "x".into(),
            link: LinkState::Up,
            uptime_s: 0.5,
            counters: vec![("frames".into(), 9)],
        };
        publisher.put(&msg).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    let got = got.lock().unwrap();
    assert_eq!(got[0].agent, "x");
    assert_eq!(got[0].header.stamp_ns, 42);
    assert!(got.windows(2).all(|w| w[1].header.seq == w[0].header.seq + 1), "sequence numbers count up");
    assert!(errors.count() >= 2, "malformed payloads are counted: {}", errors.count());
    assert_eq!(publisher.errors(), 0);
}
