#!/usr/bin/env python3
"""DEX-Mouse VIVE bridge: the rig's `tracker` agent, on the Windows machine that runs SteamVR.

Reads a VIVE (Ultimate) Tracker through OpenVR and speaks the stack's wire format (postcard, protocol/src/net.rs):
publishes `dexmouse/<rig>/wrist/pose` (WristPose) and `dexmouse/<rig>/health/tracker` (Health, once a second), and
answers `dexmouse/<rig>/clock/tracker` (clock probes) and `dexmouse/<rig>/config/tracker` (configuration, JSON).
Standard library + eclipse-zenoh (+ openvr unless --simulate), both imported only when needed. See README.md.
"""

import argparse
import json
import math
import os
import platform
import re
import signal
import struct
import sys
import time

AGENT = "tracker"
ENCODING_PREFIX = "application/postcard"
LINK_UP, LINK_DOWN, LINK_STALE = 0, 1, 2  # LinkState's variant indices: Up, Down, Stale
LINK_NAMES = ("Up", "Down", "Stale")
SIM_SOURCE = "sim:vive-bridge"
CLOCK_OFFSET_ENV = "DEXMOUSE_CLOCK_OFFSET_NS"  # shifts this process's clock, as for the Rust agents (tests)
# Without --zenoh-config: the settings of the Rust agents' deploy configs (deploy/zenoh/*.json5, session::TUNING).
ZENOH_DEFAULTS = [
    ("transport/link/tx/queue/size/real_time", "8"),
    ("transport/link/tx/queue/size/interactive_high", "8"),
    ("transport/link/tx/queue/congestion_control/drop/wait_before_drop", "20000"),
    ("transport/link/tx/lease", "3000"),
    ("transport/link/tx/keep_alive", "4"),
    ("transport/unicast/open_timeout", "3000"),
    ("connect/retry", "{period_init_ms: 500, period_max_ms: 2000, period_increase_factor: 2}"),
]


def log(msg):
    print(time.strftime("%H:%M:%S") + " vive-bridge: " + msg, file=sys.stderr, flush=True)


TARGET_NICE = -10


def raise_priority():
    """--realtime: the lowest nice value from TARGET_NICE up that the system accepts, as the recorder's --realtime
    (the edge's and the robot's is SCHED_FIFO where allowed).

    Called before the Zenoh session starts its threads, which inherit it (on Linux a nice value is per thread).
    Never lowers the priority; where there are no nice values (Windows) or none is allowed, says so and goes on."""
    if not hasattr(os, "setpriority"):
        log("--realtime: this system has no nice values; the priority is left as it is")
        return
    current = os.getpriority(os.PRIO_PROCESS, 0)
    for nice in range(TARGET_NICE, current):
        try:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
        except OSError:
            continue
        log("raised from nice %d to nice %d" % (current, nice))
        return
    if current > TARGET_NICE:
        log("--realtime: may not raise the priority (nice %d; needs CAP_SYS_NICE or RLIMIT_NICE)" % current)


# ---- postcard (pure) -------------------------------------------------------------------------------------------

def varint(n):
    """An unsigned integer as postcard writes it: LEB128, 7 bits a byte, least significant first."""
    if not 0 <= n < 1 << 64:
        raise ValueError("varint out of range: %r" % n)
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def read_varint(buf, pos=0):
    """The varint at `pos` -> (value, next position)."""
    value = shift = 0
    while pos < len(buf) and shift < 70:
        byte, pos = buf[pos], pos + 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            if value >= 1 << 64:
                raise ValueError("varint overflows u64")
            return value, pos
    raise ValueError("truncated varint")


def pc_str(s):
    b = s.encode("utf-8")
    return varint(len(b)) + b


def pc_f64s(values):
    return b"".join(struct.pack("<d", float(v)) for v in values)


def encode_wrist_pose(seq, stamp_ns, frame_id, source_id, position_m, orientation_xyzw, tracked):
    """WristPose { header: Header { seq, stamp_ns }, frame_id, source_id, position_m: [f64; 3],
    orientation_xyzw: [f64; 4], tracked: bool }; fixed-size arrays carry no length."""
    return (varint(seq) + varint(stamp_ns) + pc_str(frame_id) + pc_str(source_id) + pc_f64s(position_m)
            + pc_f64s(orientation_xyzw) + (b"\x01" if tracked else b"\x00"))


