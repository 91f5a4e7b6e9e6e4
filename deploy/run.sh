#!/usr/bin/env bash
# Installs what is missing, builds, and runs the service on the simulated crane:
# http://127.0.0.1:8080/ (web files), ws://127.0.0.1:8080/ws (protocol/README.md).
# Extra arguments go to `craneassist serve` (e.g. --port 9000, --scene FILE).
# Ctrl-C brings the crane to rest and stops the service.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
exec build/server/craneassist serve --sim "$@"
