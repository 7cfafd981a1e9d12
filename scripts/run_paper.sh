#!/usr/bin/env bash
# The main job: set up .venv if missing, then run the paper's Section VI scenario across the
# separate ROS 2 nodes (wip-bringup: lockstep, a free ROS_DOMAIN_ID, localhost discovery),
# recorded to MCAP bags, for the adaptive controller and the model-based baseline at -10 % and
# +10 % model error (as the paper compares), and draw Figs 5-10 and the metrics from the bags.
# Extra arguments go to every wip-bringup run (e.g. --config config/default.yaml --scenario X).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$here/scripts/setup_venv.sh" runtime
cd "$here"
out="runs/paper_$(date -u +%Y%m%dT%H%M%SZ)"
n=1; base="$out"
while ! mkdir -p "$(dirname "$out")" || ! mkdir "$out" 2>/dev/null; do n=$((n + 1)); out="${base}_$n"; done
bringup() {
  local name="$1"; shift
  "$here/.venv/bin/wip-bringup" --isolated --run-dir "$out/$name" "$@"
}
bringup adaptive --controller adaptive "$@"
bringup baseline_-10% --controller baseline --set baseline_controller.baseline.model_error=-0.1 "$@"
bringup baseline_+10% --controller baseline --set baseline_controller.baseline.model_error=0.1 "$@"
"$here/.venv/bin/wip-plot" "$out/adaptive/bag" "$out/baseline_-10%/bag" "$out/baseline_+10%/bag" \
  --names adaptive baseline_-10% baseline_+10% --out "$out/figures"
echo
echo "bags:    $out/adaptive/bag  $out/baseline_-10%/bag  $out/baseline_+10%/bag"
echo "figures: $out/figures (fig5_yaw.png ... fig10_ground_track.png, metrics.md, metrics.json)"
