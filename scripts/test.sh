#!/usr/bin/env bash
# Runs the whole test suite: unit tests of every crate and the end-to-end tests in tests/.
#
# The end-to-end tests check recordings with an independent reader, the `mcap` package from PyPI; this script
# installs it into a virtual environment under target/ (once) and points the tests at it. Extra arguments go to
# `cargo test`.
set -euo pipefail
cd "$(dirname "$0")/.."

venv=target/pyenv
if ! "$venv/bin/python" -c "import mcap" 2>/dev/null; then
    echo "scripts/test.sh: installing the Python mcap reader into $venv" >&2
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r scripts/requirements-test.txt
fi
export DEXMOUSE_PYTHON="$PWD/$venv/bin/python"
log=target/test-output.log
status=0
cargo test --workspace "$@" 2>&1 | tee "$log" || status=$?
# One closing line over every test binary (cargo prints one "test result" line per binary).
awk '/^test result:/ { passed += $4; failed += $6 } END { printf "tests: %d passed, %d failed\n", passed, failed }' "$log"
exit "$status"
