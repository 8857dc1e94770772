#!/usr/bin/env bash
# The whole loop's figures: runs the release demo N times (default 3) for each configuration, one after the other,
# and prints the median of each figure. Usage: scripts/bench-loop.sh [N] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
seconds=${2:-10}
cargo build --release --quiet
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for config in "100hz:--glove-rate-hz 100" "100hz-nofb:--glove-rate-hz 100 --no-feedback" "1khz:--glove-rate-hz 1000"; do
    name=${config%%:*}
    for i in $(seq "$runs"); do
        ./target/release/dexmouse demo --seconds "$seconds" --out "$out/rec" --summary "$out/$name-$i.json" ${config#*:} \
            >/dev/null 2>&1
    done
done
python3 - "$out" "$runs" <<'PY'
import json, statistics, sys
out, runs = sys.argv[1], int(sys.argv[2])
print(f"{'config':<12}{'glove fr':>9}{'hand cmd':>9}{'drops':>6}{'g->h p50':>9}{'g->h p99':>9}{'port p50':>9}"
      f"{'port p99':>9}{'loop p50':>9}{'loop p99':>9}{'max pen':>8}  peak RSS MiB (edge/robot/recorder/glove)")
for name in ["100hz", "100hz-nofb", "1khz"]:
    s = [json.load(open(f"{out}/{name}-{i}.json")) for i in range(1, runs + 1)]
    med = lambda f: statistics.median(f(x) for x in s)
    lat = lambda k: med(lambda x: x["latency_us"][k])
    rss = "/".join(f"{med(lambda x: x['peak_rss_mb'][a]):.1f}" for a in ["edge", "robot", "recorder", "sim-glove"])
    print(f"{name:<12}{med(lambda x: x['glove_frames']):>9.0f}{med(lambda x: x['hand_commands']):>9.0f}"
          f"{med(lambda x: sum(x['drops'].values())):>6.0f}{lat('glove_to_hand_p50'):>9.0f}{lat('glove_to_hand_p99'):>9.0f}"
          f"{lat('feedback_to_port_p50'):>9.0f}{lat('feedback_to_port_p99'):>9.0f}{lat('force_loop_p50'):>9.0f}"
          f"{lat('force_loop_p99'):>9.0f}{med(lambda x: x['max_penetration_ticks']):>8.0f}  {rss}")
PY
