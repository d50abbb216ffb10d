#!/usr/bin/env bash
# Live loop benchmarks of issue 24 (`exosense run`), through the CLI; record the output in
# BENCHMARKS.md "The live loop (issue 24)".
#   1. The default rig (3 fisheye + IMU + 2 RGB-D) on a simulated walk (SCENE, DURATION): the
#      batch `exosense map` beside `exosense run --rate max` (same map: keyframes and pose ATE),
#      then `run --rate 1`: CPU, dropped frames, pose latency, terrain window rate and age.
#   2. The RGB-D + IMU rig (odometry on the two RGB-D cameras and the IMU): --rate max and 1.
# Each line gives the hypervisor's steal over the run (/proc/stat) beside the figures.
#   3. Localisation while walking: session 1 at --rate 1 with --localize against session 0's map
#      (made from ground truth, so that fixes are scored in the truth's frame).
# Usage: [SCENE=home-2floor] [DURATION=120] [SKIP_DEFAULT=1] [KEEP=1] bench/live_loop.sh [BUILD_DIR]
#        (~20 min; SKIP_DEFAULT=1 leaves out part 1)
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
      "cores, %.0f%% without the replay's decoding) | %d frame sets, %d frames dropped, %d depth dropped, %d keyframes (+%d deferred) "
      "| pose latency p50 %.1f / p99 %.1f / max %.1f ms | window %.1f Hz, period p99 %.0f ms, age "
      "p50 %.0f / p99 %.0f ms | pose ATE %.4f m | steal %s%%" % (
          name, r["sequence_s"], r["wall_s"], r["realtime_factor"], cpu,
          r["cpu_percent_of_cores"], r["cpu_percent_of_cores_without_decoding"], r["frame_sets"], r["frames_dropped"], r["depth_dropped"],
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

if [ "${SKIP_DEFAULT:-0}" != 1 ]; then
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
fi
echo "== RGB-D + IMU rig =="
run rgbd-max max --cameras rgbd_d435i,rgbd_d455
run rgbd-1 1 --cameras rgbd_d435i,rgbd_d455

echo "== localisation while walking: session 1 against session 0's map (made from ground truth) =="
"$EXO" sim --scene "$SCENE" --session 1 --duration "$DURATION" --out "$WORK/seq1" --no-point-cloud \
  --quiet --json > "$WORK/sim1.json"
"$EXO" map --dataset "$WORK/seq" --db "$WORK/prior.db" --map home --poses groundtruth --json --quiet \
  > "$WORK/prior.json"
timed localize "$EXO" run --dataset "$WORK/seq1" --db "$WORK/unit.db" --map home --rate 1 --localize \
  --localize-db "$WORK/prior.db" --map-pose-out "$WORK/localize.map.txt" \
  --fixes "$WORK/localize.fixes.txt" --pose-out "$WORK/localize.poses.txt" --json --quiet
/usr/bin/python3 - "$WORK" <<'PY'
import bisect, json, math, sys
work = sys.argv[1]
def tum(path):
    rows = []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        v = list(map(float, line.split()))
        rows.append((v[0], v[1:4], v[4:8]))
    return rows
def at(traj, t):
    ts = [r[0] for r in traj]
    i = min(max(bisect.bisect_left(ts, t), 1), len(ts) - 1)
    a, b = traj[i - 1], traj[i]
    w = 0.0 if b[0] == a[0] else (t - a[0]) / (b[0] - a[0])
    return [a[1][k] + w * (b[1][k] - a[1][k]) for k in range(3)], (a[2] if w < 0.5 else b[2])
def dist(p, q):
    return math.sqrt(sum((p[k] - q[k]) ** 2 for k in range(3)))
def angle_deg(q1, q2):
    d = abs(sum(q1[k] * q2[k] for k in range(4)))
    return math.degrees(2 * math.acos(min(1.0, d)))
gt1, gt0 = tum(f"{work}/seq1/groundtruth.txt"), tum(f"{work}/seq/groundtruth.txt")
prior = json.load(open(f"{work}/prior.json"))
frames0 = [float(l.split()[0]) for l in open(f"{work}/seq/rgbd_d435i/frames.txt") if l[0] != "#"]
keyframes = [at(gt0, frames0[i])[0] for i in prior["keyframe_frames"]]
mapped = lambda p: any(dist(p, k) <= 1.0 for k in keyframes)
fixes = tum(f"{work}/localize.fixes.txt")
wrong = 0
fixes_mapped = 0
for t, p, q in fixes:
    g, gq = at(gt1, t)
    wrong += dist(p, g) > 0.25 or angle_deg(q, gq) > 5.0
    fixes_mapped += mapped(g)
walked = walked_mapped = 0.0
for a, b in zip(gt1, gt1[1:]):
    step = dist(a[1], b[1])
    walked += step
    walked_mapped += step if mapped(b[1]) else 0.0
fused = tum(f"{work}/localize.map.txt")
errors = [dist(p, at(gt1, t)[0]) for t, p, _ in fused]
rmse = math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else float("nan")
r = json.load(open(f"{work}/localize.json"))
l = r["localisation"]
print("live localisation: %d queries (%d replaced, %d errors), %d fixes offered, %d accepted: one "
      "per %.2f m walked in mapped areas (%.1f of %.1f m), %d wrong (> 25 cm or 5 deg), fused RMSE "
      "%.3f m over %d poses; round trip p50 %.0f / p99 %.0f ms; pose latency p50 %.1f / p99 %.1f ms"
      " | steal %s%%" % (
          l["queries"], l["replaced"], l["errors"], l["fixes_offered"], l["fixes_accepted"],
          walked_mapped / max(1, fixes_mapped), walked_mapped, walked, wrong, rmse, len(fused),
          l["round_trip_ms"]["p50"], l["round_trip_ms"]["p99"], r["pose_latency_ms"]["p50"],
          r["pose_latency_ms"]["p99"], open(f"{work}/localize.steal").read().strip()))
PY
