//! A rig of our own: its certificate authority, one certificate per machine, the bundle each machine gets, and
//! the access policy its roles imply.
//!
//! - [`roles`]: the roles and [`roles::access_policy`], Zenoh's `access_control` for a rig (pure).
//! - [`RigDir`]: the rig's folder, `pair init` and `pair add`: `rig.toml` (the machines), `ca.pem` and the rig's
//!   secret, `ca.key`.
//! - [`Bundle`]: what one machine holds (`bundle.toml`, `ca.pem`, `machine.pem`, `machine.key`, `policy.json5`)
//!   and the Zenoh settings it implies ([`Bundle::zenoh_settings`]: TLS only, over TCP or QUIC for a datagram link;
//!   mutual authentication; the policy).
//! - [`router`]: one router for several rigs (each rig's listeners with its certificates, every rig's policy).
//!
//! Private keys are written owner-only (0600) in folders that are owner-only (0700). No network, no Zenoh: the
//! network crate applies the settings.

pub mod roles;
pub mod router;

use std::io::Write;
use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair, KeyUsagePurpose,
    SanType, SerialNumber,
};
use serde::{Deserialize, Serialize};
use time::{Duration as TimeDuration, OffsetDateTime};

pub use roles::Role;

/// How long a machine's certificate is valid.
pub const MACHINE_VALIDITY_DAYS: i64 = 2 * 365;
/// How long the rig's authority is valid.
pub const CA_VALIDITY_DAYS: i64 = 10 * 365;

/// Why a rig operation failed.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// A file is not what it should be.
    #[error("{path}: {why}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
    /// `pair init` into a folder that already holds a rig.
    #[error("{0} already holds a rig (rig.toml): refusing to overwrite its authority")]
    Exists(PathBuf),
    /// The rig's name is not usable in keys and common names.
    #[error("rig name {0:?}: use letters, digits, '-' and '_'")]
    Name(String),
    /// A machine of that name is already in the rig.
    #[error("the rig already has a machine named {0:?} (names are unique; revoke it or pick another)")]
    Duplicate(String),
    /// No machine of that name.
    #[error("the rig has no machine named {0:?}")]
    NoMachine(String),
    /// A host is neither an IP address nor a DNS name.
    #[error("--host {0:?} is neither an IP address nor a DNS name")]
    Host(String),
    /// rcgen failed.
    #[error("certificate: {0}")]
    Cert(#[from] rcgen::Error),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RigError + '_ {
    move |source| RigError::Io { path: path.to_owned(), source }
}

/// One machine of the rig, as `rig.toml` lists it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Machine {
    /// Its name in the rig (unique; default `<role>` then `<role>-2`, ...).
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Its certificate's common name: `<role>.<rig>`.
    pub common_name: String,
    /// The host names and addresses in its certificate.
    pub hosts: Vec<String>,
    /// The certificate's serial number (hex).
    pub serial: String,
    /// When it was issued (RFC 3339).
    pub issued: String,
    /// When it expires (RFC 3339).
    pub expires: String,
    /// Revoked: the rig's authority must be rotated for it to take effect (see [`RigDir::revoke`]).
    #[serde(default)]
    pub revoked: bool,
}

/// `rig.toml`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RigFile {
    /// The rig's name.
    pub rig: String,
    /// When the authority was created (RFC 3339).
    pub created: String,
    /// The machines issued, in order.
    #[serde(default, rename = "machine")]
    pub machines: Vec<Machine>,
}

/// A rig's folder: its authority and its machines.
#[derive(Debug)]
pub struct RigDir {
    dir: PathBuf,
    /// What `rig.toml` says.
    pub file: RigFile,
}

/// Checks a rig name: the same rule as the network crate's keys.
pub fn check_rig_name(rig: &str) -> Result<(), RigError> {
    let valid = !rig.is_empty() && rig.chars().all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if valid { Ok(()) } else { Err(RigError::Name(rig.to_owned())) }
}

/// A DNS name: dot-separated labels of letters, digits and inner '-', 1 to 63 characters each, 253 in all.
fn is_dns_name(h: &str) -> bool {
    h.len() <= 253
        && h.split('.').all(|l| {
            !l.is_empty()
                && l.len() <= 63
                && l.chars().all(|c| c.is_ascii_alphanumeric() || c == '-')
                && !l.starts_with('-')
                && !l.ends_with('-')
        })
}

