//! Retargeting profiles: the types, the built-ins, loading and validation.
//!
//! The file format is described in the [crate documentation](crate).

use std::collections::HashSet;
use std::path::Path;

use dexmouse_protocol::glove::{ACTUATOR_COUNT, GloveChannel};
use serde::Deserialize;

/// Names of the built-in profiles, accepted by [`Profile::builtin`] and [`Profile::load`].
pub const BUILTIN: &[&str] = &["blue-robin", "leap", "adroit", "inspire"];

/// The text of a built-in profile file.
fn builtin_text(name: &str) -> Option<&'static str> {
    match name {
        "blue-robin" => Some(include_str!("../profiles/blue-robin.toml")),
        "leap" => Some(include_str!("../profiles/leap.toml")),
        "adroit" => Some(include_str!("../profiles/adroit.toml")),
        "inspire" => Some(include_str!("../profiles/inspire.toml")),
        _ => None,
    }
}

/// A retargeting profile: how the glove drives each joint of one robot hand.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The profile's name (e.g. `"leap"`).
    pub name: String,
    /// Free text for humans: the hand, the sources of the limits, the choices made.
    pub description: String,
    /// One entry per robot joint, in the order of the hand's joint vector.
    pub joints: Vec<JointMap>,
}

/// How one robot joint follows the glove.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMap {
    /// The joint's name, unique within the profile.
    pub name: String,
    /// The glove channel driving the joint; `None` holds the joint at [`JointMap::open_rad`].
    pub source: Option<GloveChannel>,
    /// Lower joint limit, in radians.
    pub min_rad: f32,
    /// Upper joint limit, in radians.
    pub max_rad: f32,
    /// Target at channel fraction 0 (the glove's open stop), in radians.
    pub open_rad: f32,
    /// Target at channel fraction 1 (the glove's closed stop), in radians.
    pub closed_rad: f32,
    /// The channel fraction at which the joint starts moving from `open_rad`.
    pub from: f32,
    /// The channel fraction at which the joint reaches `closed_rad`.
    pub to: f32,
    /// Whether this joint reports its finger's position back to the glove (resolved: at most one per channel).
    pub feedback: bool,
}

