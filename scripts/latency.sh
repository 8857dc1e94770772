#!/usr/bin/env bash
# The latency promise, measured in one run: Zenoh's own floor on this machine (benches/zenoh_floor.rs: a 64-byte
# ping-pong between two processes with the agents' own Zenoh settings, at the default priority), then the release
# demo at 100 Hz and 1 kHz,
# and per hop the stack's figure against the floor, as a ratio, with pass/fail against the targets of issue 10:
#   glove -> hand (one Zenoh hop)            against the one-way floor (half the round trip)
#   feedback at the glove's port (two hops)  against the round trip
#   within 1.1x at p50 and 1.5x at p99.
# The floor is also measured under the scheduling the demo gives the edge and the robot (their --realtime: SCHED_FIFO
# where allowed), and each hop's ratio to that one is printed beside the verdict's, for information: like for like,
# it is what the stack's code adds to Zenoh's own hop; on this machine a SCHED_FIFO ping-pong is slower at p50 than a
# default-priority one (BENCHMARKS.md), and the agents run SCHED_FIFO because it holds their tail under load.
# Then each hop over a paired rig (demo --tls: mutual TLS and access control) against plain TCP, as a ratio, and
# with the datagram twin (demo --datagram: udp/, or QUIC datagrams with --tls) against the stream link alone.
# With ROUNDS > 1 the floor and the plain-TCP demos are run that many times, one round after the other (floor, 100 Hz,
# 1 kHz), and the verdict is on each hop's median ratio over the rounds: on a shared machine one run's ratio moves by
# more than the targets' margins.
# Usage: scripts/latency.sh [SECONDS] [ROUNDS]   (demo length per rate, default 20; rounds, default 1)
# Exit status: 0 if every hop passes, 1 otherwise. The figures stay in target/latency/.
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-20}
rounds=${2:-1}
out=target/latency
mkdir -p "$out"
rm -f "$out"/floor*.json "$out"/demo-*.json

cargo build --release --quiet
# The floor's two processes with the Zenoh runtime the demo gives its agents (dexmouse_net::session::
# ZENOH_RUNTIME_AGENTS), unless the caller sets one; at the default priority, two processes on an idle machine.
export ZENOH_RUNTIME="${ZENOH_RUNTIME:-(tx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx))}"
# The floor bench into $out/$1.json at the default priority, and into $out/$1-fifo.json under the agents'
# scheduling.
floor() {
    cargo bench --quiet --bench zenoh_floor -- --rates 100:2000,1000:5000 --json "$out/$1.json"
    cargo bench --quiet --bench zenoh_floor -- --rates 100:2000,1000:5000 --realtime --json "$out/$1-fifo.json" \
        >/dev/null
}
# The release demo at $2 Hz into $out/$1.json (its output in $out/$1.txt, printed if it fails); further arguments
# go to the demo.
demo() {
    local name=$1 rate=$2
    shift 2
    ./target/release/dexmouse demo --seconds "$seconds" --glove-rate-hz "$rate" --out "$out/recordings" "$@" \
        --summary "$out/$name.json" >"$out/$name.txt" 2>&1 || {
        cat "$out/$name.txt"
        exit 2
    }
}

floor floor
for rate in 100 1000; do
    for transport in tcp tls udp quic; do
        case $transport in
            tcp) flags=(); name="demo-$rate" ;;
            tls) flags=(--tls); name="demo-$rate-tls" ;;
            udp) flags=(--datagram); name="demo-$rate-udp" ;;
            quic) flags=(--tls --datagram); name="demo-$rate-quic" ;;
        esac
        echo "demo at $rate Hz over $transport for $seconds s ..."
        demo "$name" "$rate" "${flags[@]}"
    done
done

# Further rounds of the floor and the plain-TCP demos (round 1 is the run above).
for round in $(seq 2 "$rounds"); do
    echo "round $round of $rounds: the floor, then the demo at 100 Hz and 1 kHz over tcp ..."
    floor "floor-r$round" >/dev/null
    for rate in 100 1000; do
        demo "demo-$rate-r$round" "$rate"
    done
done

