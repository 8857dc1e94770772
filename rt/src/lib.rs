//! Process plumbing shared by every DEX-Mouse agent and simulator, with no network and no device in it: the
//! shutdown signal every `run` takes, and the scheduling priority of the loops that keep deadlines.
//!
//! - [`shutdown`]: [`Shutdown`], set once by Ctrl-C, SIGTERM or a test, seen by every loop of the process.
//! - [`sched`]: real-time priority for a loop thread, a raised nice value for a whole process.
//! - [`stalls`]: a witness of the machine's own stalls (a CPU that did not run), to tell them from the stack's.
//!
//! The simulators' crates depend on this one and not on `dexmouse-net`, so a simulator never pulls in Zenoh.

pub mod sched;
pub mod shutdown;
pub mod stalls;

pub use shutdown::Shutdown;
