#!/usr/bin/env bash
# Runs the README's test command (./scripts/test.sh) N times in a row while two CPU-bound processes (`yes`) run
# beside it, as on a busy machine. Stops at the first failing run. Prints each run's wall time and result, then
# one closing line.
#
#   scripts/stress-tests.sh [-n N] [ARGS...]    N runs (default 5); ARGS go to ./scripts/test.sh (and so to
#                                               `cargo test`), e.g. `-- --test clock` or `--test clock`.
#
# The tests are built first, before the load starts; each run's output is in target/stress-run-K.log.
set -euo pipefail
cd "$(dirname "$0")/.."

runs=5
if [ "${1:-}" = "-n" ]; then
    [ $# -ge 2 ] || { echo "usage: $0 [-n N] [ARGS...]" >&2; exit 2; }
    runs=$2
    shift 2
fi
case "$runs" in
    '' | *[!0-9]* | 0) echo "$0: -n takes a positive integer, not '$runs'" >&2; exit 2 ;;
esac

# Build the tests (and install the Python tools) first, on a quiet machine: the runs time the tests, not a build.
mkdir -p target
echo "stress-tests: building the tests first (log: target/stress-build.log)"
./scripts/test.sh --no-run > target/stress-build.log 2>&1 || {
    echo "stress-tests: the build failed; see target/stress-build.log" >&2
    exit 1
}

load_pids=()
stop_load() {
    for pid in "${load_pids[@]}"; do
        kill "$pid" 2>/dev/null || true
    done
}
trap stop_load EXIT
trap 'exit 130' INT TERM
for _ in 1 2; do
    yes > /dev/null &
    load_pids+=("$!")
done
echo "stress-tests: ${#load_pids[@]} CPU-bound processes (yes, pids ${load_pids[*]}) beside $runs run(s) of ./scripts/test.sh $*"

total_start=$SECONDS
for ((k = 1; k <= runs; k++)); do
    log="target/stress-run-$k.log"
    start=$SECONDS
    status=0
    ./scripts/test.sh "$@" > "$log" 2>&1 || status=$?
    elapsed=$((SECONDS - start))
    summary=$(grep -E '^tests: ' "$log" | tail -n 1 || true)
    if [ "$status" -eq 0 ]; then
        echo "run $k/$runs: pass in ${elapsed} s (${summary:-no summary line})"
    else
        echo "run $k/$runs: FAIL (exit $status) in ${elapsed} s (${summary:-no summary line}); log: $log"
        grep -E '^(---- .* stdout ----|test .* FAILED$|thread .* panicked)' "$log" | head -n 40 || true
        echo "stress-tests: failed on run $k of $runs after $((SECONDS - total_start)) s"
        exit 1
    fi
done
echo "stress-tests: all $runs runs passed beside 2 CPU-bound processes in $((SECONDS - total_start)) s"
