#!/usr/bin/env bash
# Where the 1 kHz hop's time goes on this machine: thread wake-ups, traced with `perf sched record`. Per round:
#   the floor bench (benches/zenoh_floor.rs, 1 kHz) at the default priority, then under the agents' scheduling
#   (--realtime), each traced whole; then the release demo at 1 kHz, traced for 5 s from its fifth second.
# For each woken thread of the floor's processes, or of the demo's (by process: edge, robot, record, ...), the time
# from being woken (sched_waking) to running (sched_switch), split by where it ran: on its waker's CPU or the other
# one, and whether that CPU was idle (a halted vCPU to wake) or running something it then preempted. Counts are per
# round trip of the floor and per glove frame of the demo (a frame and its feedback: a round trip too).
# Needs root (system-wide scheduler tracepoints), `perf` (Debian: linux-perf) and tracefs (mounted if it is not).
# Usage: scripts/wakeups.sh [ROUNDS]   (default 2; the figures stay in target/wakeups/)
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
samples=3000
command -v perf >/dev/null || { echo "needs perf (Debian: linux-perf)" >&2; exit 2; }
[ -d /sys/kernel/tracing/events/sched ] || mount -t tracefs nodev /sys/kernel/tracing
out=target/wakeups
mkdir -p "$out"
export ZENOH_RUNTIME="${ZENOH_RUNTIME:-(tx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx))}"
cargo build --release --quiet
bench=$(cargo bench --quiet --bench zenoh_floor --no-run --message-format=json 2>/dev/null |
    python3 -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "zenoh_floor" and m.get("executable"):
        print(m["executable"])')

# perf script on stdin; $1: the count to divide by (round trips, glove frames); $2: a file of "tid process thread"
# lines naming the threads to follow (absent: the floor's, by thread name).
cat >"$out/wakes.py" <<'PY'
import collections, re, statistics, sys
per = float(sys.argv[1])
tids = {}
if len(sys.argv) > 2:
    for line in open(sys.argv[2]):
        tid, proc, comm = line.split(None, 2)
        tids[int(tid)] = (proc, comm.strip())
head = re.compile(r"^\s*(.+?)\s+(\d+)\s+\[(\d+)\]\s+([\d.]+):")
waking = re.compile(r"sched:sched_waking:\s+comm=(.+?) pid=(\d+) ")
switch = re.compile(r"sched:sched_switch:\s+prev_comm=.+? prev_pid=(\d+) .*==> next_comm=.+? next_pid=(\d+) ")
pending, delays = {}, collections.defaultdict(list)
for line in sys.stdin:
    h = head.match(line)
    if not h:
        continue
    cpu, t = int(h.group(3)), float(h.group(4))
    if m := waking.search(line):
        tid, comm = int(m.group(2)), m.group(1)
        if tids:
            if tid in tids:
                pending[tid] = (t, cpu, *tids[tid])
        elif comm.startswith(("rx-", "tx-", "net-", "acc-", "app-", "zenoh_floor")):
            pending[tid] = (t, cpu, "floor", comm)
    elif (m := switch.search(line)) and int(m.group(2)) in pending:
        t0, waker_cpu, proc, comm = pending.pop(int(m.group(2)))
        where = ("waker's CPU" if cpu == waker_cpu else "other CPU") + (", idle" if m.group(1) == "0" else ", busy")
        thread = comm.split("-")[0]
        for key in (("all", "all", where), ("all", "all", "any"), (proc, "all", "any"), (proc, thread, "any")):
            delays[key].append((t - t0) * 1e6)
for key in sorted(delays, key=lambda k: (k[0] != "all", k)):
    d = sorted(delays[key])
    if len(d) < per / 10:
        continue  # rarer than once in ten
    print(f"    {key[0]:<11}{key[1]:<12}{key[2]:<18}{len(d) / per:6.1f} each   woken -> running p50 "
          f"{statistics.median(d):4.0f} us, p90 {d[int(len(d) * 0.9)]:4.0f} us")
PY

for round in $(seq 1 "$rounds"); do
    for sched in default fifo; do
        flag=()
        [ "$sched" = fifo ] && flag=(--realtime)
        perf sched record -q -o "$out/floor-$sched-$round.data" -- \
            "$bench" --bench --rates "1000:$samples" "${flag[@]}" >"$out/floor-$sched-$round.txt" 2>&1
        echo "round $round, the floor at $sched priority, per round trip: $(grep -A1 'rate Hz' \
            "$out/floor-$sched-$round.txt" | tail -n 1)"
        perf script -i "$out/floor-$sched-$round.data" 2>/dev/null | python3 "$out/wakes.py" "$samples"
    done
    rm -rf "$out/recordings"
    ./target/release/dexmouse demo --seconds 12 --glove-rate-hz 1000 --out "$out/recordings" \
        --summary "$out/demo-$round.json" >"$out/demo-$round.txt" 2>&1 &
    demo=$!
    sleep 5
    # The demo's processes (by subcommand) and their threads, while they run.
    for pid in $(pgrep -f "target/release/dexmouse "); do
        proc=$(tr '\0' ' ' <"/proc/$pid/cmdline" | awk '{print $2}')
        for task in /proc/"$pid"/task/*; do
            echo "${task##*/} $proc $(cat "$task/comm" 2>/dev/null)"
        done
    done >"$out/demo-$round.tids"
    perf sched record -q -o "$out/demo-$round.data" -- sleep 5
    wait "$demo"
    echo "round $round, the demo at 1 kHz, per glove frame (5000 frames traced):"
    grep -E "glove->hand p50|feedback at the glove's port p50" "$out/demo-$round.txt" | sed 's/^ *\(latency\)\? */    /'

    perf script -i "$out/demo-$round.data" 2>/dev/null | python3 "$out/wakes.py" 5000 "$out/demo-$round.tids"
done
