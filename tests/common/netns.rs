//! A network the tests can break: the robot's side in a Linux network namespace of its own, joined to the root
//! namespace through a second namespace that stands for the network between them (the lab's Wi-Fi), whose
//! firewall drops, partitions and rejects.
//!
//! ```text
//!  root namespace                 link namespace ("the network")             robot namespace
//!  glove, edge, recorder,         forwards both ways (proxy ARP);            the robot agent
//!  the test's own session         faults in its FORWARD chain
//!  10.201.N.1/24 [dx…r] ──veth── [dx…l]                   [dx…m] ──veth── [dx…n] 10.201.N.2/24
//! ```
//!
//! The faults are not INPUT/OUTPUT rules in the robot's namespace: a packet that OUTPUT drops fails its sender's
//! `send` with EPERM, and Zenoh deletes a UDP link on its first failed send (its TX task returns the error), which
//! no radio does. Dropped while forwarded, a packet vanishes as on air, in each direction independently. Nothing
//! touches the root namespace's firewall or routes (both ends are on one /24, the link namespace answers ARP for
//! each side); dropping a [`FaultNet`], also while a test panics, deletes the veth pairs and both namespaces.
#![allow(dead_code)]

use std::ffi::OsStr;
use std::net::Ipv4Addr;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Mutex;

/// The iptables chain (in the link namespace) that holds the faults; [`FaultNet::heal`] flushes it.
const FAULTS: &str = "DXFAULTS";

/// Why a [`FaultNet`] cannot be made.
#[derive(Debug)]
pub enum Unavailable {
    /// This machine cannot run the tests at all (not root, no `ip netns`): the test says so and passes.
    Skip(String),
    /// It could, but something is missing or broken (iptables): the test fails with this.
    Broken(String),
}

/// Which way a packet crosses the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the root namespace to the robot's.
    ToRobot,
    /// From the robot's namespace to the root's.
    FromRobot,
}

/// Packets that crossed (or tried to cross) the network, by counting rule: see [`FaultNet::count_port`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counts(pub Vec<(String, u64)>);

impl Counts {
    /// The packets of the rule labelled `label`; 0 without one.
    pub fn get(&self, label: &str) -> u64 {
        self.0.iter().find(|(l, _)| l == label).map_or(0, |&(_, n)| n)
    }

    /// What was counted since `before`.
    pub fn since(&self, before: &Counts) -> Counts {
        Counts(self.0.iter().map(|(l, n)| (l.clone(), n.saturating_sub(before.get(l)))).collect())
    }
}

/// The label of the counting rule for packets of `proto` (`tcp`, `udp`) to or from the root side's `port` named
/// `name` (see [`FaultNet::count_port`]).
pub fn count_label(direction: Direction, proto: &str, name: &str) -> String {
    let way = match direction {
        Direction::ToRobot => "to-robot",
        Direction::FromRobot => "from-robot",
    };
    format!("{way}/{proto}/{name}")
}

/// The two namespaces, the two veth pairs and the link namespace's firewall. See the module's documentation.
pub struct FaultNet {
    /// The robot's namespace (`ip netns exec` it, see [`FaultNet::command`]).
    pub robot_ns: String,
    link_ns: String,
    root_if: String,
    /// The link namespace's end facing the root namespace (packets to the robot come in here).
    from_root_if: String,
    /// The link namespace's end facing the robot (packets from the robot come in here).
    from_robot_if: String,
    /// The root side's address (listeners the robot dials bind it).
    pub root_ip: Ipv4Addr,
    /// The robot side's address.
    pub robot_ip: Ipv4Addr,
    ip: PathBuf,
    iptables: PathBuf,
}

/// The first of `names` found on the PATH or in the system's sbin folders.
fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let dirs = std::env::split_paths(&path).chain(["/usr/sbin", "/sbin", "/usr/bin", "/bin"].map(PathBuf::from));
    dirs.map(|d| d.join(name)).find(|p| p.is_file())
}