def encode_health(seq, stamp_ns, agent, link, uptime_s, counters):
    """Health { header, agent, link: LinkState (variant index), uptime_s: f64, counters: Vec<(String, u64)> }."""
    out = varint(seq) + varint(stamp_ns) + pc_str(agent) + varint(link) + pc_f64s([uptime_s]) + varint(len(counters))
    return out + b"".join(pc_str(name) + varint(value) for name, value in counters)


def encode_clock_reply(t1_ns, t2_ns, t3_ns):
    return varint(t1_ns) + varint(t2_ns) + varint(t3_ns)


def decode_clock_request(buf):
    """ClockRequest { t1_ns: u64 } -> t1_ns: exactly one message, as the Rust side decodes."""
    t1, pos = read_varint(buf)
    if pos != len(buf):
        raise ValueError("trailing bytes after a ClockRequest")
    return t1


# ---- rotations and the simulated motion (pure) -----------------------------------------------------------------

def normalize_quaternion(q):
    """Unit (x, y, z, w) with w >= 0 (w == 0: the largest component positive); None if degenerate."""
    n = math.sqrt(sum(c * c for c in q))
    if not math.isfinite(n) or n < 1e-9:
        return None
    q = [c / n for c in q]
    if q[3] < 0 or (q[3] == 0 and max(q, key=abs) < 0):
        q = [-c for c in q]
    return tuple(q)


def matrix_to_quaternion(r):
    """A rotation matrix (rows; only the 3x3 part is read) to a unit quaternion (x, y, z, w). Divides by the largest
    of the four diagonal combinations (Shepperd's method), so every rotation, 180 degrees too, is well conditioned."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = [row[:3] for row in r[:3]]
    trace = m00 + m11 + m22
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 1e-300))
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 1e-300))
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 1e-300))
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    return normalize_quaternion(q)


def quaternion_to_matrix(q):
    x, y, z, w = q
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
            (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
            (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)))


def is_rotation(r, tol=1e-2):
    """True if the 3x3 part of `r` is orthonormal with determinant +1, within `tol` (OpenVR's are float32)."""
    m = [[float(v) for v in row[:3]] for row in r[:3]]
    if not all(math.isfinite(v) for row in m for v in row):
        return False
    if any(abs(sum(m[i][k] * m[j][k] for k in range(3)) - (i == j)) > tol for i in range(3) for j in range(3)):
        return False
    det = (m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
           + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]))
    return abs(det - 1.0) < tol


def pose_from_matrix34(m):
    """OpenVR's 3x4 device-to-absolute matrix (rows; the last column is the position, m) -> (position, quaternion)."""
    return (float(m[0][3]), float(m[1][3]), float(m[2][3])), matrix_to_quaternion(m)


SIM_CENTER_M, SIM_RADIUS_M, SIM_PERIOD_S = (0.0, 1.0, -0.3), 0.05, 4.0
SIM_AXIS = normalize_quaternion((0.2, 1.0, 0.3, 0.0))[:3]  # the wrist turns about a tilted, nearly vertical axis


def sim_pose(t):
    """The simulated wrist `t` s into the run: a 5 cm circle in the horizontal plane (y is up, as in OpenVR's
    standing universe) every 4 s, bobbing 1 cm, while the wrist turns +-20 degrees back and forth."""
    a = 2 * math.pi * t / SIM_PERIOD_S
    cx, cy, cz = SIM_CENTER_M
    pos = (cx + SIM_RADIUS_M * math.cos(a), cy + 0.01 * math.sin(2 * a), cz + SIM_RADIUS_M * math.sin(a))
    half = 0.175 * math.sin(a)
    return pos, normalize_quaternion(tuple(c * math.sin(half) for c in SIM_AXIS) + (math.cos(half),))


# ---- the clock and the pose sources ----------------------------------------------------------------------------

class Clock:
    """Unix-epoch ns, for stamps and clock replies alike. Where time.time_ns() is coarse (Windows before Python 3.13:
    ~16 ms) it is time.time_ns() at start plus the perf counter since, re-anchored when the two drift 50 ms apart
    (a clock step). The recorder measures whichever it is through clock/tracker."""

    def __init__(self):
        self.offset = int(os.environ.get(CLOCK_OFFSET_ENV, "0").strip() or 0)
        self.fine = time.get_clock_info("time").resolution <= 1e-6
        self.anchor = (time.time_ns(), time.perf_counter_ns())

    def now_ns(self):
        if self.fine:
            return time.time_ns() + self.offset
        now = self.anchor[0] + time.perf_counter_ns() - self.anchor[1]
        if abs(now - time.time_ns()) > 50_000_000:
            self.anchor = (time.time_ns(), time.perf_counter_ns())
            now = self.anchor[0]
        return now + self.offset


