#!/usr/bin/env bash
# The 1 kHz glove->robot hop with the recorder and without it, in interleaved runs (release, --realtime): the
# simulated glove, the edge and the robot alone, then the same with a recorder that takes every stream. Prints
# per run the robot's glove_to_robot and glove_to_hand, the edge's put and feedback_to_port, and the way back (the
# robot's feedback stamp -> the edge's callback, and -> written to the port), p50/p99 in µs. The agents get the
# Zenoh runtimes the demo gives them (dexmouse_net::session::ZENOH_RUNTIME_AGENTS) unless ZENOH_RUNTIME is set.
# Usage: scripts/hop-with-and-without-recorder.sh [SECONDS]   (per run, default 10; three pairs)
set -u
cd "$(dirname "$0")/.."
export ZENOH_RUNTIME="${ZENOH_RUNTIME:-(tx: (worker_threads: 2), acc: (handover: rx), net: (handover: rx))}"
cargo build --release --quiet
B=$PWD/target/release/dexmouse
secs=${1:-10}
run() {  # $1 = with recorder (1/0), $2 = tag
    W=$(mktemp -d)
    P=$((20000 + RANDOM % 5000)); R=$((P + 1))
    net="--no-multicast-scouting"
    pids=()
    if [ "$1" = 1 ]; then
        $B record --rig x --out $W/data --task t --realtime --stats $W/rec.json --listen tcp/127.0.0.1:$R $net 2>$W/rec.log &
        pids+=($!); sleep 1.5
        rc="--connect tcp/127.0.0.1:$R"; ec="--connect tcp/127.0.0.1:$R,tcp/127.0.0.1:$P"
    else
        rc=""; ec="--connect tcp/127.0.0.1:$P"
    fi
    $B robot --rig x --hand blue-robin --realtime --stats $W/robot.json --listen tcp/127.0.0.1:$P $rc $net 2>$W/robot.log &
    robot=$!; sleep 1.5
    $B sim-glove --link $W/glove --rate-hz 1000 --realtime --stats $W/glove.json 2>$W/glove.log &
    glove=$!; sleep 0.5
    $B edge --rig x --port $W/glove --realtime --stats $W/edge.json $ec $net 2>$W/edge.log &
    edge=$!
    sleep $secs
    kill -INT $glove; sleep 1; kill -INT $edge $robot; wait $edge $robot $glove 2>/dev/null
    for p in "${pids[@]}"; do kill -INT $p; wait $p; done
    python3 - $W $2 <<'PY'
import json,sys
w,tag=sys.argv[1],sys.argv[2]
r=json.load(open(f"{w}/robot.json")); e=json.load(open(f"{w}/edge.json"))
def lat(d,k):
    for sec in ("latency","latencies"):
        if sec in d and k in d[sec]: return d[sec][k]
    return None
g=lat(r,"glove_to_robot"); h=lat(r,"glove_to_hand"); p=lat(e,"receive_to_put"); f=lat(e,"feedback_to_port")
b=lat(e,"robot_to_edge"); bp=lat(e,"robot_to_port")
fmt=lambda x: f"{x['p50_us']:>5}/{x['p99_us']:>5}" if x else "  -  "
print(f"{tag:<8} glove_to_robot {fmt(g)}  glove_to_hand {fmt(h)}  put {fmt(p)}  feedback_to_port {fmt(f)}  "
      f"robot_to_edge {fmt(b)}  robot_to_port {fmt(bp)}  n={g['count'] if g else 0}")
PY
    rm -rf $W
}
for k in 1 2 3; do run 0 "norec"; run 1 "rec"; done
