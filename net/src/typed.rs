//! Typed publish and subscribe: postcard payloads, our encoding on every sample, QoS by stream class.

use std::marker::PhantomData;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use dexmouse_protocol::codec::{decode, encode_to_vec};
use dexmouse_protocol::net::{Header, NetMessage};
use zenoh::Wait;
use zenoh::bytes::Encoding;
use zenoh::qos::{CongestionControl, Priority, Reliability};

use crate::NetError;

/// Quality of service by stream class. Every class drops on congestion: a slow peer never blocks a control loop.
///
/// The real-time classes ([`Qos::Control`], [`Qos::State`]) are best-effort: where the session has a datagram link
/// (a `udp/` endpoint beside the `tcp/` one, see [`crate::session::TUNING`]) they take it, so a lost packet costs
/// only its own sample instead of stalling every later one behind a TCP retransmission; over TCP alone they arrive
/// as reliably as before. The others are reliable and take the stream link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qos {
    /// The teleoperation loop (glove state, feedback, hand commands): real-time priority, sent at once,
    /// best-effort.
    Control,
    /// Measured state for observers (hand, arm and wrist state): high priority, sent at once, best-effort.
    State,
    /// Changes observers must not miss (the robot's mode): high priority, sent at once, reliable.
    Event,
    /// Health and other slow telemetry: data priority, batched, reliable.
    Telemetry,
}

impl Qos {
    fn priority(self) -> Priority {
        match self {
            Qos::Control => Priority::RealTime,
            Qos::State | Qos::Event => Priority::InteractiveHigh,
            Qos::Telemetry => Priority::Data,
        }
    }

    /// Whether a sample of this class may be lost on its own (and so takes a datagram link where there is one).
    pub fn reliability(self) -> Reliability {
        match self {
            Qos::Control | Qos::State => Reliability::BestEffort,
            Qos::Event | Qos::Telemetry => Reliability::Reliable,
        }
    }
}

/// A publisher of one message type on one key, numbering its messages.
pub struct TypedPublisher<T> {
    publisher: zenoh::pubsub::Publisher<'static>,
    next_seq: u64,
    errors: u64,
    _type: PhantomData<fn(T)>,
}

impl<T: NetMessage> TypedPublisher<T> {
    /// Declares a publisher of `T` on `key`.
    pub fn declare(session: &zenoh::Session, key: &str, qos: Qos) -> Result<Self, NetError> {
        let publisher = session
            .declare_publisher(key.to_owned())
            .encoding(Encoding::from(T::ENCODING))
            .congestion_control(CongestionControl::Drop)
            .priority(qos.priority())
            .reliability(qos.reliability())
            .express(qos != Qos::Telemetry)
            .wait()
            .map_err(NetError::zenoh(format!("declaring a publisher on {key}")))?;
        Ok(Self { publisher, next_seq: 0, errors: 0, _type: PhantomData })
    }

    /// The header for the next message: the next sequence number, stamped `stamp_ns`.
    pub fn next_header(&mut self, stamp_ns: u64) -> Header {
        let header = Header { seq: self.next_seq, stamp_ns };
        self.next_seq += 1;
        header
    }

    /// Publishes `msg`. A failure is counted (see [`TypedPublisher::errors`]) and returned.
    pub fn put(&mut self, msg: &T) -> Result<(), NetError> {
        self.publisher.put(encode_to_vec(msg)).wait().map_err(|e| {
            self.errors += 1;
            NetError::Zenoh { context: format!("publishing on {}", self.publisher.key_expr()), source: e }
        })
    }

    /// How many headers were handed out, i.e. messages published or attempted.
    pub fn sequenced(&self) -> u64 {
        self.next_seq
    }

    /// How many puts failed.
    pub fn errors(&self) -> u64 {
        self.errors
    }

    /// The key this publishes on.
    pub fn key(&self) -> String {
        self.publisher.key_expr().to_string()
    }
}

/// Counts samples that could not be decoded, and logs the first of each subscriber once.
#[derive(Debug, Default)]
pub struct DecodeErrors(AtomicU64);

impl DecodeErrors {
    /// How many samples failed to decode.
    pub fn count(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// A received message with what Zenoh said about it.
#[derive(Debug, Clone)]
pub struct Received<T> {
    /// The message.
    pub msg: T,
    /// When it arrived, in ns since the Unix epoch.
    pub received_ns: u64,
}

/// Subscribes to `T` on `key`, calling `handler` on Zenoh's receive thread for every sample that decodes.
///
/// The handler must be quick (copy or hand over, never block). Samples that do not decode as `T` are counted in
/// the returned [`DecodeErrors`]; the first is logged with the key and the reason, later ones only counted.
pub fn subscribe<T, F>(
    session: &zenoh::Session,
    key: &str,
    handler: F,
) -> Result<(zenoh::pubsub::Subscriber<()>, Arc<DecodeErrors>), NetError>
where
    T: NetMessage + Send + 'static,
    F: Fn(Received<T>) + Send + Sync + 'static,
{
    let errors = Arc::new(DecodeErrors::default());
    let counter = errors.clone();
    let key_owned = key.to_owned();
    let subscriber = session
        .declare_subscriber(key.to_owned())
        .callback(move |sample| {
            let received_ns = crate::unix_now_ns();
            match decode::<T>(&sample.payload().to_bytes()) {
                Ok(msg) => handler(Received { msg, received_ns }),
                Err(e) => {
                    if counter.0.fetch_add(1, Ordering::Relaxed) == 0 {
                        tracing::warn!(
                            "dropping undecodable {} on {} ({e}, encoding {}); further ones are only counted",
                            T::TYPE_NAME,
                            key_owned,
                            sample.encoding()
                        );
                    }
                }
            }
        })
        .wait()
        .map_err(NetError::zenoh(format!("subscribing to {key}")))?;
    Ok((subscriber, errors))
}
