//! One router for several rigs: each rig's listeners carry that rig's certificates, and the router enforces every
//! rig's access policy at once.
//!
//! A Zenoh endpoint's own parameters (`tls/HOST:PORT#root_ca_certificate_file=...;...`) override the session's
//! `transport/link/tls` settings for that listener alone, so a listener of rig A presents the router's certificate
//! of A's authority and accepts only machines of A's authority, and one of rig B the same for B. The policies are
//! merged into one: each rule, subject and policy id is prefixed with its rig's name, and since every subject is a
//! certificate's common name, `<role>.<rig>`, and every rule's keys lie under `dexmouse/<rig>/`, a machine of one rig
//! is allowed nothing of another's (the default is deny). Pure: no network, no Zenoh.

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::{Bundle, RigError, Role, read};

/// One rig the router serves: its router bundle and the endpoints it listens on for that rig.
#[derive(Debug, Clone)]
pub struct RigListener {
    /// The router's bundle of that rig (`pair add --role router`).
    pub bundle: Bundle,
    /// Where the router listens for that rig's machines (`tls/...`, `quic/...?rel=0`).
    pub endpoints: Vec<String>,
}

/// Parses `BUNDLE_DIR=ENDPOINT` (the router's `--rig-listen`) into the bundle's folder and the endpoint.
pub fn parse_rig_listen(arg: &str) -> Result<(PathBuf, String), String> {
    let (dir, endpoint) = arg
        .split_once('=')
        .ok_or_else(|| format!("{arg:?}: expected BUNDLE_DIR=ENDPOINT, e.g. lab1=tls/0.0.0.0:7447"))?;
    let protocol = endpoint.split('/').next().unwrap_or_default();
    if dir.is_empty() || !matches!(protocol, "tls" | "quic") {
        return Err(format!("{arg:?}: expected BUNDLE_DIR=ENDPOINT with a tls/ or quic/ endpoint"));
    }
    if endpoint.contains('#') {
        return Err(format!(
            "{arg:?}: the endpoint's own #parameters are the router's to set (the rig's certificates)"
        ));
    }
    Ok((PathBuf::from(dir), endpoint.to_owned()))
}

/// Groups `(bundle folder, endpoint)` pairs by bundle, opening each bundle once and checking it is a router's.
pub fn rig_listeners(pairs: &[(PathBuf, String)]) -> Result<Vec<RigListener>, RigError> {
    let mut rigs: Vec<RigListener> = Vec::new();
    for (dir, endpoint) in pairs {
        let canonical = dir.canonicalize().unwrap_or_else(|_| dir.clone());
        if let Some(r) = rigs.iter_mut().find(|r| r.bundle.dir == canonical) {
            r.endpoints.push(endpoint.clone());
            continue;
        }
        let mut bundle = Bundle::open(dir)?;
        bundle.dir = canonical;
        if bundle.file.role != Role::Router {
            return Err(RigError::Invalid {
                path: bundle.dir.join("bundle.toml"),
                why: format!(
                    "a {} machine's bundle: a router needs its own (`dexmouse pair add --role router`)",
                    bundle.file.role.name()
                ),
            });
        }
        if let Some(other) = rigs.iter().find(|r| r.bundle.file.rig == bundle.file.rig) {
            return Err(RigError::Invalid {
                path: bundle.dir.clone(),
                why: format!(
                    "rig {} is already served with the bundle {}",
                    bundle.file.rig,
                    other.bundle.dir.display()
                ),
            });
        }
        rigs.push(RigListener { bundle, endpoints: vec![endpoint.clone()] });
    }
    Ok(rigs)
}

