#!/usr/bin/env bash
# Map store target of issue 4: storage per metre walked <= 0.3 MB/m, on a simulated session run
# through the real pipeline:
#   exosense sim --scene flat-small --duration 20      (thigh-mounted rig, D435i RGB-D at 15 Hz)
#   exosense map  (defaults: keyframe every 0.3 m or 15 deg, JPEG 90, 16-bit PNG level 3)
#   exosense db stats --json                            (the store's bytes and walked metres)
# then the same with other `exosense map` flags, and exo_store_whatif for what the flags cannot
# change (keyframe rule on heading only, PNG level, depth resolution/quantisation), which emulates
# the mapper with the pipeline's own encoders and checks itself against the default store.
#
# Usage: bench/store_size.sh [BUILD_DIR]        (default: build; needs exosense and exo_store_whatif)
#   SEQ=DIR   reuse a simulated sequence instead of simulating one (e.g. a previous run's KEEP dir)
#   KEEP=1    keep the work directory (printed at the end)
set -euo pipefail
cd "$(dirname "$0")/.."
BUILD="${1:-build}"
EXO="$BUILD/bin/exosense"
WHATIF="$BUILD/bench/exo_store_whatif"
for bin in "$EXO" "$WHATIF"; do
  [ -x "$bin" ] || { echo "store_size: $bin missing; build exosense and exo_store_whatif" >&2; exit 1; }
done
"$EXO" db stats --help > /dev/null 2>&1 ||
  { echo "store_size: this exosense has no 'db stats'" >&2; exit 1; }

WORK="$(mktemp -d)"
if [ "${KEEP:-0}" = 1 ]; then trap 'echo "work directory: $WORK"' EXIT; else trap 'rm -rf "$WORK"' EXIT; fi
SEQ="${SEQ:-}"
if [ -z "$SEQ" ]; then
  SEQ="$WORK/seq"
  "$EXO" sim --scene flat-small --duration 20 --out "$SEQ" --quiet --json > "$WORK/sim.json"
  printf 'simulated flat-small 20 s: body path %.2f m (3D, from exosense sim)\n' \
    "$(grep '"path_length_m"' "$WORK/sim.json" | tr -dc '0-9.')"
fi

# First value of a key in `exosense db stats --json` (maps come before sessions and tables; one map).
field() { grep -m1 "\"$1\":" "$2" | sed 's/.*: *//; s/,$//'; }

printf '\n%-62s %4s %7s %9s %7s\n' "exosense map flags" "kf" "MB" "walked m" "MB/m"
run=0
for flags in "" "--keyframe-turn rotation" "--depth-step 1" "--keyframe-distance 0.5" \
             "--jpeg-quality 90 --depth-resolution full --depth-step 0 --keyframe-turn rotation"; do
  run=$((run + 1))
  db="$WORK/run$run.db"
  # shellcheck disable=SC2086  # $flags is a list of flags.
  # Ground-truth poses: the keyframes exo_store_whatif emulates (odometry would move them a bit).
  "$EXO" map --dataset "$SEQ" --db "$db" --map flat-small --poses groundtruth --quiet $flags \
    > /dev/null
  "$EXO" db stats --db "$db" --json > "$WORK/run$run.json"
  printf '%-62s %4s %7.2f %9.2f %7.3f\n' "${flags:-(defaults)}" \
    "$(field keyframes "$WORK/run$run.json")" \
    "$(awk "BEGIN {print $(field bytes "$WORK/run$run.json") / 1e6}")" \
    "$(field walked_m "$WORK/run$run.json")" \
    "$(awk "BEGIN {print $(field bytes_per_m "$WORK/run$run.json") / 1e6}")"
done
echo "(walked m = the store's Stats(): path through the keyframes' poses; target <= 0.3 MB/m)"

echo
"$WHATIF" --dataset "$SEQ" --db "$WORK/run1.db"
echo "(MB/m per ground-truth horizontal metre; 'check' compares the emulation with run 1's store)"
