//! The rig's files, checked with an independent reader (the `openssl` command) where certificates are concerned.

use std::os::unix::fs::PermissionsExt;
use std::process::Command;

use super::*;

struct Tmp(PathBuf);

impl Tmp {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("dexmouse-rig-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        Self(p)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn mode(p: &Path) -> u32 {
    std::fs::metadata(p).unwrap().permissions().mode() & 0o777
}

fn openssl(args: &[&str]) -> String {
    let out = Command::new("openssl").args(args).output().expect("the openssl command");
    assert!(out.status.success(), "openssl {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr)
}

#[test]
fn a_rig_issues_machines_whose_certificates_chain_to_its_authority() {
    let t = Tmp::new("issue");
    let dir = t.0.join("rig");
    let mut rig = RigDir::init(&dir, "lab1").unwrap();
    assert_eq!(mode(&dir), 0o700, "the rig folder is owner-only");
    assert_eq!(mode(&dir.join("ca.key")), 0o600, "the rig's secret");
    assert!(matches!(RigDir::init(&dir, "lab1"), Err(RigError::Exists(_))), "init never overwrites an authority");

    let out = t.0.join("robot-bundle");
    let m = rig.add(Role::Robot, None, &["192.168.1.20".into(), "robot.local".into()], &out).unwrap();
    assert_eq!((m.name.as_str(), m.common_name.as_str()), ("robot", "robot.lab1"));
    assert_eq!(mode(&out.join("machine.key")), 0o600);
    assert_eq!(mode(&out), 0o700);
    let (ca, cert) = (dir.join("ca.pem"), out.join("machine.pem"));
    let verified = openssl(&["verify", "-CAfile", ca.to_str().unwrap(), cert.to_str().unwrap()]);
    assert!(verified.contains(": OK"), "{verified}");
    let text = openssl(&["x509", "-in", cert.to_str().unwrap(), "-noout", "-text"]);
    assert!(text.contains("CN=robot.lab1") || text.contains("CN = robot.lab1"), "{text}");
    assert!(text.contains("IP Address:192.168.1.20") && text.contains("DNS:robot.local"), "{text}");
    assert!(text.contains("TLS Web Server Authentication") && text.contains("TLS Web Client Authentication"));
    // The key in the bundle is the certificate's.
    let pub_cert = openssl(&["x509", "-in", cert.to_str().unwrap(), "-noout", "-pubkey"]);
    let pub_key = openssl(&["pkey", "-in", out.join("machine.key").to_str().unwrap(), "-pubout"]);
    assert_eq!(pub_cert, pub_key);

    // A second machine of the same role gets the next name; the rig file lists both, in order.
    let m2 = rig.add(Role::Robot, None, &[], &t.0.join("robot-2")).unwrap();
    assert_eq!(m2.name, "robot-2");
    assert_ne!(m.serial, m2.serial);
    assert!(matches!(rig.add(Role::Edge, Some("robot"), &[], &t.0.join("x")), Err(RigError::Duplicate(_))));
    let reopened = RigDir::open(&dir).unwrap();
    let names: Vec<&str> = reopened.file.machines.iter().map(|m| m.name.as_str()).collect();
    assert_eq!(names, ["robot", "robot-2"]);

    // Another rig's authority does not vouch for this rig's machines.
    let other = RigDir::init(&t.0.join("other"), "lab2").unwrap();
    let out = Command::new("openssl")
        .args(["verify", "-CAfile", other.dir.join("ca.pem").to_str().unwrap(), cert.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success(), "lab2's authority must not verify lab1's robot");
}

#[test]
fn a_bundle_loads_into_tls_settings_and_refuses_a_readable_key() {
    let t = Tmp::new("bundle");
    let mut rig = RigDir::init(&t.0.join("rig"), "lab1").unwrap();
    let out = t.0.join("edge");
    rig.add(Role::Edge, None, &[], &out).unwrap();
    let b = Bundle::open(&out).unwrap();
    assert_eq!((b.file.rig.as_str(), b.file.role), ("lab1", Role::Edge));
    let s: std::collections::BTreeMap<String, String> = b.zenoh_settings().unwrap().into_iter().collect();
    assert_eq!(s["transport/link/protocols"], r#"["tls", "quic"]"#);
    assert_eq!(s["transport/link/tls/enable_mtls"], "true");
    assert!(s["transport/link/tls/connect_private_key"].ends_with("machine.key\""));
    let policy: serde_json::Value = serde_json::from_str(&s["access_control"]).unwrap();
    assert_eq!(policy, roles::access_policy("lab1"));

    std::fs::set_permissions(out.join("machine.key"), std::fs::Permissions::from_mode(0o644)).unwrap();
    let e = Bundle::open(&out).unwrap_err().to_string();
    assert!(e.contains("readable by others") && e.contains("chmod 600"), "{e}");
    std::fs::remove_file(out.join("bundle.toml")).unwrap();
    assert!(Bundle::open(&out).is_err(), "no bundle.toml, no bundle");
}

#[test]
fn revoking_marks_the_machine_and_bad_names_are_refused() {
    let t = Tmp::new("revoke");
    let mut rig = RigDir::init(&t.0.join("rig"), "lab1").unwrap();
    rig.add(Role::Camera, Some("wrist-cam"), &[], &t.0.join("cam")).unwrap();
    assert!(rig.revoke("wrist-cam").unwrap().revoked);
    assert!(RigDir::open(&t.0.join("rig")).unwrap().file.machines[0].revoked, "saved");
    assert!(matches!(rig.revoke("nobody"), Err(RigError::NoMachine(_))));
    assert!(matches!(RigDir::init(&t.0.join("bad"), "lab 1"), Err(RigError::Name(_))));
    assert!(matches!(rig.add(Role::Edge, None, &["not a host!".into()], &t.0.join("e")), Err(RigError::Host(_))));
}

/// A router bundle of a fresh rig `rig` under `t`.
fn router_bundle(t: &Tmp, rig: &str) -> Bundle {
    let mut dir = RigDir::init(&t.0.join(rig), rig).unwrap();
    let out = t.0.join(format!("{rig}-router"));
    dir.add(Role::Router, None, &[], &out).unwrap();
    Bundle::open(&out).unwrap()
}

#[test]
fn a_router_of_two_rigs_merges_their_policies_and_allows_no_machine_the_other_rigs_keys() {
    let t = Tmp::new("router");
    let (a, b) = (router_bundle(&t, "lab1"), router_bundle(&t, "lab2"));
    let p = router::merged_policy(&[&a, &b]).unwrap();
    assert_eq!(p["default_permission"], "deny");
    let ids: Vec<&str> = p["rules"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap()).collect();
    let mut unique = ids.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), ids.len(), "rule ids stay unique across rigs");
    for policy in p["policies"].as_array().unwrap() {
        let rig = policy["id"].as_str().unwrap().split('/').next().unwrap().to_owned();
        for subject in policy["subjects"].as_array().unwrap() {
            let subject = p["subjects"].as_array().unwrap().iter().find(|s| s["id"] == *subject).unwrap();
            let cn = subject["cert_common_names"][0].as_str().unwrap();
            assert!(cn.ends_with(&format!(".{rig}")), "{cn} in a policy of {rig}");
        }
        for rule in policy["rules"].as_array().unwrap() {
            let rule = p["rules"].as_array().unwrap().iter().find(|r| r["id"] == *rule).expect("the rule exists");
            for key in rule["key_exprs"].as_array().unwrap() {
                let key = key.as_str().unwrap();
                assert!(key.starts_with(&format!("dexmouse/{rig}/")), "{key} in a rule of {rig}");
            }
        }
    }
    // Every machine of both rigs is a subject, once.
    let cns: Vec<&str> =
        p["subjects"].as_array().unwrap().iter().map(|s| s["cert_common_names"][0].as_str().unwrap()).collect();
    assert_eq!(cns.len(), 2 * Role::ALL.len());
    assert!(cns.contains(&"edge.lab1") && cns.contains(&"edge.lab2"));
}

#[test]
fn a_router_of_rigs_gives_each_listener_its_rigs_certificates() {
    let t = Tmp::new("router-listen");
    let (a, b) = (router_bundle(&t, "lab1"), router_bundle(&t, "lab2"));
    let pairs = vec![
        (a.dir.clone(), "tls/0.0.0.0:7447".to_owned()),
        (a.dir.clone(), "quic/0.0.0.0:7447?rel=0".to_owned()),
        (b.dir.clone(), "tls/0.0.0.0:7448".to_owned()),
    ];
    let rigs = router::rig_listeners(&pairs).unwrap();
    assert_eq!(rigs.len(), 2);
    assert_eq!(rigs[0].endpoints.len(), 2);
    let s = router::router_settings(&rigs).unwrap();
    let get = |k: &str| s.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone()).unwrap();
    let endpoints: Vec<String> = serde_json::from_str(&get("listen/endpoints")).unwrap();
    let ca = |b: &Bundle| b.dir.join("ca.pem").canonicalize().unwrap().display().to_string();
    assert!(endpoints[0].starts_with("tls/0.0.0.0:7447#root_ca_certificate_file=") && endpoints[0].contains(&ca(&a)));
    assert!(endpoints[1].starts_with("quic/0.0.0.0:7447?rel=0#") && endpoints[1].contains(&ca(&a)));
    assert!(endpoints[2].contains(&ca(&b)) && !endpoints[2].contains(&ca(&a)));
    assert!(endpoints.iter().all(|e| e.ends_with("enable_mtls=true")));
    let policy: serde_json::Value = serde_json::from_str(&get("access_control")).unwrap();
    assert_eq!(policy["subjects"].as_array().unwrap().len(), 2 * Role::ALL.len());
    assert_eq!(get("transport/link/protocols"), r#"["tls", "quic"]"#);

    // Refused: a bundle of another role, a rig served twice, flags without a tls/ or quic/ endpoint.
    let mut dir = RigDir::open(&t.0.join("lab1")).unwrap();
    let console = t.0.join("lab1-console");
    dir.add(Role::Console, None, &[], &console).unwrap();
    let err = router::rig_listeners(&[(console, "tls/0.0.0.0:1".into())]).unwrap_err().to_string();
    assert!(err.contains("--role router"), "{err}");
    let again = t.0.join("lab1-router-2");
    dir.add(Role::Router, Some("router-2"), &[], &again).unwrap();
    let err = router::rig_listeners(&[(a.dir.clone(), "tls/0.0.0.0:1".into()), (again, "tls/0.0.0.0:2".into())])
        .unwrap_err()
        .to_string();
    assert!(err.contains("already served"), "{err}");
    for bad in ["lab1", "lab1=tcp/0.0.0.0:7447", "=tls/0.0.0.0:1", "lab1=tls/0.0.0.0:1#enable_mtls=false"] {
        assert!(router::parse_rig_listen(bad).is_err(), "{bad}");
    }
    assert_eq!(router::parse_rig_listen("a/b=quic/h:1?rel=0").unwrap(), ("a/b".into(), "quic/h:1?rel=0".into()));
}
