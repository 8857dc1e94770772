//! Handshakes this process refused: a machine that dialled one of its TLS or QUIC listeners without a certificate
//! of the rig's authority (or without one at all), which Zenoh refuses before it becomes a link, so no policy and
//! no link event ever sees it.
//!
//! Zenoh's listeners warn on every such attempt, and a refused machine redials every few seconds, so the log would
//! fill with the same line. The binary's log filter hands those warnings here instead ([`note`]); the agent's
//! scaffold logs each new reason once, with the count so far, and reports the count in its health as
//! `refused_handshakes` from the first refusal on ([`crate::AgentScaffold::health`]). A refused machine has no
//! name to log: its certificate, if it sent one, was not accepted, and Zenoh's warning does not carry its address.

use std::sync::Mutex;

#[derive(Default)]
struct Refusals {
    total: u64,
    /// Every reason seen, and whether the scaffold has logged it.
    reasons: Vec<(String, bool)>,
}

static REFUSALS: Mutex<Refusals> = Mutex::new(Refusals { total: 0, reasons: Vec::new() });

/// The text Zenoh 1.10 ends its refused-handshake warnings with (its TLS and QUIC accept loops), which is wrong
/// for them: the accept failed at the handshake, not for want of file descriptors.
pub const ZENOH_ACCEPT_HINT: &str = "Hint: increase the system open file limit.";

/// If `message` (from a Zenoh link target) is a refused handshake, counts it and returns true.
pub fn note(message: &str) -> bool {
    let Some(reason) = message.strip_suffix(ZENOH_ACCEPT_HINT) else { return false };
    // Zenoh's errors may end with where they were raised (" at /path/to/file.rs:LINE."): not the machine's reason.
    let reason = reason.split(" at /").next().unwrap_or(reason).trim().trim_end_matches('.').to_owned();
    let mut r = REFUSALS.lock().unwrap_or_else(|p| p.into_inner());
    r.total += 1;
    if !r.reasons.iter().any(|(known, _)| *known == reason) {
        r.reasons.push((reason, false));
    }
    true
}

/// Logs each reason not logged yet, once, as `who`'s (an agent's scaffold calls it with each health report, the
/// router once a second), and returns the count so far.
pub fn log_new(who: &str) -> u64 {
    let (new, total) = take_unlogged();
    for reason in new {
        tracing::warn!(
            "{who}: refused a machine at the TLS/QUIC handshake: {reason} (it holds no certificate of this rig's \
             authority; logged once per reason, every attempt counted in refused_handshakes, {total} so far)"
        );
    }
    total
}

/// Handshakes refused so far.
pub fn total() -> u64 {
    REFUSALS.lock().unwrap_or_else(|p| p.into_inner()).total
}

/// The reasons not logged yet (each is returned once), and the total so far.
fn take_unlogged() -> (Vec<String>, u64) {
    let mut r = REFUSALS.lock().unwrap_or_else(|p| p.into_inner());
    let new = r.reasons.iter_mut().filter(|(_, logged)| !*logged).map(|(reason, logged)| {
        *logged = true;
        reason.clone()
    });
    let new: Vec<String> = new.collect();
    (new, r.total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_are_counted_and_each_reason_is_handed_out_once() {
        let bad = format!("invalid peer certificate: UnknownIssuer. {ZENOH_ACCEPT_HINT}");
        assert!(!note("Accepted TLS connection"), "other messages pass");
        assert!(note(&bad) && note(&bad));
        assert!(note(&format!("received corrupt message of type InvalidContentType {ZENOH_ACCEPT_HINT}")));
        assert!(note(&format!(
            "received corrupt message of type InvalidContentType at /src/x.rs:7. {ZENOH_ACCEPT_HINT}"
        )));
        let (new, total) = take_unlogged();
        assert_eq!(
            new,
            ["invalid peer certificate: UnknownIssuer", "received corrupt message of type InvalidContentType"]
        );
        assert!(total >= 3);
        assert!(note(&bad));
        assert_eq!(take_unlogged().0, Vec::<String>::new(), "a reason is logged once");
        assert!(super::total() >= 4);
    }
}