fn rfc3339(t: OffsetDateTime) -> String {
    t.format(&time::format_description::well_known::Rfc3339).unwrap_or_else(|_| t.unix_timestamp().to_string())
}

/// The authority's parameters: rebuilt the same from the rig's name whenever it signs (its name and key usages are
/// what a signature needs; the key identifier comes from the key).
fn ca_params(rig: &str, now: OffsetDateTime) -> Result<CertificateParams, RigError> {
    let mut ca = CertificateParams::new(Vec::<String>::new())?;
    ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
    ca.distinguished_name.push(DnType::CommonName, format!("dexmouse rig {rig} authority"));
    ca.distinguished_name.push(DnType::OrganizationName, "dexmouse");
    ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign, KeyUsagePurpose::DigitalSignature];
    ca.not_before = now - TimeDuration::minutes(5);
    ca.not_after = now + TimeDuration::days(CA_VALIDITY_DAYS);
    Ok(ca)
}

/// Creates `dir` owner-only (0700), or tightens it if it exists.
fn private_dir(dir: &Path) -> Result<(), RigError> {
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(io(dir))
}

/// Writes `path` with `mode`, replacing it: written to a temporary file beside it, then renamed.
fn write_file(path: &Path, contents: &[u8], mode: u32) -> Result<(), RigError> {
    let tmp = path.with_extension("tmp");
    let mut f =
        std::fs::OpenOptions::new().write(true).create(true).truncate(true).mode(mode).open(&tmp).map_err(io(&tmp))?;
    std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(mode)).map_err(io(&tmp))?;
    f.write_all(contents).and_then(|()| f.sync_all()).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn read(path: &Path) -> Result<String, RigError> {
    std::fs::read_to_string(path).map_err(io(path))
}

impl RigDir {
    /// `pair init`: a new rig `rig` in `dir` (created owner-only): a fresh authority (ECDSA P-256), `ca.pem`,
    /// `ca.key` (0600) and an empty `rig.toml`.
    pub fn init(dir: &Path, rig: &str) -> Result<Self, RigError> {
        check_rig_name(rig)?;
        if dir.join("rig.toml").exists() {
            return Err(RigError::Exists(dir.to_owned()));
        }
        private_dir(dir)?;
        let now = OffsetDateTime::now_utc();
        let key = KeyPair::generate()?;
        let ca = ca_params(rig, now)?.self_signed(&key)?;
        write_file(&dir.join("ca.key"), key.serialize_pem().as_bytes(), 0o600)?;
        write_file(&dir.join("ca.pem"), ca.pem().as_bytes(), 0o644)?;
        let file = RigFile { rig: rig.to_owned(), created: rfc3339(now), machines: Vec::new() };
        let rig_dir = Self { dir: dir.to_owned(), file };
        rig_dir.save()?;
        Ok(rig_dir)
    }

    /// Opens the rig in `dir`.
    pub fn open(dir: &Path) -> Result<Self, RigError> {
        let path = dir.join("rig.toml");
        let file: RigFile =
            toml::from_str(&read(&path)?).map_err(|e| RigError::Invalid { path: path.clone(), why: e.to_string() })?;
        check_rig_name(&file.rig)?;
        Ok(Self { dir: dir.to_owned(), file })
    }

    /// The rig's name.
    pub fn rig(&self) -> &str {
        &self.file.rig
    }

    fn save(&self) -> Result<(), RigError> {
        let text = toml::to_string(&self.file).map_err(|e| RigError::Invalid {
            path: self.dir.join("rig.toml"),
            why: format!("cannot be written: {e}"),
        })?;
        let header =
            "# A dexmouse rig: its machines. Written by `dexmouse pair`; ca.key beside it is the rig's secret.\n";
        write_file(&self.dir.join("rig.toml"), format!("{header}{text}").as_bytes(), 0o644)
    }

