#!/usr/bin/env bash
# Installs every build, test and benchmark dependency of sclera from Debian 12 packages.
# Idempotent: when everything is already installed it returns at once without touching apt.
# Run as root (or through sudo) on a fresh Debian 12 machine.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config ccache git
  clang-format
  libeigen3-dev
  libyaml-cpp-dev
  nlohmann-json3-dev
  libcli11-dev
  libfmt-dev
  libgtest-dev libgmock-dev
  libbenchmark-dev
  zlib1g-dev
  libopencv-dev
  liboctomap-dev libfcl-dev libccd-dev libdynamicedt3d-dev
  libompl-dev coinor-libipopt-dev
  libsqlite3-dev libboost-dev
  clang-14 libfuzzer-14-dev
  python3-onnx
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    exec sudo -E "$0" "$@"
  fi
  echo "install-deps: missing packages (${missing[*]}) and not root; run as root" >&2
  exit 1
fi

echo "install-deps: installing ${#missing[@]} package(s): ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
