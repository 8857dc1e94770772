#!/usr/bin/env bash
# Installs the Node.js packages some tests drive (tests/node/package.json, pinned by its package-lock.json: the
# Foxglove WebSocket client and ROS 2 message decoders of tests/foxglove_client.cjs) into target/node, again
# whenever the lock changes. Without Node.js, as root, installs Debian's nodejs and npm first.
set -euo pipefail
cd "$(dirname "$0")/.."
dir=target/node
lock=tests/node/package-lock.json
cmp -s "$lock" "$dir/package-lock.json" && [ -d "$dir/node_modules" ] && exit 0
if ! command -v npm >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
        echo "scripts/node-tools.sh: installing nodejs and npm from Debian" >&2
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
            nodejs npm; } >/dev/null 2>&1 || true
    fi
    command -v npm >/dev/null 2>&1 || { echo "scripts/node-tools.sh: no npm: the Foxglove test will fail" >&2; exit 1; }
fi
echo "scripts/node-tools.sh: installing the Node.js test tools into $dir" >&2
rm -rf "$dir"
mkdir -p "$dir"
cp tests/node/package.json "$lock" "$dir/"
(cd "$dir" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
