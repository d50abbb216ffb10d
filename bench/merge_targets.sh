#!/usr/bin/env bash
# Merge targets of issue 9, end to end through the CLI on simulated recordings of home-2floor:
#   two    route 0 (base, ground-truth poses) + route 1 (the pipeline's own odometry, so in its own
#          frame), 60 s each: ATE of route 1's keyframes in the map frame after the merge (target
#          <= 3 cm), terrain error of base, route 1 alone and merged (exosense eval terrain);
#   five   the base plus four more walks of the same 30 m of route 0 (odometry; other seeds and
#          speeds) merged one after another: version keyframe count (target: <= 1.2 x one session's) and store size
#          against the raw session data the store keeps;
#   large  two whole walks of route 0 mapped at 0.05 m keyframe spacing (about 1,000 keyframes
#          each): merge time (target <= 60 s on 2 cores);
#   reject every session of one home merged into the map of another (flat-small, lab-stairs,
#          home-2floor): refused every time (target).
# Usage: bench/merge_targets.sh [BUILD_DIR] [WORK_DIR] [PARTS]   (PARTS: "two five large reject")
# WORK_DIR keeps the simulations between runs (default: a temporary folder, removed at the end).
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
BIN="$BUILD/bin/exosense"
EVAL="$BUILD/bench/exo_merge_eval"
PARTS="${3:-two five large reject}"
if [ -n "${2:-}" ]; then
  W="$2"
  mkdir -p "$W"
else
  W="$(mktemp -d)"
  trap 'rm -rf "$W"' EXIT
fi
now() { date +%s.%N; }
elapsed() { awk "BEGIN {printf \"%.1f\", $(now) - $1}"; }
# sim NAME ARGS...: simulates into $W/NAME once.
sim() {
  local name="$1"
  shift
  [ -f "$W/$name/groundtruth.txt" ] || "$BIN" sim --out "$W/$name" --quiet "$@" > /dev/null
}
# A map version's keyframe count, read from the store's file.
keyframes() {
  python3 -c "import sqlite3, sys; c = sqlite3.connect('file:' + sys.argv[1] + '?mode=ro', uri=True)
print(c.execute('SELECT COUNT(*) FROM version_keyframes WHERE version_id = ?', (int(sys.argv[2]),)).fetchone()[0])" "$1" "$2"
}
json_field() { python3 -c "import json, sys; d = json.load(open(sys.argv[1])); print(eval(sys.argv[2], {}, {'d': d}))" "$1" "$2"; }
terrain() {  # terrain TAG DATASET DB VERSION SESSION: writes $W/terrain-TAG.json
  "$BIN" eval terrain --dataset "$2" --db "$3" --map home --version "$4" --session "$5" --json \
    > "$W/terrain-$1.json"
}

