#!/usr/bin/env bash
# Runs the whole test suite: unit tests of every crate and the end-to-end tests in tests/.
#
# Some tests check our work against independent implementations from PyPI: the `mcap` reader and its ROS 2
# decoder, ROBOTIS's `dynamixel-sdk`, and more (Playwright drives a browser for the console's page). This script installs them (scripts/requirements-test.txt) into a virtual
# environment under target/, again whenever that list changes, and points the tests at it. Extra arguments go to
# `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/pyenv
requirements=scripts/requirements-test.txt
if ! cmp -s "$requirements" "$venv/installed-requirements.txt"; then
    echo "scripts/test.sh: installing the Python test tools ($(tr '\n' ' ' < "$requirements")) into $venv" >&2
    [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$requirements"
    cp "$requirements" "$venv/installed-requirements.txt"
fi
# Debian packages some tests drive: iptables (the network-fault tests, tests/faults.rs, drop and refuse packets
# inside their network namespaces), tmux (the console's terminal view, tests/console.rs) and chromium (the console's
# page, driven by Playwright). As root (CI runs so), install the missing ones; without root the fault tests skip
# themselves and the console's tests say what is missing.
missing=()
command -v iptables >/dev/null 2>&1 || [ -x /usr/sbin/iptables ] || missing+=(iptables)
command -v tmux >/dev/null 2>&1 || missing+=(tmux)
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
if [ "${#missing[@]}" -gt 0 ] && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "scripts/test.sh: installing ${missing[*]} from Debian for the tests" >&2
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        "${missing[@]}"; } >/dev/null 2>&1; then
        echo "scripts/test.sh: could not install ${missing[*]}: the tests that need them will fail" >&2
    fi
fi
export DEXMOUSE_PYTHON="$PWD/$venv/bin/python"
# Node.js packages: Foxglove's own WebSocket client, for the console's Foxglove server (tests/foxglove.rs).
./scripts/node-tools.sh || echo "scripts/test.sh: the Node.js test tools are missing: tests/foxglove.rs will fail" >&2
export DEXMOUSE_NODE_PATH="$PWD/target/node/node_modules"
log=target/test-output.log
status=0
cargo test --workspace --no-fail-fast "$@" 2>&1 | tee "$log" || status=$?
# One closing line over every test binary (cargo prints one "test result" line per binary).
awk '/^test result:/ { passed += $4; failed += $6 } END { printf "tests: %d passed, %d failed\n", passed, failed }' "$log"
exit "$status"
