#!/usr/bin/env bash
# Installs every Debian package craneassist needs to build, test and run.
# Idempotent: packages already present are left alone; runs as root (or via sudo).
set -euo pipefail

packages=(
  build-essential cmake pkg-config git
  libeigen3-dev
  liboctomap-dev libdynamicedt3d-dev
  libpcl-dev
  coinor-libipopt-dev
  libboost-dev libboost-system-dev
  nlohmann-json3-dev
  libgtest-dev libgmock-dev
  libbenchmark-dev
  libcli11-dev
  libssl-dev openssl
  libsqlite3-dev
  zlib1g-dev
  libompl-dev
  chromium
  clang libclang-rt-14-dev
  mosquitto mosquitto-clients libmosquitto-dev
)

# Node.js: a machine may carry a Node.js build that bundles npm (and conflicts with
# Debian's npm package); only when no npm command exists do we ask for Debian's.
if ! command -v npm >/dev/null 2>&1; then
  packages+=(nodejs npm)
fi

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

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  command -v sudo >/dev/null || { echo "install-deps: run as root (missing: ${missing[*]})" >&2; exit 1; }
  SUDO=sudo
fi

echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -q
$SUDO apt-get install -y -q --no-install-recommends "${missing[@]}"
echo "install-deps: done"