/// Whether this process runs as root (effective uid 0), from /proc.
fn is_root() -> bool {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let uid = status.lines().find_map(|l| l.strip_prefix("Uid:")).and_then(|l| l.split_whitespace().nth(1));
    uid == Some("0")
}

/// Runs `cmd`; its stdout, or what it said on failure.
fn run(cmd: &mut Command) -> Result<String, String> {
    let out = cmd.stdin(Stdio::null()).output().map_err(|e| format!("{cmd:?}: {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!("{cmd:?} failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim()))
    }
}

/// The prefix of every namespace these tests make, followed by the test process's pid.
const NS_PREFIX: &str = "dxfault-";

/// Deletes the namespaces a test process that no longer runs left behind (one killed before its drops ran).
fn remove_leftovers(ip: &Path) {
    let Ok(list) = run(Command::new(ip).args(["netns", "list"])) else { return };
    for name in list.lines().filter_map(|l| l.split_whitespace().next()) {
        let Some(pid) = name.strip_prefix(NS_PREFIX).and_then(|r| r.split('-').next()) else { continue };
        if !Path::new("/proc").join(pid).exists() {
            let _ = run(Command::new(ip).args(["netns", "del", name]));
        }
    }
}

impl FaultNet {
    /// Makes the network for the test `tag`, with a /24 of its own (10.201.N.0/24, N unused on this machine).
    pub fn create(tag: &str) -> Result<Self, Unavailable> {
        if !is_root() {
            return Err(Unavailable::Skip("not root: network namespaces need CAP_NET_ADMIN".into()));
        }
        let Some(ip) = find_program("ip") else {
            return Err(Unavailable::Skip("no `ip` program (iproute2) to make network namespaces".into()));
        };
        static NEXT: Mutex<u32> = Mutex::new(0);
        let mut next = NEXT.lock().unwrap_or_else(|p| p.into_inner());
        if *next == 0 {
            remove_leftovers(&ip);
        }
        *next += 1;
        let k = *next;
        let pid = std::process::id();
        let robot_ns = format!("{NS_PREFIX}{pid}-{k}-robot");
        let link_ns = format!("{NS_PREFIX}{pid}-{k}-link");
        if let Err(e) = run(Command::new(&ip).args(["netns", "add", robot_ns.as_str()])) {
            return Err(Unavailable::Skip(format!("`ip netns add` does not work here: {e}")));
        }
        // Interface names have at most 15 characters: "dx", the pid in hex (at most 6), the test's number, a role.
        let base = format!("dx{pid:x}-{k}");
        let mut net = Self {
            robot_ns,
            link_ns,
            root_if: format!("{base}r"),
            from_root_if: format!("{base}l"),
            from_robot_if: format!("{base}m"),
            root_ip: Ipv4Addr::UNSPECIFIED,
            robot_ip: Ipv4Addr::UNSPECIFIED,
            ip,
            iptables: PathBuf::new(),
        };
        // From here on, dropping `net` cleans up whatever was made.
        let Some(iptables) = find_program("iptables") else {
            return Err(Unavailable::Broken(format!(
                "{tag}: running as root with network namespaces, but `iptables` is missing: scripts/test.sh installs \
                 it (apt-get install iptables); the fault tests need it"
            )));
        };
        net.iptables = iptables;
        let subnet = net.free_subnet(pid, k).map_err(Unavailable::Broken)?;
        net.root_ip = Ipv4Addr::new(10, 201, subnet, 1);
        net.robot_ip = Ipv4Addr::new(10, 201, subnet, 2);
        net.build().map_err(|e| Unavailable::Broken(format!("{tag}: making the test network: {e}")))?;
        Ok(net)
    }

    /// A third octet N whose 10.201.N.0/24 no interface of the root namespace uses.
    fn free_subnet(&self, pid: u32, k: u32) -> Result<u8, String> {
        let used = run(Command::new(&self.ip).args(["-o", "-4", "addr", "show"]))?;
        let start = (pid.wrapping_mul(7) + k) % 250;
        (0..250)
            .map(|i| ((start + i) % 250 + 1) as u8)
            .find(|n| !used.contains(&format!(" 10.201.{n}.")))
            .ok_or_else(|| "every 10.201.N.0/24 is in use".to_owned())
    }

