#!/usr/bin/env bash
# Installs what the project needs on Debian 12 (only missing packages, as root or through sudo),
# then configures and builds. Idempotent and incremental: a second run only rebuilds what changed.
#   scripts/setup.sh [BUILD_DIR] [extra cmake -D options...]
set -euo pipefail
cd "$(dirname "$0")/.."

BUILD_DIR="${1:-build}"
shift || true

PACKAGES=(
  build-essential cmake ninja-build ccache pkg-config clang-format curl ca-certificates
  libeigen3-dev libopencv-dev libtbb-dev libceres-dev libsqlite3-dev sqlite3 libssl-dev
  libcpp-httplib-dev nlohmann-json3-dev libprotobuf-dev protobuf-compiler
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-protobuf python3-requests  # tests/python: a client from api/exosense.proto
  nginx-light  # deploy/nginx: the server behind a real nginx (tests/nginx)
  python3-open3d  # bench/odometry.sh's baseline (Open3D RGB-D odometry); /usr/bin/python3
  chromium  # tests/web: the web viewer in a real headless browser (/usr/bin/chromium)
)

missing=()
for pkg in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
if [ "${#missing[@]}" -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then SUDO="sudo"; else
      echo "setup: need root or sudo to install: ${missing[*]}" >&2; exit 1
    fi
  fi
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# The web viewer's test driver (playwright-core, pinned by clients/web/package-lock.json) from the
# npm registry, with the machine's Node.js (20 or later). The viewer itself needs no packages.
if ! command -v npm >/dev/null 2>&1; then
  echo "setup: need Node.js 20+ with npm for the web viewer's browser tests (tests/web)" >&2
  exit 1
fi
if [ ! -f clients/web/node_modules/.package-lock.json ] ||
   [ clients/web/package-lock.json -nt clients/web/node_modules/.package-lock.json ]; then
  echo "setup: npm ci (clients/web)"
  npm ci --prefix clients/web --no-audit --no-fund --loglevel=error
fi

if [ ! -f "$BUILD_DIR/build.ninja" ] || [ "$#" -gt 0 ]; then
  cmake -S . -B "$BUILD_DIR" -G Ninja "$@"
fi
# Two cores, 24 GiB: two compile jobs keep memory well below the limit.
ninja -C "$BUILD_DIR" -j "${EXO_JOBS:-2}"
