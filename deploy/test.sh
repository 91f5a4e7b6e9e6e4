#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test: CTest, then the browser tests
# (web/test/run.mjs: Playwright with Debian's Chromium against `craneassist serve --sim`).
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
# The ajv cross-check of the protocol's schemas (CTest protocol.ajv_cross_check) needs its
# npm packages, pinned by protocol/test/ajv/package-lock.json; without npm that test is skipped.
if command -v npm >/dev/null 2>&1; then
  (cd protocol/test/ajv && npm ci --no-audit --no-fund)
fi
(cd "${BUILD_DIR:-build}" && ctest --output-on-failure -j "$(nproc)" --timeout 600)
# The web files and the browser tests (screenshots into artifacts/screenshots/).
(cd web && npm ci --no-audit --no-fund && npx vite build)
node web/test/run.mjs --bin "${BUILD_DIR:-build}/server/craneassist"
