#!/usr/bin/env bash
# The demo: the whole product on a simulated two-floor home.
#   1. simulate two walks through home-2floor (sessions 0 and 1: other routes, same home);
#   2. map the first with the pipeline's own visual-inertial odometry into the server's store;
#   3. serve it, with tokens for the unit (device), a clinician and an admin;
#   4. the unit walks the second route: `exosense run` replays it in real time through the onboard
#      loop, streams it to the server as it goes and localises in the home's map while walking;
#   5. merge the uploaded session into the home's map (a server job);
#   6. relocalise frames of the second walk over HTTP ("where am I?"), scored against the truth;
#   7. print the clinician's web viewer link, and keep serving until Ctrl-C.
#   scripts/demo.sh            (PORT=8080, DURATION=60 seconds per walk; about 7 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."

PORT="${PORT:-8080}"
DURATION="${DURATION:-60}"
EXO=build/bin/exosense
W=build/demo

scripts/setup.sh build
rm -rf "$W"   # A fresh home each run: the demo is repeatable.
mkdir -p "$W"
step() { printf '\n== %s\n' "$*"; }
field() { python3 -c "import json, sys; print(json.load(open(sys.argv[1]))$2)" "$1"; }

step "1/7 simulating two ${DURATION} s walks through home-2floor (default rig: 3 fisheye cameras, 2 RGB-D, IMU)"
for session in 0 1; do
  "$EXO" sim --scene home-2floor --session "$session" --duration "$DURATION" \
    --out "$W/walk$session" --no-point-cloud --json > "$W/walk$session.json"
  echo "walk $session: $(field "$W/walk$session.json" '["path_length_m"]') m"
done

step "2/7 mapping walk 0 with the pipeline's own odometry into the server's store"
"$EXO" map --dataset "$W/walk0" --db "$W/server.db" --map home --poses odometry --json \
  > "$W/map0.json"
MAP_ID=$(field "$W/map0.json" '["map_id"]')
echo "home: $(field "$W/map0.json" '["keyframes"]') keyframes, $(field "$W/map0.json" '["rooms"]') rooms"

step "3/7 serving $W/server.db on http://127.0.0.1:$PORT/"
token() { "$EXO" token create --db "$W/server.db" "$@" | tail -1; }
DEVICE=$(token --kind device --map home --name demo-unit)
CLINICIAN=$(token --kind clinician --map home --name demo-clinician)
ADMIN=$(token --kind admin --name demo-admin)
"$EXO" serve --db "$W/server.db" --port "$PORT" --port-file "$W/port" > "$W/serve.log" 2>&1 &
SERVER=$!
trap 'kill "$SERVER" 2>/dev/null || true' EXIT
for _ in $(seq 100); do
  [ -s "$W/port" ] && break
  kill -0 "$SERVER" 2>/dev/null || { cat "$W/serve.log" >&2; exit 1; }
  sleep 0.1
done
URL="http://127.0.0.1:$(cat "$W/port")"
curl -fsS "$URL/healthz" > /dev/null

step "4/7 the unit walks route 1: the onboard loop in real time, streaming to the server and localising"
"$EXO" run --dataset "$W/walk1" --server "$URL" --token "$DEVICE" --map home --rate 1 \
  --queue "$W/unit-queue" --localize --pose-out "$W/unit-poses.txt" \
  --map-pose-out "$W/unit-map-poses.txt" --terrain-out "$W/unit-terrain" --json --quiet \
  > "$W/run.json"
SESSION=$(field "$W/run.json" '["session_id"]')
echo "streamed as session $SESSION (version $(field "$W/run.json" '["version_id"]')):" \
  "$(field "$W/run.json" '["keyframes"]') keyframes, $(field "$W/run.json" '["frames_dropped"]')" \
  "frames dropped; pose latency p50 $(field "$W/run.json" '["pose_latency_ms"]["p50"]') ms;" \
  "terrain window $(field "$W/run.json" '["window"]["hz"]') Hz;" \
  "$(field "$W/run.json" '["localisation"]["fixes_accepted"]') fixes in the home's map while walking"

step "5/7 merging session $SESSION into the home's map (POST /v1/maps/$MAP_ID/merges)"
curl -fsS -X POST -H "Authorization: Bearer $ADMIN" -H "Content-Type: application/json" \
  -d "{\"session_id\": $SESSION}" "$URL/v1/maps/$MAP_ID/merges" > "$W/job.json"
JOB=$(field "$W/job.json" '["id"]')
for _ in $(seq 600); do
  curl -fsS -H "Authorization: Bearer $ADMIN" -H "Accept: application/json" "$URL/v1/jobs/$JOB" \
    > "$W/job.json"
  STATE=$(field "$W/job.json" '["state"]')
  [ "$STATE" = succeeded ] || [ "$STATE" = failed ] && break
  sleep 1
done
if [ "$STATE" = succeeded ]; then
  echo "merged: version $(field "$W/job.json" '["result_version_id"]')"
else
  echo "merge $STATE: $(field "$W/job.json" '["error"]')" >&2
fi

step "6/7 relocalising every 30th frame of walk 1 over HTTP"
"$EXO" relocalize --server "$URL" --token "$DEVICE" --map home --dataset "$W/walk1" --every 30 \
  --send-depth 2 --json --quiet > "$W/relocalize.json"
echo "$(field "$W/relocalize.json" '["summary"]["localised"]') of" \
  "$(field "$W/relocalize.json" '["summary"]["queried"]') frames localised; median round trip" \
  "$(field "$W/relocalize.json" '["summary"]["median_ms"]') ms"
# The map's frame is walk 0's odometry frame, not the simulator's: the store's keyframes are
# aligned to walk 0's ground truth first (truth_alignment.h), so these errors are real.
"$EXO" relocalize --db "$W/server.db" --map home --dataset "$W/walk1" --every 30 --json --quiet \
  > "$W/relocalize-scored.json"
echo "scored against the simulator's truth: $(field "$W/relocalize-scored.json" \
  '["summary"].get("within_5cm_3deg", "n/a")') within 5 cm / 3 deg," \
  "$(field "$W/relocalize-scored.json" '["summary"].get("wrong_over_25cm_5deg", "n/a")') wrong," \
  "median error $(field "$W/relocalize-scored.json" '["summary"].get("median_error_m", "n/a")') m"

step "7/7 ready"
cat <<MSG
Clinician's web viewer (the link logs in; the token leaves the address bar at once):
  $URL/ui/#token=$CLINICIAN
Tokens (shown once; the store keeps their hashes):
  device:    $DEVICE
  clinician: $CLINICIAN
  admin:     $ADMIN
  curl -H "Authorization: Bearer $CLINICIAN" $URL/v1/maps
Serving until Ctrl-C (log: $W/serve.log).
MSG
wait "$SERVER"