class SimSource:
    name = "sim"

    def __init__(self, clock):
        self.clock, self.t0 = clock, None

    def read(self):
        """-> (link, stamp_ns, position, quaternion, source_id)."""
        stamp = self.clock.now_ns()
        self.t0 = stamp if self.t0 is None else self.t0
        return (LINK_UP, stamp) + sim_pose((stamp - self.t0) / 1e9) + (SIM_SOURCE,)

    def close(self):
        pass


def _int(v):
    return int(getattr(v, "value", v))


def _text(v):
    return v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)


class OpenVRSource:
    """The tracker through OpenVR. read() never raises: no SteamVR or no tracker reads as Down (logged once, retried
    every second); a tracker that SteamVR reports as not tracked reads as Stale and holds its last good pose."""
    name = "openvr"

    def __init__(self, clock, serial):
        self.clock, self.wanted, self.vr, self.system = clock, serial, None, None
        self.index = self.serial = self.last = self.problem = self.logged = None
        self.next_try = 0.0

    def _down(self, problem):
        if problem != self.problem:
            log(problem + "; retrying every second")
            self.problem = problem
        self.index = None
        return LINK_DOWN, self.clock.now_ns(), None, None, None

    def close(self):
        if self.system is not None:
            try:
                self.vr.shutdown()
            except Exception:
                pass
        self.system = self.index = self.logged = None

    def _connect(self):
        if self.vr is None:
            import openvr
            self.vr = openvr
        if self.system is None:
            self.system = self.vr.init(self.vr.VRApplication_Other)
            log("connected to SteamVR")
        trackers = [(i, _text(self.system.getStringTrackedDeviceProperty(i, self.vr.Prop_SerialNumber_String)))
                    for i in range(self.vr.k_unMaxTrackedDeviceCount)
                    if _int(self.system.getTrackedDeviceClass(i)) == _int(self.vr.TrackedDeviceClass_GenericTracker)]
        for i, serial in trackers:
            if self.wanted in (None, serial):
                self.index, self.serial = i, serial
                if self.logged != (i, serial):
                    log("reading tracker %s (device %d; %d trackers in SteamVR)" % (serial, i, len(trackers)))
                    self.logged = (i, serial)
                return None
        return "no tracker %sin SteamVR (%d others)" % (self.wanted + " " if self.wanted else "", len(trackers))

    def read(self):
        if self.index is None:
            if time.monotonic() < self.next_try:
                return LINK_DOWN, self.clock.now_ns(), None, None, None
            self.next_try = time.monotonic() + 1.0
            try:
                problem = self._connect()
            except ImportError:
                problem = "the openvr package is missing (pip install openvr)"
            except Exception as e:  # openvr raises its own error types, e.g. when SteamVR is not running
                self.close()
                problem = "SteamVR is not available (%s: %s)" % (type(e).__name__, e)
            if problem:
                return self._down(problem)
        vr = self.vr
        try:
            event = vr.VREvent_t()
            while self.system.pollNextEvent(event):
                if _int(event.eventType) == _int(vr.VREvent_Quit):
                    self.system.acknowledgeQuit_Exiting()
                    self.close()
                    return self._down("SteamVR is quitting")
            stamp = self.clock.now_ns()  # prediction 0: the pose at the instant of the call
            poses = self.system.getDeviceToAbsoluteTrackingPose(vr.TrackingUniverseStanding, 0,
                                                                 vr.k_unMaxTrackedDeviceCount)
            p = poses[self.index]
            if not p.bDeviceIsConnected:
                return self._down("tracker %s is off or disconnected" % self.serial)
            rows = [[float(p.mDeviceToAbsoluteTracking[r][c]) for c in range(4)] for r in range(3)]
            ok = bool(p.bPoseIsValid) and _int(p.eTrackingResult) == _int(vr.TrackingResult_Running_OK)
        except Exception as e:
            self.close()
            return self._down("lost SteamVR (%s: %s)" % (type(e).__name__, e))
        ok, self.problem = ok and is_rotation(rows), None  # a reading: the next problem is news again
        if ok:
            self.last = pose_from_matrix34(rows)
        pos, q = self.last or ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))  # not tracked: the last good pose, flagged
        return (LINK_UP if ok else LINK_STALE), stamp, pos, q, "vive:" + self.serial


