#!/usr/bin/env bash
# Set up .venv if missing and run the paper's Section VI scenario: metrics table and figures.
# Extra arguments go to the run command.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/scripts/setup_venv.sh" runtime
cd "$here"
out="runs/paper_$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$out"
exec "$here/.venv/bin/wip-paper" --json "$out/metrics.json" --figures "$out/figures" "$@"
