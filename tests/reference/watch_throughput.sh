#!/usr/bin/env bash
# Watcher throughput for 1080p capture pairs (with a dark frame): N sets dropped into a watched
# folder at once, timed from the first drop to the last one journaled done.
# usage: tests/reference/watch_throughput.sh [SETS=12] [JOBS=2]   (after make demo)
set -euo pipefail
sets=${1:-12}
jobs=${2:-2}
bin=target/release/symlight
[ -f symlight-demo/capture/capture.json ] || $bin demo --out symlight-demo > /dev/null
work=$(mktemp -d)
trap 'kill $watcher 2>/dev/null || true; rm -rf "$work"' EXIT
mkdir -p "$work/template" "$work/root"
for f in A B dark; do oiiotool symlight-demo/capture/$f.exr --resize 1920x1080 -o "$work/template/$f.exr"; done
$bin watch "$work/root" --out "$work/out" --jobs "$jobs" --settle 0.5 > /dev/null 2>&1 &
watcher=$!
sleep 1
start=$(date +%s.%N)
for i in $(seq 1 "$sets"); do
  mkdir -p "$work/root/set$i"
  cp "$work/template/"*.exr "$work/root/set$i/"
  sed "s/demo_shot010_take01/set$i/" symlight-demo/capture/capture.json > "$work/root/set$i/capture.json"
done
until [ "$($bin status "$work/out" --json 2>/dev/null | grep -c '"done"')" -ge "$sets" ]; do sleep 0.2; done
end=$(date +%s.%N)
python3 -c "s=$end-$start; print(f'{$sets} sets of 1080p pairs, {$jobs} jobs: {s:.1f} s, {60*$sets/s:.1f} sets per minute')"