if [[ " $PARTS " == *" two "* ]]; then
  echo "== two routes of home-2floor, 60 s each"
  sim h0 --scene home-2floor --session 0 --duration 60
  sim h1 --scene home-2floor --session 1 --duration 60
  rm -f "$W/two.db" "$W/alone.db"
  "$BIN" map --dataset "$W/h0" --db "$W/two.db" --map home --poses groundtruth --quiet --json \
    > "$W/map0.json"
  "$BIN" map --dataset "$W/h1" --db "$W/alone.db" --map home --quiet --json > /dev/null
  cp "$W/alone.db" "$W/alone-base.db"
  start=$(now)
  "$BIN" merge --db "$W/two.db" --map home --dataset "$W/h1" --json --quiet > "$W/two.json"
  echo "map (odometry) + merge of route 1: $(elapsed "$start") s wall"
  json_field "$W/two.json" "'version %d, parents %s; %d of %d keyframes relocalised, %d fixes agree over %.1f m; %d kept, %d absorbed; rooms matched %d, added %d; %d terrain changes; merge %.2f s (relocalise %.2f, optimise %.2f, terrain %.2f)' % (d['version_id'], d['result']['parents'], d['result']['relocalised'], d['result']['incoming_keyframes'], d['result']['consensus']['fixes'], d['result']['consensus']['path_m'], d['result']['keyframes_kept'], d['result']['keyframes_absorbed'], d['result']['rooms_matched'], d['result']['rooms_added'], len(d['result']['terrain_changes']), sum(d['result']['timing_s'].values()), d['result']['timing_s']['relocalise'], d['result']['timing_s']['optimise'], d['result']['timing_s']['terrain'])"
  merged=$(json_field "$W/two.json" "d['version_id']")
  echo -n "route 1 keyframes in the map frame: "
  "$EVAL" --db "$W/two.db" --map home --version "$merged" --session 2 \
    --groundtruth "$W/h1/groundtruth.txt"
  echo -n "route 1 odometry alone (best yaw + translation fit): "
  "$EVAL" --db "$W/alone.db" --map home --version 1 --session 1 \
    --groundtruth "$W/h1/groundtruth.txt" --frame-session 1 --frame-groundtruth "$W/h1/groundtruth.txt"
  # The same with the base mapped from odometry too (the map frame: route 0's odometry frame,
  # fitted to its ground truth for the figures).
  rm -f "$W/odo.db"
  "$BIN" map --dataset "$W/h0" --db "$W/odo.db" --map home --quiet --json > /dev/null
  "$BIN" merge --db "$W/odo.db" --map home --dataset "$W/h1" --json --quiet > "$W/odo.json"
  odo_merged=$(json_field "$W/odo.json" "d['version_id']")
  echo -n "base from odometry: route 0 alone: "
  "$EVAL" --db "$W/odo.db" --map home --version 1 --session 1 \
    --groundtruth "$W/h0/groundtruth.txt" --frame-session 1 --frame-groundtruth "$W/h0/groundtruth.txt"
  echo -n "base from odometry: route 1 keyframes in the map frame: "
  "$EVAL" --db "$W/odo.db" --map home --version "$odo_merged" --session 2 \
    --groundtruth "$W/h1/groundtruth.txt" --frame-session 1 --frame-groundtruth "$W/h0/groundtruth.txt"
  terrain base "$W/h0" "$W/odo.db" 1 1
  terrain alone "$W/h1" "$W/alone.db" 1 1
  terrain merged "$W/h0" "$W/odo.db" "$odo_merged" 1
  # Per room (label and floor name one room of home-2floor): mean distance of mesh samples to
  # the true surface, all faces / near-horizontal faces, in cm; '-' where a map has no such room.
  python3 - "$W" << 'PY'
import json, sys
w = sys.argv[1]
runs = {t: json.load(open(f"{w}/terrain-{t}.json")) for t in ("base", "alone", "merged")}
rooms = {t: {(r["label"], r["floor"]): r for r in d["rooms"]} for t, d in runs.items()}
def cell(r):
    return "-" if r is None else "%.2f / %.2f" % (100 * r["all"]["mean_m"], 100 * r["horizontal"]["mean_m"])
print("terrain error per room (base from odometry), mean all faces / horizontal faces [cm]:")
print("  %-22s %-15s %-15s %-15s" % ("room", "route 0 alone", "route 1 alone", "merged"))
for key in sorted(set().union(*[set(r) for r in rooms.values()]), key=lambda k: (k[1], k[0])):
    print("  %-22s %-15s %-15s %-15s" % ("%s (floor %d)" % key, *[cell(rooms[t].get(key)) for t in ("base", "alone", "merged")]))
for t, d in runs.items():
    o = d["overall"]
    print("  overall %-8s all %.2f cm (p90 %.2f), horizontal %.2f cm, %d samples" % (t, 100 * o["all"]["mean_m"], 100 * o["all"]["p90_m"], 100 * o["horizontal"]["mean_m"], o["all"]["count"]))
PY
fi

