//! The serial chain of a URDF: joints between a base link and a tip link, fixed joints folded in.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

use crate::KinematicsError;
use crate::model::{ArmModel, DEFAULT_MAX_ACCELERATION_RAD_S2, Joint, JointKind};

struct UrdfJoint {
    name: String,
    kind: String,
    parent: String,
    origin: Isometry3<f64>,
    axis: Vector3<f64>,
    lower: f64,
    upper: f64,
    velocity: f64,
}

fn err(msg: impl Into<String>) -> KinematicsError {
    KinematicsError::Urdf(msg.into())
}

fn triple(node: roxmltree::Node<'_, '_>, attr: &str, default: [f64; 3]) -> Result<[f64; 3], KinematicsError> {
    let Some(text) = node.attribute(attr) else { return Ok(default) };
    let values: Vec<f64> = text
        .split_whitespace()
        .map(|v| v.parse::<f64>().map_err(|_| err(format!("{attr}=\"{text}\": {v:?} is not a number"))))
        .collect::<Result<_, _>>()?;
    match values[..] {
        [a, b, c] if values.iter().all(|v| v.is_finite()) => Ok([a, b, c]),
        _ => Err(err(format!("{attr}=\"{text}\" needs three finite numbers"))),
    }
}

fn number(node: roxmltree::Node<'_, '_>, attr: &str) -> Result<Option<f64>, KinematicsError> {
    node.attribute(attr)
        .map(|t| t.trim().parse::<f64>().map_err(|_| err(format!("{attr}=\"{t}\" is not a number"))))
        .transpose()
}

fn child<'a, 'i>(node: roxmltree::Node<'a, 'i>, tag: &str) -> Option<roxmltree::Node<'a, 'i>> {
    node.children().find(|c| c.has_tag_name(tag))
}

/// Parses `urdf` and extracts the chain from `base` to `tip` (defaults: the root link and the only leaf).
pub(crate) fn chain(urdf: &str, base: Option<&str>, tip: Option<&str>) -> Result<ArmModel, KinematicsError> {
    let doc = roxmltree::Document::parse(urdf).map_err(|e| err(format!("not valid XML: {e}")))?;
    let robot = doc.root_element();
    if !robot.has_tag_name("robot") {
        return Err(err(format!("the root element is <{}>, not <robot>", robot.tag_name().name())));
    }
    let robot_name = robot.attribute("name").unwrap_or("urdf").to_owned();
    let links: Vec<&str> =
        robot.children().filter(|c| c.has_tag_name("link")).filter_map(|l| l.attribute("name")).collect();
    // child link -> joint
    let mut by_child: HashMap<String, UrdfJoint> = HashMap::new();
    let mut parents: Vec<String> = Vec::new();
    for j in robot.children().filter(|c| c.has_tag_name("joint")) {
        let name = j.attribute("name").ok_or_else(|| err("a <joint> has no name"))?.to_owned();
        let kind = j.attribute("type").ok_or_else(|| err(format!("joint {name} has no type")))?.to_owned();
        let link_of = |tag: &str| {
            child(j, tag)
                .and_then(|n| n.attribute("link"))
                .map(str::to_owned)
                .ok_or_else(|| err(format!("joint {name} has no <{tag} link=...>")))
        };
        let (parent, child_link) = (link_of("parent")?, link_of("child")?);
        let origin = match child(j, "origin") {
            Some(o) => {
                let [x, y, z] = triple(o, "xyz", [0.0; 3])?;
                let [r, p, yaw] = triple(o, "rpy", [0.0; 3])?;
                Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::from_euler_angles(r, p, yaw))
            }
            None => Isometry3::identity(),
        };
        let axis = match child(j, "axis") {
            Some(a) => Vector3::from(triple(a, "xyz", [1.0, 0.0, 0.0])?),
            None => Vector3::x(),
        };
        let limit = child(j, "limit");
        let get = |attr: &str| limit.map(|l| number(l, attr)).transpose().map(Option::flatten);
        let (lower, upper, velocity) = (get("lower")?, get("upper")?, get("velocity")?);
        if kind == "revolute" && (lower.is_none() || upper.is_none()) {
            return Err(err(format!("revolute joint {name} needs <limit lower=... upper=...>")));
        }
        parents.push(parent.clone());
        let joint = UrdfJoint {
            name,
            kind,
            parent,
            origin,
            axis,
            lower: lower.unwrap_or(0.0),
            upper: upper.unwrap_or(0.0),
            velocity: velocity.unwrap_or(0.0),
        };
        if let Some(other) = by_child.insert(child_link.clone(), joint) {
            return Err(err(format!("link {child_link} is the child of two joints (one is {})", other.name)));
        }
    }
    let base = match base {
        Some(b) => b.to_owned(),
        None => {
            let roots: Vec<&str> = links.iter().copied().filter(|l| !by_child.contains_key(*l)).collect();
            match roots[..] {
                [root] => root.to_owned(),
                _ => return Err(err(format!("expected one root link, found {roots:?}"))),
            }
        }
    };
    let tip = match tip {
        Some(t) => t.to_owned(),
        None => {
            let leaves: Vec<&str> = links.iter().copied().filter(|l| !parents.iter().any(|p| p == l)).collect();
            match leaves[..] {
                [leaf] => leaf.to_owned(),
                _ => return Err(err(format!("several leaf links {leaves:?}: name the tip link"))),
            }
        }
    };
    if !links.contains(&tip.as_str()) {
        return Err(err(format!("no link named {tip}")));
    }

    // Walk from the tip up to the base, then fold the fixed joints into the next movable one.
    let mut path: Vec<&UrdfJoint> = Vec::new();
    let mut link = tip.as_str();
    while link != base {
        let j = by_child.get(link).ok_or_else(|| err(format!("link {tip} is not below {base}")))?;
        path.push(j);
        link = &j.parent;
        if path.len() > by_child.len() {
            return Err(err("the joints form a cycle"));
        }
    }
    path.reverse();
    let mut joints = Vec::new();
    let mut pending = Isometry3::identity();
    for j in path {
        let kind = match j.kind.as_str() {
            "fixed" => {
                pending *= j.origin;
                continue;
            }
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            other => {
                return Err(err(format!(
                    "joint {} is {other}; only revolute, continuous and fixed are supported",
                    j.name
                )));
            }
        };
        let axis = Unit::try_new(j.axis, 1e-12).ok_or_else(|| err(format!("joint {} has a zero axis", j.name)))?;
        let (lower_rad, upper_rad) = match kind {
            JointKind::Revolute => (j.lower, j.upper),
            JointKind::Continuous => (f64::NEG_INFINITY, f64::INFINITY),
        };
        if kind == JointKind::Revolute && !(j.lower.is_finite() && j.upper.is_finite() && j.lower <= j.upper) {
            return Err(err(format!("revolute joint {} needs finite limits with lower <= upper", j.name)));
        }
        if !j.velocity.is_finite() || j.velocity <= 0.0 {
            return Err(err(format!("joint {} needs a finite <limit velocity=...> above 0", j.name)));
        }
        joints.push(Joint {
            name: j.name.clone(),
            kind,
            origin: pending * j.origin,
            axis,
            lower_rad,
            upper_rad,
            max_velocity_rad_s: j.velocity,
            max_acceleration_rad_s2: DEFAULT_MAX_ACCELERATION_RAD_S2,
        });
        pending = Isometry3::identity();
    }
    ArmModel::new(robot_name, base, tip, joints, pending)
}
