#!/usr/bin/env bash
# What the operator's console costs: the release demo at 1 kHz (`dexmouse demo --glove-rate-hz 1000`) without a
# console, then with one watching the rig (`--console-http`) and a client reading its live updates (curl on
# /events), alternately, N rounds (default 2) of SECONDS each (default 20), in one run. Prints per run the agents'
# latencies and drops and the console's CPU share, memory, samples taken in and dropped.
#
#   scripts/bench-console.sh [ROUNDS] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
seconds=${2:-20}
cargo build --release --quiet --bin dexmouse
out=$(mktemp -d)
client=
trap '[ -n "$client" ] && kill "$client" 2>/dev/null; rm -rf "$out"' EXIT
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
for round in $(seq "$rounds"); do
    for config in without with; do
        args=(demo --seconds "$seconds" --glove-rate-hz 1000 --out "$out/rec" --summary "$out/$config-$round.json")
        if [ "$config" = with ]; then
            args+=(--console-http "127.0.0.1:$port")
            # The client: connects once the page serves, reads every event until the demo ends.
            ( until curl -s -o /dev/null "http://127.0.0.1:$port/snapshot"; do sleep 0.2; done
              exec curl -sN "http://127.0.0.1:$port/events" > "$out/events-$round.txt" ) &
            client=$!
        fi
        ./target/release/dexmouse "${args[@]}" > /dev/null 2>&1
        if [ -n "$client" ]; then
            kill "$client" 2>/dev/null || true
            wait "$client" 2>/dev/null || true
            client=
        fi
    done
done
python3 - "$out" "$rounds" "$seconds" <<'PY'
import json, sys
out, rounds, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
print("| run | console | glove frames | hand commands | drops | glove→hand p50 / p99 (µs) | feedback at port p50 / p99 (µs) "
      "| console CPU (% of one core) | console peak RSS (MiB) | console samples in / dropped | events read |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for r in range(1, rounds + 1):
    for config in ["without", "with"]:
        s = json.load(open(f"{out}/{config}-{r}.json"))
        l = s["latency_us"]
        c = s.get("console")
        events = "-"
        if config == "with":
            try:
                events = sum(1 for line in open(f"{out}/events-{r}.txt") if line.startswith("data:"))
            except OSError:
                events = 0
        cons = (f"{100 * c['cpu_s'] / s['seconds']:.1f} | {c['peak_rss_mb']:.1f} | {c['received']} / {c['dropped']}"
                if c else "- | - | -")
        print(f"| {r} | {config} | {s['glove_frames']} | {s['hand_commands']} | {sum(s['drops'].values())} | "
              f"{l['glove_to_hand_p50']} / {l['glove_to_hand_p99']} | {l['feedback_to_port_p50']} / {l['feedback_to_port_p99']} | "
              f"{cons} | {events} |")
PY
