#!/usr/bin/env bash
# Regenerates the figures and tables of docs/paper-comparison.md: `hvs compare` under our
# protocol (the pre-grasp way point, assets/paper.toml) and under the paper's (straight to the
# grasp pose, assets/paper-straight.toml). Deterministic: the same numbers every run.
#   bash docs/paper-comparison.sh            (about a minute on 2 cores)
set -euo pipefail
cd "$(dirname "$0")/.."
export WGPU_BACKEND="${WGPU_BACKEND:-gl}"
cargo build --release -q -p hvs
out=out/paper-comparison
for protocol in waypoint straight; do
  scenario=assets/paper.toml
  [ "$protocol" = straight ] && scenario=assets/paper-straight.toml
  # Exit 1 (a law failed) is expected under the paper's protocol.
  ./target/release/hvs compare "$scenario" --out "$out/$protocol" --force || [ $? -eq 1 ]
  for fig in fig4_paths fig6_distance; do
    cp "$out/$protocol/$fig.png" "docs/figures/${protocol}_$fig.png"
  done
done
echo "tables: $out/waypoint/comparison.json, $out/straight/comparison.json; figures: docs/figures/"