    fn build(&self) -> Result<(), String> {
        let robot_if = format!("{}n", &self.root_if[..self.root_if.len() - 1]);
        let ip = |args: &[&str]| run(Command::new(&self.ip).args(args));
        let in_link =
            |args: &[&str]| run(Command::new(&self.ip).args(["netns", "exec", self.link_ns.as_str()]).args(args));
        let (root_cidr, robot_cidr) = (format!("{}/24", self.root_ip), format!("{}/24", self.robot_ip));
        let (root_host, robot_host) = (format!("{}/32", self.root_ip), format!("{}/32", self.robot_ip));
        ip(&["netns", "add", &self.link_ns])?;
        ip(&["link", "add", &self.root_if, "type", "veth", "peer", "name", &self.from_root_if])?;
        ip(&["link", "set", &self.from_root_if, "netns", &self.link_ns])?;
        ip(&["-n", &self.link_ns, "link", "add", &self.from_robot_if, "type", "veth", "peer", "name", &robot_if])?;
        ip(&["-n", &self.link_ns, "link", "set", &robot_if, "netns", &self.robot_ns])?;
        ip(&["addr", "add", &root_cidr, "dev", &self.root_if])?;
        ip(&["link", "set", &self.root_if, "up"])?;
        for dev in ["lo", self.from_root_if.as_str(), self.from_robot_if.as_str()] {
            ip(&["-n", &self.link_ns, "link", "set", dev, "up"])?;
        }
        in_link(&[
            "sysctl",
            "-qw",
            "net.ipv4.ip_forward=1",
            &format!("net.ipv4.conf.{}.proxy_arp=1", self.from_root_if),
            &format!("net.ipv4.conf.{}.proxy_arp=1", self.from_robot_if),
        ])?;
        ip(&["-n", &self.link_ns, "route", "add", &root_host, "dev", &self.from_root_if])?;
        ip(&["-n", &self.link_ns, "route", "add", &robot_host, "dev", &self.from_robot_if])?;
        ip(&["-n", &self.robot_ns, "addr", "add", &robot_cidr, "dev", &robot_if])?;
        for dev in ["lo", robot_if.as_str()] {
            ip(&["-n", &self.robot_ns, "link", "set", dev, "up"])?;
        }
        self.iptables(&["-N", FAULTS])?;
        self.iptables(&["-A", "FORWARD", "-j", FAULTS])?;
        Ok(())
    }

    fn iptables(&self, args: &[&str]) -> Result<String, String> {
        run(Command::new(&self.ip)
            .args(["netns", "exec", self.link_ns.as_str()])
            .arg(&self.iptables)
            .arg("-w")
            .args(args))
    }

    fn must(&self, what: &str, args: &[&str]) {
        if let Err(e) = self.iptables(args) {
            panic!("{what}: {e}");
        }
    }

    /// `program` run inside the robot's namespace (`ip netns exec`, which executes it in its own place: the child's
    /// pid is the program's, so signals reach it).
    pub fn command(&self, program: &OsStr) -> Command {
        let mut c = Command::new(&self.ip);
        c.args(["netns", "exec", self.robot_ns.as_str()]).arg(program);
        c
    }

    /// Drops each packet in either direction with probability `p`, independently (iptables `statistic`).
    pub fn drop_randomly(&self, p: f64) {
        let p = format!("{p}");
        self.must(
            "adding the random drop",
            &["-A", FAULTS, "-m", "statistic", "--mode", "random", "--probability", &p, "-j", "DROP"],
        );
    }

    /// Drops every packet in both directions until [`FaultNet::heal`].
    pub fn partition(&self) {
        self.must("partitioning the network", &["-A", FAULTS, "-j", "DROP"]);
    }

