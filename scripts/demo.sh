#!/usr/bin/env bash
# The demo: set up and build, map a dataset (default: 7-Scenes RedKitchen from ../shared/data)
# into a fresh map store with the poses of the pipeline's own odometry (RGB-D only here), and serve
# it on localhost.
#   scripts/demo.sh [DATASET_DIR]      (PORT=8080 by default)
set -euo pipefail
cd "$(dirname "$0")/.."

DATASET="${1:-../shared/data/7scenes-redkitchen}"
PORT="${PORT:-8080}"
DEPTH_FACTOR="${DEPTH_FACTOR:-1000}"   # 7-Scenes depth is in millimetres; TUM uses 5000.

if [ ! -d "$DATASET" ]; then
  cat >&2 <<MSG
demo: dataset folder '$DATASET' not found.
The demo needs an RGB-D sequence: the 7-Scenes RedKitchen copy in
../shared/data/7scenes-redkitchen (beside the project root), or any TUM RGB-D folder
(rgb.txt, depth.txt, groundtruth.txt) given as the first argument, with DEPTH_FACTOR=5000.
MSG
  exit 1
fi

scripts/setup.sh build
mkdir -p build/demo
DB=build/demo/exosense.db
rm -f "$DB" "$DB-wal" "$DB-shm"   # A fresh store each run: the demo is repeatable.
build/bin/exosense map --dataset "$DATASET" --db "$DB" --map demo-home --poses odometry \
  --depth-factor "$DEPTH_FACTOR"
# Who may call the server: a clinician reads the home, the unit relocalises and uploads.
CLINICIAN=$(build/bin/exosense token create --db "$DB" --kind clinician --map demo-home \
  --name demo-clinician | tail -1)
DEVICE=$(build/bin/exosense token create --db "$DB" --kind device --map demo-home \
  --name demo-unit | tail -1)
echo
echo "Tokens (shown once; the store keeps their hashes):"
echo "  clinician: $CLINICIAN"
echo "  device:    $DEVICE"
echo "  web viewer: http://127.0.0.1:$PORT/ui/ (paste the clinician token)"
echo "  curl -H \"Authorization: Bearer $CLINICIAN\" http://127.0.0.1:$PORT/v1/maps"
echo "  build/bin/exosense relocalize --server http://127.0.0.1:$PORT --token $DEVICE \\"
echo "    --map demo-home --dataset $DATASET --depth-factor $DEPTH_FACTOR --frames 900:1000 --every 10"
exec build/bin/exosense serve --db "$DB" --port "$PORT"
