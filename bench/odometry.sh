#!/usr/bin/env bash
# Odometry benchmarks of issue 5 (paper Exp A and B), through the CLI; record the output in
# BENCHMARKS.md "Odometry (issue 5)".
#   1. Exp B: simulated walks with the default rig (3 fisheye + IMU + 2 RGB-D): flat-small 20 s
#      and home-2floor 120 s: RPE at 1 m / 5 m, ATE, speed, CPU over time.
#   2. Exp A (Table I): one simulated route (home-2floor, 60 s) with wide3, wide2, narrow3,
#      narrow2 (global-shutter cameras + IMU).
#   3. 7-Scenes RedKitchen, RGB-D only at 15 Hz (every 2nd frame): ours, and with OPEN3D=1 also
#      Open3D's RGB-D odometry on the same frames (bench/open3d_rgbd_odometry.py, ~4 min).
# Usage: [OPEN3D=1] [KEEP=1] bench/odometry.sh [BUILD_DIR]     (~10 min, +4 with OPEN3D=1)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
EXO="$BUILD/bin/exosense"
[ -x "$EXO" ] || { echo "odometry.sh: $EXO missing; build exosense" >&2; exit 1; }
WORK="$(mktemp -d)"
if [ "${KEEP:-0}" = 1 ]; then trap 'echo "work directory: $WORK"' EXIT; else trap 'rm -rf "$WORK"' EXIT; fi

# One line per run from `exosense odometry --json` (and the sim's path length).
summary() {
  /usr/bin/python3 - "$1" "$2" <<'EOF'
import json, sys
r = json.load(open(sys.argv[2]))
def rpe(key):
    return ("%.4f m %.2f deg" % (r[key]["translation_rmse_m"], r[key]["rotation_rmse_deg"])
            if key in r else "n/a")
print("%-26s RPE@1m %-20s RPE@5m %-20s ATE %.4f m | %d frames, %d keyframes, %d degraded | "
      "%.1f s data: %.2fx real time end to end (%.1f s wall, %.1f s CPU), %.2fx processing "
      "(track %.1f s + estimate %.1f s)" % (
          sys.argv[1], rpe("rpe_1m"), rpe("rpe_5m"), r.get("ate_rmse_m", float("nan")),
          r["frames"], r["keyframes"], r["degraded_frames"], r["sequence_s"],
          r["realtime_factor"], r["wall_s"], r["cpu_s"], r["processing_realtime_factor"],
          r["track_s"], r["estimate_s"]))
EOF
}

simulate() {  # NAME SCENE DURATION RIG
  "$EXO" sim --scene "$2" --duration "$3" --rig "$4" --out "$WORK/$1" --no-point-cloud --quiet \
    --json > "$WORK/$1.sim.json"
}

echo "== Exp B: default rig, walking =="
for run in "flat-small 20" "home-2floor 120"; do
  set -- $run
  simulate "$1" "$1" "$2" default
  "$EXO" odometry --dataset "$WORK/$1" --out "$WORK/$1.traj.txt" --json --quiet \
    > "$WORK/$1.odo.json"
  summary "$1 ${2}s default" "$WORK/$1.odo.json"
done
/usr/bin/python3 - "$WORK/home-2floor.odo.json" <<'EOF'
import json, sys
cpu = json.load(open(sys.argv[1])).get("cpu_percent", [])
if cpu:
    values = [c for _, c in cpu]
    print("home-2floor CPU per second of data [%% of one core]: mean %.0f, max %.0f, min %.0f" %
          (sum(values) / len(values), max(values), min(values)))
EOF

echo "== Exp A: camera study (home-2floor 60 s, cameras + IMU) =="
for rig in wide3 wide2 narrow3 narrow2; do
  simulate "study-$rig" home-2floor 60 "$rig"
  "$EXO" odometry --dataset "$WORK/study-$rig" --out "$WORK/study-$rig.traj.txt" --json --quiet \
    > "$WORK/study-$rig.odo.json"
  summary "camera study $rig" "$WORK/study-$rig.odo.json"
done

echo "== 7-Scenes RedKitchen, RGB-D only, 15 Hz =="
KITCHEN=../shared/data/7scenes-redkitchen
"$EXO" odometry --dataset "$KITCHEN" --depth-factor 1000 --every 2 --out "$WORK/kitchen.traj.txt" \
  --json --quiet > "$WORK/kitchen.odo.json"
summary "redkitchen ours" "$WORK/kitchen.odo.json"
if [ "${OPEN3D:-0}" = 1 ]; then
  bench/open3d_rgbd_odometry.py "$KITCHEN" "$WORK/kitchen.o3d.txt" --every 2 --depth-factor 1000 \
    --json > "$WORK/kitchen.o3d.json"
  "$EXO" eval odometry --gt "$KITCHEN/groundtruth.txt" --est "$WORK/kitchen.o3d.txt" --json \
    > "$WORK/kitchen.o3d.eval.json"
  /usr/bin/python3 - "$WORK/kitchen.o3d.json" "$WORK/kitchen.o3d.eval.json" <<'EOF'
import json, sys
run, ev = json.load(open(sys.argv[1])), json.load(open(sys.argv[2]))
rpe = {int(r["delta_m"]): r for r in ev["rpe"] if r["mode"] == "distance"}
print("%-26s RPE@1m %.4f m %.2f deg   RPE@5m %.4f m %.2f deg   ATE %.4f m | %d frames, %d failed |"
      " %.2fx processing (compute_rgbd_odometry %.1f s)" % (
          "redkitchen open3d " + run["open3d"], rpe[1]["translation"]["rmse_m"],
          rpe[1]["rotation"]["rmse_deg"], rpe[5]["translation"]["rmse_m"],
          rpe[5]["rotation"]["rmse_deg"], ev["ate"]["rmse_m"], run["frames"], run["failures"],
          run["processing_realtime_factor"], run["compute_s"]))
EOF
fi