def list_devices():
    try:
        import openvr
        system = openvr.init(openvr.VRApplication_Other)
    except Exception as e:
        print("cannot reach SteamVR through OpenVR: %s: %s" % (type(e).__name__, e), file=sys.stderr)
        return 2
    names = {_int(getattr(openvr, n)): n[19:] for n in dir(openvr) if n.startswith("TrackedDeviceClass_")}
    poses = system.getDeviceToAbsoluteTrackingPose(openvr.TrackingUniverseStanding, 0, openvr.k_unMaxTrackedDeviceCount)
    print("%-5s %-16s %-24s %-28s %s" % ("index", "class", "serial", "model", "state"))
    for i in range(openvr.k_unMaxTrackedDeviceCount):
        cls = _int(system.getTrackedDeviceClass(i))
        if cls != _int(openvr.TrackedDeviceClass_Invalid):
            serial, model = (_text(system.getStringTrackedDeviceProperty(i, p))
                             for p in (openvr.Prop_SerialNumber_String, openvr.Prop_ModelNumber_String))
            state = ("tracked" if poses[i].bPoseIsValid else "not tracked") if poses[i].bDeviceIsConnected else "off"
            state += " (tracking result %d)" % _int(poses[i].eTrackingResult)  # 200: running OK
            print("%-5d %-16s %-24s %-28s %s" % (i, names.get(cls, cls), serial, model, state))
    openvr.shutdown()
    return 0


# ---- Zenoh -----------------------------------------------------------------------------------------------------

def read_bundle(bundle_dir):
    """A machine's bundle from `dexmouse pair add` (bundle.toml, ca.pem, machine.pem, machine.key, policy.json5):
    its rig and role, and the Zenoh settings it implies, as `dexmouse_rig::Bundle::zenoh_settings` makes them (TLS
    or QUIC only, mutual authentication under the rig's authority, the rig's access policy). Raises ValueError."""
    path = os.path.join(bundle_dir, "bundle.toml")
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except OSError as e:
        raise ValueError("%s: %s (a bundle from `dexmouse pair add --role tracker`)" % (path, e.strerror))
    fields = dict(re.findall(r'^\s*(\w+)\s*=\s*"([^"]*)"\s*$', text, re.M))
    if "rig" not in fields or "role" not in fields:
        raise ValueError("%s: not a dexmouse bundle (no rig and role)" % path)
    files = {}
    for name in ("ca.pem", "machine.pem", "machine.key", "policy.json5"):
        p = os.path.realpath(os.path.join(bundle_dir, name))
        if not os.path.isfile(p):
            raise ValueError("%s: missing from the bundle" % p)
        files[name] = p
    if os.stat(files["machine.key"]).st_mode & 0o077 and os.name == "posix":
        raise ValueError("%s: readable by others: chmod 600 it" % files["machine.key"])
    with open(files["policy.json5"], encoding="utf-8") as f:
        policy = f.read()
    settings = [
        ("transport/link/protocols", '["tls", "quic"]'),
        ("transport/link/tls/root_ca_certificate", json.dumps(files["ca.pem"])),
        ("transport/link/tls/enable_mtls", "true"),
        ("transport/link/tls/verify_name_on_connect", "false"),
    ]
    for side in ("listen", "connect"):
        settings.append(("transport/link/tls/%s_certificate" % side, json.dumps(files["machine.pem"])))
        settings.append(("transport/link/tls/%s_private_key" % side, json.dumps(files["machine.key"])))
    settings.append(("access_control", policy))
    return fields["rig"], fields["role"], settings


def zenoh_config(zenoh, args):
    config = zenoh.Config.from_file(args.zenoh_config) if args.zenoh_config else zenoh.Config()
    if not args.zenoh_config:
        for key, value in ZENOH_DEFAULTS:
            config.insert_json5(key, value)
    for key, value in args.bundle_settings:
        config.insert_json5(key, value)
    if args.multicast_scouting or not args.zenoh_config:
        config.insert_json5("scouting/multicast/enabled", json.dumps(bool(args.multicast_scouting)))
    if args.mode or not args.zenoh_config:
        config.insert_json5("mode", json.dumps(args.mode or "client"))
    for key, endpoints in (("connect/endpoints", args.connect), ("listen/endpoints", args.listen)):
        if endpoints:
            config.insert_json5(key, json.dumps(endpoints))
    return config