python3 - "$out" "$rounds" <<'PY'
import json, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
def load_floor(name):
    doc = json.load(open(f"{out}/{name}.json"))
    return doc.get("scheduling", "?"), {r["rate_hz"]: r for r in doc["rates"]}
sched, floor = load_floor("floor")
sched_fifo, floor_fifo = load_floor("floor-fifo")
TARGET = {"p50": 1.1, "p99": 1.5}
ok = True
print()
print("per hop, µs (floor: Zenoh's own, same machine, same run; ratio = stack / floor; target 1.1x p50, 1.5x p99)")
print(f"(floor: at {sched}; 'like for like': the floor at {sched_fifo}, as the demo's edge and robot run, for "
      f"information)")
print(f"{'rate':>6}  {'hop':<32}{'pct':>4}{'stack':>8}{'floor':>8}{'ratio':>7}  verdict  like for like")
for rate in (100, 1000):
    demo = json.load(open(f"{out}/demo-{rate}.json"))
    lat = demo["latency_us"]
    f, ff = floor[rate], floor_fifo[rate]
    hops = [
        ("glove->hand (1 hop) / one-way", "glove_to_hand", "one_way_half_rtt_us"),
        ("feedback at port (2 hops) / RTT", "feedback_to_port", "round_trip_us"),
    ]
    for name, key, base_key in hops:
        for pct in ("p50", "p99"):
            stack, base, base_ll = lat[f"{key}_{pct}"], f[base_key][pct], ff[base_key][pct]
            ratio = stack / base if base > 0 else float("inf")
            ratio_ll = stack / base_ll if base_ll > 0 else float("inf")
            good = ratio <= TARGET[pct]
            ok &= good
            print(f"{rate:>4}Hz  {name:<32}{pct:>4}{stack:>8.0f}{base:>8.0f} {ratio:>6.3f}x  {'pass' if good else 'FAIL'}   "
                  f"{base_ll:>6.0f} {ratio_ll:>6.3f}x")
    drops = {k: v for k, v in demo["drops"].items() if v}
    print(f"{'':>8}glove frames sent {demo['glove_sent_frames']}, at edge {demo['glove_frames']}, "
          f"hand commands {demo['hand_commands']}; drops {drops or 'none'}")
print()
print("where glove->hand and the feedback go, µs (the stamps of two agents on this machine's one clock; "
      "floor: stamped one-way, ping send -> pong receive)")
print(f"{'rate':>6}  {'part':<40}{'p50':>7}{'p99':>7}   floor p50 / p99")
for rate in (100, 1000):
    lat = json.load(open(f"{out}/demo-{rate}.json"))["latency_us"]
    st = floor[rate]["one_way_stamped_us"]
    for name, key, fl in (
        ("edge receive -> its put returned", "edge_receive_to_put", False),
        ("edge receive -> robot callback (1 hop)", "glove_to_robot", True),
        ("robot callback -> hand command", "robot_to_hand", False),
        ("robot feedback put -> port (1 hop)", "robot_to_port", True),
        ("  of which robot put -> edge callback", "robot_to_edge", True),
    ):
        f = f"{st['p50']:>7.0f} / {st['p99']:.0f}" if fl else ""
        print(f"{rate:>4}Hz  {name:<40}{lat[key + '_p50']:>7}{lat[key + '_p99']:>7}   {f}")
    print(f"{'':>8}glove->hand against the stamped one-way floor (a hop from a woken thread, as the edge's is): "
          f"p50 {lat['glove_to_hand_p50'] / st['p50']:.2f}x, p99 {lat['glove_to_hand_p99'] / st['p99']:.2f}x; "
          f"Zenoh's put from the woken ping thread p50 {floor[rate]['put_us']['p50']:.0f} / "
          f"p99 {floor[rate]['put_us']['p99']:.0f}")
print()
print("one-way floor also as stamped (ping send -> pong receive), µs: " + ", ".join(
    f"{r} Hz p50 {floor[r]['one_way_stamped_us']['p50']:.0f} / p99 {floor[r]['one_way_stamped_us']['p99']:.0f}"
    for r in (100, 1000)))
