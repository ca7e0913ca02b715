#!/usr/bin/env bash
# One entry point for a fresh Debian 12 machine (run as root):
#   scripts/setup.sh run    install what is missing, build, plan the embedded DWR example,
#                           then start hatpd on 127.0.0.1:8080 with the example sessions
#   scripts/setup.sh test   install what is missing, build, run the whole test suite
#   scripts/setup.sh build  install and build only
#   scripts/setup.sh bench  install, build (Release) and run the benchmarks
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}

PACKAGES=(
  build-essential cmake pkg-config git
  libgtest-dev libgmock-dev libbenchmark-dev
  nlohmann-json3-dev libcli11-dev libspdlog-dev libfmt-dev
  libboost-dev libsqlite3-dev libpq-dev postgresql libvalijson-dev libjemalloc-dev rapidjson-dev
  python3 curl wrk
  libeigen3-dev libbullet-dev libompl-dev liboctomap-dev liburdfdom-dev
  libboost-serialization-dev libboost-filesystem-dev libboost-system-dev
  cyclonedds-dev cyclonedds-tools iproute2 openssl
  chromium
)
# Node.js 20 (clients/js and the browser test); machines of this kind ship it, Debian 12's
# own nodejs/npm are the fallback.
command -v node >/dev/null 2>&1 || PACKAGES+=(nodejs npm)

install_packages() {
  local missing=()
  for p in "${PACKAGES[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
      missing+=("$p")
    fi
  done
  if [ ${#missing[@]} -gt 0 ]; then
    echo "setup: installing ${missing[*]}"
    local sudo=""
    [ "$(id -u)" -ne 0 ] && sudo="sudo"
    $sudo apt-get update -q
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q --no-install-recommends "${missing[@]}"
  fi
}

# The browser test's npm packages (playwright-core, which drives Debian's chromium: no browser
# download; typescript for the client's declarations), from tests/browser/package-lock.json,
# when they are missing or older than the lock file.
install_browser_test_deps() {
  local dir="$ROOT/tests/browser"
  if [ ! -f "$dir/node_modules/.package-lock.json" ] ||
     [ "$dir/package-lock.json" -nt "$dir/node_modules/.package-lock.json" ]; then
    echo "setup: npm ci in tests/browser"
    (cd "$dir" && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund)
  fi
}

build() {
  local type=${1:-RelWithDebInfo}
  cmake -S "$ROOT" -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE="$type" >/dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS"
}

cmd=${1:-run}
shift || true
install_packages
case "$cmd" in
  build) build ;;
  run)
    build
    "$BUILD_DIR/cli/hatp" demo
    echo
    echo "Starting hatpd on 127.0.0.1:8080 (Ctrl-C to stop). Try: curl -s localhost:8080/v1/sessions"
    exec "$BUILD_DIR/server/hatpd" "$@"
    ;;
  test)
    build
    install_browser_test_deps
    ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" "$@"
    ;;
  bench)
    BUILD_DIR=${BUILD_DIR}-release
    build Release
    "$BUILD_DIR/bench/hatp_bench" "$@"
    ;;
  *) echo "usage: scripts/setup.sh run|test|build|bench" >&2; exit 2 ;;
esac