def open_session(zenoh, config, stopped):
    """zenoh.open, retried every second: a client cannot open its session while its router or peer is down."""
    problem = None
    while not stopped():
        try:
            return zenoh.open(config)
        except zenoh.ZError as e:
            if str(e) != problem:
                log("cannot open the Zenoh session (%s); retrying every second" % e)
                problem = str(e)
            for _ in range(10):
                time.sleep(0 if stopped() else 0.1)
    return None


def run(args, stopped):
    import zenoh
    zenoh.init_log_from_env_or("error")
    clock = Clock()
    session = open_session(zenoh, zenoh_config(zenoh, args), stopped)
    if session is None:
        return 0
    try:  # always close it: with Python callbacks declared, an unclosed session hangs the interpreter's exit
        return serve(zenoh, session, clock, args, stopped)
    finally:
        session.close()


def serve(zenoh, session, clock, args, stopped):
    base, mode = "dexmouse/%s/" % args.rig, args.mode or "client"
    source = SimSource(clock) if args.simulate else OpenVRSource(clock, args.serial)
    described = json.dumps({"agent": AGENT, "rig": args.rig, "program": "deploy/vive-bridge/vive_bridge.py",
                            "source": source.name, "serial": args.serial, "frame_id": args.frame_id,
                            "rate_hz": args.rate_hz, "mode": mode, "connect": args.connect,
                            "python": platform.python_version(), "platform": platform.platform()}).encode()

    def on_clock(query):
        t2 = clock.now_ns()
        try:
            t1 = decode_clock_request(query.payload.to_bytes())
        except Exception:
            return  # no ClockRequest: ignored, as the Rust agents do
        # The reply goes on our own key, not the query's (which may be a wildcard): the key names the agent.
        query.reply(base + "clock/" + AGENT, encode_clock_reply(t1, t2, clock.now_ns()))

    # Kept referenced while serving; closing the session undeclares them.
    queryables = [session.declare_queryable(base + "clock/" + AGENT, on_clock),
                  session.declare_queryable(base + "config/" + AGENT, lambda q: q.reply(base + "config/" + AGENT,
                                                                                         described))]
    # The Rust agents' QoS: wrist pose as Qos::State, health as Qos::Telemetry (net/src/typed.rs).
    pose_pub = session.declare_publisher(base + "wrist/pose", encoding=ENCODING_PREFIX + ";dexmouse.WristPose",
                                         congestion_control=zenoh.CongestionControl.DROP,
                                         priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
    health_pub = session.declare_publisher(base + "health/" + AGENT, encoding=ENCODING_PREFIX + ";dexmouse.Health",
                                           congestion_control=zenoh.CongestionControl.DROP,
                                           priority=zenoh.Priority.DATA, express=False)
    counts = {"poses": 0, "untracked": 0, "publish_errors": 0, "overruns": 0}
    pose_seq = health_seq = 0
    period, started = 1.0 / args.rate_hz, time.monotonic()
    next_tick, next_health, link_was = started, started, None
    log("%s tracker -> %swrist/pose at %g Hz (Zenoh %s)" % (source.name, base, args.rate_hz, mode))
    try:
        while not stopped() and not (args.duration_s is not None and time.monotonic() - started >= args.duration_s):
            link, stamp, pos, q, source_id = source.read()
            if link != link_was:
                log("tracker link %s" % LINK_NAMES[link])
                link_was = link
            if link != LINK_DOWN:
                try:
                    pose_pub.put(encode_wrist_pose(pose_seq, stamp, args.frame_id, source_id, pos, q, link == LINK_UP))
                    counts["poses"] += 1
                    counts["untracked"] += link != LINK_UP
                except zenoh.ZError:
                    counts["publish_errors"] += 1
                pose_seq += 1
            now = time.monotonic()
            if now >= next_health:
                try:
                    health_pub.put(encode_health(health_seq, clock.now_ns(), AGENT, link, now - started,
                                                 sorted(counts.items())))
                except zenoh.ZError:
                    counts["publish_errors"] += 1
                health_seq, next_health = health_seq + 1, max(next_health + 1.0, now)
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay < -period:  # a stall of more than a period: count it, restart the schedule
                counts["overruns"] += 1
                next_tick = time.monotonic()
            elif delay > 0:
                time.sleep(delay)
    finally:
        source.close()
        log("stopped: %s" % ", ".join("%s %d" % kv for kv in sorted(counts.items())))
    return 0


# ---- self-test and command line --------------------------------------------------------------------------------

EXAMPLE_POSE = (7, 1_700_000_000_123_456_789, "vive_world", "vive:LHR-1A2B3C4D", (0.5, -1.25, 2.0),
                (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)), True)
