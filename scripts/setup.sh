#!/usr/bin/env bash
# One entry point for a fresh Debian 12 machine (run as root):
#   scripts/setup.sh run    install what is missing, build, plan the embedded DWR example,
#                           then start hatpd on 127.0.0.1:8080 with the example sessions
#   scripts/setup.sh test   install what is missing, build, run the whole test suite, then
#                           build the fuzz targets (clang, build-fuzz) and smoke-run each 30 s
#   scripts/setup.sh build  install and build only
#   scripts/setup.sh bench  install, build (Release) and run the benchmarks
#   scripts/setup.sh planner  install the planner's few packages, build the planner core alone
#                           (planner, beliefs, the hatp command line, its benchmarks) in
#                           build-planner and run its tests: no GTP, server, DDS or clients
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
BUILD_DIR=${BUILD_DIR:-$ROOT/build}
JOBS=${JOBS:-$(nproc)}

# What the planner core needs (scripts/setup.sh planner installs only these).
PLANNER_PACKAGES=(
  build-essential cmake pkg-config git python3
  libgtest-dev libgmock-dev nlohmann-json3-dev libcli11-dev
)
PACKAGES=(
  "${PLANNER_PACKAGES[@]}"
  libbenchmark-dev libspdlog-dev libfmt-dev
  libboost-dev libsqlite3-dev libvalijson-dev libjemalloc-dev rapidjson-dev
  curl wrk
  libeigen3-dev libbullet-dev libompl-dev liboctomap-dev liburdfdom-dev
  libboost-serialization-dev libboost-filesystem-dev libboost-system-dev
  cyclonedds-dev cyclonedds-tools iproute2 openssl
  clang libclang-rt-14-dev
  chromium
)
# Node.js 20 (clients/js and the browser test); machines of this kind ship it, Debian 12's
# own nodejs/npm are the fallback.
command -v node >/dev/null 2>&1 || PACKAGES+=(nodejs npm)

install_packages() {
  local missing=()
  local wanted=("${PACKAGES[@]}")
  [ "$cmd" = planner ] && wanted=("${PLANNER_PACKAGES[@]}")
  for p in "${wanted[@]}"; do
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
  shift || true
  cmake -S "$ROOT" -B "$BUILD_DIR" -DCMAKE_BUILD_TYPE="$type" "$@" >/dev/null
  cmake --build "$BUILD_DIR" -j "$JOBS"
}

# The libFuzzer targets (fuzz/README.md): clang with ASan + UBSan in build-fuzz, only the
# libraries they link, then a smoke run of each (HATP_FUZZ_SMOKE_SECONDS, 30 s; ctest -L fuzz)
# that fails on any finding. HATP_FUZZ_SMOKE=0 skips it.
fuzz_smoke() {
  [ "${HATP_FUZZ_SMOKE:-1}" = 0 ] && return 0
  local dir=${FUZZ_BUILD_DIR:-$ROOT/build-fuzz} launcher=()
  command -v ccache >/dev/null 2>&1 &&
    launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache -DCMAKE_C_COMPILER_LAUNCHER=ccache)
  cmake -S "$ROOT" -B "$dir" -DHATP_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DHATP_FUZZ_SMOKE_SECONDS="${HATP_FUZZ_SMOKE_SECONDS:-30}" "${launcher[@]}" >/dev/null
  cmake --build "$dir" -j "$JOBS" --target hatp_fuzz
  ctest --test-dir "$dir" -L fuzz --output-on-failure -j "$JOBS"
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
    fuzz_smoke
    ;;
  bench)
    BUILD_DIR=${BUILD_DIR}-release
    build Release
    "$BUILD_DIR/bench/hatp_bench" "$@"
    ;;
  planner)
    BUILD_DIR=${BUILD_DIR}-planner
    build RelWithDebInfo -DHATP_BUILD_GTP=OFF -DHATP_BUILD_SERVER=OFF -DHATP_BUILD_DDS=OFF \
      -DHATP_BUILD_CLIENTS=OFF -DHATP_BUILD_BROWSER_TESTS=OFF -DHATP_BUILD_BENCH=ON
    ctest --test-dir "$BUILD_DIR" --output-on-failure -j "$JOBS" "$@"
    ;;
  *) echo "usage: scripts/setup.sh run|test|build|bench|planner" >&2; exit 2 ;;
esac
