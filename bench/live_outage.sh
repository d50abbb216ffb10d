#!/usr/bin/env bash
# Issue 24's streaming target: `exosense run --server` on a simulated walk while the server is
# killed (SIGKILL) for OUTAGE seconds mid-walk and started again on the same store and port.
# Prints what was made and what the server's store holds: every keyframe must land, in order, and
# the version must commit; and the largest gap in the pose stream.
# Usage: [SCENE=home-2floor] [DURATION=120] [OUTAGE=20] [AT=30] bench/live_outage.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
EXO="$BUILD/bin/exosense"
SCENE="${SCENE:-home-2floor}" DURATION="${DURATION:-120}" OUTAGE="${OUTAGE:-20}" AT="${AT:-30}"
WORK="$(mktemp -d)"
SERVER=""
trap '[ -n "$SERVER" ] && kill "$SERVER" 2>/dev/null; rm -rf "$WORK"' EXIT

"$EXO" sim --scene "$SCENE" --duration "$DURATION" --out "$WORK/seq" --no-point-cloud --quiet
TOKEN=$("$EXO" token create --db "$WORK/server.db" --kind device --map home --name unit | tail -1)
serve() {  # PORT
  "$EXO" serve --db "$WORK/server.db" --port "$1" --port-file "$WORK/port" > "$WORK/serve.log" 2>&1 &
  SERVER=$!
  for _ in $(seq 100); do [ -s "$WORK/port" ] && break; sleep 0.1; done
}
serve 0
PORT=$(cat "$WORK/port")
"$EXO" run --dataset "$WORK/seq" --server "http://127.0.0.1:$PORT" --token "$TOKEN" --map home \
  --rate 1 --queue "$WORK/queue" --pose-out "$WORK/poses.txt" --json --quiet > "$WORK/run.json" &
RUN=$!
sleep "$AT"
kill -9 "$SERVER"; wait "$SERVER" 2>/dev/null || true
echo "server killed at ${AT} s; away for ${OUTAGE} s"
sleep "$OUTAGE"
rm -f "$WORK/port"
serve "$PORT"
echo "server back on port $PORT"
wait "$RUN"
kill "$SERVER"; wait "$SERVER" 2>/dev/null || true; SERVER=""
/usr/bin/python3 - "$WORK" <<'PY'
import json, sqlite3, sys
work = sys.argv[1]
r = json.load(open(f"{work}/run.json"))
db = sqlite3.connect(f"{work}/server.db")
session = r["session_id"]
seqs = [row[0] for row in db.execute("SELECT seq FROM keyframes WHERE session_id = ? ORDER BY seq", (session,))]
state = db.execute("SELECT state FROM sessions WHERE id = ?", (session,)).fetchone()
times = [float(l.split()[0]) for l in open(f"{work}/poses.txt") if not l.startswith("#")]
gap = max(b - a for a, b in zip(times, times[1:]))
print("made %d keyframes; the server holds %d (seq 0..%d in order: %s), session %s, version %s; "
      "%d client retries; %d frames dropped; largest pose gap %.3f s over %d poses" % (
          r["keyframes"], len(seqs), len(seqs) - 1, seqs == list(range(len(seqs))),
          state[0] if state else "missing", r["version_id"], r["retries"], r["frames_dropped"],
          gap, len(times)))
PY
