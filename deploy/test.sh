#!/usr/bin/env bash
# Installs what is missing, builds, and runs every test: CTest, then the browser tests
# (web/test/run.mjs: Playwright with Debian's Chromium against `craneassist serve --sim`).
#
#   deploy/test.sh              the suite (Release build in build/)
#   deploy/test.sh --sanitize   the suite, then the sanitizer builds (deploy/sanitize.sh):
#                               ASan + UBSan with the fuzz targets, TSan over the threaded
#                               tests. CI runs this (.ci/run).
set -euo pipefail
cd "$(dirname "$0")/.."

sanitize=0
for arg in "$@"; do
  case "$arg" in
    --sanitize) sanitize=1 ;;
    -h|--help) sed -n '2,8p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "deploy/test.sh: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

start=$(date +%s)
stage() { echo "deploy/test.sh: $1 ($(( $(date +%s) - start )) s in)"; }

deploy/install-deps.sh
deploy/build.sh
stage "built"
# The ajv cross-check of the protocol's schemas (CTest protocol.ajv_cross_check) needs its
# npm packages, pinned by protocol/test/ajv/package-lock.json; without npm that test is skipped.
# The Foxglove test's client and schemas (CTest foxglove.client_reads_every_channel) are
# pinned by tests/foxglove/package-lock.json.
if command -v npm >/dev/null 2>&1; then
  (cd protocol/test/ajv && npm ci --no-audit --no-fund)
  (cd tests/foxglove && npm ci --no-audit --no-fund)
fi
# The web files before CTest: the recordings' tests read MCAP files with web/'s
# @mcap/core (web/test/mcap_read.mjs), and the service's pages are then there to serve.
(cd web && npm ci --no-audit --no-fund && npx vite build)
(cd "${BUILD_DIR:-build}" && ctest --output-on-failure -j "$(nproc)" --timeout 600)
stage "CTest passed"
# The browser tests (screenshots into artifacts/screenshots/).
node web/test/run.mjs --bin "${BUILD_DIR:-build}/server/craneassist"
stage "browser tests passed"

if [ "$sanitize" -eq 1 ]; then
  deploy/sanitize.sh
  stage "sanitizer builds passed"
fi
