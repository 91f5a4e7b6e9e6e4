#!/usr/bin/env bash
# Installs what is missing, builds, and runs the service on the simulated crane:
# http://127.0.0.1:8080/ (web files), ws://127.0.0.1:8080/ws (protocol/README.md).
# Extra arguments go to `craneassist serve` (e.g. --port 9000, --scene FILE).
# Ctrl-C brings the crane to rest and stops the service.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
# The web files (cab display, dashboard): npm packages pinned by web/package-lock.json,
# built by Vite into web/dist/ (the server's web_root).
(cd web && npm ci --no-audit --no-fund && npx vite build)
# The demo's black box beside the build (`build/server/craneassist log --path build/blackbox.db`);
# on the crane it is server.json's blackbox.path.
exec build/server/craneassist serve --sim --blackbox "${CRANEASSIST_BLACKBOX:-build/blackbox.db}" "$@"