EXAMPLE_HEALTH = (300, 1_700_000_000_000_000_000, "tracker", LINK_STALE, 12.5, [("poses", 1234), ("untracked", 5)])
# Both checked against the Rust encoding (dexmouse_protocol::codec) by tests/vive_bridge.rs.
GOLDEN_POSE_HEX = ("07959a97ece39fe7cb170a766976655f776f726c6411766976653a4c48522d3141324233433444"
                   "000000000000e03f000000000000f4bf0000000000000040"
                   "00000000000000000000000000000000cd3b7f669ea0e63fcd3b7f669ea0e63f01")
GOLDEN_HEALTH_HEX = "ac028080a8b1e39fe7cb1707747261636b65720200000000000029400205706f736573d20909756e747261636b656405"


def self_test():
    """The pure parts against known answers; prints the example encodings as JSON for tests/vive_bridge.rs."""
    checks = 0

    def check(ok, what):
        nonlocal checks
        checks += 1
        if not ok:
            raise AssertionError(what)

    for n, hx in [(0, "00"), (127, "7f"), (128, "8001"), (300, "ac02"), (2 ** 64 - 1, "ffffffffffffffffff01")]:
        check(varint(n).hex() == hx and read_varint(varint(n)) == (n, len(hx) // 2), "varint %d" % n)
    check(decode_clock_request(varint(1_700_000_000_999)) == 1_700_000_000_999, "clock request")
    r2 = math.sqrt(0.5)
    for m, want in [(((1, 0, 0), (0, 1, 0), (0, 0, 1)), (0, 0, 0, 1)),  # identity
                    (((0, -1, 0), (1, 0, 0), (0, 0, 1)), (0, 0, r2, r2)),  # 90 degrees about z
                    (((1, 0, 0), (0, 0, -1), (0, 1, 0)), (r2, 0, 0, r2)),  # 90 degrees about x
                    (((1, 0, 0), (0, -1, 0), (0, 0, -1)), (1, 0, 0, 0)),  # 180 degrees about x, y, z
                    (((-1, 0, 0), (0, 1, 0), (0, 0, -1)), (0, 1, 0, 0)),
                    (((-1, 0, 0), (0, -1, 0), (0, 0, 1)), (0, 0, 1, 0))]:
        check(all(abs(a - b) < 1e-12 for a, b in zip(matrix_to_quaternion(m), want)), "matrix %s" % (m,))
    for i in range(500):  # rotations all over the sphere, near-180-degree ones too: matrix and back
        q = normalize_quaternion((math.sin(i * 1.3), math.cos(i * 0.7), math.sin(i * 2.9 + 1),
                                  math.cos(i * 0.31) - 0.2))
        got = matrix_to_quaternion(quaternion_to_matrix(q))
        check(got[3] >= 0 and abs(sum(c * c for c in got) - 1) < 1e-12 and is_rotation(quaternion_to_matrix(q), 1e-9)
              and min(sum(abs(a - s * b) for a, b in zip(got, q)) for s in (1, -1)) < 1e-9, "round trip %s" % (q,))
    check(not is_rotation([[0] * 3] * 3) and not is_rotation(((1, 0, 0), (0, 1, 0), (0, 0, -1))), "not rotations")
    prev = sim_pose(0.0)
    for k in range(1, 801):  # 8 s at 100 Hz: unit quaternions, small steps, on the 5 cm circle
        pos, q = sim_pose(k / 100)
        check(abs(sum(c * c for c in q) - 1) < 1e-12 and q[3] > 0, "sim unit %d" % k)
        turn = abs(sum(a * b for a, b in zip(q, prev[1])))
        check(math.dist(pos, prev[0]) < 0.002 and turn > 0.999, "sim step %d" % k)
        check(abs(math.hypot(pos[0] - SIM_CENTER_M[0], pos[2] - SIM_CENTER_M[2]) - SIM_RADIUS_M) < 1e-9, "radius")
        prev = (pos, q)
    pose, health = encode_wrist_pose(*EXAMPLE_POSE).hex(), encode_health(*EXAMPLE_HEALTH).hex()
    check(pose == GOLDEN_POSE_HEX, "golden wrist pose: " + pose)
    check(health == GOLDEN_HEALTH_HEX, "golden health: " + health)
    print(json.dumps({"ok": True, "checks": checks, "wrist_pose": pose, "health": health,
                      "clock_reply": encode_clock_reply(1, 2 ** 40, 2 ** 64 - 1).hex()}))
    return 0


def parse_args(argv):
    p = argparse.ArgumentParser(description="Publish a VIVE tracker's pose (OpenVR) to a DEX-Mouse rig over Zenoh.")
    p.add_argument("--rig", help="the rig: keys live under dexmouse/<rig>/ (default rig1, or the bundle's)")
    p.add_argument("--rig-dir", metavar="BUNDLE_DIR",
                   help="the tracker's bundle from `dexmouse pair add --role tracker`: speak only TLS (or QUIC) with "
                        "mutual authentication under the rig's authority, with its access policy; the rig's name "
                        "comes from it")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint to connect to, e.g. tcp/192.168.1.20:7447 (repeatable)")
    p.add_argument("--listen", action="append", default=[], metavar="ENDPOINT", help="Zenoh endpoint to listen on")
    p.add_argument("--mode", choices=["peer", "client"], help="Zenoh mode (default client)")
    p.add_argument("--zenoh-config", metavar="FILE", help="a Zenoh JSON5 configuration; the flags override it")
    p.add_argument("--multicast-scouting", action="store_true", help="turn UDP multicast scouting on (default off)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="poses per second (default 100)")
    p.add_argument("--serial", help="the tracker's serial (default: the first generic tracker)")
    p.add_argument("--frame-id", default="vive_world", help="the frame of the poses (default vive_world)")
    p.add_argument("--simulate", action="store_true", help="no OpenVR: a scripted motion, source sim:vive-bridge")
    p.add_argument("--duration-s", type=float, help="stop after this many seconds")
    p.add_argument("--realtime", action="store_true",
                   help="raise the process's priority (nice -10 where allowed), as the recorder's --realtime: "
                        "on a laptop that runs SteamVR and more, poses keep their schedule")
    p.add_argument("--list", action="store_true", help="list SteamVR's tracked devices and serials, and exit")
    p.add_argument("--self-test", action="store_true", help="check the encoding and rotation code, and exit")
    args = p.parse_args(argv)
    args.bundle_settings = []
    if args.rig_dir:
        try:
            rig, role, args.bundle_settings = read_bundle(args.rig_dir)
        except ValueError as e:
            p.error(str(e))
        if role != "tracker":
            p.error("--rig-dir %s is a %s's bundle: the wrist pose is the tracker's to publish "
                    "(`dexmouse pair add --role tracker`)" % (args.rig_dir, role))
        if args.rig and args.rig != rig:
            p.error("--rig %s, but the bundle is of rig %s" % (args.rig, rig))
        args.rig = rig
    args.rig = args.rig or "rig1"
    if not 0 < args.rate_hz <= 1000:
        p.error("--rate-hz must be in (0, 1000]")
    if not args.rig or not all(c.isascii() and (c.isalnum() or c in "-_") for c in args.rig):
        p.error("--rig %r: use letters, digits, '-' and '_'" % args.rig)
    if not (args.self_test or args.list or args.connect or args.zenoh_config or args.mode == "peer"):
        p.error("client mode needs --connect ENDPOINT (the robot computer's peer, or the router)")
    return args


def main(argv=None):
    args = parse_args(argv)
    if args.self_test:
        return self_test()
    if args.list:
        return list_devices()
    stop = []

    def on_signal(signum, _frame):
        if stop:
            os._exit(130)  # a second Ctrl-C: no clean shutdown after all
        log("signal %d: stopping" % signum)
        stop.append(signum)

    for name in ("SIGINT", "SIGTERM", "SIGBREAK"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), on_signal)
    if args.realtime:
        raise_priority()
    return run(args, lambda: bool(stop))


if __name__ == "__main__":
    sys.exit(main())
