#!/usr/bin/env bash
# Export throughput and memory, for BENCHMARKS.md ("Export to LeRobot and zarr"):
#   1. records one 60 s demo episode with two simulated cameras at 640x480, 30 Hz (`--extra-camera scene`);
#   2. exports it to LeRobot v3.0 (H.264) and to zarr under /usr/bin/time -v (wall time, peak memory);
#   3. builds a 4-episode dataset of copies of that episode and exports it again: the peak memory stays flat (the
#      export streams an episode's file a chunk at a time);
#   4. encodes the same camera's recorded JPEGs with Debian's ffmpeg (libx264, and libopenh264 where ffmpeg has it)
#      at LeRobot's settings (yuv420p, g=2), installed with apt-get if missing (as root).
#
#   scripts/bench-export.sh [SECONDS]     (default 60; release build; DEXMOUSE_BIN=PATH uses that binary unbuilt)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
if [ -z "${DEXMOUSE_BIN:-}" ]; then
    cargo build --release --quiet
fi
bin=${DEXMOUSE_BIN:-target/release/dexmouse}
work=$(mktemp -d /tmp/bench-export.XXXXXX)
trap 'rm -rf "$work"' EXIT
command -v /usr/bin/time > /dev/null || { apt-get update -qq && apt-get install -y -qq time > /dev/null; }
if ! command -v ffmpeg > /dev/null; then
    echo "bench-export: installing Debian's ffmpeg for the comparison"
    apt-get update -qq && apt-get install -y -qq ffmpeg > /dev/null
fi

echo "bench-export: recording a ${seconds} s demo episode with two cameras at 640x480 ..."
"$bin" demo --seconds "$seconds" --camera-size 640x480 --extra-camera scene --out "$work/data" > "$work/demo.log" 2>&1 \
    || { cat "$work/demo.log"; exit 1; }
du -sh "$work/data"

timed() { # LABEL CMD...: runs CMD under /usr/bin/time -v, prints wall time and peak memory
    local label=$1
    shift
    /usr/bin/time -v "$@" > "$work/$label.out" 2> "$work/$label.time" || { cat "$work/$label.out" "$work/$label.time"; exit 1; }
    local wall rss
    wall=$(grep 'Elapsed (wall clock)' "$work/$label.time" | awk '{print $NF}')
    rss=$(grep 'Maximum resident set size' "$work/$label.time" | awk '{print $NF}')
    printf '%-28s wall %-9s peak RSS %6.1f MB\n' "$label" "$wall" "$(echo "$rss / 1024" | bc -l)"
}

timed lerobot "$bin" export "$work/data" --format lerobot -o "$work/lerobot" --summary "$work/lerobot.json"
grep -E '^exported' "$work/lerobot.out"
timed zarr "$bin" export "$work/data" --format zarr -o "$work/zarr"
grep -E '^exported' "$work/zarr.out"

# Four copies of the episode: memory must not grow with the dataset.
mkdir -p "$work/four"
entry=$(head -n 1 "$work/data/index.jsonl")
first=$(ls "$work/data"/episode-*.mcap | head -n 1)
for k in 1 2 3 4; do
    cp "$first" "$work/four/episode-00000$k.mcap"
    python3 -c 'import json,sys; e=json.loads(sys.argv[1]); k=int(sys.argv[2]); e["id"]=k; e["file"]=f"episode-{k:06d}.mcap"; print(json.dumps(e))' \
        "$entry" "$k" >> "$work/four/index.jsonl"
done
timed lerobot-4-episodes "$bin" export "$work/four" --format lerobot -o "$work/lerobot4"
grep -E '^exported' "$work/lerobot-4-episodes.out"

# ffmpeg on the same frames: the zarr export's chunks are the recorded JPEGs, in row order.
frames=$(ls "$work/zarr/data/camera_wrist" | grep -c '\.0\.0\.0$')
for ((i = 0; i < frames; i++)); do cat "$work/zarr/data/camera_wrist/$i.0.0.0"; done > "$work/wrist.mjpeg"
encoders=$(ffmpeg -hide_banner -encoders 2> /dev/null || true)
for codec in libx264 libopenh264; do
    if grep -q " $codec " <<< "$encoders"; then
        opts=(-g 2 -pix_fmt yuv420p)
        [ "$codec" = libx264 ] && opts+=(-preset medium -crf 23)
        timed "ffmpeg-$codec-1-camera" ffmpeg -hide_banner -loglevel error -f mjpeg -framerate 30 -i "$work/wrist.mjpeg" \
            -c:v "$codec" "${opts[@]}" -threads 1 -y "$work/wrist-$codec.mp4"
        ls -l "$work/wrist-$codec.mp4" | awk '{printf "  %s bytes\n", $5}'
    else
        echo "ffmpeg has no $codec encoder"
    fi
done
echo "frames per camera: $frames; the LeRobot export encoded both cameras ($((2 * frames)) frames)"
ls -l "$work"/lerobot/videos/*/chunk-000/file-000.mp4 | awk '{printf "  %s bytes %s\n", $5, $NF}'
