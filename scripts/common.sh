# Shared set-up for scripts/run and scripts/test: install what is missing,
# configure once, build incrementally. Sourced, not executed.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="$ROOT/build"
PACKAGES=(cmake g++ make libopenvdb-dev libcgal-dev libassimp-dev libeigen3-dev
  libtbb-dev libyaml-cpp-dev libboost-iostreams-dev libgtest-dev libbenchmark-dev
  libcli11-dev libfmt-dev nlohmann-json3-dev libxxhash-dev libopenvdb-tools libpng-dev mold python3-matplotlib
  libopenmpi-dev openmpi-bin)

ensure_packages() {
  local missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  local cmd="apt-get install -y --no-install-recommends ${missing[*]}"
  if [ "$(id -u)" -ne 0 ]; then
    echo "sphfx: missing Debian packages; run as root:" >&2
    echo "  apt-get update && $cmd" >&2
    exit 1
  fi
  echo "sphfx: installing ${missing[*]}" >&2
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $cmd
}

build_project() {
  local jobs
  jobs="$(nproc)"
  if [ ! -f "$BUILD/CMakeCache.txt" ]; then
    cmake -S "$ROOT" -B "$BUILD" -DCMAKE_BUILD_TYPE=Release
  fi
  cmake --build "$BUILD" -j "$jobs" "$@"
}

# The same tree under AddressSanitizer + UndefinedBehaviorSanitizer, in
# build-asan/ (-O1 -g1, asserts on, no benchmarks).
build_sanitized() {
  local dir="$ROOT/build-asan"
  if [ ! -f "$dir/CMakeCache.txt" ]; then
    cmake -S "$ROOT" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
      -DSPHFX_SANITIZE=ON -DSPHFX_BUILD_BENCH=OFF
  fi
  cmake --build "$dir" -j "$(nproc)"
}