if [[ " $PARTS " == *" five "* ]]; then
  echo "== five walks of home-2floor route 0, 60 s each, merged one after another"
  sim h0 --scene home-2floor --session 0 --duration 60
  rm -f "$W/five.db"
  "$BIN" map --dataset "$W/h0" --db "$W/five.db" --map home --poses groundtruth --quiet --json \
    > "$W/five0.json"
  one=$(keyframes "$W/five.db" 1)
  echo "walk 1: version 1, $one keyframes, store $(stat -c %s "$W/five.db") bytes"
  k=1
  # Other seeds and speeds over the same 30 m of the route (the base walks 60 s at 0.5 m/s).
  for run in "2 0.45 66.7" "3 0.55 54.5" "4 0.5 60" "5 0.6 50"; do
    set -- $run
    k=$((k + 1))
    sim "r$1" --scene home-2floor --session 0 --duration "$3" --seed "$1" --speed "$2" \
      --no-point-cloud
    before=$(stat -c %s "$W/five.db")
    "$BIN" map --dataset "$W/r$1" --db "$W/five.db" --map home --quiet --json > "$W/five$k.json"
    session=$(json_field "$W/five$k.json" "d['session_id']")
    committed=$(stat -c %s "$W/five.db")
    start=$(now)
    if "$BIN" merge --db "$W/five.db" --map home --session "$session" --json --quiet \
      > "$W/merge$k.json"; then
      version=$(json_field "$W/merge$k.json" "d['version_id']")
      after=$(stat -c %s "$W/five.db")
      echo "walk $k (seed $1, $2 m/s): session $session, version $version, $(keyframes "$W/five.db" "$version") keyframes ($(json_field "$W/merge$k.json" "'%d kept, %d absorbed' % (d['result']['keyframes_kept'], d['result']['keyframes_absorbed'])")), store +$((committed - before)) bytes session, +$((after - committed)) bytes merge, $(elapsed "$start") s"
    else
      echo "walk $k (seed $1, $2 m/s): merge refused: $(json_field "$W/merge$k.json" "d['error']")"
    fi
  done
  "$BIN" db stats --db "$W/five.db" --json > "$W/five-stats.json"
  json_field "$W/five-stats.json" "'store %d bytes; sessions (raw data kept) %d bytes; the rest %d bytes' % (d['file_bytes'], sum(s['bytes'] for s in d['sessions']), d['file_bytes'] - sum(s['bytes'] for s in d['sessions']))"
fi

if [[ " $PARTS " == *" large "* ]]; then
  echo "== two whole walks of home-2floor route 0 (seeds 1 and 3, 0.5 and 0.45 m/s) at 0.05 m keyframe spacing"
  sim f0 --scene home-2floor --session 0 --no-point-cloud
  sim f3 --scene home-2floor --session 0 --seed 3 --speed 0.45 --no-point-cloud
  rm -f "$W/large.db"
  for f in f0 f3; do
    "$BIN" map --dataset "$W/$f" --db "$W/large.db" --map home --poses groundtruth \
      --keyframe-distance 0.05 --quiet --json > "$W/large-$f.json"
  done
  echo "map: $(keyframes "$W/large.db" 1) keyframes (version 1); session 2: $(json_field "$W/large-f3.json" "d['keyframes']") keyframes"
  start=$(now)
  "$BIN" merge --db "$W/large.db" --map home --session 2 --base 1 --json --quiet > "$W/large.json"
  echo "merge: $(elapsed "$start") s wall (process, vocabulary load included)"
  json_field "$W/large.json" "'version %d: %d fixes agree of %d relocalised; %d kept, %d absorbed; merge %.1f s (relocalise %.1f, optimise %.1f, terrain %.1f)' % (d['version_id'], d['result']['consensus']['fixes'], d['result']['relocalised'], d['result']['keyframes_kept'], d['result']['keyframes_absorbed'], sum(d['result']['timing_s'].values()), d['result']['timing_s']['relocalise'], d['result']['timing_s']['optimise'], d['result']['timing_s']['terrain'])"
fi

if [[ " $PARTS " == *" reject "* ]]; then
  echo "== sessions of another home"
  homes="flat-small lab-stairs home-2floor"
  for scene in $homes; do
    sim "x-$scene" --scene "$scene" --duration 20 --no-point-cloud
    sim "y-$scene" --scene "$scene" --duration 20 --seed 7 --speed 0.45 --no-point-cloud
  done
  refused=0
  total=0
  for base in $homes; do
    rm -f "$W/reject-base.db"
    "$BIN" map --dataset "$W/x-$base" --db "$W/reject-base.db" --map home --poses groundtruth --quiet
    for other in $homes; do
      [ "$base" = "$other" ] && continue
      for walk in x y; do
        cp "$W/reject-base.db" "$W/reject.db"
        "$BIN" map --dataset "$W/$walk-$other" --db "$W/reject.db" --map home --quiet
        total=$((total + 1))
        if "$BIN" merge --db "$W/reject.db" --map home --session 2 --json --quiet \
          > "$W/reject.json" 2> /dev/null; then
          echo "  $walk-$other into $base: MERGED (wrong)"
        else
          refused=$((refused + 1))
          echo "  $walk-$other into $base: refused: $(json_field "$W/reject.json" "d['error']")"
        fi
      done
    done
  done
  echo "refused $refused of $total"
fi
