#!/usr/bin/env bash
# Set-up and entry points for a fresh Debian 12 machine.
#   cmake/dev.sh run    install what is missing, build (Release), sweep the pad (paper protocol)
#   cmake/dev.sh test   install what is missing, build (Release), run the whole test suite
#   cmake/dev.sh build  install and build only
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(cmake g++ ninja-build pkg-config
  libeigen3-dev libsuitesparse-dev libopenblas0-pthread libgmsh-dev
  libcgal-dev libtomlplusplus-dev libcli11-dev nlohmann-json3-dev libnlopt-dev catch2 calculix-ccx)

install_missing() {
  local missing=()
  for p in "${PACKAGES[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return
  local sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  echo "installing: ${missing[*]}" >&2
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >&2
}

build() {
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build build -j 2
}

install_missing
build
case "${1:-build}" in
  run)
    ./build/cavsim sweep layouts/pad.toml --out out/pad-sweep --result out/pad-sweep.json >/dev/null
    echo "output: $(pwd)/out/pad-sweep/index.html"
    ;;
  test)
    cd build && ctest -j "$(nproc)" --output-on-failure
    ;;
  build) ;;
  *) echo "usage: cmake/dev.sh [run|test|build]" >&2; exit 2 ;;
esac
