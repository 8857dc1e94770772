//! Simple proportional retargeting from the DEX-Mouse glove to a robot hand.
//!
//! Each glove channel, in the glove's fixed mechanical range (no per-operator calibration, see
//! [`dexmouse_protocol::glove`]), is scaled linearly to the target hand's joint limits. A hand with several active
//! flexion joints per finger gets a *proportional profile*: each joint moves over its own part of the channel's
//! travel. The profile is data, written once per hand, in a small TOML file.
//!
//! # Layout
//! - [`profile`]: [`Profile`] and [`JointMap`], parsing and validation of profile files, the built-in profiles
//!   ([`BUILTIN`]) and [`ProfileError`].
//! - [`map`]: the mapping itself: [`Profile::retarget`] (glove → joint targets) and [`Profile::feedback_ticks`]
//!   (robot joint positions → glove ticks for force feedback), and [`channel_fraction`].
//!
//! # Profile format
//! ```toml
//! name = "leap"                  # required
//! description = "..."            # optional, default ""
//!
//! [[joint]]                      # one table per robot joint, in the order of the hand's joint vector
//! name = "index_pip"             # required, unique, non-empty
//! source = "index"               # required: "index", "middle", "ring", "little", "thumb_flexion",
//!                                #   "thumb_abduction", or "none" (the joint is held at open_rad)
//! min_rad = -0.506               # required: joint limits, min_rad < max_rad
//! max_rad = 1.885
//! open_rad = 0.0                 # required: target at channel fraction 0 (the glove's open stop)
//! closed_rad = 1.5               # target at channel fraction 1; required unless source = "none", and it must
//!                                #   differ from open_rad (a joint that never moves should be "none")
//! from = 0.2                     # optional, default 0: the joint moves over the channel fractions [from, to]
//! to = 1.0                       # optional, default 1; 0 <= from < to <= 1
//! feedback = true                # optional: see below
//! ```
//! Unknown fields are errors. Every number must be finite; `open_rad` and `closed_rad` must lie within
//! `[min_rad, max_rad]`; a profile has at least one joint.
//!
//! **Retargeting** (per joint, `f` = the channel's fraction from open (0) to closed (1), clamped):
//! `u = clamp((f - from) / (to - from), 0, 1)`, `target = open_rad + u * (closed_rad - open_rad)`, clamped to
//! `[min_rad, max_rad]`.
//!
//! **Feedback joint.** Each of the five actuated channels reports one robot joint back to the glove for force
//! rendering (the inverse of the map above). `feedback = true` picks that joint explicitly (at most one per
//! channel, and never on a `"none"` or `"thumb_abduction"` joint: the abduction encoder has no actuator);
//! without it, the first joint of the channel not marked `feedback = false` is used. Marking every joint of a
//! channel `feedback = false` disables force feedback on that channel.
//!
//! Choose a feedback joint whose interval ends at `to = 1`: above its `to` the joint is at `closed_rad` while the
//! operator keeps closing, which the glove would render as a wall. The built-in profiles use the joint that
//! follows the whole travel (`from = 0`, `to = 1`).
//!
//! Error messages name the origin (file name), the joint by its **0-based index** in the joint vector (the same
//! index as in the target slice) and its name, and the field, e.g.
//! `leap.toml: joint 2 "index_pip": open_rad 2.5 is outside [min_rad, max_rad] = [-0.506, 1.885]`.
//!
//! # Built-in profiles
//! `blue-robin` (8 joints; limits **assumed**, no public datasheet), `leap` (16 joints in Dynamixel id order,
//! simulator convention 0 = flat) and `adroit` (the 24 actuated MuJoCo hand joints). The files live in
//! `profiles/` next to this crate and are compiled in; each documents its choices in comments.

pub mod map;
pub mod profile;

pub use map::channel_fraction;
pub use profile::{BUILTIN, JointMap, Profile, ProfileError};
