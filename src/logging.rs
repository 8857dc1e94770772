//! The process's log: `RUST_LOG` (or [`DEFAULT_FILTER`]) as the subscriber's one filter, the refused-handshake
//! filter, and one `fmt` layer.
//!
//! Both filters are global layers of the subscriber. They used to be two per-layer filters nested on the `fmt`
//! layer. A layer filtered that way counts as interested in a callsite when either filter is, and a filter that
//! decides on an event's message (as [`RefusedHandshakes`] does) is interested in every callsite. So every callsite
//! the level filter turned off was live again: Zenoh's `enabled!(DEBUG)` guards answered yes, and it built its
//! `send_push` and `demux` debug spans for every message it sent or received, only to drop them unlogged. A global
//! filter that turns a callsite off turns it off for the whole process, and `Layer::event_enabled` drops an event
//! for every layer without the per-layer filters' bookkeeping.

use tracing::Subscriber;
use tracing_subscriber::EnvFilter;
use tracing_subscriber::fmt::writer::BoxMakeWriter;
use tracing_subscriber::layer::{Context, Layer, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;

/// The filter when `RUST_LOG` is not set: our own crates at info, Zenoh at warn, and the TLS link's certificate
/// chatter at error.
pub const DEFAULT_FILTER: &str = "info,zenoh=warn,zenoh_transport=warn,zenoh_link_tls::utils=error";

/// Installs the process's log, writing to `writer`.
pub fn init(writer: BoxMakeWriter) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(DEFAULT_FILTER));
    subscriber(filter, writer).init();
}

/// The registry under `filter`, with the refused-handshake filter and the `fmt` layer writing to `writer`.
fn subscriber(filter: EnvFilter, writer: BoxMakeWriter) -> impl Subscriber {
    tracing_subscriber::registry()
        .with(filter)
        .with(RefusedHandshakes)
        .with(tracing_subscriber::fmt::layer().with_writer(writer))
}

/// Zenoh's TLS and QUIC listeners warn on every handshake they refuse, and a refused machine redials every few
/// seconds: those warnings go to [`dexmouse_net::refusals`] (counted, and logged once per reason by the agent)
/// instead of the log.
struct RefusedHandshakes;

impl<S: Subscriber> Layer<S> for RefusedHandshakes {
    fn event_enabled(&self, event: &tracing::Event<'_>, _: Context<'_, S>) -> bool {
        if !event.metadata().target().starts_with("zenoh_link") {
            return true;
        }
        struct Message(String);
        impl tracing::field::Visit for Message {
            fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
                if field.name() == "message" {
                    self.0 = format!("{value:?}");
                }
            }
        }
        let mut message = Message(String::new());
        event.record(&mut message);
        !dexmouse_net::refusals::note(&message.0)
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;
    use std::sync::{Arc, Mutex};

    use super::*;

    /// A writer into a shared buffer.
    #[derive(Clone, Default)]
    struct Buffer(Arc<Mutex<Vec<u8>>>);

    impl Write for Buffer {
        fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(bytes);
            Ok(bytes.len())
        }

        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn with_log(buffer: &Buffer, f: impl FnOnce()) {
        let buffer = buffer.clone();
        let writer = BoxMakeWriter::new(move || buffer.clone());
        tracing::subscriber::with_default(subscriber(EnvFilter::new(DEFAULT_FILTER), writer), f);
    }

    #[test]
    fn a_callsite_the_level_filter_turns_off_is_off_for_the_whole_log() {
        with_log(&Buffer::default(), || {
            // Zenoh guards its per-message spans with `enabled!(DEBUG)`; nested per-layer filters answered yes.
            assert!(!tracing::enabled!(target: "zenoh::net::routing::dispatcher::face", tracing::Level::DEBUG));
            assert!(tracing::debug_span!(target: "zenoh::net::primitives::demux", "demux").is_disabled());
            assert!(tracing::trace_span!(target: "zenoh_link_tcp::unicast", "read").is_disabled());
            assert!(tracing::debug_span!("ours").is_disabled());
            // What the filter lets through still is.
            assert!(!tracing::info_span!("ours").is_disabled());
            assert!(tracing::enabled!(target: "zenoh::net::runtime", tracing::Level::WARN));
            assert!(!tracing::enabled!(target: "zenoh::net::runtime", tracing::Level::INFO));
        });
    }

    #[test]
    fn a_refused_handshake_is_counted_not_logged_and_the_rest_is_logged() {
        let buffer = Buffer::default();
        let before = dexmouse_net::refusals::total();
        with_log(&buffer, || {
            tracing::warn!(
                target: "zenoh_link_tls::unicast",
                "Can not accept TLS connection: invalid peer certificate: UnknownIssuer. {}",
                dexmouse_net::refusals::ZENOH_ACCEPT_HINT
            );
            tracing::warn!(target: "zenoh_link_tls::unicast", "a link warning of another kind");
            tracing::warn!("an agent's warning");
            tracing::info!("an agent's news");
            tracing::debug!("an agent's detail");
        });
        let log = String::from_utf8(buffer.0.lock().unwrap().clone()).unwrap();
        assert!(!log.contains("UnknownIssuer"), "{log}");
        assert!(log.contains("a link warning of another kind"), "{log}");
        assert!(log.contains("an agent's warning") && log.contains("an agent's news"), "{log}");
        assert!(!log.contains("an agent's detail"), "{log}");
        assert!(dexmouse_net::refusals::total() > before);
    }
}