    /// `pair add`: issues a certificate for a machine of `role` (named `name`, else `<role>` or `<role>-N`), valid
    /// for `hosts` (IP addresses become IP SANs, names DNS SANs), signed by the rig's authority, and writes its
    /// bundle to `out` (created owner-only). Returns the machine as listed.
    pub fn add(&mut self, role: Role, name: Option<&str>, hosts: &[String], out: &Path) -> Result<Machine, RigError> {
        let name = match name {
            Some(n) => n.to_owned(),
            None => (1..)
                .map(|k| if k == 1 { role.name().to_owned() } else { format!("{}-{k}", role.name()) })
                .find(|n| !self.file.machines.iter().any(|m| &m.name == n))
                .unwrap_or_else(|| role.name().to_owned()),
        };
        if self.file.machines.iter().any(|m| m.name == name) {
            return Err(RigError::Duplicate(name));
        }
        let now = OffsetDateTime::now_utc();
        let ca_key_path = self.dir.join("ca.key");
        let ca_key = KeyPair::from_pem(&read(&ca_key_path)?)
            .map_err(|e| RigError::Invalid { path: ca_key_path.clone(), why: e.to_string() })?;
        let issuer = Issuer::new(ca_params(self.rig(), now)?, ca_key);
        let common_name = role.common_name(self.rig());
        let mut leaf = CertificateParams::new(Vec::<String>::new())?;
        for h in hosts {
            leaf.subject_alt_names.push(match h.parse::<std::net::IpAddr>() {
                Ok(ip) => SanType::IpAddress(ip),
                Err(_) if is_dns_name(h) => {
                    SanType::DnsName(h.clone().try_into().map_err(|_| RigError::Host(h.clone()))?)
                }
                Err(_) => return Err(RigError::Host(h.clone())),
            });
        }
        leaf.distinguished_name.push(DnType::CommonName, common_name.clone());
        leaf.distinguished_name.push(DnType::OrganizationName, format!("dexmouse rig {}", self.rig()));
        leaf.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth, ExtendedKeyUsagePurpose::ClientAuth];
        leaf.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        leaf.use_authority_key_identifier_extension = true;
        leaf.not_before = now - TimeDuration::minutes(5);
        leaf.not_after = now + TimeDuration::days(MACHINE_VALIDITY_DAYS);
        let serial: Vec<u8> = {
            // Unique within the rig: the time in ns and the machine's index.
            let mut s = (now.unix_timestamp_nanos() as u128).to_be_bytes()[4..].to_vec();
            s.push(self.file.machines.len() as u8);
            s
        };
        leaf.serial_number = Some(SerialNumber::from_slice(&serial));
        let key = KeyPair::generate()?;
        let cert = leaf.signed_by(&key, &issuer)?;
        let machine = Machine {
            name: name.clone(),
            role,
            common_name,
            hosts: hosts.to_vec(),
            serial: serial.iter().map(|b| format!("{b:02x}")).collect(),
            issued: rfc3339(now),
            expires: rfc3339(leaf.not_after),
            revoked: false,
        };
        let bundle = BundleFile { rig: self.rig().to_owned(), name, role, common_name: machine.common_name.clone() };
        Bundle::write(out, &bundle, &read(&self.dir.join("ca.pem"))?, &cert.pem(), &key.serialize_pem())?;
        self.file.machines.push(machine.clone());
        self.save()?;
        Ok(machine)
    }

    /// `pair revoke`: marks the machine revoked in `rig.toml`. Zenoh's TLS checks no revocation list, and a
    /// machine's common name is its role's, so a revoked certificate keeps working until the rig's authority is
    /// replaced: `pair init` a new rig folder and `pair add` the remaining machines again (the caller says so).
    pub fn revoke(&mut self, name: &str) -> Result<Machine, RigError> {
        let m = self.file.machines.iter_mut().find(|m| m.name == name).ok_or(RigError::NoMachine(name.to_owned()))?;
        m.revoked = true;
        let m = m.clone();
        self.save()?;
        Ok(m)
    }
}

/// `bundle.toml`: which machine a bundle is.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BundleFile {
    /// The rig.
    pub rig: String,
    /// The machine's name in the rig.
    pub name: String,
    /// Its role.
    pub role: Role,
    /// Its certificate's common name.
    pub common_name: String,
}

/// One machine's bundle: what it needs to join its rig.
#[derive(Debug, Clone)]
pub struct Bundle {
    /// The bundle's folder.
    pub dir: PathBuf,
    /// What `bundle.toml` says.
    pub file: BundleFile,
}

