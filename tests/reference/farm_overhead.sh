#!/usr/bin/env bash
# Per-job overhead of the Slurm executor against local ingest: the same N capture sets (the demo's
# pair at SIZE) dropped at once into a watched folder, timed from the drop to the last one
# journaled done, once with --executor local --jobs 2 and once through a single-node Slurm on
# loopback (tests/farm/slurm-cluster; 2 CPUs, so 2 jobs run at a time, as locally): first with 2
# jobs in flight (like for like), then with every set submitted at once (Slurm queues them).
# usage: tests/reference/farm_overhead.sh [SETS=20] [SIZE=640x360]   (as root, after make test)
set -euo pipefail
sets=${1:-20}
size=${2:-640x360}
bin=$PWD/target/release/symlight
[ -f symlight-demo/capture/capture.json ] || $bin demo --out symlight-demo > /dev/null
work=$(mktemp -d /tmp/farm-overhead.XXXX)
cluster=$work/cluster
trap 'kill $watcher 2>/dev/null || true; tests/farm/slurm-cluster stop "$cluster"; rm -rf "$work"' EXIT
watcher=
mkdir -p "$work/template"
for f in A B dark; do oiiotool symlight-demo/capture/$f.exr --resize "$size" -o "$work/template/$f.exr"; done
eval "$(tests/farm/slurm-cluster start "$cluster")"

run() { # executor jobs → seconds for all sets
  local executor=$1 jobs=$2 root=$work/root-$1-$2 out=$work/out-$1-$2
  mkdir -p "$root"
  $bin watch "$root" --out "$out" --executor "$executor" --jobs "$jobs" --settle 0.2 > /dev/null 2>&1 &
  watcher=$!
  sleep 1
  local start end
  start=$(date +%s.%N)
  for i in $(seq 1 "$sets"); do
    mkdir -p "$root/.set$i"
    cp "$work/template/"*.exr "$root/.set$i/"
    sed "s/demo_shot010_take01/set$i/" symlight-demo/capture/capture.json > "$root/.set$i/capture.json"
    mv "$root/.set$i" "$root/set$i"
  done
  until [ "$($bin status "$out" --json 2>/dev/null | grep -c '"state": "done"')" -ge "$sets" ]; do sleep 0.05; done
  end=$(date +%s.%N)
  kill "$watcher"; wait "$watcher" 2>/dev/null || true
  python3 -c "print($end - $start)"
}
local_s=$(run local 2)
slurm_s=$(run slurm 2)
burst_s=$(run slurm "$sets")
python3 - "$sets" "$size" "$local_s" "$slurm_s" "$burst_s" <<'PY'
import sys
sets, size = int(sys.argv[1]), sys.argv[2]
local, slurm, burst = map(float, sys.argv[3:6])
per = lambda s: s / sets * 2  # wall seconds per job, two at a time
print(f"{sets} sets at {size}, two running at a time:")
print(f"  local, 2 in flight:            {local:5.1f} s, {per(local):.2f} s per job")
print(f"  Slurm, 2 in flight:            {slurm:5.1f} s, {per(slurm):.2f} s per job, overhead {per(slurm) - per(local):+.2f} s")
print(f"  Slurm, all {sets} submitted at once: {burst:5.1f} s, {per(burst):.2f} s per job, overhead {per(burst) - per(local):+.2f} s")
PY