print()
print("the same hops over a paired rig (--tls: mutual TLS, access control) against plain TCP, same run, µs")
print(f"{'rate':>6}  {'hop':<24}{'pct':>4}{'tcp':>8}{'tls':>8}{'tls/tcp':>9}")
for rate in (100, 1000):
    tcp = json.load(open(f"{out}/demo-{rate}.json"))["latency_us"]
    tls = json.load(open(f"{out}/demo-{rate}-tls.json"))["latency_us"]
    for name, key in (("glove->hand", "glove_to_hand"), ("feedback at port", "feedback_to_port"), ("force loop", "force_loop")):
        for pct in ("p50", "p99"):
            a, b = tcp[f"{key}_{pct}"], tls[f"{key}_{pct}"]
            print(f"{rate:>4}Hz  {name:<24}{pct:>4}{a:>8.0f}{b:>8.0f}{(b / a if a else float('inf')):>8.2f}x")
print()
print("with the datagram twin (--datagram: the real-time streams over udp/, or QUIC datagrams on a paired rig) "
      "against the stream link alone, same run, µs")
print(f"{'rate':>6}  {'hop':<24}{'pct':>4}{'tcp':>8}{'udp':>8}{'udp/tcp':>9}{'tls':>8}{'quic':>8}{'quic/tls':>9}")
for rate in (100, 1000):
    d = {t: json.load(open(f"{out}/demo-{rate}{'' if t == 'tcp' else '-' + t}.json"))["latency_us"]
         for t in ("tcp", "udp", "tls", "quic")}
    for name, key in (("glove->hand", "glove_to_hand"), ("feedback at port", "feedback_to_port"), ("force loop", "force_loop")):
        for pct in ("p50", "p99"):
            v = {t: d[t][f"{key}_{pct}"] for t in d}
            print(f"{rate:>4}Hz  {name:<24}{pct:>4}{v['tcp']:>8}{v['udp']:>8}{v['udp'] / v['tcp'] if v['tcp'] else 0:>8.2f}x"
                  f"{v['tls']:>8}{v['quic']:>8}{v['quic'] / v['tls'] if v['tls'] else 0:>8.2f}x")
if rounds > 1:
    # Round 1 is the run above; the verdict is on the median ratio over the rounds.
    ok = True
    files = [("floor", "demo-{rate}.json")] + [(f"floor-r{k}", f"demo-{{rate}}-r{k}.json")
                                               for k in range(2, rounds + 1)]
    print()
    print(f"{rounds} rounds (floor, then the demo over tcp, one after the other), ratio = stack / floor of its round; "
          f"the verdict is on the median")
    print(f"(each round's floor at {sched}; the last column: the median ratio to the same round's floor at "
          f"{sched_fifo}, like for like, for information)")
    print(f"{'rate':>6}  {'hop':<32}{'pct':>4}  {'ratio per round':<{7 * rounds}}{'median':>7}  verdict  like for like")
    for rate in (100, 1000):
        per_round = []
        for floor_name, demo_file in files:
            f = load_floor(floor_name)[1][rate]
            ff = load_floor(floor_name + "-fifo")[1][rate]
            lat = json.load(open(f"{out}/{demo_file.format(rate=rate)}"))["latency_us"]
            per_round.append((f, ff, lat))
        for name, key, base in (("glove->hand (1 hop) / one-way", "glove_to_hand", "one_way_half_rtt_us"),
                                ("feedback at port (2 hops) / RTT", "feedback_to_port", "round_trip_us")):
            for pct in ("p50", "p99"):
                def ratio(fl, lat):
                    return lat[f"{key}_{pct}"] / fl[base][pct] if fl[base][pct] > 0 else float("inf")
                ratios = [ratio(f, lat) for f, _, lat in per_round]
                median = statistics.median(ratios)
                median_ll = statistics.median(ratio(ff, lat) for _, ff, lat in per_round)
                good = median <= TARGET[pct]
                ok &= good
                cells = "".join(f"{r:>6.2f}x" for r in ratios)
                print(f"{rate:>4}Hz  {name:<32}{pct:>4}  {cells:<{7 * rounds}}{median:>7.3f}x  "
                      f"{'pass' if good else 'FAIL'}  {median_ll:>9.3f}x")
print()
print("all hops pass" if ok else "some hops FAIL the target")
sys.exit(0 if ok else 1)
PY
