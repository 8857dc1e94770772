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
