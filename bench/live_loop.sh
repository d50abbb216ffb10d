#!/usr/bin/env bash
# Live loop benchmarks of issue 24 (`exosense run`), through the CLI; record the output in
# BENCHMARKS.md "The live loop (issue 24)".
#   1. The default rig (3 fisheye + IMU + 2 RGB-D) on a simulated walk (SCENE, DURATION): the
#      batch `exosense map` beside `exosense run --rate max` (same map: keyframes and pose ATE),
#      then `run --rate 1`: CPU, dropped frames, pose latency, terrain window rate and age.
#   2. The RGB-D + IMU rig (odometry on the two RGB-D cameras and the IMU): --rate max and 1.
# Each line gives the hypervisor's steal over the run (/proc/stat) beside the figures.
# Usage: [SCENE=home-2floor] [DURATION=120] [KEEP=1] bench/live_loop.sh [BUILD_DIR]  (~15 min)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
EXO="$BUILD/bin/exosense"
SCENE="${SCENE:-home-2floor}"
DURATION="${DURATION:-120}"
[ -x "$EXO" ] || { echo "live_loop.sh: $EXO missing; build exosense" >&2; exit 1; }
WORK="$(mktemp -d)"
if [ "${KEEP:-0}" = 1 ]; then trap 'echo "work directory: $WORK"' EXIT; else trap 'rm -rf "$WORK"' EXIT; fi

steal() { awk '/^cpu /{print $9, $2+$3+$4+$5+$6+$7+$8+$9}' /proc/stat; }
# A command's wall time, the steal over it, and its output file.  timed NAME CMD...
timed() {
  local name="$1"; shift
  local before after
  before="$(steal)"
  /usr/bin/time -f "%e %P" -o "$WORK/$name.time" "$@" > "$WORK/$name.json"
  after="$(steal)"
  /usr/bin/python3 -c 'import sys; b=list(map(int,sys.argv[1:3])); a=list(map(int,sys.argv[3:5]));
print("%.2f" % (100.0*(a[0]-b[0])/max(1,a[1]-b[1])))' $before $after > "$WORK/$name.steal"
}

echo "== simulate $SCENE ${DURATION}s, default rig =="
"$EXO" sim --scene "$SCENE" --duration "$DURATION" --out "$WORK/seq" --no-point-cloud --quiet \
  --json > "$WORK/sim.json"
GT="$WORK/seq/groundtruth.txt"

report() {  # NAME
  /usr/bin/python3 - "$WORK" "$1" <<'PY'
import json, sys
work, name = sys.argv[1], sys.argv[2]
r = json.load(open(f"{work}/{name}.json"))
ev = json.load(open(f"{work}/{name}.eval.json"))
wall, cpu = open(f"{work}/{name}.time").read().split()
steal = open(f"{work}/{name}.steal").read().strip()
lat, win = r["pose_latency_ms"], r["window"]
print("%-16s %5.1f s data in %6.1f s wall: %.2fx real time | CPU %s of one core (%.0f%% of the "
      "cores) | %d frame sets, %d frames dropped, %d depth dropped, %d keyframes (+%d deferred) "
      "| pose latency p50 %.1f / p99 %.1f / max %.1f ms | window %.1f Hz, period p99 %.0f ms, age "
      "p50 %.0f / p99 %.0f ms | pose ATE %.4f m | steal %s%%" % (
          name, r["sequence_s"], r["wall_s"], r["realtime_factor"], cpu,
          r["cpu_percent_of_cores"], r["frame_sets"], r["frames_dropped"], r["depth_dropped"],
          r["keyframes"], r["keyframes_deferred"], lat["p50"], lat["p99"], lat["max"], win["hz"],
          win["period_p99_ms"], win["age_p50_ms"], win["age_p99_ms"], ev["ate"]["rmse_m"], steal))
PY
}

run() {  # NAME RATE [extra flags]
  local name="$1" rate="$2"; shift 2
  timed "$name" "$EXO" run --dataset "$WORK/seq" --db "$WORK/$name.db" --map home --rate "$rate" \
    --pose-out "$WORK/$name.poses.txt" --json --quiet "$@"
  "$EXO" eval odometry --gt "$GT" --est "$WORK/$name.poses.txt" --json > "$WORK/$name.eval.json"
  report "$name"
}

echo "== default rig: batch map, then the live loop =="
timed batch "$EXO" map --dataset "$WORK/seq" --db "$WORK/batch.db" --map home --json --quiet
/usr/bin/python3 - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
r = json.load(open(f"{work}/batch.json"))
wall, cpu = open(f"{work}/batch.time").read().split()
print("%-16s %d keyframes, %d rooms in %s s wall, CPU %s of one core | steal %s%%" % (
    "batch map", r["keyframes"], r["rooms"], wall, cpu,
    open(f"{work}/batch.steal").read().strip()))
PY
run live-max max
/usr/bin/python3 - "$WORK" <<'PY'
import json, sys
work = sys.argv[1]
b, l = json.load(open(f"{work}/batch.json")), json.load(open(f"{work}/live-max.json"))
same = b["keyframe_frames"] == l["keyframe_frames"]
print("live-max vs batch: %d vs %d keyframes (%s); wall %.1f s vs %s s" % (
    l["keyframes"], b["keyframes"], "the same frames" if same else "DIFFERENT frames", l["wall_s"],
    open(f"{work}/batch.time").read().split()[0]))
PY
run live-1 1
echo "== RGB-D + IMU rig =="
run rgbd-max max --cameras rgbd_d435i,rgbd_d455
run rgbd-1 1 --cameras rgbd_d435i,rgbd_d455