impl Bundle {
    fn write(out: &Path, file: &BundleFile, ca_pem: &str, cert_pem: &str, key_pem: &str) -> Result<(), RigError> {
        private_dir(out)?;
        let text = toml::to_string(file)
            .map_err(|e| RigError::Invalid { path: out.join("bundle.toml"), why: e.to_string() })?;
        write_file(&out.join("ca.pem"), ca_pem.as_bytes(), 0o644)?;
        write_file(&out.join("machine.pem"), cert_pem.as_bytes(), 0o644)?;
        write_file(&out.join("machine.key"), key_pem.as_bytes(), 0o600)?;
        let policy = serde_json::to_string_pretty(&roles::access_policy(&file.rig))
            .map_err(|e| RigError::Invalid { path: out.join("policy.json5"), why: e.to_string() })?;
        write_file(&out.join("policy.json5"), policy.as_bytes(), 0o644)?;
        // Last: a bundle without bundle.toml is not one (an interrupted `pair add` leaves nothing that loads).
        write_file(&out.join("bundle.toml"), text.as_bytes(), 0o644)
    }

    /// Opens the bundle in `dir`, checking that every file is there and its key is not readable by others.
    pub fn open(dir: &Path) -> Result<Self, RigError> {
        let path = dir.join("bundle.toml");
        let file: BundleFile = toml::from_str(&read(&path)?)
            .map_err(|e| RigError::Invalid { path: path.clone(), why: format!("not a dexmouse bundle: {e}") })?;
        check_rig_name(&file.rig)?;
        for f in ["ca.pem", "machine.pem", "machine.key", "policy.json5"] {
            let p = dir.join(f);
            if !p.is_file() {
                return Err(RigError::Invalid { path: p, why: "missing from the bundle".into() });
            }
        }
        let key = dir.join("machine.key");
        let mode = std::fs::metadata(&key).map_err(io(&key))?.permissions().mode();
        if mode & 0o077 != 0 {
            return Err(RigError::Invalid {
                path: key,
                why: format!("readable by others (mode {:o}): chmod 600 it", mode & 0o777),
            });
        }
        Ok(Self { dir: dir.to_owned(), file })
    }

    /// The Zenoh settings (configuration path, JSON5 value) that make a session of this machine speak only TLS (over
    /// TCP, or over QUIC for a `quic/HOST:PORT?rel=0` datagram link) with mutual authentication under the rig's
    /// authority, and enforce the bundle's access policy.
    ///
    /// The name in the peer's certificate is not checked against the address dialled (`verify_name_on_connect:
    /// false`): peers learn each other's addresses by gossip (interface addresses, DHCP), which no certificate can
    /// list. What keeps impostors out is the authority (a listener accepts only certificates it signed; a
    /// connector also accepts public authorities, whose certificates cannot name `<role>.<rig>`, a name under no
    /// public domain) and the policy, which lets each role's common name do only what the role does.
    pub fn zenoh_settings(&self) -> Result<Vec<(String, String)>, RigError> {
        let path = |f: &str| -> Result<String, RigError> {
            let p = self.dir.join(f);
            let p = p.canonicalize().map_err(io(&p))?;
            serde_json::to_string(&p.display().to_string())
                .map_err(|e| RigError::Invalid { path: p.clone(), why: e.to_string() })
        };
        let policy_path = self.dir.join("policy.json5");
        let policy = read(&policy_path)?;
        let mut s = vec![
            // TLS over TCP for the stream link; QUIC (TLS 1.3 too, the same certificates and mTLS) for a datagram
            // link (`quic/HOST:PORT?rel=0`): plain tcp/ and udp/ are refused.
            ("transport/link/protocols".to_owned(), r#"["tls", "quic"]"#.to_owned()),
            ("transport/link/tls/root_ca_certificate".to_owned(), path("ca.pem")?),
            ("transport/link/tls/enable_mtls".to_owned(), "true".to_owned()),
            ("transport/link/tls/verify_name_on_connect".to_owned(), "false".to_owned()),
        ];
        for side in ["listen", "connect"] {
            s.push((format!("transport/link/tls/{side}_certificate"), path("machine.pem")?));
            s.push((format!("transport/link/tls/{side}_private_key"), path("machine.key")?));
        }
        s.push(("access_control".to_owned(), policy));
        Ok(s)
    }
}

#[cfg(test)]
mod tests;