/// `endpoint` with the bundle's certificates as its own parameters: this listener presents the bundle's machine
/// certificate and accepts only peers whose certificate the bundle's authority signed.
pub fn listener_endpoint(bundle: &Bundle, endpoint: &str) -> Result<String, RigError> {
    let file = |f: &str| -> Result<String, RigError> {
        let p = bundle.dir.join(f);
        let p = p.canonicalize().map_err(crate::io(&p))?;
        let s = p.display().to_string();
        if s.contains([';', '=', '#']) {
            return Err(RigError::Invalid {
                path: p,
                why: "a path with ';', '=' or '#' cannot be an endpoint's".into(),
            });
        }
        Ok(s)
    };
    Ok(format!(
        "{endpoint}#root_ca_certificate_file={};listen_certificate_file={};listen_private_key_file={};enable_mtls=true",
        file("ca.pem")?,
        file("machine.pem")?,
        file("machine.key")?
    ))
}

/// The access policies of every rig in `bundles`, as one: ids prefixed with the rig's name.
pub fn merged_policy(bundles: &[&Bundle]) -> Result<Value, RigError> {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for bundle in bundles {
        let path = bundle.dir.join("policy.json5");
        let policy: Value = serde_json::from_str(&read(&path)?).map_err(|e| RigError::Invalid {
            path: path.clone(),
            why: format!("not the JSON that `pair add` writes, which merging policies needs: {e}"),
        })?;
        let rig = &bundle.file.rig;
        let invalid = |why: &str| RigError::Invalid { path: path.clone(), why: why.to_owned() };
        if policy["default_permission"] != "deny" {
            return Err(invalid("a merged policy needs every rig's default to be deny"));
        }
        let prefixed = |v: &Value| -> Result<Value, RigError> {
            v.as_str().map(|s| Value::from(format!("{rig}/{s}"))).ok_or_else(|| invalid("an id that is not a string"))
        };
        let list = |name: &str| -> Result<Vec<Value>, RigError> {
            policy[name].as_array().cloned().ok_or_else(|| invalid(&format!("no list of {name}")))
        };
        for mut rule in list("rules")? {
            rule["id"] = prefixed(&rule["id"])?;
            rules.push(rule);
        }
        for mut subject in list("subjects")? {
            subject["id"] = prefixed(&subject["id"])?;
            subjects.push(subject);
        }
        for mut p in list("policies")? {
            p["id"] = prefixed(&p["id"])?;
            let rename = |name: &str, p: &mut Value| -> Result<(), RigError> {
                let ids = p[name].as_array().cloned().ok_or_else(|| invalid(&format!("a policy without {name}")))?;
                p[name] = Value::Array(ids.iter().map(prefixed).collect::<Result<_, _>>()?);
                Ok(())
            };
            rename("rules", &mut p)?;
            rename("subjects", &mut p)?;
            policies.push(p);
        }
    }
    Ok(serde_json::json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }))
}

/// The Zenoh settings (configuration path, JSON5 value) of a router serving `rigs`: TLS and QUIC only, mutual
/// authentication, each rig's listeners with that rig's certificates, every rig's policy.
pub fn router_settings(rigs: &[RigListener]) -> Result<Vec<(String, String)>, RigError> {
    let first = rigs.first().ok_or_else(|| RigError::Invalid {
        path: Path::new(".").to_owned(),
        why: "a router of rigs needs at least one rig".into(),
    })?;
    // The first rig's settings for the session (protocols, mTLS, its certificates as the default), without its
    // policy: the merged one replaces it.
    let mut s: Vec<(String, String)> =
        first.bundle.zenoh_settings()?.into_iter().filter(|(k, _)| k != "access_control").collect();
    let bundles: Vec<&Bundle> = rigs.iter().map(|r| &r.bundle).collect();
    let policy = merged_policy(&bundles)?;
    s.push(("access_control".to_owned(), policy.to_string()));
    let mut endpoints = Vec::new();
    for r in rigs {
        for e in &r.endpoints {
            endpoints.push(listener_endpoint(&r.bundle, e)?);
        }
    }
    s.push(("listen/endpoints".to_owned(), Value::from(endpoints).to_string()));
    Ok(s)
}
