#!/usr/bin/env bash
# What the operator's console costs: the release demo at 1 kHz (`dexmouse demo --glove-rate-hz 1000`) without a
# console; with one watching the rig (`--console-http`) and a client reading its live updates (curl on /events);
# and with its Foxglove server (`--console-foxglove`) and a Foxglove client subscribed to every channel
# (tests/foxglove_client.cjs: Foxglove's own ws-protocol client, decoding every message), alternately, N rounds
# (default 2) of SECONDS each (default 20), in one run. Prints per run the agents' latencies and drops and the
# console's CPU share, memory, samples taken in and dropped, and what its clients read.
#
#   scripts/bench-console.sh [ROUNDS] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${1:-2}
seconds=${2:-20}
cargo build --release --quiet --bin dexmouse
./scripts/node-tools.sh
out=$(mktemp -d)
client=
trap '[ -n "$client" ] && kill "$client" 2>/dev/null; rm -rf "$out"' EXIT
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
port=$(free_port)
fport=$(free_port)
for round in $(seq "$rounds"); do
    for config in without http foxglove; do
        args=(demo --seconds "$seconds" --glove-rate-hz 1000 --out "$out/rec" --summary "$out/$config-$round.json")
        if [ "$config" = http ]; then
            args+=(--console-http "127.0.0.1:$port")
            # The client: connects once the page serves, reads every event until the demo ends.
            ( until curl -s -o /dev/null "http://127.0.0.1:$port/snapshot"; do sleep 0.2; done
              exec curl -sN "http://127.0.0.1:$port/events" > "$out/events-$round.txt" ) &
            client=$!
        elif [ "$config" = foxglove ]; then
            args+=(--console-foxglove "127.0.0.1:$fport")
            # The client: connects once the server listens, subscribes to every channel until the demo ends.
            ( until (exec 3<>"/dev/tcp/127.0.0.1/$fport") 2>/dev/null; do sleep 0.2; done
              NODE_PATH="$PWD/target/node/node_modules" exec node tests/foxglove_client.cjs "ws://127.0.0.1:$fport" \
                  < /dev/null > "$out/foxglove-$round.txt" ) &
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
      "| console CPU (% of one core) | console peak RSS (MiB) | console samples in / dropped | client read |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for r in range(1, rounds + 1):
    for config in ["without", "http", "foxglove"]:
        s = json.load(open(f"{out}/{config}-{r}.json"))
        l = s["latency_us"]
        c = s.get("console")
        read = "-"
        if config == "http":
            try:
                read = f"{sum(1 for line in open(f'{out}/events-{r}.txt') if line.startswith('data:'))} events"
            except OSError:
                read = "0 events"
        elif config == "foxglove":
            reports = [json.loads(line) for line in open(f"{out}/foxglove-{r}.txt") if '"report"' in line]
            if reports:
                rep = reports[-1]
                read = f"{sum(rep['decoded'].values())} messages decoded, {sum(rep['failed'].values())} failed"
            else:
                read = "no report"
            if c and c.get("foxglove_forwarded") is not None:
                read += f" (console logged {c['foxglove_forwarded']}, its bridge dropped {c['foxglove_dropped']})"
        cons = (f"{100 * c['cpu_s'] / s['seconds']:.1f} | {c['peak_rss_mb']:.1f} | {c['received']} / {c['dropped']}"
                if c else "- | - | -")
        print(f"| {r} | {config} | {s['glove_frames']} | {s['hand_commands']} | {sum(s['drops'].values())} | "
              f"{l['glove_to_hand_p50']} / {l['glove_to_hand_p99']} | {l['feedback_to_port_p50']} / {l['feedback_to_port_p99']} | "
              f"{cons} | {read} |")
PY
