#!/usr/bin/env bash
# Installs what is missing, builds, and runs the main job on the simulated crane.
# Until the server lands (issue 6) the main job is the paper's first experiment: the
# uncontrolled crane swinging after a rope pull, printed as a result JSON, with a trace.
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/install-deps.sh
deploy/build.sh
mkdir -p artifacts
exec build/server/craneassist scenario deploy/scenarios/sway_free_single_pull.json \
  --trace artifacts/sway_free_single_pull.csv "$@"
