#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test (CTest; browser tests join later).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
cd "${BUILD_DIR:-build}"
ctest --output-on-failure -j "$(nproc)" --timeout 600
