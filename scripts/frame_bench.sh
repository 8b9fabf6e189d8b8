#!/usr/bin/env bash
# Frame time of the real window under Xvfb on the software Vulkan renderer (lavapipe): six views
# of the Motorcycle sample at --scale 2 (1482×1000, 1.48 Mpx per view), GPU colour mapping
# against CPU-coloured egui textures. Prints Markdown rows (docs/BENCHMARKS.md).
# Usage: bash scripts/frame_bench.sh [path/to/superdense] [frames]
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/setup.sh
need_display_tools
bin="${1:-target/release/superdense}"
frames="${2:-300}"
start_xvfb :88
trap 'kill $xvfb 2>/dev/null || true' EXIT
out=$(mktemp -d)
echo "| setting | phase | frames | median ms | p95 ms | max ms | fps (median) | app CPU ms (median) |"
echo "|---|---|---|---|---|---|---|---|"
for mode in gpu cpu auto; do
  "$bin" gui --scale 2 --bench-frames "$frames" --bench-out "$out/$mode.md" --colours "$mode" \
    >"$out/$mode.log" 2>&1 || { cat "$out/$mode.log"; exit 1; }
  cat "$out/$mode.md"
done
