//! `dexmouse pair`: a rig of our own: its authority, one certificate per machine, the bundles to copy.

use std::path::PathBuf;

use anyhow::Context;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{Args, Subcommand};
use dexmouse_rig::{RigDir, Role};

/// Flags of `pair`.
#[derive(Args)]
pub struct PairArgs {
    #[command(subcommand)]
    command: PairCommand,
}

#[derive(Subcommand)]
enum PairCommand {
    /// Create a rig: its own certificate authority and its rig file, in a new folder (the rig's secret).
    Init {
        /// The rig's name (letters, digits, '-', '_').
        #[arg(long)]
        rig: String,
        /// The rig's folder (created owner-only; keep it off the machines, see the README).
        #[arg(long, value_name = "RIG_DIR")]
        dir: PathBuf,
    },
    /// Issue a machine's certificate and write its bundle (to copy to that machine; use it with --rig-dir).
    Add {
        /// The rig's folder.
        #[arg(long, value_name = "RIG_DIR")]
        dir: PathBuf,
        /// What the machine does: edge, robot, tracker, recorder, camera, console or router.
        #[arg(long, value_parser = role_parser())]
        role: Role,
        /// Its name in the rig (default: the role, then role-2, ...).
        #[arg(long)]
        name: Option<String>,
        /// A host name or IP address of the machine, put in its certificate (repeatable).
        #[arg(long = "host", value_name = "NAME|IP")]
        hosts: Vec<String>,
        /// Where to write the bundle (created owner-only).
        #[arg(short = 'o', long = "out", value_name = "BUNDLE_DIR")]
        out: PathBuf,
    },
    /// List the rig's machines.
    List {
        /// The rig's folder.
        #[arg(long, value_name = "RIG_DIR")]
        dir: PathBuf,
    },
    /// Mark a machine revoked (then replace the rig's authority: see the output).
    Revoke {
        /// The rig's folder.
        #[arg(long, value_name = "RIG_DIR")]
        dir: PathBuf,
        /// The machine's name.
        #[arg(long)]
        name: String,
    },
}

/// The `--role` parser: the role names of `dexmouse_rig::Role`, listed in `--help` and in the error for another.
fn role_parser() -> impl TypedValueParser<Value = Role> {
    PossibleValuesParser::new(Role::ALL.map(Role::name))
        .try_map(|name: String| Role::from_name(&name).ok_or(format!("no role {name:?}")))
}

/// `dexmouse pair`.
pub fn pair(args: PairArgs) -> anyhow::Result<()> {
    match args.command {
        PairCommand::Init { rig, dir } => {
            let r = RigDir::init(&dir, &rig)?;
            println!("rig {:?} created in {}", r.rig(), dir.display());
            println!(
                "{}/ca.key is the rig's secret: whoever has it can add machines. Keep the folder off the",
                dir.display()
            );
            println!("rig's machines (an admin's laptop, a password manager, an encrypted drive).");
        }
        PairCommand::Add { dir, role, name, hosts, out } => {
            let mut r = RigDir::open(&dir).with_context(|| format!("opening the rig in {}", dir.display()))?;
            let m = r.add(role, name.as_deref(), &hosts, &out)?;
            println!(
                "{} ({}, certificate {}) until {}: bundle in {}",
                m.name,
                m.role.name(),
                m.common_name,
                m.expires,
                out.display()
            );
            println!(
                "copy it to the machine (e.g. scp -r {} HOST:/etc/dexmouse/rig) and start its agent with",
                out.display()
            );
            println!("--rig-dir /etc/dexmouse/rig; machine.key stays owner-only.");
        }
        PairCommand::List { dir } => {
            let r = RigDir::open(&dir).with_context(|| format!("opening the rig in {}", dir.display()))?;
            println!("rig {:?} (created {}): {} machines", r.rig(), r.file.created, r.file.machines.len());
            for m in &r.file.machines {
                let hosts = if m.hosts.is_empty() { "-".to_owned() } else { m.hosts.join(",") };
                let revoked = if m.revoked { "  REVOKED" } else { "" };
                println!(
                    "  {:<12} {:<9} {:<20} hosts {:<24} until {}{revoked}",
                    m.name,
                    m.role.name(),
                    m.common_name,
                    hosts,
                    m.expires
                );
            }
        }
        PairCommand::Revoke { dir, name } => {
            let mut r = RigDir::open(&dir).with_context(|| format!("opening the rig in {}", dir.display()))?;
            let m = r.revoke(&name)?;
            println!("{} ({}) is marked revoked in {}/rig.toml.", m.name, m.common_name, dir.display());
            println!(
                "Zenoh checks no revocation list and {} is its role's name, so its certificate keeps working",
                m.common_name
            );
            println!("until the rig's authority is replaced: `dexmouse pair init` a new rig folder, `pair add` every");
            println!("machine that stays, copy the new bundles, and retire this folder.");
        }
    }
    Ok(())
}
