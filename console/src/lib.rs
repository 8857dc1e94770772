//! The operator's console, its model: what the live rig looks like, from the samples a console observes.
//!
//! [`RigModel`] is pure: each `on_*` takes a sample and the time it arrived (`now`, the console's clock), and
//! [`RigModel::snapshot`] says, at `now`, which agents are up or stale, how fast every stream runs against its
//! nominal rate, the gaps in its sequence, the robot's mode, the hand's faults, the arm's state, and warnings that
//! name their cause. The front ends (a terminal view, a web page, Foxglove) render snapshots; the Zenoh callback
//! only hands samples over.

pub mod model;

pub use model::{AgentRow, ArmRow, RigModel, Snapshot, StreamRow, Warning};