/// Why a profile could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// The file is not valid TOML, or does not have the profile's shape (missing or unknown fields, wrong types).
    #[error("{origin}: {message}")]
    Syntax {
        /// Where the profile came from (file name or path).
        origin: String,
        /// The TOML parser's message, with line and column.
        message: String,
    },
    /// A joint's field has an invalid value.
    #[error("{origin}: joint {index} \"{joint}\": {field} {problem}")]
    Joint {
        /// Where the profile came from (file name or path).
        origin: String,
        /// The joint's 0-based index in the joint vector.
        index: usize,
        /// The joint's name.
        joint: String,
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// A profile-level field is invalid (e.g. no joints).
    #[error("{origin}: {field} {problem}")]
    Profile {
        /// Where the profile came from (file name or path).
        origin: String,
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        problem: String,
    },
    /// The name is neither a built-in profile nor an existing file.
    #[error("profile \"{name}\" is neither a built-in profile ({}) nor an existing file", BUILTIN.join(", "))]
    NotFound {
        /// The name or path asked for.
        name: String,
    },
    /// The file exists but could not be read.
    #[error("{path}: cannot read the profile: {source}")]
    Io {
        /// The path asked for.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProfile {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default, rename = "joint")]
    joints: Vec<RawJoint>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    name: String,
    source: String,
    min_rad: f32,
    max_rad: f32,
    open_rad: f32,
    closed_rad: Option<f32>,
    from: Option<f32>,
    to: Option<f32>,
    feedback: Option<bool>,
}

/// The channel names accepted in `source`, for error messages.
fn valid_sources() -> String {
    let mut names: Vec<&str> = GloveChannel::ALL.iter().map(|c| c.name()).collect();
    names.push("none");
    names.iter().map(|n| format!("\"{n}\"")).collect::<Vec<_>>().join(", ")
}

/// Whether the channel has an actuator (can render force).
fn is_actuated(channel: GloveChannel) -> bool {
    channel.index() < ACTUATOR_COUNT
}

/// The 0-based index of the `[[joint]]` table containing byte `offset` (or headed by its line), if any.
fn joint_table_at(text: &str, offset: usize) -> Option<usize> {
    let rest = text.get(offset..)?;
    let line_end = rest.find('\n').map_or(text.len(), |i| offset + i);
    let before = text.get(..line_end)?;
    let headers = before
        .lines()
        .filter(|line| {
            let t = line.trim();
            t.starts_with("[[")
                && t.split(']').next().is_some_and(|inner| inner.trim_start_matches('[').trim() == "joint")
        })
        .count();
    headers.checked_sub(1)
}

impl Profile {
    /// The built-in profile `name` (one of [`BUILTIN`]), or `None`.
    pub fn builtin(name: &str) -> Option<Profile> {
        let text = builtin_text(name)?;
        Profile::from_toml(text, &format!("{name}.toml")).ok()
    }

    /// Loads a built-in profile by name or, if `name_or_path` is not a built-in name, the TOML file at that path.
    pub fn load(name_or_path: &str) -> Result<Profile, ProfileError> {
        if let Some(text) = builtin_text(name_or_path) {
            return Profile::from_toml(text, &format!("{name_or_path}.toml"));
        }
        match std::fs::read_to_string(Path::new(name_or_path)) {
            Ok(text) => Profile::from_toml(&text, name_or_path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                Err(ProfileError::NotFound { name: name_or_path.to_owned() })
            }
            Err(source) => Err(ProfileError::Io { path: name_or_path.to_owned(), source }),
        }
    }

    /// Parses and validates a profile; `origin` (a file name or path) prefixes every error message.
    pub fn from_toml(text: &str, origin: &str) -> Result<Profile, ProfileError> {
        let raw: RawProfile = toml::from_str(text).map_err(|e| {
            let mut message = e.to_string().trim_end().to_owned();
            if let Some(index) = e.span().and_then(|span| joint_table_at(text, span.start)) {
                message = format!("in joint {index}: {message}");
            }
            ProfileError::Syntax { origin: origin.to_owned(), message }
        })?;
        let profile = Profile::from_raw(raw, origin)?;
        profile.validate(origin)?;
        Ok(profile)
    }

    /// Converts the parsed file, resolving the channel names, the defaults and the feedback joints.
    fn from_raw(raw: RawProfile, origin: &str) -> Result<Profile, ProfileError> {
        let mut joints = Vec::with_capacity(raw.joints.len());
        for (index, j) in raw.joints.into_iter().enumerate() {
            let err = |field, problem: String| ProfileError::Joint {
                origin: origin.to_owned(),
                index,
                joint: j.name.clone(),
                field,
                problem,
            };
            let source = match j.source.as_str() {
                "none" => None,
                name => match GloveChannel::from_name(name) {
                    Some(c) => Some(c),
                    None => {
                        return Err(err(
                            "source",
                            format!("\"{name}\" is not a channel; expected one of {}", valid_sources()),
                        ));
                    }
                },
            };
            let closed_rad = match (j.closed_rad, source) {
                (Some(c), _) => c,
                (None, None) => j.open_rad,
                (None, Some(c)) => {
                    return Err(err("closed_rad", format!("is missing (required for source \"{}\")", c.name())));
                }
            };
            if j.feedback == Some(true) {
                match source {
                    None => return Err(err("feedback", "is set but the joint has source \"none\"".to_owned())),
                    Some(c) if !is_actuated(c) => {
                        let problem = format!("is set but source \"{}\" has no actuator to render force", c.name());
                        return Err(err("feedback", problem));
                    }
                    Some(_) => {}
                }
            }
            joints.push((
                JointMap {
                    name: j.name,
                    source,
                    min_rad: j.min_rad,
                    max_rad: j.max_rad,
                    open_rad: j.open_rad,
                    closed_rad,
                    from: j.from.unwrap_or(0.0),
                    to: j.to.unwrap_or(1.0),
                    feedback: false,
                },
                j.feedback,
            ));
        }
        // Resolve the feedback joints: an explicit `feedback = true`, else the first joint of the channel not
        // marked `feedback = false`. Duplicates are left in place for `validate` to report.
        let explicit: HashSet<GloveChannel> =
            joints.iter().filter(|(_, fb)| *fb == Some(true)).filter_map(|(j, _)| j.source).collect();
        let mut defaulted: HashSet<GloveChannel> = HashSet::new();
        for (joint, fb) in &mut joints {
            let Some(channel) = joint.source.filter(|c| is_actuated(*c)) else { continue };
            joint.feedback = match fb {
                Some(value) => *value,
                None => !explicit.contains(&channel) && defaulted.insert(channel),
            };
        }
        Ok(Profile {
            name: raw.name,
            description: raw.description,
            joints: joints.into_iter().map(|(j, _)| j).collect(),
        })
    }

    /// Checks the invariants every profile must satisfy (see the [crate documentation](crate)); `origin`
    /// prefixes the error messages. [`Profile::from_toml`] calls this; call it on profiles built in code.
    pub fn validate(&self, origin: &str) -> Result<(), ProfileError> {
        let profile_err = |field, problem: &str| ProfileError::Profile {
            origin: origin.to_owned(),
            field,
            problem: problem.to_owned(),
        };
        if self.name.trim().is_empty() {
            return Err(profile_err("name", "must not be empty"));
        }
        if self.joints.is_empty() {
            return Err(profile_err("joint", "list is empty: a profile needs at least one [[joint]]"));
        }
        let mut names: Vec<&str> = Vec::with_capacity(self.joints.len());
        let mut feedback_of: [Option<usize>; ACTUATOR_COUNT] = [None; ACTUATOR_COUNT];
        for (index, j) in self.joints.iter().enumerate() {
            let err = |field, problem: String| ProfileError::Joint {
                origin: origin.to_owned(),
                index,
                joint: j.name.clone(),
                field,
                problem,
            };
            if j.name.trim().is_empty() {
                return Err(err("name", "must not be empty".to_owned()));
            }
            if let Some(first) = names.iter().position(|n| *n == j.name) {
                return Err(err("name", format!("is a duplicate of joint {first}")));
            }
            names.push(&j.name);
            let fields = [
                ("min_rad", j.min_rad),
                ("max_rad", j.max_rad),
                ("open_rad", j.open_rad),
                ("closed_rad", j.closed_rad),
            ];
            for (field, value) in fields.into_iter().chain([("from", j.from), ("to", j.to)]) {
                if !value.is_finite() {
                    return Err(err(field, format!("{value} is not a finite number")));
                }
            }
            if j.min_rad >= j.max_rad {
                return Err(err("min_rad", format!("{} must be less than max_rad {}", j.min_rad, j.max_rad)));
            }
            for (field, value) in [("open_rad", j.open_rad), ("closed_rad", j.closed_rad)] {
                if value < j.min_rad || value > j.max_rad {
                    return Err(err(
                        field,
                        format!("{value} is outside [min_rad, max_rad] = [{}, {}]", j.min_rad, j.max_rad),
                    ));
                }
            }
            if !(0.0..=1.0).contains(&j.from) {
                return Err(err("from", format!("{} is outside [0, 1]", j.from)));
            }
            if !(0.0..=1.0).contains(&j.to) {
                return Err(err("to", format!("{} is outside [0, 1]", j.to)));
            }
            if j.from >= j.to {
                return Err(err("from", format!("{} must be less than to {}", j.from, j.to)));
            }
            if let Some(c) = j.source.filter(|_| j.open_rad == j.closed_rad) {
                let problem = format!(
                    "{} equals open_rad: a joint driven by \"{}\" must move (use source = \"none\" to hold it)",
                    j.closed_rad,
                    c.name()
                );
                return Err(err("closed_rad", problem));
            }
            if j.feedback {
                match j.source {
                    Some(c) if is_actuated(c) => {
                        if let Some(first) = feedback_of[c.index()] {
                            let problem = format!(
                                "is also set on joint {first} \"{}\": at most one feedback joint per channel (\"{}\")",
                                self.joints[first].name,
                                c.name()
                            );
                            return Err(err("feedback", problem));
                        }
                        feedback_of[c.index()] = Some(index);
                    }
                    _ => return Err(err("feedback", "is set but the joint has no actuated source".to_owned())),
                }
            }
        }
        Ok(())
    }

    /// The number of joints (the length of the target and position vectors).
    pub fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// The joint names, in joint order.
    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }

    /// The index of the joint that reports `channel` back to the glove, if any (never for thumb abduction).
    pub fn feedback_joint(&self, channel: GloveChannel) -> Option<usize> {
        self.joints.iter().position(|j| j.feedback && j.source == Some(channel) && is_actuated(channel))
    }
}

#[cfg(test)]
#[path = "profile_tests.rs"]
mod tests;