    /// Drops every packet to and from the root side's `port` (both protocols, both ways) until [`FaultNet::heal`]:
    /// one listener's links cut, the rest of the network untouched.
    pub fn partition_port(&self, port: u16) {
        let port = port.to_string();
        for proto in ["tcp", "udp"] {
            for which in ["--dport", "--sport"] {
                self.must("cutting a port", &["-A", FAULTS, "-p", proto, which, port.as_str(), "-j", "DROP"]);
            }
        }
    }

    /// Removes the faults; returns the packets they dropped.
    pub fn heal(&self) -> u64 {
        let dropped = self.dropped();
        self.must("healing the network", &["-F", FAULTS]);
        dropped
    }

    /// Packets the current faults dropped so far.
    pub fn dropped(&self) -> u64 {
        let rules = self.iptables(&["-v", "-S", FAULTS]).unwrap_or_default();
        rules.lines().filter(|l| l.starts_with("-A")).filter_map(rule_packets).sum()
    }

    /// Refuses, for good, the robot's packets to the root side's `port` (TCP with a reset, UDP with ICMP port
    /// unreachable): e.g. to keep the robot from bypassing a relay for an address gossip told it.
    pub fn reject_from_robot(&self, port: u16) {
        let (dst, port) = (self.root_ip.to_string(), port.to_string());
        for (proto, with) in [("tcp", "tcp-reset"), ("udp", "icmp-port-unreachable")] {
            let rule = [
                "-I",
                "FORWARD",
                "1",
                "-i",
                self.from_robot_if.as_str(),
                "-d",
                dst.as_str(),
                "-p",
                proto,
                "--dport",
                port.as_str(),
            ];
            let mut args = rule.to_vec();
            args.extend(["-j", "REJECT", "--reject-with", with]);
            self.must("adding a reject", &args);
        }
    }

    /// Counts, from now on, the packets of each protocol to and from the root side's `port` (a listener the robot
    /// dials), labelled by [`count_label`] with `name`. Counting rules come before the faults: they count what was
    /// offered to the network, dropped or not.
    pub fn count_port(&self, name: &str, port: u16) {
        let port = port.to_string();
        for proto in ["tcp", "udp"] {
            for (direction, dev, which) in [
                (Direction::ToRobot, &self.from_root_if, "--sport"),
                (Direction::FromRobot, &self.from_robot_if, "--dport"),
            ] {
                let label = count_label(direction, proto, name);
                let rule = [
                    "-I",
                    "FORWARD",
                    "1",
                    "-i",
                    dev.as_str(),
                    "-p",
                    proto,
                    which,
                    port.as_str(),
                    "-m",
                    "comment",
                    "--comment",
                    label.as_str(),
                ];
                self.must("adding a counting rule", &rule);
            }
        }
    }

    /// The packets every counting rule counted so far.
    pub fn counts(&self) -> Counts {
        let rules = self.iptables(&["-v", "-S", "FORWARD"]).unwrap_or_default();
        Counts(
            rules
                .lines()
                .filter_map(|l| {
                    let mut words = l.split_whitespace();
                    words.find(|w| *w == "--comment")?;
                    let label = words.next()?.trim_matches('"').to_owned();
                    Some((label, rule_packets(l)?))
                })
                .collect(),
        )
    }
}

/// The packet count of one rule as `iptables -v -S` prints it (`... -c PACKETS BYTES ...`).
fn rule_packets(line: &str) -> Option<u64> {
    let mut words = line.split_whitespace();
    words.find(|w| *w == "-c")?;
    words.next()?.parse().ok()
}

impl Drop for FaultNet {
    fn drop(&mut self) {
        // Deleting one end of a veth pair deletes both; deleting a namespace's name is enough once no process
        // runs in it (the tests' processes are killed before this), but its devices would go asynchronously.
        let _ = run(Command::new(&self.ip).args(["link", "del", self.root_if.as_str()]));
        let _ =
            run(Command::new(&self.ip).args(["-n", self.link_ns.as_str(), "link", "del", self.from_robot_if.as_str()]));
        let _ = run(Command::new(&self.ip).args(["netns", "del", self.link_ns.as_str()]));
        let _ = run(Command::new(&self.ip).args(["netns", "del", self.robot_ns.as_str()]));
    }
}
